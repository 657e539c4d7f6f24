"""Running a sweep on Dask: skip the complete cases, fan the rest out, write each as it returns.

By default a `distributed.LocalCluster` with one single-threaded worker process per core is started
and stopped here; ``scheduler=ADDRESS`` (or ``client=``) uses an existing cluster instead, e.g. one
that dask-jobqueue started on SLURM or PBS. numba compiles (or loads its cache) once in this process
before anything is submitted, and once on each worker when it joins (`WarmNumba`), never per case.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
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
    spec: str | os.PathLike | dict | list[Case],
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
    ``scheduler``, or through ``client``. Failed cases are recorded with their error. Writes
    ``out/results.csv``, ``out/results.parquet`` and ``out/plots/*.png``.
    """
    echo = echo or (lambda text: print(text, file=sys.stderr))
    check_dashboard(dashboard)
    cases = spec if isinstance(spec, list) else expand(spec) if isinstance(spec, dict) else load_spec(spec)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError("workers", workers, "a whole number >= 1")
    if workers is not None and (scheduler or client):
        raise ConfigError("workers", workers, "only with the local cluster (not with --scheduler)")
    out = Path(out)
    with locked(out):
        remove_leftovers(out)
        records: dict[str, dict] = {}
        todo: list[Case] = []
        for case in cases:
            record = read_record(out, case)
            if is_complete(out, case, record):
                records[case.folder] = record
            else:
                todo.append(case)
        skipped = len(cases) - len(todo)
        interrupted = False
        if not todo:
            echo(f"nothing to run: all {len(cases)} cases are complete in {out}")
        else:
            if skipped:
                echo(f"{skipped} of {len(cases)} cases already complete in {out}; running {len(todo)}")
            try:
                _fan_out(todo, out, records, workers, scheduler, client, dashboard, progress, echo)
            except KeyboardInterrupt:
                interrupted = True
            for case in todo:  # a case written just as Ctrl-C came is on disk, not yet in records
                record = None if case.folder in records else read_record(out, case)
                if record and (record["status"] == "failed" or is_complete(out, case, record)):
                    records[case.folder] = record
        table = build_table(cases, records)
        try:
            if write_table(table, out) or not (out / "plots").is_dir():
                plot_sweep(table, out / "plots")
        except OSError as error:
            raise ConfigError("out", str(out), f"a folder the sweep can write ({error})") from None
    ran = len(table) - skipped - int((table["status"] == "missing").sum())
    failed = int((table["status"] == "failed").sum())
    if todo:
        echo(
            f"{len(cases)} cases: {ran} run, {skipped} already complete, {failed} failed; "
            f"table {out / 'results.csv'}, plots in {out / 'plots'}"
        )
    if interrupted:
        raise KeyboardInterrupt
    return table


def _fan_out(todo, out, records, workers, scheduler, client, dashboard, progress, echo) -> None:
    """Run ``todo`` on the cluster; write each case's folder as soon as it is back."""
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
            _run_on(client, todo, out, records, progress, echo)
        finally:
            if own_client:
                client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _run_on(client: Client, todo, out, records, progress, echo) -> None:
    client.register_plugin(WarmNumba())
    warm = [s for s in client.run(_warm_seconds).values() if s is not None]
    if warm:
        spread = f"{min(warm):.1f}" + (f"–{max(warm):.1f}" if max(warm) - min(warm) >= 0.05 else "")
        started = f"engine start-up {spread} s each"
    else:
        started = "none yet: cases wait for workers to join"
    echo(f"{_count(len(warm), 'worker')} ready ({started}); Dask dashboard: {client.dashboard_link}")
    began = time.perf_counter()
    futures = {
        client.submit(run_case, case.config, key=(TASK_PREFIX, case.key), pure=False): case for case in todo
    }
    with _interrupt_flag() as interrupted, Reporter(len(todo), enabled=progress, echo=echo) as report:
        for future in as_completed(futures):
            case = futures.pop(future)
            if future.status == "error":
                error = future.exception()
                outcome = Outcome("failed", error=f"{type(error).__name__}: {error}")
            else:
                outcome = future.result()
            future.release()
            try:
                records[case.folder] = write_case(out, case, outcome)
            except OSError as error:
                raise ConfigError("out", str(out), f"a folder the sweep can write ({error})") from None
            report(case.folder, outcome.status, outcome.error)
            if interrupted.is_set():  # a Ctrl-C that Python swallowed (it came in a gc callback)
                raise KeyboardInterrupt
    echo(f"ran {_count(len(todo), 'case')} in {time.perf_counter() - began:.2f} s on {_count(len(warm), 'worker')}")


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
