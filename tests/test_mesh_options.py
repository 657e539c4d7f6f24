"""Mesh conversion options (`sdbd.mesh.MeshOptions`): read and checked in one place for the
command line, a sweep's mesh table and Python; no multisphere needed (nothing is converted)."""

from __future__ import annotations

import pytest

from sdbd.cli import build_parser
from sdbd.cli.deposit import mesh_options
from sdbd.errors import ConfigError
from sdbd.mesh import MeshOptions


def test_text_and_toml_numbers_read_as_the_command_line_reads_them():
    options = MeshOptions.parse(size="60", scale=None, spheres=8.0, precision="0.95", resolution="30", match_volume=False)
    assert options == MeshOptions(size=60.0, spheres=8, precision=0.95, resolution=30, match_volume=False)
    assert options.given() == {"size": 60.0, "spheres": 8, "precision": 0.95, "resolution": 30, "match_volume": False}
    assert MeshOptions().given() == {} and MeshOptions().text() == ""


def test_the_recorded_text_is_that_of_earlier_checkpoints_and_sweeps():
    """A checkpoint's shape id and a sweep's mesh_options column hold this text: a run resumed
    from a checkpoint written before MeshOptions existed must find its own."""
    options = MeshOptions.parse(size="60", spheres="8", match_volume=False)
    assert options.text() == "match_volume=False,size=60.0,spheres=8"
    assert MeshOptions.parse(scale="2", precision="0.95", resolution="30").text() == "precision=0.95,resolution=30,scale=2.0"


def test_the_deposit_and_shape_flags_give_the_same_options_as_a_sweep_table():
    parser = build_parser()
    flags = ["--size", "60", "--spheres", "8", "--no-volume-match"]
    deposit = parser.parse_args(["deposit", "0.01", "1", "3", "1", "10", "1", "t", "--mesh", "grain.stl", *flags])
    shape = parser.parse_args(["shape", "grain.stl", "--out", "grain.txt", *flags])
    table = MeshOptions.parse(size=60, spheres=8, match_volume=False)  # mesh = {size = 60, spheres = 8, ...}
    assert mesh_options(deposit) == mesh_options(shape) == table


@pytest.mark.parametrize(
    "make, parameter, allowed",
    [
        (lambda: MeshOptions.parse(spheres="2.5"), "spheres", "a whole number is allowed"),
        (lambda: MeshOptions.parse(size="big"), "size", "a number is allowed"),
        (lambda: MeshOptions(size=60, scale=2), "size", "either --size or --scale, not both"),
        (lambda: MeshOptions(size=0.0), "size", "a number > 0"),
        (lambda: MeshOptions(scale=float("inf")), "scale", "a number > 0"),
        (lambda: MeshOptions(spheres=0), "spheres", "a whole number > 0"),
        (lambda: MeshOptions(resolution=2.5), "resolution", "a whole number > 0"),
        (lambda: MeshOptions(min_radius=-1), "min-radius", "a whole number > 0"),
        (lambda: MeshOptions(cells=True), "cells", "a whole number > 0"),
        (lambda: MeshOptions(precision=1.5), "precision", "a number in (0, 1]"),
    ],
)
def test_bad_options_name_the_option(make, parameter, allowed):
    with pytest.raises(ConfigError) as error:
        make()
    assert (error.value.parameter, error.value.allowed) == (parameter, allowed)


def test_options_are_checked_before_the_mesh_is_read(tmp_path, monkeypatch, capsys):
    from sdbd.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["shape", "missing.stl", "--spheres", "0", "--out", "x.txt"]) == 2
    assert "spheres: 0 is not allowed; a whole number > 0" in capsys.readouterr().err
    assert main(["deposit", "0.01", "1", "3", "1", "10", "1", "t", "--spheres", "4"]) == 2
    assert "spheres: 'without --mesh'" in capsys.readouterr().err
