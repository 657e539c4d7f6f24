"""Shapes from triangle meshes: a closed mesh becomes a cluster of overlapping spheres, with a report
of how well the cluster fits it.

The spheres come from the ``multisphere`` package (the MSS algorithm of Buchele, Müller & Pöschel,
Powder Technol. 480 (2026)): the mesh is voxelised (``resolution`` voxels across its shortest
bounding-box edge), spheres are placed at the peaks of its distance transform until the voxel
``precision`` is reached, no sphere of at least ``min_radius`` voxels fits, or ``spheres`` spheres
are placed. Its radii come out about one voxel too large (1.5 voxels for a sphere mesh: the
distance transform counts to the first empty voxel's centre), so by default (``match_volume``) all
radii are then shifted by one common offset that makes the union's volume equal to the mesh's;
the report gives the volume before and after, and the moments, which the offset does not fit.
These options are a `MeshOptions`, read and checked in one place for the command line, a sweep's
mesh table, the app and Python.

Volumes, centres of mass and moments of the union are sampled on a voxel grid (`sdbd.voxels`);
the mesh's exact ones come from trimesh. The particle's centre of mass is the union's (the body
the engine moves), in whose frame the cluster is returned. Each deposited particle is jittered
like the original's (spec §9.1) with a jitter of 1e-4 of the smallest sphere diameter.

``multisphere`` is optional (``pip install 'sdbd[mesh]'``). Its ``__init__`` imports pyvista (VTK,
about 565 MB) for plotting, which sdbd does not use (and its metadata lists only as an extra); so
its computational modules are loaded without that ``__init__``, leaving no module entry behind
(`_multisphere`).
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import importlib.machinery
import importlib.metadata
import importlib.util
import io
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .config import MESH_FILE_BYTES, parse_number
from .errors import ConfigError
from .reading import check_file
from .shapes import Shape
from .voxels import DEFAULT_CELLS, dice, union_properties


INSTALL_HINT = "pip install 'sdbd[mesh]'"
RESOLUTION = 60
"""Default voxels across the mesh's shortest bounding-box edge (multisphere's ``div``)."""
PRECISION = 0.9
"""Default voxel precision at which multisphere stops adding spheres."""
MIN_RADIUS = 4
"""Default smallest sphere radius, in voxels (multisphere's ``min_radius_vox``)."""
MIN_CENTRE_DISTANCE = 4
"""Smallest distance of sphere centres, in voxels (multisphere fails below 4, measured: 3)."""
RELATIVE_JITTER = 1e-4
"""Jitter size per unit of the smallest sphere diameter (the original's 0.006 / 60)."""
MULTISPHERE_MODULE = "multisphere_reconstruction"
"""multisphere's module that holds ``multisphere_from_mesh`` (multisphere 1.1's layout)."""
_PRIVATE_PACKAGE = "sdbd._multisphere"
_multisphere_lock = threading.Lock()


@functools.cache
def _multisphere():
    """multisphere's `MULTISPHERE_MODULE`, loaded past the package's ``__init__`` (which imports
    pyvista, see the module docstring); the one place that knows multisphere's layout.

    Its modules import each other relatively, so they are loaded as submodules of a package made
    here with multisphere's folder as its path. That package is named under sdbd
    (``sdbd._multisphere``), so that nobody else's import can find it or be given it, and it is in
    ``sys.modules`` only while the modules load: they keep their references to each other, and
    afterwards ``sys.modules`` holds no entry of them, while ``import multisphere`` works (or fails)
    as without sdbd. Raises `ConfigError` ("mesh") with the install hint when multisphere is not
    installed, and naming the layout sdbd needs when this one differs.
    """
    found = importlib.util.find_spec("multisphere")
    if found is None or not found.submodule_search_locations:
        raise ConfigError("mesh", "multisphere not installed", f"the optional mesh support: {INSTALL_HINT}")
    spec = importlib.machinery.ModuleSpec(_PRIVATE_PACKAGE, None, is_package=True)
    spec.submodule_search_locations = list(found.submodule_search_locations)
    with _multisphere_lock:
        sys.modules[_PRIVATE_PACKAGE] = importlib.util.module_from_spec(spec)
        try:
            module = importlib.import_module(f"{_PRIVATE_PACKAGE}.{MULTISPHERE_MODULE}")
        except ModuleNotFoundError as error:
            own = (error.name or "").startswith(_PRIVATE_PACKAGE)
            what = f"multisphere {_version('multisphere')}" if own else f"{error.name} not installed"
            raise ConfigError(
                "mesh", what,
                f"multisphere 1.1 with its module {MULTISPHERE_MODULE} ({INSTALL_HINT})" if own
                else f"multisphere's dependencies: {INSTALL_HINT}",
            ) from None
        finally:
            for name in [name for name in sys.modules
                         if name == _PRIVATE_PACKAGE or name.startswith(_PRIVATE_PACKAGE + ".")]:
                del sys.modules[name]
    if not callable(getattr(module, "multisphere_from_mesh", None)):
        raise ConfigError("mesh", f"multisphere {_version('multisphere')}",
                          f"multisphere 1.1 with {MULTISPHERE_MODULE}.multisphere_from_mesh ({INSTALL_HINT})")
    return module


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "(version unknown)"


def mesh_available() -> bool:
    """Whether the optional mesh support (multisphere) is installed (also when installed since
    this process started: the import system's caches are invalidated first)."""
    importlib.invalidate_caches()
    return importlib.util.find_spec("multisphere") is not None


def load_mesh(source):
    """A closed triangle mesh from a path (anything trimesh loads) or a trimesh.Trimesh.

    Raises ConfigError("mesh", ...) for an unreadable file, an empty mesh, or a mesh that does not
    enclose a volume (not watertight, or inside out), saying how to repair it.
    """
    import trimesh

    name = str(source) if not isinstance(source, trimesh.Trimesh) else "the mesh"
    if isinstance(source, trimesh.Trimesh):
        mesh = source.copy()
    else:
        path = Path(source)
        if not path.exists():
            raise ConfigError("mesh", str(path), "an existing mesh file (STL, OBJ, PLY, OFF, GLB ...)")
        check_file(path, "mesh", MESH_FILE_BYTES, why="a binary STL of 5 million triangles")
        try:
            loaded = trimesh.load(path, force="mesh")
        except Exception as error:  # trimesh raises many kinds on bad files
            message = str(error).splitlines()[0][:80] if str(error) else type(error).__name__
            raise ConfigError(
                "mesh", str(path), f"a triangle mesh file trimesh can read ({message})"
            ) from None
        mesh = loaded if isinstance(loaded, trimesh.Trimesh) else None
        if mesh is None or len(mesh.faces) == 0:
            raise ConfigError("mesh", str(path), "a file holding a triangle mesh with faces")
    if len(mesh.faces) == 0:
        raise ConfigError("mesh", name, "a triangle mesh with faces")
    if not mesh.is_watertight:
        raise ConfigError(
            "mesh", name,
            "a closed (watertight) surface; close its holes first (e.g. MeshLab's 'Close Holes', "
            "or trimesh: mesh.fill_holes(); mesh.merge_vertices())",
        )
    if not mesh.is_winding_consistent or mesh.volume <= 0:
        mesh.fix_normals()
    if not mesh.volume > 0:
        raise ConfigError("mesh", name, "a surface enclosing a positive volume (fix its normals)")
    return mesh


@dataclass(frozen=True)
class FitReport:
    """How a converted cluster fits its mesh (all in the cell's units, after scaling)."""

    spheres: int
    mesh_volume: float
    raw_volume: float  # union volume of multisphere's spheres
    volume: float  # union volume of the returned cluster
    radius_offset: float  # common offset added to multisphere's radii (match_volume)
    dice: float  # 2 |mesh ∩ union| / (|mesh| + |union|), voxel-sampled
    mesh_moments: np.ndarray  # principal moments of inertia, unit density, ascending
    moments: np.ndarray
    centre_offset: float  # distance of the union's centre of mass from the mesh's
    radius_range: tuple[float, float]
    scale: float  # factor applied to the mesh's coordinates
    voxel_size: float  # multisphere's voxel, in the cell's units
    sampling: float  # voxel size of the sampled union figures
    seconds: float

    @property
    def volume_error(self) -> float:
        return self.volume / self.mesh_volume - 1.0

    @property
    def raw_volume_error(self) -> float:
        return self.raw_volume / self.mesh_volume - 1.0

    @property
    def moment_errors(self) -> np.ndarray:
        return self.moments / self.mesh_moments - 1.0

    def lines(self) -> list[str]:
        """The report as text lines."""
        low, high = self.radius_range
        moments = " ".join(f"{e:+.2%}" for e in self.moment_errors)
        return [
            f"spheres: {self.spheres} (radii {low:.4g} to {high:.4g})",
            f"mesh volume: {self.mesh_volume:.6g}",
            f"cluster volume (union): {self.volume:.6g} ({self.volume_error:+.2%}; multisphere's "
            f"radii {self.raw_volume_error:+.2%}, offset {self.radius_offset:+.4g})",
            f"Dice coefficient: {self.dice:.4f}",
            f"principal moments: mesh {' '.join(f'{m:.4g}' for m in self.mesh_moments)}; "
            f"cluster {' '.join(f'{m:.4g}' for m in self.moments)} ({moments})",
            f"centre of mass offset: {self.centre_offset:.3g}",
            f"scale {self.scale:.6g}, voxel {self.voxel_size:.4g}, sampled at {self.sampling:.3g}, "
            f"{self.seconds:.1f} s",
        ]

    def summary(self) -> dict:
        """JSON-serialisable figures."""
        return {
            "spheres": self.spheres,
            "mesh_volume": self.mesh_volume,
            "volume": self.volume,
            "volume_error": self.volume_error,
            "raw_volume_error": self.raw_volume_error,
            "radius_offset": self.radius_offset,
            "dice": self.dice,
            "mesh_moments": self.mesh_moments.tolist(),
            "moments": self.moments.tolist(),
            "moment_errors": self.moment_errors.tolist(),
            "centre_offset": self.centre_offset,
            "scale": self.scale,
            "seconds": self.seconds,
        }


@dataclass(frozen=True)
class MeshFit:
    """A converted mesh: the particle shape, the fit report, and the scaled mesh in the shape's
    frame (for pictures)."""

    shape: Shape
    report: FitReport
    mesh: object


def _matched_offset(centres, radii, volume: float, cells: int) -> float:
    """The common radius offset d for which the union of spheres (centres, radii + d) has
    ``volume`` (bisection; the union's volume grows with d)."""
    low, high = -0.9 * float(radii.min()), 0.0
    while union_properties(centres, radii + high, cells).volume < volume:
        high = 2.0 * high + 0.1 * float(radii.max())
    for _ in range(40):
        middle = 0.5 * (low + high)
        if union_properties(centres, radii + middle, cells).volume < volume:
            low = middle
        else:
            high = middle
        if high - low < 1e-6 * float(radii.max()):
            break
    return 0.5 * (low + high)


def _positive(name: str, value, integer: bool = False):
    bad = isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating))
    if bad or not math.isfinite(value) or value <= 0 or (integer and int(value) != value):
        raise ConfigError(name, value, "a whole number > 0" if integer else "a number > 0")
    return int(value) if integer else float(value)


@dataclass(frozen=True)
class MeshOptions:
    """How a mesh becomes a cluster, checked here: the options of ``sdbd deposit --mesh`` and
    ``sdbd shape``, of a sweep's ``mesh = {path = FILE, ...}`` table and of the app's upload (the
    defaults). None is "not given": the default applies, and `given` leaves the option out.

    Attributes
    ----------
    size : diameter of the volume-equivalent sphere, in the cell's units (the mesh is scaled);
        default: the mesh keeps its own units. Not together with ``scale``.
    scale : factor applied to the mesh's coordinates.
    spheres : the most spheres to place (multisphere's ``max_spheres``); without ``precision``
        the precision criterion is then off, so the cluster gets up to this many spheres.
    precision : voxel precision in (0, 1] at which to stop (default 0.9 without ``spheres``).
    resolution : voxels across the shortest bounding-box edge (default `RESOLUTION`, 60).
    match_volume : shift all radii by one offset so the union has the mesh's volume.
    min_radius : smallest sphere radius in voxels (default `MIN_RADIUS`, 4).
    cells : voxels per longest edge for the sampled volumes, moments and Dice coefficient
        (default `sdbd.voxels.DEFAULT_CELLS`).
    """

    size: float | None = None
    scale: float | None = None
    spheres: int | None = None
    precision: float | None = None
    resolution: int | None = None
    match_volume: bool = True
    min_radius: int | None = None
    cells: int | None = None

    def __post_init__(self) -> None:
        if self.size is not None and self.scale is not None:
            raise ConfigError("size", self.size, "either --size or --scale, not both")
        for name, integer in (("size", False), ("scale", False), ("resolution", True), ("min_radius", True),
                              ("spheres", True), ("cells", True)):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _positive(name.replace("_", "-"), value, integer))
        precision = self.precision
        if precision is not None and not (isinstance(precision, (int, float)) and 0 < precision <= 1):
            raise ConfigError("precision", precision, "a number in (0, 1]")

    @classmethod
    def parse(cls, **values) -> "MeshOptions":
        """The options from text (the command line) or numbers (a sweep's TOML table), each read
        as the command line reads numbers (`sdbd.config.parse_number`: "8" and 8.0 are 8
        spheres); None: not given; ``match_volume`` as it is."""
        parsed = {
            name: value if name == "match_volume" else parse_number(name, value, _KINDS[name])
            for name, value in values.items() if value is not None
        }
        return cls(**parsed)

    def given(self) -> dict:
        """The options given, by name, defaults left out (``match_volume`` only when off): what a
        checkpoint's shape id and a sweep case's identity record."""
        options = {}
        for item in fields(self):
            value = getattr(self, item.name)
            if value is not None and not (item.name == "match_volume" and value):
                options[item.name] = value
        return options

    def text(self) -> str:
        """The options given as ``key=value`` pairs in name order (``resolution=30,spheres=4``)."""
        options = self.given()
        return ",".join(f"{key}={options[key]}" for key in sorted(options))


_KINDS = {"size": float, "scale": float, "spheres": int, "precision": float, "resolution": int,
          "min_radius": int, "cells": int}
"""How `MeshOptions.parse` reads each option's text."""


def convert(source, options: MeshOptions | None = None, *, name: str | None = None) -> MeshFit:
    """Convert a closed mesh (path or trimesh.Trimesh) into a jittered cluster `Shape`, with
    ``options`` (`MeshOptions`; default: all defaults) and the report of its fit; ``name`` names
    the shape (default: the file's stem)."""
    started = time.perf_counter()
    options = MeshOptions() if options is None else options
    if not isinstance(options, MeshOptions):
        raise ConfigError("mesh options", options, "a MeshOptions")
    mesh = load_mesh(source)
    factor = 1.0
    if options.size is not None:
        equivalent = (6.0 * mesh.volume / math.pi) ** (1.0 / 3.0)
        factor = options.size / equivalent
    elif options.scale is not None:
        factor = options.scale
    resolution = RESOLUTION if options.resolution is None else options.resolution
    min_radius = MIN_RADIUS if options.min_radius is None else options.min_radius
    cells = DEFAULT_CELLS if options.cells is None else options.cells
    spheres, precision = options.spheres, options.precision
    if precision is None and spheres is None:
        precision = PRECISION
    match_volume = options.match_volume
    mesh.apply_scale(factor)
    reconstruction = _multisphere()
    with contextlib.redirect_stdout(io.StringIO()):  # it prints why it stopped
        try:
            pack = reconstruction.multisphere_from_mesh(
                mesh=mesh, div=resolution, padding=2, min_radius_vox=min_radius,
                precision=precision, min_center_distance_vox=MIN_CENTRE_DISTANCE,
                max_spheres=spheres, confine_mesh=False,
            )
        except (ValueError, RuntimeError) as error:
            raise ConfigError("mesh", name or str(source), f"a mesh multisphere can convert ({error})") from None
    centres = np.asarray(pack.centers, dtype=np.float64)
    raw_radii = np.asarray(pack.radii, dtype=np.float64)
    if len(raw_radii) == 0:
        allowed = "a body at least 2 x min-radius voxels thick; raise --resolution or lower --min-radius"
        raise ConfigError("mesh", name or str(source), allowed)
    raw = union_properties(centres, raw_radii, cells)
    offset = _matched_offset(centres, raw_radii, float(mesh.volume), cells) if match_volume else 0.0
    radii = raw_radii + offset
    union = union_properties(centres, radii, cells)
    mesh_cm = np.asarray(mesh.center_mass, dtype=np.float64)
    origin = union.centre_of_mass
    centres = centres - origin
    mesh.apply_translation(-origin)
    stem = name or (Path(source).stem if isinstance(source, (str, os.PathLike)) else "mesh")
    shape = Shape(
        stem, centres, radii, jitter=True, centre_of_mass=np.zeros(3),
        jitter_size=RELATIVE_JITTER * 2.0 * float(radii.min()),
    )
    report = FitReport(
        spheres=len(radii),
        mesh_volume=float(mesh.volume),
        raw_volume=raw.volume,
        volume=union.volume,
        radius_offset=offset,
        dice=dice(mesh.vertices, mesh.faces, centres, radii, cells),
        mesh_moments=np.linalg.eigvalsh(np.asarray(mesh.moment_inertia, dtype=np.float64)),
        moments=union.principal_moments,
        centre_offset=float(np.linalg.norm(origin - mesh_cm)),
        radius_range=(float(radii.min()), float(radii.max())),
        scale=factor,
        voxel_size=float(np.min(mesh.extents)) / resolution,
        sampling=union.h,
        seconds=time.perf_counter() - started,
    )
    return MeshFit(shape, report, mesh)


def from_mesh(source, **options) -> Shape:
    """The particle `Shape` of a closed mesh (path or trimesh.Trimesh): `convert`'s shape, without
    the fit report; ``options`` are those of `MeshOptions` (``from_mesh("grain.stl", size=60)``)."""
    return convert(source, MeshOptions(**options)).shape


def write_cluster(path: str | os.PathLike, shape: Shape, header: list[str] = ()) -> None:
    """Write ``shape`` as ``x y z R`` lines (the format of ``--custom``), atomically: '#' header
    lines, then the directives `Shape.from_file` reads (centre of mass, jitter size)."""
    from .atomic import atomic_write

    cm = shape.centre_of_mass_of(shape.centres, shape.radii)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as handle:
        for line in header:
            handle.write(f"# {line}\n")
        handle.write(f"# centre_of_mass: {cm[0]:.17g} {cm[1]:.17g} {cm[2]:.17g}\n")
        if shape.jitter:
            handle.write(f"# jitter: {shape.jitter_size:.17g}\n")
        for (x, y, z), r in zip(shape.centres, shape.radii):
            handle.write(f"{x:.17g} {y:.17g} {z:.17g} {r:.17g}\n")
