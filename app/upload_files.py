"""What an uploaded file becomes: a cluster shape or a converted mesh, a finished pile and its
species, or a file kept for the run's options (cluster, mesh, boundary spheres, size table).

Files are read by the engine's own readers, as ``sdbd deposit`` and ``sdbd analyze`` read them;
errors name the file as the user knows it (its name in the upload), never the server's
temporary copy. `UploadFolder` keeps the files a run's settings name (`sdbd.app.settings`) for
the life of the server. `mesh_support_problem` says when the mesh extra was installed while
the server runs and cannot be used before a restart.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdbd import ConfigError, Shape

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")
"""Uploads with these suffixes are meshes, converted to clusters by sdbd.mesh (sdbd[mesh])."""
RESTART = ("the mesh extra (sdbd[mesh]) was installed while the server runs: restart the server "
           "(Ctrl-C, then sdbd serve again) to use it")
"""What the page says when a mesh cannot be converted before a restart."""


def upload_name(name: str, default: str) -> str:
    """The file name of an upload, safe to use as a file name and to show."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", Path(name or default).name)
    return safe if safe.strip(".") else default


def _renamed(error: ConfigError, path: Path, name: str) -> ConfigError:
    def rename(text):
        return text.replace(str(path), name) if isinstance(text, str) else text

    return ConfigError(rename(str(error.parameter)), rename(error.value), rename(error.allowed))


@contextlib.contextmanager
def uploaded(name: str, content: bytes, default: str) -> Iterator[Path]:
    """A temporary copy of an upload under its own name; errors name the file as the user knows
    it (not the temporary copy)."""
    safe = upload_name(name, default)
    with tempfile.TemporaryDirectory(prefix="sdbd-upload-") as folder:
        path = Path(folder) / safe
        path.write_bytes(content)
        try:
            yield path
        except ConfigError as error:
            raise _renamed(error, path, safe) from None


def is_mesh(name: str) -> bool:
    return Path(name).suffix.lower() in MESH_SUFFIXES


@dataclass(frozen=True)
class Kept:
    """A file kept for a run: where it is, and the name the user gave it."""

    path: Path
    name: str


class UploadFolder:
    """Uploaded files kept for the run settings that name them, for the life of the server
    (one folder, removed by `close`); the same content under the same name is kept once."""

    def __init__(self) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="sdbd-uploads-"))

    def keep(self, name: str, content: bytes, default: str) -> Kept:
        safe = upload_name(name, default)
        digest = hashlib.sha256(content).hexdigest()[:12]
        folder = self.folder / digest
        folder.mkdir(exist_ok=True)
        path = folder / safe
        if not path.exists():
            path.write_bytes(content)
        return Kept(path, safe)

    def name_of(self, path: str | Path | None) -> str | None:
        """The user's name of a kept file (its path under this folder), else the path itself."""
        if path is None:
            return None
        path = Path(path)
        return path.name if self.folder in path.parents else str(path)

    @contextlib.contextmanager
    def named(self, kept: Kept):
        """Errors inside name ``kept`` as the user knows it."""
        try:
            yield kept.path
        except ConfigError as error:
            raise _renamed(error, kept.path, kept.name) from None

    def close(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


# ---- shapes -----------------------------------------------------------------------------------


def cluster_shape(path: Path) -> Shape:
    """A cluster file of lines ``x y z R``, as ``sdbd deposit --custom`` reads it."""
    return Shape.from_file(path)


def mesh_support_problem() -> str | None:
    """None when a mesh can be converted in this process; else why not, in the page's words.

    Installing ``sdbd[mesh]`` while the server runs brings multisphere and its dependencies
    (SciPy, scikit-image). multisphere's import is retried at every upload (import caches
    invalidated first); but trimesh, imported by the server before, has replaced each optional
    dependency it did not find by a stand-in that raises (``trimesh.exceptions.
    ExceptionWrapper``), and keeps it: its voxel fill then fails until the process restarts.
    """
    importlib.invalidate_caches()
    if importlib.util.find_spec("multisphere") is None:
        return None  # the engine's own message (how to install it) applies
    trimesh_exceptions = sys.modules.get("trimesh.exceptions")
    if trimesh_exceptions is None:
        return None  # trimesh not imported yet: it will find what is installed
    wrapper = trimesh_exceptions.ExceptionWrapper
    for name, module in list(sys.modules.items()):
        if not name.startswith("trimesh") or module is None:
            continue
        for value in list(vars(module).values()):
            if type(value) is not wrapper:  # (the stand-in raises on any attribute, __class__ aside)
                continue
            kind, arguments = object.__getattribute__(value, "exception")
            missing = re.search(r"No module named '([^']+)'", str(arguments[0]) if arguments else "")
            if issubclass(kind, ImportError) and missing \
                    and importlib.util.find_spec(missing.group(1).split(".")[0]) is not None:
                return RESTART
    return None


def convert_mesh(path: Path, options=None):
    """The `sdbd.mesh.MeshFit` of a mesh file with the `sdbd.mesh.MeshOptions` ``options``
    (None: the defaults); `ConfigError` naming the mesh when the mesh extra needs a restart
    first."""
    from sdbd.mesh import convert

    problem = mesh_support_problem()
    if problem is not None:
        raise ConfigError("mesh", path.name, problem)
    return convert(path, options)


# ---- piles ------------------------------------------------------------------------------------


def _number(value):
    """A GUI number as the engine expects it: integral floats become ints."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def packing_from_upload(name: str, content: bytes, per_particle: object):
    """A finished pile from an uploaded sdbd pile file (``.npz``) or positions file (lines
    ``x y z R``, ``.gz`` ok), read as ``sdbd analyze`` reads it; ``per_particle`` groups the
    spheres of a positions file only (a pile file has its own particles)."""
    from sdbd.packing_files import read_packing

    with uploaded(name, content, "pile.txt") as path:
        pile_file = content[:4] == b"PK\x03\x04" or path.suffix == ".npz"  # as read_packing tells
        return read_packing(path, None if pile_file else _number(per_particle))


def pile_file_species(path) -> tuple[np.ndarray, tuple[str, ...]] | None:
    """The species index of each particle and the species' names recorded in a pile file by
    ``sdbd deposit --pile`` (a mixture or a size distribution), or None (none recorded, or a
    positions file)."""
    from sdbd.packing_files import load_pile
    from sdbd.reading import head

    if head(path, "pile file") != b"PK\x03\x04":
        return None
    _, metadata = load_pile(path)
    if "particle_species" not in metadata or "species" not in metadata:
        return None
    return (np.asarray(metadata["particle_species"], dtype=np.int64),
            tuple(str(n) for n in metadata["species"]))


def pile_file_metadata(path) -> dict:
    """The metadata a pile file records (empty for a positions file)."""
    from sdbd.packing_files import load_pile
    from sdbd.reading import head

    if head(path, "pile file") != b"PK\x03\x04":
        return {}
    return dict(load_pile(path)[1])


def upload_metadata(name: str, content: bytes) -> tuple[dict, tuple[np.ndarray, tuple[str, ...]] | None]:
    """The metadata and the species (`pile_file_species`) of an uploaded pile file."""
    with uploaded(name, content, "pile.npz") as path:
        return pile_file_metadata(path), pile_file_species(path)
