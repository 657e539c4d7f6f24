"""The original's `input` file (sdbd.config.read_input_file) and its defaults.

Expected values are those of the original's default input file (tests/data/reference_input, as
/work/shared/reference/README.md describes it: 25 x 25 cells of 120, nz 5000, zo -1000).
"""

from __future__ import annotations

import re

import pytest

from sdbd.config import Cell, InputFile, default_input, read_input_file
from sdbd.errors import ConfigError


def test_reference_input_parses(tools):
    parsed = read_input_file(tools.REFERENCE_INPUT)
    cell = parsed.cell
    assert (cell.nx, cell.ny, cell.nz) == (25, 25, 5000)
    assert (cell.dx, cell.dy, cell.dz) == (120, 120, 120)
    assert (cell.xo, cell.yo, cell.zo) == (0, 0, -1000)
    assert isinstance(cell.nx, int) and isinstance(cell.nz, int)
    assert (cell.lx, cell.ly) == (3000, 3000)
    assert parsed.count == 1000
    assert parsed.dphi == 0.01
    assert parsed.cms_prefix == "cms/cms"
    assert parsed.positions_prefix == "positions/positions"  # from the key spelt `positonsfile:`
    assert parsed.details_prefix == "details/state"


def test_defaults_are_the_reference_input(tmp_path, tools):
    """Without an input file the original's defaults apply: those of its default input file."""
    assert default_input(tmp_path) == read_input_file(tools.REFERENCE_INPUT)
    assert InputFile() == read_input_file(tools.REFERENCE_INPUT)


def test_default_input_reads_the_file_of_the_directory(tmp_path):
    (tmp_path / "input").write_text("nx: 10\n")
    assert default_input(tmp_path).cell.nx == 10


def test_omitted_keys_keep_their_defaults(tmp_path):
    (tmp_path / "input").write_text("\n  ny: 30  \n\nzo: -500\n")
    parsed = read_input_file(tmp_path / "input")
    assert parsed.cell.ny == 30 and parsed.cell.zo == -500
    assert parsed.cell.nx == 25 and parsed.cell.dx == 120 and parsed.count == 1000
    assert parsed.positions_prefix == "positions/positions"


def test_both_spellings_of_the_positions_key(tmp_path):
    for key in ("positonsfile", "positionsfile"):
        (tmp_path / "input").write_text(f"{key}: out/p\n")
        assert read_input_file(tmp_path / "input").positions_prefix == "out/p"


def test_windows_line_endings(tmp_path, tools):
    (tmp_path / "input").write_bytes(tools.REFERENCE_INPUT.read_bytes().replace(b"\n", b"\r\n"))
    assert read_input_file(tmp_path / "input") == read_input_file(tools.REFERENCE_INPUT)


def test_numbers_in_other_notation(tmp_path):
    (tmp_path / "input").write_text("nx: 2.5e1\ndx: 1.2e2\nphi: 1e-2\nN: 1000.0\n")
    parsed = read_input_file(tmp_path / "input")
    assert parsed.cell.nx == 25 and isinstance(parsed.cell.nx, int)
    assert parsed.cell.dx == 120 and parsed.dphi == 0.01 and parsed.count == 1000


BAD_LINES = [
    "colour: blue",  # unknown key
    "nx 25",  # no colon
    "nx:",  # missing value
    "dx:   ",  # missing value
    "dx: wide",  # not a number
    "phi: small",
    "nx: 2.5",  # not a whole number
    "nz: 10.5",
    "nx: 0",  # out of range
    "ny: -3",
    "dx: 0",
    "dy: -120",
    "dz: nan",
    "zo: inf",
]


@pytest.mark.parametrize("bad", BAD_LINES)
def test_error_names_the_file_and_line(tmp_path, tools, bad):
    lines = tools.REFERENCE_INPUT.read_text().splitlines()
    lines.append(bad)  # after every good line, so no later line overrides it
    path = tmp_path / "input"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as caught:
        read_input_file(path)
    message = str(caught.value)
    assert str(path) in message
    assert re.search(rf"\bline {len(lines)}\b", message), message
    assert "\n" not in message


def test_error_on_the_first_line(tmp_path):
    path = tmp_path / "input"
    path.write_text("foo: 1\nnx: 25\n")
    with pytest.raises(ConfigError, match=r"line 1\b"):
        read_input_file(path)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError) as caught:
        read_input_file(tmp_path / "nowhere")
    assert "nowhere" in str(caught.value)


def test_error_is_a_value_error_naming_parameter_value_and_rule():
    with pytest.raises(ValueError) as caught:
        Cell(nx=0)
    error = caught.value
    assert isinstance(error, ConfigError)
    assert error.parameter == "nx" and error.value == 0 and error.allowed
