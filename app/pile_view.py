"""The pile shown: its spheres in the scene, the cell outline, the colour scale and its legend,
its figures and per-particle records, and what it came from (a deposition's settings, or a file).

`PileView` is the state the controllers share; they get it explicitly and change it with the
app's lock held. Listeners (`PileView.on_new_scene`, `PileView.on_growth`) let the camera and
the selection follow without the pile knowing them.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sdbd import Config

from .colours import legend, legend_html
from .figures import Figures
from .settings import RunSettings


@dataclass(frozen=True)
class OpenedPile:
    """A finished pile read from a file: shown and analysed, never deposited on or replayed.

    ``metadata`` is what a pile file records of its run (``sdbd deposit --pile`` or the page's
    download: shape, n, Δφ, seed, count, ...), empty for a positions file."""

    name: str
    packing: object  # sdbd.Packing
    species: np.ndarray | None = None  # (P,) species index of each particle (a mixture's pile file)
    species_names: tuple[str, ...] = ()
    metadata: dict = field(default_factory=dict)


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


class PileView:
    """The pile shown and what it came from.

    Parameters
    ----------
    streamer : sdbd.app.scene.SphereStreamer
        The pile's spheres in the scene (its particles).
    fixed : sdbd.app.scene.SphereStreamer
        Its fixed spheres (particle index -1: a container's walls, a rough floor, boundary
        spheres), ghosted (`sdbd.app.scene.fixed_streamer`); they are left out of the figures
        and of the pile's top (the walls reach far above the pile).
    outline : callable
        ``(box, height) -> CellOutline``: draws the cell of a new pile.
    show_legend : callable
        Shows the legend's HTML (the GUI).
    settings, config : the first deposition's settings and their `Config`.
    """

    def __init__(self, streamer, fixed, outline: Callable, show_legend: Callable[[str], None], *,
                 settings: RunSettings, config: Config) -> None:
        self.streamer = streamer
        self.fixed = fixed
        self._outline_factory = outline
        self._show_legend = show_legend
        self.settings = settings
        self.config = config
        self.opened: OpenedPile | None = None
        self.figures = Figures()
        self.records = ParticleRecords()
        self.top = 0.0  # highest sphere top of the pile shown
        self.particles_shown = 0  # particles in the scene (highest index + 1)
        self.scene_id = 0  # changes with every new pile shown (keys the analyst's results)
        self.outline = None
        #: called with no argument when a new, empty pile is shown
        self.on_new_scene: list[Callable[[], None]] = []
        #: called with the pile's new top when it grew
        self.on_growth: list[Callable[[float], None]] = []

    @property
    def box(self) -> tuple[float, float]:
        """Periods of the cell shown: the opened pile's, else the deposition's."""
        return self.opened.packing.box if self.opened is not None else self.config.cell.box

    @property
    def sphere_radius(self) -> float | None:
        """The largest radius of the particle shown, in the input's length unit."""
        radii = self.opened.packing.radii if self.opened is not None else self.config.shape.radii
        return float(np.max(radii)) if len(radii) else None

    def new_scene(self, box: tuple[float, float], particle_count: int) -> None:
        """An empty pile in a cell of periods ``box``."""
        self.scene_id += 1
        self.streamer.clear()
        self.fixed.clear()
        self.records.clear()
        self.figures = Figures()
        self.particles_shown = 0
        if self.outline is not None:
            self.outline.remove()
        self.outline = self._outline_factory(box, 0.25 * min(box))
        self.top = 0.0
        self.streamer.set_colouring(height_scale=0.5 * min(box), particle_count=particle_count,
                                    contacts=None)
        for listener in self.on_new_scene:
            listener()
        self.show_legend()

    def add_spheres(self, centres: np.ndarray, radii: np.ndarray, particle: np.ndarray) -> None:
        """Append spheres to the scene (fixed ones, particle index -1, to the ghosted streamer,
        sent at once); raise the outline, the height colour scale and (through `on_growth`) the
        cameras with the pile."""
        fixed = particle < 0
        if fixed.any():
            self.fixed.append(centres[fixed], radii[fixed], particle[fixed])
            self.fixed.flush()
            centres, radii, particle = centres[~fixed], radii[~fixed], particle[~fixed]
            self.show_legend()
        self.streamer.append(centres, radii, particle)
        if not len(radii):
            return
        self.particles_shown = max(self.particles_shown, int(particle.max()) + 1)
        self.top = max(self.top, float(np.max(centres[:, 2] + radii)))
        colouring = self.streamer.colouring
        if colouring.mode == "height" and self.top > colouring.height_scale:
            self.streamer.set_colouring(height_scale=1.5 * self.top)
            self.show_legend()
        if self.outline is not None:
            self.outline.raise_to(self.top)
        for listener in self.on_growth:
            listener(self.top)

    def fit_height_scale(self) -> None:
        """By height: the colour map ends at the pile's top (a finished pile)."""
        colouring = self.streamer.colouring
        if colouring.mode == "height" and colouring.height_scale != max(self.top, 1.0):
            self.streamer.set_colouring(height_scale=max(self.top, 1.0))
            self.show_legend()

    def set_colour_mode(self, mode: str) -> None:
        changes = {"mode": mode}
        if mode == "height":
            changes["height_scale"] = max(self.top, 1.0)
        self.streamer.set_colouring(**changes)
        self.show_legend()

    def legend(self):
        return legend(self.streamer.colouring, self.sphere_radius, self.fixed.count)

    def show_legend(self) -> None:
        self._show_legend(legend_html(self.legend()))
