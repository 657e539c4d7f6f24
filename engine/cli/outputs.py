"""Output paths of the commands: one safe file name per output, checked by trying before a run.

A run may take hours, so every file it will write is tried first: its folder is created, a probe
file is created, written and removed beside it (this also catches a root user writing under
/proc or /sys, where permission bits say yes), and an existing file to append to is opened for
appending. Two outputs that resolve to the same file are refused, and so is a TAG that would
leave the output folders or could not be a file name.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import ConfigError

TEMPORARY_SUFFIX = ".tmp"
"""Suffix of the temporary files of `sdbd.atomic` (ignored, never taken for outputs)."""
NAME_RESERVE = 40
"""Characters of a file name kept free for the temporary copy's prefix, pid and random part."""


def name_limit(folder: Path) -> int:
    """Longest file name the folder's file system takes (255 when it cannot say)."""
    try:
        return int(os.pathconf(folder if folder.exists() else ".", "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def check_tag(tag: str) -> None:
    """The TAG becomes the tail of three file names: no folder separators, no '..', no control
    characters (a newline would split the file lists users keep), not empty of meaning."""
    bad = [c for c in tag if ord(c) < 32 or ord(c) == 127]
    if "/" in tag or "\\" in tag or ".." in tag or bad:
        raise ConfigError(
            "tag", tag, "a file-name suffix without '/', '\\', '..' or control characters (newlines, tabs)"
        )
    if tag.endswith(TEMPORARY_SUFFIX):
        raise ConfigError("tag", tag, f"a suffix not ending in {TEMPORARY_SUFFIX!r} (temporary files end so)")


def check_name(label: str, name: str) -> None:
    """A file name short enough for its file system, with room for the temporary copy."""
    path = Path(name)
    limit = name_limit(path.parent) - NAME_RESERVE
    if len(os.fsencode(path.name)) > limit:
        raise ConfigError(
            label, name, f"a file name of at most {limit} bytes (this one has {len(os.fsencode(path.name))})"
        )


def check_distinct(outputs: dict[str, str]) -> None:
    """No two outputs (label -> path) may be one file: each would overwrite the other."""
    seen: dict[str, str] = {}
    for label, name in outputs.items():
        key = os.path.realpath(name)
        if key in seen:
            raise ConfigError(
                label, name, f"a file other than the {seen[key]} ({os.path.realpath(name)}): each output needs its own"
            )
        seen[key] = label


def probe(label: str, name: str, append: bool = False) -> None:
    """Try writing ``name``: create its folder, create, write and remove a probe file beside it,
    and open an existing file for appending when ``append``; a `ConfigError` names the path and
    the reason. Nothing the user had is changed."""
    path = Path(name)
    check_name(label, name)
    if path.is_dir():
        raise ConfigError(label, name, "a file path (this is a folder)")
    if path.exists() and not path.is_file():  # a device, a pipe: a rename would replace it
        raise ConfigError(label, name, "a regular file (this is a device, pipe or socket)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(label, name, f"a path whose folder can be created ({error.strerror})") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:40]}.probe-", suffix=TEMPORARY_SUFFIX, dir=path.parent)
        try:
            os.write(fd, b"sdbd")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(tmp)
        if path.exists() and (append or not os.access(path, os.W_OK)):
            with open(path, "ab"):
                pass
    except OSError as error:
        raise ConfigError(label, name, f"a writable path ({error.strerror or error})") from None


def failure(name: str, error: OSError) -> str:
    """One line for a failed write: the path and the reason."""
    return f"{name}: {error.strerror or error}"
