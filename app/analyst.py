"""The analyst: a thread that computes the figures of the pile shown (`sdbd.app.figures.compute`)
whenever it has changed, every ``interval`` seconds or slower (three times the last analysis'
duration), and shows them: the φ(z) plot, the contact numbers of the contacts colour mode, the
status panel.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from sdbd import Packing

from .figures import Figures, compute

log = logging.getLogger("sdbd.app")


class Analyst:
    """Figures of the pile shown, computed in a thread of its own.

    Parameters
    ----------
    pile : the `sdbd.app.pile_view.PileView` shown (its spheres, cell, scene id, figures).
    show_profile : ``(z, phi, particles)``: shows the φ(z) plot.
    on_figures : called after new figures were shown (the status panel refreshes).
    lock : the app's lock.
    interval : seconds between two analyses at least.
    """

    def __init__(self, pile, show_profile: Callable, on_figures: Callable[[], None], lock,
                 interval: float = 1.5) -> None:
        self.pile = pile
        self.show_profile = show_profile
        self.on_figures = on_figures
        self.lock = lock
        self.interval = float(interval)
        self._analysed = (-1, -1)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def wanted(self) -> None:
        """Fresh figures now (the contacts colour mode needs them)."""
        self._analysed = (-1, -1)
        self._wake.set()

    def analyse(self) -> Figures | None:
        """Figures of the pile shown (φ(z), bulk φ, contacts); None when nothing changed."""
        pile = self.pile
        streamer = pile.streamer
        key = (pile.scene_id, streamer.count)
        if key == self._analysed or streamer.count == 0:
            return None
        centres, radii, particle, _ = streamer.arrays()
        figures = compute(Packing(centres, radii, particle, pile.box))
        with self.lock:
            if key[0] != pile.scene_id:
                return None
            pile.figures = figures
            self._analysed = key
            self.show_profile(figures.phi_z, figures.phi, figures.particles)
            counts = figures.contacts_per_particle
            if streamer.colouring.mode == "contacts":
                scale = max(6.0, float(np.percentile(counts, 99))) if len(counts) else 6.0
                streamer.set_colouring(contacts=counts, contacts_scale=scale)
                pile.show_legend()
            else:
                streamer.colouring.contacts = counts
        streamer.flush()
        self.on_figures()
        return figures

    def start(self) -> None:
        def loop() -> None:
            wait = self.interval
            while not self._stop.is_set():
                self._wake.wait(wait)
                self._wake.clear()
                if self._stop.is_set():
                    return
                t0 = time.monotonic()
                try:
                    self.analyse()
                except Exception:
                    log.exception("analysis failed")
                wait = max(self.interval, 3.0 * (time.monotonic() - t0))

        self._thread = threading.Thread(target=loop, name="sdbd-analyst", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
