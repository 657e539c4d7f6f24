"""``sdbd deposit DPHI SEED N PARTICLE COUNT REDROP TAG``: the original program's command line.

Expected values come from the original's own output files (tests/data), its documentation
(/work/shared/spec/code-description.txt) or are recomputed here from the written files; never from
the engine itself.
"""

from __future__ import annotations

import math
import re
import shutil
import signal
import time

import numpy as np
import pytest

from sdbd.cli import main

from . import naive

STATE_1000 = "  Number of complex particles:  1000  Number of intersections  0\n"


def deposit(tmp_path, monkeypatch, capsys, *args) -> tuple[int, str, str]:
    """``sdbd deposit ARGS`` in-process in ``tmp_path``; (exit code, stdout, stderr)."""
    monkeypatch.chdir(tmp_path)
    code = main(["deposit", *[str(a) for a in args]])
    out, err = capsys.readouterr()
    return code, out, err


def read_outputs(directory, tag: str) -> dict[str, bytes]:
    return {
        name: (directory / name / f"{stem}{tag}").read_bytes()
        for name, stem in (("positions", "positions"), ("details", "state"), ("cms", "cms"))
    }


# ---- whole runs against the original's files ------------------------------------------------------


@pytest.fixture(scope="module")
def spheres_run(tmp_path_factory, warm_numba, tools):
    directory = tmp_path_factory.mktemp("spheres")
    result = tools.run(["deposit", "0.01", "1", "1", "0", "1000", "1", "t"], directory)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    return directory


@pytest.fixture(scope="module")
def spiky_run(tmp_path_factory, warm_numba, tools):
    directory = tmp_path_factory.mktemp("spiky")
    result = tools.run(["deposit", "0.01", "1", "3", "1", "1000", "1", "t"], directory)
    assert result.returncode == 0, result.stderr
    return directory


def test_output_files_and_folders_are_created(spheres_run):
    for relative in ("positions/positionst", "details/statet", "cms/cmst"):
        assert (spheres_run / relative).is_file(), relative


def test_spheres_whole_run_reproduces_the_original(spheres_run, tools):
    mine = tools.load_positions(spheres_run / "positions" / "positionst")
    theirs = tools.load_positions(tools.SPHERES_1000)
    assert theirs.shape == (1000, 4)
    assert mine.shape == theirs.shape
    assert np.all(mine[:, 3] == 30.0)
    assert np.all((mine[:, :2] >= 0) & (mine[:, :2] < 3000))
    deviation = tools.min_image_deviation(mine, theirs)
    bad = np.flatnonzero(deviation > 1e-6)
    assert bad.size == 0, f"{bad.size} spheres off, first {bad[:5]}, max {deviation.max():.3g}"


def test_spheres_cms_line_is_twice_the_weighted_mean_height(spheres_run, tools):
    lines = (spheres_run / "cms" / "cmst").read_text().splitlines()
    assert len(lines) == 1
    positions = tools.load_positions(spheres_run / "positions" / "positionst")
    assert float(lines[0]) == pytest.approx(tools.filling_height(positions), rel=1e-12)
    # and the original's own figure (README: H = 62.89 for spheres, seed 1)
    assert float(lines[0]) == pytest.approx(62.89, abs=0.01)


def test_spheres_state_line_is_the_originals(spheres_run):
    assert (spheres_run / "details" / "statet").read_text() == STATE_1000


def test_spiky_whole_run_agrees_with_the_original_for_a_long_prefix(spiky_run, tools):
    mine = tools.load_positions(spiky_run / "positions" / "positionst")
    theirs = tools.load_positions(tools.SPIKY_1000)
    assert mine.shape == theirs.shape == (13000, 4)
    per_particle = tools.min_image_deviation(mine, theirs).reshape(1000, 13).max(axis=1)
    off = np.flatnonzero(per_particle > 1e-6)
    prefix = int(off[0]) if off.size else 1000
    print(f"\nspiky n=3, seed 1: first {prefix} particles within 1e-6 of the original")
    assert prefix >= 250
    # the agreeing particles carry the original's radii too
    assert np.allclose(mine[: 13 * prefix, 3], theirs[: 13 * prefix, 3], rtol=0, atol=1e-12)


def test_spiky_state_and_cms_lines(spiky_run, tools):
    assert (spiky_run / "details" / "statet").read_text() == STATE_1000
    cms = (spiky_run / "cms" / "cmst").read_text().splitlines()
    assert len(cms) == 1
    positions = tools.load_positions(spiky_run / "positions" / "positionst")
    assert float(cms[0]) == pytest.approx(tools.filling_height(positions), rel=1e-12)


# ---- command line and input file ------------------------------------------------------------------


@pytest.mark.parametrize(
    "particle, n, spheres",
    [("0", "3", 1), ("1", "2", 7), ("1", "3", 13), ("2", "3", 26), ("2", "5", 98)],
)
def test_particle_codes_and_sizes(tmp_path, monkeypatch, capsys, particle, n, spheres, tools):
    """Spheres per particle as the documentation defines them: spiky 6n - 5, cube n^3 - (n-2)^3."""
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "5", n, particle, "4", "1", "p")
    assert code == 0, err
    positions = tools.load_positions(tmp_path / "positions" / "positionsp")
    assert positions.shape == (4 * spheres, 4)
    radius = positions[:, 3]
    if particle == "0":
        assert np.all(radius == 30.0)
    else:  # jittered: R = 29.994 - 0.006 u, u in [0, 1)
        assert np.all((radius > 29.988) & (radius <= 29.994))


def test_positions_overwritten_state_and_cms_appended(tmp_path, monkeypatch, capsys):
    args = ("0.01", "3", "3", "1", "15", "1", "again")
    assert deposit(tmp_path, monkeypatch, capsys, *args)[0] == 0
    first = read_outputs(tmp_path, "again")
    assert deposit(tmp_path, monkeypatch, capsys, *args)[0] == 0
    second = read_outputs(tmp_path, "again")
    assert second["positions"] == first["positions"]
    assert len(first["positions"].decode().splitlines()) == 15 * 13
    for name in ("details", "cms"):
        lines = second[name].decode().splitlines()
        assert len(lines) == 2
        assert lines[0] == lines[1] == first[name].decode().strip("\n")
    assert second["details"].decode().splitlines()[0] == (
        "  Number of complex particles:  15  Number of intersections  0"
    )


def test_reference_input_file_is_the_default(tmp_path, monkeypatch, capsys, tools):
    """With the original's default input file the run is the run without one."""
    args = ("0.01", "1", "3", "1", "30", "1", "d")
    plain = tmp_path / "plain"
    plain.mkdir()
    assert deposit(plain, monkeypatch, capsys, *args)[0] == 0
    with_input = tmp_path / "with_input"
    with_input.mkdir()
    shutil.copy(tools.REFERENCE_INPUT, with_input / "input")
    assert deposit(with_input, monkeypatch, capsys, *args)[0] == 0
    assert read_outputs(with_input, "d") == read_outputs(plain, "d")


def test_command_line_overrides_n_and_phi_of_the_input_file(tmp_path, monkeypatch, capsys, tools):
    args = ("0.01", "1", "3", "1", "12", "1", "o")
    plain = tmp_path / "plain"
    plain.mkdir()
    assert deposit(plain, monkeypatch, capsys, *args)[0] == 0
    other = tmp_path / "other"
    other.mkdir()
    (other / "input").write_text("N: 3\nphi: 0.5\n")
    assert deposit(other, monkeypatch, capsys, *args)[0] == 0
    assert read_outputs(other, "o")["positions"] == read_outputs(plain, "o")["positions"]
    assert len(tools.load_positions(other / "positions" / "positionso")) == 12 * 13


def test_input_file_sets_the_cell(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "input").write_text("nx: 10\nny: 8\ndx: 120\ndy: 120\n")
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "2", "1", "0", "300", "1", "cell")
    assert code == 0, err
    positions = tools.load_positions(tmp_path / "positions" / "positionscell")
    assert len(positions) == 300
    assert np.all((positions[:, 0] >= 0) & (positions[:, 0] < 1200))
    assert np.all((positions[:, 1] >= 0) & (positions[:, 1] < 960))
    assert positions[:, 0].max() > 1000  # the whole 1200-wide cell is used, not 960 x 960
    # 300 spheres of radius 30 on 1200 x 960 cannot all lie on the floor: the pile is a real pile
    assert positions[:, 2].max() > 30 + 1


@pytest.mark.parametrize("key", ["positonsfile", "positionsfile"])
def test_input_file_prefixes_are_honoured(tmp_path, monkeypatch, capsys, key, tools):
    """The original's key spelling ``positonsfile:`` (and the correct one) name the positions file."""
    text = tools.REFERENCE_INPUT.read_text()
    text = text.replace("cmsfile: cms/cms", "cmsfile: out/height_")
    text = text.replace("positonsfile: positions/positions", f"{key}: out/pos_")
    text = text.replace("detailsfile: details/state", "detailsfile: det/s_")
    assert "out/pos_" in text and "out/height_" in text and "det/s_" in text
    (tmp_path / "input").write_text(text)
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "1", "3", "1", "5", "1", "X")
    assert code == 0, err
    assert len(tools.load_positions(tmp_path / "out" / "pos_X")) == 5 * 13
    assert (tmp_path / "out" / "height_X").read_text().count("\n") == 1
    assert (tmp_path / "det" / "s_X").read_text() == (
        "  Number of complex particles:  5  Number of intersections  0\n"
    )
    for default in ("positions", "cms", "details"):
        assert not (tmp_path / default).exists()


def test_custom_cluster_file(tmp_path, monkeypatch, capsys, tools):
    """A two-sphere dumbbell: every particle keeps its template's sphere distance and radii."""
    (tmp_path / "dumbbell.txt").write_text("# x y z R\n0 0 0 30\n\n50 0 0 20   # second\n")
    code, _, err = deposit(
        tmp_path, monkeypatch, capsys, "0.01", "1", "3", "1", "40", "1", "db", "--custom", "dumbbell.txt"
    )
    assert code == 0, err
    positions = tools.load_positions(tmp_path / "positions" / "positionsdb")
    assert positions.shape == (80, 4)
    assert np.all(positions[0::2, 3] == 30.0) and np.all(positions[1::2, 3] == 20.0)
    delta = naive.minimum_image(positions[1::2, :3] - positions[0::2, :3], (3000.0, 3000.0))
    assert np.allclose(np.linalg.norm(delta, axis=1), 50.0, rtol=0, atol=1e-9)
    assert np.all(positions[:, 2] >= positions[:, 3] - 1e-9)  # nothing below the floor


# ---- bad input: one clear line, exit code 2, no traceback -----------------------------------------

GOOD = ["0.01", "1", "3", "1", "10", "1", "bad"]  # DPHI SEED N PARTICLE COUNT REDROP TAG
POSITION = {"dphi": 0, "seed": 1, "n": 2, "particle": 3, "count": 4, "redrop": 5}

BAD_ARGUMENTS = [
    ("particle", "7"),
    ("particle", "-1"),
    ("particle", "x"),
    ("n", "0"),
    ("n", "-2"),
    ("n", "2.5"),
    ("dphi", "abc"),
    ("dphi", "0"),
    ("dphi", "-0.01"),
    ("dphi", repr(math.pi / 2)),
    ("dphi", "2"),
    ("dphi", "nan"),
    ("seed", "x"),
    ("seed", "-1"),
    ("count", "0"),
    ("count", "-5"),
    ("count", "ten"),
    ("count", "2.5"),
    ("redrop", "2"),
    ("redrop", "-1"),
    ("redrop", "yes"),
]


@pytest.mark.parametrize("name, value", BAD_ARGUMENTS, ids=[f"{n}={v}" for n, v in BAD_ARGUMENTS])
def test_bad_argument_names_the_parameter(tmp_path, monkeypatch, capsys, name, value, tools):
    args = list(GOOD)
    args[POSITION[name]] = value
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *args)
    assert code == 2
    line = tools.assert_clean_error(err)
    assert line.startswith(f"sdbd deposit: error: {name}:"), line
    assert not (tmp_path / "positions").exists()


def test_cube_needs_n_at_least_2(tmp_path, monkeypatch, capsys, tools):
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "1", "1", "2", "10", "1", "bad")
    assert code == 2
    assert tools.assert_clean_error(err).startswith("sdbd deposit: error: n:")


@pytest.mark.parametrize("n, particle", [("3", "1"), ("5", "2")], ids=["spiky3", "cube5"])
def test_cell_too_small_for_the_particle(tmp_path, monkeypatch, capsys, n, particle, tools):
    (tmp_path / "input").write_text("nx: 2\nny: 2\ndx: 120\ndy: 120\n")
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "1", n, particle, "10", "1", "bad")
    assert code == 2
    tools.assert_clean_error(err, "cell", "input")


def test_cell_too_small_in_one_direction(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "input").write_text("nx: 2\ndx: 120\n")  # 240 x 3000
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "1", "3", "1", "10", "1", "bad")
    assert code == 2
    tools.assert_clean_error(err, "cell", "input")


def _input_with(line: str, tools) -> tuple[str, int]:
    """The reference input file with ``line`` appended (after its own ``nx``, so it is not
    overridden); (text, the line number of ``line``)."""
    lines = tools.REFERENCE_INPUT.read_text().splitlines()
    lines.append(line)
    return "\n".join(lines) + "\n", len(lines)


@pytest.mark.parametrize(
    "line", ["colour: blue", "nx:", "dx: wide", "nx: 2.5", "nx 25", "phi: small", "nx: 0", "dy: -120"]
)
def test_malformed_input_file_names_the_line(tmp_path, monkeypatch, capsys, line, tools):
    text, number = _input_with(line, tools)
    (tmp_path / "input").write_text(text)
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *GOOD)
    assert code == 2
    tools.assert_clean_error(err, "input", f"line {number}")


@pytest.mark.parametrize(
    "text, where",
    [
        ("0 0 0 30\n60 0 0 -5\n", "line 2"),
        ("0 0 0 30\n60 0 0 0\n", "line 2"),
        ("0 0 0 30\n# comment\n40 0 0 30\n", "line"),  # overlapping spheres (lines 1 and 3)
        ("0 0 0 30\n60 0 0 30\n120 0 0\n", "line 3"),
        ("0 0 0 30\n60 0 zero 30\n", "line 2"),
        ("# nothing\n\n", ""),
    ],
    ids=["negative-radius", "zero-radius", "overlap", "three-numbers", "not-a-number", "empty"],
)
def test_invalid_custom_cluster_file(tmp_path, monkeypatch, capsys, text, where, tools):
    (tmp_path / "cluster.txt").write_text(text)
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *GOOD, "--custom", "cluster.txt")
    assert code == 2
    line = tools.assert_clean_error(err, "cluster.txt", where)
    if "40 0 0 30" in text:
        assert re.search(r"\b1\b\D+\b3\b", line) and "overlap" in line, line


def test_missing_custom_cluster_file(tmp_path, monkeypatch, capsys, tools):
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *GOOD, "--custom", "nowhere.txt")
    assert code == 2
    tools.assert_clean_error(err, "nowhere.txt")


def test_unwritable_output_is_refused_before_the_run(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "blocker").write_text("a file, not a folder\n")
    (tmp_path / "input").write_text("positonsfile: blocker/positions\n")
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *GOOD)
    assert code == 2
    tools.assert_clean_error(err, "blocker/positions")
    assert not (tmp_path / "details").exists() and not (tmp_path / "cms").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["deposit", "0.01", "1", "3", "7", "10", "1", "bad"],
        ["deposit", "0.01", "1", "3", "1", "0", "1", "bad"],
        ["deposit", "1.6", "1", "3", "1", "10", "1", "bad"],
    ],
    ids=["particle", "count", "dphi"],
)
def test_console_script_bad_input_exit_code_and_no_traceback(tmp_path, args, tools):
    result = tools.run(args, tmp_path)
    assert result.returncode == 2
    tools.assert_clean_error(result.stderr, "error")
    assert result.stdout == ""


def test_console_script_bad_input_file(tmp_path, tools):
    (tmp_path / "input").write_text("nx: 25\nny 25\n")
    result = tools.run(["deposit", *GOOD], tmp_path)
    assert result.returncode == 2
    tools.assert_clean_error(result.stderr, "input", "line 2")


# ---- a failing run leaves earlier output alone ----------------------------------------------------

FAILURES = {
    "redrop": (["0.01", "1", "3", "1", "10", "2", "keep"], None, None),
    "particle": (["0.01", "1", "3", "7", "10", "1", "keep"], None, None),
    "count": (["0.01", "1", "3", "1", "0", "1", "keep"], None, None),
    "input-file": (["0.01", "1", "3", "1", "10", "1", "keep"], "nx: many\n", None),
    "small-cell": (["0.01", "1", "3", "1", "10", "1", "keep"], "nx: 2\nny: 2\n", None),
    "custom": (["0.01", "1", "3", "1", "10", "1", "keep", "--custom", "c.txt"], None, "0 0 0 -1\n"),
    "resume": (["0.01", "1", "3", "1", "10", "1", "keep", "--resume"], None, None),
}


@pytest.mark.parametrize("case", list(FAILURES))
def test_failing_run_keeps_the_earlier_output(tmp_path, monkeypatch, capsys, case, tools):
    code, _, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "1", "3", "1", "8", "1", "keep")
    assert code == 0, err
    before = read_outputs(tmp_path, "keep")
    assert len(before["positions"].decode().splitlines()) == 8 * 13
    args, input_text, custom_text = FAILURES[case]
    if input_text is not None:
        (tmp_path / "input").write_text(input_text)
    if custom_text is not None:
        (tmp_path / "c.txt").write_text(custom_text)
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *args)
    assert code == 2
    tools.assert_clean_error(err)
    assert read_outputs(tmp_path, "keep") == before


# ---- Ctrl-C -------------------------------------------------------------------------------------


@pytest.mark.slow
def test_ctrl_c_writes_the_particles_settled_so_far(tmp_path, warm_numba, tools):
    # long enough to be running a second after the first checkpoint (the kernels settle 20 000 of
    # these in under 2 s)
    process = tools.popen(["deposit", "0.01", "1", "3", "1", "100000", "1", "c", "--checkpoint", "ck.npz"], tmp_path)
    try:
        deadline = time.monotonic() + 120  # the first checkpoint (100 particles): the run has begun
        while not (tmp_path / "ck.npz").exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        assert process.poll() is None, "the run ended before it could be interrupted"
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    text = (tmp_path / "positions" / "positionsc").read_text()
    lines = text.splitlines()
    assert len(lines) > 0 and len(lines) % 13 == 0
    assert len(lines) < 100000 * 13
    for number, line in enumerate(lines, start=1):
        fields = line.split()
        assert len(fields) == 4, f"line {number}: {line!r}"
        assert all(math.isfinite(float(v)) for v in fields), f"line {number}: {line!r}"
    positions = tools.load_positions(tmp_path / "positions" / "positionsc")
    assert np.all(positions[:, 3] > 0) and np.all(positions[:, 2] >= positions[:, 3] - 1e-6)
    particles = len(lines) // 13
    print(f"\ninterrupted after {particles} particles")
    state = (tmp_path / "details" / "statec").read_text()
    assert state == f"  Number of complex particles:  {particles}  Number of intersections  0\n"
    cms = (tmp_path / "cms" / "cmsc").read_text().splitlines()
    assert len(cms) == 1 and float(cms[0]) == pytest.approx(tools.filling_height(positions), rel=1e-12)


@pytest.mark.slow  # a deposition on a boundary
def test_boundary_spheres_come_first_and_carry_the_pile(tmp_path, warm_numba, tools):
    """--boundary: fixed spheres placed before deposition (here a row of floor spheres along
    y = 1500); they are written first, unchanged, and spheres dropped on them roll off them."""
    row = [(x, 1500.0, 30.0, 30.0) for x in np.arange(30.0, 3000.0, 60.0)]
    (tmp_path / "floor.txt").write_text("".join(f"{x:.15g} {y:.15g} {z:.15g} {r:.15g}\n" for x, y, z, r in row))
    result = tools.run(["deposit", "0.01", "3", "1", "0", "400", "1", "b", "--boundary", "floor.txt"], tmp_path)
    assert result.returncode == 0, result.stderr
    positions = tools.load_positions(tmp_path / "positions" / "positionsb")
    assert len(positions) == len(row) + 400
    assert np.array_equal(positions[: len(row)], np.array(row))
    dropped = positions[len(row) :]
    on_floor = dropped[dropped[:, 2] < 30 + 1e-9]
    delta = naive.minimum_image(on_floor[:, None, :3] - np.array(row)[None, :, :3], (3000.0, 3000.0))
    nearest = np.linalg.norm(delta, axis=-1).min(axis=1)
    assert nearest.min() > 60 - 1e-6  # nothing passes through the row
    assert np.count_nonzero(nearest < 60 + 1e-6) > 10  # some rolled off it, touching it


def test_the_pile_file_alone(tmp_path, monkeypatch, capsys):
    """``--pile FILE --no-positions`` writes the pile file, the state and cms lines, and no
    positions text; the pile file holds the spheres of the positions file of the same run."""
    from sdbd.packing_files import load_pile

    args = ("0.01", "4", "3", "0", "120", "1")
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *args, "text", "--quiet")
    assert code == 0, err
    text = np.loadtxt(tmp_path / "positions" / "positionstext")
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *args, "alone", "--pile", "alone.npz", "--no-positions", "--quiet")
    assert code == 0, err
    assert not (tmp_path / "positions" / "positionsalone").exists()
    packing, _ = load_pile(tmp_path / "alone.npz")
    assert packing.centres.shape == (120, 3)
    assert np.allclose(np.column_stack([packing.centres, packing.radii]), text, rtol=1e-12, atol=1e-9)
    assert (tmp_path / "details" / "statealone").read_text() == (tmp_path / "details" / "statetext").read_text()
    assert (tmp_path / "cms" / "cmsalone").read_text() == (tmp_path / "cms" / "cmstext").read_text()
    code, _, err = deposit(tmp_path, monkeypatch, capsys, *args, "none", "--no-positions", "--quiet")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "no-positions" in err and "--pile" in err
    assert not (tmp_path / "details" / "statenone").exists()
