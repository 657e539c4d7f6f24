"""The sweep's folder: one folder per case under ``DIR/cases``, each written whole or not at all.

A case folder holds ``positions`` (the original's format, written by
`sdbd.packing_files.write_positions`, as ``sdbd deposit`` writes it) and ``case.json`` (status,
parameters, identity, figures, run figures, the positions file's SHA-256). It is assembled in a
hidden ``.partial-*`` folder beside it, synced, then renamed into place: a crash (even SIGKILL)
leaves either the previous state or the whole case. A folder counts as complete only when its
``case.json`` says ``done``, names the same identity and the positions file has the recorded hash.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path

from ..atomic import atomic_write
from ..config import SPEC_FILE_BYTES, positions_text_limit
from ..errors import ConfigError
from ..packing_files import write_positions
from ..reading import file_digest, read_text
from .case import Outcome
from .identity import Case

CASES = "cases"
CASE_FILE = "case.json"
POSITIONS = "positions"
_PARTIAL = ".partial-"
_STALE = ".stale-"


def case_folder(out: Path, case: Case) -> Path:
    return out / CASES / case.folder


def read_record(out: Path, case: Case) -> dict | None:
    """The case's record (``case.json``) when its folder is there and readable, else None.

    A record of other parameters under this case's name is an error: the folder belongs to
    another sweep (or was edited), and overwriting it would lose it.
    """
    folder = case_folder(out, case)
    try:
        record = json.loads(read_text(folder / CASE_FILE, "case record", SPEC_FILE_BYTES, errors="strict"))
    except (ConfigError, ValueError, RecursionError):  # missing, not a regular file, damaged
        return None
    if not isinstance(record, dict):
        return None
    if record.get("identity") != case.identity:
        raise ConfigError(
            f"case folder {folder}",
            "other parameters",
            "a folder made by this spec's case; use another --out, or move the folder away",
        )
    return record


def is_complete(out: Path, case: Case, record: dict | None) -> bool:
    """Done, and its positions file is the one the record was written with."""
    if record is None or record.get("status") != "done":
        return False
    try:
        digest = file_digest(case_folder(out, case) / POSITIONS, "positions", positions_text_limit())
    except ConfigError:
        return False
    return digest == record.get("positions_sha256")


def write_case(out: Path, case: Case, outcome: Outcome) -> dict:
    """Write the case folder atomically (replacing an earlier failed or incomplete one); returns
    the record written to ``case.json``."""
    parent = out / CASES
    parent.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=_PARTIAL + case.folder + "-", dir=parent))
    try:
        record = {
            "status": outcome.status,
            "parameters": case.parameters,
            "identity": case.identity,
            "folder": f"{CASES}/{case.folder}",
            "figures": outcome.figures,
            "run": outcome.run,
            "error": outcome.error,
            "traceback": outcome.traceback,
        }
        if outcome.packing is not None:
            write_positions(partial / POSITIONS, outcome.packing)
            record["positions_sha256"] = file_digest(partial / POSITIONS, "positions")
        with atomic_write(partial / CASE_FILE, "w", encoding="utf-8") as handle:
            json.dump(record, handle, indent=1, allow_nan=False)
        os.chmod(partial, 0o777 & ~_umask())
        _sync_folder(partial)
        final = parent / case.folder
        stale = None
        if final.exists():
            stale = Path(tempfile.mkdtemp(prefix=_STALE + case.folder + "-", dir=parent))
            os.replace(final, stale / "old")
        os.replace(partial, final)
        _sync_folder(parent)
        if stale is not None:
            shutil.rmtree(stale, ignore_errors=True)
        return record
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise


def remove_leftovers(out: Path) -> int:
    """Delete the ``.partial-*`` and ``.stale-*`` folders a killed sweep left; returns how many."""
    parent = out / CASES
    if not parent.is_dir():
        return 0
    removed = 0
    for path in parent.iterdir():
        if path.name.startswith((_PARTIAL, _STALE)):
            shutil.rmtree(path, ignore_errors=True)
            removed += 1
    return removed


@contextlib.contextmanager
def locked(out: Path):
    """Hold ``DIR/.sweep.lock`` for the sweep (released by the kernel even on SIGKILL), so two
    sweeps never write one folder at once."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        handle = open(out / ".sweep.lock", "a+")
    except OSError as error:
        raise ConfigError("out", str(out), f"a writable folder ({error.strerror})") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError("out", str(out), "a folder no other sweep is writing (one is running there now)") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _sync_folder(path: Path) -> None:
    """fsync a folder, so the renames in it survive a crash of the machine."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
