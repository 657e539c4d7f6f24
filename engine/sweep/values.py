"""The values of one case of a sweep: each key's value read and checked as ``sdbd deposit`` reads
it (the shape, a cluster file, a mesh and its options, a mixture, a size distribution, the cell, a
boundary; files relative to the spec, each read once), and the case's engine `Config` built from
them. An error names the block, the key, the value and what is allowed (`ConfigError`)."""

from __future__ import annotations

import json
import math
import numbers
import re
from dataclasses import dataclass, replace
from pathlib import Path

from ..config import CLUSTER_FILE_BYTES, MESH_FILE_BYTES, Cell, Config, positions_text_limit
from ..container import Container
from ..drop_region import Source
from ..errors import ConfigError
from ..floor import Floor
from ..mesh import MeshOptions, convert
from ..mixture import SizeDistribution, parse_size, parse_species
from ..packing_files import read_positions
from ..reading import file_digest
from ..shape_library import ALIASES, LIBRARY
from ..shapes import Shape
from .identity import Case, distribution_identity, folder_name, shape_digest

KEYS = (
    "shape", "custom", "mesh", "species", "size", "n", "dphi", "count", "cell", "redrop", "rng", "boundary", "threads",
    "container", "floor", "source", "seed",
)
"""Parameter keys in expansion order (seed last, so the seeds of one case are adjacent)."""
PARTICLE_KEYS = ("shape", "custom", "mesh", "species")
"""The keys that name the particle: one of them per block."""
MESH_OPTIONS = ("size", "scale", "spheres", "precision", "resolution", "no-volume-match")
"""Keys of a ``mesh = {path = FILE, ...}`` table besides ``path``: the options of ``sdbd deposit
--mesh`` (``size`` is the diameter of the volume-equivalent sphere, as ``--size``)."""
SPECIES_KEYS = ("shape", "fraction", "size")
"""Keys of a species table of a mixture."""
DEFAULTS = {"n": 3, "dphi": 0.01, "count": 1000, "cell": 3000.0, "redrop": 1, "rng": "reference", "threads": 1, "seed": 1}
"""Values of the keys a block leaves out (the engine's defaults; n = 3 as the default spiky; one
thread a case, so that a sweep's cases running side by side do not oversubscribe the cores)."""


def case_of(where: str, values: dict, files: SpecFiles) -> Case:
    """Validate one combination of values and build its `Case`."""

    def fail(key: str, error: ConfigError | None = None, allowed: str | None = None):
        allowed = allowed or (error.allowed if error else "")
        return ConfigError(f"{where}.{key}", values.get(key), allowed)

    particle = files.particle(where, values)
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
    surroundings = _surroundings(where, values)
    try:
        config = Config(
            count=values["count"], dphi=values["dphi"], seed=values["seed"], redrop=bool(redrop), cell=cell,
            rng=values["rng"], boundary=boundary, size=size, threads=values["threads"], **particle.keywords,
            **surroundings,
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
    for name in ("container", "floor", "source"):  # only when given: earlier cases keep their identity
        if getattr(config, name) is not None:
            parameters[name] = identity[name] = getattr(config, name).text()
    return Case(parameters, identity, config, folder_name(parameters, identity))


def _surroundings(where: str, values: dict) -> dict:
    """The container, floor and source of one combination of values, parsed as ``sdbd deposit
    --container/--floor/--source`` parse them."""
    keywords = {}
    for name, kind in (("container", Container), ("floor", Floor), ("source", Source)):
        if name in values:
            try:
                keywords[name] = kind.parse(values[name])
            except ConfigError as error:
                raise ConfigError(f"{where}.{name}", values[name], f"{error.parameter}: {error.allowed}") from None
    return keywords


@dataclass(frozen=True)
class _Particle:
    """The particle of a case: the `Config` keywords (shape or species), the table's label and n,
    the extra parameters (mesh, species) and what the pile depends on."""

    keywords: dict
    label: str
    n: int | None
    parameters: dict
    identity: dict


def _particle(where: str, values: dict, files: SpecFiles) -> _Particle:
    """The particle of one combination of values: a shape, a custom file, a mesh or a mixture."""
    if "custom" in values:
        shape, custom_hash = files.shape(where, values["custom"])
        identity = {"custom": custom_hash, "geometry": shape_digest(shape)}
        return _Particle({"shape": shape}, shape.name, None, {}, identity)
    if "mesh" in values:
        shape, path, options, digest = files.mesh(where, values["mesh"])
        identity = {"mesh": digest, "mesh_options": options.given(), "geometry": shape_digest(shape)}
        return _Particle({"shape": shape}, shape.name, None, {"mesh": path, "mesh_options": options.text()}, identity)
    if "species" in values:
        species = files.species(where, values["species"], values["n"])
        uses_n = any(_uses_n(s.label) for s in species)
        identity = [
            {"species": s.label, "fraction": s.fraction, "geometry": shape_digest(s.shape),
             "size": distribution_identity(s.size)}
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
    for name in ("container", "floor", "source"):
        if parameter.startswith(name) and name in values:
            return name
    if parameter == "drop_position":
        return "source"
    return "boundary" if "boundary" in values else "cell"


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


class SpecFiles:
    """Custom cluster, mesh, size table and boundary files, read (and meshes converted) once each,
    relative to the spec's folder; and each particle built once (the cases of one particle, e.g.
    its seeds, share it)."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self.shapes: dict[str, tuple[Shape, str]] = {}
        self.boundaries: dict[tuple, tuple] = {}
        self.meshes: dict[tuple, tuple] = {}
        self.sizes: dict[str, tuple] = {}
        self.mixtures: dict[str, tuple] = {}
        self.particles: dict[str, _Particle] = {}

    def particle(self, where: str, values: dict) -> _Particle:
        """The particle of a combination of values (`_particle`), made once per particle and n."""
        key = json.dumps([values.get(name) for name in (*PARTICLE_KEYS, "n")], sort_keys=True, default=repr)
        if key not in self.particles:
            self.particles[key] = _particle(where, values, self)
        return self.particles[key]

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

    def mesh(self, where: str, value) -> tuple[Shape, str, MeshOptions, str]:
        """The converted shape of ``mesh = FILE`` or ``mesh = {path = FILE, OPTION = ...}``, the
        path as given, the conversion options (read as ``sdbd deposit --mesh`` reads them) and the
        file's SHA-256."""
        table = value if isinstance(value, dict) else {"path": value}
        for key in table:
            if key != "path" and key not in MESH_OPTIONS:
                allowed = "a mesh file, or {path = FILE} with the options " + ", ".join(MESH_OPTIONS)
                raise ConfigError(f"{where}.mesh", value, allowed)
        path = self._path(where, "mesh", table.get("path"))
        flag = table.get("no-volume-match", False)
        if not isinstance(flag, bool):
            raise ConfigError(f"{where}.mesh", value, "no-volume-match = true or false")
        try:
            options = MeshOptions.parse(**{k: table.get(k) for k in MESH_OPTIONS[:-1]}, match_volume=not flag)
            cache_key = (str(path), json.dumps(options.given(), sort_keys=True))
            if cache_key not in self.meshes:
                shape = convert(path, options).shape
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
            self.sizes[value] = (size, distribution_identity(size))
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
