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
inclusive) or ``{first, last, num}`` (evenly spaced, inclusive). The particle is one of ``shape`` (a
name, PARTICLE number or library spec such as ``"rod:aspect=4"``), ``custom`` (a cluster file),
``mesh`` (a mesh file, or ``{path = FILE, size = D, ...}`` with the conversion options of ``sdbd
deposit --mesh``) or ``species`` (a mixture: ``[[SHAPE, FRACTION], ...]`` or tables ``{shape,
fraction, size}``, as ``--species`` takes; a list of mixtures is swept); ``size`` is a size
distribution as ``--size-distribution`` takes; ``threads`` (one number, 1 by default) is the
threads each case settles its pile with (``--threads``): the pile does not depend on it, so it is
neither swept nor part of a case's identity. They are parsed by the engine's own parsers
(`sdbd.mixture`, `sdbd.mesh`, the deposit command's mesh options). Every case is validated
here, before anything runs, by building its engine `Config`; an error names the block, the key,
the value and what is allowed (`ConfigError`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import numbers
import os
import re
import sys
from dataclasses import dataclass, fields, replace
from types import SimpleNamespace
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..config import CLUSTER_FILE_BYTES, MESH_FILE_BYTES, SPEC_FILE_BYTES, Cell, Config, positions_text_limit
from ..errors import ConfigError
from ..mixture import SizeDistribution, parse_size, parse_species
from ..packing_files import read_positions
from ..reading import file_digest, read_text
from ..shape_library import ALIASES, LIBRARY
from ..shapes import Shape

KEYS = (
    "shape", "custom", "mesh", "species", "size", "n", "dphi", "count", "cell", "redrop", "rng", "boundary", "threads",
    "seed",
)
"""Parameter keys in expansion order (seed last, so the seeds of one case are adjacent)."""
PARTICLE_KEYS = ("shape", "custom", "mesh", "species")
"""The keys that name the particle: one of them per block."""
MESH_OPTIONS = ("size", "scale", "spheres", "precision", "resolution", "no-volume-match")
"""Keys of a ``mesh = {path = FILE, ...}`` table besides ``path``: the options of ``sdbd deposit
--mesh`` (``size`` is the diameter of the volume-equivalent sphere, as ``--size``)."""
SPECIES_KEYS = ("shape", "fraction", "size")
"""Keys of a species table of a mixture."""
_PARTICLE_ALLOWED = (
    "a shape (sphere, spiky, cube, 0/1/2 or a library spec such as rod:aspect=4), custom = FILE, "
    "mesh = FILE or species = [[SHAPE, FRACTION], ...]"
)
_SPECIES_ALLOWED = (
    "a mixture: a list of [SHAPE, FRACTION] pairs or {shape, fraction, size} tables "
    "(e.g. [[\"spiky:n=3\", 0.5], [\"cube:n=3\", 0.5]]), or a list of such mixtures (swept)"
)
DEFAULTS = {"n": 3, "dphi": 0.01, "count": 1000, "cell": 3000.0, "redrop": 1, "rng": "reference", "threads": 1, "seed": 1}
"""Values of the keys a block leaves out (the engine's defaults; n = 3 as the default spiky; one
thread a case, so that a sweep's cases running side by side do not oversubscribe the cores)."""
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
    text = read_text(path, "spec", SPEC_FILE_BYTES, errors="strict")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"spec {path}", "TOML syntax", f"valid TOML ({error})") from None
    except RecursionError:
        raise ConfigError(f"spec {path}", "arrays or tables nested too deep", NESTING_ALLOWED) from None
    return expand(data, path.parent)


NESTING_ALLOWED = "values nested a few levels deep (a list of mixtures is the deepest a spec needs: 4)"


def expand(data: dict, base: str | os.PathLike = ".") -> list[Case]:
    """The cases of a spec given as a dict (the parsed TOML); duplicates are dropped."""
    try:
        return _expand(data, base)
    except RecursionError:  # a value nested thousands deep, given as a dict
        raise ConfigError("spec", "values nested too deep", NESTING_ALLOWED) from None


def _expand(data: dict, base: str | os.PathLike) -> list[Case]:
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
        # a block's own particle (shape, custom, mesh or species) replaces the defaults' one
        own = any(key in block for key in PARTICLE_KEYS)
        inherited = {k: v for k, v in defaults.items() if not (own and k in PARTICLE_KEYS)}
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
    given = [key for key in PARTICLE_KEYS if key in block]
    if len(given) > 1:
        allowed = f"either {' or '.join(given)} in one block, not both"
        raise ConfigError(f"{where}.{given[1]}", block[given[1]], allowed)
    if not given:
        raise ConfigError(f"{where}.shape", "missing", _PARTICLE_ALLOWED)
    keys = [key for key in KEYS if key in block or key in DEFAULTS]
    lists = [_values(where, key, block.get(key, DEFAULTS.get(key))) for key in keys]
    return [_case(where, dict(zip(keys, combination)), files) for combination in itertools.product(*lists)]


def _case(where: str, values: dict, files: "_FileCache") -> Case:
    """Validate one combination of values and build its `Case`."""

    def fail(key: str, error: ConfigError | None = None, allowed: str | None = None):
        allowed = allowed or (error.allowed if error else "")
        return ConfigError(f"{where}.{key}", values.get(key), allowed)

    particle = _particle(where, values, files)
    size, size_identity = None, None
    if "size" in values:
        size, size_identity = files.size(where, values["size"])
    cell = _cell(f"{where}.cell", values["cell"])
    redrop = values["redrop"]
    if redrop not in (0, 1) or isinstance(redrop, float):
        raise fail("redrop", allowed="0 (freeze), 1 (redrop), false or true")
    boundary, boundary_hash = None, None
    if "boundary" in values:
        boundary, boundary_hash = files.boundary(where, values["boundary"], cell)
    try:
        config = Config(
            count=values["count"], dphi=values["dphi"], seed=values["seed"], redrop=bool(redrop), cell=cell,
            rng=values["rng"], boundary=boundary, size=size, threads=values["threads"], **particle.keywords,
        )
    except ConfigError as error:
        key = _config_key(error.parameter, values)
        raise fail(key, allowed=_allowed(error, key)) from None
    parameters = {
        "shape": particle.label,
        "n": particle.n,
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
    # the keys of the shapes work only when given, so the cases of earlier specs keep their identity
    parameters.update(particle.parameters)
    identity = {**parameters, **particle.identity, "boundary": boundary_hash}
    if size is not None:
        parameters["size"] = _size_label(values["size"], size)
        identity["size"] = size_identity
    return Case(parameters, identity, config, _folder_name(parameters, identity))


@dataclass(frozen=True)
class _Particle:
    """The particle of a case: the `Config` keywords (shape or species), the table's label and n,
    the extra parameters (mesh, species) and what the pile depends on."""

    keywords: dict
    label: str
    n: int | None
    parameters: dict
    identity: dict


def _particle(where: str, values: dict, files: "_FileCache") -> _Particle:
    """The particle of one combination of values: a shape, a custom file, a mesh or a mixture."""
    if "custom" in values:
        shape, custom_hash = files.shape(where, values["custom"])
        identity = {"custom": custom_hash, "geometry": shape_digest(shape)}
        return _Particle({"shape": shape}, shape.name, None, {}, identity)
    if "mesh" in values:
        shape, path, options, digest = files.mesh(where, values["mesh"])
        text = ",".join(f"{key}={options[key]}" for key in sorted(options))
        identity = {"mesh": digest, "mesh_options": options, "geometry": shape_digest(shape)}
        return _Particle({"shape": shape}, shape.name, None, {"mesh": path, "mesh_options": text}, identity)
    if "species" in values:
        species = files.species(where, values["species"], values["n"])
        uses_n = any(_uses_n(s.label) for s in species)
        identity = [
            {"species": s.label, "fraction": s.fraction, "geometry": shape_digest(s.shape),
             "size": _size_identity(s.size)}
            for s in species
        ]
        text = "; ".join(f"{s.label} {s.fraction:g}" for s in species)
        n = int(values["n"]) if uses_n else None
        return _Particle({"species": species}, "mixture", n, {"species": text}, {"species": identity})
    try:
        shape = Shape.from_name(values["shape"], values["n"])
    except ConfigError as error:
        key = "n" if error.parameter == "n" else "shape"
        allowed = error.allowed if error.parameter in ("n", "shape", "particle") else _allowed(error, "")
        raise ConfigError(f"{where}.{key}", values.get(key), allowed) from None
    n = int(values["n"]) if _uses_n(values["shape"]) else None
    return _Particle({"shape": shape}, _shape_label(values["shape"], shape), n, {}, {"geometry": shape_digest(shape)})


def _uses_n(spec) -> bool:
    """Whether the shape of ``spec`` takes its size from the sweep's n (spiky and cube without n=);
    the cases of the other shapes do not depend on n (n is blank in the table)."""
    if isinstance(spec, int) and not isinstance(spec, bool):
        return spec in (1, 2)
    name, _, rest = str(spec).strip().partition(":")
    name = name.strip().lower()
    entry = LIBRARY.get(ALIASES.get(name, name))
    sets_n = re.search(r"(^|,)\s*n\s*=", rest) is not None
    return entry is not None and not sets_n and any(p.name == "n" for p in entry.parameters)


def _config_key(parameter: str, values: dict) -> str:
    """The spec key a `Config` error is about."""
    if parameter in values:
        return parameter
    if parameter.startswith("species"):
        return "species"
    if parameter.startswith("size"):
        return "size"
    if parameter == "cell":
        return "cell"
    if parameter == "shape":
        return next(key for key in PARTICLE_KEYS if key in values)
    return "boundary" if "boundary" in values else "cell"


def _size_identity(size: SizeDistribution | None) -> dict | None:
    """What a size distribution draws (a table by its sizes and fractions, not its file name)."""
    if size is None:
        return None
    return {
        "kind": size.kind, "mean": float(size.mean), "spread": float(size.spread),
        "sizes": [float(v) for v in size.sizes], "fractions": [float(v) for v in size.fractions],
    }


def _size_label(given, size: SizeDistribution) -> str:
    """The size column: ``lognormal(1,0.2)``, or the ``table(FILE)`` as written."""
    return str(given).strip() if size.kind == "table" else size.describe()


_FILE_IN_SPEC = re.compile(r"(table\(\s*)([^)]*?)(\s*\))|(path=)([^,]*)")


def _relative_to(base: Path, text: str) -> str:
    """``text`` with the files it names (``table(FILE)``, ``path=FILE``) taken relative to ``base``."""

    def resolve(match: re.Match) -> str:
        if match.group(1) is not None:
            head, name, tail = match.group(1), match.group(2), match.group(3)
        else:
            head, name, tail = match.group(4), match.group(5), ""
        path = Path(name.strip())
        return head + str(path if path.is_absolute() or not name.strip() else base / path) + tail

    return _FILE_IN_SPEC.sub(resolve, text)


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
    if parameters.get("mesh"):
        parts[0] = "mesh-" + parts[0]
    if parameters.get("species"):
        parts.append(_part(parameters["species"].replace("; ", "+"))[:80])
    if parameters.get("size"):
        parts.append("size-" + _part(parameters["size"])[:40])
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
    parts.append(f"seed{parameters['seed']}")
    return "_".join(parts)[: FOLDER_CHARACTERS - len(digest) - 1] + "_" + digest


FOLDER_CHARACTERS = 200
"""Longest case folder name (file systems allow 255 bytes); the hash at its end keeps it unique."""


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-." else "-" for c in str(text))


def _part(text: str) -> str:
    """A folder name part of free text (a mixture, a distribution): `_safe`, runs of '-' as one."""
    return re.sub("-+", "-", _safe(text)).strip("-")


class _FileCache:
    """Custom cluster, mesh, size table and boundary files, read (and meshes converted) once each,
    relative to the spec's folder."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self.shapes: dict[str, tuple[Shape, str]] = {}
        self.boundaries: dict[tuple, tuple] = {}
        self.meshes: dict[tuple, tuple] = {}
        self.sizes: dict[str, tuple] = {}
        self.mixtures: dict[str, tuple] = {}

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
            self.shapes[value] = (shape, file_digest(path, f"{where}.custom", CLUSTER_FILE_BYTES))
        return self.shapes[value]

    def boundary(self, where: str, value, cell: Cell) -> tuple[tuple, str]:
        key = (value, cell.box)
        if key not in self.boundaries:
            path = self._path(where, "boundary", value)
            try:
                fixed = read_positions(path, 1, cell.box)
            except ConfigError as error:
                raise ConfigError(f"{where}.boundary", value, f"{error.parameter}: {error.allowed}") from None
            digest = file_digest(path, f"{where}.boundary", positions_text_limit())
            self.boundaries[key] = ((fixed.centres, fixed.radii), digest)
        return self.boundaries[key]

    def mesh(self, where: str, value) -> tuple[Shape, str, dict, str]:
        """The converted shape of ``mesh = FILE`` or ``mesh = {path = FILE, OPTION = ...}``, the
        path as given, the conversion options (as ``sdbd deposit --mesh`` parses them) and the
        file's SHA-256."""
        from ..mesh import conversion_options  # as the deposit command parses them

        table = value if isinstance(value, dict) else {"path": value}
        for key in table:
            if key != "path" and key not in MESH_OPTIONS:
                allowed = "a mesh file, or {path = FILE} with the options " + ", ".join(MESH_OPTIONS)
                raise ConfigError(f"{where}.mesh", value, allowed)
        path = self._path(where, "mesh", table.get("path"))
        flag = table.get("no-volume-match", False)
        if not isinstance(flag, bool):
            raise ConfigError(f"{where}.mesh", value, "no-volume-match = true or false")
        given = SimpleNamespace(**{k.replace("-", "_"): table.get(k) for k in MESH_OPTIONS[:-1]}, no_volume_match=flag)
        try:
            options = conversion_options(given)
            cache_key = (str(path), json.dumps(options, sort_keys=True))
            if cache_key not in self.meshes:
                from ..mesh import convert

                shape = convert(path, **options).shape
                self.meshes[cache_key] = (shape, file_digest(path, f"{where}.mesh", MESH_FILE_BYTES))
        except ConfigError as error:
            raise ConfigError(f"{where}.mesh", value, _allowed(error, "")) from None
        shape, digest = self.meshes[cache_key]
        return shape, table["path"], options, digest

    def size(self, where: str, value) -> tuple[SizeDistribution, dict]:
        """A size distribution as ``--size-distribution`` takes it (a table file relative to the spec)."""
        if not isinstance(value, str):
            allowed = "a size distribution: uniform(MEAN,SPREAD), normal(MEAN,SPREAD), lognormal(MEAN,SPREAD) or table(FILE)"
            raise ConfigError(f"{where}.size", value, allowed)
        if value not in self.sizes:
            try:
                size = parse_size(_relative_to(self.base, value))
            except ConfigError as error:
                raise ConfigError(f"{where}.size", value, _allowed(error, "size distribution")) from None
            self.sizes[value] = (size, _size_identity(size))
        return self.sizes[value]

    def species(self, where: str, mixture: list, n) -> tuple:
        """The `Species` of a mixture, each parsed as ``--species SHAPE FRACTION`` is (`parse_species`)."""
        pairs = []
        for item in mixture:
            if isinstance(item, dict):
                if set(item) - set(SPECIES_KEYS) or not {"shape", "fraction"} <= set(item):
                    allowed = "a species table {shape, fraction} with an optional size"
                    raise ConfigError(f"{where}.species", item, allowed)
                spec = item["shape"]
                if "size" in item:
                    spec = f"{spec}{',' if ':' in str(spec) else ':'}size={item['size']}"
                pairs.append((spec, item["fraction"]))
            else:
                pairs.append(tuple(item))
        key = json.dumps([pairs, n], default=str)
        if key not in self.mixtures:
            species = []
            for spec, fraction in pairs:
                if not isinstance(spec, str) or isinstance(fraction, bool) or not isinstance(fraction, numbers.Real):
                    allowed = "a species [SHAPE, FRACTION]: a shape spec (text) and a number"
                    raise ConfigError(f"{where}.species", [spec, fraction], allowed)
                try:
                    parsed = parse_species(_relative_to(self.base, spec), fraction, n)
                except ConfigError as error:
                    raise ConfigError(f"{where}.species", spec, _allowed(error, "species")) from None
                species.append(replace(parsed, label=spec.strip()))  # named as written, files as given
            self.mixtures[key] = tuple(species)
        return self.mixtures[key]


def _allowed(error: ConfigError, key: str) -> str:
    """An engine error's "allowed", with the parameter it named when that is not the key itself."""
    if error.parameter == key:
        return error.allowed
    return f"{error.parameter} {error.value!r}: {error.allowed}"
