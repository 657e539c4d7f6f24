"""Analysis: analytic configurations, a naive twin of the cell list, the reference's packings."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sdbd.analysis import (
    bulk_phi,
    contacts,
    height_map,
    orientation_order,
    overlap_audit,
    particle_diameter,
    phi_profile,
    summarize,
)
from sdbd.cli import analyze as analyze_cli
from sdbd.errors import ConfigError
from sdbd.neighbours import near_pairs
from sdbd.packing import Packing
from sdbd.packing_files import read_positions

from . import naive

DATA = Path(__file__).parent / "data"
R = 30.0
BOX = (3000.0, 3000.0)


def sphere_volume(r) -> float:
    return float(np.sum(4.0 / 3.0 * np.pi * np.asarray(r) ** 3))


def cubic_lattice(n_xy: int = 10, layers: int = 20) -> Packing:
    """Touching spheres R = 30 on a simple cubic lattice of spacing 60 filling a periodic cell."""
    i, j, k = np.meshgrid(np.arange(n_xy), np.arange(n_xy), np.arange(layers), indexing="ij")
    centres = np.column_stack([(i.ravel() + 0.5) * 60, (j.ravel() + 0.5) * 60, k.ravel() * 60 + R])
    return Packing.uniform(centres, np.full(len(centres), R), (60.0 * n_xy, 60.0 * n_xy))


def naive_pairs(packing: Packing, margin: float) -> set[tuple[int, int]]:
    """Obviously correct twin of the cell list: all pairs, minimum image."""
    d = naive.minimum_image(packing.centres[None, :, :] - packing.centres[:, None, :], packing.box)
    gap = np.sqrt((d**2).sum(-1)) - packing.radii[None, :] - packing.radii[:, None]
    i, j = np.nonzero(np.triu(gap < margin, k=1))
    return set(zip(i.tolist(), j.tolist()))


# --------------------------------------------------------------------------- packing fraction


def test_cubic_lattice_bulk_phi_is_pi_over_6():
    lattice = cubic_lattice()
    assert lattice.filling_height() == pytest.approx(1200.0)
    bulk = bulk_phi(lattice)
    assert bulk.particle_size == 60.0
    assert (bulk.lower, bulk.upper) == pytest.approx((120.0, 1020.0))
    assert bulk.value == pytest.approx(np.pi / 6, rel=1e-12)
    assert bulk.blocks == 15 and bulk.error < 1e-12 and bulk.reason == ""


def test_single_sphere_caps_sum_to_sphere_volume():
    z0 = 47.3
    packing = Packing.uniform([[100.0, 100.0, z0]], [R], (600.0, 600.0))
    edges, phi = phi_profile(packing, dz=10.0)
    assert edges[0] == 0.0 and edges[-1] >= z0 + R
    volume = phi * 600.0 * 600.0 * 10.0
    assert volume.sum() == pytest.approx(4.0 / 3.0 * np.pi * R**3, rel=1e-13)
    # each slab against the integral of the disc areas pi (R^2 - (z - z0)^2)
    lo = np.clip(edges[:-1], z0 - R, z0 + R) - z0
    hi = np.clip(edges[1:], z0 - R, z0 + R) - z0
    exact = np.pi * (R**2 * (hi - lo) - (hi**3 - lo**3) / 3.0)
    assert volume == pytest.approx(exact, abs=1e-9)


def test_profile_sums_to_total_volume_and_is_pi_over_6_inside_lattice():
    lattice = cubic_lattice(4, 6)
    edges, phi = phi_profile(lattice, dz=60.0)
    assert edges.tolist() == [60.0 * k for k in range(7)]
    assert phi == pytest.approx(np.full(6, np.pi / 6), rel=1e-12)
    rng = np.random.default_rng(3)
    centres = rng.uniform([0, 0, 29.0], [600, 600, 500], (300, 3))
    radii = rng.uniform(20, 30, 300)
    random = Packing.uniform(centres, radii, (600.0, 600.0))
    for dz in (1.0, 7.0, 60.0, 1000.0):
        _, phi = phi_profile(random, dz=dz)
        assert phi.sum() * 600 * 600 * dz == pytest.approx(sphere_volume(radii), rel=1e-12)
    with pytest.raises(ConfigError, match="dz"):
        phi_profile(random, dz=0.0)


def test_too_thin_pile_gives_nan_with_reason():
    packing = read_positions(DATA / "spheres_seed1_N1000.txt.gz")
    bulk = bulk_phi(packing)
    assert math.isnan(bulk.value) and math.isnan(bulk.error)
    assert "too thin" in bulk.reason


def test_thin_slab_has_value_without_error():
    bulk = bulk_phi(cubic_lattice(), lower=120.0, upper=300.0)
    assert bulk.value == pytest.approx(np.pi / 6) and bulk.blocks == 3
    assert math.isnan(bulk.error) and ">= 4" in bulk.reason


# --------------------------------------------------------------------------- contacts


def test_cubic_lattice_has_six_contacts_per_bulk_sphere():
    lattice = cubic_lattice()
    result = contacts(lattice)
    layer = np.rint((lattice.centres[:, 2] - R) / 60).astype(int)
    inner = (layer > 0) & (layer < layer.max())
    assert np.all(result.per_particle[inner] == 6)
    assert np.all(result.per_particle[~inner] == 5)
    assert result.mean_contacts == pytest.approx(2 * len(result.pairs) / lattice.n_particles)
    assert np.array_equal(result.neighbours, result.per_particle)
    assert result.floor_fraction == pytest.approx(1 / 20)
    assert np.array_equal(result.on_floor, layer == 0)
    assert result.distribution.tolist() == [0, 0, 0, 0, 0, 200, 1800]


@pytest.mark.parametrize(
    "gap, touching", [(0.0, True), (5.9e-7, True), (6.1e-7, False), (-1e-3, True)]
)
def test_two_spheres_touch_below_the_gap(gap, touching):
    packing = Packing.uniform([[100, 100, 300], [100, 160 + gap, 300]], [R, R], BOX)
    result = contacts(packing)
    assert len(result.pairs) == int(touching)
    assert result.per_particle.tolist() == [int(touching)] * 2
    assert result.floor_fraction == 0.0


@pytest.mark.parametrize("axis", [0, 1])
def test_contact_across_the_periodic_boundary(axis):
    a, b = np.array([100.0, 100.0, 30.0]), np.array([100.0, 100.0, 30.0])
    a[axis], b[axis] = 10.0, 3000.0 - 50.0
    result = contacts(Packing.uniform([a, b], [R, R], BOX))
    assert result.pairs.tolist() == [[0, 1]]
    assert result.floor_fraction == 1.0


def test_intra_particle_pairs_do_not_count():
    # particle 0: two touching spheres; particle 1 touches both of them
    centres = [[100, 100, 30], [160, 100, 30], [130, 100, 30 + 60 * np.sqrt(0.75)]]
    packing = Packing(np.array(centres, float), np.full(3, R), np.array([0, 0, 1]), BOX)
    result = contacts(packing)
    assert result.per_particle.tolist() == [2, 2]
    assert result.neighbours.tolist() == [1, 1]
    assert result.on_floor.tolist() == [True, False]


def test_boundary_spheres_are_bodies_of_their_own():
    centres = [[100, 100, 30], [160, 100, 30], [130, 100, 30 + 60 * np.sqrt(0.75)]]
    packing = Packing(np.array(centres, float), np.full(3, R), np.array([-1, -1, 0]), BOX)
    result = contacts(packing)
    assert packing.n_particles == 1
    assert result.per_particle.tolist() == [2] and result.neighbours.tolist() == [2]
    assert len(result.pairs) == 3  # the two boundary spheres touch each other too


@pytest.mark.parametrize("side", [100.0, 150.0, 400.0, 1000.0])
def test_cell_list_matches_naive_twin(side):
    rng = np.random.default_rng(int(side))
    n = 400
    centres = rng.uniform([0, 0, 0], [side, side, 600], (n, 3))
    radii = rng.uniform(10, 30, n)
    packing = Packing.uniform(centres, radii, (side, side))
    for margin in (6e-7, 5.0, -2.0):
        near = near_pairs(packing, margin)
        i, j, gap = near.i, near.j, near.gap
        assert near.listed and near.close == len(i)
        assert set(zip(i.tolist(), j.tolist())) == naive_pairs(packing, margin)
        assert np.all(gap < margin) and np.all(i < j)


def test_tall_sparse_pile_keeps_the_cell_count_bounded():
    centres = [[10, 10, 30], [10, 70.0001, 30], [10, 10, 1e9], [10, 10, 1e9 + 60]]
    packing = Packing.uniform(centres, np.full(4, R), BOX)
    assert sorted(map(tuple, contacts(packing).pairs.tolist())) == [(2, 3)]


# --------------------------------------------------------------------------- overlaps


def test_overlap_audit():
    centres = [
        [100, 100, 300],
        [100, 160 - 1e-3, 300],
        [500, 500, 300],
        [500, 560 - 5e-7, 300],
        [900, 900, R - 2e-3],
        [1200, 1200, R - 1e-12],
    ]
    audit = overlap_audit(Packing.uniform(centres, np.full(6, R), BOX))
    assert audit.count == 1 and audit.pairs.tolist() == [[0, 1]]
    assert audit.depths == pytest.approx([1e-3])
    assert audit.below_floor.tolist() == [4]
    assert audit.worst == pytest.approx(2e-3)
    clean = overlap_audit(cubic_lattice(4, 4))
    assert clean.count == 0 and clean.worst == 0.0 and len(clean.below_floor) == 0


# --------------------------------------------------------------------------- orientation, surface


def rods(directions: np.ndarray, box=BOX, start=(500.0, 500.0, 500.0)) -> Packing:
    """Rods of 3 touching spheres along the given unit directions, one per particle."""
    centres = [
        np.asarray(start) + np.array([k * 300, 0, 0]) + s * 60 * d
        for k, d in enumerate(directions)
        for s in range(3)
    ]
    centres = np.array(centres)
    centres[:, :2] %= box
    return Packing.uniform(centres, np.full(len(centres), R), box, per_particle=3)


def test_orientation_of_rods():
    vertical = orientation_order(rods(np.array([[0, 0, 1.0]] * 4)))
    assert vertical.s2 == pytest.approx(1.0) and vertical.reason == ""
    assert vertical.histogram.tolist() == [0] * 9 + [4]
    flat = orientation_order(rods(np.array([[1.0, 0, 0], [0, 1.0, 0], [0.6, 0.8, 0]])))
    assert flat.s2 == pytest.approx(-0.5)
    tilt = np.array([[np.sin(0.3), 0, np.cos(0.3)]])
    assert orientation_order(rods(tilt)).cos_theta == pytest.approx([np.cos(0.3)])


def test_orientation_unwraps_particles_cut_by_the_boundary():
    cut = rods(np.array([[1.0, 0, 0], [0, 1.0, 0]]), start=(2950.0, 2950.0, 500.0))
    assert cut.centres[:, :2].max() < 3000.0 and cut.centres[:, :2].min() < 100.0
    assert orientation_order(cut).s2 == pytest.approx(-0.5)


def test_orientation_is_nan_for_spheres_and_spiky():
    spheres = orientation_order(cubic_lattice(3, 3))
    assert math.isnan(spheres.s2) and "long axis" in spheres.reason
    spiky = orientation_order(read_positions(DATA / "spiky3_seed1_N1000.txt.gz", 13))
    assert math.isnan(spiky.s2)


def test_height_map():
    single = height_map(Packing.uniform([[150.0, 150.0, R]], [R], (300.0, 300.0)), 1)
    assert single.heights.tolist() == [[2 * R]]
    flat = height_map(cubic_lattice(5, 3), 10)
    assert flat.heights.shape == (10, 10)
    offset = 15.0  # column centres (i + 1/2) * 30 lie 15 off the sphere centres in x and y
    assert flat.heights == pytest.approx(np.full((10, 10), 150 + np.sqrt(R**2 - 2 * offset**2)))
    assert flat.roughness == pytest.approx(0.0, abs=1e-12)
    assert height_map(cubic_lattice(2, 1), (2, 3)).heights.shape == (2, 3)
    with pytest.raises(ConfigError):
        height_map(cubic_lattice(2, 1), 0)


# --------------------------------------------------------------------------- reference packings


def test_spiky_reference_packing():
    packing = read_positions(DATA / "spiky3_seed1_N1000.txt.gz", per_particle=13)
    assert packing.filling_height() == pytest.approx(1096.862, abs=1e-3)
    summary = summarize(packing)
    assert summary["filling_height"] == pytest.approx(1096.862, abs=1e-3)
    assert summary["overlaps"] == 0 and summary["below_floor"] == 0
    assert summary["particle_size"] == pytest.approx(300.0, abs=0.05)
    assert summary["phi_total"] == pytest.approx(0.148, abs=1e-3)
    assert summary["bulk_phi"] is None and "too thin" in summary["bulk_phi_note"]
    assert json.loads(json.dumps(summary, allow_nan=False)) == summary


def test_spheres_reference_packing_touches_the_floor():
    packing = read_positions(DATA / "spheres_seed1_N1000.txt.gz")
    summary = summarize(packing)
    assert summary["floor_fraction"] == pytest.approx(0.95, abs=0.02)
    assert summary["filling_height"] == pytest.approx(62.89, abs=0.01)
    assert particle_diameter(packing) == 60.0


def test_spiky_4000_bulk_phi_matches_the_reference():
    packing = read_positions(DATA / "spiky3_dphi0.003_seed1_N4000.txt.gz", per_particle=13)
    bulk = bulk_phi(packing, 300.0)
    assert bulk.value == pytest.approx(0.1665, abs=5e-4)
    assert bulk.blocks >= 4 and 0 < bulk.error < 0.005
    assert overlap_audit(packing).count == 0


def test_summary_keys_and_json():
    summary = summarize(cubic_lattice(), per_particle_size=60.0)
    for key in (
        "particles",
        "spheres",
        "filling_height",
        "bulk_phi",
        "bulk_phi_error",
        "mean_contacts",
        "floor_fraction",
        "mean_neighbours",
        "orientation_s2",
        "surface_roughness",
        "overlaps",
        "worst_overlap",
    ):
        assert key in summary
    assert summary["bulk_phi"] == pytest.approx(np.pi / 6)
    assert summary["orientation_s2"] is None
    json.dumps(summary, allow_nan=False)


def test_empty_packing_summary():
    empty = Packing.uniform(np.empty((0, 3)), np.empty(0), BOX)
    summary = summarize(empty)
    assert summary["particles"] == 0 and summary["mean_contacts"] is None
    json.dumps(summary, allow_nan=False)


# --------------------------------------------------------------------------- command line


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sdbd")
    analyze_cli.add_parser(parser.add_subparsers(dest="command"))
    return parser


def test_cli_json_prints_one_object(capsys, tmp_path):
    args = _parser().parse_args(
        [
            "analyze",
            str(DATA / "spiky3_seed1_N1000.txt.gz"),
            "--per-particle",
            "13",
            "--json",
            "--plots",
            str(tmp_path / "plots"),
        ]
    )
    assert analyze_cli.run(args) == 0
    out = capsys.readouterr().out
    summary = json.loads(out)
    assert summary["particles"] == 1000 and summary["spheres"] == 13000
    for name in ("phi_profile.png", "contacts.png", "orientation.png"):
        assert (tmp_path / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_table(capsys):
    args = _parser().parse_args(
        ["analyze", str(DATA / "spheres_seed1_N1000.txt.gz"), "--cell", "3000", "3000"]
    )
    assert analyze_cli.run(args) == 0
    out = capsys.readouterr().out
    assert "filling height" in out and "touching the floor" in out


def test_cli_bad_per_particle_is_a_config_error():
    args = _parser().parse_args(
        ["analyze", str(DATA / "spheres_seed1_N1000.txt.gz"), "--per-particle", "7"]
    )
    with pytest.raises(ConfigError, match="per-particle"):
        analyze_cli.run(args)
