"""Containers, rough floors and sources on every face of the engine: ``sdbd deposit
--container/--floor/--source`` (outputs with the fixed spheres first, the pile file's ``fixed``
count, checkpoints and resume), and the sweep's keys."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from sdbd.app.cli import main
from sdbd.errors import ConfigError
from sdbd.packing_files import load_pile
from sdbd.sweep.spec import expand as load_spec

SMALL_INPUT = "nx: 8\nny: 8\ndx: 120\ndy: 120\n"  # a 960 x 960 cell
ARGS = ["0.01", "3", "3", "0", "60", "1", "t", "--container", "cylinder:diameter=500", "--floor", "rough",
        "--source", "disc:x=480,y=480,radius=100", "--quiet"]


def deposit(directory, monkeypatch, capsys, *args) -> tuple[int, str]:
    monkeypatch.chdir(directory)
    (directory / "input").write_text(SMALL_INPUT)
    code = main(["deposit", *[str(a) for a in args]])
    return code, capsys.readouterr().err


def positions(directory) -> np.ndarray:
    return np.loadtxt((directory / "positions" / "positionst").read_text().splitlines(), ndmin=2)


def test_deposit_writes_the_fixed_spheres_first(tmp_path, monkeypatch, capsys):
    code, err = deposit(tmp_path, monkeypatch, capsys, *ARGS, "--pile", "pile.npz")
    assert code == 0, err
    packing, metadata = load_pile(tmp_path / "pile.npz")
    fixed = metadata["fixed"]
    assert fixed == metadata["fixed_parts"]["walls"] + metadata["fixed_parts"]["floor"]
    assert metadata["container"] == "cylinder:diameter=500.0" and metadata["floor"] == "rough"
    assert metadata["source"] == "disc:x=480.0,y=480.0,radius=100.0"
    assert np.all(packing.particle[:fixed] == -1) and np.all(packing.particle[fixed:] >= 0)
    assert packing.n_particles == 60
    written = positions(tmp_path)
    assert len(written) == fixed + 60
    walls = metadata["fixed_parts"]["walls"]
    rho = np.hypot(written[:walls, 0] - 480, written[:walls, 1] - 480)
    assert np.allclose(rho, 250 + 30)  # the wall ring, first in the file
    assert np.all(written[walls:fixed, 2] == 30) and np.all(np.hypot(written[walls:fixed, 0] - 480, written[walls:fixed, 1] - 480) <= 220)
    # the cms height is the particles': the walls (up to z ~ 900) would make it theirs
    particles = written[fixed:]
    height = 2 * np.sum(particles[:, 3] ** 3 * particles[:, 2]) / np.sum(particles[:, 3] ** 3)
    assert float((tmp_path / "cms" / "cmst").read_text().split()[-1]) == pytest.approx(height, rel=1e-12)


def test_resume_is_byte_identical_and_keeps_the_surroundings(tmp_path, monkeypatch, capsys):
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    whole.mkdir(), parts.mkdir()
    assert deposit(whole, monkeypatch, capsys, *ARGS)[0] == 0
    code, err = deposit(parts, monkeypatch, capsys, *ARGS, "--checkpoint", "ck.npz", "--every", "25")
    assert code == 0, err
    shutil.rmtree(parts / "positions")
    code, err = deposit(parts, monkeypatch, capsys, *ARGS, "--checkpoint", "ck.npz", "--every", "25", "--resume")
    assert code == 0, err
    assert (parts / "positions" / "positionst").read_bytes() == (whole / "positions" / "positionst").read_bytes()
    # the same checkpoint with another floor, source or container is refused, naming it
    for key, other in (("--floor", "rough:spacing=61"), ("--source", "uniform"), ("--container", "box:lx=500,ly=500")):
        changed = list(ARGS)
        if key in changed:
            changed[changed.index(key) + 1] = other
        code, err = deposit(parts, monkeypatch, capsys, *changed, "--checkpoint", "ck.npz", "--resume")
        assert code == 2 and "checkpoint" in err and key.strip("-") in err, err


@pytest.mark.parametrize("option, value, named", [
    ("--container", "cylinder:diameter=950", "container"),
    ("--container", "cone:diameter=100", "container"),
    ("--floor", "rough:size=3", "floor rough"),
    ("--source", "point:x=2000,y=10", "source"),
    ("--source", "point:x=100,y=100", "source"),  # outside the container
])
def test_bad_options_are_one_line(tmp_path, monkeypatch, capsys, option, value, named):
    args = ["0.01", "3", "3", "0", "10", "1", "t", "--container", "cylinder:diameter=500", option, value, "--quiet"]
    code, err = deposit(tmp_path, monkeypatch, capsys, *args)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and named in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "positions").exists()


def test_overflow_writes_what_settled(tmp_path, monkeypatch, capsys):
    args = ["0.01", "3", "3", "0", "300", "1", "t", "--container", "cylinder:diameter=200,height=300", "--quiet"]
    code, err = deposit(tmp_path, monkeypatch, capsys, *args)
    assert code == 2 and "larger height" in err and "Traceback" not in err
    written = positions(tmp_path)
    assert 0 < len(written) < 300 + 1000


def test_sweep_keys(tmp_path):
    spec = {"grid": {"shape": "sphere", "count": 20, "cell": 960, "container": ["cylinder:diameter=500", "box:lx=400,ly=300"],
                     "floor": "rough", "source": "uniform", "seed": 1}}
    cases = list(load_spec(spec, tmp_path))
    assert [c.config.container.kind for c in cases] == ["cylinder", "box"]
    assert all(c.config.floor.kind == "rough" and c.config.source is None for c in cases)
    assert cases[0].parameters["container"] == "cylinder:diameter=500.0" and "source" not in cases[0].parameters
    assert cases[0].folder != cases[1].folder and "cylinder" in cases[0].folder
    plain = next(iter(load_spec({"grid": {"shape": "sphere", "count": 20, "cell": 960, "seed": 1}}, tmp_path)))
    assert "container" not in plain.identity  # earlier cases keep their identity
    with pytest.raises(ConfigError) as raised:
        load_spec({"grid": {"shape": "sphere", "container": "cylinder:diameter=5000"}}, tmp_path)
    assert raised.value.parameter == "grid.container" and "smaller than the cell" in str(raised.value)
