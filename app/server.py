"""The sdbd web app: start-up and wiring of worker, scene, GUI and controllers; the publisher and
analyst threads; ``serve``.

`App` owns the shared state (the pile shown, the configuration, the lock) and hands the work to
one controller per concern:

- ``run`` (`app.run.RunControl`): start, pause, resume, reset, a pile read from a file, the
  status panel, and the publisher's tick (settled particles into the scene);
- ``camera`` (`app.camera.CameraControl`): presets, framing, following the pile's top;
- ``replays`` (`app.replay_control.ReplayControl`): descent replays;
- ``selection`` (`app.selection.Selection`): the particle clicked in the view;
- ``exports`` (`app.export.Exports`): one-click downloads.

Three threads of its own run beside viser's: the engine worker (`app.worker.Worker`), the
publisher (every ``tick`` seconds) and the analyst (every ``analysis_interval`` seconds or
slower: `app.figures.compute` on the pile shown). GUI callbacks (viser's thread pool) call the
controllers, which take ``App.lock``; an exception is logged and shown in the GUI
(`App.guarded`) instead of reaching viser.
"""

from __future__ import annotations

import contextlib
import io
import logging
import signal
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from sdbd.config import Cell, Config
from sdbd.errors import ConfigError
from sdbd.packing import Packing
from sdbd.shape_library import spiky

from . import export
from .camera import CameraControl
from .figures import Figures, compute
from .gui import Gui
from .replay_control import ReplayControl
from .run import RunControl
from .scene import DEFAULT_CHUNK, CellOutline, ParticlePreview, SphereStreamer, legend_html
from .selection import ParticleRecords, Selection
from .uploads import UploadGuard
from .worker import DONE, Worker

log = logging.getLogger("sdbd.app")

#: The default pile: the reference's 4 000 spiky particles in its 3000 x 3000 cell, about as
#: tall as wide (H ≈ 3 900), 52 000 spheres: a laptop's browser shows it smoothly.
DEFAULT_COUNT = 4_000


def default_config(count: int = DEFAULT_COUNT) -> Config:
    """The pile a newcomer sees: spiky n = 3 on the 3000 x 3000 cell, seed 1, Δφ 0.01."""
    return Config(shape=spiky(3), count=count, dphi=0.01, seed=1, cell=Cell())


@dataclass(frozen=True)
class OpenedPile:
    """A finished pile read from a file: shown and analysed, never deposited on or replayed."""

    name: str
    packing: Packing
    species: np.ndarray | None = None  # (P,) species index of each particle (a mixture's pile file)
    species_names: tuple[str, ...] = ()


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
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._analyse_now = threading.Event()
        self.tick_seconds = float(tick)
        self.analysis_interval = float(analysis_interval)
        with (_quiet() if quiet else contextlib.nullcontext()):
            self.server = viser.ViserServer(host=host, port=port, label="sdbd", verbose=not quiet)
        self.host, self.port = host, self.server.get_port()
        self.config = config or default_config()
        # no shadows, no environment map: ten times cheaper in software WebGL, and the live view
        # then looks like the exported screenshots
        export.configure_for_export(self.server)
        self.opened: OpenedPile | None = None
        self.figures = Figures()
        self.records = ParticleRecords()
        self.top = 0.0  # highest sphere top of the pile shown
        self.particles_shown = 0  # particles in the scene (highest index + 1)
        self._scene_id = 0  # changes with every new pile shown (keys the analyst's results)
        self._analysed = (-1, -1)
        self._last_status = 0.0
        self.outline: CellOutline | None = None
        self.streamer = SphereStreamer(self.server, "/pile", chunk_size)
        self.preview = ParticlePreview(self.server)  # an uploaded particle, until a pile starts
        kwargs = {} if deposition_factory is None else {"deposition_factory": deposition_factory}
        self.run = RunControl(self)
        self.worker = Worker(on_error=self._worker_failed, **kwargs)
        #: Set when the engine cannot start at all (an import or compile error); `serve` exits.
        self.failed = threading.Event()
        self.fatal_error: str | None = None
        self.camera = CameraControl(self)
        self.replays = ReplayControl(self)
        self.selection = Selection(self)
        self.exports = export.Exports(self)
        self.gui = Gui(self, self.config)
        self.uploads = UploadGuard(self.server, lambda text: self.gui.show_message(text, "error")).install().start()
        self.streamer.on_click = lambda event: self.guarded("select", self.selection.clicked, event)
        self.server.on_client_connect(self.camera.connected)
        self.server.on_client_disconnect(self.camera.disconnected)
        self.new_scene(self.config.cell.box, self.config.count)
        if pile is not None:
            self.run.view(pile)
        elif start:
            self.run.start(self.config)
        else:
            self.gui.show_message("Press **Start new pile** to deposit.")
        self._threads = [
            threading.Thread(target=self._publish_loop, name="sdbd-publisher", daemon=True),
            threading.Thread(target=self._analysis_loop, name="sdbd-analyst", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    # ---- shared state ---------------------------------------------------------------------------

    @property
    def url(self) -> str:
        host = "localhost" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

    @property
    def box(self) -> tuple[float, float]:
        """Periods of the cell shown: the opened pile's, else the deposition's."""
        return self.opened.packing.box if self.opened is not None else self.config.cell.box

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def clients(self) -> list:
        return list(self.server.get_clients().values())

    def guarded(self, what: str, action, *args):
        """``action(*args)``; a `ConfigError` or any other exception is shown in the GUI and
        logged instead of reaching viser (None is returned then)."""
        try:
            return action(*args)
        except ConfigError as error:
            self.gui.show_message(str(error), "error")
        except Exception as error:
            log.exception("%s failed", what)
            self.gui.show_message(f"{what} failed: {type(error).__name__}: {error}", "error")
        return None

    def _worker_failed(self, message: str, fatal: bool = False) -> None:
        if fatal:  # no GUI change can help: `serve` reports it on its terminal and exits
            self.fatal_error = message
            self.failed.set()
        self.run.worker_failed(message)

    def replay_hint(self) -> str:
        if self.opened is not None:
            return "No replay: a pile read from a file has no descents to replay."
        return "No replay: trace a particle, or click one in the view."

    def new_scene(self, box: tuple[float, float], particle_count: int) -> None:
        """An empty pile in a cell of periods ``box`` (``lock`` held)."""
        self._scene_id += 1
        self.streamer.clear()
        self.records.clear()
        self.selection.clear()
        self.gui.show_replay_closed(self.replay_hint())
        self.figures = Figures()
        self._analysed = (-1, -1)
        self.particles_shown = 0
        if self.outline is not None:
            self.outline.remove()
        self.outline = CellOutline(self.server, box, 0.25 * min(box))
        self.top = 0.0
        self.streamer.set_colouring(height_scale=0.5 * min(box), particle_count=particle_count, contacts=None)
        self.camera.reset()
        self.show_legend()

    def add_spheres(self, centres: np.ndarray, radii: np.ndarray, particle: np.ndarray) -> None:
        """Append spheres to the streamer; raise the outline, the height colour scale and the
        cameras with the pile (``lock`` held)."""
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
        self.camera.pile_grew(self.top)

    def show_legend(self) -> None:
        shape_radii = self.opened.packing.radii if self.opened is not None else self.config.shape.radii
        radius = float(np.max(shape_radii)) if len(shape_radii) else None
        self.gui.show_legend(legend_html(self.streamer.colouring, radius))

    def status_due(self, force: bool) -> bool:
        """At most four status refreshes a second unless ``force``."""
        now = time.monotonic()
        if not force and now - self._last_status < 0.25:
            return False
        self._last_status = now
        return True

    def refresh_status(self, force: bool = False) -> None:
        self.run.refresh_status(force)

    def publish(self) -> int:
        return self.run.publish()

    # ---- publisher and analyst ------------------------------------------------------------------

    def _publish_loop(self) -> None:
        while not self._stop.wait(self.tick_seconds):
            try:
                self.run.publish()
            except Exception:  # never let the publisher die
                log.exception("publisher tick failed")

    def analyst_wanted(self) -> None:
        """Ask the analyst for fresh figures now."""
        self._analysed = (-1, -1)
        self._analyse_now.set()

    def _analysis_loop(self) -> None:
        wait = self.analysis_interval
        while not self._stop.is_set():
            self._analyse_now.wait(wait)
            self._analyse_now.clear()
            if self._stop.is_set():
                return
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
        centres, radii, particle, _ = self.streamer.arrays()
        figures = compute(Packing(centres, radii, particle, self.box))
        with self.lock:
            if key[0] != self._scene_id:
                return None
            self.figures = figures
            self._analysed = key
            self.gui.show_profile(figures.phi_z, figures.phi, figures.particles)
            counts = figures.contacts_per_particle
            if self.streamer.colouring.mode == "contacts":
                scale = max(6.0, float(np.percentile(counts, 99))) if len(counts) else 6.0
                self.streamer.set_colouring(contacts=counts, contacts_scale=scale)
                self.show_legend()
            else:
                self.streamer.colouring.contacts = counts
        self.streamer.flush()
        self.run.refresh_status(force=True)
        return figures

    # ---- life cycle ---------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the threads and the server."""
        self._stop.set()
        self._analyse_now.set()
        with self.lock:
            self.replays.end(resume=False)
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
