"""numba's on-disk cache of the engine's kernels, kept in step with all of the engine's sources.

numba checks only the time stamp of a kernel's own file before it loads the kernel from its cache.
When a source tree is updated in place (``git pull`` in an editable install) a kernel whose own
file did not change, but whose helpers in another file did, would be loaded as compiled against
the old helpers. So the process's owner (`sdbd.startup.prepare_process`: the ``sdbd`` command, the
sweep's workers, or a Python user who asks) compares a digest of the sources with the one recorded
in ``engine/__pycache__`` and, when they differ, removes the cached kernels under the package's
``__pycache__`` folders (numba's default place for a writable tree; a fresh install writes new
files, whose new time stamps numba notices itself). Importing the kernels only warns
(`warn_if_stale`): it removes nothing. With ``NUMBA_CACHE_DIR`` set, that folder is the user's to
manage: nothing is checked or removed there.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
STAMP = PACKAGE / "__pycache__" / "kernel-sources.sha256"
CACHE_SUFFIXES = (".nbi", ".nbc")


def sources_digest(package: Path = PACKAGE) -> str:
    """SHA-256 of every ``*.py`` under ``package``, with its relative path."""
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


class StaleKernelsWarning(UserWarning):
    """numba's cache in the package was compiled from other sources than the package's own."""


def _cached_kernels(package: Path) -> list[Path]:
    return [path for folder in package.rglob("__pycache__") for path in folder.iterdir()
            if path.suffix in CACHE_SUFFIXES]


def stale_kernels(package: Path = PACKAGE, stamp: Path = STAMP) -> list[Path]:
    """The package's cached kernels if its sources changed since they were recorded in ``stamp``
    (or none were recorded), else none; reads only. Never raises for a missing folder."""
    try:
        if stamp.is_file() and stamp.read_text(encoding="ascii").strip() == sources_digest(package):
            return []
        return _cached_kernels(package)
    except OSError:
        return []


def drop_stale_kernels(package: Path = PACKAGE, stamp: Path = STAMP) -> int:
    """Remove the package's cached kernels if its sources changed since they were recorded, and
    record the sources; returns how many files were removed. Never raises for a read-only or
    missing folder."""
    try:
        digest = sources_digest(package)
        if stamp.is_file() and stamp.read_text(encoding="ascii").strip() == digest:
            return 0
        removed = 0
        for path in _cached_kernels(package):
            path.unlink(missing_ok=True)
            removed += 1
        stamp.parent.mkdir(exist_ok=True)
        scratch = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        scratch.write_text(digest + "\n", encoding="ascii")
        os.replace(scratch, stamp)
        return removed
    except OSError:  # a read-only install: numba keeps its cache elsewhere and checks it itself
        return 0


def warn_if_stale(package: Path = PACKAGE, stamp: Path = STAMP) -> None:
    """Warn (`StaleKernelsWarning`) when numba would load kernels of the package compiled from
    other sources; without ``NUMBA_CACHE_DIR`` only (a cache of the user's is the user's)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    stale = stale_kernels(package, stamp)
    if stale:
        warnings.warn(
            f"numba's cache of sdbd's kernels ({len(stale)} files under {package}) was compiled from "
            "other sources (an update in place): run any sdbd command once, or call "
            "sdbd.startup.prepare_process() before loading the kernels, to drop it",
            StaleKernelsWarning, stacklevel=2,
        )
