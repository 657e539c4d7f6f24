"""Exports, each read back by an independent reader: meshio for VTK, small parsers here."""

from __future__ import annotations

import argparse
import base64
import csv
import gzip
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest

from sdbd.cli import export as export_cli
from sdbd.errors import ConfigError
from sdbd.export import SUFFIXES, export
from sdbd.packing import Packing
from sdbd.packing_files import load_pile, read_positions

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def packing() -> Packing:
    """The first 100 spiky particles of the reference, plus one fixed boundary sphere (id -1)."""
    spiky = read_positions(DATA / "spiky3_seed1_N1000.txt.gz", per_particle=13)
    k = 1300
    return Packing(
        np.vstack([[[1.0, 1.0, 1.0 / 3.0]], spiky.centres[:k]]),
        np.concatenate([[30.0], spiky.radii[:k]]),
        np.concatenate([[-1], spiky.particle[:k]]),
        (3000.0, 2999.5),
    )


def assert_same(packing: Packing, centres, radii, particle) -> None:
    assert np.array_equal(np.asarray(centres, dtype=float), packing.centres)
    assert np.array_equal(np.asarray(radii, dtype=float), packing.radii)
    assert np.array_equal(np.asarray(particle, dtype=np.int64), packing.particle)


def read_xyz(path: Path):
    lines = path.read_text().splitlines()
    n = int(lines[0])
    info = dict(item.split("=", 1) for item in shlex.split(lines[1]))
    assert info["Properties"] == "species:S:1:pos:R:3:radius:R:1:particle:I:1"
    assert info["pbc"] == "T T F"
    lattice = np.array(info["Lattice"].split(), dtype=float).reshape(3, 3)
    rows = [line.split() for line in lines[2:]]
    assert len(rows) == n and {row[0] for row in rows} == {"X"}
    table = np.array([row[1:5] for row in rows], dtype=float)
    return lattice, table[:, :3], table[:, 3], [int(row[5]) for row in rows]


def read_lammps(path: Path):
    lines = path.read_text().splitlines()
    header, atoms, section = {}, [], None
    for line in lines[1:]:
        text = line.split("#")[0].strip()
        if not text:
            continue
        if text in ("Atoms", "Masses"):
            section = text
            if text == "Atoms":
                assert line.split("#")[1].split() == ["hybrid", "sphere", "molecular"]
            continue
        if section is None:
            words = text.split()
            if words[-1] == "atoms":
                header["atoms"] = int(words[0])
            elif words[-1].endswith("hi"):
                header[words[-2][0]] = (float(words[0]), float(words[1]))
        elif section == "Atoms":
            atoms.append(text.split())
    assert len(atoms) == header["atoms"]
    # atom_style hybrid sphere molecular: atom-ID atom-type x y z diameter density molecule-ID
    ids = [int(a[0]) for a in atoms]
    assert ids == list(range(1, len(atoms) + 1)) and all(len(a) == 8 for a in atoms)
    table = np.array([a[2:7] for a in atoms], dtype=float)
    molecule = np.array([int(a[7]) for a in atoms])
    return header, table[:, :3], table[:, 3] / 2.0, molecule - 1


def read_vtp(path: Path) -> dict[str, np.ndarray]:
    arrays = {}
    for element in ET.parse(path).getroot().iter("DataArray"):
        assert element.get("format") == "binary"
        raw = base64.b64decode(element.text)
        size = int(np.frombuffer(raw[:8], "<u8")[0])
        dtype = {"Float64": "<f8", "Int64": "<i8"}[element.get("type")]
        values = np.frombuffer(raw[8 : 8 + size], dtype)
        arrays[element.get("Name")] = values.reshape(-1, int(element.get("NumberOfComponents")))
    return arrays


@pytest.mark.parametrize("suffix", [".vtu", ".vtk"])
def test_vtk_by_meshio(tmp_path, packing, suffix):
    export(packing, tmp_path / f"pile{suffix}")
    mesh = meshio.read(tmp_path / f"pile{suffix}")
    assert_same(packing, mesh.points, mesh.point_data["radius"], mesh.point_data["particle"])
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == packing.n_spheres


def test_vtp(tmp_path, packing):
    export(packing, tmp_path / "pile.vtp")
    arrays = read_vtp(tmp_path / "pile.vtp")
    assert_same(packing, arrays["Points"], arrays["radius"][:, 0], arrays["particle"][:, 0])
    assert np.array_equal(arrays["connectivity"][:, 0], np.arange(packing.n_spheres))
    assert np.array_equal(arrays["offsets"][:, 0], np.arange(1, packing.n_spheres + 1))


def test_extended_xyz(tmp_path, packing):
    export(packing, tmp_path / "pile.xyz")
    lattice, centres, radii, particle = read_xyz(tmp_path / "pile.xyz")
    assert_same(packing, centres, radii, particle)
    assert np.diag(lattice)[:2].tolist() == [3000.0, 2999.5]
    assert lattice[2, 2] >= (packing.centres[:, 2] + packing.radii).max()
    assert np.count_nonzero(lattice - np.diag(np.diag(lattice))) == 0


def test_lammps_data(tmp_path, packing):
    export(packing, tmp_path / "pile.data")
    header, centres, radii, particle = read_lammps(tmp_path / "pile.data")
    assert_same(packing, centres, radii, particle)
    assert header["x"] == (0.0, 3000.0) and header["y"] == (0.0, 2999.5)
    z_low, z_high = header["z"]
    assert z_low <= packing.centres[:, 2].min() and z_high >= packing.centres[:, 2].max()


def test_csv(tmp_path, packing):
    export(packing, tmp_path / "pile.csv")
    with open(tmp_path / "pile.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["x", "y", "z", "radius", "particle"]
    table = np.array([row[:4] for row in rows[1:]], dtype=float)
    assert_same(packing, table[:, :3], table[:, 3], [int(row[4]) for row in rows[1:]])


def test_pile_file(tmp_path, packing):
    export(packing, tmp_path / "pile.npz")
    loaded, metadata = load_pile(tmp_path / "pile.npz")
    assert_same(packing, loaded.centres, loaded.radii, loaded.particle)
    assert loaded.box == packing.box and isinstance(metadata, dict)


def test_positions_by_explicit_format(tmp_path):
    spheres = read_positions(DATA / "spheres_seed1_N1000.txt.gz")
    export(spheres, tmp_path / "out.txt", format="positions")
    original = gzip.decompress((DATA / "spheres_seed1_N1000.txt.gz").read_bytes())
    assert (tmp_path / "out.txt").read_bytes() == original


@pytest.mark.parametrize("name", ["pile.txt", "pile", "pile.vtkx"])
def test_unknown_suffix_lists_the_allowed_ones(tmp_path, packing, name):
    with pytest.raises(ConfigError) as error:
        export(packing, tmp_path / name)
    assert all(suffix in str(error.value) for suffix in SUFFIXES)
    assert not any(tmp_path.iterdir())


def test_unknown_format(tmp_path, packing):
    with pytest.raises(ConfigError, match="format"):
        export(packing, tmp_path / "pile.xyz", format="pdb")


def test_every_export_is_written_atomically(tmp_path, packing):
    for suffix in SUFFIXES:
        export(packing, tmp_path / "new" / f"pile{suffix}")
    names = sorted(p.name for p in (tmp_path / "new").iterdir())
    assert names == sorted(f"pile{s}" for s in SUFFIXES)


def test_cli_export(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="sdbd")
    export_cli.add_parser(parser.add_subparsers(dest="command"))
    source = str(DATA / "spiky3_seed1_N1000.txt.gz")
    args = parser.parse_args(
        ["export", source, "--per-particle", "13", "--out", str(tmp_path / "pile.xyz")]
    )
    assert export_cli.run(args) == 0
    assert "13000 spheres, 1000 particles" in capsys.readouterr().out
    _, _, _, particle = read_xyz(tmp_path / "pile.xyz")
    assert particle[-1] == 999
    args = parser.parse_args(
        ["export", source, "--out", str(tmp_path / "p"), "--format", "positions"]
    )
    assert export_cli.run(args) == 0
    assert (tmp_path / "p").read_bytes() == gzip.decompress(Path(source).read_bytes())
