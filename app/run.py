"""Run control: start, pause, resume, reset, a pile read from a file, an uploaded particle, the
colour mode and the sphere budget; the publisher that moves settled particles into the scene;
the status panel.

*Pause* asks the worker to stop between two particles; the status says "pausing" until the
worker stands between two particles and every particle it settled is shown, then "paused after
N particles".
"""

from __future__ import annotations

import logging
import math
import re
import threading
import time
from collections.abc import Callable

import numpy as np

from sdbd import Config, ConfigError, Shape

from .figures import RunLine, status_markdown
from .pile_view import OpenedPile
from .settings import RunSettings, describe_config, mesh_options
from .upload_files import convert_mesh, is_mesh, packing_from_upload, upload_metadata, upload_name
from .worker import DONE, ERROR, IDLE, PAUSED, PAUSING, RUNNING, STARTING, STOPPED, FixedSpheres

log = logging.getLogger("sdbd.app")

#: WebGL renderers without a GPU.
SOFTWARE_RENDERER = re.compile(r"swiftshader|llvmpipe|softpipe|software", re.IGNORECASE)
#: Spheres drawn as meshes at most once a browser without a GPU is connected: none; sphere
#: points look the same (static/view.js). Measured with benchmarks/app_scale.py (SwiftShader,
#: 800 x 600, 10^5 spheres): a mesh costs ~66 us of a frame whatever the resolution (its
#: triangles), a sphere point ~7.5 us at full resolution and less at a lower pixel ratio, which
#: static/view.js lowers to keep a frame near 0.2 s.
SOFTWARE_SPHERE_BUDGET = 0
#: At most this many status refreshes a second (unless forced).
STATUS_RATE = 4.0

_WORDS = {
    IDLE: "idle", STARTING: "starting the engine… (the first start compiles it, ~35 s)",
    RUNNING: "running", PAUSING: "pausing… (finishing the particle it is settling)",
    PAUSED: "paused", DONE: "done", STOPPED: "stopped", ERROR: "stopped by an error",
}


class RunControl:
    """What the *Deposition* and *Open a pile* panels do, and what the status panel says.

    Parameters
    ----------
    worker : the engine thread (`sdbd.app.worker.Worker`).
    pile : the `sdbd.app.pile_view.PileView` shown.
    gui : the panels (messages, status, settings shown).
    camera : the `sdbd.app.camera.CameraControl` (framing a new pile).
    replays : the `sdbd.app.replay_control.ReplayControl` (closed when the pile changes).
    preview : the `sdbd.app.scene.ParticlePreview` of an uploaded particle.
    uploads : the `sdbd.app.upload_files.UploadFolder` that keeps uploaded files for the runs.
    lock : the app's lock.
    clients : ``() -> list`` of the connected browsers (to notify them).
    """

    def __init__(self, *, worker, pile, gui, camera, replays, preview, uploads, lock,
                 clients: Callable[[], list]) -> None:
        self.worker = worker
        self.pile = pile
        self.gui = gui
        self.camera = camera
        self.replays = replays
        self.preview = preview
        self.uploads = uploads
        self.lock = lock
        self.clients = clients
        self.run_id = 0
        self._error_shown: int | None = None
        self._last_status = 0.0
        self._stop = threading.Event()
        self._publisher: threading.Thread | None = None

    # ---- actions ------------------------------------------------------------------------------

    def start(self, settings: RunSettings, config: Config | None = None) -> None:
        """Drop the current pile and deposit ``settings`` (``config``: its `Config`, made already)."""
        config = settings.config() if config is None else config
        pile = self.pile
        with self.lock:
            self.replays.end(resume=False)
            self.worker.stop()
            pile.settings, pile.config = settings, config
            pile.opened = None
            self.preview.clear()
            pile.new_scene(config.cell.box, config.count)
            mixture = config.mixture
            names = tuple(s.name for s in mixture) if mixture is not None else ()
            pile.streamer.set_colouring(species=np.zeros(0, dtype=np.int64) if names else None,
                                        species_names=names)
            self._error_shown = None
            self.run_id = self.worker.start(config)
            self.gui.show_message(f"Depositing {describe_config(config)}.")
            self.gui.show_settings(settings, self.uploads)
        self.camera.frame_all()
        self.refresh_status(force=True)

    def start_from_gui(self) -> bool:
        """Start with the page's settings; on a bad value show the engine's message and change
        nothing."""
        try:
            settings = self.gui.read_settings()
            config = settings.config()
        except ConfigError as error:
            self.gui.show_message(f"Not started: {error}", "error")
            return False
        self.start(settings, config)
        return True

    def view(self, opened: OpenedPile) -> None:
        """Stop depositing and show the finished pile ``opened`` (read already)."""
        pile = self.pile
        packing = opened.packing
        with self.lock:
            self.replays.end(resume=False)
            self.worker.stop()
            self.run_id = -1
            pile.opened = opened
            self.preview.clear()
            pile.new_scene(packing.box, max(packing.n_particles, 1))
            pile.streamer.set_colouring(species=opened.species, species_names=opened.species_names)
            pile.add_spheres(packing.centres, packing.radii, packing.particle)
            pile.fit_height_scale()
            self.gui.show_message(
                f"Viewing **{opened.name}**: {packing.n_particles:,} particles, {packing.n_spheres:,} spheres. "
                "Press **Start new pile** to deposit.")
            self.gui.show_opened_parameters(opened.metadata, packing)
        pile.streamer.flush()
        pile.show_legend()
        self.refresh_status(force=True)
        self.camera.frame_all()  # the cell and the pile's height may differ from the last

    def open_upload(self, name: str, content: bytes, per_particle: object) -> bool:
        """Show an uploaded pile or positions file; a malformed one shows the engine's message
        and changes nothing."""
        try:
            packing = packing_from_upload(name, content, per_particle)
            metadata, species = upload_metadata(name, content)
        except ConfigError as error:
            self.gui.show_message(f"Not opened: {error}", "error")
            return False
        species, names = species or (None, ())
        self.view(OpenedPile(upload_name(name, "pile.txt"), packing, species, names, metadata))
        return True

    def _note_viewing(self) -> None:
        """Pause and Resume while a file is shown: say why nothing happens."""
        self.gui.show_message(
            f"**{self.pile.opened.name}** was read from a file and does not grow: press **Start new pile** to deposit.")

    def pause(self) -> None:
        if self.pile.opened is not None:
            self._note_viewing()
            return
        self.worker.pause()
        self.refresh_status(force=True)

    def resume(self) -> None:
        if self.pile.opened is not None:
            self._note_viewing()
            return
        with self.lock:
            self.replays.end(resume=False)
            self.worker.resume()
        self.pile.streamer.flush()
        self.refresh_status(force=True)

    def reset(self) -> None:
        """Stop the run and empty the pile; Start begins again."""
        pile = self.pile
        with self.lock:
            self.replays.end(resume=False)
            self.worker.stop()
            self.run_id = -1
            pile.opened = None
            pile.new_scene(pile.config.cell.box, pile.config.count)
            self.gui.show_message("Reset: the pile is empty. Press **Start new pile**.")
        pile.streamer.flush()
        self.refresh_status(force=True)

    def set_speed_limit(self, value) -> None:
        value = float(value or 0)
        self.worker.speed_limit = max(0.0, value) if math.isfinite(value) else 0.0

    def set_sphere_budget(self, value) -> None:
        """Spheres drawn in full detail at most; older chunks are drawn coarser."""
        value = float(value or 0)
        self.pile.streamer.sphere_budget = max(0, int(value)) if math.isfinite(value) else None
        self.pile.streamer.flush()

    def browser_renderer(self, renderer: str, client=None) -> None:
        """A browser said which WebGL renderer it draws with: without a GPU, draw at most
        `SOFTWARE_SPHERE_BUDGET` spheres as meshes (the scene is shared: for every browser)."""
        log.info("browser %s renders with %s", getattr(client, "client_id", "?"), renderer)
        streamer = self.pile.streamer
        budget = streamer.sphere_budget
        if not SOFTWARE_RENDERER.search(renderer or "") or (budget is not None and budget <= SOFTWARE_SPHERE_BUDGET):
            return
        streamer.sphere_budget = SOFTWARE_SPHERE_BUDGET
        self.gui.set_sphere_budget(SOFTWARE_SPHERE_BUDGET)
        streamer.flush()
        self.gui.notify(
            client, "No GPU", "This browser draws in software: spheres as shaded points, "
            "at a lower resolution while the view changes.")

    def load_custom_shape(self, name: str, content: bytes) -> None:
        """A cluster file or a mesh becomes the particle; it is shown beside the cell (a mesh:
        its spheres inside the mesh, and the fit report) until a pile starts."""
        self._show_particle_file(self.uploads.keep(name, content, "cluster.txt"))

    def convert_mesh_again(self) -> None:
        """The mesh conversion options changed: convert the uploaded mesh again and show it."""
        kept = self.gui.particle_file()
        if kept is not None and is_mesh(kept.name):
            self._show_particle_file(kept)

    def _show_particle_file(self, kept) -> None:
        try:
            if is_mesh(kept.name):
                self.gui.show_message(f"Converting the mesh **{kept.name}**…")
                with self.uploads.named(kept) as path:
                    fit = convert_mesh(path, mesh_options(self.gui.mesh_options()))
                shape, mesh = fit.shape, fit.mesh
            else:
                with self.uploads.named(kept) as path:
                    shape = Shape.from_file(path)
                fit = mesh = None
        except ConfigError as error:  # the engine's message, nothing changes
            self.gui.show_message(str(error), "error")
            return
        with self.lock:
            self.gui.set_particle_file(kept, mesh=fit is not None)
            scale = self.preview.show(shape.centres, shape.radii, self.pile.box, self.pile.top,
                                      None if mesh is None else mesh.vertices, None if mesh is None else mesh.faces)
        report = "" if fit is None else "\n\nConverted from the mesh:\n\n" + "\n".join(f"- {line}" for line in fit.report.lines())
        self.gui.show_message(
            f"Loaded **{kept.name}**: {len(shape.radii)} spheres, extent {shape.extent:.4g} "
            f"(shown at the front left of the cell, magnified x{scale:.3g}).{report}\n\n"
            "Press **Start new pile** to deposit it.")
        self.camera.frame_all()

    def load_boundary(self, name: str, content: bytes) -> None:
        """Fixed spheres placed before deposition (``--boundary``): kept for the next pile."""
        from sdbd.config import MAX_LENGTH
        from sdbd.packing_files import read_positions

        kept = self.uploads.keep(name, content, "boundary.txt")
        try:
            with self.uploads.named(kept) as path:
                spheres = read_positions(path, 1, (MAX_LENGTH, MAX_LENGTH)).n_spheres
        except ConfigError as error:
            self.gui.show_message(f"Not used: {error}", "error")
            return
        self.gui.set_boundary_file(kept)
        self.gui.show_message(f"Boundary spheres **{kept.name}**: {spheres:,} fixed spheres, placed "
                              "before the next pile. Press **Start new pile** to deposit on them.")

    def load_size_table(self, name: str, content: bytes) -> None:
        """A size table (lines ``size fraction``) for ``table(FILE)`` sizes."""
        from sdbd.mixture import read_size_table

        kept = self.uploads.keep(name, content, "sizes.txt")
        try:
            with self.uploads.named(kept) as path:
                table = read_size_table(path)
        except ConfigError as error:
            self.gui.show_message(f"Not used: {error}", "error")
            return
        self.gui.set_size_table(kept)
        self.gui.show_message(f"Size table **{kept.name}**: {len(table.sizes)} sizes from "
                              f"{table.lower:g} to {table.upper:g}.")

    def set_colour_mode(self, mode: str) -> None:
        with self.lock:
            self.pile.set_colour_mode(mode)
        self.pile.streamer.flush()

    def worker_failed(self, message: str) -> None:
        self.gui.show_message(
            f"Engine error: {message}. The server keeps running: change the settings and press "
            "**Start new pile**.", "error")
        for client in self.clients():
            self.gui.notify(client, "Engine error", message, "error")

    # ---- publishing ---------------------------------------------------------------------------

    def publish(self) -> int:
        """Move settled particles into the scene and send what changed; returns the number of
        particles moved."""
        pile = self.pile
        with self.lock:
            run_id, items = self.worker.drain()
            if run_id != self.run_id:
                items = []
            for fixed in [item for item in items if isinstance(item, FixedSpheres)]:
                pile.add_spheres(fixed.centres, fixed.radii, np.full(len(fixed.radii), -1, dtype=np.int64))
            items = [item for item in items if not isinstance(item, FixedSpheres)]
            if items:
                for settled in items:
                    pile.records.add(settled)
                self._record_species(items)
                centres = np.concatenate([s.centres for s in items])
                radii = np.concatenate([s.radii for s in items])
                particle = np.concatenate([np.full(len(s.radii), s.index, dtype=np.int64) for s in items])
                pile.add_spheres(centres, radii, particle)
            status = self.worker.status()
            if status.state == DONE and status.run_id == self.run_id and not items:
                self.camera.pile_grew(pile.top, final=True)
                pile.fit_height_scale()
        pile.streamer.flush()
        self.refresh_status()
        return len(items)

    def _record_species(self, items) -> None:
        """Keep the species of the settled particles of a mixture for the species colour mode
        (before their spheres reach the streamer, which colours them)."""
        colouring = self.pile.streamer.colouring
        if colouring.species is None or self.pile.opened is not None:
            return
        top = max(s.index for s in items) + 1
        if top > len(colouring.species):
            grown = np.full(max(top, 2 * len(colouring.species)), -1, dtype=np.int64)
            grown[: len(colouring.species)] = colouring.species
            colouring.species = grown
        for settled in items:
            colouring.species[settled.index] = settled.species

    def start_publishing(self, tick: float) -> None:
        """Publish every ``tick`` seconds in a thread of its own, until `stop_publishing`."""
        def loop() -> None:
            while not self._stop.wait(tick):
                try:
                    self.publish()
                except Exception:  # never let the publisher die
                    log.exception("publisher tick failed")

        self._publisher = threading.Thread(target=loop, name="sdbd-publisher", daemon=True)
        self._publisher.start()

    def stop_publishing(self) -> None:
        self._stop.set()
        if self._publisher is not None:
            self._publisher.join(timeout=5)

    # ---- the status panel ---------------------------------------------------------------------

    def run_line(self) -> RunLine:
        pile = self.pile
        opened = pile.opened
        if opened is not None:
            n = opened.packing.n_particles
            return RunLine(f"viewing {opened.name}", n, n, source=opened.name, box=opened.packing.box)
        status = self.worker.status()
        ours = status.run_id == self.run_id
        state = status.state if ours else IDLE
        settled = status.settled if ours else 0
        words = _WORDS[state]
        if state == PAUSED:
            if pile.particles_shown < settled:  # still on the way to the scene
                words = _WORDS[PAUSING]
            else:
                words = (f"paused after {settled:,} particles (the next is #{settled:,})" if settled
                         else "paused before the first particle")
        return RunLine(words, settled, status.count or pile.config.count, rate=status.rate if state == RUNNING else 0.0,
                       total_events=status.total_events, first_step_seconds=status.first_step_seconds if ours else None)

    def _status_due(self, force: bool) -> bool:
        now = time.monotonic()
        if not force and now - self._last_status < 1.0 / STATUS_RATE:
            return False
        self._last_status = now
        return True

    def refresh_status(self, force: bool = False) -> None:
        if not self._status_due(force):
            return
        pile = self.pile
        line = self.run_line()
        if self.replays.state is not None:
            line = RunLine(line.words + " · replay shown", line.settled, line.count, line.rate,
                           line.total_events, line.first_step_seconds, line.source, line.box)
        text = status_markdown(line, pile.figures, pile.particles_shown, pile.streamer.count, pile.streamer.n_chunks)
        status = self.worker.status()
        animated = status.run_id == self.run_id and status.state in (RUNNING, STARTING)
        try:
            self.gui.show_status(text, 100.0 * line.settled / max(line.count, 1), animated)
        except Exception:
            log.debug("status refresh skipped", exc_info=True)
        if status.state == ERROR and status.error and status.run_id == self.run_id and self._error_shown != status.run_id:
            self._error_shown = status.run_id
            self.gui.show_message(
                f"Engine error: {status.error}. The server keeps running: change the settings "
                "and press **Start new pile**.", "error")
