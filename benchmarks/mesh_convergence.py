"""Mesh conversion against sphere count: volume, moment and Dice errors of the clusters of a prolate
ellipsoid (semi-axes 90, 45, 45) and a capsule (radius 30, length 180), both as trimesh meshes.

For each setting: the spheres placed, the union's volume error with multisphere's radii ("raw")
and after the default common radius offset ("matched"), the largest error of the three principal
moments (matched), the Dice coefficient (matched) and the conversion's CPU seconds (the report
included; sampling the matched radii takes a few of them). Figures are sampled on
240 voxels per longest edge (`sdbd.voxels`); the mesh's own from trimesh.

    python benchmarks/mesh_convergence.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from sdbd.mesh import MeshOptions, convert  # noqa: E402

SETTINGS = (
    # (label, options)
    ("K <= 1", {"spheres": 1}),
    ("K <= 2", {"spheres": 2}),
    ("K <= 4", {"spheres": 4}),
    ("K <= 8", {"spheres": 8}),
    ("div 30", {"resolution": 30}),
    ("div 60 (default)", {}),
    ("div 100", {"resolution": 100}),
    ("div 100, precision 0.97", {"resolution": 100, "precision": 0.97}),
)


def meshes() -> dict[str, trimesh.Trimesh]:
    ellipsoid = trimesh.creation.icosphere(subdivisions=5)
    ellipsoid.apply_scale([90.0, 45.0, 45.0])
    capsule = trimesh.creation.capsule(height=120.0, radius=30.0, count=[64, 64])
    return {"ellipsoid 90-45-45": ellipsoid, "capsule 30 x 180": capsule}


def main() -> None:
    print("| body | setting | spheres | volume raw | volume matched | moments (largest) | Dice | CPU s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for body, mesh in meshes().items():
        for label, options in SETTINGS:
            began = time.process_time()
            fit = convert(mesh, MeshOptions(cells=240, **options))
            seconds = time.process_time() - began
            r = fit.report
            print(
                f"| {body} | {label} | {r.spheres} | {r.raw_volume_error:+.1%} | {r.volume_error:+.1%} | "
                f"{np.abs(r.moment_errors).max():.1%} | {r.dice:.3f} | {seconds:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
