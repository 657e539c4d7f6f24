"""The voxel sampling of unions of spheres and of meshes against exact volumes and moments."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from sdbd.voxels import dice, mesh_properties, union_properties


def lens_volume(r: float, d: float) -> float:
    """Volume of the intersection of two spheres of radius r at centre distance d < 2r."""
    return math.pi * (4 * r + d) * (2 * r - d) ** 2 / 12


def test_one_sphere_volume_and_moments():
    p = union_properties([[1.0, 2.0, 3.0]], [30.0])
    volume = 4 / 3 * math.pi * 30**3
    assert p.volume == pytest.approx(volume, rel=1e-3)
    np.testing.assert_allclose(p.centre_of_mass, [1, 2, 3], atol=1e-3)
    np.testing.assert_allclose(p.principal_moments, 0.4 * volume * 900, rtol=1e-3)


@pytest.mark.parametrize("d", [10.0, 30.0, 55.0])
def test_two_overlapping_spheres(d):
    """Union volume = two balls - lens; centre of mass at the midpoint (equal spheres)."""
    p = union_properties([[0, 0, 0], [d, 0, 0]], [30.0, 30.0])
    volume = 2 * 4 / 3 * math.pi * 30**3 - lens_volume(30.0, d)
    assert p.volume == pytest.approx(volume, rel=2e-3)
    np.testing.assert_allclose(p.centre_of_mass, [d / 2, 0, 0], atol=0.01)


def test_unequal_disjoint_spheres_centre_of_mass():
    p = union_properties([[0, 0, 0], [100, 0, 0]], [20.0, 10.0])
    expected = 100 * 10**3 / (20**3 + 10**3)
    assert p.centre_of_mass[0] == pytest.approx(expected, abs=0.05)


def test_mesh_sampling_matches_trimesh_mass_properties():
    mesh = trimesh.creation.icosphere(subdivisions=3)
    mesh.apply_scale([90, 45, 45])
    p = mesh_properties(mesh.vertices, mesh.faces)
    assert p.volume == pytest.approx(mesh.volume, rel=2e-3)
    np.testing.assert_allclose(p.centre_of_mass, mesh.center_mass, atol=0.05)
    np.testing.assert_allclose(p.principal_moments, np.linalg.eigvalsh(mesh.moment_inertia), rtol=3e-3)


def test_dice_of_a_sphere_with_itself_and_with_a_far_one():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=30.0)
    assert dice(mesh.vertices, mesh.faces, [[0, 0, 0]], [30.0]) == pytest.approx(1.0, abs=5e-3)
    assert dice(mesh.vertices, mesh.faces, [[100, 0, 0]], [30.0]) == 0.0
    # half the sphere's radius: |M ∩ U| = |U| = |M| / 8, Dice = 2/9
    assert dice(mesh.vertices, mesh.faces, [[0, 0, 0]], [15.0]) == pytest.approx(2 / 9, rel=5e-3)


def test_packing_fractions_count_a_clusters_overlap_once():
    """A pile of overlapping dimers: phi(z) integrates to the particles' union volumes, not to
    their spheres' summed volume (checked with the exact lens formula)."""
    from sdbd import shape_library as library
    from sdbd.analysis import analyse, phi_profile, sphere_volume_weights
    from sdbd.config import Cell, Config
    from sdbd.deposition import Deposition

    run = Deposition(Config(shape=library.dimer(0.5), count=60, cell=Cell.square(600.0), seed=3))
    run.run()
    packing = run.packing()
    weights = sphere_volume_weights(packing)
    r = packing.radii.reshape(-1, 2)
    delta = packing.centres[1::2] - packing.centres[0::2]
    delta[:, :2] -= 600.0 * np.round(delta[:, :2] / 600.0)  # spheres are stored wrapped
    d = np.linalg.norm(delta, axis=1)
    exact = (4 / 3 * math.pi * (r**3).sum(axis=1) - np.array([lens_volume(ri.mean(), di) for ri, di in zip(r, d)])).sum()
    edges, phi = phi_profile(packing)
    assert phi.sum() * 600.0**2 * (edges[1] - edges[0]) == pytest.approx(exact, rel=2e-3)
    assert weights.min() < 0.9
    summary = analyse(packing).summary()
    assert summary["phi_total"] * 600.0**2 * summary["filling_height"] == pytest.approx(exact, rel=2e-3)
    spiky = Deposition(Config(shape=library.spiky(3), count=5, cell=Cell.square(900.0)))
    spiky.run()
    assert (sphere_volume_weights(spiky.packing()) == 1.0).all()
