"""The sweep specification: a TOML file (or a dict) that expands into its `Case` objects, made
one at a time as the runner asks for them (`Sweep`).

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

The keys are the deposition's parameters (`sdbd.sweep.values.KEYS`): the names `sdbd deposit` uses. A value is a
scalar, a list (swept) or, for the numeric keys, a range table ``{first, last, step}`` (integers,
inclusive) or ``{first, last, num}`` (evenly spaced, inclusive). The particle is one of ``shape`` (a
name, PARTICLE number or library spec such as ``"rod:aspect=4"``), ``custom`` (a cluster file),
``mesh`` (a mesh file, or ``{path = FILE, size = D, ...}`` with the conversion options of ``sdbd
deposit --mesh``) or ``species`` (a mixture: ``[[SHAPE, FRACTION], ...]`` or tables ``{shape,
fraction, size}``, as ``--species`` takes; a list of mixtures is swept); ``size`` is a size
distribution as ``--size-distribution`` takes; ``threads`` (one number, 1 by default) is the
threads each case settles its pile with (``--threads``): the pile does not depend on it, so it is
neither swept nor part of a case's identity. They are parsed by the engine's own parsers
(`sdbd.mixture`, `sdbd.mesh`, the deposit command's mesh options). Every value of every list is
validated before anything runs, by building the engine `Config` of the case that differs from its
block's first case in that key only; an error names the block, the key, the value and what is
allowed (`ConfigError`). A combination of values each valid on its own that is not a valid case
(a cell too narrow for one of the shapes, say) is a failed case with that error (`Sweep` lists
them). The number of cases is counted from the lengths of
the lists and ranges before any case is made, and held to `MAX_SWEEP_CASES`.

This module reads the tables and expands each block into its combinations of values;
`sdbd.sweep.values` makes each combination a case (its values read and checked, its `Config`),
`sdbd.sweep.identity` names it (what the pile depends on, its folder).
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
import sys
from collections.abc import Iterator
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..config import MAX_SWEEP_CASES, SPEC_FILE_BYTES
from ..errors import ConfigError
from ..reading import read_text
from .identity import Case, invalid_case
from .values import DEFAULTS, KEYS, PARTICLE_KEYS, SpecFiles, case_of

_PARTICLE_ALLOWED = (
    "a shape (sphere, spiky, cube, 0/1/2 or a library spec such as rod:aspect=4), custom = FILE, "
    "mesh = FILE or species = [[SHAPE, FRACTION], ...]"
)
_SPECIES_ALLOWED = (
    "a mixture: a list of [SHAPE, FRACTION] pairs or {shape, fraction, size} tables "
    "(e.g. [[\"spiky:n=3\", 0.5], [\"cube:n=3\", 0.5]]), or a list of such mixtures (swept)"
)
_RANGE_KEYS = {"n", "dphi", "count", "cell", "seed"}
_TABLES = ("defaults", "grid", "cases")


def load_spec(path: str | os.PathLike) -> Sweep:
    """The cases of the TOML spec at ``path`` (file paths in it are relative to its folder)."""
    path = Path(path)
    text = read_text(path, "spec", SPEC_FILE_BYTES, errors="strict")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"spec {path}", "TOML syntax", f"valid TOML ({error})") from None
    except RecursionError:
        raise ConfigError(f"spec {path}", "arrays or tables nested too deep", NESTING_ALLOWED) from None
    return expand(data, path.parent)


NESTING_ALLOWED = "values nested a few levels deep (a list of mixtures is the deepest a spec needs: 4)"


def expand(data: dict, base: str | os.PathLike = ".") -> Sweep:
    """The cases of a spec given as a dict (the parsed TOML), made as they are iterated (`Sweep`)."""
    try:
        return _expand(data, base)
    except RecursionError:  # a value nested thousands deep, given as a dict
        raise ConfigError("spec", "values nested too deep", NESTING_ALLOWED) from None


def _expand(data: dict, base: str | os.PathLike) -> Sweep:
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
    swept = []
    for where, block in blocks:
        # a block's own particle (shape, custom, mesh or species) replaces the defaults' one
        own = any(key in block for key in PARTICLE_KEYS)
        inherited = {k: v for k, v in defaults.items() if not (own and k in PARTICLE_KEYS)}
        swept.append((where, _block_values(where, {**inherited, **block})))
    return Sweep(swept, SpecFiles(Path(base)))


class Sweep:
    """The cases of a spec, made one at a time as they are iterated (in spec order, duplicates
    dropped by their folder), so a sweep of 10 000 cases starts running its first ones at once
    and never holds all its `Config` objects.

    ``len()`` is the number of combinations, counted from the lengths of the lists and ranges and
    held to `MAX_SWEEP_CASES` before any case is made; a spec that gives one case twice (e.g. two
    values of ``n`` for spheres, which ignore it) iterates fewer.

    Validation, before anything runs: every value of every list of every block is validated on its
    own, by making the case that differs from the block's first case in that one key only (the
    sum of the list lengths, not their product: a 100 x 100 grid makes 1 + 99 + 99 cases here,
    not 10 000; they are not kept). A bad value (a shape, a file, a dphi out of range, a key's type)
    is refused with the `ConfigError` naming the block, the key, the value and what is allowed,
    wherever it stands in its list, as when every case was made up front.

    What only a combination of values each valid on its own can break (the checks of `case_of`
    and `Config` that read two keys) is found as the case is made: it is yielded as an
    `invalid_case` (no `Config`, its error), which the runner records as a failed case with that
    error. These are: a cell too narrow for the particle, or whose search grid does not fit in
    memory (``cell`` with ``shape``, ``n``, ``size``, ``species``, ``custom`` or ``mesh``: a cell
    of 500 holds a sphere, not a spiky particle of n = 3); the run's memory (``count`` with the
    particle's spheres and the cell); size factors that scale the particle's radii out of range
    (``size`` with the particle); a boundary file's spheres outside the cell (``boundary`` with
    ``cell``); a container that does not fit in the cell, is no wider than the particle or whose
    walls do not fit in memory (``container`` with ``cell``, the particle and ``count``); a rough
    floor too dense to lay on the cell (``floor`` with ``cell``); a source outside the cell or
    the container (``source`` with ``cell``, ``container`` and the particle). A value that fails
    with the first values of the other keys is refused up front, as every bad combination was
    when all cases were made first. Checking every combination up front would mean making every
    case, or repeating those checks of `Config` here, where they would drift apart.
    """

    def __init__(self, blocks: list[tuple[str, tuple[list, list]]], files: SpecFiles) -> None:
        self._count = _check_case_count(blocks)
        self._blocks, self._files = blocks, files
        self._first = [_validated_block(where, keys, lists, files) for where, (keys, lists) in blocks]

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[Case]:
        folders: set[str] = set()
        for (where, (keys, lists)), first in zip(self._blocks, self._first):
            combinations = itertools.product(*lists)
            next(combinations)
            for case in itertools.chain([first], (self._case(where, dict(zip(keys, c))) for c in combinations)):
                if case.folder not in folders:
                    folders.add(case.folder)
                    yield case

    def _case(self, where: str, values: dict) -> Case:
        try:
            return case_of(where, values, self._files)
        except ConfigError as error:
            return invalid_case(where, values, error)


def _validated_block(where: str, keys: list, lists: list, files: SpecFiles) -> Case:
    """A block's first case, after every other value of each list has been validated in the case
    that differs from the first in that key only (a `ConfigError` for the first bad one)."""
    first = [values[0] for values in lists]
    case = case_of(where, dict(zip(keys, first)), files)
    for index, values in enumerate(lists):
        for value in values[1:]:
            case_of(where, dict(zip(keys, first[:index] + [value] + first[index + 1:])), files)
    return case


def _check_case_count(swept: list[tuple[str, tuple[list, list]]]) -> int:
    """The number of cases (the product of each block's list lengths, summed over the blocks);
    more than `MAX_SWEEP_CASES` is refused before any case is made, naming the largest lists."""
    total = 0
    for where, (keys, lists) in swept:
        block = math.prod(len(values) for values in lists)
        total += block
        if total > MAX_SWEEP_CASES:
            sizes = ", ".join(f"{key}: {len(values)}" for key, values in zip(keys, lists) if len(values) > 1)
            raise ConfigError(where, f"{block} cases ({sizes})" if where == swept[0][0] else f"{total} cases in all",
                              f"at most {MAX_SWEEP_CASES} cases per sweep (split it into several sweeps)")
    return total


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
    """The list of values a key takes: a list as is, a range table expanded, a scalar alone (a
    mixture is one value of ``species``; a list of mixtures is swept)."""
    if key == "species":
        if _is_mixture(value):
            return [value]
        if isinstance(value, list) and value and all(_is_mixture(item) for item in value):
            return value
        raise ConfigError(f"{where}.{key}", value, _SPECIES_ALLOWED)
    if key == "threads" and isinstance(value, (list, dict)):
        raise ConfigError(f"{where}.{key}", value, "one whole number (the pile does not depend on it: it is not swept)")
    if isinstance(value, list):
        if not value:
            raise ConfigError(f"{where}.{key}", value, "a non-empty list")
        return value
    if isinstance(value, dict) and "first" in value:
        if key not in _RANGE_KEYS:
            raise ConfigError(f"{where}.{key}", value, "a value or a list (no range for this key)")
        return _range(f"{where}.{key}", value)
    return [value]


def _is_mixture(value) -> bool:
    """A list of species, each a [SHAPE, FRACTION] pair or a table."""

    def species(item) -> bool:
        return isinstance(item, dict) or (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str))

    return isinstance(value, list) and bool(value) and all(species(item) for item in value)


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
        if num > MAX_SWEEP_CASES:
            raise ConfigError(where, table, f"at most {MAX_SWEEP_CASES} values")
        values = [first + (last - first) * i / (num - 1) for i in range(num)]
    else:
        step = table.get("step", 1)
        if step <= 0 or last < first:
            raise ConfigError(where, table, "first <= last and a step > 0")
        span = (last - first) / step * (1 + 1e-12)  # inf for {first = -1e308, last = 1e308}
        if not span < MAX_SWEEP_CASES:
            raise ConfigError(where, table, f"at most {MAX_SWEEP_CASES} values")
        count = math.floor(span) + 1
        values = [first + i * step for i in range(count)]
        if all(isinstance(v, int) for v in (first, last, step)):
            return values
    return [float(f"{v:.12g}") for v in values]  # 0.01 + 2 * 0.01 is 0.03, not 0.030000000000000002


def _block_values(where: str, block: dict) -> tuple[list, list]:
    """The keys of a block and the list of values each takes (their product: its cases)."""
    given = [key for key in PARTICLE_KEYS if key in block]
    if len(given) > 1:
        allowed = f"either {' or '.join(given)} in one block, not both"
        raise ConfigError(f"{where}.{given[1]}", block[given[1]], allowed)
    if not given:
        raise ConfigError(f"{where}.shape", "missing", _PARTICLE_ALLOWED)
    keys = [key for key in KEYS if key in block or key in DEFAULTS]
    return keys, [_values(where, key, block.get(key, DEFAULTS.get(key))) for key in keys]
