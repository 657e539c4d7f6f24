"""``sdbd sweep``: the spec, the local and the external Dask cluster, resuming, failures.

Expected piles come from ``sdbd deposit`` itself (the command a case must equal, run through its
own entry point), never from the sweep; figures are recomputed here from the written files.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from distributed import WorkerPlugin

from sdbd.cli import main
from sdbd.errors import ConfigError
from sdbd.sweep.spec import expand, load_spec
from sdbd.sweep.table import build_table

REQUIRED_COLUMNS = (
    "shape n dphi seed count bulk_phi bulk_phi_error filling_height mean_contacts events_per_particle "
    "redrops cpu_seconds status folder"
).split()
SPEC = """
[grid]
shape = ["sphere", "spiky"]
n = [3]
dphi = [0.01, 0.03]
seed = [1, 2, 3]
count = 40
cell = 900
"""
PARTICLE = {"sphere": 0, "spiky": 1, "cube": 2}
# `sdbd deposit` reads its cell from the `input` file; 900 = 8 cells of 112.5, as the spec's cell
INPUT_900 = "nx: 8\nny: 8\ndx: 112.5\ndy: 112.5\n"


def write_spec(directory: Path, text: str = SPEC) -> Path:
    path = directory / "sweep.toml"
    path.write_text(text)
    return path


def deposit_positions(directory: Path, row, monkeypatch, capsys) -> bytes:
    """The positions file `sdbd deposit` writes for one row of the table (in-process)."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "input").write_text(INPUT_900)
    monkeypatch.chdir(directory)
    n = 1 if pd.isna(row["n"]) else int(row["n"])
    args = [row["dphi"], row["seed"], n, PARTICLE[row["shape"]], row["count"], row["redrop"], "t", "--quiet"]
    assert main(["deposit", *[str(a) for a in args]]) == 0, capsys.readouterr().err
    return (directory / "positions" / "positionst").read_bytes()


def case_mtimes(out: Path) -> dict[str, int]:
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in (out / "cases").glob("*/*")}


# ---- the spec ----------------------------------------------------------------------------------


def test_grid_expands_to_the_product_with_seeds_adjacent(tmp_path):
    cases = list(load_spec(write_spec(tmp_path)))
    assert len(cases) == 12
    assert [c.parameters["seed"] for c in cases[:3]] == [1, 2, 3]
    assert {c.parameters["shape"] for c in cases} == {"sphere", "spiky"}
    assert len({c.folder for c in cases}) == 12


def test_particle_numbers_ranges_and_the_n_that_spheres_ignore():
    sweep = expand({"grid": {"shape": [0, 1, "2"], "n": [2, 3], "seed": {"first": 1, "last": 5, "step": 2}, "count": 5}})
    assert len(sweep) == 3 * 2 * 3  # the combinations, counted before any case is made
    cases = list(sweep)
    # sphere ignores n: its two n give one case per seed; spiky and cube 2 each
    assert len(cases) == (1 + 2 + 2) * 3
    assert {c.parameters["shape"] for c in cases} == {"sphere", "spiky", "cube"}
    assert {c.parameters["seed"] for c in cases} == {1, 3, 5}
    assert all(c.parameters["n"] is None for c in cases if c.parameters["shape"] == "sphere")
    dphi = expand({"grid": {"shape": "sphere", "dphi": {"first": 0.01, "last": 0.05, "step": 0.01}}})
    assert [c.parameters["dphi"] for c in dphi] == [0.01, 0.02, 0.03, 0.04, 0.05]
    spaced = expand({"grid": {"shape": "sphere", "dphi": {"first": 0.01, "last": 0.03, "num": 3}}})
    assert [c.parameters["dphi"] for c in spaced] == [0.01, 0.02, 0.03]


def test_cases_blocks_defaults_and_a_custom_cluster(tmp_path):
    (tmp_path / "dimer.txt").write_text("0 0 0 30\n60 0 0 30\n")
    cases = list(expand(
        {
            "defaults": {"count": 7, "seed": [1, 2]},
            "grid": {"shape": "spiky", "n": [2, 3]},
            "cases": [{"custom": "dimer.txt", "dphi": 0.02}],
        },
        tmp_path,
    ))
    assert len(cases) == 2 * 2 + 2
    custom = [c for c in cases if c.parameters["custom"]]
    assert {c.parameters["shape"] for c in custom} == {"dimer"} and all(c.config.count == 7 for c in cases)
    assert custom[0].config.shape.radii.tolist() == [30.0, 30.0]
    # the identity holds the file's content, not its name: an edited file is another case
    (tmp_path / "dimer.txt").write_text("0 0 0 30\n61 0 0 30\n")
    again = list(expand({"cases": [{"custom": "dimer.txt", "dphi": 0.02, "count": 7}]}, tmp_path))
    assert again[0].folder != custom[0].folder


def test_a_block_s_custom_file_replaces_the_default_shape_and_its_keys_are_checked(tmp_path):
    (tmp_path / "one.txt").write_text("0 0 0 30\n")
    spec = {"defaults": {"shape": "spiky", "count": 5}, "cases": [{"custom": "one.txt"}, {"n": 2}]}
    assert [c.parameters["shape"] for c in expand(spec, tmp_path)] == ["one", "spiky"]
    with pytest.raises(ConfigError, match=r"cases\[1\]\.colour"):
        expand({"cases": [{"shape": "sphere"}, {"shape": "sphere", "colour": 2}]})


@pytest.mark.parametrize(
    "grid, named",
    [
        ({"shape": "blob"}, ["grid.shape", "blob"]),
        ({"shape": 7}, ["grid.shape", "7"]),
        ({"shape": "spiky", "n": 0}, ["grid.n", "0"]),
        ({"shape": "spiky", "dphi": [0.01, 2.0]}, ["grid.dphi", "2.0", "pi/2"]),
        ({"shape": "sphere", "count": 0}, ["grid.count", "0"]),
        ({"shape": "sphere", "redrop": 2}, ["grid.redrop", "2"]),
        ({"shape": "spiky", "cell": 500}, ["grid.cell", "500", "wider"]),
        ({"shape": "sphere", "seed": {"first": 3, "last": 1}}, ["grid.seed", "first <= last"]),
        ({"shape": "sphere", "colour": 1}, ["grid.colour", "one of the keys"]),
        ({"shape": "sphere", "custom": "x.txt"}, ["grid.custom", "not both"]),
        ({"n": 3}, ["grid.shape", "missing"]),
    ],
)
def test_bad_spec_values_name_the_key_the_value_and_what_is_allowed(grid, named):
    with pytest.raises(ConfigError) as caught:
        expand({"grid": grid})
    for text in named:
        assert text in str(caught.value)


def test_bad_spec_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys, tools):
    def sweep(spec) -> str:
        assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
        return capsys.readouterr().err

    spec = write_spec(tmp_path, SPEC.replace("dphi = [0.01, 0.03]", 'dphi = [0.01, "fast"]'))
    tools.assert_clean_error(sweep(spec), "grid.dphi", "fast")
    assert not (tmp_path / "out").exists()  # nothing started, nothing written
    (tmp_path / "broken.toml").write_text("[grid\n")
    tools.assert_clean_error(sweep(tmp_path / "broken.toml"), "broken.toml", "TOML")
    tools.assert_clean_error(sweep(tmp_path / "missing.toml"), "missing.toml")


def counting_case_of(monkeypatch) -> list:
    """Count the cases made (`case_of` calls) from here on."""
    from sdbd.sweep import spec as sweep_spec

    made: list = []
    real = sweep_spec.case_of
    monkeypatch.setattr(sweep_spec, "case_of", lambda *args: made.append(1) or real(*args))
    return made


def test_the_cases_are_made_as_they_are_iterated(monkeypatch):
    """A 10 000-case spec makes each seed's case once to validate it and keeps none of them but
    the first; iterating it then makes one case per step."""
    made = counting_case_of(monkeypatch)
    sweep = expand({"grid": {"shape": "sphere", "count": 2, "seed": {"first": 0, "last": 9999}}})
    assert len(sweep) == 10_000 and len(made) == 10_000
    stream = iter(sweep)
    assert [next(stream).parameters["seed"] for _ in range(3)] == [0, 1, 2]
    assert len(made) == 10_000 + 2  # the first case is kept from the validation


def test_validation_makes_the_sum_of_the_list_lengths_not_their_product(monkeypatch):
    """A 100 x 100 grid is validated by 1 + 99 + 99 cases (each value in the first case), not by
    its 10 000 combinations."""
    made = counting_case_of(monkeypatch)
    sweep = expand({"grid": {"shape": "sphere", "count": {"first": 1, "last": 100}, "seed": {"first": 0, "last": 99}}})
    assert len(sweep) == 10_000 and len(made) == 199


@pytest.mark.slow  # 12 s; the quick lane keeps under 3 min
def test_an_expanded_sweep_holds_no_more_than_its_first_cases():
    """Validating 10 000 cases keeps none of them: the sweep holds a few hundred kB (its values,
    the first case, the particle), where a list of its cases holds tens of MB."""
    import gc
    import tracemalloc

    spec = {"grid": {"shape": "spiky", "count": 2, "seed": {"first": 0, "last": 9999}}}
    gc.collect()
    tracemalloc.start()
    sweep = expand(spec)
    gc.collect()
    held, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(sweep) == 10_000 and held < 2_000_000, held


@pytest.mark.parametrize(
    "spec, named",
    [
        ('dphi = [0.01, 2.0, 0.03]\nseed = 1', ["grid.dphi", "2.0", "pi/2"]),  # the middle of a list
        ('dphi = [0.01, 0.03, "fast"]\nseed = 1', ["grid.dphi", "fast", "pi/2"]),  # its end
        ('dphi = [0.01, 0.03]\nseed = [1, 2, -1]', ["grid.seed", "-1", "[0, 2**32)"]),  # a grid's second axis
        ('seed = 1\n[[cases]]\nshape = "sphere"\n[[cases]]\nshape = "sphere"\ncount = [5, 0]',
         ["cases[1].count", "0", ">= 1"]),  # a later block
        ('seed = [1, 2]\n[[cases]]\nshape = ["sphere", "blob"]', ["cases[0].shape", "blob", "one of"]),
    ],
)
def test_a_bad_value_anywhere_is_refused_before_any_case_runs(tmp_path, capsys, tools, spec, named):
    """Every value is validated up front, wherever it stands in its list or in which block: exit 2,
    one line naming the block, the key, the value and what is allowed, and no folder written."""
    path = write_spec(tmp_path, f'[grid]\nshape = "sphere"\ncount = 5\ncell = 900\n{spec}\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    tools.assert_clean_error(capsys.readouterr().err, *named)
    assert not (tmp_path / "out").exists()


def test_only_a_combination_of_values_each_valid_alone_is_a_failed_case():
    """A cell of 500 holds a sphere and a spiky particle fits a cell of 3000, so each value passes
    the up-front validation; the spiky particle in the cell of 500 is an invalid case (no
    `Config`) whose error names the block, the key, the value and what is allowed, which the
    runner records as failed."""
    cases = list(expand({"grid": {"shape": ["sphere", "spiky"], "cell": [3000, 500], "count": 5}}))
    assert [case.config is None for case in cases] == [False, False, False, True]
    bad = cases[-1]
    assert "grid.cell" in bad.error and "500" in bad.error and "wider" in bad.error and bad.parameters == {}
    assert bad.folder.startswith("invalid_grid_") and len({case.folder for case in cases}) == 4


@pytest.mark.slow
def test_no_more_than_a_batch_of_cases_is_made_before_the_first_submission(tmp_path, monkeypatch, warm_numba):
    """With `SUBMITTED_AHEAD` = 4, the first case is submitted after at most 4 of the 63 cases
    are made by the runner (an eager list makes all 63 first); a combination that is not a valid
    case is recorded as a failed case with its error."""
    from distributed import Client, LocalCluster

    from sdbd.sweep import runner
    from sdbd.sweep.spec import Sweep

    monkeypatch.setattr(runner, "SUBMITTED_AHEAD", 4)
    spec = {"grid": {"shape": "sphere", "count": 1, "cell": 900, "seed": {"first": 1, "last": 59}},
            "cases": [{"shape": ["sphere", "spiky"], "count": 1, "cell": [900, 500], "seed": 60}]}
    sweep = expand(spec)
    made: list = []  # the cases made as the sweep is iterated (all but each block's first)
    real = Sweep._case
    monkeypatch.setattr(Sweep, "_case", lambda self, *args: made.append(1) or real(self, *args))
    made_at_first_submission = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            submit = client.submit
            monkeypatch.setattr(client, "submit", lambda *a, **k: made_at_first_submission.append(len(made))
                                or submit(*a, **k))
            table = runner.run_sweep(sweep, tmp_path / "out", client=client, progress=False, echo=lambda t: None)
    assert made_at_first_submission[0] <= 4, made_at_first_submission[:3]
    assert len(made) == 63 - 2 and len(made_at_first_submission) == 62
    assert list(table["status"]) == ["done"] * 62 + ["failed"]
    assert "cases[0].cell" in table["error"].iloc[-1] and "500" in table["error"].iloc[-1]


# ---- a sweep on the local cluster ----------------------------------------------------------------


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, warm_numba, tools):
    """2 shapes x 2 dphi x 3 seeds through `sdbd sweep` on its own local cluster of 2 workers."""
    directory = tmp_path_factory.mktemp("sweep")
    spec = write_spec(directory)
    result = tools.run(["sweep", spec, "--out", directory / "out", "--workers", "2"], directory)
    assert result.returncode == 0, result.stderr
    return directory / "out", result


@pytest.mark.slow
def test_local_sweep_writes_one_row_per_case_and_every_pile_equals_sdbd_deposit(
    local_sweep, tmp_path, monkeypatch, capsys, tools
):
    out, result = local_sweep
    assert "Dask dashboard: http://" in result.stderr
    table = pd.read_csv(out / "results.csv")
    parquet = pd.read_parquet(out / "results.parquet")
    assert len(table) == len(parquet) == 12
    assert set(REQUIRED_COLUMNS) <= set(table.columns) and set(REQUIRED_COLUMNS) <= set(parquet.columns)
    assert (table["status"] == "done").all()
    assert sorted(zip(table["shape"], table["dphi"], table["seed"])) == sorted(
        (s, d, k) for s in ("sphere", "spiky") for d in (0.01, 0.03) for k in (1, 2, 3)
    )
    for index, row in table.iterrows():
        swept = (out / row["folder"] / "positions").read_bytes()
        assert swept == deposit_positions(tmp_path / str(index), row, monkeypatch, capsys), row["folder"]
        positions = tools.load_positions(out / row["folder"] / "positions")
        per_particle = 1 if row["shape"] == "sphere" else 13
        assert len(positions) == 40 * per_particle
        assert row["filling_height"] == pytest.approx(tools.filling_height(positions), rel=1e-12)
        record = json.loads((out / row["folder"] / "case.json").read_text())
        assert record["parameters"]["seed"] == row["seed"] and record["status"] == "done"
        assert row["cpu_seconds"] > 0 and row["events_per_particle"] >= 1
    assert parquet["shape"].tolist() == table["shape"].tolist()
    assert (out / "plots" / "filling_height_vs_dphi.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_rerunning_a_complete_sweep_does_nothing_and_says_so(local_sweep, tools):
    out, _ = local_sweep
    spec = out.parent / "sweep.toml"
    before = case_mtimes(out)
    table_before = (out / "results.csv").stat().st_mtime_ns
    result = tools.run(["sweep", spec, "--out", out], out.parent)
    assert result.returncode == 0, result.stderr
    assert "nothing to run: all 12 cases are complete" in result.stderr
    assert "Dask dashboard" not in result.stderr  # no cluster was started
    assert case_mtimes(out) == before and len(before) == 24
    assert (out / "results.csv").stat().st_mtime_ns == table_before


# ---- an existing cluster: `dask scheduler` and two `dask worker` processes ----------------------


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """A scheduler and two single-threaded workers on 127.0.0.1, stopped at the end."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    python = [sys.executable, "-m"]
    processes = [
        subprocess.Popen(
            python + ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
                      "--dashboard-address", f"127.0.0.1:{free_port()}", "--no-show"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]
    try:
        for _ in range(2):
            processes.append(
                subprocess.Popen(
                    python + ["distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", "1",
                              "--host", "127.0.0.1", "--no-dashboard", "--no-nanny", "--local-directory", str(tmp_path)],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                )
            )
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.mark.slow
def test_sweep_on_an_existing_scheduler_gives_the_same_piles(local_sweep, dask_cluster, tmp_path, tools):
    local_out, _ = local_sweep
    spec = write_spec(tmp_path)
    result = tools.run(["sweep", spec, "--out", tmp_path / "out", "--scheduler", dask_cluster], tmp_path)
    assert result.returncode == 0, result.stderr
    assert "2 workers ready" in result.stderr
    table = pd.read_csv(tmp_path / "out" / "results.csv")
    assert len(table) == 12 and (table["status"] == "done").all()
    pids = set()
    for folder in table["folder"]:
        assert (tmp_path / "out" / folder / "positions").read_bytes() == (local_out / folder / "positions").read_bytes()
        pids.add(json.loads((tmp_path / "out" / folder / "case.json").read_text())["run"]["pid"])
    assert len(pids) == 2  # both workers took cases


# ---- SIGKILL mid-way, then resume ------------------------------------------------------------------


def complete_cases(out: Path) -> list[Path]:
    cases = out / "cases"
    return sorted(p for p in cases.iterdir() if not p.name.startswith(".")) if cases.is_dir() else []


def processes_in_session(sid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] != "Z":  # fields: state ppid pgrp session
                found.append(int(entry.name))
    return found


@pytest.mark.slow
def test_sigkill_mid_sweep_then_resume_recomputes_only_what_is_missing(tmp_path, warm_numba, tools):
    spec = write_spec(tmp_path, '[grid]\nshape = "spiky"\nn = 3\ncount = 300\ncell = 900\nseed = {first = 1, last = 16}\n')
    out = tmp_path / "out"
    sweep = subprocess.Popen(  # its own session: the test can find the workers it started
        [sys.executable, "-m", "sdbd", "sweep", str(spec), "--out", str(out), "--workers", "2"],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
    )
    deadline = time.monotonic() + 300
    while len(complete_cases(out)) < 4 and sweep.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(sweep.pid, signal.SIGKILL)
    sweep.wait()
    survivors = complete_cases(out)
    assert 4 <= len(survivors) < 16, "the sweep finished before it was killed: make the cases longer"
    # the workers of the killed sweep go away on their own (they watch their parent)
    deadline = time.monotonic() + 30
    while processes_in_session(sweep.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    orphans = processes_in_session(sweep.pid)
    for pid in orphans:
        os.kill(pid, signal.SIGKILL)
    assert not orphans, f"worker processes outlived the killed sweep: {orphans}"

    before = {p.name: (p / "case.json").stat().st_mtime_ns for p in survivors}
    # a torn case (as a writer without the atomic rename would leave) and a leftover partial folder
    torn = survivors[0]
    positions = (torn / "positions").read_bytes()
    (torn / "positions").write_bytes(positions[: len(positions) // 2])
    partial = out / "cases" / f".partial-{survivors[1].name}-x"
    partial.mkdir(exist_ok=True)
    (partial / "case.json").write_text((survivors[1] / "case.json").read_text())

    result = tools.run(["sweep", spec, "--out", out, "--workers", "2"], tmp_path)
    assert result.returncode == 0, result.stderr
    rerun = len(survivors) - 1
    assert f"16 cases: {16 - rerun} run, {rerun} already complete, 0 failed" in result.stderr
    table = pd.read_csv(out / "results.csv")
    assert len(table) == 16 and (table["status"] == "done").all()
    after = {p.name: (p / "case.json").stat().st_mtime_ns for p in complete_cases(out)}
    assert len(after) == 16 and not partial.exists()
    for name, mtime in before.items():
        if name == torn.name:
            assert after[name] != mtime  # recomputed
        else:
            assert after[name] == mtime, f"{name} was recomputed"
    assert (torn / "positions").read_bytes() == positions  # the same pile again, whole


@pytest.mark.slow
def test_ctrl_c_stops_the_sweep_cleanly_and_writes_the_table_of_what_finished(tmp_path, warm_numba):
    spec = write_spec(tmp_path, '[grid]\nshape = "spiky"\nn = 3\ncount = 300\ncell = 900\nseed = {first = 1, last = 12}\n')
    out = tmp_path / "out"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "sdbd", "sweep", str(spec), "--out", str(out), "--workers", "2"],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    deadline = time.monotonic() + 300
    while len(complete_cases(out)) < 2 and sweep.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(sweep.pid, signal.SIGINT)  # as a terminal does: to the sweep and its workers
    try:
        _, stderr = sweep.communicate(timeout=120)
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
    assert sweep.returncode == 130, stderr
    assert "Traceback" not in stderr and stderr.rstrip().endswith("sdbd sweep: interrupted")
    table = pd.read_csv(out / "results.csv")
    done = int((table["status"] == "done").sum())
    assert len(table) == 12 and done == len(complete_cases(out)) >= 2
    assert set(table["status"]) <= {"done", "missing"}


@pytest.mark.slow  # a sweep command
def test_a_folder_of_other_parameters_under_a_case_name_is_an_error(tmp_path, tools):
    spec = write_spec(tmp_path, '[grid]\nshape = "sphere"\ncount = 3\n')
    case = next(iter(load_spec(spec)))
    folder = tmp_path / "out" / "cases" / case.folder
    folder.mkdir(parents=True)
    (folder / "case.json").write_text(json.dumps({"status": "done", "identity": {"count": 4}}))
    result = tools.run(["sweep", spec, "--out", tmp_path / "out"], tmp_path)
    assert result.returncode == 2
    tools.assert_clean_error(result.stderr, case.folder, "other parameters")
    assert json.loads((folder / "case.json").read_text())["identity"] == {"count": 4}  # left alone


# ---- a failing case, through the Python API ---------------------------------------------------------


@pytest.mark.slow
def test_a_failing_case_is_recorded_with_its_error_and_the_others_are_done(tmp_path, monkeypatch, warm_numba):
    from distributed import Client, LocalCluster

    import sdbd.sweep.case as case_module
    from sdbd.sweep import run_sweep

    real = case_module.deposit

    def deposit_failing_seed_2(config):
        if config.seed == 2:
            raise RuntimeError("injected failure for seed 2")
        return real(config)

    spec = {"grid": {"shape": "spiky", "n": 2, "count": 30, "seed": [1, 2, 3]}}
    monkeypatch.setattr(case_module, "deposit", deposit_failing_seed_2)
    messages = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:  # threads of this process: they see the patched deposit
            table = run_sweep(spec, tmp_path / "out", client=client, progress=True, echo=messages.append)
    assert isinstance(table, pd.DataFrame) and len(table) == 3
    assert table["status"].tolist() == ["done", "failed", "done"]
    failed = table[table["seed"] == 2].iloc[0]
    assert failed["error"] == "RuntimeError: injected failure for seed 2"
    record = json.loads((tmp_path / "out" / failed["folder"] / "case.json").read_text())
    assert record["status"] == "failed" and "deposit_failing_seed_2" in record["traceback"]
    assert any("failed" in m and "injected failure" in m for m in messages)
    assert "3 cases: 3 run, 0 already complete, 1 failed" in messages[-1]
    # the next run retries the failed case only
    monkeypatch.setattr(case_module, "deposit", real)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            table = run_sweep(spec, tmp_path / "out", client=client, progress=False, echo=messages.append)
    assert table["status"].tolist() == ["done", "done", "done"]
    assert "3 cases: 1 run, 2 already complete, 0 failed" in messages[-1]


class DieOnSeed2(WorkerPlugin):
    """Worker plugin of the test below: the worker process exits (as on a crash) at seed 2."""

    name = "test-die-on-seed-2"

    def setup(self, worker) -> None:
        import sdbd.sweep.case as case_module

        real = case_module.deposit

        def deposit(config):
            if config.seed == 2:
                os._exit(3)
            return real(config)

        case_module.deposit = deposit


@pytest.mark.slow
def test_a_case_that_kills_its_worker_is_recorded_and_the_others_are_done(tmp_path, warm_numba):
    from distributed import Client

    from sdbd.sweep import run_sweep
    from sdbd.sweep.runner import _warm_seconds, local_cluster

    spec = {"grid": {"shape": "sphere", "count": 20, "seed": [1, 2, 3]}}
    messages = []
    with local_cluster(1, dashboard=None) as cluster, Client(cluster) as client:  # the sweep's own cluster
        client.register_plugin(DieOnSeed2())
        table = run_sweep(spec, tmp_path / "out", client=client, progress=True, echo=messages.append)
        stats = client.run(numba_cache_stats)
        warmed = client.run(_warm_seconds)
        blas = client.run(numba_blas_state)
    assert table["status"].tolist() == ["done", "failed", "done"]
    assert table.loc[1, "error"].startswith("KilledWorker")
    assert "3 cases: 3 run, 0 already complete, 1 failed" in messages[-1]
    # the worker alive now (restarted after the crashes) ran the warm-up plugin when it joined, then
    # a case, and compiled nothing: every kernel came from numba's cache
    assert len(stats) == 1 and all(seconds is not None for seconds in warmed.values())
    for hits, misses, settle_many_hits in stats.values():
        assert misses == 0 and settle_many_hits == 1 and hits >= 3
    # the plugin prepared the worker's process as the sdbd command does: numba's BLAS probe skipped
    assert list(blas.values()) == [(False, False)]


def numba_blas_state(dask_worker=None) -> tuple[bool, bool]:
    """numba's BLAS flag in this process, and whether its probe imported scipy.linalg."""
    import numba.np.arraymath

    return numba.np.arraymath._HAVE_BLAS, "scipy.linalg" in sys.modules


def numba_cache_stats(dask_worker=None) -> tuple[int, int, int]:
    """Kernels of the engine loaded from numba's cache, kernels compiled for want of it, and the
    loads of the main kernel (`settle_many`), in this process."""
    from numba.core.dispatcher import Dispatcher

    from sdbd.descent.batch import settle_many

    kernels = {
        id(value): value
        for name, module in list(sys.modules.items()) if name.startswith("sdbd.") and module is not None
        for value in vars(module).values() if isinstance(value, Dispatcher)
    }
    hits = sum(sum(k.stats.cache_hits.values()) for k in kernels.values())
    misses = sum(sum(k.stats.cache_misses.values()) for k in kernels.values())
    return hits, misses, sum(settle_many.stats.cache_hits.values())


# ---- the particles of the shapes work: library shapes, mixtures, size distributions, meshes -------


def deposit_with(directory: Path, particle: str, options: list[str], monkeypatch, capsys, count=30, n=3) -> bytes:
    """The positions file of ``sdbd deposit 0.01 1 N PARTICLE COUNT 1 t OPTIONS`` on the 900 cell."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "input").write_text(INPUT_900)
    monkeypatch.chdir(directory)
    args = ["deposit", "0.01", "1", str(n), particle, str(count), "1", "t", "--quiet", *options]
    assert main(args) == 0, capsys.readouterr().err
    return (directory / "positions" / "positionst").read_bytes()


def sphere_radii(path: Path):
    import numpy as np

    return np.loadtxt(path, ndmin=2)[:, 3]


def sweep_in_process(spec: dict, base: Path, out: Path) -> pd.DataFrame:
    """``run_sweep`` on one worker thread of this process (no worker processes to start)."""
    from distributed import Client, LocalCluster

    from sdbd.sweep import run_sweep

    cases = expand(spec, base)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            return run_sweep(cases, out, client=client, progress=False, echo=lambda text: None)


def test_library_shapes_mixtures_and_sizes_expand_with_their_own_columns(tmp_path):
    (tmp_path / "sizes.txt").write_text("0.9 0.5\n1.1 0.5\n")
    cases = list(expand(
        {
            "defaults": {"count": 5},
            "grid": {"shape": ["rod:aspect=4", "rod"], "n": [2, 3]},  # rods ignore n: one case each
            "cases": [
                {"species": [
                    [["spiky:n=3", 0.5], ["cube:n=3", 0.5]],
                    [["spiky", 0.3], {"shape": "cube", "fraction": 0.7, "size": "normal(1,0.05)"}],
                ]},
                {"shape": "sphere", "size": ["lognormal(1,0.2)", "table(sizes.txt)"]},
            ],
        },
        tmp_path,
    ))
    assert [c.parameters["shape"] for c in cases] == ["rod:aspect=4", "rod", "mixture", "mixture", "sphere", "sphere"]
    assert cases[0].config.shape.name == "rod" and cases[0].parameters["n"] is None
    assert len(cases[0].config.shape.radii) != len(cases[1].config.shape.radii)  # aspect 4 is longer
    first, second = cases[2].config.species, cases[3].config.species
    assert [(s.shape.name, s.fraction, s.size) for s in first] == [("spiky", 0.5, None), ("cube", 0.5, None)]
    assert cases[2].parameters["species"] == "spiky:n=3 0.5; cube:n=3 0.5" and cases[2].parameters["n"] is None
    assert second[1].size.kind == "normal" and second[1].size.spread == 0.05
    assert cases[3].parameters["n"] == 3  # "spiky" and "cube" without n= take the sweep's n
    assert cases[4].config.size.kind == "lognormal" and cases[4].parameters["size"] == "lognormal(1,0.2)"
    assert cases[5].config.size.sizes == (0.9, 1.1)  # the table file is relative to the spec
    assert len({c.folder for c in cases}) == 6
    assert all(len(c.folder) <= 200 and "/" not in c.folder and " " not in c.folder for c in cases)
    # a size table's content is the identity, not its name
    (tmp_path / "sizes.txt").write_text("0.8 0.5\n1.2 0.5\n")
    again = list(expand({"cases": [{"shape": "sphere", "size": "table(sizes.txt)", "count": 5}]}, tmp_path))
    assert again[0].folder != cases[5].folder
    table = build_table([(case.parameters, case.folder) for case in cases], {})
    assert table["species"].tolist()[2] == "spiky:n=3 0.5; cube:n=3 0.5"
    assert table["size"].tolist()[4] == "lognormal(1,0.2)" and pd.isna(table["mesh"]).all()


@pytest.mark.slow
def test_library_shape_mixture_and_size_cases_equal_sdbd_deposit(tmp_path, monkeypatch, capsys, warm_numba):
    spec = {
        "defaults": {"count": 30, "cell": 900, "dphi": 0.01, "seed": 1},
        "cases": [
            {"shape": "rod:aspect=4"},
            {"species": [["spiky:n=2", 0.5], ["cube:n=2", 0.5]]},
            {"shape": "sphere", "size": "lognormal(1,0.2)"},
        ],
    }
    table = sweep_in_process(spec, tmp_path, tmp_path / "out")
    assert table["status"].tolist() == ["done"] * 3, table["error"].tolist()
    expected = [
        deposit_with(tmp_path / "rod", "rod:aspect=4", [], monkeypatch, capsys),
        deposit_with(
            tmp_path / "mix", "1", ["--species", "spiky:n=2", "0.5", "--species", "cube:n=2", "0.5"], monkeypatch, capsys
        ),
        deposit_with(tmp_path / "poly", "0", ["--size-distribution", "lognormal(1,0.2)"], monkeypatch, capsys),
    ]
    for (_, row), positions in zip(table.iterrows(), expected):
        assert (tmp_path / "out" / row["folder"] / "positions").read_bytes() == positions, row["folder"]
    spheres = [len(sphere_radii(tmp_path / "out" / folder / "positions")) for folder in table["folder"]]
    assert 30 * 7 < spheres[1] < 30 * 8  # both species: spiky n = 2 has 7 spheres, cube n = 2 has 8
    radii = sphere_radii(tmp_path / "out" / table["folder"][2] / "positions")
    assert radii.std() > 1.0  # the size distribution was applied: not 30 spheres of radius 30
    csv = pd.read_csv(tmp_path / "out" / "results.csv")
    assert csv["species"].tolist()[1] == "spiky:n=2 0.5; cube:n=2 0.5" and csv["size"].tolist()[2] == "lognormal(1,0.2)"


@pytest.mark.slow
def test_a_mesh_case_equals_sdbd_deposit_mesh_and_its_identity_is_the_file_and_options(
    tmp_path, monkeypatch, capsys, warm_numba
):
    from sdbd.mesh import mesh_available

    if not mesh_available():
        pytest.skip("the optional multisphere package ([mesh] extra) is not installed")
    import trimesh

    trimesh.creation.capsule(height=60, radius=30).export(tmp_path / "capsule.stl")
    mesh = {"path": "capsule.stl", "resolution": 30, "spheres": 4}
    spec = {"cases": [{"mesh": mesh, "count": 30, "cell": 900}]}
    table = sweep_in_process(spec, tmp_path, tmp_path / "out")
    row = table.iloc[0]
    assert row["status"] == "done", row["error"]
    assert row["mesh"] == "capsule.stl" and row["mesh_options"] == "resolution=30,spheres=4"
    options = ["--mesh", str(tmp_path / "capsule.stl"), "--resolution", "30", "--spheres", "4"]
    expected = deposit_with(tmp_path / "deposit", "1", options, monkeypatch, capsys)
    assert (tmp_path / "out" / row["folder"] / "positions").read_bytes() == expected
    case = next(iter(expand(spec, tmp_path)))
    assert row["folder"] == f"cases/{case.folder}" and len(case.config.shape.radii) == 4
    other_options = next(iter(expand({"cases": [{"mesh": {**mesh, "spheres": 3}, "count": 30, "cell": 900}]}, tmp_path)))
    assert other_options.folder != case.folder
    trimesh.creation.capsule(height=90, radius=30).export(tmp_path / "capsule.stl")  # same name, other content
    assert next(iter(expand(spec, tmp_path))).folder != case.folder


@pytest.mark.parametrize(
    "line, named",
    [
        ('shape = "rod:aspect=0.5"', ["grid.shape", "rod:aspect=0.5", "aspect"]),
        ('shape = "sphere"\nsize = ["lognormal(1,0.2)", "gauss(1,0.1)"]', ["grid.size", "gauss(1,0.1)", "lognormal(MEAN,SPREAD)"]),
        ('shape = "sphere"\nsize = "normal(-1,0.1)"', ["grid.size", "normal(-1,0.1)", "> 0"]),
        ('species = [["spiky", 0.5], ["cube", 0.4]]', ["grid.species", "sum 0.9", "summing to 1"]),
        ('species = [["spikey", 0.5], ["cube", 0.5]]', ["grid.species", "spikey", "one of sphere"]),
        ('species = "spiky"', ["grid.species", "spiky", "[SHAPE, FRACTION]"]),
        ('species = [["spiky", 0.5], ["cube", 0.5]]\nsize = "normal(1,0.1)"', ["grid.size", "per species"]),
        ('mesh = "missing.stl"', ["grid.mesh", "missing.stl", "existing mesh file"]),
        ('mesh = {path = "missing.stl", colour = 1}', ["grid.mesh", "colour", "no-volume-match"]),
        ('shape = "sphere"\nmesh = "missing.stl"', ["grid.mesh", "either shape or mesh"]),
    ],
)
def test_bad_shape_size_species_and_mesh_values_exit_2_with_one_line(line, named, tmp_path, capsys, tools):
    spec = write_spec(tmp_path, f"[grid]\n{line}\ncount = 5\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    tools.assert_clean_error(capsys.readouterr().err, *named)
    assert not (tmp_path / "out").exists()
