"""The sweep specification: a TOML file (or a dict) that expands into a list of `Case`.

A spec has up to three tables::

    [defaults]          # optional: values for every block below
    count = 200
    [grid]              # one block: lists are swept as a product, scalars are fixed
    shape = ["sphere", "spiky"]
    n = [3]
    dphi = [0.01, 0.03]
    seed = {first = 1, last = 3}
    [[cases]]           # optional: more blocks, each expanded the same way
    custom = "my_cluster.txt"
    dphi = 0.01

The keys are the deposition's parameters (`KEYS`): the names `sdbd deposit` uses. A value is a
scalar, a list (swept) or, for the numeric keys, a range table ``{first, last, step}`` (integers,
inclusive) or ``{first, last, num}`` (evenly spaced, inclusive). Every case is validated here,
before anything runs, by building its engine `Config`; an error names the block, the key, the value
and what is allowed (`ConfigError`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import numbers
import os
import sys
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..config import Cell
from ..deposition import Config
from ..errors import ConfigError
from ..packing_files import read_positions
from ..shapes import Shape

KEYS = ("shape", "custom", "n", "dphi", "count", "cell", "redrop", "rng", "boundary", "seed")
"""Parameter keys in expansion order (seed last, so the seeds of one case are adjacent)."""
DEFAULTS = {"n": 3, "dphi": 0.01, "count": 1000, "cell": 3000.0, "redrop": 1, "rng": "reference", "seed": 1}
"""Values of the keys a block leaves out (the engine's defaults; n = 3 as the default spiky)."""
SIZELESS_SHAPES = ("sphere",)
"""Shapes that ignore n: their cases do not depend on it (n is blank in the table)."""
_RANGE_KEYS = {"n", "dphi", "count", "cell", "seed"}
_TABLES = ("defaults", "grid", "cases")


@dataclass(frozen=True)
class Case:
    """One deposition of a sweep.

    ``parameters`` are what the user wrote, normalised (shape by its canonical name, n blank for
    shapes that ignore it, files as given); ``identity`` is what the pile depends on (files by
    content); ``folder`` is a readable name with a hash of ``identity``, so a case's folder belongs
    to exactly one set of parameters.
    """

    parameters: dict
    identity: dict
    config: Config
    folder: str

    @property
    def key(self) -> str:
        """Hash of the identity (the last part of the folder name)."""
        return self.folder.rsplit("_", 1)[-1]


def load_spec(path: str | os.PathLike) -> list[Case]:
    """The cases of the TOML spec at ``path`` (file paths in it are relative to its folder)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError("spec", str(path), f"a readable TOML file ({getattr(error, 'strerror', error)})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"spec {path}", "TOML syntax", f"valid TOML ({error})") from None
    return expand(data, path.parent)


def expand(data: dict, base: str | os.PathLike = ".") -> list[Case]:
    """The cases of a spec given as a dict (the parsed TOML); duplicates are dropped."""
    if not isinstance(data, dict):
        raise ConfigError("spec", type(data).__name__, "a table of [defaults], [grid], [[cases]]")
    for name in data:
        if name not in _TABLES:
            raise ConfigError("spec", name, "the tables [defaults], [grid] and [[cases]]")
    defaults = _table(data, "defaults")
    blocks: list[tuple[str, dict]] = []
    if "grid" in data:
        blocks.append(("grid", _table(data, "grid")))
    entries = data.get("cases", [])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ConfigError("cases", type(entries).__name__, "an array of tables [[cases]]")
    blocks += [(f"cases[{i}]", _keys_checked(f"cases[{i}]", entry)) for i, entry in enumerate(entries)]
    if not blocks:
        raise ConfigError("spec", "no cases", "a [grid] table or [[cases]] tables")
    files = _FileCache(Path(base))
    cases: dict[str, Case] = {}
    for where, block in blocks:
        # a block's own shape or custom file replaces the other one of the defaults
        inherited = {k: v for k, v in defaults.items() if not ({k, *block} >= {"shape", "custom"})}
        for case in _expand_block(where, {**inherited, **block}, files):
            cases.setdefault(case.folder, case)
    return list(cases.values())


def _table(data: dict, name: str) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(name, type(table).__name__, f"a table [{name}]")
    return _keys_checked(name, table)


def _keys_checked(where: str, table: dict) -> dict:
    for key in table:
        if key not in KEYS:
            raise ConfigError(f"{where}.{key}", table[key], f"one of the keys {', '.join(KEYS)}")
    return table


def _values(where: str, key: str, value) -> list:
    """The list of values a key takes: a list as is, a range table expanded, a scalar alone."""
    if isinstance(value, list):
        if not value:
            raise ConfigError(f"{where}.{key}", value, "a non-empty list")
        return value
    if isinstance(value, dict) and "first" in value:
        if key not in _RANGE_KEYS:
            raise ConfigError(f"{where}.{key}", value, "a value or a list (no range for this key)")
        return _range(f"{where}.{key}", value)
    return [value]


def _range(where: str, table: dict) -> list:
    """``{first, last, step}`` (inclusive, integers or numbers) or ``{first, last, num}``."""
    allowed = "{first, last, step} or {first, last, num} with numbers, num a whole number >= 2"
    keys = set(table)
    if keys not in ({"first", "last", "step"}, {"first", "last", "num"}, {"first", "last"}):
        raise ConfigError(where, table, allowed)
    numbers_only = all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in table.values())
    if not numbers_only or not all(math.isfinite(v) for v in table.values()):
        raise ConfigError(where, table, allowed)
    first, last = table["first"], table["last"]
    if "num" in table:
        num = table["num"]
        if not isinstance(num, int) or num < 2:
            raise ConfigError(where, table, allowed)
        values = [first + (last - first) * i / (num - 1) for i in range(num)]
    else:
        step = table.get("step", 1)
        if step <= 0 or last < first:
            raise ConfigError(where, table, "first <= last and a step > 0")
        count = math.floor((last - first) / step * (1 + 1e-12)) + 1
        if count > 1_000_000:
            raise ConfigError(where, table, "at most 1,000,000 values")
        values = [first + i * step for i in range(count)]
        if all(isinstance(v, int) for v in (first, last, step)):
            return values
    return [float(f"{v:.12g}") for v in values]  # 0.01 + 2 * 0.01 is 0.03, not 0.030000000000000002


def _expand_block(where: str, block: dict, files: "_FileCache") -> list[Case]:
    if "shape" in block and "custom" in block:
        raise ConfigError(f"{where}.custom", block["custom"], "either shape or custom in one block, not both")
    if "shape" not in block and "custom" not in block:
        raise ConfigError(f"{where}.shape", "missing", "a shape (sphere, spiky, cube or 0/1/2) or custom = FILE")
    keys = [key for key in KEYS if key in block or key in DEFAULTS]
    lists = [_values(where, key, block.get(key, DEFAULTS.get(key))) for key in keys]
    return [_case(where, dict(zip(keys, combination)), files) for combination in itertools.product(*lists)]


def _case(where: str, values: dict, files: "_FileCache") -> Case:
    """Validate one combination of values and build its `Case`."""

    def fail(key: str, error: ConfigError | None = None, allowed: str | None = None):
        allowed = allowed or (error.allowed if error else "")
        return ConfigError(f"{where}.{key}", values.get(key), allowed)

    if "custom" in values:
        shape, custom_hash = files.shape(where, values["custom"])
        n = None
    else:
        try:
            shape = Shape.from_name(values["shape"], values["n"])
        except ConfigError as error:
            key = "n" if error.parameter == "n" else "shape"
            raise fail(key, error) from None
        n = None if shape.name in SIZELESS_SHAPES else int(values["n"])
        custom_hash = None
    label = _shape_label(values.get("shape"), shape)
    cell = _cell(f"{where}.cell", values["cell"])
    redrop = values["redrop"]
    if redrop not in (0, 1) or isinstance(redrop, float):
        raise fail("redrop", allowed="0 (freeze), 1 (redrop), false or true")
    boundary, boundary_hash = None, None
    if "boundary" in values:
        boundary, boundary_hash = files.boundary(where, values["boundary"], cell)
    try:
        config = Config(
            shape=shape, count=values["count"], dphi=values["dphi"], seed=values["seed"],
            redrop=bool(redrop), cell=cell, rng=values["rng"], boundary=boundary,
        )
    except ConfigError as error:
        key = error.parameter if error.parameter in values else "cell" if error.parameter == "cell" else "boundary"
        raise fail(key, error) from None
    parameters = {
        "shape": label,
        "n": n,
        "custom": values.get("custom"),
        "dphi": float(config.dphi),
        "seed": int(config.seed),
        "count": int(config.count),
        "redrop": int(redrop),
        "lx": cell.lx,
        "ly": cell.ly,
        "rng": config.rng,
        "boundary": values.get("boundary"),
    }
    identity = {**parameters, "custom": custom_hash, "boundary": boundary_hash, "geometry": shape_digest(shape)}
    return Case(parameters, identity, config, _folder_name(parameters, identity))


def _shape_label(given, shape: Shape) -> str:
    """The shape's name in the table: the canonical name for built-in names and PARTICLE numbers,
    else the text given (a library spec with its parameters names the case better than its name)."""
    if given is None or isinstance(given, int) or str(given).strip().isdigit():
        return shape.name
    text = str(given).strip()
    return shape.name if text.lower() == shape.name else text


def shape_digest(shape: Shape) -> str:
    """SHA-256 of everything a `Shape` holds (its dataclass fields, arrays by their bytes), so two
    specs that give the same particle are one case and two that differ never share a folder."""
    digest = hashlib.sha256()
    for item in fields(shape):
        value = getattr(shape, item.name)
        digest.update(item.name.encode())
        if isinstance(value, np.ndarray):
            digest.update(str(value.shape).encode() + np.ascontiguousarray(value, dtype=np.float64).tobytes())
        else:
            digest.update(repr(value).encode())
    return digest.hexdigest()[:16]


def _cell(where: str, value) -> Cell:
    """A square side (a number) or ``{lx, ly}``; the grid is the original's 120-unit one."""
    allowed = "a side > 0 (square cell) or {lx, ly} with periods > 0"
    if isinstance(value, dict):
        if set(value) != {"lx", "ly"}:
            raise ConfigError(where, value, allowed)
        sides = (value["lx"], value["ly"])
    else:
        sides = (value, value)
    if not all(isinstance(s, numbers.Real) and not isinstance(s, bool) and math.isfinite(s) and s > 0 for s in sides):
        raise ConfigError(where, value, allowed)
    nx, ny = (max(1, round(s / 120.0)) for s in sides)
    return Cell(nx=nx, ny=ny, dx=sides[0] / nx, dy=sides[1] / ny)


def _folder_name(parameters: dict, identity: dict) -> str:
    """``spiky_n3_dphi0.01_count200_seed1_<hash>``; the non-default extras when set."""
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:10]
    parts = [_safe(parameters["shape"])]
    if parameters["n"] is not None:
        parts.append(f"n{parameters['n']}")
    parts += [f"dphi{parameters['dphi']:.15g}", f"count{parameters['count']}"]
    if (parameters["lx"], parameters["ly"]) != (3000.0, 3000.0):
        lx, ly = parameters["lx"], parameters["ly"]
        parts.append(f"cell{lx:.15g}" if lx == ly else f"cell{lx:.15g}x{ly:.15g}")
    if parameters["redrop"] == 0:
        parts.append("redrop0")
    if parameters["rng"] != "reference":
        parts.append(_safe(parameters["rng"]))
    if parameters["boundary"]:
        parts.append("boundary-" + _safe(Path(parameters["boundary"]).stem))
    parts += [f"seed{parameters['seed']}", digest]
    return "_".join(parts)


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-." else "-" for c in str(text))


class _FileCache:
    """Custom cluster and boundary files, read once each, relative to the spec's folder."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self.shapes: dict[str, tuple[Shape, str]] = {}
        self.boundaries: dict[tuple, tuple] = {}

    def _path(self, where: str, key: str, value) -> Path:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where}.{key}", value, "a file path (text)")
        path = Path(value)
        return path if path.is_absolute() else self.base / path

    def shape(self, where: str, value) -> tuple[Shape, str]:
        if value not in self.shapes:
            path = self._path(where, "custom", value)
            try:
                shape = Shape.from_file(path)
            except ConfigError as error:
                raise ConfigError(f"{where}.custom", value, f"{error.parameter}: {error.allowed}") from None
            self.shapes[value] = (shape, hashlib.sha256(path.read_bytes()).hexdigest())
        return self.shapes[value]

    def boundary(self, where: str, value, cell: Cell) -> tuple[tuple, str]:
        key = (value, cell.box)
        if key not in self.boundaries:
            path = self._path(where, "boundary", value)
            try:
                fixed = read_positions(path, 1, cell.box)
            except ConfigError as error:
                raise ConfigError(f"{where}.boundary", value, f"{error.parameter}: {error.allowed}") from None
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            self.boundaries[key] = ((fixed.centres, fixed.radii), digest)
        return self.boundaries[key]
