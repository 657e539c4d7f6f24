"""Packing files: the original's positions format and the project's own pile file.

The positions file is the original's output (spec §10): one line ``x y z R`` per fixed sphere,
in deposition order, numbers as C++ ``ostream`` prints them with precision 15. It carries no
particle ids and no cell, so the reader is told how many consecutive spheres make a particle and
the periods of the cell. The pile file (``.npz``) keeps everything: arrays, cell and metadata.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .config import (
    ANALYSIS_BYTES_PER_SPHERE, MAX_LENGTH, TEXT_SHARE, default_input, max_read_spheres, memory_limit,
    STATE_FILE_BYTES, positions_text_limit, size_text,
)
from .errors import ConfigError
from .packing import Packing
from .reading import head, open_regular, read_text

PILE_FORMAT = "sdbd-pile"
PILE_VERSION = 1
_ZIP_MAGIC = b"PK\x03\x04"


def _read_text(path: Path) -> str:
    """The text of a positions file, gunzipped when it is gzip-compressed (by content, not by
    suffix), at most `positions_text_limit` bytes of it (`sdbd.reading`)."""
    why = f"a positions text after gunzip; reading it takes a few times its size: {TEXT_SHARE:g} of the memory a run may use"
    return read_text(path, "file", positions_text_limit(), why=why, gunzip=True, encoding="ascii")


def _check_sphere_count(spheres: int, path: Path, label: str = "file") -> None:
    """At most `max_read_spheres` spheres (counted before they are parsed)."""
    most = max_read_spheres()
    if spheres > most:
        raise ConfigError(
            label, str(path),
            f"at most {most} spheres: reading and analysing {spheres} would need "
            f"{size_text(spheres * ANALYSIS_BYTES_PER_SPHERE)} ({ANALYSIS_BYTES_PER_SPHERE} B per sphere), "
            f"more than the {size_text(memory_limit())} allowed",
        )


def load_npz(path: str | os.PathLike, label: str, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays ``names`` of an .npz file (a regular file of at most `memory_limit` bytes),
    refused when they would need more than `memory_limit` once loaded: a compressed archive can
    declare a huge array in a few bytes, so the sizes are read from the members' headers first."""
    path = Path(path)
    why = "what a run may use"
    with open_regular(path, label, memory_limit(), why) as handle:
        _check_npz_sizes(handle, path, label)
        handle.seek(0)
        try:
            with np.load(handle, allow_pickle=False) as npz:
                return {name: npz[name] for name in names}
        except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as error:
            raise ConfigError(label, str(path), f"an .npz written by sdbd ({error})") from None


def _check_npz_sizes(handle, path: Path, label: str) -> None:
    """The arrays' sizes from the members' headers of the open .npz ``handle``, before any data."""
    limit, total, spheres = memory_limit(), 0, 0
    try:
        with zipfile.ZipFile(handle) as archive:
            for info in archive.infolist():
                with archive.open(info) as member:
                    major, _ = np.lib.format.read_magic(member)
                    read_header = (np.lib.format.read_array_header_1_0 if major == 1
                                   else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read_header(member)
                    total += int(np.prod(shape, dtype=object)) * dtype.itemsize
                    if info.filename == "radii.npy":
                        spheres = int(np.prod(shape, dtype=object))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error, TypeError) as error:
        raise ConfigError(label, str(path), f"an .npz written by sdbd ({error})") from None
    _check_sphere_count(spheres, path, label)
    if total > limit:
        raise ConfigError(label, str(path), f"arrays that fit in memory: they would need {size_text(total)}, "
                          f"more than the {size_text(limit)} allowed")


def sphere_problem(centres: np.ndarray, radii: np.ndarray) -> str:
    """What makes spheres read from a file unfit for the engine ('' when nothing): every centre
    and radius finite, radii > 0, every coordinate and radius within `MAX_LENGTH` (the lengths
    limit of every input). The same rule for positions, pile and boundary files and checkpoints."""
    if not (np.isfinite(centres).all() and np.isfinite(radii).all()):
        return "non-finite centres or radii"
    if (radii <= 0).any():
        return "radii <= 0"
    if (np.abs(centres) > MAX_LENGTH).any() or (radii > MAX_LENGTH).any():
        return f"coordinates and radii up to {MAX_LENGTH:g} only"
    return ""


def _first_bad_line(text: str, path: Path) -> ConfigError:
    """The error for the first line that is not ``x y z R`` with finite numbers up to
    `MAX_LENGTH` in size and R > 0."""
    for number, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split()
        if not fields:
            continue
        where = f"positions file {path} line {number}"
        if len(fields) != 4:
            return ConfigError(where, raw, f"4 numbers 'x y z R' per line, found {len(fields)}")
        try:
            values = [float(v) for v in fields]
        except ValueError:
            return ConfigError(where, raw, "4 numbers 'x y z R' per line")
        if not all(math.isfinite(v) for v in values):
            return ConfigError(where, raw, "finite numbers only")
        if values[3] <= 0:
            return ConfigError(where, raw, "a radius R > 0")
        if max(abs(v) for v in values) > MAX_LENGTH:
            return ConfigError(where, raw, f"coordinates and radii up to {MAX_LENGTH:g} (the lengths limit)")
    return ConfigError(f"positions file {path}", "?", "lines 'x y z R'")


def read_positions(
    path: str | os.PathLike, per_particle: int = 1, box: tuple[float, float] = (3000.0, 3000.0)
) -> Packing:
    """Read an original positions file (plain or gzipped) into a `Packing`.

    Parameters
    ----------
    path : path of the file; lines ``x y z R``, blank lines ignored.
    per_particle : number of consecutive spheres that make one particle (13 for spiky n = 3).
    box : periods ``(Lx, Ly)`` of the cell the file was made in; x and y must lie in it.

    Raises
    ------
    ConfigError
        Naming the file and line of the first malformed line, a ``per_particle`` that does not
        divide the number of spheres, or a cell that does not hold the spheres.
    """
    path = Path(path)
    text = _read_text(path)
    _check_sphere_count(text.count("\n") + 1, path)
    data = np.empty((0, 4))
    if text.strip():
        try:
            data = np.loadtxt(io.StringIO(text), dtype=np.float64, ndmin=2)
        except ValueError:
            raise _first_bad_line(text, path) from None
        if data.shape[1] != 4 or sphere_problem(data[:, :3], data[:, 3]):
            raise _first_bad_line(text, path)
    if (
        isinstance(per_particle, bool)
        or not isinstance(per_particle, (int, np.integer))
        or (per_particle < 1 or len(data) % per_particle)
    ):
        raise ConfigError(
            "per-particle",
            per_particle,
            f"a whole number >= 1 dividing the {len(data)} spheres of {path}",
        )
    lx, ly = _checked_box(box)
    for axis, name, period in ((0, "x", lx), (1, "y", ly)):
        column = data[:, axis]
        if len(column) and (column.min() < -1e-9 * period or column.max() > period * (1 + 1e-9)):
            raise ConfigError(
                "cell",
                (lx, ly),
                f"{name} of the spheres in {path} spans "
                f"[{column.min():.6g}, {column.max():.6g}]: a period {name.upper()} >= "
                f"{column.max():.6g} (the cell the file was made in)",
            )
    return Packing.uniform(data[:, :3], data[:, 3], (lx, ly), per_particle=int(per_particle))


def _checked_box(box) -> tuple[float, float]:
    """Two finite positive periods, else a ConfigError for ``cell``."""
    try:
        lx, ly = (float(v) for v in box)
    except (TypeError, ValueError):
        raise ConfigError("cell", box, "two periods LX LY") from None
    if not (math.isfinite(lx) and math.isfinite(ly) and 0 < lx <= MAX_LENGTH and 0 < ly <= MAX_LENGTH):
        raise ConfigError("cell", box, f"two periods LX LY in (0, {MAX_LENGTH:g}]")
    return lx, ly


#: Spheres formatted at a time when writing a positions file (bounds the text held in memory).
WRITE_CHUNK = 16384


def _position_lines(centres: np.ndarray, radii: np.ndarray) -> str:
    """``x y z R`` lines of these spheres, each number as ``format(v, '.15g')``."""
    rows = np.column_stack([centres, radii]).tolist()
    line = "%.15g %.15g %.15g %.15g\n"  # printf's %g, as ostream uses; the fastest way here
    return "".join([line % tuple(row) for row in rows])


def format_positions(packing: Packing) -> str:
    """The positions text: ``x y z R`` per sphere, each number as ``format(v, '.15g')``.

    That is what C++ ``ostream`` prints at precision 15 (``30`` stays ``30``), so a file read
    and written again is byte-identical.
    """
    return _position_lines(packing.centres, packing.radii)


def write_positions(path: str | os.PathLike, packing: Packing) -> None:
    """Write ``packing`` as an original positions file (atomically), `WRITE_CHUNK` spheres at a
    time, so the text of a large pile is never held whole."""
    with atomic_write(path, "w", encoding="ascii", newline="\n") as handle:
        for start in range(0, packing.n_spheres, WRITE_CHUNK):
            stop = start + WRITE_CHUNK
            handle.write(_position_lines(packing.centres[start:stop], packing.radii[start:stop]))


def save_pile(path: str | os.PathLike, packing: Packing, metadata: dict) -> None:
    """Save a pile file: the packing's arrays, its cell and JSON ``metadata``, as ``.npz``.

    The metadata must be JSON-serialisable (run parameters, seed, version, ...).
    """
    header = {"format": PILE_FORMAT, "version": PILE_VERSION, "metadata": metadata}
    try:
        header_text = json.dumps(header, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise ConfigError("metadata", metadata, f"JSON-serialisable values ({error})") from None
    with atomic_write(path, "wb") as handle:
        np.savez_compressed(
            handle,
            centres=packing.centres,
            radii=packing.radii,
            particle=packing.particle,
            box=np.asarray(packing.box, dtype=np.float64),
            header=np.array(header_text),
        )


def load_pile(path: str | os.PathLike) -> tuple[Packing, dict]:
    """Load a pile file written by `save_pile`: ``(packing, metadata)``; anything else, damaged
    or inconsistent (non-finite centres, radii <= 0, spheres outside the cell) is a `ConfigError`."""
    path = Path(path)
    arrays = load_npz(path, "pile file", ("centres", "radii", "particle", "box", "header"))
    try:
        header = json.loads(str(arrays["header"]))
    except (json.JSONDecodeError, RecursionError):
        header = {}
    if not isinstance(header, dict) or header.get("format") != PILE_FORMAT or header.get("version") != PILE_VERSION:
        raise ConfigError("pile file", str(path), f"format {PILE_FORMAT!r} version {PILE_VERSION}")
    try:
        box = _checked_box(np.asarray(arrays["box"], dtype=np.float64).reshape(-1))
        packing = Packing(arrays["centres"], arrays["radii"], arrays["particle"], box)
    except (ValueError, TypeError) as error:
        raise ConfigError("pile file", str(path), f"consistent arrays ({error})") from None
    except ConfigError as error:
        raise ConfigError("pile file", str(path), f"a cell of two periods ({error.allowed})") from None
    problem = _pile_problem(packing)
    if problem:
        raise ConfigError("pile file", str(path), f"a pile as sdbd writes it ({problem})")
    return packing, header.get("metadata", {})


def _pile_problem(packing: Packing) -> str:
    """What makes a packing not a pile ('' when nothing): the analysis relies on each of these."""
    lx, ly = packing.box
    problem = sphere_problem(packing.centres, packing.radii)
    if problem:
        return problem
    x, y = packing.centres[:, 0], packing.centres[:, 1]
    slack = 1e-9  # as read_positions allows
    if len(x) and (x.min() < -slack * lx or x.max() > lx * (1 + slack) or y.min() < -slack * ly
                   or y.max() > ly * (1 + slack)):
        return f"spheres outside the cell [0, {lx:g}] x [0, {ly:g}]"
    particle = packing.particle
    if (particle < -1).any() or (np.diff(particle[particle >= 0]) < 0).any():
        return "particle numbers not -1 or non-decreasing"
    return ""


def pile_species(path: str | os.PathLike) -> np.ndarray | None:
    """The species index of each particle recorded in a pile file by ``sdbd deposit --pile``
    (mixtures and size distributions), or None (no species, or not a pile file)."""
    try:
        if head(path, "pile file") != _ZIP_MAGIC:
            return None
    except ConfigError:
        return None
    _, metadata = load_pile(path)
    species = metadata.get("particle_species")
    return None if species is None else np.asarray(species, dtype=np.int64)


def is_pile_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a pile file (zip content, or ``.npz``), as `read_packing` tells."""
    path = Path(path)
    try:
        return head(path, "file") == _ZIP_MAGIC or path.suffix == ".npz"
    except ConfigError:
        return path.suffix == ".npz"


STATE_LINE = re.compile(r"Number of complex particles:\s*(\d+)")
"""The line ``sdbd deposit`` (and the original) appends to ``details/state<TAG>``."""


def particles_beside(path: str | os.PathLike) -> tuple[int, Path] | None:
    """The particle count of a positions file ``.../positions/positions<TAG>`` that the run's
    state file ``.../details/state<TAG>`` beside it records (its last line: the run that wrote
    the positions file last), with that file; None when there is none."""
    path = Path(path)
    if not path.name.startswith("positions"):
        return None
    state = path.parent.parent / "details" / ("state" + path.name[len("positions"):])
    if not state.is_file():
        return None
    try:
        text = read_text(state, "state file", STATE_FILE_BYTES, why="one line per run of the tag")
    except ConfigError:  # too big or unreadable: no count from it
        return None
    lines = [m for m in map(STATE_LINE.search, text.splitlines()) if m]
    return (int(lines[-1].group(1)), state) if lines else None


def spheres_per_particle(path: str | os.PathLike, spheres: int) -> tuple[int, str]:
    """Spheres per particle of a positions file of ``spheres`` spheres, read without
    ``--per-particle``: from the particle count of its state file (`particles_beside`), else 1;
    and the words that say which."""
    found = particles_beside(path)
    if found is not None:
        count, state = found
        if count > 0 and spheres % count == 0:
            return spheres // count, f"{count} particles of {spheres // count} spheres, as {state} says"
        return 1, (f"{state} says {count} particles, which do not divide the {spheres} spheres: "
                   "one sphere per particle assumed (give --per-particle K)")
    return 1, "one sphere per particle assumed (no details/state file beside it; give --per-particle K)"


def read_packing(
    path: str | os.PathLike, per_particle: int | None = None, box: tuple[float, float] | None = None
) -> Packing:
    """Read any packing file: a pile file (zip content, e.g. ``.npz``) or a positions file.

    A positions file is grouped by ``per_particle`` (default: as the particle count of the run's
    ``details/state<TAG>`` beside it says, else 1; `spheres_per_particle`) in the cell ``box``
    (default: the cell of the ``input`` file in the current directory, else 3000 x 3000). A pile
    file has its own particles and cell; a ``per_particle`` or ``box`` that contradicts them is an
    error.
    """
    path = Path(path)
    magic = head(path, "file")
    if magic != _ZIP_MAGIC and path.suffix != ".npz":
        if box is None:
            box = default_input(".").cell.box
        if per_particle is not None:
            return read_positions(path, per_particle, box)
        spheres = read_positions(path, 1, box)
        grouped, _ = spheres_per_particle(path, spheres.n_spheres)
        if grouped == 1:
            return spheres
        return Packing(spheres.centres, spheres.radii, np.arange(spheres.n_spheres) // grouped, spheres.box)
    packing, _ = load_pile(path)
    if box is not None and _checked_box(box) != packing.box:
        raise ConfigError("cell", box, f"the cell of the pile file {path}, {packing.box}")
    if per_particle is not None and not np.array_equal(
        packing.particle, np.arange(packing.n_spheres) // max(int(per_particle), 1)
    ):
        raise ConfigError(
            "per-particle", per_particle, f"none: the pile file {path} has its own particles"
        )
    return packing
