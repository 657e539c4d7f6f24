"""The 3D scene: a growing pile of spheres streamed in fixed-size chunks, the cell, an uploaded
particle's preview.

Knows arrays, not the engine. A pile is drawn as batched instances of one unit icosphere
(``add_batched_meshes_simple``), per-instance position, radius (``batched_scales``) and colour.
The fixed spheres (walls, a rough floor, boundary spheres) have a streamer of their own,
ghosted (`fixed_streamer`). Spheres go into chunks of ``chunk_size`` (separate scene nodes ``/pile/chunk_0000``, ...): a new
sphere only changes the chunk that is filling, so an update resends that chunk and nothing else;
all per-instance arrays of one chunk change inside one ``server.atomic()`` block. The colours
come from `sdbd.app.colours`, the camera framing from `sdbd.app.framing`.

`ParticlePreview` shows an uploaded particle (its spheres, and the mesh it came from) beside the
cell before it is deposited.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field

import numpy as np

from .colours import FIXED_OPACITY, PALETTE, Colouring, dimmed
from .framing import UNIT

DEFAULT_CHUNK = 4096
#: Spheres drawn as meshes (80 triangles each) at most: beyond, the oldest chunks (the bottom of
#: the pile, buried under what came later) are drawn as point clouds, one round point per sphere
#: (15 bytes per sphere sent instead of 35, one draw call, no triangles).
SPHERE_BUDGET = 400_000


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


def whole_images(centres: np.ndarray, radii: np.ndarray, box: tuple[float, float] | None,
                 unwrap: bool = True, most: int = 4) -> list[np.ndarray]:
    """One rigid particle drawn whole in a periodic cell: its spheres (centres (K, 3), each
    wrapped into the cell or not) as one body whose centre lies in the cell, and its periodic
    images (shifted by a period in x, y or both) that reach into the cell, at most ``most``
    copies in all, each (K, 3). ``unwrap``: first join spheres wrapped one by one (minimum image
    from the first sphere; a particle is narrower than half the cell)."""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    if box is None or not len(radii):
        return [centres]
    lx, ly = box
    body = centres.copy()
    if unwrap:
        delta = body[:, :2] - body[0, :2]
        body[:, 0] -= lx * np.round(delta[:, 0] / lx)
        body[:, 1] -= ly * np.round(delta[:, 1] / ly)
    centre = body.mean(axis=0)
    main = body - np.array([lx * np.floor(centre[0] / lx), ly * np.floor(centre[1] / ly), 0.0])
    copies = [main]
    for dx, dy in ((lx, 0.0), (-lx, 0.0), (0.0, ly), (0.0, -ly), (lx, ly), (lx, -ly), (-lx, ly), (-lx, -ly)):
        image = main + np.array([dx, dy, 0.0])
        reaches = ((image[:, 0] + radii > 0) & (image[:, 0] - radii < lx)
                   & (image[:, 1] + radii > 0) & (image[:, 1] - radii < ly))
        if reaches.any() and len(copies) < most:
            copies.append(image)
    return copies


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


# --------------------------------------------------------------------------- particle preview


#: The preview's radius, a fraction of the cell's side.
PREVIEW_SIZE = 0.15


class ParticlePreview:
    """An uploaded particle shown beside the cell before it is deposited, magnified to a tenth of
    the cell's width: its spheres, inside the mesh it was converted from (wireframe) when there
    is one, in a frame with a label. It stands before the cell's front left corner (x < 0,
    y < 0), where none of the preset cameras has the pile in front of it; `corners` are the
    framed box, which the cameras keep in view; it floats at the pile's top, so that a camera
    looking down sees it beside the pile, not under it. The app removes it when a pile starts."""

    def __init__(self, server, unit: float = UNIT) -> None:
        self.server = server
        self.unit = unit
        self.handles: list = []
        self._corners: np.ndarray | None = None

    def show(self, centres, radii, box: tuple[float, float], top: float = 0.0, vertices=None,
             faces=None) -> float:
        """Replace the preview, its frame's floor at the height ``top`` (the pile's: seen from
        above, nothing hides it then); returns the magnification."""
        self.clear()
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        reach = float(np.max(np.linalg.norm(centres, axis=1) + radii))
        size = PREVIEW_SIZE * min(box)  # the preview's radius in the scene, engine units
        scale = size / reach
        place = np.array([-1.4 * size, -1.4 * size, max(float(top), 0.0) + 1.15 * size])
        low, high = place - 1.15 * size, place + 1.15 * size
        self._corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                                  for z in (low[2], high[2])])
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
                    color=(150, 150, 160), wireframe=True))  # the spheres stay visible inside
            self.handles.append(self.server.scene.add_line_segments(
                "/preview/frame", points=(_box_edges(low, high) * self.unit).astype(np.float32),
                colors=(38, 92, 214), thickness=2.0, thickness_units="screen"))
            self.handles.append(self.server.scene.add_label(
                "/preview/label", f"uploaded particle, x{scale:.3g}",
                position=tuple(np.array([place[0], place[1], high[2]]) * self.unit)))
        return scale

    def corners(self) -> np.ndarray | None:
        """The corners (8, 3) of the preview's frame in engine units, or None without a preview."""
        return self._corners

    def clear(self) -> None:
        for handle in self.handles:
            handle.remove()
        self.handles = []
        self._corners = None


def _box_edges(low, high) -> np.ndarray:
    """(12, 2, 3) edges of the box ``[low, high]``."""
    corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])])
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
             if np.count_nonzero(corners[a] != corners[b]) == 1]
    return np.array([[corners[a], corners[b]] for a, b in edges])


# --------------------------------------------------------------------------- streaming


@dataclass
class _Chunk:
    start: int
    handles: list = field(default_factory=list)  # one mesh node, or one sphere cloud per radius class
    classes: list = field(default_factory=list)  # the chunk's sphere indices of each cloud
    sent: int = 0  # spheres the client has for this chunk
    colours_dirty: bool = False
    visible: bool = True
    impostors: bool = False  # drawn as shaded sphere points (the level of detail), not as meshes


@dataclass
class StreamStats:
    """What the streamer sent: for tests and the status line."""

    flushes: int = 0
    chunk_sends: int = 0  # chunk (re)sends with positions
    colour_sends: int = 0  # colour-only resends
    spheres_sent: int = 0
    sent_chunks: list[int] = field(default_factory=list)  # chunk indices of the last flush


#: Radius classes of a chunk drawn as sphere points: one point size per class, so a sphere's
#: drawn radius is within this fraction of its own.
RADIUS_CLASS_WIDTH = 0.02
#: The marker in the node names of sphere points: static/view.js draws them as lit spheres
#: (each point's normal and depth computed per pixel), the look of the meshes; the name ends
#: in ``_r`` and the spheres' radius in scene units, which the script reads.
SPHERES_MARKER = "_spheres_"


def radius_classes(radii: np.ndarray, width: float = RADIUS_CLASS_WIDTH) -> list[tuple[float, np.ndarray]]:
    """Groups of spheres of about one radius: ``[(radius, indices), ...]``; each sphere's radius
    is within ``width`` (relative) of its group's."""
    radii = np.asarray(radii, dtype=np.float64)
    if not len(radii):
        return []
    distinct = np.unique(radii)
    if len(distinct) <= 8:
        return [(float(r), np.flatnonzero(radii == r)) for r in distinct]
    key = np.floor(np.log(radii / radii.min()) / np.log1p(2 * width)).astype(np.int64)
    out = []
    for k in np.unique(key):
        members = np.flatnonzero(key == k)
        out.append((float(np.sqrt(radii[members].min() * radii[members].max())), members))
    return out


class SphereStreamer:
    """A growing set of spheres shown as fixed-size chunks.

    The newest chunks (the top of the pile: what a view sees most), up to ``sphere_budget``
    spheres, are batched meshes of a unit icosphere; older ones are drawn as points that the
    page's script (``static/spheres.js``) shades as lit spheres of their exact radius (and
    depth), so that every sphere looks the same whatever its level of detail, at a vertex per
    sphere instead of 80 triangles. ``append`` and the colour/visibility setters only change
    arrays and mark chunks dirty (any thread); ``flush`` sends the dirty chunks (one thread at a
    time). Thread-safe.

    Parameters
    ----------
    server : viser.ViserServer
    name : scene-tree prefix of the chunks.
    chunk_size : spheres per chunk (the most one update resends).
    sphere_budget : spheres drawn as meshes at most (None: all); older chunks are sphere points.
    unit : scene units per engine unit.
    script : runs JavaScript in every browser (`sdbd.app.gui.run_javascript` bound to the
        server): the opacity of the sphere points, which viser's point clouds do not have, is
        set through static/view.js. Without it, sphere points are hidden while the pile is
        ghosted.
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
        script=None,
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
        self.script = script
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
        self._hidden = False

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
        return dimmed(colours, self._dim)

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
            self._mark_colours(new)

    def set_colours(self, colours: np.ndarray) -> None:
        """Set explicit (N, 3) uint8 colours of all N spheres (until the next `recolour`)."""
        with self._lock:
            colours = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
            if len(colours) != self._count:
                raise ValueError(f"{len(colours)} colours for {self._count} spheres")
            self._mark_colours(colours)

    def _mark_colours(self, colours: np.ndarray) -> None:
        n = self._count
        for chunk in self._chunks:
            a, b = chunk.start, min(chunk.start + self.chunk_size, n)
            if not np.array_equal(colours[a:b], self._colours[a:b]):
                chunk.colours_dirty = True
        self._colours[:n] = colours

    def set_dimmed(self, amount: float) -> None:
        """Blend all colours towards a light grey by ``amount`` in [0, 1] (0: normal)."""
        with self._lock:
            self._dim = float(min(max(amount, 0.0), 1.0))
            self.recolour()

    def set_opacity(self, opacity: float | None) -> None:
        """Draw the spheres with ``opacity`` (None: opaque), e.g. a ghosted pile: the mesh chunks'
        own opacity, and the sphere points' through `script` (without it, they are hidden
        meanwhile). Sent at once (one small message per chunk)."""
        with self._flush_lock, self._lock:
            self._opacity = opacity
            if self.script is not None:
                self.script("window.__sdbdView && window.__sdbdView.setOpacity("
                            f"{json.dumps(self.name + '/')}, {1.0 if opacity is None else float(opacity)});")
            for chunk in self._chunks:
                for handle in chunk.handles:
                    if chunk.impostors:
                        handle.visible = self._shown(chunk) and chunk.visible
                    else:
                        handle.opacity = opacity

    def set_hidden(self, hidden: bool) -> None:
        """Hide the whole pile (a particle shown alone), or show it again. Sent at once."""
        with self._flush_lock, self._lock:
            self._hidden = bool(hidden)
            for chunk in self._chunks:
                for handle in chunk.handles:
                    handle.visible = chunk.visible and self._shown(chunk)

    def pick(self, origin, direction) -> int | None:
        """Index of the first shown sphere the ray ``origin + s direction`` (s > 0, scene units)
        meets, or None."""
        with self._lock:
            if self._hidden:
                return None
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
        meshes = len(self._chunks) if self.sphere_budget is None else -(-self.sphere_budget // self.chunk_size)
        first_mesh = len(self._chunks) - meshes  # chunks before it are drawn as sphere points
        for index, chunk in enumerate(self._chunks):
            a = chunk.start
            b = max(a, min(a + self.chunk_size, n))
            visible = b > a
            if not visible:
                if chunk.handles and chunk.visible:
                    work.append((index, chunk, None, False, False))
                continue
            impostors = index < first_mesh
            if impostors != chunk.impostors and chunk.handles:  # replaced by the other kind
                self._remove(chunk)
            chunk.impostors = impostors
            changed = b - a != chunk.sent or not chunk.handles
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

    @staticmethod
    def _remove(chunk: _Chunk) -> None:
        for handle in chunk.handles:
            try:
                handle.remove()
            except Exception:  # already gone (server reset)
                pass
        chunk.handles, chunk.classes = [], []

    def _shown(self, chunk: _Chunk) -> bool:
        ghosted_points = chunk.impostors and self._opacity is not None and self.script is None
        return not self._hidden and not ghosted_points

    def _send(self, index, chunk, arrays, colours_only, visible) -> None:
        if not visible:
            for handle in chunk.handles:
                handle.visible = False
            chunk.visible = False
            return
        centres, radii, colours = arrays
        count = len(radii)
        if chunk.impostors:
            self._send_impostors(index, chunk, centres, radii, colours, colours_only)
        elif not chunk.handles:
            handle = self.server.scene.add_batched_meshes_simple(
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
                visible=self._shown(chunk),
            )
            chunk.handles = [handle]
            self.stats.chunk_sends += 1
            self.stats.spheres_sent += count
        elif colours_only:
            (handle,) = chunk.handles
            with self.server.atomic():
                handle.batched_colors = colours
                if not chunk.visible:
                    handle.visible = self._shown(chunk)
            self.stats.colour_sends += 1
        else:
            (handle,) = chunk.handles
            with self.server.atomic():
                if len(handle.batched_positions) != count:
                    handle.batched_wxyzs = np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (count, 1))
                handle.batched_positions = centres
                handle.batched_scales = radii
                handle.batched_colors = colours
                if not chunk.visible:
                    handle.visible = self._shown(chunk)
            self.stats.chunk_sends += 1
            self.stats.spheres_sent += count
        chunk.sent = count
        chunk.visible = True

    def _send_impostors(self, index, chunk, centres, radii, colours, colours_only) -> None:
        """A chunk as sphere points: one point cloud per radius class, its point size the
        class's radius (viser's point size is half the drawn diameter)."""
        if colours_only and chunk.handles:
            with self.server.atomic():
                for handle, members in zip(chunk.handles, chunk.classes):
                    handle.colors = colours[members]
                    if not chunk.visible:
                        handle.visible = self._shown(chunk)
            self.stats.colour_sends += 1
            return
        self._remove(chunk)
        with self.server.atomic():
            for k, (radius, members) in enumerate(radius_classes(radii)):
                chunk.handles.append(self.server.scene.add_point_cloud(
                    f"{self.name}/chunk_{index:04d}{SPHERES_MARKER}{k}_r{radius:.9g}", points=centres[members],
                    colors=colours[members], point_size=radius, point_shape="circle",
                    precision="float32", visible=self._shown(chunk)))
                chunk.classes.append(members)
        self.stats.chunk_sends += 1
        self.stats.spheres_sent += len(radii)

    def clear(self) -> None:
        """Remove every chunk from the scene and forget all spheres."""
        with self._flush_lock, self._lock:
            for chunk in self._chunks:
                self._remove(chunk)
            self._chunks = []
            self._reset_arrays()
            self._limit = None


def fixed_streamer(server, name: str = "/fixed", chunk_size: int = DEFAULT_CHUNK, **kwargs) -> SphereStreamer:
    """The streamer of a pile's fixed spheres (a container's walls, a rough floor, boundary
    spheres): every sphere in their own colour (`sdbd.app.colours.FIXED`) and ghosted (drawn
    with `FIXED_OPACITY`, as meshes only: sphere points have no opacity), so that the pile stays
    visible through the walls."""
    streamer = SphereStreamer(server, name, chunk_size, sphere_budget=None, **kwargs)
    streamer.set_colouring(mode="fixed")
    streamer.set_opacity(FIXED_OPACITY)
    return streamer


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
