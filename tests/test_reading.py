"""The bounded reader (`sdbd.reading`): regular files only, refused by type before they are opened,
bytes and line lengths bounded as they stream (gzip counted after decompression).

The command-level cases (every file of every command) are a fuzz family in ``test_fuzz.py``.
"""

from __future__ import annotations

import gzip
import os
import stat
import tracemalloc

import pytest

from sdbd import reading
from sdbd.errors import ConfigError


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return path


def test_a_regular_file_is_read_whole(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("1 2 3 4\n5 6 7 8\n")
    assert reading.read_text(path, "file", 100) == "1 2 3 4\n5 6 7 8\n"
    assert reading.head(path, "file", 3) == b"1 2"


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_other_file_types_are_refused_before_they_are_opened(tmp_path, fifo, kind):
    path = {"fifo": fifo, "device": "/dev/zero", "folder": tmp_path}[kind]
    for read in (lambda: reading.read_text(path, "size table", 100), lambda: reading.head(path, "size table"),
                 lambda: reading.file_digest(path, "size table"), lambda: reading.check_file(path, "size table")):
        with pytest.raises(ConfigError, match="a regular file") as error:
            read()  # a FIFO without a writer would block an open for reading for ever
        assert error.value.parameter == "size table" and error.value.value == str(path)


def test_a_file_swapped_for_a_fifo_after_the_check_is_refused_on_the_open_file(fifo, monkeypatch):
    """The type is checked again with fstat on the descriptor opened non-blocking (an open of a
    FIFO for reading with O_NONBLOCK returns at once), which closes the race."""
    monkeypatch.setattr(reading, "check_file", lambda *args: None)  # the path's check saw a regular file
    with pytest.raises(ConfigError, match="named pipe"):
        reading.read_text(fifo, "spec", 100)


def test_the_byte_limit_is_checked_before_reading_and_while_reading(tmp_path, monkeypatch):
    path = tmp_path / "big.txt"
    path.write_bytes(b"x\n" * 600)
    with pytest.raises(ConfigError, match="at most 1000 B; this one has 1.2 KiB"):
        reading.read_text(path, "shape file", 1000)
    # a file whose size says little (as in /proc) is still cut at the limit as it is read
    monkeypatch.setattr(reading, "_checked", lambda *args: None)
    with pytest.raises(ConfigError, match="at most 1000 B"):
        reading.read_text(path, "shape file", 1000)


def test_gzip_is_counted_after_decompression(tmp_path):
    path = tmp_path / "p.gz"
    path.write_bytes(gzip.compress(b"100 100 30 30\n" * 100_000))
    assert path.stat().st_size < 10_000
    assert len(reading.read_text(path, "file", 2_000_000, gunzip=True)) == 1_400_000
    with pytest.raises(ConfigError, match="more after gunzip"):
        reading.read_text(path, "file", 1_000_000, gunzip=True)
    # without gunzip the same bytes are taken as they are
    assert reading.read_text(path, "file", 10_000, errors="replace").startswith("\x1f")


def test_a_long_line_is_refused_as_it_streams_not_held(tmp_path):
    """A 256 MiB line without a newline in a 250 kB gzip: refused after about a line limit's worth
    of memory (tracemalloc sees the buffers), naming the line."""
    path = tmp_path / "line.gz"
    with gzip.open(path, "wb", compresslevel=9) as handle:
        for _ in range(256):
            handle.write(b"1" * 2**20)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match="line 1") as error:
            reading.read_text(path, "file", 2**30, gunzip=True)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "at most 1.0 MiB" in error.value.allowed
    assert peak < 8 * 2**20, f"peak {peak / 2**20:.1f} MiB"


@pytest.mark.parametrize("lines, bad", [
    ([10, 10, 2000, 10], 3), ([2000], 1), ([10, 10, 10, 2000], 4), ([10] * 50 + [1500], 51)])
def test_the_line_limit_names_the_line(tmp_path, lines, bad):
    path = tmp_path / "t.txt"
    path.write_bytes(b"".join(b"a" * n + b"\n" for n in lines))
    with pytest.raises(ConfigError, match=f"line {bad}:"):
        reading.read_text(path, "size table", 10**6, line_limit=1000)
    # chunked the same: every boundary between chunks falls somewhere else
    for size in (7, 64, 999, 1001):
        reading.CHUNK_BYTES, saved = size, reading.CHUNK_BYTES
        try:
            with pytest.raises(ConfigError, match=f"line {bad}:"):
                reading.read_text(path, "size table", 10**6, line_limit=1000)
        finally:
            reading.CHUNK_BYTES = saved


def test_lines_at_the_limit_pass(tmp_path):
    path = tmp_path / "t.txt"
    path.write_bytes(b"a" * 1000 + b"\n" + b"b" * 1000)
    for size in (1, 10, 1000, 1001, 5000):
        reading.CHUNK_BYTES, saved = size, reading.CHUNK_BYTES
        try:
            assert len(reading.read_text(path, "t", 10**6, line_limit=1000)) == 2001
        finally:
            reading.CHUNK_BYTES = saved


def test_strict_decoding_names_the_file(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_bytes(b"seed = 1\n\xff\xfe\n")
    with pytest.raises(ConfigError, match="utf-8 text file"):
        reading.read_text(path, "spec", 100, errors="strict")


def test_the_digest_is_of_the_bytes(tmp_path):
    import hashlib

    path = tmp_path / "d"
    path.write_bytes(os.urandom(3_000_000))
    assert reading.file_digest(path, "custom") == hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(ConfigError, match="at most"):
        reading.file_digest(path, "custom", 1_000_000)


def test_the_kinds_are_named():
    assert reading._kind(stat.S_IFIFO) == "a named pipe"
    assert reading._kind(stat.S_IFDIR) == "a folder"
    assert reading._kind(stat.S_IFCHR) == "a character device"
