"""The sdbd web app: start-up and wiring of worker, scene streamer, GUI and replay.

`App` owns the state. Three threads of its own run beside viser's:

- the engine worker (`app.worker.Worker`) settles particles and queues them;
- the publisher (every ``tick`` seconds) moves queued particles into the sphere streamer, sends
  the chunk that is filling and refreshes the live figures;
- the analyst (every ``analysis_interval`` seconds or slower) computes the packing-fraction
  profile, the bulk packing fraction and the contact numbers of the pile shown.

Instead of depositing, the app can show a finished pile read from a file (`OpenedPile`: an sdbd
pile ``.npz`` or the original's positions file); the worker is stopped then, the spheres go
through the same streamer and the analyst, and "Start new pile" deposits again.

GUI callbacks (viser's thread pool) call `App` methods, which take ``App._lock``; every action is
guarded so that an exception is logged and shown in the GUI instead of reaching viser.
"""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import math
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engine import analysis
from engine.config import Cell
from engine.deposition import Config
from engine.errors import ConfigError
from engine.packing import Packing
from engine.packing_files import save_pile
from engine.shapes import Shape

from . import export
from .gui import (
    Gui,
    describe_config,
    fmt,
    packing_from_upload,
    shape_from_upload,
    upload_name,
)
from .replay import Replay
from .scene import (
    DEFAULT_CHUNK,
    CellOutline,
    ReplayScene,
    SphereStreamer,
    frame_pile,
    frame_points,
)
from .uploads import UploadGuard
from .worker import DONE, ERROR, IDLE, PAUSED, RUNNING, STARTING, STOPPED, Worker

log = logging.getLogger("sdbd.app")

DEFAULT_COUNT = 20_000
#: How far the pile is blended towards grey while a replay is shown.
REPLAY_DIM = 0.6
#: Fraction of the half-width by which the live view puts the pile left of centre (the GUI
#: panel covers the right of the window).
PANEL_OFFSET = 0.22


def default_config(count: int = DEFAULT_COUNT) -> Config:
    """The pile a newcomer sees: spiky n = 3 on the 3000 x 3000 cell, seed 1, Δφ 0.01."""
    return Config(shape=Shape.spiky(3), count=count, dphi=0.01, seed=1, cell=Cell())


def _guarded(method):
    """Log and show any exception of a GUI action instead of letting it reach viser."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except ConfigError as error:
            self.gui.show_message(str(error), "error")
        except Exception as error:
            log.exception("%s failed", method.__name__)
            self.gui.show_message(f"{method.__name__.replace('_', ' ')} failed: {type(error).__name__}: {error}", "error")
        return None

    return wrapper


@dataclass
class Figures:
    """Latest results of the analyst."""

    spheres: int = 0
    filling_height: float | None = None
    bulk_phi: float | None = None
    bulk_error: float | None = None
    bulk_note: str = ""
    mean_contacts: float | None = None
    seconds: float = 0.0


@dataclass(frozen=True)
class OpenedPile:
    """A finished pile read from a file: shown and analysed, never deposited on or replayed."""

    name: str
    packing: Packing


@dataclass
class _ReplayState:
    replay: Replay
    scene: ReplayScene
    pile_centres: np.ndarray
    pile_radii: np.ndarray
    pile_particle: np.ndarray
    was_running: bool
    position: float = 0.0
    playing: bool = False
    stop: threading.Event = field(default_factory=threading.Event)


@contextlib.contextmanager
def _quiet():
    """Silence viser's start-up banner (printed to stdout)."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


class App:
    """The running web app.

    Parameters
    ----------
    config : Config, optional
        The first pile (default: `default_config`).
    host, port : where to listen (port 0: a free port).
    start : begin depositing at once.
    pile : OpenedPile, optional
        Show this finished pile instead of depositing (``config`` then fills the GUI's settings).
    """

    def __init__(
        self,
        config: Config | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        start: bool = True,
        chunk_size: int = DEFAULT_CHUNK,
        tick: float = 0.1,
        analysis_interval: float = 1.5,
        deposition_factory=None,
        quiet: bool = False,
        pile: OpenedPile | None = None,
    ) -> None:
        import viser

        if port == 0:
            port = export.free_port(host if host not in ("0.0.0.0", "") else "127.0.0.1")
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self.tick_seconds = float(tick)
        self.analysis_interval = float(analysis_interval)
        with (_quiet() if quiet else contextlib.nullcontext()):
            self.server = viser.ViserServer(host=host, port=port, label="sdbd", verbose=not quiet)
        self.host, self.port = host, self.server.get_port()
        self.config = config or default_config()
        # no shadows, no environment map: ten times cheaper in software WebGL, and the live view
        # then looks like the exported screenshots
        export.configure_for_export(self.server)
        self.streamer = SphereStreamer(self.server, "/pile", chunk_size)
        self.outline: CellOutline | None = None
        kwargs = {} if deposition_factory is None else {"deposition_factory": deposition_factory}
        self.worker = Worker(on_error=self._on_worker_error, **kwargs)
        #: Set when the engine cannot start at all (an import or compile error); `serve` exits.
        self.failed = threading.Event()
        self.fatal_error: str | None = None
        self.gui = Gui(self, self.config)
        self.uploads = UploadGuard(self.server, lambda text: self.gui.show_message(text, "error")).install().start()
        self.figures = Figures()
        self.replay: _ReplayState | None = None
        self.opened: OpenedPile | None = None
        self._run_id = 0
        self._scene_id = 0  # changes with every new pile shown (keys the analyst's results)
        self._top = 0.0
        self._camera_top = 0.0
        self._error_shown: int | None = None
        self._slider_busy = False
        self._last_figures = 0.0
        self._analysed = (-1, -1)
        self.server.on_client_connect(self._on_connect)
        self._set_scene(self.config.cell.box, self.config.count)
        if pile is not None:
            self.view(pile)
        elif start:
            self.start(self.config)
        else:
            self.gui.show_message("Press **Start new pile** to deposit.")
        self._threads = [
            threading.Thread(target=self._publish_loop, name="sdbd-publisher", daemon=True),
            threading.Thread(target=self._analysis_loop, name="sdbd-analyst", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    @property
    def url(self) -> str:
        host = "localhost" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

    @property
    def box(self) -> tuple[float, float]:
        """Periods of the cell shown: the opened pile's, else the deposition's."""
        return self.opened.packing.box if self.opened is not None else self.config.cell.box

    # ---- run control --------------------------------------------------------------------------

    def start(self, config: Config) -> None:
        """Drop the current pile and deposit ``config`` (validated already)."""
        with self._lock:
            self._end_replay(resume=False)
            self.worker.stop()
            self.config = config
            self._leave_view()
            self._scene_id += 1
            self.streamer.clear()
            self._set_scene(config.cell.box, config.count)
            self.figures = Figures()
            self._analysed = (-1, -1)
            self._error_shown = None
            self._run_id = self.worker.start(config)
            self.gui.show_message(f"Depositing {describe_config(config)}.")
        self._refresh_figures(force=True)

    @_guarded
    def start_from_gui(self) -> bool:
        """Start with the GUI's settings; on a bad value show the engine's message and change
        nothing."""
        try:
            config = self.gui.read_config()
        except ConfigError as error:
            self.gui.show_message(f"Not started: {error}", "error")
            return False
        self.start(config)
        return True

    def view(self, pile: OpenedPile) -> None:
        """Stop depositing and show the finished pile ``pile`` (read already)."""
        packing = pile.packing
        with self._lock:
            self._end_replay(resume=False)
            self.worker.stop()
            self._run_id = -1
            self._scene_id += 1
            self.opened = pile
            self.gui.gui_replay_info.content = "No replay: a pile read from a file has no descents to replay."
            self.streamer.clear()
            self._set_scene(packing.box, max(packing.n_particles, 1))
            self.figures = Figures()
            self._add_spheres(packing.centres, packing.radii, packing.particle)
            if self.streamer.colouring.mode == "height":
                self.streamer.set_colouring(height_scale=max(self._top, 1.0))
            self.gui.show_message(
                f"Viewing **{pile.name}**: {packing.n_particles:,} particles, {packing.n_spheres:,} spheres. "
                "Press **Start new pile** to deposit.")
        self.streamer.flush()
        self._refresh_figures(force=True)
        for client in list(self.server.get_clients().values()):
            self.frame_camera(client)  # the cell and the pile's height may differ from the last

    def _leave_view(self) -> None:
        """Back from showing a file to depositing (``_lock`` held)."""
        if self.opened is not None:
            self.opened = None
            self.gui.gui_replay_info.content = "No replay: trace a particle."

    @_guarded
    def open_upload(self, name: str, content: bytes, per_particle: object) -> bool:
        """Show an uploaded pile or positions file; a malformed one shows the engine's message
        and changes nothing."""
        try:
            packing = packing_from_upload(name, content, per_particle)
        except ConfigError as error:
            self.gui.show_message(f"Not opened: {error}", "error")
            return False
        self.view(OpenedPile(upload_name(name, "pile.txt"), packing))
        return True

    def _note_viewing(self) -> None:
        """Pause and Resume while a file is shown: say why nothing happens."""
        self.gui.show_message(
            f"**{self.opened.name}** was read from a file and does not grow: press **Start new pile** to deposit.")

    @_guarded
    def pause(self) -> None:
        if self.opened is not None:
            self._note_viewing()
            return
        self.worker.pause()
        self._refresh_figures(force=True)

    @_guarded
    def resume(self) -> None:
        if self.opened is not None:
            self._note_viewing()
            return
        with self._lock:
            if self.replay is not None:
                self._end_replay(resume=False)
            self.worker.resume()
        self._refresh_figures(force=True)

    @_guarded
    def reset(self) -> None:
        """Stop the run and empty the pile; Start begins again."""
        with self._lock:
            self._end_replay(resume=False)
            self.worker.stop()
            self._run_id = -1
            self._leave_view()
            self._scene_id += 1
            self.streamer.clear()
            self._set_scene(self.config.cell.box, self.config.count)
            self.figures = Figures()
            self.gui.show_message("Reset: the pile is empty. Press **Start new pile**.")
        self.streamer.flush()
        self._refresh_figures(force=True)

    @_guarded
    def set_speed_limit(self, value) -> None:
        value = float(value or 0)
        self.worker.speed_limit = max(0.0, value) if math.isfinite(value) else 0.0

    @_guarded
    def load_custom_shape(self, name: str, content: bytes) -> None:
        shape = shape_from_upload(name, content)  # ConfigError → message, nothing changes
        with self._lock:
            self.gui.custom_shape = shape
            self.gui.gui_shape.value = "custom"
        self.gui.show_message(
            f"Loaded cluster **{shape.name}**: {len(shape.radii)} spheres, extent {shape.extent:.4g}. "
            "Press **Start new pile** to deposit it.")

    def _on_worker_error(self, message: str, fatal: bool = False) -> None:
        if fatal:  # no GUI change can help: `serve` reports it on its terminal and exits
            self.fatal_error = message
            self.failed.set()
        self.gui.show_message(
            f"Engine error: {message}. The server keeps running: change the settings and press "
            "**Start new pile**.", "error")
        for client in list(self.server.get_clients().values()):
            try:
                client.add_notification("Engine error", message, color="red", auto_close_seconds=15)
            except Exception:  # a client that just left
                pass

    # ---- scene --------------------------------------------------------------------------------

    def _set_scene(self, box: tuple[float, float], particle_count: int) -> None:
        if self.outline is not None:
            self.outline.remove()
        self.outline = CellOutline(self.server, box, 0.25 * min(box))
        self._top = 0.0
        self.streamer.set_colouring(
            height_scale=0.5 * min(box), particle_count=particle_count, contacts=None)
        self._camera_top = 0.0
        self._update_initial_camera(0.4 * min(box))

    def _update_initial_camera(self, top: float) -> None:
        view = frame_pile(self.box, top, aspect=16 / 10, offset=PANEL_OFFSET)
        camera = self.server.initial_camera
        camera.near, camera.far = 0.05, 20_000.0
        camera.up = (0.0, 0.0, 1.0)
        camera.position = view.position
        camera.look_at = view.look_at
        camera.fov = view.fov
        self._camera_top = top

    def _on_connect(self, client) -> None:
        try:
            client.camera.near = 0.05
            client.camera.far = 20_000.0
        except Exception:  # the client left again
            log.debug("client %s left during connect", getattr(client, "client_id", "?"))

    @_guarded
    def set_colour_mode(self, mode: str) -> None:
        with self._lock:
            changes = {"mode": mode}
            if mode == "height":
                changes["height_scale"] = max(self._top, 1.0)
            self.streamer.set_colouring(**changes)
        if mode == "contacts" and self.streamer.colouring.contacts is None:
            self._analysed = (-1, -1)  # ask the analyst for contact numbers now
        self.streamer.flush()

    @_guarded
    def frame_camera(self, client) -> None:
        if client is None:
            return
        top = max(self._top, 1.0)
        aspect = client.camera.aspect if client.camera.image_height else 16 / 10
        view = frame_pile(self.box, top, aspect=aspect, offset=PANEL_OFFSET)
        with client.atomic():
            client.camera.up_direction = (0.0, 0.0, 1.0)
            client.camera.position = view.position
            client.camera.look_at = view.look_at

    # ---- publisher ----------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        while not self._stop.wait(self.tick_seconds):
            try:
                self.publish()
            except Exception:  # never let the publisher die
                log.exception("publisher tick failed")

    def publish(self) -> int:
        """Move settled particles into the scene and send what changed; returns the number of
        particles moved."""
        with self._lock:
            run_id, items = self.worker.drain()
            if run_id != self._run_id:
                items = []
            if items:
                centres = np.concatenate([s.centres for s in items])
                radii = np.concatenate([s.radii for s in items])
                particle = np.concatenate([np.full(len(s.radii), s.index, dtype=np.int64) for s in items])
                self._add_spheres(centres, radii, particle)
            status = self.worker.status()
            if status.state == DONE and self.streamer.colouring.mode == "height" \
                    and self.streamer.colouring.height_scale != max(self._top, 1.0) and not items:
                self.streamer.set_colouring(height_scale=max(self._top, 1.0))
        self.streamer.flush()
        self._refresh_figures()
        return len(items)

    def _add_spheres(self, centres: np.ndarray, radii: np.ndarray, particle: np.ndarray) -> None:
        """Append spheres to the streamer and raise the outline, the height colour scale and the
        initial camera with the pile (``_lock`` held)."""
        self.streamer.append(centres, radii, particle)
        if not len(radii):
            return
        self._top = max(self._top, float(np.max(centres[:, 2] + radii)))
        colouring = self.streamer.colouring
        if colouring.mode == "height" and self._top > colouring.height_scale:
            self.streamer.set_colouring(height_scale=1.5 * self._top)
        if self.outline is not None:
            self.outline.raise_to(self._top)
        if self._top > 1.25 * self._camera_top:
            self._update_initial_camera(self._top)

    def _refresh_figures(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_figures < 0.25:
            return
        self._last_figures = now
        status = self.worker.status()
        figures = self.figures
        opened = self.opened
        count = status.count or self.config.count
        settled = status.settled if status.run_id == self._run_id else 0
        state = status.state if status.run_id == self._run_id else IDLE
        if opened is not None:
            settled = count = opened.packing.n_particles
            words = f"viewing {opened.name}"
        else:
            words = {
                IDLE: "idle", STARTING: "starting the engine… (the first start compiles it, ~35 s)",
                RUNNING: "running", PAUSED: "paused", DONE: "done", STOPPED: "stopped",
                ERROR: "stopped by an error",
            }[state]
        if self.replay is not None:
            words += " · replay shown"
        bulk = fmt(figures.bulk_phi)
        if figures.bulk_phi is not None and figures.bulk_error is not None:
            bulk += f" ± {fmt(figures.bulk_error, 2)}"
        elif figures.bulk_note and figures.bulk_phi is None:
            bulk += " (pile still too thin)"
        lines = [f"**Status:** {words}", ""]
        if opened is not None:
            lx, ly = opened.packing.box
            lines.append(f"- particles: **{settled:,}** in a {lx:g} x {ly:g} cell, read from the file")
        else:
            lines += [f"- particles settled: **{settled:,}** / {count:,}",
                      f"- particles per second: **{status.rate:,.0f}**"]
        lines += [
            f"- filling height H: **{fmt(figures.filling_height)}**",
            f"- bulk packing fraction: **{bulk}**",
            f"- mean contacts per particle: {fmt(figures.mean_contacts, 3)}",
        ]
        if opened is None:
            per = f"{status.total_events / settled:.3g}" if settled else "–"
            lines.append(f"- events: {status.total_events:,} ({per} per particle)")
        lines.append(f"- spheres shown: {self.streamer.count:,} in {self.streamer.n_chunks} chunks")
        if status.first_step_seconds is not None and status.run_id == self._run_id:
            lines.append(f"- first particle after {status.first_step_seconds:.1f} s")
        text = "\n".join(lines)
        try:
            self.gui.gui_figures.content = text
            self.gui.gui_progress.value = float(min(100.0, 100.0 * settled / max(count, 1)))
            self.gui.gui_progress.animated = state in (RUNNING, STARTING)
        except Exception:
            log.debug("figure refresh skipped", exc_info=True)
        if state == ERROR and status.error and self._error_shown != status.run_id:
            self._error_shown = status.run_id
            self.gui.show_message(
                f"Engine error: {status.error}. The server keeps running: change the settings "
                "and press **Start new pile**.", "error")

    # ---- analyst ------------------------------------------------------------------------------

    def _analysis_loop(self) -> None:
        wait = self.analysis_interval
        while not self._stop.wait(wait):
            t0 = time.monotonic()
            try:
                self.analyse()
            except Exception:
                log.exception("analysis failed")
            wait = max(self.analysis_interval, 3.0 * (time.monotonic() - t0))

    def analyse(self) -> Figures | None:
        """Figures of the pile shown (φ(z), bulk φ, contacts); None when nothing changed."""
        key = (self._scene_id, self.streamer.count)
        if key == self._analysed or self.streamer.count == 0:
            return None
        t0 = time.monotonic()
        box = self.box
        centres, radii, particle, _ = self.streamer.arrays()
        packing = Packing(centres, radii, particle, box)
        z_edges, phi = analysis.phi_profile(packing, dz=max(float(radii.max()) / 3.0, packing.filling_height() / 400.0))
        bulk = analysis.bulk_phi(packing)
        contacts = analysis.contacts(packing)
        figures = Figures(
            spheres=len(radii),
            filling_height=packing.filling_height(),
            bulk_phi=None if not math.isfinite(bulk.value) else bulk.value,
            bulk_error=None if not math.isfinite(bulk.error) else bulk.error,
            bulk_note=bulk.reason,
            mean_contacts=contacts.mean_contacts,
            seconds=time.monotonic() - t0,
        )
        with self._lock:
            if key[0] != self._scene_id:
                return None
            self.figures = figures
            self._analysed = key
            centres_z = 0.5 * (z_edges[:-1] + z_edges[1:])
            self.gui.gui_phi_plot.data = (centres_z, phi)
            counts = contacts.per_particle
            if self.streamer.colouring.mode == "contacts":
                self.streamer.set_colouring(contacts=counts, contacts_scale=max(6.0, float(np.percentile(counts, 99)) if len(counts) else 6.0))
            else:
                self.streamer.colouring.contacts = counts
        self.streamer.flush()
        self._refresh_figures(force=True)
        return figures

    # ---- exports ------------------------------------------------------------------------------

    def _client_error(self, client, title: str, error: Exception) -> None:
        log.exception(title)
        self.gui.show_message(f"{title}: {type(error).__name__}: {error}", "error")
        if client is not None:
            try:
                client.add_notification(title, str(error), color="red", auto_close_seconds=10)
            except Exception:
                pass

    def save_view_png(self, client, width: int | None = None, height: int | None = None) -> bytes | None:
        """Render ``client``'s current view and send it to that browser as a PNG download."""
        if client is None:
            return None
        try:
            width = width or int(client.camera.image_width or 1280)
            height = height or int(client.camera.image_height or 960)
            image = np.asarray(client.get_render(height, width, transport_format="png", timeout=300))
            if image.shape[-1] == 4:
                alpha = image[..., 3:4] / 255.0
                image = np.round(image[..., :3] * alpha + np.array(export.BACKGROUND) * (1 - alpha)).astype(np.uint8)
            data = export.png_bytes(image)
            client.send_file_download("sdbd-view.png", data)
            return data
        except Exception as error:
            self._client_error(client, "Saving the view failed", error)
            return None

    def export_pile_html(self, client) -> str | None:
        try:
            centres, radii, particle, colours = self.streamer.arrays()
            if self.replay is not None:  # undim for the export
                colours = self.streamer.colouring.colours(centres, radii, particle)
            if self.opened is not None:
                caption = f"{self.opened.name}; {self.opened.packing.n_particles} particles"
            else:
                caption = describe_config(self.config) + f"; {particle.max() + 1 if len(particle) else 0} settled"
            page = export.pile_html(centres, radii, particle, self.box, colours=colours, caption=caption)
            if client is not None:
                client.send_file_download("sdbd-pile.html", page.encode("utf-8"))
            return page
        except Exception as error:
            self._client_error(client, "HTML export failed", error)
            return None

    def download_pile(self, client) -> bytes | None:
        try:
            if self.opened is not None:
                packing = self.opened.packing
                metadata = {"source": self.opened.name, "settled": packing.n_particles}
            else:
                packing = self.worker.with_deposition(lambda d: d.packing())
                metadata = {"shape": self.config.shape.name, "spheres_per_particle": len(self.config.shape.radii),
                            "count": self.config.count, "dphi": self.config.dphi, "seed": self.config.seed,
                            "settled": packing.n_particles}
            with tempfile.TemporaryDirectory(prefix="sdbd-") as folder:
                path = Path(folder) / "pile.npz"
                save_pile(path, packing, metadata)
                data = path.read_bytes()
            if client is not None:
                client.send_file_download("sdbd-pile.npz", data)
            return data
        except Exception as error:
            self._client_error(client, "Pile download failed", error)
            return None

    # ---- replay -------------------------------------------------------------------------------

    @_guarded
    def trace_next(self) -> Replay | None:
        """Pause, re-simulate the next particle with every event, and show its descent."""
        return self._trace(None)

    @_guarded
    def trace_particle(self, index) -> Replay | None:
        """Pause, re-simulate particle ``index`` on the pile it found, and show its descent."""
        if isinstance(index, float) and index.is_integer():
            index = int(index)
        if not isinstance(index, int) or isinstance(index, bool):
            raise ConfigError("particle", index, "a whole number")
        return self._trace(index)

    def _trace(self, index: int | None) -> Replay | None:
        with self._lock:
            if self.opened is not None:
                raise ConfigError(
                    "particle", "next" if index is None else index,
                    f"one this app deposited: {self.opened.name} was read from a file and has no "
                    "descents to replay (the engine replays only particles it deposited); press "
                    "**Start new pile** to deposit a pile")
            status = self.worker.status()
            was_running = self.replay.was_running if self.replay is not None else status.state in (RUNNING, STARTING)
            self.worker.pause()

            def trace(deposition):
                if index is None:
                    if deposition.done:
                        raise ConfigError("particle", "next",
                                          f"a pile still growing: all {deposition.config.count} particles are "
                                          "deposited; trace an earlier particle instead")
                    result = deposition.trace_next()
                    keep = slice(None)
                else:
                    result = deposition.trace_particle(index)
                    keep = deposition.pile.particle < index
                pile = deposition.pile
                return result, pile.centres[keep].copy(), pile.radii[keep].copy(), pile.particle[keep].copy()

            try:
                trace, centres, radii, particle = self.worker.with_deposition(trace)
            except RuntimeError as error:
                raise ConfigError("particle", "next" if index is None else index, str(error)) from None
            except Exception:
                if was_running:
                    self.worker.resume()
                raise
            self._end_replay(resume=False)
            replay = Replay(trace, self.config.cell.box)
            scene = ReplayScene(self.server, replay, centres, radii)
            self.replay = _ReplayState(replay, scene, centres, radii, particle, was_running)
            self.streamer.show_prefix(len(radii))
            self.streamer.set_dimmed(REPLAY_DIM)
            self.gui.set_replay_controls(True, replay.n_events)
            heights = replay.cm_heights()
            self.gui.gui_height_plot.data = (np.arange(len(heights), dtype=np.float64), heights)
            self._show_replay(0.0)
            self.gui.show_message(f"Replay of {replay.summary()}. Press **Resume** or **Close replay** to go on.")
        self.streamer.flush()
        self._focus_replay(replay)
        return replay

    def _focus_replay(self, replay: Replay) -> None:
        """Move every browser's camera close to the traced particle's path."""
        end = replay.spheres_at(replay.n_events)
        rise = replay.boundary(0).centre[2] - replay.boundary(replay.n_events).centre[2]
        points = np.concatenate([end, end + np.array([0.0, 0.0, rise])])
        size = float(np.ptp(points, axis=0).max()) + 2 * float(replay.radii.max())
        view = frame_points(points, distance=max(4.5 * size, 700.0))
        for client in list(self.server.get_clients().values()):
            try:
                with client.atomic():
                    client.camera.up_direction = (0.0, 0.0, 1.0)
                    client.camera.position = view.position
                    client.camera.look_at = view.look_at
            except Exception:  # a client that just left
                pass

    def _show_replay(self, position: float, move_slider: bool = True) -> None:
        state = self.replay
        if state is None:
            return
        replay = state.replay
        position = min(max(position, 0.0), float(replay.n_events))
        state.position = position
        state.scene.show(position)
        n = replay.n_events
        k = min(math.floor(position), n - 1)
        cm = replay.pose_at(position).centre
        head = f"**{replay.summary()}**\n\n"
        if position >= n:
            words = f"settled after {n} events: {replay.trace.settled.status_name}"
        else:
            words = f"event {k + 1} of {n}: {replay.describe(k)}"
        self.gui.gui_replay_info.content = f"{head}{words}\n\ncentre of mass at height {cm[2]:.1f}"
        if move_slider:
            self._slider_busy = True
            try:
                self.gui.gui_event.value = math.floor(position)
            finally:
                self._slider_busy = False

    @_guarded
    def replay_seek(self, value) -> None:
        if self._slider_busy or self.replay is None:
            return
        with self._lock:
            self._show_replay(float(value), move_slider=False)

    @_guarded
    def replay_step(self, direction: int) -> None:
        with self._lock:
            if self.replay is None:
                return
            position = self.replay.position
            target = math.floor(position) + 1 if direction > 0 else math.ceil(position) - 1
            self._show_replay(float(target))

    @_guarded
    def replay_play(self, playing: bool) -> None:
        with self._lock:
            state = self.replay
            if state is None:
                return
            if playing and not state.playing:
                if state.position >= state.replay.n_events:
                    state.position = 0.0
                state.playing = True
                state.stop.clear()
                threading.Thread(target=self._play, args=(state,), name="sdbd-replay", daemon=True).start()
            elif not playing:
                state.playing = False
                state.stop.set()

    def _play(self, state: _ReplayState) -> None:
        try:
            while not state.stop.is_set() and not self._stop.is_set():
                fps = max(1.0, float(self.gui.gui_fps.value))
                per_event = max(1, int(self.gui.gui_frames_per_event.value))
                t0 = time.monotonic()
                with self._lock:
                    if self.replay is not state:
                        return
                    position = min(state.position + 1.0 / per_event, float(state.replay.n_events))
                    self._show_replay(position)
                    if position >= state.replay.n_events:
                        break
                state.stop.wait(max(0.0, 1.0 / fps - (time.monotonic() - t0)))
        except Exception:
            log.exception("replay playback failed")
        finally:
            state.playing = False
            if self.replay is state:
                self._slider_busy = True
                try:
                    self.gui.gui_playing.value = False
                finally:
                    self._slider_busy = False

    @_guarded
    def close_replay(self) -> None:
        with self._lock:
            self._end_replay(resume=True)
        self.streamer.flush()

    def _end_replay(self, resume: bool) -> None:
        state = self.replay
        if state is None:
            return
        state.stop.set()
        self.replay = None
        state.scene.remove()
        self.streamer.show_prefix(None)
        self.streamer.set_dimmed(0.0)
        self.gui.set_replay_controls(False)
        self.gui.gui_replay_info.content = "No replay: trace a particle."
        if resume and state.was_running:
            self.worker.resume()

    def export_replay_html(self, client) -> str | None:
        state = self.replay
        if state is None:
            return None
        try:
            colours = self.streamer.colouring.colours(state.pile_centres, state.pile_radii, state.pile_particle)
            page = export.replay_html(
                state.replay, state.pile_centres, state.pile_radii, state.pile_particle, colours,
                self.config.cell.box, frames_per_event=int(self.gui.gui_frames_per_event.value),
                fps=float(self.gui.gui_fps.value), caption=state.replay.summary())
            if client is not None:
                client.send_file_download(f"sdbd-replay-{state.replay.trace.settled.index}.html", page.encode("utf-8"))
            return page
        except Exception as error:
            self._client_error(client, "Replay export failed", error)
            return None

    # ---- life cycle ---------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the threads and the server."""
        self._stop.set()
        with self._lock:
            if self.replay is not None:
                self.replay.stop.set()
            self.worker.stop()
        for thread in self._threads:
            thread.join(timeout=5)
        self.uploads.close()
        with _quiet():
            self.server.stop()

    def __enter__(self) -> App:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _report_progress(status, reported: set) -> None:
    """Say on the terminal, once per run, that the engine runs and when the pile is done."""
    if status.first_step_seconds is not None and (status.run_id, "first") not in reported:
        reported.add((status.run_id, "first"))
        print(f"sdbd: the engine runs: first particle settled after {status.first_step_seconds:.1f} s",
              flush=True)
    if status.state == DONE and (status.run_id, "done") not in reported:
        reported.add((status.run_id, "done"))
        print(f"sdbd: pile done: {status.settled} particles in {status.elapsed:.1f} s", flush=True)


def serve(host: str = "127.0.0.1", port: int = 8080, config: Config | None = None,
          pile: OpenedPile | None = None) -> int:
    """Run the app until interrupted (Ctrl-C); with ``pile``, show it instead of depositing.

    Returns 0 when stopped, 1 when the engine cannot start at all (the cause on stderr).
    """
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    app = App(config, host=host, port=port, quiet=True, pile=pile)
    print(f"sdbd: serving on {app.url} (Ctrl-C stops)", flush=True)

    def stop(signum, frame):  # SIGTERM stops as cleanly as Ctrl-C
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    reported: set[tuple[int, str]] = set()
    try:
        while not app.failed.wait(0.5):
            _report_progress(app.worker.status(), reported)
    except KeyboardInterrupt:
        print("sdbd: stopping", flush=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
        app.close()
    if app.fatal_error is not None:
        print(f"sdbd serve: error: the engine cannot start: {app.fatal_error}", file=sys.stderr, flush=True)
        return 1
    return 0
