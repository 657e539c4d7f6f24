"""Running a sweep on Dask: skip the complete cases, fan the rest out, write each as it returns.

By default a `distributed.LocalCluster` with one single-threaded worker process per core is started
and stopped here; ``scheduler=ADDRESS`` (or ``client=``) uses an existing cluster instead, e.g. one
that dask-jobqueue started on SLURM or PBS. numba compiles (or loads its cache) once in this process
before anything is submitted, and once on each worker when it joins (`WarmNumba`), never per case.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Collection, Iterator
from pathlib import Path

import dask
import pandas as pd
from distributed import Client, LocalCluster, WorkerPlugin, as_completed

from ..errors import ConfigError
from ..startup import prepare_process
from .case import Outcome, run_case, warm_up
from .plots import plot_sweep
from .progress import Reporter
from .identity import Case
from .spec import expand, load_spec
from .store import is_complete, locked, read_record, remove_leftovers, write_case
from .table import build_table, write_table

TASK_PREFIX = "sdbd-case"
"""Key prefix of the case tasks: their progress bar on the Dask dashboard."""
SUBMITTED_AHEAD = 256
"""Cases on the cluster at most (submitted, not yet back): the rest wait in this process as
`Case` objects, so the scheduler holds a bounded batch whatever the sweep's size."""


class WarmNumba(WorkerPlugin):
    """Load (or compile) the engine's numba kernels on a worker when it joins, in a thread so the
    worker keeps answering the scheduler meanwhile; ``seconds`` is what it took there. A worker of
    a sweep runs sdbd's cases only, so it first prepares its process as the ``sdbd`` command does
    (`sdbd.startup.prepare_process`, in the thread that then loads the kernels)."""

    name = "sdbd-warm-numba"

    def __init__(self) -> None:
        self.seconds: float | None = None

    async def setup(self, worker) -> None:
        self.seconds = await asyncio.get_running_loop().run_in_executor(None, _prepare_and_warm_up)


def _prepare_and_warm_up() -> float:
    prepare_process()
    return warm_up()


class IgnoreInterrupt(WorkerPlugin):
    """Workers of the sweep's own cluster ignore Ctrl-C (the terminal sends it to all of them): the
    sweep process handles it, writes the table and stops them."""

    name = "sdbd-ignore-interrupt"

    async def setup(self, worker) -> None:  # runs in the worker's main thread
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _warm_seconds(dask_worker) -> float | None:
    return dask_worker.plugins[WarmNumba.name].seconds


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def local_cluster(workers: int, dashboard: str | None = "127.0.0.1:0") -> LocalCluster:
    """``workers`` single-threaded worker processes on this machine.

    Each worker holds one case at a time (worker-saturation 1), so a case that kills its worker
    takes no queued case down with it; such a case is retried once on a fresh worker
    (allowed-failures 1) and then recorded as failed (KilledWorker).
    """
    settings = {"distributed.scheduler.worker-saturation": 1.0, "distributed.scheduler.allowed-failures": 1}
    with dask.config.set(settings):
        try:
            return LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=dashboard, silence_logs=logging.ERROR,  # no shutdown chatter
            )
        except RuntimeError as error:  # "Cluster failed to start"
            if not isinstance(error.__cause__, OSError):  # not an address that cannot be bound
                raise
            raise ConfigError("dashboard", dashboard, f"{DASHBOARD_ALLOWED} ({error.__cause__})") from None


DASHBOARD_ALLOWED = "HOST:PORT, an address of this machine and a port in 0..65535 (0: a free one), e.g. 127.0.0.1:8787"


def check_dashboard(address: str | None) -> None:
    """``HOST:PORT`` with a port in 0..65535 (None: no dashboard), else a `ConfigError`; whether
    HOST is this machine's shows when the cluster starts (`local_cluster`)."""
    if address is None:
        return
    host, sep, port = str(address).rpartition(":")
    if not (isinstance(address, str) and sep and host.strip() and port.isdigit() and int(port) <= 65535):
        raise ConfigError("dashboard", address, DASHBOARD_ALLOWED)


def run_sweep(
    spec: str | os.PathLike | dict | Collection[Case],
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Client | None = None,
    dashboard: str = "127.0.0.1:0",
    progress: bool = True,
    echo: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Run the sweep ``spec`` (a TOML path, its dict, or cases) into ``out``; return the table.

    Cases already complete in ``out`` are skipped; the others run as Dask tasks on a local cluster
    of ``workers`` single-threaded processes (default: one per core), on the cluster at
    ``scheduler``, or through ``client``. The cases are made as they are submitted (`Sweep`), at
    most `SUBMITTED_AHEAD` ahead, so the first runs at once whatever the sweep's size. Failed
    cases (and combinations of values that are not a valid case) are recorded with their error.
    Writes ``out/results.csv``, ``out/results.parquet`` and ``out/plots/*.png``.
    """
    echo = echo or (lambda text: print(text, file=sys.stderr))
    check_dashboard(dashboard)
    cases = expand(spec) if isinstance(spec, dict) else load_spec(spec) if isinstance(spec, (str, os.PathLike)) else spec
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError("workers", workers, "a whole number >= 1")
    if workers is not None and (scheduler or client):
        raise ConfigError("workers", workers, "only with the local cluster (not with --scheduler)")
    out = Path(out)
    with locked(out):
        remove_leftovers(out)
        rows: list[tuple[dict, str]] = []  # each case's parameters and folder, in spec order: the table
        records: dict[str, dict] = {}
        pending: dict[str, Case] = {}  # handed to the fan-out, not yet written
        skipped = 0

        def to_run() -> Iterator[Case]:
            """The cases to run, made one at a time; the complete ones are recorded on the way."""
            nonlocal skipped
            for case in cases:
                rows.append((case.parameters, case.folder))
                record = read_record(out, case)
                if is_complete(out, case, record):
                    records[case.folder] = record
                    skipped += 1
                else:
                    pending[case.folder] = case
                    yield case

        waiting = to_run()
        first = next(waiting, None)
        interrupted = False
        if first is None:
            echo(f"nothing to run: all {len(rows)} cases are complete in {out}")
        else:
            try:
                _fan_out(itertools.chain([first], waiting), len(cases) - skipped, out, records, pending,
                         workers, scheduler, client, dashboard, progress, echo)
            except KeyboardInterrupt:
                interrupted = True
            for case in pending.values():  # a case written just as Ctrl-C came is on disk, not yet in records
                record = None if case.folder in records else read_record(out, case)
                if record and (record["status"] == "failed" or is_complete(out, case, record)):
                    records[case.folder] = record
            pending.clear()
        table = build_table(rows, records)
        try:
            if write_table(table, out) or not (out / "plots").is_dir():
                plot_sweep(table, out / "plots")
        except OSError as error:
            raise ConfigError("out", str(out), f"a folder the sweep can write ({error})") from None
    ran = len(table) - skipped - int((table["status"] == "missing").sum())
    failed = int((table["status"] == "failed").sum())
    if first is not None:
        echo(
            f"{len(table)} cases: {ran} run, {skipped} already complete, {failed} failed; "
            f"table {out / 'results.csv'}, plots in {out / 'plots'}"
        )
    if interrupted:
        raise KeyboardInterrupt
    return table


def _fan_out(todo, most, out, records, pending, workers, scheduler, client, dashboard, progress, echo) -> None:
    """Run the cases ``todo`` (at most ``most`` of them) on the cluster; write each case's folder
    as soon as it is back (and drop it from ``pending``)."""
    seconds = warm_up()
    echo(f"engine ready in this process in {seconds:.1f} s (numba kernels compiled or loaded from the cache)")
    cluster = None
    try:
        if client is None:
            if scheduler:
                try:
                    client = Client(scheduler, timeout="30s")
                except (OSError, ValueError, TypeError) as error:
                    allowed = f"the address of a running Dask scheduler, e.g. tcp://host:8786 ({error})"
                    raise ConfigError("scheduler", scheduler, allowed) from None
            else:
                cluster = local_cluster(workers or default_workers(), dashboard)
                client = Client(cluster)
                client.register_plugin(IgnoreInterrupt())
            own_client = True
        else:
            own_client = False
        try:
            _run_on(client, todo, most, out, records, pending, progress, echo)
        finally:
            if own_client:
                client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _run_on(client: Client, todo, most, out, records, pending, progress, echo) -> None:
    client.register_plugin(WarmNumba())
    warm = [s for s in client.run(_warm_seconds).values() if s is not None]
    if warm:
        spread = f"{min(warm):.1f}" + (f"–{max(warm):.1f}" if max(warm) - min(warm) >= 0.05 else "")
        started = f"engine start-up {spread} s each"
    else:
        started = "none yet: cases wait for workers to join"
    echo(f"{_count(len(warm), 'worker')} ready ({started}); Dask dashboard: {client.dashboard_link}")
    began = time.perf_counter()
    futures: dict = {}
    running = as_completed()

    def submit(cases: int) -> None:
        """Make and submit the next ``cases`` valid cases (the waiting ones are not made yet); a
        combination of values that is not a valid case is recorded as failed, not run."""
        while cases:
            case = next(todo, None)
            if case is None:  # all made: the bar's total is now exact
                report.expect(report.done + len(futures))
                return
            if case.config is None:
                record(case, Outcome("failed", error=case.error))
                continue
            future = client.submit(run_case, case.config, key=(TASK_PREFIX, case.key), pure=False)
            futures[future] = case
            running.add(future)
            cases -= 1

    def record(case: Case, outcome: Outcome) -> None:
        try:
            records[case.folder] = write_case(out, case, outcome)
        except OSError as error:
            raise ConfigError("out", str(out), f"a folder the sweep can write ({error})") from None
        del pending[case.folder]
        report(case.folder, outcome.status, outcome.error)

    done = 0
    with _interrupt_flag() as interrupted, Reporter(most, enabled=progress, echo=echo) as report:
        submit(SUBMITTED_AHEAD)
        for future in running:
            submit(1)  # one more for each one back: at most SUBMITTED_AHEAD on the cluster
            case = futures.pop(future)
            if future.status == "error":
                error = future.exception()
                outcome = Outcome("failed", error=f"{type(error).__name__}: {error}")
            else:
                outcome = future.result()
            future.release()
            record(case, outcome)
            done += 1
            if interrupted.is_set():  # a Ctrl-C that Python swallowed (it came in a gc callback)
                raise KeyboardInterrupt
    echo(f"ran {_count(done, 'case')} in {time.perf_counter() - began:.2f} s on {_count(len(warm), 'worker')}")


@contextlib.contextmanager
def _interrupt_flag():
    """An event set by Ctrl-C while the cases run, besides the usual KeyboardInterrupt: Python
    swallows that exception when the signal lands in a callback it cannot raise from (Dask's
    garbage-collection hook), and the flag then stops the sweep at the next finished case."""
    interrupted = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield interrupted
        return

    def on_interrupt(signum, frame):
        interrupted.set()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_interrupt)
    try:
        yield interrupted
    finally:
        signal.signal(signal.SIGINT, previous)


def _count(number: int, noun: str) -> str:
    return f"{number} {noun}" + ("" if number == 1 else "s")
