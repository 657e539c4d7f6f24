"""Positions files (the original's format) and the project's pile files."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from sdbd.errors import ConfigError
from sdbd.packing import Packing
from sdbd.packing_files import (
    format_positions,
    load_pile,
    read_packing,
    read_positions,
    save_pile,
    write_positions,
)

DATA = Path(__file__).parent / "data"
SPHERES = DATA / "spheres_seed1_N1000.txt.gz"
SPIKY = DATA / "spiky3_seed1_N1000.txt.gz"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", [SPHERES.name, SPIKY.name])
def test_positions_round_trip_is_byte_identical(tmp_path, name):
    original = gzip.decompress((DATA / name).read_bytes())
    packing = read_positions(DATA / name, per_particle=1)
    write_positions(tmp_path / "positions", packing)
    assert (tmp_path / "positions").read_bytes() == original


def test_numbers_are_printed_as_ostream_precision_15():
    packing = Packing.uniform([[1251.06599531136, 0.1, 30.0]], [30.0], (3000.0, 3000.0))
    assert format_positions(packing) == "1251.06599531136 0.1 30 30\n"
    third = Packing.uniform([[1 / 3, 2e-7, 1e16 / 3]], [29.99], (3000.0, 3000.0))
    assert format_positions(third) == "0.333333333333333 2e-07 3.33333333333333e+15 29.99\n"


def test_gzip_and_plain_read_the_same(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_bytes(gzip.decompress(SPIKY.read_bytes()))
    a = read_positions(plain, per_particle=13)
    b = read_positions(SPIKY, per_particle=13)
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.radii, b.radii)
    assert a.n_particles == 1000 and a.n_spheres == 13000
    assert np.array_equal(a.particle, np.repeat(np.arange(1000), 13))
    assert a.box == (3000.0, 3000.0)


@pytest.mark.parametrize(
    "bad_line, expected",
    [
        ("1 2 3", "found 3"),
        ("1 2 3 4 5", "found 5"),
        ("1 2 x 30", "4 numbers"),
        ("1 2 nan 30", "finite"),
        ("1 2 3 0", "R > 0"),
        ("1 2 3 -30", "R > 0"),
    ],
)
def test_malformed_line_names_file_and_line(tmp_path, bad_line, expected):
    path = _write(tmp_path / "p.txt", "10 10 30 30\n\n20 20 30 30\n" + bad_line + "\n")
    with pytest.raises(ConfigError) as error:
        read_positions(path)
    message = str(error.value)
    assert str(path) in message and "line 4" in message and expected in message


def test_per_particle_must_divide(tmp_path):
    path = _write(tmp_path / "p.txt", "10 10 30 30\n100 10 30 30\n200 10 30 30\n")
    with pytest.raises(ConfigError, match="per-particle.*3 spheres"):
        read_positions(path, per_particle=2)
    with pytest.raises(ConfigError, match="per-particle"):
        read_positions(path, per_particle=0)
    assert read_positions(path, per_particle=3).n_particles == 1


def test_cell_must_hold_the_spheres(tmp_path):
    path = _write(tmp_path / "p.txt", "2500 10 30 30\n")
    with pytest.raises(ConfigError, match="cell"):
        read_positions(path, box=(1200.0, 1200.0))
    with pytest.raises(ConfigError, match="cell"):
        read_positions(path, box=(0.0, 1200.0))


def test_empty_file_is_an_empty_packing(tmp_path):
    packing = read_positions(_write(tmp_path / "p.txt", "\n"))
    assert packing.n_spheres == 0 and packing.n_particles == 0


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="readable"):
        read_packing(tmp_path / "nothing")


def test_pile_file_round_trip(tmp_path):
    packing = Packing(
        np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 36.0], [7.5, 8.5, 99.0]]),
        np.array([30.0, 29.5, 29.25]),
        np.array([-1, 0, 0]),
        (600.0, 1200.0),
    )
    metadata = {"shape": "spiky", "n": 3, "seed": 7, "dphi": 0.01}
    save_pile(tmp_path / "pile.npz", packing, metadata)
    loaded, meta = load_pile(tmp_path / "pile.npz")
    assert meta == metadata
    for name in ("centres", "radii", "particle"):
        assert np.array_equal(getattr(loaded, name), getattr(packing, name))
    assert loaded.box == packing.box
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pile.npz"]  # no temporary left


def test_pile_metadata_must_be_json(tmp_path):
    packing = Packing.uniform([[1.0, 2.0, 30.0]], [30.0], (600.0, 600.0))
    with pytest.raises(ConfigError, match="metadata"):
        save_pile(tmp_path / "pile.npz", packing, {"bad": object()})
    with pytest.raises(ConfigError, match="metadata"):
        save_pile(tmp_path / "pile.npz", packing, {"bad": float("nan")})


def test_foreign_npz_is_rejected(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.arange(3))
    with pytest.raises(ConfigError, match="pile file"):
        load_pile(tmp_path / "other.npz")


def test_read_packing_dispatches_on_content(tmp_path):
    packing = Packing.uniform(
        [[1.0, 2.0, 30.0], [61.0, 2.0, 30.0]], [30.0, 30.0], (600.0, 600.0), 2
    )
    save_pile(tmp_path / "pile.npz", packing, {})
    (tmp_path / "pile.bin").write_bytes((tmp_path / "pile.npz").read_bytes())
    for name in ("pile.npz", "pile.bin"):
        loaded = read_packing(tmp_path / name)
        assert loaded.box == (600.0, 600.0) and loaded.n_particles == 1
    assert read_packing(tmp_path / "pile.npz", per_particle=2, box=(600, 600)).n_particles == 1
    with pytest.raises(ConfigError, match="cell"):
        read_packing(tmp_path / "pile.npz", box=(3000.0, 3000.0))
    with pytest.raises(ConfigError, match="per-particle"):
        read_packing(tmp_path / "pile.npz", per_particle=1)
    spiky = read_packing(SPIKY, per_particle=13, box=(3000.0, 3000.0))
    assert spiky.n_particles == 1000


def test_read_packing_default_cell_is_the_input_file_here(tmp_path, monkeypatch):
    path = _write(tmp_path / "p.txt", "1000 10 30 30\n")
    monkeypatch.chdir(tmp_path)
    assert read_packing(path).box == (3000.0, 3000.0)
    (tmp_path / "input").write_text("nx: 10\nny: 20\ndx: 120\ndy: 120\n")
    assert read_packing(path).box == (1200.0, 2400.0)


@pytest.mark.slow  # 15-27 s (whole processes); the quick lane keeps under 3 min
def test_a_positions_file_read_without_per_particle_takes_the_count_of_its_state_file(tmp_path, tools, warm_numba):
    """``sdbd analyze positions/positionsTAG`` groups the spheres as ``details/stateTAG`` beside
    it says (the last run's line), and says so; without a state file it says what it assumed."""
    import json

    result = tools.run(["deposit", "0.01", "1", "3", "1", "25", "1", "t", "--quiet"], tmp_path)
    assert result.returncode == 0, result.stderr
    result = tools.run(["analyze", "positions/positionst", "--json"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["particles"] == 25
    assert "25 particles of 13 spheres, as details/statet says" in result.stderr
    explicit = tools.run(["analyze", "positions/positionst", "--json", "--per-particle", "13"], tmp_path)
    assert json.loads(explicit.stdout) == json.loads(result.stdout)
    # a second run of the same tag appends its line: the last one counts
    result = tools.run(["deposit", "0.01", "1", "3", "2", "10", "1", "t", "--quiet"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert len((tmp_path / "details" / "statet").read_text().splitlines()) == 2
    result = tools.run(["analyze", "positions/positionst", "--json"], tmp_path)
    assert json.loads(result.stdout)["particles"] == 10  # cubes n = 3: 26 spheres each
    (tmp_path / "lone").write_bytes((tmp_path / "positions" / "positionst").read_bytes())
    result = tools.run(["export", "lone", "--out", "lone.csv"], tmp_path)
    assert result.returncode == 0 and "one sphere per particle assumed" in result.stderr
    assert "260 particles" in result.stdout
