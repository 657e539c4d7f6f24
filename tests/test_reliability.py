"""The probe's cases of issue 9, replayed: every command ends with exit 0 and a sane result, or
exit 2 and one line naming the parameter (or the path and the reason), never a traceback; memory
stays bounded by the input; a stop signal writes the particles settled so far.

Commands run in-process (`sdbd.cli.main`) where they can; signals need a real process.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import signal
import subprocess
import time
import tracemalloc
import zipfile

import numpy as np
import pytest

from sdbd import checkpoint as checkpoint_module
from sdbd import export as export_module
from sdbd.analysis import analyse
from sdbd.cli import main
from sdbd.config import DPHI_MIN, MAX_CLUSTER_SPHERES, memory_limit
from sdbd.errors import ConfigError
from sdbd.packing_files import read_packing

GOOD = ["0.01", "1", "3", "1", "4", "1", "t"]


def sdbd(tmp_path, monkeypatch, capsys, *args) -> tuple[int, str, str]:
    monkeypatch.chdir(tmp_path)
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def refused(result, tools, *names) -> str:
    code, out, err = result
    assert code == 2, err
    return tools.assert_clean_error(err, *names)


def identical_spheres(path, count: int = 20_000) -> None:
    """The probe's upload: ``count`` identical lines, gzipped (591 bytes for 20 000)."""
    path.write_bytes(gzip.compress(b"100 100 30 30\n" * count, 9))


# ---- 1. a degenerate pile: overlaps counted, memory bounded -------------------------------------


@pytest.mark.slow  # 20 000 spheres analysed
def test_identical_spheres_are_counted_not_listed(tmp_path, monkeypatch, capsys):
    path = tmp_path / "same.gz"
    identical_spheres(path)
    assert path.stat().st_size < 1000
    code, out, err = sdbd(tmp_path, monkeypatch, capsys, "analyze", path, "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["spheres"] == 20_000
    assert summary["overlaps"] == 20_000 * 19_999 // 2  # every pair overlaps by a diameter
    assert summary["worst_overlap"] == 60.0
    assert summary["mean_contacts"] is None and "degenerate pile" in summary["pair_search_note"]


@pytest.mark.slow  # 20 000 spheres analysed in a fresh process
def test_identical_spheres_analysis_memory_is_bounded(tmp_path):
    """tracemalloc sees numpy's buffers: listing the 2e8 pairs took 4.8 GB, counting them takes
    a few MB (the limit here, 64 MB, is ~3 kB per sphere)."""
    (tmp_path / "same.txt").write_bytes(b"100 100 30 30\n" * 20_000)
    packing = read_packing(tmp_path / "same.txt", 1, (3000.0, 3000.0))
    tracemalloc.start()
    try:
        analysis = analyse(packing)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert analysis.overlaps.count == 20_000 * 19_999 // 2
    assert peak < 64 * 2**20, f"peak {peak / 2**20:.1f} MiB"


def test_a_huge_cell_is_analysed_in_bounded_memory(tmp_path, monkeypatch, capsys):
    """``analyze --cell 1e6 1e6`` allocated 8.3 GiB of height-map columns."""
    (tmp_path / "p.txt").write_text("100 100 30 30\n400 400 30 30\n")
    packing = read_packing(tmp_path / "p.txt", 1, (1e6, 1e6))
    tracemalloc.start()
    try:
        summary = analyse(packing).summary()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert summary["spheres"] == 2 and summary["overlaps"] == 0
    assert peak < 64 * 2**20, f"peak {peak / 2**20:.1f} MiB"


@pytest.mark.parametrize("cell", [["1e308", "1e308"], ["inf", "1"], ["1e7", "1e7"], ["-1", "5"]])
def test_analyze_out_of_range_cell(tmp_path, monkeypatch, capsys, tools, cell):
    (tmp_path / "p.txt").write_text("100 100 30 30\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, "analyze", "p.txt", "--cell", *cell), tools, "cell")


# ---- 2. the particle count and the cell: limits from memory ------------------------------------


@pytest.mark.parametrize("count", ["10000000", "1000000000000", "1e12", "1e308"])
def test_too_many_particles_say_how_much_memory(tmp_path, monkeypatch, capsys, tools, count):
    started = time.perf_counter()
    line = refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", "0.01", "1", "3", "1", count, "1", "t"),
                   tools, "count", "GiB", "at most")
    assert time.perf_counter() - started < 10
    assert not (tmp_path / "positions").exists()
    print(line)


def test_the_limit_follows_the_machine():
    assert 0 < memory_limit() <= os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


# ---- 3. Δφ ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("dphi", ["1e-9", "1e-320", "-inf", "inf", "nan", "-0.01", "0", "3e-6", "1.5708"])
def test_dphi_outside_its_bounds(tmp_path, monkeypatch, capsys, tools, dphi):
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", dphi, "1", "3", "2", "50", "1", "c"), tools, "dphi")


def test_dphi_at_its_lower_bound_runs(tmp_path, monkeypatch, capsys, warm_numba):
    code, _, err = sdbd(tmp_path, monkeypatch, capsys, "deposit", repr(DPHI_MIN), "1", "3", "1", "3", "1", "m")
    assert code == 0, err
    assert len((tmp_path / "positions" / "positionsm").read_text().splitlines()) == 3 * 13


# ---- 3, 10. SIGINT and SIGTERM ---------------------------------------------------------------------


def _stop(tools, tmp_path, args, signum, spheres: int):
    process = tools.popen(["deposit", *args, "--checkpoint", "ck.npz", "--every", "20"], tmp_path)
    try:
        deadline = time.monotonic() + 120  # the first checkpoint: the run has begun
        while not (tmp_path / "ck.npz").exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        assert process.poll() is None, "the run ended before the signal"
        sent = time.monotonic()
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert "Traceback" not in err
    lines = (tmp_path / "positions" / f"positions{args[-1]}").read_text().splitlines()
    assert 0 < len(lines) and len(lines) % spheres == 0
    assert all(len(line.split()) == 4 and all(math.isfinite(float(v)) for v in line.split()) for line in lines)
    state = (tmp_path / "details" / f"state{args[-1]}").read_text()
    assert f"particles:  {len(lines) // spheres} " in state
    return process.returncode, took


@pytest.mark.slow
@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_stop_signal_writes_the_particles_settled_so_far(tmp_path, warm_numba, tools, signum, code):
    """Spiky particles at Δφ = 0.01: kernel calls last at most ~0.5 s, so the run stops within
    that plus the writing of the outputs."""
    returned, took = _stop(tools, tmp_path, ["0.01", "1", "3", "1", "20000", "1", "s"], signum, 13)
    assert returned == code
    print(f"\n{signal.Signals(signum).name}: stopped and written {took:.2f} s after the signal")
    assert took < 5.0


def test_ctrl_c_while_the_particles_are_drawn(tmp_path, monkeypatch, capsys, tools):
    """A signal before the run's first kernel call (drawing a million particles takes seconds):
    the run ends at once, one line, nothing written."""
    import sdbd.cli.deposit as deposit_cli

    real = deposit_cli.Deposition

    def interrupted(config):
        os.kill(os.getpid(), signal.SIGTERM)  # handled by the command's own handler
        return real(config)

    monkeypatch.setattr(deposit_cli, "Deposition", interrupted)
    code, _, err = sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD)
    assert code == 143
    tools.assert_clean_error(err, "interrupted", "nothing written")
    assert not (tmp_path / "positions" / "positionst").exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are given back


def test_ctrl_c_while_the_modules_load(tmp_path, monkeypatch, capsys, tools):
    from sdbd import cli as engine_cli

    def loading():
        raise KeyboardInterrupt

    monkeypatch.setattr(engine_cli, "_engine_commands", loading)
    code, _, err = sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD)
    assert code == 130
    tools.assert_clean_error(err, "interrupted")


@pytest.mark.slow
def test_a_stop_signal_ends_a_long_descent_at_once(tmp_path, warm_numba, tools):
    """Cubes at the smallest Δφ: one particle can take seconds, so the run ends promptly only
    because the kernel watches the stop flag mid-descent (tests/test_descent_paths.py shows the
    kernel's side in-process). The bound here is loose, for a shared machine: the ≤ 1.5 s target
    is measured by benchmarks/stop_latency.py, not by a timed test."""
    returned, took = _stop(tools, tmp_path, [repr(DPHI_MIN), "1", "5", "2", "200", "1", "d"], signal.SIGTERM, 98)
    assert returned == 143
    print(f"\nSIGTERM mid-descent: stopped and written {took:.2f} s after the signal")
    assert took < 5.0


# ---- 4. write failures: before the run, or the others are kept ----------------------------------


def test_a_checkpoint_on_a_full_disk_keeps_the_positions(tmp_path, monkeypatch, capsys, tools):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(checkpoint_module.np, "savez", full)
    line = refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", "0.01", "1", "3", "1", "20", "1", "f",
                        "--checkpoint", "ck.npz", "--every", "5", "--quiet"), tools, "ck.npz", "No space left")
    assert "5 particles" in line
    assert len((tmp_path / "positions" / "positionsf").read_text().splitlines()) == 5 * 13
    assert (tmp_path / "cms" / "cmsf").read_text().count("\n") == 1
    assert not any(p.name.endswith(".tmp") for p in tmp_path.rglob("*"))


def test_an_export_on_a_full_disk_names_the_path(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "p.txt").write_text("100 100 30 30\n")

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setitem(export_module._WRITERS, ".csv", full)
    refused(sdbd(tmp_path, monkeypatch, capsys, "export", "p.txt", "--out", "o.csv"), tools, "o.csv", "No space left")


def test_a_long_tag_is_refused_before_the_run(tmp_path, monkeypatch, capsys, tools):
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD[:-1], "x" * 240), tools, "positions", "bytes")
    assert not (tmp_path / "details").exists()


@pytest.mark.parametrize("prefix", ["/proc/sdbd/positions", "/sys/positions", "/proc/positions"])
def test_outputs_under_proc_and_sys_are_refused(tmp_path, monkeypatch, capsys, tools, prefix):
    (tmp_path / "input").write_text(f"positionsfile: {prefix}\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD), tools, prefix)


@pytest.mark.parametrize("args", [
    ["deposit", *GOOD, "--pile", "/proc/p.npz"],
    ["deposit", *GOOD, "--checkpoint", "/sys/ck.npz"],
    ["deposit", *GOOD, "--checkpoint", "/dev/null"],
    ["export", "p.txt", "--out", "/proc/p.vtu"],
    ["export", "p.txt", "--out", "/dev/full"],
    ["export", "p.txt", "--out", "/sys/p.csv"],
    ["export", "p.txt", "--out", "."],
    ["export", "p.txt", "--out", "p.txt", "--format", "positions"],
    ["analyze", "p.txt", "--plots", "/proc/plots"],
    ["analyze", "p.txt", "--plots", "/sys/plots"],
    ["analyze", "p.txt", "--plots", "p.txt"],
])
def test_special_and_unwritable_outputs_are_refused(tmp_path, monkeypatch, capsys, tools, args):
    (tmp_path / "p.txt").write_text("100 100 30 30\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, *args), tools)
    assert (tmp_path / "p.txt").read_text() == "100 100 30 30\n"


# ---- 5. values the checks let through ------------------------------------------------------------


@pytest.mark.parametrize("line, name", [
    ("nx: 1e300", "nx"), ("nx: 10000000", "nx"), ("dx: 1e308", "dx"), ("ny: 1e-300", "ny"),
    ("nx: 9000", "nx*dx"), ("zo: -1e300", "zo"), ("dz: nan", "dz"),
])
def test_input_file_values_out_of_range(tmp_path, monkeypatch, capsys, tools, line, name):
    (tmp_path / "input").write_text(line + "\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD), tools, name)


def test_a_cell_whose_grid_does_not_fit_says_the_memory(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "input").write_text("nx: 8000\ndx: 120\nny: 8000\ndy: 120\n")  # periods 960 000
    (tmp_path / "c.txt").write_text("0 0 0 0.05\n")  # tiny spheres: 2e14 grid columns
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--custom", "c.txt"), tools, "cell", "need")


@pytest.mark.parametrize("radius", ["1e-6", "1e-300", "1e300", "0.01"])
def test_custom_radii_out_of_range(tmp_path, monkeypatch, capsys, tools, radius):
    (tmp_path / "c.txt").write_text(f"0 0 0 {radius}\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--custom", "c.txt"), tools, "c.txt")
    assert not (tmp_path / "positions").exists()


def _pile(tmp_path, header='{"format": "sdbd-pile", "version": 1, "metadata": {}}', centres=None):
    centres = np.array([[100.0, 100.0, 30.0]]) if centres is None else centres
    np.savez(tmp_path / "p.npz", centres=centres, radii=np.full(len(centres), 30.0),
             particle=np.arange(len(centres)), box=np.array([3000.0, 3000.0]), header=np.array(header))


@pytest.mark.parametrize("command", ["analyze", "export"])
@pytest.mark.parametrize("case", ["header-list", "header-number", "nan-centres", "outside-cell", "bomb"])
def test_damaged_pile_files_are_refused(tmp_path, monkeypatch, capsys, tools, command, case):
    if case == "header-list":
        _pile(tmp_path, header="[1, 2]")
    elif case == "header-number":
        _pile(tmp_path, header="7")
    elif case == "nan-centres":
        _pile(tmp_path, centres=np.array([[100.0, 100.0, np.nan]]))
    elif case == "outside-cell":
        _pile(tmp_path, centres=np.array([[5000.0, 100.0, 30.0]]))
    else:  # 40 GB of zeros in a few kB
        with zipfile.ZipFile(tmp_path / "p.npz", "w", zipfile.ZIP_DEFLATED) as archive:
            with archive.open("centres.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array_header_1_0(
                    member, {"descr": "<f8", "fortran_order": False, "shape": (5 * 10**9,)})
                member.write(b"\0" * 1024)
    args = ["--json"] if command == "analyze" else ["--out", "o.csv"]
    refused(sdbd(tmp_path, monkeypatch, capsys, command, "p.npz", *args), tools, "p.npz")


# ---- 6. cheap checks first -----------------------------------------------------------------------


def test_a_huge_spiky_particle_is_refused_at_once(tmp_path, monkeypatch, capsys, tools):
    started = time.perf_counter()
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", "0.01", "1", "1000000", "1", "5", "1", "t"), tools, "n")
    assert time.perf_counter() - started < 5


def test_a_huge_custom_cluster_is_refused_at_once(tmp_path, monkeypatch, capsys, tools):
    rows = "\n".join(f"{60 * i} 0 0 29" for i in range(100_000))
    (tmp_path / "c.txt").write_text(rows + "\n")
    started = time.perf_counter()
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--custom", "c.txt"), tools,
            "c.txt", str(MAX_CLUSTER_SPHERES))
    assert time.perf_counter() - started < 10


# ---- 7. TAG and prefixes --------------------------------------------------------------------------


@pytest.mark.parametrize("tag", ["../../escape", "a/b", "a\nb", "tab\there", "..", "x.tmp", "a\\b"])
def test_unsafe_tags_are_refused(tmp_path, monkeypatch, capsys, tools, tag):
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD[:-1], tag), tools, "tag")
    assert not (tmp_path / "positions").exists() and not (tmp_path.parent / "escape").exists()


@pytest.mark.parametrize("input_text, name", [
    ("cmsfile: positions/positions\n", "cms file"),
    ("detailsfile: out/x\ncmsfile: out/x\npositionsfile: out/x\n", "state file"),
    ("detailsfile: positions/../positions/positions\n", "state file"),
])
def test_outputs_that_are_one_file_are_refused(tmp_path, monkeypatch, capsys, tools, input_text, name):
    (tmp_path / "input").write_text(input_text)
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD), tools, name, "its own")


def test_pile_and_checkpoint_cannot_be_the_positions(tmp_path, monkeypatch, capsys, tools):
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--pile", "positions/positionst"),
            tools, "--pile")


# ---- 9. stale temporaries --------------------------------------------------------------------------


def test_stale_temporaries_of_a_killed_writer_are_removed(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "positions"
    folder.mkdir()
    old = folder / ".positionst.abcd1234.tmp"  # an older sdbd's, without a pid
    old.write_text("x" * 100)
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    dead = subprocess.Popen(["true"])
    dead.wait()
    killed = folder / f".positionst.{dead.pid}-wxyz.tmp"
    killed.write_text("x")
    alive = folder / f".positionst.{os.getppid()}-live.tmp"  # a running writer's: kept
    alive.write_text("x")
    fresh = folder / ".positionst.efgh5678.tmp"  # recent, no pid: kept
    fresh.write_text("x")
    code, _, err = sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--quiet")
    assert code == 0, err
    assert sorted(p.name for p in folder.iterdir()) == sorted(["positionst", alive.name, fresh.name])


# ---- 10. DPHI=-inf is a value ------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["-inf", "-1e-9", "-nan", "-.5"])
def test_negative_numbers_are_values_not_options(tmp_path, monkeypatch, capsys, tools, value):
    line = refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", value, "1", "3", "1", "4", "1", "t"), tools, "dphi")
    assert "unrecognized" not in line


def test_argparse_errors_are_one_line(tmp_path, monkeypatch, capsys, tools):
    with pytest.raises(SystemExit) as exit_:
        sdbd(tmp_path, monkeypatch, capsys, "deposit", "0.01", "1")
    assert exit_.value.code == 2
    tools.assert_clean_error(capsys.readouterr().err, "COUNT")


def test_atomic_writes_never_replace_a_pipe_or_a_folder(tmp_path):
    from sdbd.atomic import atomic_write

    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "folder").mkdir()
    for name in ("pipe", "folder"):
        with pytest.raises(OSError, match="not a regular file"):
            with atomic_write(tmp_path / name) as handle:
                handle.write("x")
    assert (tmp_path / "folder").is_dir() and not (tmp_path / "pipe").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "pipe"]


def test_cluster_overlap_check_by_cell_list_matches_all_pairs():
    """The template check (cell-list candidates, exact test) against the all-pairs twin, on random
    clusters: spread, on the 60-lattice (touching, where the jitter rule decides), mixed radii."""
    from sdbd import shapes
    from sdbd.shape_library import R_P

    rng = np.random.default_rng(3)
    found = 0
    for _ in range(1500):
        k = int(rng.integers(2, 12))
        centres = rng.uniform(-150, 150, (k, 3)) * rng.choice([0.2, 1.0, 3.0])
        if rng.random() < 0.3:
            centres = np.round(centres / 60) * 60
        radii = np.full(k, R_P) if rng.random() < 0.3 else rng.uniform(5, 35, k)
        jitter = bool(rng.random() < 0.5)
        expected = shapes._first_overlap_of_all_pairs(centres, radii, jitter)
        assert shapes._first_overlap_by_cells(centres, radii, jitter) == expected
        assert shapes._first_overlap(centres, radii, jitter) == expected
        found += expected is not None
    assert 100 < found < 1400  # both outcomes are exercised


def test_the_largest_clusters_are_checked_fast():
    from sdbd.shape_library import spiky

    started = time.perf_counter()
    assert len(spiky(1667).radii) == 9997  # all-pairs took ~12 s on a busy machine
    assert time.perf_counter() - started < 10


# ---- 11. numbers from every source: finite and in range, one line naming the parameter ------------


@pytest.mark.parametrize("line", ["100 100 1e300 30", "100 100 30 1e300", "1e7 100 30 30", "100 100 -2e6 30"])
@pytest.mark.parametrize("command", ["analyze", "verify", "export"])
def test_positions_beyond_the_lengths_limit(tmp_path, monkeypatch, capsys, tools, command, line):
    """A sphere at z = 1e300 made the analysis allocate past numpy's limit (ValueError), one of
    R = 1e300 printed a JSON NaN; every coordinate and radius is now held to 1e6 as read."""
    (tmp_path / "p.txt").write_text("100 100 30 30\n" + line + "\n")
    args = {"analyze": ["--json"], "verify": ["0.01", "1", "1", "0"], "export": ["--out", "o.csv"]}[command]
    refused(sdbd(tmp_path, monkeypatch, capsys, command, "p.txt", *args), tools, "p.txt line 2", "1e+06")


def test_a_pile_file_beyond_the_lengths_limit(tmp_path, monkeypatch, capsys, tools):
    _pile(tmp_path, centres=np.array([[100.0, 100.0, 5e6]]))
    refused(sdbd(tmp_path, monkeypatch, capsys, "analyze", "p.npz", "--json"), tools, "p.npz", "1e+06")


@pytest.mark.parametrize("size, name", [
    ("normal(1e-320,0)", "size-distribution"),  # an OverflowError in the grid's columns
    ("normal(1e-4,0)", "size-distribution"),  # R = 0.003, below the radius floor
    ("uniform(1e300,1e299)", "size-distribution"),
    ("lognormal(1,1e200)", "size-distribution"),
])
def test_size_factors_keep_radii_in_range(tmp_path, monkeypatch, capsys, tools, size, name):
    (tmp_path / "input").write_text("nx: 4\nny: 4\n")  # a small cell: the grid's memory check says nothing
    line = refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--size-distribution", size), tools,
                   name, "0.03")
    assert "scale factors in" in line
    assert not (tmp_path / "positions").exists()


def test_species_sizes_keep_radii_in_range(tmp_path, monkeypatch, capsys, tools):
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--species", "spiky:size=normal(1e-4,0)", "1"),
            tools, "species size", "0.03")


def test_a_size_table_of_tiny_factors(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "s.txt").write_text("1e-300 1\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--size-distribution", "table(s.txt)"),
            tools, "size-distribution", "1e-300")


@pytest.mark.parametrize("value", ["inf", "nan", "1e400", "2.5"])
def test_mesh_species_numbers(tmp_path, monkeypatch, capsys, tools, value):
    """``spheres=inf`` was int(inf): an OverflowError (nan: a ValueError)."""
    refused(sdbd(tmp_path, monkeypatch, capsys, "deposit", *GOOD, "--species", f"mesh:path=m.stl,spheres={value}",
                 "1"), tools, "spheres")


def test_a_sweep_array_nested_thousands_deep(tmp_path, monkeypatch, capsys, tools):
    (tmp_path / "s.toml").write_text('[grid]\nshape = "sphere"\nseed = ' + "[" * 5000 + "1" + "]" * 5000 + "\n")
    refused(sdbd(tmp_path, monkeypatch, capsys, "sweep", "s.toml", "--out", "o"), tools, "s.toml", "nested")
    from sdbd.sweep.spec import expand

    deep = 1
    for _ in range(5000):
        deep = [deep]
    with pytest.raises(ConfigError, match="nested"):
        expand({"grid": {"shape": "sphere", "seed": deep}})


@pytest.mark.parametrize("address", ["nothing:xx", "127.0.0.1:99999", ":8787", "8787", "127.0.0.1:-1"])
def test_a_dashboard_address_is_checked_before_the_cluster(tmp_path, monkeypatch, capsys, tools, address):
    (tmp_path / "s.toml").write_text('[grid]\nshape = "sphere"\ncount = 2\n')
    refused(sdbd(tmp_path, monkeypatch, capsys, "sweep", "s.toml", "--out", "o", "--dashboard", address),
            tools, "dashboard", "65535")
    assert not (tmp_path / "o").exists()


# ---- 12. the top-level guard: an unexpected exception is one line, exit 70 ------------------------


def _broken_command(monkeypatch, error: BaseException) -> None:
    import sdbd.cli.analyze as analyze_cli

    def broken(args):
        raise error

    monkeypatch.setattr(analyze_cli, "run", broken)


@pytest.mark.parametrize("error", [RuntimeError("boom"), RecursionError("maximum recursion depth exceeded"),
                                   AttributeError("'list' object has no attribute 'get'"), ZeroDivisionError("x")])
def test_an_unexpected_exception_is_one_line_with_where_its_traceback_went(
        tmp_path, monkeypatch, capsys, tools, error):
    from sdbd.cli import INTERNAL_ERROR

    monkeypatch.delenv("SDBD_DEBUG", raising=False)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # TMPDIR read again
    _broken_command(monkeypatch, error)
    code, out, err = sdbd(tmp_path, monkeypatch, capsys, "analyze", "p.txt")
    assert code == INTERNAL_ERROR == 70
    line = tools.assert_clean_error(err, "sdbd analyze: internal error", type(error).__name__, "report", "SDBD_DEBUG")
    saved = list(tmp_path.glob("sdbd-traceback-*.txt"))
    assert len(saved) == 1 and str(saved[0]) in line
    text = saved[0].read_text()
    assert text.startswith("sdbd analyze p.txt\n") and "Traceback" in text and type(error).__name__ in text


def test_sdbd_debug_shows_the_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SDBD_DEBUG", "1")
    _broken_command(monkeypatch, RuntimeError("boom"))
    code, _, err = sdbd(tmp_path, monkeypatch, capsys, "analyze", "p.txt")
    assert code == 70
    assert "Traceback (most recent call last)" in err and "RuntimeError: boom" in err
    assert err.rstrip().splitlines()[-1].startswith("sdbd analyze: internal error: RuntimeError: boom")


def test_the_guard_covers_the_parser_and_the_apps_commands(tmp_path, monkeypatch, capsys, tools):
    from sdbd import cli as engine_cli
    from sdbd.app import cli as app_cli

    monkeypatch.delenv("SDBD_DEBUG", raising=False)

    def broken_build():
        raise TypeError("a broken parser")

    monkeypatch.chdir(tmp_path)
    assert engine_cli.dispatch(broken_build, ["analyze", "x"]) == 70
    tools.assert_clean_error(capsys.readouterr().err, "sdbd: internal error", "TypeError")

    def broken(args):
        raise ValueError("in screenshot")

    monkeypatch.setattr(app_cli, "run_screenshot", broken)
    assert app_cli.main(["screenshot", "--out", "x.png"]) == 70
    tools.assert_clean_error(capsys.readouterr().err, "sdbd screenshot: internal error", "ValueError: in screenshot")


def test_bad_input_stays_exit_2(tmp_path, monkeypatch, capsys, tools):
    refused(sdbd(tmp_path, monkeypatch, capsys, "analyze", "missing.txt"), tools, "missing.txt")


# ---- 13. a closed or full stderr never changes what is written or the exit code ------------------


def _run_with_stderr(tools, args, cwd, stderr: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """``sdbd ARGS`` with stderr closed (``2>&-``), on /dev/full, or captured ("pipe")."""
    kwargs = {"stdout": subprocess.PIPE, "cwd": cwd, "timeout": timeout}
    if stderr == "closed":
        kwargs["preexec_fn"] = lambda: os.close(2)
        return subprocess.run([*tools.run.__globals__["SDBD"], *map(str, args)], **kwargs)
    if stderr == "full":
        with open("/dev/full", "w") as full:
            return subprocess.run([*tools.run.__globals__["SDBD"], *map(str, args)], stderr=full, **kwargs)
    return subprocess.run([*tools.run.__globals__["SDBD"], *map(str, args)], stderr=subprocess.PIPE, **kwargs)


def _files(folder) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _sweep_outputs(name: str) -> bool:
    """The files of a sweep folder that hold no timings, host or pid (those differ run to run)."""
    return name.startswith("o/cases/") and name.endswith("/positions")


def _same_with_stderr_closed_or_full(tools, tmp_path, args, inputs: dict | None = None, ignore=()):
    """Run ``args`` with stderr captured, closed and on /dev/full, each in a folder of its own:
    the same exit code (0), the same stdout, the same files."""
    results = {}
    for mode in ("pipe", "closed", "full"):
        folder = tmp_path / mode
        folder.mkdir(parents=True)
        for name, content in (inputs or {}).items():
            (folder / name).write_bytes(content)
        done = _run_with_stderr(tools, args, folder, mode)
        files = {k: v for k, v in _files(folder).items()
                 if not any(k.startswith(i) for i in ignore if isinstance(i, str)) and all(
                     i(k) for i in ignore if callable(i))}
        results[mode] = (done.returncode, done.stdout, files)
    assert results["pipe"][0] == 0, results["pipe"]
    for mode in ("closed", "full"):
        assert results[mode][0] == 0, f"stderr {mode}: exit {results[mode][0]}"
        assert results[mode][1] == results["pipe"][1], f"stderr {mode}: stdout differs"
        assert results[mode][2].keys() == results["pipe"][2].keys(), f"stderr {mode}: other files"
        for name, content in results["pipe"][2].items():
            assert results[mode][2][name] == content, f"stderr {mode}: {name} differs"
    return results["pipe"]


@pytest.mark.slow  # 15-27 s (whole processes); the quick lane keeps under 3 min
def test_deposit_with_stderr_closed_or_full(tmp_path, warm_numba, tools):
    """``2>&-`` made deposit exit 1 and write nothing (sys.stderr.isatty() on None, even with
    --quiet); ``2>/dev/full`` exited 1 after writing every output (the summary line failed)."""
    for extra in ([], ["--quiet"]):
        folder = tmp_path / ("quiet" if extra else "loud")
        folder.mkdir()
        _same_with_stderr_closed_or_full(tools, folder, ["deposit", *GOOD, "--pile", "p.npz", *extra],
                                         ignore=("p.npz",))


@pytest.mark.slow  # 15-27 s (whole processes); the quick lane keeps under 3 min
def test_analyze_with_stderr_closed_or_full(tmp_path, warm_numba, tools):
    pile = {"p.txt": b"100 100 30 30\n400 400 30 30\n"}
    _same_with_stderr_closed_or_full(tools, tmp_path / "json", ["analyze", "p.txt", "--json"], pile)
    _same_with_stderr_closed_or_full(tools, tmp_path / "table", ["analyze", "p.txt", "--plots", "plots"], pile,
                                     ignore=("plots/",))


@pytest.mark.slow
@pytest.mark.parametrize("command", ["verify", "export", "shape", "sweep"])
def test_other_commands_with_stderr_closed_or_full(tmp_path, warm_numba, tools, command):
    positions = gzip.decompress(tools.SPHERES_1000.read_bytes())
    args, inputs, ignore = {
        "verify": (["verify", "p.txt", "0.01", "1", "1", "0", "--count", "3"], {"p.txt": positions}, ()),
        "export": (["export", "p.txt", "--out", "p.xyz"], {"p.txt": positions}, ()),
        "shape": (["shape", "rod:aspect=4", "--out", "rod.txt"], {}, ()),
        "sweep": (["sweep", "s.toml", "--out", "o", "--workers", "1"],
                  {"s.toml": b'[grid]\nshape = "sphere"\ncount = 3\ncell = 600\n'},
                  (lambda name: not name.startswith("o/") or _sweep_outputs(name),)),
    }[command]
    _same_with_stderr_closed_or_full(tools, tmp_path, args, inputs, ignore)


@pytest.mark.slow
@pytest.mark.parametrize("stderr", ["closed", "full"])
def test_serve_with_stderr_closed_or_full(tmp_path, warm_numba, tools, stderr):
    import urllib.request

    kwargs = {"preexec_fn": lambda: os.close(2)} if stderr == "closed" else {"stderr": open("/dev/full", "w")}
    process = subprocess.Popen([*tools.run.__globals__["SDBD"], "serve", "--port", "0", "--count", "20"],
                               cwd=tmp_path, stdout=subprocess.PIPE, text=True, **kwargs)
    try:
        line = process.stdout.readline()
        assert "serving on http://" in line, line
        url = line.split("serving on ", 1)[1].split()[0]
        with urllib.request.urlopen(url, timeout=60) as page:
            assert page.status == 200
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0


# ---- serve: an address it cannot bind, a port in use -------------------------------------------


@pytest.mark.parametrize("options, named", [
    (["--port", "99999"], "port"), (["--port", "-1"], "port"), (["--host", "10.99.99.99"], "host"),
    (["--host", "nothing.invalid"], "host"), (["--host", "256.1.1.1"], "host"), ("in use", "in use"),
])
def test_serve_refuses_an_address_it_cannot_bind_at_once(options, named, capsys, tools):
    """One line, exit 2, before the app starts: a port out of range was a traceback, an address
    not of this machine waited without end, a port in use moved silently to the next one."""
    import socket

    from sdbd.app.cli import main as app_main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        if options == "in use":
            options = ["--port", str(taken.getsockname()[1])]
        assert app_main(["serve", *options]) == 2
    tools.assert_clean_error(capsys.readouterr().err, named)


def test_serve_port_0_is_a_free_port_of_the_host():
    import socket

    from sdbd.app.cli import listening_port

    port = listening_port("127.0.0.1", 0)
    assert 0 < port <= 65535
    with socket.socket() as again:
        again.bind(("127.0.0.1", port))  # free: nothing holds it
