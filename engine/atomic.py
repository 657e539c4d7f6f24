"""Atomic file writes: write to a temporary file beside the target, then rename over it.

A reader (or a crash) never sees a half-written file; output produced before stays valid.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
import time
from pathlib import Path

STALE_AGE = 600.0
"""Seconds after which a temporary file without a writer's process id counts as stale (left by a
kill of an older sdbd); one with an id is stale as soon as that process is gone."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, another user's
        return True
    return True


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary copies ``.<name>.<pid>-XXXX.tmp`` of ``path`` left by a killed writer
    (its process is gone), and older ones without a pid (``.<name>.XXXX.tmp``) after `STALE_AGE`;
    returns what was removed. A live writer's temporary is never touched."""
    path = Path(path)
    removed = []
    try:
        candidates = list(path.parent.glob(f".{glob_escape(path.name)}.*.tmp"))
    except OSError:
        return removed
    now = time.time()
    for tmp in candidates:
        middle = tmp.name[len(path.name) + 2 : -len(".tmp")]
        pid_text, dash, _ = middle.partition("-")
        try:
            if dash and pid_text.isdigit():
                stale = int(pid_text) != os.getpid() and not _alive(int(pid_text))
            else:
                stale = now - tmp.stat().st_mtime > STALE_AGE
            if stale:
                tmp.unlink()
                removed.append(tmp)
        except OSError:
            continue
    return removed


def glob_escape(name: str) -> str:
    """``name`` with the glob metacharacters made literal."""
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


class AtomicFile:
    """A temporary file beside ``path``, open for writing as ``handle``: `commit` replaces ``path``
    with it atomically (after flush and fsync), `discard` removes it. A device, pipe or folder at
    ``path`` is never replaced (an OSError). For a file written over a long time (the positions
    file of a running deposition); `atomic_write` is the usual form."""

    def __init__(self, path: str | os.PathLike, mode: str = "w", **open_kwargs) -> None:
        path = Path(path)
        if path.exists() and not path.is_file():
            raise OSError(errno.EINVAL, "not a regular file (a device, pipe or folder is never replaced)", str(path))
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        fd, self.temporary = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}-", suffix=".tmp", dir=path.parent)
        self.path = path
        try:
            self.handle = os.fdopen(fd, mode, **open_kwargs)
        except BaseException:
            os.close(fd)
            os.unlink(self.temporary)
            raise

    def commit(self) -> None:
        """Flush, fsync and close the temporary file, then rename it over ``path`` (on a failure it
        is removed and the OSError raised; ``path`` is then as before)."""
        try:
            with self.handle:
                self.handle.flush()
                os.fsync(self.handle.fileno())
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.temporary, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
            os.replace(self.temporary, self.path)
        except BaseException:
            self.discard()
            raise

    def discard(self) -> None:
        """Close and remove the temporary file (``path`` stays as it was)."""
        with contextlib.suppress(OSError, ValueError):
            self.handle.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.temporary)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs):
    """Open a temporary file for writing; on success it replaces ``path`` atomically. A device,
    pipe or folder at ``path`` is never replaced (an OSError)."""
    file = AtomicFile(path, mode, **open_kwargs)
    try:
        yield file.handle
    except BaseException:
        file.discard()
        raise
    file.commit()


def append_line(path: str | os.PathLike, line: str) -> None:
    """Append one line (the original's state and cms files grow by one line per run)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="ascii") as handle:
        handle.write(line.rstrip("\n") + "\n")
