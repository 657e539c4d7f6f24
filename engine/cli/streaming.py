"""What ``deposit`` writes at its end, kept up to date while the run goes on, so that a stop (or the
end) costs the same at any pile size.

A settled particle never moves again, so its spheres' lines of the positions file can be written as
soon as it has settled: `PositionsWriter` formats them in a background thread into the temporary
file of the atomic write (`sdbd.atomic.AtomicFile`), and the end only formats the tail, flushes and
renames. The intersection count of the state file is kept by `OverlapTally`, each new sphere
against those before it. Both give the bytes the whole-pile functions give
(`sdbd.packing_files.write_positions`, `sdbd.pile.Pile.overlaps`).
"""

from __future__ import annotations

import os
import threading

from ..atomic import AtomicFile
from ..packing_files import WRITE_CHUNK, position_lines
from ..pile import Pile

BACKLOG_SPHERES = 2 * WRITE_CHUNK
"""Spheres settled but not yet written at most: beyond, the run waits for the writer, so the tail a
stop must write stays small (formatting takes 3-12 µs per sphere) whatever the writer's speed."""
SYNC_BYTES = 64 * 2**20
"""The writer syncs the file to disk after every so many bytes, so the final fsync has little left."""


class PositionsWriter:
    """The positions file of a growing ``pile``, written in a background thread.

    `advance` says that the first spheres of the pile are final (called by the run after each of
    its steps; it waits while more than `BACKLOG_SPHERES` are unwritten); `finish` writes the rest
    and renames the file into place, or returns why it could not (the file at ``path`` is then as
    before: nothing half-written); `discard` drops it.
    """

    def __init__(self, path: str | os.PathLike, pile: Pile, backlog: int | None = None) -> None:
        self.pile = pile
        self.backlog = BACKLOG_SPHERES if backlog is None else backlog
        self.error: OSError | None = None
        self._final = 0  # spheres known to be final
        self._written = 0
        self._closing = False
        self._changed = threading.Condition()
        self._file: AtomicFile | None = None
        self._thread: threading.Thread | None = None
        try:
            self._file = AtomicFile(path, "w", encoding="ascii", newline="\n")
        except OSError as error:
            self.error = error
            return
        self._thread = threading.Thread(target=self._write_loop, name="sdbd-positions", daemon=True)
        self._thread.start()

    @property
    def written(self) -> int:
        """Spheres written so far."""
        return self._written

    def advance(self, spheres: int, stopping=lambda: False) -> None:
        """The first ``spheres`` spheres of the pile are final; wait while more than ``backlog`` of
        them are unwritten (unless ``stopping()``: the tail is then written by `finish`)."""
        with self._changed:
            self._final = max(self._final, spheres)
            self._changed.notify_all()
            while (self._thread is not None and self.error is None and not stopping()
                   and self._final - self._written > self.backlog):
                self._changed.wait(0.05)

    def finish(self, spheres: int) -> OSError | None:
        """Write the spheres up to ``spheres``, then flush, fsync and rename the file into place;
        returns the OSError that stopped it (the file at the path is then untouched), or None."""
        self.advance(spheres, stopping=lambda: True)
        with self._changed:
            self._closing = True
            self._changed.notify_all()
        if self._thread is not None:
            self._thread.join()
        if self._file is None:
            return self.error
        if self.error is not None:
            self._file.discard()
            return self.error
        try:
            self._file.commit()
        except OSError as error:
            self.error = error
        return self.error

    def discard(self) -> None:
        """Stop writing and remove the temporary file (after an exception in the run)."""
        with self._changed:
            self._closing = True
            self.error = self.error or OSError("discarded")
            self._changed.notify_all()
        if self._thread is not None:
            self._thread.join()
        if self._file is not None:
            self._file.discard()

    def _write_loop(self) -> None:
        unsynced = 0
        while True:
            with self._changed:
                while self._written == self._final and not self._closing:
                    self._changed.wait()
                if self.error is not None or (self._written == self._final and self._closing):
                    return
                start, stop = self._written, min(self._final, self._written + WRITE_CHUNK)
            try:
                text = position_lines(self.pile.centres[start:stop], self.pile.radii[start:stop])
                self._file.handle.write(text)
                unsynced += len(text)
                if unsynced >= SYNC_BYTES:
                    self._file.handle.flush()
                    os.fdatasync(self._file.handle.fileno())
                    unsynced = 0
            except OSError as error:
                with self._changed:
                    self.error = error
                    self._changed.notify_all()
                return
            with self._changed:
                self._written = stop
                self._changed.notify_all()


class OverlapTally:
    """The overlapping sphere pairs of a growing ``pile`` (by more than ``tolerance``) and the
    deepest overlap, counted as spheres are added: `update` counts the pairs of each new sphere
    with those before it, so the total is `Pile.overlaps` of the whole pile."""

    def __init__(self, pile: Pile, tolerance: float) -> None:
        self.pile = pile
        self.tolerance = tolerance
        self.pairs = 0
        self.worst = 0.0
        self.counted = 0

    def update(self) -> None:
        """Count the pairs of the spheres added since the last call."""
        if self.pile.count > self.counted:
            pairs, worst = self.pile.overlaps(self.tolerance, first=self.counted)
            self.pairs += int(pairs)
            self.worst = max(self.worst, float(worst))
            self.counted = self.pile.count
