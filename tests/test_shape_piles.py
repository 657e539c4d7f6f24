"""Small piles of every library shape, a converted mesh, lognormal spheres and a spiky-cube
mixture: no overlaps by a brute-force audit, every particle stable, mixture counts binomial.
The 500-particle version is benchmarks/shape_piles.py."""

from __future__ import annotations

import pytest
import trimesh

from sdbd.mesh import MeshOptions, convert, mesh_available

from .shape_piles import check, configurations

COUNT = 40


def _mesh_shape():
    if not mesh_available():
        return None
    mesh = trimesh.creation.icosphere(subdivisions=3)
    mesh.apply_scale([60.0, 30.0, 24.0])  # a triaxial grain
    return convert(mesh, MeshOptions(resolution=30)).shape


CONFIGS = configurations(COUNT, _mesh_shape())
CONFIGS["lognormal spheres"] = configurations(300)["lognormal spheres"]  # single spheres are cheap


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_pile_has_no_overlaps_and_only_stable_particles(name):
    result = check(CONFIGS[name])
    count = CONFIGS[name].count
    assert result["particles"] == count
    assert result["overlaps"] == []
    assert result["unstable"] == []
    assert result["on_floor"] < 0.8 * count  # most particles rest on others, not on the floor
    if "binomial_z" in result:
        assert max(abs(z) for z in result["binomial_z"]) < 3.5
