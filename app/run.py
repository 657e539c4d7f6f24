"""Run control: start, pause, resume, reset, a pile read from a file, the colour mode; the
publisher that moves settled particles into the scene; the status panel.

*Pause* asks the worker to stop between two particles; the status says "pausing" until the
worker stands between two particles and every particle it settled is shown, then "paused after
N particles".
"""

from __future__ import annotations

import logging
import math
import re
from typing import TYPE_CHECKING

import numpy as np

from sdbd.config import Config
from sdbd.errors import ConfigError

from .figures import Figures, RunLine, status_markdown
from .gui import custom_from_upload, describe_config, packing_from_upload, species_from_upload, upload_name
from .worker import DONE, ERROR, IDLE, PAUSED, PAUSING, RUNNING, STARTING, STOPPED

if TYPE_CHECKING:  # pragma: no cover
    from .server import App, OpenedPile

log = logging.getLogger("sdbd.app")

#: WebGL renderers without a GPU.
SOFTWARE_RENDERER = re.compile(r"swiftshader|llvmpipe|softpipe|software", re.IGNORECASE)
#: Spheres drawn as meshes at most once a browser without a GPU is connected (measured with
#: benchmarks/app_scale.py: SwiftShader draws 10^6 spheres as points in 18 s, with 50 000 of
#: them as meshes in 43 s).
SOFTWARE_SPHERE_BUDGET = 12_000

_WORDS = {
    IDLE: "idle", STARTING: "starting the engine… (the first start compiles it, ~35 s)",
    RUNNING: "running", PAUSING: "pausing… (finishing the particle it is settling)",
    PAUSED: "paused", DONE: "done", STOPPED: "stopped", ERROR: "stopped by an error",
}


class RunControl:
    """What the *Deposition* and *Open a pile* panels do, and what the status panel says."""

    def __init__(self, app: App) -> None:
        self.app = app
        self.run_id = 0
        self._error_shown: int | None = None

    # ---- actions ------------------------------------------------------------------------------

    def start(self, config: Config) -> None:
        """Drop the current pile and deposit ``config`` (validated already)."""
        app = self.app
        with app.lock:
            app.replays.end(resume=False)
            app.worker.stop()
            app.config = config
            app.opened = None
            app.preview.clear()
            app.new_scene(config.cell.box, config.count)
            mixture = config.mixture
            names = tuple(s.name for s in mixture) if mixture is not None else ()
            app.streamer.set_colouring(species=np.zeros(0, dtype=np.int64) if names else None, species_names=names)
            self._error_shown = None
            self.run_id = app.worker.start(config)
            app.gui.show_message(f"Depositing {describe_config(config)}.")
        app.camera.frame_all()
        self.refresh_status(force=True)

    def start_from_gui(self) -> bool:
        """Start with the GUI's settings; on a bad value show the engine's message and change
        nothing."""
        try:
            config = self.app.gui.read_config()
        except ConfigError as error:
            self.app.gui.show_message(f"Not started: {error}", "error")
            return False
        self.start(config)
        return True

    def view(self, pile: OpenedPile) -> None:
        """Stop depositing and show the finished pile ``pile`` (read already)."""
        app = self.app
        packing = pile.packing
        with app.lock:
            app.replays.end(resume=False)
            app.worker.stop()
            self.run_id = -1
            app.opened = pile
            app.preview.clear()
            app.new_scene(packing.box, max(packing.n_particles, 1))
            app.streamer.set_colouring(species=pile.species, species_names=pile.species_names)
            app.add_spheres(packing.centres, packing.radii, packing.particle)
            if app.streamer.colouring.mode == "height":
                app.streamer.set_colouring(height_scale=max(app.top, 1.0))
            app.gui.show_message(
                f"Viewing **{pile.name}**: {packing.n_particles:,} particles, {packing.n_spheres:,} spheres. "
                "Press **Start new pile** to deposit.")
        app.streamer.flush()
        app.show_legend()
        self.refresh_status(force=True)
        app.camera.frame_all()  # the cell and the pile's height may differ from the last

    def open_upload(self, name: str, content: bytes, per_particle: object) -> bool:
        """Show an uploaded pile or positions file; a malformed one shows the engine's message
        and changes nothing."""
        try:
            packing = packing_from_upload(name, content, per_particle)
        except ConfigError as error:
            self.app.gui.show_message(f"Not opened: {error}", "error")
            return False
        from .server import OpenedPile

        species, names = species_from_upload(name, content) or (None, ())
        self.view(OpenedPile(upload_name(name, "pile.txt"), packing, species, names))
        return True

    def _note_viewing(self) -> None:
        """Pause and Resume while a file is shown: say why nothing happens."""
        self.app.gui.show_message(
            f"**{self.app.opened.name}** was read from a file and does not grow: press **Start new pile** to deposit.")

    def pause(self) -> None:
        if self.app.opened is not None:
            self._note_viewing()
            return
        self.app.worker.pause()
        self.refresh_status(force=True)

    def resume(self) -> None:
        app = self.app
        if app.opened is not None:
            self._note_viewing()
            return
        with app.lock:
            app.replays.end(resume=False)
            app.worker.resume()
        app.streamer.flush()
        self.refresh_status(force=True)

    def reset(self) -> None:
        """Stop the run and empty the pile; Start begins again."""
        app = self.app
        with app.lock:
            app.replays.end(resume=False)
            app.worker.stop()
            self.run_id = -1
            app.opened = None
            app.new_scene(app.config.cell.box, app.config.count)
            app.gui.show_message("Reset: the pile is empty. Press **Start new pile**.")
        app.streamer.flush()
        self.refresh_status(force=True)

    def set_speed_limit(self, value) -> None:
        value = float(value or 0)
        self.app.worker.speed_limit = max(0.0, value) if math.isfinite(value) else 0.0

    def set_sphere_budget(self, value) -> None:
        """Spheres drawn as meshes at most; the oldest chunks beyond are drawn as points."""
        value = float(value or 0)
        self.app.streamer.sphere_budget = max(0, int(value)) if math.isfinite(value) else None
        self.app.streamer.flush()

    def browser_renderer(self, renderer: str, client=None) -> None:
        """A browser said which WebGL renderer it draws with: without a GPU, draw at most
        `SOFTWARE_SPHERE_BUDGET` spheres as meshes (the scene is shared: for every browser)."""
        log.info("browser %s renders with %s", getattr(client, "client_id", "?"), renderer)
        streamer = self.app.streamer
        budget = streamer.sphere_budget
        if not SOFTWARE_RENDERER.search(renderer or "") or (budget is not None and budget <= SOFTWARE_SPHERE_BUDGET):
            return
        streamer.sphere_budget = SOFTWARE_SPHERE_BUDGET
        self.app.gui.set_sphere_budget(SOFTWARE_SPHERE_BUDGET)
        streamer.flush()
        self.app.gui.notify(
            client, "No GPU", f"This browser draws in software: at most {SOFTWARE_SPHERE_BUDGET:,} "
            "spheres are drawn as spheres, older ones as points (View and export).")

    def load_custom_shape(self, name: str, content: bytes) -> None:
        """A cluster file or a mesh becomes the custom shape; it is shown beside the cell (a
        mesh: its spheres inside the translucent mesh, and the fit report) until a pile starts."""
        try:
            shape, fit = custom_from_upload(name, content)
        except ConfigError as error:  # the engine's message, nothing changes
            self.app.gui.show_message(str(error), "error")
            return
        app = self.app
        with app.lock:
            app.gui.set_custom_shape(shape)
            mesh = None if fit is None else fit.mesh
            scale = app.preview.show(shape.centres, shape.radii, app.box,
                                     None if mesh is None else mesh.vertices, None if mesh is None else mesh.faces)
        report = "" if fit is None else "\n\nConverted from the mesh: " + "; ".join(fit.report.lines()[:5]) + "."
        app.gui.show_message(
            f"Loaded cluster **{shape.name}**: {len(shape.radii)} spheres, extent {shape.extent:.4g} "
            f"(shown left of the cell, magnified x{scale:.3g}).{report}\n\nPress **Start new pile** to deposit it.")

    def set_colour_mode(self, mode: str) -> None:
        app = self.app
        with app.lock:
            changes = {"mode": mode}
            if mode == "height":
                changes["height_scale"] = max(app.top, 1.0)
            app.streamer.set_colouring(**changes)
        if mode == "contacts" and app.streamer.colouring.contacts is None:
            app.analyst_wanted()  # contact numbers now
        app.streamer.flush()
        app.show_legend()

    def worker_failed(self, message: str) -> None:
        app = self.app
        app.gui.show_message(
            f"Engine error: {message}. The server keeps running: change the settings and press "
            "**Start new pile**.", "error")
        for client in app.clients():
            app.gui.notify(client, "Engine error", message, "error")

    # ---- publishing ---------------------------------------------------------------------------

    def publish(self) -> int:
        """Move settled particles into the scene and send what changed; returns the number of
        particles moved."""
        app = self.app
        with app.lock:
            run_id, items = app.worker.drain()
            if run_id != self.run_id:
                items = []
            if items:
                for settled in items:
                    app.records.add(settled)
                self._record_species(items)
                centres = np.concatenate([s.centres for s in items])
                radii = np.concatenate([s.radii for s in items])
                particle = np.concatenate([np.full(len(s.radii), s.index, dtype=np.int64) for s in items])
                app.add_spheres(centres, radii, particle)
            status = app.worker.status()
            colouring = app.streamer.colouring
            if status.state == DONE and status.run_id == self.run_id and not items:
                app.camera.pile_grew(app.top, final=True)
            if status.state == DONE and colouring.mode == "height" \
                    and colouring.height_scale != max(app.top, 1.0) and not items:
                app.streamer.set_colouring(height_scale=max(app.top, 1.0))
                app.show_legend()
        app.streamer.flush()
        self.refresh_status()
        return len(items)

    def _record_species(self, items) -> None:
        """Keep the species of the settled particles of a mixture for the species colour mode
        (before their spheres reach the streamer, which colours them)."""
        colouring = self.app.streamer.colouring
        if colouring.species is None or self.app.opened is not None:
            return
        top = max(s.index for s in items) + 1
        if top > len(colouring.species):
            grown = np.full(max(top, 2 * len(colouring.species)), -1, dtype=np.int64)
            grown[: len(colouring.species)] = colouring.species
            colouring.species = grown
        for settled in items:
            colouring.species[settled.index] = settled.species

    # ---- the status panel ---------------------------------------------------------------------

    def run_line(self) -> RunLine:
        app = self.app
        opened = app.opened
        if opened is not None:
            n = opened.packing.n_particles
            return RunLine(f"viewing {opened.name}", n, n, source=opened.name, box=opened.packing.box)
        status = app.worker.status()
        ours = status.run_id == self.run_id
        state = status.state if ours else IDLE
        settled = status.settled if ours else 0
        words = _WORDS[state]
        if state == PAUSED:
            if app.particles_shown < settled:  # still on the way to the scene
                words = _WORDS[PAUSING]
            else:
                words = (f"paused after {settled:,} particles (the next is #{settled:,})" if settled
                         else "paused before the first particle")
        return RunLine(words, settled, status.count or app.config.count, rate=status.rate if state == RUNNING else 0.0,
                       total_events=status.total_events, first_step_seconds=status.first_step_seconds if ours else None)

    def refresh_status(self, force: bool = False) -> None:
        app = self.app
        if not app.status_due(force):
            return
        line = self.run_line()
        if app.replays.state is not None:
            line = RunLine(line.words + " · replay shown", line.settled, line.count, line.rate,
                           line.total_events, line.first_step_seconds, line.source, line.box)
        figures: Figures = app.figures
        text = status_markdown(line, figures, app.particles_shown, app.streamer.count, app.streamer.n_chunks)
        status = app.worker.status()
        animated = status.run_id == self.run_id and status.state in (RUNNING, STARTING)
        try:
            app.gui.show_status(text, 100.0 * line.settled / max(line.count, 1), animated)
        except Exception:
            log.debug("status refresh skipped", exc_info=True)
        if status.state == ERROR and status.error and status.run_id == self.run_id and self._error_shown != status.run_id:
            self._error_shown = status.run_id
            app.gui.show_message(
                f"Engine error: {status.error}. The server keeps running: change the settings "
                "and press **Start new pile**.", "error")
