"""The engine in a background thread: start, pause, resume, reset, a speed limit, errors captured.

The numba kernels release the GIL, so a deposition runs in a worker thread while the web server
stays responsive. Every run has its own `Deposition`, its own stop and pause events and a run
number; settled particles are queued with that number, so a particle of a run that was reset a
moment ago is never mixed into the next one, and a reset never waits for a running step (or the
first compilation) to finish.

The GUI reads `WorkerStatus` snapshots and drains the queue (`drain`); nothing here touches viser.
"""

from __future__ import annotations

import collections
import logging
import re
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sdbd.config import Config
from sdbd.deposition import Deposition

log = logging.getLogger("sdbd.app")


def cannot_start(error: BaseException) -> str | None:
    """The one-line cause when ``error`` is one that no GUI value causes or fixes: the engine's
    code cannot be imported or compiled (a missing module, a numba typing or lowering failure),
    seen anywhere in the chain of causes; None for any other error."""
    from numba.core.errors import NumbaError

    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, (ImportError, NumbaError)):
            text = re.sub(r"\x1b\[[0-9;]*m", "", str(error))  # numba colours its messages
            lines = [line.strip() for line in text.splitlines() if line.strip()]
            return f"{type(error).__name__}: {lines[0] if lines else ''}".rstrip(": ")
        error = error.__cause__ or error.__context__
    return None


#: Statuses of a run, in the words the GUI shows.
IDLE, STARTING, RUNNING, PAUSING, PAUSED, DONE, STOPPED, ERROR = (
    "idle", "starting", "running", "pausing", "paused", "done", "stopped", "error",
)


@dataclass(frozen=True)
class WorkerStatus:
    """A consistent snapshot of the current run."""

    run_id: int
    state: str
    settled: int
    count: int
    rate: float  # particles per second over the last few seconds
    elapsed: float  # seconds of running (pauses excluded)
    total_events: int
    error: str | None
    first_step_seconds: float | None  # time to the first particle (compilation included)


@dataclass(frozen=True)
class FixedSpheres:
    """A run's fixed spheres (walls, a rough floor, boundary spheres), queued before its first
    particle: they are in the pile from the start."""

    centres: np.ndarray
    radii: np.ndarray


class _Run:
    def __init__(self, run_id: int, config: Config) -> None:
        self.run_id = run_id
        self.config = config
        self.stop = threading.Event()
        self.go = threading.Event()  # set: running, clear: paused
        self.halted = False  # the thread saw ``go`` clear between two particles (a true pause)
        self.lock = threading.RLock()  # guards `deposition` (step vs. traces)
        self.deposition: Deposition | None = None
        self.state = STARTING
        self.error: str | None = None
        self.settled = 0
        self.total_events = 0
        self.times: collections.deque[float] = collections.deque(maxlen=4096)
        self.started = time.monotonic()
        self.run_seconds = 0.0
        self.first_step_seconds: float | None = None
        self.thread: threading.Thread | None = None


class Worker:
    """Runs depositions one at a time in a daemon thread.

    Parameters
    ----------
    deposition_factory : callable, optional
        ``Config -> Deposition`` (tests inject failures here).
    on_error : callable, optional
        Called with the message and a flag, from the worker thread, when a run fails; the flag is
        True when the engine cannot start at all (`cannot_start`, before the run's first particle;
        the message is then that one-line cause).
    """

    def __init__(
        self,
        deposition_factory: Callable[[Config], Deposition] = Deposition,
        on_error: Callable[[str, bool], None] | None = None,
    ) -> None:
        self._factory = deposition_factory
        self._on_error = on_error
        self._lock = threading.Lock()
        self._queue: collections.deque = collections.deque()
        self._run: _Run | None = None
        self._next_id = 0
        self.speed_limit = 0.0  # particles per second, 0: no limit

    # ---- control ----------------------------------------------------------------------------

    def start(self, config: Config, *, paused: bool = False) -> int:
        """Stop the current run (without waiting for it) and start ``config``; returns the run id."""
        with self._lock:
            self._stop_locked()
            self._next_id += 1
            run = _Run(self._next_id, config)
            if not paused:
                run.go.set()
            run.thread = threading.Thread(
                target=self._main, args=(run,), name=f"sdbd-worker-{run.run_id}", daemon=True
            )
            self._run = run
            self._queue.clear()
            run.thread.start()
            return run.run_id

    def pause(self) -> None:
        with self._lock:
            run = self._run
            if run is not None and run.state in (STARTING, RUNNING):
                run.go.clear()

    def resume(self) -> None:
        with self._lock:
            run = self._run
            if run is not None and run.state in (STARTING, RUNNING, PAUSED):
                run.go.set()

    def stop(self) -> None:
        """Stop the current run (it finishes the particle it is settling, then exits)."""
        with self._lock:
            self._stop_locked()

    def _stop_locked(self) -> None:
        run = self._run
        if run is None:
            return
        run.stop.set()
        run.go.set()  # wake a paused run so it can exit
        if run.state not in (DONE, ERROR):
            run.state = STOPPED
        self._queue.clear()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the current run's thread; True when it has ended."""
        run = self._run
        if run is None or run.thread is None:
            return True
        run.thread.join(timeout)
        return not run.thread.is_alive()

    # ---- results ----------------------------------------------------------------------------

    @property
    def run_id(self) -> int:
        run = self._run
        return 0 if run is None else run.run_id

    @property
    def config(self) -> Config | None:
        run = self._run
        return None if run is None else run.config

    def drain(self, limit: int | None = None) -> tuple[int, list]:
        """Settled particles queued since the last call: ``(run_id, [Settled, ...])``; a run's
        `FixedSpheres` come first."""
        with self._lock:
            run_id = self.run_id
            items = []
            while self._queue and (limit is None or len(items) < limit):
                rid, settled = self._queue.popleft()
                if rid == run_id:
                    items.append(settled)
            return run_id, items

    def status(self) -> WorkerStatus:
        with self._lock:
            run = self._run
            if run is None:
                return WorkerStatus(0, IDLE, 0, 0, 0.0, 0.0, 0, None, None)
            now = time.monotonic()
            state = run.state
            if state in (STARTING, RUNNING) and not run.go.is_set():
                # paused only once the thread stands between two particles
                state = PAUSED if run.halted else PAUSING
            rate = 0.0
            if state == RUNNING and run.times:
                window = min(3.0, now - run.times[0])
                recent = sum(1 for t in run.times if t > now - window)
                rate = recent / window if window > 0.05 else 0.0
            return WorkerStatus(
                run.run_id, state, run.settled, run.config.count, rate, run.run_seconds,
                run.total_events, run.error, run.first_step_seconds,
            )

    # ---- access to the deposition (traces) ----------------------------------------------------

    def with_deposition(self, function: Callable[[Deposition], object]):
        """Call ``function(deposition)`` between two steps of the current run; raises
        RuntimeError when there is no deposition yet."""
        run = self._run
        if run is None or run.deposition is None:
            raise RuntimeError("no pile yet: start a deposition first")
        with run.lock:
            return function(run.deposition)

    # ---- the thread -------------------------------------------------------------------------

    def _main(self, run: _Run) -> None:
        try:
            deposition = self._factory(run.config)
            with run.lock:
                run.deposition = deposition
            if deposition.fixed_counts:
                packing = deposition.packing()
                fixed = packing.particle < 0
                with self._lock:
                    if not run.stop.is_set():
                        self._queue.append((run.run_id, FixedSpheres(packing.centres[fixed], packing.radii[fixed])))
            last = None
            while not run.stop.is_set() and not deposition.done:
                with self._lock:  # pause() clears ``go`` under the same lock
                    run.halted = not run.go.is_set()
                if run.halted:
                    run.go.wait(0.1)
                    last = None
                    continue
                if run.stop.is_set():
                    break
                self._throttle(run, last)
                if run.stop.is_set() or not run.go.is_set():
                    continue
                t0 = time.monotonic()
                with run.lock:
                    settled = deposition.step()
                    run.settled = deposition.settled
                    run.total_events = deposition.total_events
                t1 = time.monotonic()
                last = t0
                run.run_seconds += t1 - t0
                if run.first_step_seconds is None:
                    run.first_step_seconds = t1 - run.started
                with self._lock:
                    if run.stop.is_set():
                        break
                    run.times.append(t1)
                    if run.state == STARTING:
                        run.state = RUNNING
                    self._queue.append((run.run_id, settled))
            with self._lock:
                if not run.stop.is_set():
                    run.state = DONE
        except Exception as error:  # an engine error must not kill the server
            message = f"{type(error).__name__}: {error}"
            cause = cannot_start(error) if run.first_step_seconds is None else None
            if cause is None:
                log.error("deposition run %d failed: %s\n%s", run.run_id, message, traceback.format_exc())
            else:  # `serve` prints the cause and exits; the traceback only for debugging
                log.debug("the engine cannot start: %s", traceback.format_exc())
            with self._lock:
                run.error = message
                run.state = ERROR
            if self._on_error is not None:
                try:
                    self._on_error(message if cause is None else cause, cause is not None)
                except Exception:  # pragma: no cover - the reporter itself failed
                    log.exception("error reporter failed")

    def _throttle(self, run: _Run, last: float | None) -> None:
        limit = self.speed_limit
        if not limit or limit <= 0 or last is None:
            return
        due = last + 1.0 / limit
        while not run.stop.is_set() and run.go.is_set():
            wait = due - time.monotonic()
            if wait <= 0:
                return
            time.sleep(min(wait, 0.05))
