"""The 3D scene: a growing pile of spheres streamed in fixed-size chunks, colour maps, the cell.

Knows arrays, not the engine. A pile is drawn as batched instances of one unit icosphere
(``add_batched_meshes_simple``), per-instance position, radius (``batched_scales``) and colour.
Spheres go into chunks of ``chunk_size`` (separate scene nodes ``/pile/chunk_0000``, ...): a new
sphere only changes the chunk that is filling, so an update resends that chunk and nothing else;
all per-instance arrays of one chunk change inside one ``server.atomic()`` block.

Colour modes (`COLOUR_MODES`): by particle (a categorical palette), by height (a colour map over
``[0, height_scale]``), by number of contacts (per particle, given by the caller), by deposition
order (particle index over the run's particle count), by species (a mixture's species index of
each particle, given by the caller, with the species' names for the legend).

`ParticlePreview` shows an uploaded particle (its spheres, and the mesh it came from) beside the
cell before it is deposited.
"""

from __future__ import annotations

import html
import math
import threading
from dataclasses import dataclass, field

import numpy as np

COLOUR_MODES = ("particle", "height", "contacts", "order", "species")
COLOUR_LABELS = {
    "particle": "by particle",
    "height": "by height",
    "contacts": "by number of contacts",
    "order": "by deposition order",
    "species": "by species",
}
DEFAULT_CHUNK = 4096
#: Spheres drawn as meshes (80 triangles each) at most: beyond, the oldest chunks (the bottom of
#: the pile, buried under what came later) are drawn as point clouds, one round point per sphere
#: (15 bytes per sphere sent instead of 35, one draw call, no triangles).
SPHERE_BUDGET = 400_000
#: Scene units per engine unit: the scene is drawn in sphere diameters (60 engine units), which
#: suits viser's camera defaults (the render camera of ``get_render`` clips beyond 1000 units).
UNIT = 1.0 / 60.0
#: Colour of spheres whose value is not known yet (contacts before the first analysis).
UNKNOWN = np.array([170, 170, 170], dtype=np.uint8)
#: Colour the dimmed pile is blended towards during a replay.
DIM_TOWARDS = np.array([232, 232, 230], dtype=np.float64)


# --------------------------------------------------------------------------- geometry


def unit_sphere(subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 and faces (F, 3) uint32 of a unit icosphere."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


def cell_segments(box: tuple[float, float], height: float) -> np.ndarray:
    """(12, 2, 3) edges of the periodic cell ``[0, Lx] x [0, Ly] x [0, height]``."""
    lx, ly = box
    corners = np.array([[0, 0], [lx, 0], [lx, ly], [0, ly]], dtype=np.float64)
    segments = []
    for z in (0.0, height):
        for k in range(4):
            a, b = corners[k], corners[(k + 1) % 4]
            segments.append([[a[0], a[1], z], [b[0], b[1], z]])
    for a in corners:
        segments.append([[a[0], a[1], 0.0], [a[0], a[1], height]])
    return np.array(segments, dtype=np.float32)


def first_hit(centres: np.ndarray, radii: np.ndarray, origin, direction) -> int | None:
    """Index of the first sphere (centres (N, 3), radii (N,)) the ray ``origin + s direction``,
    s > 0, meets; None when it meets none."""
    if not len(radii):
        return None
    origin = np.asarray(origin, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    relative = centres - origin
    along = relative @ direction
    miss2 = np.einsum("ij,ij->i", relative, relative) - along * along
    inside = radii * radii - miss2
    entry = along - np.sqrt(np.maximum(inside, 0.0))
    hit = (inside >= 0) & (along + np.sqrt(np.maximum(inside, 0.0)) > 0)
    if not hit.any():
        return None
    entry = np.where(hit, np.maximum(entry, 0.0), np.inf)
    return int(np.argmin(entry))


def look_at_wxyz(position: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion (w, x, y, z) of a viser camera at ``position`` looking at ``target``.

    viser cameras follow the OpenCV convention: +z forward, +y down, +x right.
    """
    forward = np.asarray(target, dtype=np.float64) - np.asarray(position, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    up = np.asarray(up, dtype=np.float64)
    down = -(up - np.dot(up, forward) * forward)
    if np.linalg.norm(down) < 1e-9:  # looking straight along up: pick any down
        down = np.array([0.0, -1.0, 0.0]) - np.dot([0.0, -1.0, 0.0], forward) * forward
    down /= np.linalg.norm(down)
    right = np.cross(down, forward)
    matrix = np.stack([right, down, forward], axis=1)
    return _quaternion_from_matrix(matrix)


def _quaternion_from_matrix(m: np.ndarray) -> np.ndarray:
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class CameraView:
    """A camera pose: position, target, orientation (w, x, y, z) and vertical field of view."""

    position: np.ndarray
    look_at: np.ndarray
    wxyz: np.ndarray
    fov: float


def frame_points(points: np.ndarray, *, azimuth: float = 35.0, elevation: float = 30.0,
                 distance: float, fov: float = math.radians(32.0), aspect: float = 16 / 10,
                 offset: float = 0.0, unit: float = UNIT) -> CameraView:
    """A camera ``distance`` (engine units) from the centre of ``points`` (N, 3), which appears
    centred in the part of the view left of ``offset`` (the fraction of the width a GUI panel
    covers at the right)."""
    target = 0.5 * (np.min(points, axis=0) + np.max(points, axis=0))
    az, el = math.radians(azimuth), math.radians(elevation)
    back = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    right = np.array([math.cos(az), math.sin(az), 0.0])
    position = target + distance * back
    shift = distance * offset * math.tan(fov / 2) * aspect * right
    position, target = (position + shift) * unit, (target + shift) * unit
    return CameraView(position, target, look_at_wxyz(position, target), fov)


def frame_pile(
    box: tuple[float, float],
    top: float,
    *,
    aspect: float = 4.0 / 3.0,
    fov: float = math.radians(32.0),
    azimuth: float = 35.0,
    elevation: float = 22.0,
    zoom: float = 1.0,
    margin: float = 0.06,
    offset: float = 0.0,
    unit: float = UNIT,
) -> CameraView:
    """A camera that frames the whole cell ``[0, Lx] x [0, Ly] x [0, top]``.

    The camera looks from ``azimuth`` (degrees; 0 looks from the cell's -y side towards +y,
    positive turns towards +x) and ``elevation`` (degrees above the horizon), at the distance where
    the cell's eight corners just fit the view with ``margin`` (a fraction of the half-size) to
    spare, and shifts the target so the cell is centred on screen, or in the part of it left of
    ``offset`` (the fraction of the width a GUI panel covers at the right); ``zoom > 1`` moves
    closer.
    Input in engine units, the view in scene units (``unit``).
    """
    lx, ly = box
    top = max(float(top), 0.05 * min(lx, ly))
    corners = np.array([[x, y, z] for x in (0.0, lx) for y in (0.0, ly) for z in (0.0, top)])
    az, el = math.radians(azimuth), math.radians(elevation)
    back = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    forward = -back
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    up = np.cross(right, forward)
    tan_v = math.tan(fov / 2) * (1.0 - margin)
    tan_h = math.tan(fov / 2) * aspect * (1.0 - margin) * (1.0 - offset)
    target = corners.mean(axis=0)
    distance = 1.0
    for _ in range(24):  # fit the distance, then centre the projected cell; repeat
        relative = corners - target
        along = relative @ forward
        sideways, upward = relative @ right, relative @ up
        # corner k fits when |sideways| <= tan_h (distance + along) and likewise upward
        distance = float(np.max(np.maximum(np.abs(sideways) / tan_h, np.abs(upward) / tan_v) - along))
        depth = distance + along
        u, v = sideways / depth, upward / depth
        shift_u = 0.5 * (u.max() + u.min())
        shift_v = 0.5 * (v.max() + v.min())
        target = target + distance * (shift_u * right + shift_v * up)
    distance /= max(zoom, 1e-6)
    target = target + distance * offset * tan_h / (1.0 - offset) * right  # pile left of centre
    position = (target - distance * forward) * unit
    target = target * unit
    return CameraView(position, target, look_at_wxyz(position, target), fov)


# --------------------------------------------------------------------------- colours


def _lut(name: str) -> np.ndarray:
    try:
        from matplotlib import colormaps

        return (colormaps[name](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)
    except Exception:  # pragma: no cover - matplotlib is a dependency; keep a plain fallback
        t = np.linspace(0, 1, 256)[:, None]
        return (255 * np.hstack([t, 0.4 + 0.0 * t, 1 - t])).astype(np.uint8)


_LUTS: dict[str, np.ndarray] = {}


def colour_map(values: np.ndarray, lo: float, hi: float, name: str = "viridis") -> np.ndarray:
    """(N, 3) uint8 colours of ``values`` through a matplotlib colour map over ``[lo, hi]``."""
    if name not in _LUTS:
        _LUTS[name] = _lut(name)
    span = hi - lo if hi > lo else 1.0
    index = np.clip((np.asarray(values, dtype=np.float64) - lo) / span, 0.0, 1.0)
    return _LUTS[name][np.round(index * 255).astype(np.int64)]


#: Exponent applied to palette colours (> 1 deepens) to make up for the bright default lights.
DEEPEN = 1.8


def _palette() -> np.ndarray:
    """A categorical palette: Tableau 20 without its greys (muted, distinct, print-friendly)."""
    hexes = ["4e79a7", "a0cbe8", "f28e2b", "ffbe7d", "59a14f", "8cd17d", "b6992d", "f1ce63", "499894", "86bcb6", "e15759", "ff9d9a", "b07aa1", "d4a6c8", "9d7660", "d7b5a6", "d37295", "fabfd2"]
    rgb = np.array([[int(h[i : i + 2], 16) for i in (0, 2, 4)] for h in hexes], dtype=np.float64)
    # the viewer's default lights brighten diffuse colours; deepen them so they keep their hue
    return np.round(255.0 * (rgb / 255.0) ** DEEPEN).astype(np.uint8)


PALETTE = _palette()


def particle_colours(particle: np.ndarray) -> np.ndarray:
    """Categorical colour of each sphere's particle; neighbours in deposition order differ."""
    particle = np.asarray(particle, dtype=np.int64)
    # a stride coprime with the palette's size: 18 consecutive particles get 18 different colours
    # far apart in the palette, and the pattern shifts from one round to the next
    size = len(PALETTE)
    index = (7 * particle + 5 * (particle // size)) % size
    colours = PALETTE[index]
    colours[particle < 0] = (150, 150, 150)
    return colours


@dataclass
class Colouring:
    """What a colour mode needs besides the spheres: scales and per-particle values."""

    mode: str = "particle"
    height_scale: float = 1.0  # top of the height colour map
    particle_count: int = 1  # particles of the run (the order colour map's range)
    contacts: np.ndarray | None = None  # (P,) contact counts of the particles analysed so far
    contacts_scale: float = 8.0
    species: np.ndarray | None = None  # (P,) species index of each particle (a mixture's pile)
    species_names: tuple[str, ...] = ()  # name of each species index (the legend)

    def colours(self, centres: np.ndarray, radii: np.ndarray, particle: np.ndarray) -> np.ndarray:
        """(N, 3) uint8 colours of the spheres."""
        if self.mode == "particle":
            return particle_colours(particle)
        if self.mode == "height":
            return colour_map(centres[:, 2], 0.0, self.height_scale, "viridis")
        if self.mode == "order":
            return colour_map(particle, 0.0, max(self.particle_count - 1, 1), "plasma")
        if self.mode == "contacts":
            out = np.empty((len(particle), 3), dtype=np.uint8)
            out[:] = UNKNOWN
            if self.contacts is not None:
                known = (particle >= 0) & (particle < len(self.contacts))
                values = self.contacts[particle[known]]
                out[known] = colour_map(values, 0.0, self.contacts_scale, "turbo")
            return out
        if self.mode == "species":
            return species_colours(particle, self.species)
        raise ValueError(f"colour mode {self.mode!r} is not one of {', '.join(COLOUR_MODES)}")


def species_colours(particle: np.ndarray, species: np.ndarray | None) -> np.ndarray:
    """Colour of each sphere by its particle's species (every other palette entry, so species
    differ strongly); grey where the species is not known (no mixture, boundary spheres)."""
    particle = np.asarray(particle, dtype=np.int64)
    out = np.empty((len(particle), 3), dtype=np.uint8)
    out[:] = UNKNOWN
    if species is not None:
        species = np.asarray(species, dtype=np.int64)
        known = (particle >= 0) & (particle < len(species))
        known[known] = species[particle[known]] >= 0  # -1: not settled yet
        out[known] = species_colour(species[particle[known]])
    return out


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(int(c) for c in rgb)


def _bar(name: str, lo: float, hi: float, what: str, integer: bool = False) -> str:
    from .figures import plain

    stops = ", ".join(_hex(c) for c in colour_map(np.linspace(lo, hi, 9), lo, hi, name))
    ticks = np.linspace(lo, hi, 5)
    labels = "".join(
        f'<span>{int(round(t)):,}</span>' if integer else f"<span>{plain(t, 3)}</span>" for t in ticks)
    return (
        '<div style="font-size:0.78em;line-height:1.3;margin:2px 0 6px 0">'
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between">{labels}</div>'
        f"<div>{what}</div></div>"
    )


def legend_html(colouring: Colouring, radius: float | None = None) -> str:
    """A colour bar (or the palette) of ``colouring`` with its numbers and units, as HTML for
    the GUI; ``radius`` (a sphere's, in the input's length unit) says what a length unit is."""
    unit = f"length unit of the input; a sphere's radius is {radius:g}" if radius else "length unit of the input"
    if colouring.mode == "particle":
        swatches = "".join(
            f'<span style="display:inline-block;width:10px;height:12px;background:{_hex(c)}"></span>'
            for c in PALETTE)
        return ('<div style="font-size:0.78em;line-height:1.3;margin:2px 0 6px 0">'
                f"<div>{swatches}</div><div>one colour per particle ({len(PALETTE)} colours; "
                "particles deposited one after the other differ)</div></div>")
    if colouring.mode == "height":
        return _bar("viridis", 0.0, colouring.height_scale, f"height z of the sphere's centre ({unit})")
    if colouring.mode == "order":
        return _bar("plasma", 0.0, max(colouring.particle_count - 1, 1),
                    "deposition order: particle index (0 first)", integer=True)
    if colouring.mode == "contacts":
        known = "" if colouring.contacts is not None else "; grey until the first analysis"
        return _bar("turbo", 0.0, colouring.contacts_scale,
                    f"sphere contacts of each particle with other particles (floor not counted){known}", integer=True)
    if colouring.mode == "species":
        return _species_legend(colouring)
    raise ValueError(f"colour mode {colouring.mode!r} is not one of {', '.join(COLOUR_MODES)}")


def species_colour(index) -> np.ndarray:
    """The colour of species ``index`` (an int or an array of them): every other palette entry,
    so that species differ strongly."""
    return PALETTE[(2 * index) % len(PALETTE)]


def _species_legend(colouring: Colouring) -> str:
    names = colouring.species_names
    if colouring.species is None or not names:
        return ('<div style="font-size:0.78em;line-height:1.3;margin:2px 0 6px 0">'
                "grey: this pile has no species (species are known for a mixture or a size "
                "distribution deposited here, or a pile file written by sdbd deposit --pile with one)</div>")
    rows = "".join(
        f'<div><span style="display:inline-block;width:10px;height:12px;margin-right:4px;'
        f'background:{_hex(species_colour(k))}"></span>{html.escape(name)}</div>'
        for k, name in enumerate(names))
    return f'<div style="font-size:0.78em;line-height:1.3;margin:2px 0 6px 0">{rows}<div>species of each particle</div></div>'


# --------------------------------------------------------------------------- particle preview


class ParticlePreview:
    """An uploaded particle shown beside the cell before it is deposited, magnified to a tenth of
    the cell's width: its spheres, inside the mesh it was converted from (translucent) when there
    is one, and a label. The App removes it when a pile starts."""

    def __init__(self, server, unit: float = UNIT) -> None:
        self.server = server
        self.unit = unit
        self.handles: list = []

    def show(self, centres, radii, box: tuple[float, float], vertices=None, faces=None) -> float:
        """Replace the preview; returns the magnification."""
        self.clear()
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        reach = float(np.max(np.linalg.norm(centres, axis=1) + radii))
        scale = 0.1 * min(box) / reach
        place = np.array([-1.5 * reach * scale, 0.5 * box[1], reach * scale])  # left of the cell
        with self.server.atomic():
            for k, (centre, radius) in enumerate(zip(centres, radii)):
                self.handles.append(self.server.scene.add_icosphere(
                    f"/preview/sphere_{k}", radius=float(radius * scale * self.unit),
                    color=tuple(int(c) for c in PALETTE[(2 * k) % len(PALETTE)]), subdivisions=2,
                    position=tuple((place + scale * centre) * self.unit)))
            if vertices is not None:
                points = (place + scale * np.asarray(vertices, dtype=np.float64)) * self.unit
                self.handles.append(self.server.scene.add_mesh_simple(
                    "/preview/mesh", points.astype(np.float32), np.asarray(faces, dtype=np.uint32),
                    color=(235, 235, 240), wireframe=True))  # the spheres stay visible inside
            self.handles.append(self.server.scene.add_label(
                "/preview/label", f"uploaded particle, x{scale:.3g}",
                position=tuple((place + np.array([0.0, 0.0, 1.3 * reach * scale])) * self.unit)))
        return scale

    def clear(self) -> None:
        for handle in self.handles:
            handle.remove()
        self.handles = []


# --------------------------------------------------------------------------- streaming


@dataclass
class _Chunk:
    start: int
    handle: object | None = None
    sent: int = 0  # spheres the client has for this chunk
    colours_dirty: bool = False
    visible: bool = True
    points: bool = False  # drawn as a point cloud (level of detail), not as meshes


@dataclass
class StreamStats:
    """What the streamer sent: for tests and the status line."""

    flushes: int = 0
    chunk_sends: int = 0  # chunk (re)sends with positions
    colour_sends: int = 0  # colour-only resends
    spheres_sent: int = 0
    sent_chunks: list[int] = field(default_factory=list)  # chunk indices of the last flush


#: Points are not lit: darken them to about the mean shade of a lit sphere of the same colour.
POINT_SHADE = 0.8


def _point_shade(colours: np.ndarray) -> np.ndarray:
    return np.round(colours * POINT_SHADE).astype(np.uint8)


class SphereStreamer:
    """A growing set of spheres shown as fixed-size chunks of batched icospheres.

    ``append`` and the colour/visibility setters only change arrays and mark chunks dirty (any
    thread); ``flush`` sends the dirty chunks (one thread at a time). Thread-safe.

    Parameters
    ----------
    server : viser.ViserServer
    name : scene-tree prefix of the chunks.
    chunk_size : spheres per chunk (the most one update resends).
    sphere_budget : spheres drawn as meshes at most (None: all); older chunks become points.
    unit : scene units per engine unit.
    """

    def __init__(
        self,
        server,
        name: str = "/pile",
        chunk_size: int = DEFAULT_CHUNK,
        *,
        material: str = "standard",
        lod: str = "auto",
        subdivisions: int = 1,
        sphere_budget: int | None = SPHERE_BUDGET,
        unit: float = UNIT,
    ) -> None:
        if chunk_size < 1:
            raise ValueError("chunk_size must be >= 1")
        self.server = server
        self.name = name
        self.chunk_size = int(chunk_size)
        self.material = material
        self.lod = lod
        self.sphere_budget = sphere_budget
        self.unit = float(unit)
        self.vertices, self.faces = unit_sphere(subdivisions)
        self.colouring = Colouring()
        self.stats = StreamStats()
        self._lock = threading.RLock()
        self._flush_lock = threading.Lock()
        self._reset_arrays()
        self._chunks: list[_Chunk] = []
        self._limit: int | None = None  # show only the first spheres (replay of an old particle)
        self._dim = 0.0
        self._opacity: float | None = None
        #: called with viser's click event when a sphere of the pile is clicked
        self.on_click = None

    def _reset_arrays(self) -> None:
        self._centres = np.zeros((0, 3), dtype=np.float64)
        self._radii = np.zeros(0, dtype=np.float64)
        self._particle = np.zeros(0, dtype=np.int64)
        self._colours = np.zeros((0, 3), dtype=np.uint8)
        self._count = 0

    # ---- data -------------------------------------------------------------------------------

    @property
    def count(self) -> int:
        return self._count

    @property
    def n_chunks(self) -> int:
        return len(self._chunks)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (centres, radii, particle, colours) of all spheres."""
        with self._lock:
            n = self._count
            return (self._centres[:n].copy(), self._radii[:n].copy(),
                    self._particle[:n].copy(), self._colours[:n].copy())

    def append(self, centres: np.ndarray, radii: np.ndarray, particle: np.ndarray) -> None:
        """Add spheres (centres (N, 3), radii (N,), particle index (N,)); sent at the next flush."""
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        particle = np.asarray(particle, dtype=np.int64).reshape(-1)
        if not len(centres) == len(radii) == len(particle):
            raise ValueError("centres, radii and particle must have the same length")
        with self._lock:
            start, stop = self._count, self._count + len(radii)
            self._reserve(stop)
            self._centres[start:stop] = centres
            self._radii[start:stop] = radii
            self._particle[start:stop] = particle
            self._colours[start:stop] = self._shade(self.colouring.colours(centres, radii, particle))
            self._count = stop
            while len(self._chunks) * self.chunk_size < stop:
                self._chunks.append(_Chunk(start=len(self._chunks) * self.chunk_size))

    def _reserve(self, size: int) -> None:
        if size <= len(self._radii):
            return
        capacity = max(size, 2 * len(self._radii), 1024)
        for name in ("_centres", "_radii", "_particle", "_colours"):
            old = getattr(self, name)
            new = np.zeros((capacity,) + old.shape[1:], dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def _shade(self, colours: np.ndarray) -> np.ndarray:
        if self._dim <= 0:
            return colours
        return np.round(colours * (1 - self._dim) + DIM_TOWARDS * self._dim).astype(np.uint8)

    # ---- colours and visibility ---------------------------------------------------------------

    def set_colouring(self, **changes) -> None:
        """Change the colour mode or its parameters (see `Colouring`) and recolour every sphere;
        only chunks whose colours change are resent."""
        with self._lock:
            for key, value in changes.items():
                if not hasattr(self.colouring, key):
                    raise AttributeError(f"Colouring has no {key!r}")
                setattr(self.colouring, key, value)
            self.recolour()

    def recolour(self) -> None:
        with self._lock:
            n = self._count
            if n == 0:
                return
            new = self._shade(self.colouring.colours(self._centres[:n], self._radii[:n], self._particle[:n]))
            for chunk in self._chunks:
                a, b = chunk.start, min(chunk.start + self.chunk_size, n)
                if not np.array_equal(new[a:b], self._colours[a:b]):
                    chunk.colours_dirty = True
            self._colours[:n] = new

    def set_colours(self, colours: np.ndarray) -> None:
        """Set explicit (N, 3) uint8 colours of all N spheres (until the next `recolour`)."""
        with self._lock:
            colours = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
            if len(colours) != self._count:
                raise ValueError(f"{len(colours)} colours for {self._count} spheres")
            for chunk in self._chunks:
                a, b = chunk.start, min(chunk.start + self.chunk_size, self._count)
                if not np.array_equal(colours[a:b], self._colours[a:b]):
                    chunk.colours_dirty = True
            self._colours[: self._count] = colours

    def set_dimmed(self, amount: float) -> None:
        """Blend all colours towards a light grey by ``amount`` in [0, 1] (0: normal)."""
        with self._lock:
            self._dim = float(min(max(amount, 0.0), 1.0))
            self.recolour()

    def set_opacity(self, opacity: float | None) -> None:
        """Draw every chunk with ``opacity`` (None: opaque), e.g. a ghosted pile during a
        replay. Sent at once (one small message per chunk)."""
        with self._flush_lock, self._lock:
            self._opacity = opacity
            for chunk in self._chunks:
                if chunk.handle is not None and not chunk.points:  # points stay opaque
                    chunk.handle.opacity = opacity

    def pick(self, origin, direction) -> int | None:
        """Index of the first shown sphere the ray ``origin + s direction`` (s > 0, scene units)
        meets, or None."""
        with self._lock:
            n = self._count if self._limit is None else min(self._count, self._limit)
            return first_hit(self._centres[:n] * self.unit, self._radii[:n] * self.unit, origin, direction)

    def show_prefix(self, limit: int | None) -> None:
        """Show only the first ``limit`` spheres (None: all), e.g. the pile as an early particle
        found it."""
        with self._lock:
            self._limit = None if limit is None else max(0, int(limit))

    # ---- sending ----------------------------------------------------------------------------

    def flush(self) -> list[int]:
        """Send every chunk whose content changed; returns the indices of the chunks sent."""
        with self._flush_lock:
            with self._lock:
                work = self._collect()
            sent = []
            for index, chunk, arrays, colours_only, visible in work:
                self._send(index, chunk, arrays, colours_only, visible)
                sent.append(index)
            self.stats.flushes += 1
            self.stats.sent_chunks = sent
            return sent

    def _collect(self):
        work = []
        n = self._count if self._limit is None else min(self._count, self._limit)
        meshes = len(self._chunks) if self.sphere_budget is None else max(1, -(-self.sphere_budget // self.chunk_size))
        first_mesh = len(self._chunks) - meshes  # chunks before it are drawn as points
        for index, chunk in enumerate(self._chunks):
            a = chunk.start
            b = max(a, min(a + self.chunk_size, n))
            visible = b > a
            if not visible:
                if chunk.handle is not None and chunk.visible:
                    work.append((index, chunk, None, False, False))
                continue
            points = index < first_mesh
            if points != chunk.points and chunk.handle is not None:  # replaced by the other kind
                chunk.handle.remove()
                chunk.handle = None
            chunk.points = points
            changed = b - a != chunk.sent or chunk.handle is None
            if not changed and not chunk.colours_dirty and chunk.visible:
                continue
            arrays = (
                (self._centres[a:b] * self.unit).astype(np.float32),
                (self._radii[a:b] * self.unit).astype(np.float32),
                self._colours[a:b].copy(),
            )
            work.append((index, chunk, arrays, not changed, True))
            chunk.colours_dirty = False
        return work

    def _send(self, index, chunk, arrays, colours_only, visible) -> None:
        if not visible:
            chunk.handle.visible = False
            chunk.visible = False
            return
        centres, radii, colours = arrays
        count = len(radii)
        if chunk.points:
            if chunk.handle is None or not colours_only:
                chunk.handle = self.server.scene.add_point_cloud(
                    f"{self.name}/chunk_{index:04d}", points=centres, colors=_point_shade(colours),
                    point_size=float(2.0 * radii.mean()), point_shape="circle",
                    point_shading="gradient", precision="float32")
                self.stats.chunk_sends += 1
                self.stats.spheres_sent += count
            else:
                chunk.handle.colors = _point_shade(colours)
                self.stats.colour_sends += 1
            if not chunk.visible:
                chunk.handle.visible = True
        elif chunk.handle is None:
            chunk.handle = self.server.scene.add_batched_meshes_simple(
                f"{self.name}/chunk_{index:04d}",
                self.vertices,
                self.faces,
                batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (count, 1)),
                batched_positions=centres,
                batched_scales=radii,
                batched_colors=colours,
                material=self.material,
                lod=self.lod,
                opacity=self._opacity,
                cast_shadow=False,
                receive_shadow=False,
            )
            chunk.handle.on_click(self._clicked)
            self.stats.chunk_sends += 1
            self.stats.spheres_sent += count
        elif colours_only:
            with self.server.atomic():
                chunk.handle.batched_colors = colours
                if not chunk.visible:
                    chunk.handle.visible = True
            self.stats.colour_sends += 1
        else:
            with self.server.atomic():
                if len(chunk.handle.batched_positions) != count:
                    chunk.handle.batched_wxyzs = np.tile(
                        np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (count, 1)
                    )
                chunk.handle.batched_positions = centres
                chunk.handle.batched_scales = radii
                chunk.handle.batched_colors = colours
                if not chunk.visible:
                    chunk.handle.visible = True
            self.stats.chunk_sends += 1
            self.stats.spheres_sent += count
        chunk.sent = count
        chunk.visible = True

    def _clicked(self, event) -> None:
        if self.on_click is not None:
            self.on_click(event)

    def clear(self) -> None:
        """Remove every chunk from the scene and forget all spheres."""
        with self._flush_lock, self._lock:
            for chunk in self._chunks:
                if chunk.handle is not None:
                    try:
                        chunk.handle.remove()
                    except Exception:  # already gone (server reset)
                        pass
            self._chunks = []
            self._reset_arrays()
            self._limit = None


class CellOutline:
    """The periodic cell's edges and a floor, raised as the pile grows."""

    def __init__(self, server, box: tuple[float, float], height: float, name: str = "/cell",
                 unit: float = UNIT) -> None:
        self.server = server
        self.unit = float(unit)
        self.box = box
        self.name = name
        self.height = max(float(height), 1.0)
        lx, ly = box
        self.floor = server.scene.add_box(
            f"{name}/floor",
            color=(214, 218, 224),
            dimensions=(lx * unit, ly * unit, 2.0 * unit),
            position=(lx / 2 * unit, ly / 2 * unit, -1.0 * unit),
            material="standard",
            cast_shadow=False,
            receive_shadow=False,
        )
        self.edges = server.scene.add_line_segments(
            f"{name}/edges",
            points=cell_segments(box, self.height) * self.unit,
            colors=(90, 96, 110),
            thickness=1.5,
            thickness_units="screen",
        )

    def raise_to(self, height: float) -> None:
        """Keep the outline's top at least ``height`` (grows in 10 % steps, to send little)."""
        if height <= self.height:
            return
        self.height = max(height, 1.1 * self.height)
        self.edges.points = cell_segments(self.box, self.height) * self.unit

    def remove(self) -> None:
        for handle in (self.floor, self.edges):
            try:
                handle.remove()
            except Exception:
                pass
