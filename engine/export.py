"""Export a packing to the formats of visualisation and DEM tools, chosen by the file suffix.

| suffix | format | read by |
| --- | --- | --- |
| ``.vtu`` | VTK XML unstructured grid (meshio): vertex cells, point data radius, particle | ParaView |
| ``.vtk`` | legacy VTK (meshio), same content | ParaView, VisIt |
| ``.vtp`` | VTK XML poly data, one vertex per sphere (own writer; meshio has none) | ParaView |
| ``.xyz`` | extended XYZ (species X, pos, radius, particle; Lattice and pbc) | OVITO, ASE |
| ``.data`` | LAMMPS data file, ``atom_style hybrid sphere molecular`` | LAMMPS, OVITO |
| ``.csv`` | ``x,y,z,radius,particle`` | anything |
| ``.npz`` | the project's own pile file (`sdbd.packing_files.save_pile`) | sdbd |

The original's positions format has no suffix of its own: ask for it with ``format="positions"``.
Every file is written atomically. Floats are written with the shortest text that reads back to the
same float64, so every export round-trips exactly.
"""

from __future__ import annotations

import base64
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .errors import ConfigError
from .packing import Packing
from .packing_files import save_pile, write_positions

SPECIES = "X"
"""Species label of every sphere in the XYZ file (ASE's dummy element)."""
LAMMPS_DENSITY = 1.0
"""Mass density written to the LAMMPS data file (the model has no masses)."""


def _top(packing: Packing) -> float:
    """Height of the cell for formats that need one: the highest sphere top (at least 1)."""
    if packing.n_spheres == 0:
        return 1.0
    return max(1.0, float((packing.centres[:, 2] + packing.radii).max()))


def _rows(columns: list[np.ndarray], separator: str, prefix: str = "") -> str:
    """Text lines of the given columns, floats in their shortest exact form (``repr``)."""
    lists = [column.tolist() for column in columns]
    return "".join(prefix + separator.join(map(repr, row)) + "\n" for row in zip(*lists))


def _meshio(packing: Packing, path: Path, file_format: str) -> None:
    import meshio  # here, not at the top: `sdbd deposit` builds the export command's parser too

    mesh = meshio.Mesh(
        points=packing.centres,
        cells=[("vertex", np.arange(packing.n_spheres, dtype=np.int64).reshape(-1, 1))],
        point_data={"radius": packing.radii, "particle": packing.particle},
    )
    # meshio's writers want a file name: write a scratch file, then copy it in atomically.
    with tempfile.TemporaryDirectory() as scratch_dir:
        scratch = Path(scratch_dir) / f"mesh{path.suffix}"
        mesh.write(scratch, file_format=file_format)
        with open(scratch, "rb") as source, atomic_write(path, "wb") as handle:
            shutil.copyfileobj(source, handle)


def _vtp_array(name: str, values: np.ndarray, vtk_type: str, components: int = 1) -> str:
    """A binary (base64) VTK XML DataArray: UInt64 byte count, then the little-endian values."""
    raw = np.ascontiguousarray(values).astype(values.dtype.newbyteorder("<")).tobytes()
    payload = base64.b64encode(np.uint64(len(raw)).astype("<u8").tobytes() + raw).decode("ascii")
    return (
        f'<DataArray type="{vtk_type}" Name="{name}" NumberOfComponents="{components}" '
        f'format="binary">{payload}</DataArray>\n'
    )


def _vtp(packing: Packing, path: Path) -> None:
    n = packing.n_spheres
    index = np.arange(n, dtype=np.int64)
    text = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        "<PolyData>\n"
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" '
        'NumberOfStrips="0" NumberOfPolys="0">\n'
        '<PointData Scalars="radius">\n'
        + _vtp_array("radius", packing.radii, "Float64")
        + _vtp_array("particle", packing.particle, "Int64")
        + "</PointData>\n<Points>\n"
        + _vtp_array("Points", packing.centres, "Float64", 3)
        + "</Points>\n<Verts>\n"
        + _vtp_array("connectivity", index, "Int64")
        + _vtp_array("offsets", index + 1, "Int64")
        + "</Verts>\n</Piece>\n</PolyData>\n</VTKFile>\n"
    )
    with atomic_write(path, "w", encoding="ascii") as handle:
        handle.write(text)


def _xyz(packing: Packing, path: Path) -> None:
    lx, ly = packing.box
    header = (
        f'{packing.n_spheres}\nLattice="{lx!r} 0 0 0 {ly!r} 0 0 0 {_top(packing)!r}" '
        "Properties=species:S:1:pos:R:3:radius:R:1:particle:I:1 "
        'pbc="T T F"\n'
    )
    with atomic_write(path, "w", encoding="ascii") as handle:
        handle.write(header)
        handle.write(
            _rows([*packing.centres.T, packing.radii, packing.particle], " ", SPECIES + " ")
        )


def _lammps(packing: Packing, path: Path) -> None:
    """LAMMPS data file; ``atom_style sphere`` has no molecule id, so use the hybrid style."""
    lx, ly = packing.box
    n = packing.n_spheres
    z_low = min(0.0, float(packing.centres[:, 2].min(initial=0.0)))
    header = (
        "LAMMPS data file from sdbd; read with 'atom_style hybrid sphere molecular'. "
        "Atoms: atom-ID atom-type x y z diameter density molecule-ID "
        "(molecule-ID = particle + 1; 0 = fixed boundary sphere)\n\n"
        f"{n} atoms\n1 atom types\n\n"
        f"0 {lx!r} xlo xhi\n0 {ly!r} ylo yhi\n{z_low!r} {_top(packing)!r} zlo zhi\n\n"
        "Masses\n\n1 1.0  # per-type mass of the molecular sub-style; unused: "
        "the sphere sub-style's per-atom mass (density x volume) takes precedence\n\n"
        "Atoms # hybrid sphere molecular\n\n"
    )
    columns = [
        np.arange(1, n + 1),
        np.ones(n, dtype=np.int64),
        *packing.centres.T,
        2.0 * packing.radii,
        np.full(n, LAMMPS_DENSITY),
        packing.particle + 1,
    ]
    with atomic_write(path, "w", encoding="ascii") as handle:
        handle.write(header)
        handle.write(_rows(columns, " "))


def _csv(packing: Packing, path: Path) -> None:
    with atomic_write(path, "w", encoding="ascii", newline="\n") as handle:
        handle.write("x,y,z,radius,particle\n")
        handle.write(_rows([*packing.centres.T, packing.radii, packing.particle], ","))


_WRITERS = {
    ".vtu": lambda packing, path: _meshio(packing, path, "vtu"),
    ".vtk": lambda packing, path: _meshio(packing, path, "vtk"),
    ".vtp": _vtp,
    ".xyz": _xyz,
    ".data": _lammps,
    ".csv": _csv,
    ".npz": lambda packing, path: save_pile(path, packing, {"exported_by": "sdbd export"}),
}
SUFFIXES = tuple(_WRITERS)
"""File suffixes `export` knows."""


def export(packing: Packing, path: str | os.PathLike, format: str | None = None) -> None:
    """Write ``packing`` to ``path`` in the format of its suffix, or in ``format="positions"``
    (the original's ``x y z R`` file)."""
    path = Path(path)
    if format == "positions":
        write_positions(path, packing)
        return
    if format is not None:
        raise ConfigError("format", format, "'positions', or none to choose by the file suffix")
    writer = _WRITERS.get(path.suffix.lower())
    if writer is None:
        raise ConfigError(
            "out", str(path), f"a file name ending in {', '.join(SUFFIXES)} (or format positions)"
        )
    writer(packing, path)
