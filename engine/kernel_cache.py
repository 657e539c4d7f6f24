"""numba's on-disk cache of the engine's kernels, kept in step with all of the engine's sources.

numba checks only the time stamp of a kernel's own file before it loads the kernel from its cache.
When a source tree is updated in place (``git pull`` in an editable install) a kernel whose own
file did not change, but whose helpers in another file did, would be loaded as compiled against
the old helpers. So on import the engine compares a digest of its sources with the one recorded
in ``engine/__pycache__`` and, when they differ, removes the cached kernels under the package's
``__pycache__`` folders (numba's default place for a writable tree; a fresh install writes new
files, whose new time stamps numba notices itself). With ``NUMBA_CACHE_DIR`` set, that folder is
the user's to manage: nothing is removed there.
"""

from __future__ import annotations

import hashlib
import os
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


def drop_stale_kernels(package: Path = PACKAGE, stamp: Path = STAMP) -> int:
    """Remove the package's cached kernels if its sources changed since they were recorded;
    returns how many files were removed. Never raises for a read-only or missing folder."""
    try:
        digest = sources_digest(package)
        if stamp.is_file() and stamp.read_text(encoding="ascii").strip() == digest:
            return 0
        removed = 0
        for folder in package.rglob("__pycache__"):
            for path in folder.iterdir():
                if path.suffix in CACHE_SUFFIXES:
                    path.unlink(missing_ok=True)
                    removed += 1
        stamp.parent.mkdir(exist_ok=True)
        scratch = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        scratch.write_text(digest + "\n", encoding="ascii")
        os.replace(scratch, stamp)
        return removed
    except OSError:  # a read-only install: numba keeps its cache elsewhere and checks it itself
        return 0
