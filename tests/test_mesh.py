"""Shapes from meshes: conversion by multisphere, the fit report, cluster files, bad meshes."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from sdbd.cli import main
from sdbd.errors import ConfigError
from sdbd.mesh import MeshOptions, convert, mesh_available, write_cluster
from sdbd.shapes import Shape
from sdbd.voxels import union_properties

if not mesh_available():
    pytest.skip("the optional multisphere package is not installed", allow_module_level=True)


def ellipsoid(subdivisions: int = 4) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    mesh.apply_scale([90.0, 45.0, 45.0])
    return mesh


@pytest.fixture(scope="module")
def ellipsoid_fit():
    return convert(ellipsoid())


@pytest.mark.slow  # a conversion takes seconds
def test_a_sphere_mesh_becomes_one_sphere_of_its_radius():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=30.0)
    fit = convert(mesh)
    assert len(fit.shape.radii) == 1
    equivalent = (3 * mesh.volume / (4 * math.pi)) ** (1 / 3)
    assert fit.shape.radii[0] == pytest.approx(equivalent, rel=2e-3)
    assert abs(fit.shape.radii[0] - 30.0) < 0.3
    # multisphere alone: up to 1.5 voxels too large (60 voxels across: voxel 1.0)
    raw = fit.shape.radii[0] - fit.report.radius_offset
    assert 0 < raw - equivalent <= 1.5 * fit.report.voxel_size + 1e-9


@pytest.mark.slow  # a conversion takes seconds
def test_ellipsoid_default_volume_moments_and_dice(ellipsoid_fit):
    report = ellipsoid_fit.report
    mesh = ellipsoid()
    assert report.mesh_volume == pytest.approx(mesh.volume)
    assert abs(report.volume_error) < 0.01  # matched (by construction, sampled again here:)
    assert union_properties(ellipsoid_fit.shape.centres, ellipsoid_fit.shape.radii, 240).volume == pytest.approx(mesh.volume, rel=0.01)
    assert abs(report.raw_volume_error) < 0.07  # multisphere's own radii, measured +5 %
    assert np.abs(report.moment_errors).max() < 0.06
    assert report.dice > 0.95
    assert 4 <= report.spheres <= 12
    np.testing.assert_allclose(report.mesh_moments, np.linalg.eigvalsh(mesh.moment_inertia))


@pytest.mark.slow  # a conversion takes seconds
def test_the_cluster_is_in_its_centre_of_mass_frame_and_jittered(ellipsoid_fit):
    shape = ellipsoid_fit.shape
    np.testing.assert_allclose(union_properties(shape.centres, shape.radii, 240).centre_of_mass, 0, atol=0.05)
    assert shape.jitter and shape.jitter_size == pytest.approx(2e-4 * shape.radii.min())


@pytest.mark.slow  # a conversion takes seconds
def test_cluster_file_round_trip(ellipsoid_fit, tmp_path):
    path = tmp_path / "grain.txt"
    write_cluster(path, ellipsoid_fit.shape, ["a header"])
    read = Shape.from_file(path)
    np.testing.assert_allclose(read.centres, ellipsoid_fit.shape.centres, rtol=0, atol=1e-12)
    np.testing.assert_allclose(read.radii, ellipsoid_fit.shape.radii, rtol=0, atol=1e-12)
    assert read.jitter and read.jitter_size == pytest.approx(ellipsoid_fit.shape.jitter_size)
    np.testing.assert_allclose(read.centre_of_mass, 0)


@pytest.mark.slow  # a conversion takes seconds
def test_size_is_the_volume_equivalent_diameter():
    fit = convert(ellipsoid(3), MeshOptions(size=60.0, resolution=40))
    assert fit.report.volume == pytest.approx(math.pi / 6 * 60.0**3, rel=0.01)
    assert fit.report.scale == pytest.approx(60.0 / (6 * ellipsoid(3).volume / math.pi) ** (1 / 3))


@pytest.mark.slow  # a conversion takes seconds
def test_capsule_at_low_resolution():
    capsule = trimesh.creation.capsule(height=120.0, radius=30.0)
    fit = convert(capsule, MeshOptions(resolution=30))
    assert np.abs(fit.report.moment_errors).max() < 0.1
    assert fit.report.dice > 0.9


@pytest.mark.slow  # a conversion takes seconds
def test_spheres_caps_the_count():
    fit = convert(ellipsoid(3), MeshOptions(spheres=3, resolution=40))
    assert fit.report.spheres <= 3


@pytest.mark.slow  # a conversion takes seconds
def test_bad_meshes_and_options(tmp_path):
    box = trimesh.creation.box((10, 10, 10))
    box.faces = box.faces[:-2]
    box.export(tmp_path / "open.stl")
    (tmp_path / "junk.stl").write_text("solid junk\nnot a facet\n")
    for path, words in (("open.stl", "watertight"), ("junk.stl", "mesh"), ("none.stl", "existing")):
        with pytest.raises(ConfigError) as error:
            convert(tmp_path / path)
        assert error.value.parameter == "mesh" and words in error.value.allowed
    for option in ({"size": 0.0}, {"size": -1.0}, {"scale": -2.0}, {"spheres": 0}, {"precision": 1.5}):
        with pytest.raises(ConfigError) as error:
            convert(ellipsoid(2), MeshOptions(**option))
        assert error.value.parameter == next(iter(option))


def test_missing_multisphere_says_how_to_install():
    code = (
        "import sys; sys.modules['multisphere'] = None\n"
        "import trimesh\n"
        "from sdbd.mesh import convert\n"
        "from sdbd.errors import ConfigError\n"
        "try:\n    convert(trimesh.creation.icosphere())\n"
        "except ConfigError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout
    assert "pip install 'sdbd[mesh]'" in out


@pytest.mark.slow  # a conversion takes seconds
def test_shape_command_writes_the_cluster_and_the_report(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ellipsoid(3).export("ell.stl")
    assert main(["shape", "ell.stl", "--size", "60", "--resolution", "40", "--out", "ell.txt"]) == 0
    out, _ = capsys.readouterr()
    assert "spheres:" in out and "Dice" in out and "principal moments" in out
    assert len(Shape.from_file("ell.txt").radii) >= 2
    assert main(["shape", "none.stl", "--out", "x.txt"]) == 2
    assert main(["shape", "ell.stl", "--size", "-1", "--out", "x.txt"]) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 2 and "Traceback" not in err


# ---- multisphere loaded past its __init__ (which imports pyvista) -------------------------------

#: the keywords `convert` passes to multisphere_from_mesh
KEYWORDS = {"mesh", "div", "padding", "min_radius_vox", "precision", "min_center_distance_vox", "max_spheres",
            "confine_mesh"}


def test_multisphere_s_layout_is_the_one_sdbd_loads():
    """Fails when multisphere's modules or its function's keywords change (then `_multisphere`
    and `convert` need a look); the load leaves nothing of multisphere in sys.modules."""
    import inspect

    from sdbd.mesh import MULTISPHERE_MODULE, _multisphere

    code = (
        "import json, sys\nfrom sdbd.mesh import _multisphere\nbefore = set(sys.modules)\n"
        "module = _multisphere()\n"
        "print(json.dumps(sorted(n for n in set(sys.modules) - before if 'multisphere' in n)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["[]"]
    module = _multisphere()
    assert module.__name__ == f"sdbd._multisphere.{MULTISPHERE_MODULE}"
    assert KEYWORDS <= set(inspect.signature(module.multisphere_from_mesh).parameters)
    assert "sdbd._multisphere" not in sys.modules


def test_a_multisphere_of_another_layout_is_a_clear_error(tmp_path):
    """A multisphere whose reconstruction module moved (its __init__ still importing pyvista)."""
    package = tmp_path / "multisphere"
    package.mkdir()
    (package / "__init__.py").write_text("import pyvista\n")
    (package / "reconstruction.py").write_text("def multisphere_from_mesh(mesh):\n    pass\n")
    code = (
        f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
        "from sdbd.mesh import _multisphere\nfrom sdbd.errors import ConfigError\n"
        "try:\n    _multisphere()\nexcept ConfigError as e:\n    print(e)\n"
        "print(sorted(n for n in sys.modules if 'multisphere' in n))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.strip().splitlines()
    assert "mesh" in first and "multisphere_reconstruction" in first and "pip install 'sdbd[mesh]'" in first
    assert second == "[]"
