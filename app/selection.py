"""Click a sphere to select its particle: its figures in the *Selected particle* panel, its
spheres highlighted in the view (with the pile, alone, or the pile ghosted), and *Replay this
particle*.

viser reports a click in the view with the ray under the pointer; the first sphere that ray
meets (`sdbd.app.scene.first_hit`, over all spheres shown) names the particle, so the pick does
not depend on which chunk or instance the browser reports. What the engine said about each
settled particle comes from the pile's records (`sdbd.app.pile_view.ParticleRecords`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from .figures import plain
from .framing import UNIT
from .scene import unit_sphere, whole_images

log = logging.getLogger("sdbd.app")

SELECTED_COLOUR = (255, 214, 0)
#: The highlight: opaque spheres this much larger than the particle's own, so that every sphere
#: of it that the view shows turns yellow (a translucent shell shows only its front sphere).
HIGHLIGHT_SCALE = 1.04
#: Opacity of the pile ghosted around a selected particle.
GHOST_OPACITY = 0.18
#: How far the pile's colours are blended towards grey while a particle is selected and shown
#: with the pile: the highlight stands out also where the palette has a yellow of its own.
SELECTED_DIM = 0.5


class Selection:
    """The particle selected by a click; ``index`` is None when nothing is selected.

    Parameters
    ----------
    pile : the `sdbd.app.pile_view.PileView` shown (spheres, records, figures).
    scene : where the highlight is drawn (``server.scene``).
    gui : shows the selection (``show_selection``, ``set_particle_to_trace``).
    replay : ``(index, client) -> Replay | None``: replays a particle.
    """

    def __init__(self, pile, scene, gui, replay: Callable) -> None:
        self.pile = pile
        self.scene = scene
        self.gui = gui
        self._replay = replay
        self.index: int | None = None
        self.display = "pile"
        self._marker = None

    def clicked(self, event) -> int | None:
        """A click on the pile: select the particle of the first sphere under the pointer."""
        streamer = self.pile.streamer
        sphere = streamer.pick(event.ray_origin, event.ray_direction)
        if sphere is None:
            return None
        particle = streamer.arrays()[2]
        return self.select(int(particle[sphere]), event.client)

    def select(self, index: int, client=None) -> int:
        """Select particle ``index``: highlight its spheres, show its figures, offer its replay."""
        pile = self.pile
        centres, radii, particle, _ = pile.streamer.arrays()
        mine = particle == index
        self.index = index
        copies = whole_images(centres[mine], radii[mine], pile.box)  # the particle whole, and its images
        self._highlight(np.concatenate(copies), np.tile(radii[mine], len(copies)))
        pile.streamer.set_dimmed(SELECTED_DIM)
        record = pile.records.get(index)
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
            lines.append("- read from a file: no descent record" if pile.opened is not None else "- no record")
        counts = pile.figures.contacts_per_particle
        if counts is not None and index < len(counts):
            lines.append(f"- contacts now (with particles settled later, at {pile.figures.particles:,} particles): {int(counts[index])}")
        if top is not None:
            lines.append(f"- top at height {plain(top)}; {int(mine.sum())} spheres")
        replayable = pile.opened is None
        if replayable:
            lines.append("\n*Replay this particle* re-simulates its descent on the pile it found.")
        self.gui.show_selection("\n".join(lines), replayable)
        self.gui.set_particle_to_trace(index)
        self.gui.show_selection_display(self.display, True)
        return index

    def _highlight(self, centres: np.ndarray, radii: np.ndarray) -> None:
        if self._marker is not None:
            try:
                self._marker.remove()
            except Exception:
                pass
            self._marker = None
        if not len(radii):
            return
        vertices, faces = unit_sphere(2)
        self._marker = self.scene.add_batched_meshes_simple(
            "/selected", vertices, faces,
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (len(radii), 1)),
            batched_positions=(centres * UNIT).astype(np.float32),
            batched_scales=(HIGHLIGHT_SCALE * radii * UNIT).astype(np.float32),
            batched_colors=np.tile(np.array(SELECTED_COLOUR, dtype=np.uint8), (len(radii), 1)),
            lod="off", cast_shadow=False, receive_shadow=False,
        )

    def set_display(self, mode: str) -> None:
        """The pile around the selected particle: ``"pile"`` as it is, ``"alone"`` hidden,
        ``"ghost"`` drawn translucent (its oldest chunks, sphere points, hidden)."""
        if mode not in ("pile", "alone", "ghost"):
            raise ValueError(f"selection display {mode!r}")
        if self.index is None:
            mode = "pile"
        self.display = mode
        streamer = self.pile.streamer
        streamer.set_hidden(mode == "alone")
        streamer.set_opacity(GHOST_OPACITY if mode == "ghost" else None)
        self.gui.show_selection_display(mode, self.index is not None)

    def hide_highlight(self) -> None:
        """Remove the highlight and show the pile again (a replay shows the particle itself)."""
        self._highlight(np.zeros((0, 3)), np.zeros(0))
        self.pile.streamer.set_dimmed(0.0)
        if self.display != "pile":
            self.set_display("pile")

    def clear(self) -> None:
        self.index = None
        self.hide_highlight()
        self.gui.show_selection("Click a sphere in the view to select its particle.", False)
        self.gui.show_selection_display("pile", False)

    def replay(self, client=None):
        if self.index is None:
            return None
        return self._replay(self.index, client)
