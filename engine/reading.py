"""Every file a command reads: regular files only, bounded in bytes and in line length.

A path is checked by its file type before it is opened for reading (`os.stat`): a FIFO, a device,
a socket or a folder is refused, so a named pipe never blocks a command and /dev/zero is never
read. The file is then opened non-blocking and checked again on the open descriptor (`os.fstat`),
which closes the race with a file swapped in between. Reading stops at a byte limit and at a line
limit: compressed text is counted after gunzip as it streams, so a small gzip of one huge line is
refused after one line's worth of memory, never held whole. The limits are named in `sdbd.config`.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import stat
import zlib
from typing import BinaryIO

import numpy as np

from .config import LINE_BYTES, size_text
from .errors import ConfigError

GZIP_MAGIC = b"\x1f\x8b"
CHUNK_BYTES = 1 << 20
"""Bytes read (or decompressed) at a time."""

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a named pipe"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _checked(status: os.stat_result, path: str, label: str, limit: int | None, why: str) -> None:
    """A regular file of at most ``limit`` bytes (as its size says), else a `ConfigError`."""
    if not stat.S_ISREG(status.st_mode):
        raise ConfigError(label, path, f"a regular file (this is {_kind(status.st_mode)})")
    if limit is not None and status.st_size > limit:
        raise ConfigError(label, path, _too_big(limit, why, f"this one has {size_text(status.st_size)}"))


def _too_big(limit: int, why: str, found: str) -> str:
    return f"a file of at most {size_text(limit)}{f' ({why})' if why else ''}; {found}"


def check_file(path: str | os.PathLike, label: str, limit: int | None = None, why: str = "") -> None:
    """Refuse ``path`` unless it is a regular file of at most ``limit`` bytes, for a library that
    opens the path itself (trimesh)."""
    path = os.fspath(path)
    try:
        status = os.stat(path)
    except OSError as error:
        raise ConfigError(label, path, f"a readable file ({error.strerror})") from None
    _checked(status, path, label, limit, why)


def open_regular(path: str | os.PathLike, label: str, limit: int | None = None, why: str = "") -> BinaryIO:
    """``path`` opened for reading in binary, when it is a regular file of at most ``limit``
    bytes (checked before opening and again on the open file), else a `ConfigError` naming
    ``label``, the path and the reason."""
    path = os.fspath(path)
    check_file(path, label, limit, why)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as error:
        raise ConfigError(label, path, f"a readable file ({error.strerror})") from None
    try:
        _checked(os.fstat(fd), path, label, limit, why)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def head(path: str | os.PathLike, label: str, size: int = 4) -> bytes:
    """The first ``size`` bytes of a regular file (to tell its format by content)."""
    with open_regular(path, label) as handle:
        return _read(handle, size, os.fspath(path), label)


def _read(handle, size: int, path: str, label: str) -> bytes:
    try:
        return handle.read(size)
    except (OSError, EOFError, zlib.error) as error:
        raise ConfigError(label, path, f"a readable (optionally gzipped) file ({error})") from None


def read_text(
    path: str | os.PathLike,
    label: str,
    limit: int,
    *,
    why: str = "",
    gunzip: bool = False,
    encoding: str = "utf-8",
    errors: str = "replace",
    line_limit: int = LINE_BYTES,
) -> str:
    """The text of a regular file, of at most ``limit`` bytes (after gunzip when ``gunzip`` and
    the content is gzip-compressed) and lines of at most ``line_limit`` bytes (line ends ``\\n``);
    both are checked as the bytes come, before more is held. ``errors="strict"`` refuses text
    that is not ``encoding``."""
    path = os.fspath(path)
    with open_regular(path, label, limit, why) as raw:
        compressed = gunzip and _read(raw, 2, path, label) == GZIP_MAGIC
        raw.seek(0)
        stream = gzip.GzipFile(fileobj=raw, mode="rb") if compressed else raw
        content = bytearray()
        lines = _Lines(path, label, line_limit)
        while True:
            chunk = _read(stream, CHUNK_BYTES, path, label)
            if not chunk:
                break
            if len(content) + len(chunk) > limit:
                found = "more after gunzip" if compressed else "more than that"
                raise ConfigError(label, path, _too_big(limit, why, found))
            lines.check(chunk)
            content += chunk
    try:
        return content.decode(encoding, errors)
    except UnicodeDecodeError as error:
        raise ConfigError(label, path, f"a {encoding} text file ({error})") from None


class _Lines:
    """Line lengths of a stream seen chunk by chunk: a `ConfigError` as soon as one line is longer
    than ``limit`` bytes (also while it is still unfinished)."""

    def __init__(self, path: str, label: str, limit: int) -> None:
        self.path, self.label, self.limit = path, label, limit
        self.ended = 0  # lines ended so far
        self.open = 0  # bytes of the line not yet ended

    def check(self, chunk: bytes) -> None:
        ends = np.flatnonzero(np.frombuffer(chunk, dtype=np.uint8) == 10)
        if ends.size == 0:
            self.open += len(chunk)
            if self.open > self.limit:
                self._refuse(self.ended + 1)
            return
        if self.open + int(ends[0]) > self.limit:
            self._refuse(self.ended + 1)
        if ends.size > 1:
            lengths = np.diff(ends) - 1
            longest = int(np.argmax(lengths))
            if lengths[longest] > self.limit:
                self._refuse(self.ended + 2 + longest)
        self.ended += int(ends.size)
        self.open = len(chunk) - int(ends[-1]) - 1
        if self.open > self.limit:
            self._refuse(self.ended + 1)

    def _refuse(self, line: int):
        raise ConfigError(
            f"{self.label} {self.path} line {line}", f"more than {self.limit} bytes",
            f"lines of at most {size_text(self.limit)} (a longer line is never read whole)",
        )


def file_digest(path: str | os.PathLike, label: str, limit: int | None = None, why: str = "") -> str:
    """SHA-256 of a regular file's bytes (at most ``limit``), read in chunks."""
    path = os.fspath(path)
    digest = hashlib.sha256()
    with open_regular(path, label, limit, why) as handle:
        read = 0
        while chunk := _read(handle, CHUNK_BYTES, path, label):
            read += len(chunk)
            if limit is not None and read > limit:
                raise ConfigError(label, path, _too_big(limit, why, "more than that"))
            digest.update(chunk)
    return digest.hexdigest()
