"""Scene nodes of a descent replay: the moving particle, the pile near its path (ghosted), the
touched spheres highlighted and labelled as the event text names them, the rotation axis, the
centre-of-mass path and a label with the event. Knows arrays and an `app.replay.Replay`, not the
GUI; what to highlight at a timeline position comes as a `Moment` (`app.replay_control.moment`).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from sdbd.neighbours import minimum_image_array

from .framing import UNIT
from .scene import unit_sphere, whole_images


PARTICLE_COLOUR = (24, 64, 200)
OWN_CONTACT_COLOUR = (80, 170, 255)  # the particle's spheres that touch the pile
CONTACT_COLOUR = (255, 150, 20)
HIT_COLOUR = (222, 38, 38)
PATH_COLOUR = (20, 24, 36)
AXIS_COLOUR = (20, 150, 60)
GHOST_COLOUR = (196, 198, 204)
GHOST_OPACITY = 0.3
_HIGHLIGHTS = 4  # three contacts and the sphere the event ends on
#: Copies of the replayed particle drawn at most: itself and the periodic images that reach into
#: the cell (three more at a corner of the cell).
IMAGES = 4


@dataclass(frozen=True)
class Moment:
    """What a replay shows at one position of its timeline (see `app.replay_control.moment`)."""

    label: str  # short text beside the particle
    pile_contacts: tuple[int, ...] = ()  # pile spheres touched
    own_contacts: tuple[int, ...] = ()  # the particle's own spheres that touch
    hit: int | None = None  # pile sphere the event ends on (collision), not yet touched
    axis: tuple[np.ndarray, np.ndarray] | None = None  # rotation axis: point, unit direction


def near_path(pile_centres: np.ndarray, pile_radii: np.ndarray, path: np.ndarray, reach: float,
              box: tuple[float, float] | None, max_points: int = 256) -> np.ndarray:
    """Indices of the pile spheres within ``reach`` of a point of ``path`` (P, 3), minimum
    image in x and y when ``box`` is known. A long path is thinned to ``max_points`` points
    (consecutive ones are far closer than ``reach``)."""
    if not len(pile_radii) or not len(path):
        return np.zeros(0, dtype=np.int64)
    if len(path) > max_points:
        path = path[np.linspace(0, len(path) - 1, max_points).round().astype(np.int64)]
    band = reach + float(pile_radii.max())
    order = np.argsort(pile_centres[:, 2], kind="stable")
    z = pile_centres[order, 2]
    near = np.zeros(len(pile_radii), dtype=bool)
    for point in path:  # only the spheres of the slab |z - z_point| <= band can be near
        lo, hi = np.searchsorted(z, [point[2] - band, point[2] + band])
        if lo == hi:
            continue
        index = order[lo:hi]
        delta = pile_centres[index] - point
        if box is not None:
            delta = minimum_image_array(delta, box)
        near[index[np.einsum("ij,ij->i", delta, delta) <= (reach + pile_radii[index]) ** 2]] = True
    return np.flatnonzero(near)


class ReplayScene:
    """Scene nodes of a descent replay: the moving particle, the pile near its path (ghosted),
    the touched spheres highlighted and labelled as the event text names them, the rotation
    axis, the centre-of-mass path and a label with the event.

    ``replay`` is an `app.replay.Replay` (used through ``radii``, ``offsets``, ``box``,
    ``spheres_at`` and ``cm_segments``); ``pile_centres`` and ``pile_radii`` are the pile's
    spheres, indexed as in the trace's contacts. ``near`` (bool): draw the ghosted pile near the
    path (the app hides its own pile then).
    """

    def __init__(self, server, replay, pile_centres, pile_radii, *, near: bool = True,
                 name: str = "/replay", unit: float = UNIT) -> None:
        self.server = server
        self.unit = float(unit)
        self.replay = replay
        self.name = name
        self.pile_centres = np.asarray(pile_centres, dtype=np.float64)
        self.pile_radii = np.asarray(pile_radii, dtype=np.float64)
        radii = np.asarray(replay.radii, dtype=np.float64)
        self.extent = float(np.max(np.linalg.norm(replay.offsets, axis=1) + radii)) if len(radii) else 1.0
        vertices, faces = unit_sphere(2)
        k = len(radii)
        identity = np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (IMAGES * k, 1))
        positions, scales, _ = self._images(0.0)
        self.particle = server.scene.add_batched_meshes_simple(
            f"{name}/particle", vertices, faces,
            batched_wxyzs=identity,
            batched_positions=positions,
            batched_scales=scales,
            batched_colors=np.tile(np.array(PARTICLE_COLOUR, dtype=np.uint8), (IMAGES * k, 1)),
            lod="off", cast_shadow=False, receive_shadow=False,
        )
        self.highlight = server.scene.add_batched_meshes_simple(
            f"{name}/contacts", vertices, faces,
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (_HIGHLIGHTS, 1)),
            batched_positions=np.zeros((_HIGHLIGHTS, 3), dtype=np.float32),
            batched_scales=np.zeros(_HIGHLIGHTS, dtype=np.float32),
            batched_colors=np.tile(np.array(CONTACT_COLOUR, dtype=np.uint8), (_HIGHLIGHTS, 1)),
            lod="off", cast_shadow=False, receive_shadow=False,
        )
        self.labels = [
            server.scene.add_label(f"{name}/label_{j}", "", position=(0.0, 0.0, 0.0), visible=False,
                                   font_screen_scale=0.8, anchor="bottom-left")
            for j in range(_HIGHLIGHTS)
        ]
        self.event_label = server.scene.add_label(
            f"{name}/event", "", position=(0.0, 0.0, 0.0), font_screen_scale=0.9, anchor="bottom-center")
        self.axis = server.scene.add_line_segments(
            f"{name}/axis", points=np.zeros((1, 2, 3), dtype=np.float32), colors=AXIS_COLOUR,
            thickness=4.0, thickness_units="screen", visible=False)
        segments = replay.cm_segments()
        self.path = None
        if len(segments):
            self.path = server.scene.add_line_segments(
                f"{name}/path", points=(segments * unit).astype(np.float32), colors=PATH_COLOUR,
                thickness=2.5, thickness_units="screen",
            )
        self.near = None
        self.near_indices = np.zeros(0, dtype=np.int64)
        if near and len(self.pile_radii):
            path = np.concatenate(replay.cm_path()) if replay.n_events else replay.spheres_at(0)
            self.near_indices = near_path(self.pile_centres, self.pile_radii, path,
                                          self.extent + 8.0 * float(radii.max()), replay.box)
            if len(self.near_indices):
                m = len(self.near_indices)
                self.near = server.scene.add_batched_meshes_simple(
                    f"{name}/near_pile", *unit_sphere(1),
                    batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (m, 1)),
                    batched_positions=(self.pile_centres[self.near_indices] * unit).astype(np.float32),
                    batched_scales=(self.pile_radii[self.near_indices] * unit).astype(np.float32),
                    batched_colors=np.tile(np.array(GHOST_COLOUR, dtype=np.uint8), (m, 1)),
                    opacity=GHOST_OPACITY, lod="off", cast_shadow=False, receive_shadow=False,
                )

    def _images(self, position: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The particle at ``position`` drawn whole (`sdbd.app.scene.whole_images`): ``IMAGES``
        copies of its K spheres, unused ones of zero size. Returns the copies' positions and
        scales (scene units) and the copy in the cell's sphere centres (engine units)."""
        replay = self.replay
        world = replay.pose_at(position).spheres(replay.offsets)  # one rigid body, not wrapped
        radii = np.asarray(replay.radii, dtype=np.float64)
        k = len(radii)
        positions = np.zeros((IMAGES * k, 3), dtype=np.float32)
        scales = np.zeros(IMAGES * k, dtype=np.float32)
        copies = whole_images(world, radii, replay.box, unwrap=False, most=IMAGES)
        for j, image in enumerate(copies):
            positions[j * k:(j + 1) * k] = image * self.unit
            scales[j * k:(j + 1) * k] = radii * self.unit
        return positions, scales, copies[0]

    def drawn_centre(self, position: float) -> np.ndarray:
        """Where the particle is drawn at ``position``: the centre of its copy in the cell
        (engine units; a camera following it follows this)."""
        return self._images(position)[2].mean(axis=0)

    def show(self, position: float, moment: Moment) -> None:
        """Move the particle to timeline ``position`` (events, fractional within an event) and
        show ``moment``'s highlights, axis and label."""
        spheres, sizes, world = self._images(position)
        k = len(self.replay.radii)
        colours = np.tile(np.array(PARTICLE_COLOUR, dtype=np.uint8), (IMAGES * k, 1))
        for d in moment.own_contacts:
            if 0 <= d < k:
                colours[d::k] = OWN_CONTACT_COLOUR
        positions = np.zeros((_HIGHLIGHTS, 3), dtype=np.float32)
        scales = np.zeros(_HIGHLIGHTS, dtype=np.float32)
        highlight_colours = np.tile(np.array(CONTACT_COLOUR, dtype=np.uint8), (_HIGHLIGHTS, 1))
        slots = [(p, CONTACT_COLOUR, f"sphere {p}") for p in moment.pile_contacts[:3]]
        if moment.hit is not None and moment.hit not in moment.pile_contacts:
            slots.append((moment.hit, HIT_COLOUR, f"→ sphere {moment.hit}"))
        labels = [("", None)] * _HIGHLIGHTS
        for j, (p, colour, text) in enumerate(slots[:_HIGHLIGHTS]):
            if 0 <= p < len(self.pile_radii):
                positions[j] = self.pile_centres[p] * self.unit
                scales[j] = 1.03 * self.pile_radii[p] * self.unit
                highlight_colours[j] = colour
                labels[j] = (text, positions[j] + np.float32(self.pile_radii[p] * self.unit))
        top = world[:, 2].max() + self.extent
        centre = world.mean(axis=0)
        with self.server.atomic():
            self.particle.batched_positions = spheres
            self.particle.batched_scales = sizes
            self.particle.batched_colors = colours
            self.highlight.batched_positions = positions
            self.highlight.batched_scales = scales
            self.highlight.batched_colors = highlight_colours
            for label, (text, at) in zip(self.labels, labels):
                if text:
                    label.text = text
                    label.position = tuple(float(v) for v in at)
                label.visible = bool(text)
            self.event_label.text = moment.label
            self.event_label.position = (float(centre[0] * self.unit), float(centre[1] * self.unit),
                                         float(top * self.unit))
            if moment.axis is not None:
                point, direction = moment.axis
                half = 1.6 * self.extent
                ends = np.array([[point - half * direction, point + half * direction]])
                if self.replay.box is not None:  # beside the drawn particle (moved into the cell)
                    shift = world.mean(axis=0) - self.replay.pose_at(position).spheres(self.replay.offsets).mean(axis=0)
                    ends = ends + shift
                self.axis.points = (ends * self.unit).astype(np.float32)
            self.axis.visible = moment.axis is not None

    def remove(self) -> None:
        for handle in (self.particle, self.highlight, self.path, self.near, self.axis,
                       self.event_label, *self.labels):
            if handle is not None:
                with contextlib.suppress(Exception):
                    handle.remove()
