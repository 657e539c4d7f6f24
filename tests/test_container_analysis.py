"""The figures of a pile in a container or poured from a point (sdbd.analysis.container), and
``sdbd analyze`` leaving the fixed spheres out."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sdbd.analysis.container import RADIAL_BIN, deposited, height_profile, radial_profile
from sdbd.app.cli import main
from sdbd.packing import Packing


def test_mean_phi_is_the_volume_inside_over_the_container():
    """Spheres wholly inside the slab and the cylinder: mean φ is their volume over the slab's,
    and φ(r) summed over the shells holds every sphere's volume."""
    rng = np.random.default_rng(3)
    rho, angle = 200 * np.sqrt(rng.random(50)), 2 * np.pi * rng.random(50)
    centres = np.column_stack([500 + rho * np.cos(angle), 500 + rho * np.sin(angle), 100 + 300 * rng.random(50)])
    radii = np.full(50, 30.0)
    packing = Packing(centres, radii, np.arange(50), (1000.0, 1000.0))
    profile = radial_profile(packing, "cylinder", (250.0, 250.0), 50.0, 450.0, 60.0)
    expected = 50 * 4 / 3 * math.pi * 30**3 / (math.pi * 250**2 * 400)
    assert profile.mean_phi == pytest.approx(expected, rel=1e-12)
    edges = np.concatenate([[0.0], np.cumsum(np.full(len(profile.phi), RADIAL_BIN * 60.0))])
    edges[-1] = 250.0
    shells = math.pi * ((250 - edges[:-1]) ** 2 - np.maximum(250 - edges[1:], 0) ** 2) * 400
    assert float((profile.phi * shells).sum()) == pytest.approx(50 * 4 / 3 * math.pi * 30**3, rel=1e-12)
    # nothing within 20 of the wall (every sphere is at least 20 inside): the first shells are empty
    assert np.all(profile.phi[profile.distance < 20 - 3] == 0)


def test_one_sphere_lands_in_its_shells():
    packing = Packing([[500.0 + 150.0, 500.0, 200.0]], [30.0], [0], (1000.0, 1000.0))
    profile = radial_profile(packing, "cylinder", (250.0, 250.0), 0.0, 400.0, 60.0)
    filled = profile.distance[profile.phi > 0]
    assert filled.min() >= 100 - 30 - 6 and filled.max() <= 100 + 30 + 6  # 250 - 150 = 100 from the wall


def test_box_distance_is_to_the_nearest_side():
    packing = Packing([[500.0, 500.0 + 90.0, 200.0]], [30.0], [0], (1000.0, 1000.0))
    profile = radial_profile(packing, "box", (300.0, 150.0), 0.0, 400.0, 60.0)
    filled = profile.distance[profile.phi > 0]
    assert filled.min() >= 60 - 30 - 6 and filled.max() <= 60 + 30 + 6  # 150 - 90 from the y side


def test_angle_of_repose_of_a_cone():
    """Spheres on the surface of a 40 degree cone: the fitted flank gives 40 degrees."""
    rows = []
    for r in np.arange(0, 900, 20.0):
        for a in np.linspace(0, 2 * np.pi, max(1, int(r / 10)), endpoint=False):
            rows.append([1500 + r * np.cos(a), 1500 + r * np.sin(a), 30 + (900 - r) * math.tan(math.radians(40))])
    centres = np.array(rows)
    packing = Packing(centres, np.full(len(rows), 30.0), np.arange(len(rows)), (3000.0, 3000.0))
    heap = height_profile(packing, (1500.0, 1500.0), 60.0)
    assert heap.angle_of_repose_deg == pytest.approx(40.0, abs=1.5)


def test_deposited_leaves_out_fixed_spheres():
    packing = Packing([[1, 1, 30], [5, 5, 30], [9, 9, 30]], [30, 30, 30], [-1, -1, 0], (100.0, 100.0))
    assert deposited(packing).n_spheres == 1 and deposited(packing).n_particles == 1


@pytest.mark.slow  # 5.5 s; the quick lane keeps under 3 min
def test_analyze_a_container_pile(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "input").write_text("nx: 8\nny: 8\ndx: 120\ndy: 120\n")
    assert main(["deposit", "0.01", "1", "3", "0", "300", "1", "t", "--container", "cylinder:diameter=500",
                 "--floor", "rough", "--pile", "pile.npz", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["analyze", "pile.npz", "--json", "--plots", "plots"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["spheres"] == 300 and figures["particles"] == 300  # walls and floor left out
    assert 0.3 < figures["mean_phi"] < figures["core_phi"] < 0.7  # the wall loosens the packing
    profile = figures["radial_profile"]
    assert profile["phi"][0] < 0.3 and len(profile["phi"]) == len(profile["distance_from_wall"])
    assert (tmp_path / "plots" / "radial_profile.png").stat().st_size > 1000
    assert "angle_of_repose_deg" not in figures  # uniform source: no heap


def test_analyze_a_heap(tmp_path, monkeypatch, capsys):
    """From a small disc the spheres make a heap about the source: h(r) falls from the middle
    outwards and its flank is steep (56 degrees for 1500 spheres, seed 1; here 500)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "input").write_text("nx: 10\nny: 10\ndx: 120\ndy: 120\n")
    assert main(["deposit", "0.01", "1", "3", "0", "500", "1", "h", "--source", "disc:x=600,y=600,radius=5",
                 "--floor", "rough", "--pile", "h.npz", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["analyze", "h.npz", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    height = np.array(figures["height_profile"]["height"])
    assert height[:2].max() == height.max() and height[-1] < 0.4 * height.max()
    assert 40 < figures["angle_of_repose_deg"] < 65
    assert "radial_profile" not in figures  # no container
