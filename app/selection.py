"""Click a sphere to select its particle: its figures in the *Selected particle* panel, its
spheres outlined in the view, and *Replay this particle*.

viser reports a click on a pile chunk with the ray under the pointer; the first sphere that ray
meets (`app.scene.first_hit`, over all spheres shown) names the particle, so the pick does not
depend on which chunk or instance the browser reports. `ParticleRecords` keeps what the engine
said about every settled particle (events, final status, contacts, centre-of-mass height).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .figures import plain
from .scene import UNIT, unit_sphere

if TYPE_CHECKING:  # pragma: no cover
    from .server import App

log = logging.getLogger("sdbd.app")

SELECTED_COLOUR = (255, 214, 0)


@dataclass(frozen=True)
class Record:
    """What the engine reported when a particle settled."""

    events: int
    status: str
    contacts: int
    redrops: int
    height: float  # of the centre of mass


class ParticleRecords:
    """Per-particle records of the deposited pile, by particle index (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._records: dict[int, Record] = {}

    def clear(self) -> None:
        with self._lock:
            self._records.clear()

    def add(self, settled) -> None:
        record = Record(int(settled.events), settled.status_name, int(settled.contacts),
                        int(settled.redrops), float(settled.centre_of_mass[2]))
        with self._lock:
            self._records[int(settled.index)] = record

    def get(self, index: int) -> Record | None:
        with self._lock:
            return self._records.get(index)


class Selection:
    """The particle selected by a click; ``index`` is None when nothing is selected."""

    def __init__(self, app: App) -> None:
        self.app = app
        self.index: int | None = None
        self._marker = None

    def clicked(self, event) -> int | None:
        """A click on the pile: select the particle of the first sphere under the pointer."""
        app = self.app
        sphere = app.streamer.pick(event.ray_origin, event.ray_direction)
        if sphere is None:
            return None
        particle = app.streamer.arrays()[2]
        return self.select(int(particle[sphere]), event.client)

    def select(self, index: int, client=None) -> int:
        """Select particle ``index``: outline its spheres, show its figures, offer its replay."""
        app = self.app
        centres, radii, particle, _ = app.streamer.arrays()
        mine = particle == index
        self.index = index
        self._outline(centres[mine], radii[mine])
        record = app.records.get(index)
        lines = [f"**particle {index:,}**"]
        top = float(np.max(centres[mine, 2] + radii[mine])) if mine.any() else None
        if record is not None:
            lines += [
                f"- events: {record.events:,}" + (f" ({record.redrops} redrops)" if record.redrops else ""),
                f"- final status: {record.status}",
                f"- contacts when it settled: {record.contacts}",
                f"- centre of mass at height {plain(record.height)}",
            ]
        else:
            lines.append("- read from a file: no descent record" if app.opened is not None else "- no record")
        counts = app.figures.contacts_per_particle
        if counts is not None and index < len(counts):
            lines.append(f"- contacts now (with particles settled later, at {app.figures.particles:,} particles): {int(counts[index])}")
        if top is not None:
            lines.append(f"- top at height {plain(top)}; {int(mine.sum())} spheres")
        replayable = app.opened is None
        if replayable:
            lines.append("\n*Replay this particle* re-simulates its descent on the pile it found.")
        app.gui.show_selection("\n".join(lines), replayable)
        app.gui.set_particle_to_trace(index)
        return index

    def _outline(self, centres: np.ndarray, radii: np.ndarray) -> None:
        server = self.app.server
        if self._marker is not None:
            try:
                self._marker.remove()
            except Exception:
                pass
            self._marker = None
        if not len(radii):
            return
        vertices, faces = unit_sphere(1)
        self._marker = server.scene.add_batched_meshes_simple(
            "/selected", vertices, faces,
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (len(radii), 1)),
            batched_positions=(centres * UNIT).astype(np.float32),
            batched_scales=(1.06 * radii * UNIT).astype(np.float32),
            batched_colors=np.tile(np.array(SELECTED_COLOUR, dtype=np.uint8), (len(radii), 1)),
            opacity=0.55, lod="off", cast_shadow=False, receive_shadow=False,
        )

    def hide_outline(self) -> None:
        """Remove the outline (a replay shows the particle itself)."""
        self._outline(np.zeros((0, 3)), np.zeros(0))

    def clear(self) -> None:
        self.index = None
        self._outline(np.zeros((0, 3)), np.zeros(0))
        self.app.gui.show_selection("Click a sphere in the view to select its particle.", False)

    def replay(self, client=None):
        if self.index is None:
            return None
        return self.app.replays.trace_particle(self.index, client)
