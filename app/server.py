"""The sdbd web app: start-up and wiring of worker, scene, GUI and controllers; ``serve``.

`App` is the wiring only: it makes the viser server, the pile shown (`sdbd.app.pile_view.PileView`),
the engine thread (`sdbd.app.worker.Worker`) and one controller per concern, each given its
collaborators explicitly:

- ``run`` (`sdbd.app.run.RunControl`): start, pause, resume, reset, a pile read from a file,
  uploads, the status panel, and the publisher (settled particles into the scene);
- ``analyst`` (`sdbd.app.analyst.Analyst`): the figures of the pile shown, in a thread;
- ``camera`` (`sdbd.app.camera.CameraControl`): presets, framing, following the pile's top;
- ``replays`` (`sdbd.app.replay_control.ReplayControl`): descent replays;
- ``selection`` (`sdbd.app.selection.Selection`): the particle clicked in the view;
- ``exports`` (`sdbd.app.export.Exports`): one-click downloads.

GUI callbacks (viser's thread pool) call the controllers, which take ``App.lock``; an exception
is logged and shown in the GUI (`App.guarded`) instead of reaching viser.
"""

from __future__ import annotations

import contextlib
import io
import logging
import signal
import sys
import threading

from sdbd import ConfigError

from . import export
from .analyst import Analyst
from .camera import CameraControl
from .gui import Actions, Gui, run_javascript
from .pile_view import OpenedPile, PileView
from .replay_control import ReplayControl
from .run import RunControl
from .scene import DEFAULT_CHUNK, CellOutline, ParticlePreview, SphereStreamer, fixed_streamer
from .selection import Selection
from .settings import RunSettings
from .upload_files import UploadFolder
from .upload_guard import UploadGuard
from .worker import DONE, Worker

log = logging.getLogger("sdbd.app")

#: The default pile: the reference's 4 000 spiky particles in its 3000 x 3000 cell, about as
#: tall as wide (H ≈ 3 900), 52 000 spheres: a laptop's browser shows it smoothly.
DEFAULT_COUNT = 4_000


@contextlib.contextmanager
def _quiet():
    """Silence viser's start-up banner (printed to stdout)."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


class App:
    """The running web app.

    Parameters
    ----------
    settings : RunSettings, optional
        The first pile (default: spiky n = 3, 4 000 particles, the 3000 x 3000 cell, seed 1).
    host, port : where to listen (port 0: a free port).
    start : begin depositing at once.
    pile : OpenedPile, optional
        Show this finished pile instead of depositing (``settings`` then fill the GUI's fields).
    """

    def __init__(
        self,
        settings: RunSettings | None = None,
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

        settings = settings or RunSettings(count=str(DEFAULT_COUNT))
        config = settings.config()  # a bad setting is the caller's ConfigError, before a server starts
        if port == 0:
            port = export.free_port(host if host not in ("0.0.0.0", "") else "127.0.0.1")
        self.lock = threading.RLock()
        self._stop = threading.Event()
        with (_quiet() if quiet else contextlib.nullcontext()):
            self.server = server = viser.ViserServer(host=host, port=port, label="sdbd", verbose=not quiet)
        self.host, self.port = host, server.get_port()
        # no shadows, no environment map: ten times cheaper in software WebGL, and the live view
        # then looks like the exported screenshots
        export.configure_for_export(server)
        self.uploads = UploadFolder()
        self.gui = gui = Gui(server, settings, self.uploads.name_of)
        self.streamer = SphereStreamer(server, "/pile", chunk_size, script=lambda source: run_javascript(server, source))
        self.pile = pile_view = PileView(
            self.streamer, fixed_streamer(server, chunk_size=chunk_size), lambda box, height: CellOutline(server, box, height), gui.show_legend,
            settings=settings, config=config)
        self.preview = ParticlePreview(server)  # an uploaded particle, until a pile starts
        kwargs = {} if deposition_factory is None else {"deposition_factory": deposition_factory}
        self.worker = Worker(on_error=self._worker_failed, **kwargs)
        #: Set when the engine cannot start at all (an import or compile error); `serve` exits.
        self.failed = threading.Event()
        self.fatal_error: str | None = None
        self.camera = CameraControl(server.initial_camera, pile_view, self.clients,
                                    replay_shown=lambda: self.replays.state is not None,
                                    also_frame=self.preview.corners)
        self.selection = Selection(pile_view, server.scene, gui,
                                   replay=lambda index, client: self.replays.trace_particle(index, client))
        self.replays = ReplayControl(
            worker=self.worker, pile=pile_view, server=server, gui=gui, camera=self.camera,
            lock=self.lock, guard=self.guarded, hide_selection=self.selection.hide_highlight,
            on_change=lambda: self.run.refresh_status(force=True), stopping=self._stop.is_set)
        self.run = RunControl(worker=self.worker, pile=pile_view, gui=gui, camera=self.camera,
                              replays=self.replays, preview=self.preview, uploads=self.uploads,
                              lock=self.lock, clients=self.clients)
        self.analyst = Analyst(pile_view, gui.show_profile, lambda: self.run.refresh_status(force=True),
                               self.lock, analysis_interval)
        self.exports = export.Exports(pile_view, self.worker, gui, lambda: self.replays.state,
                                      self.uploads.name_of)
        gui.connect(Actions(self.run, self.camera, self.replays, self.selection, self.exports, self.guarded))
        pile_view.on_new_scene += [self.selection.clear, self._replay_closed, self.camera.reset]
        pile_view.on_growth.append(self.camera.pile_grew)
        self.upload_guard = UploadGuard(server, lambda text: gui.show_message(text, "error")).install().start()
        # a click anywhere in the view picks the first sphere under the pointer (meshes and the
        # sphere points alike: the pick is the server's, over the spheres shown)
        server.scene.on_click()(lambda event: self.guarded("select", self.selection.clicked, event))
        server.on_client_connect(self.camera.connected)
        server.on_client_disconnect(self.camera.disconnected)
        pile_view.new_scene(config.cell.box, config.count)
        if pile is not None:
            self.run.view(pile)
        elif start:
            self.run.start(settings, config)
        else:
            gui.show_message("Press **Start new pile** to deposit.")
        self.run.start_publishing(float(tick))
        self.analyst.start()

    # ---- wiring helpers -------------------------------------------------------------------------

    @property
    def url(self) -> str:
        host = "localhost" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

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

    def _replay_closed(self) -> None:
        self.gui.show_replay_closed(self.replays.hint())

    def _worker_failed(self, message: str, fatal: bool = False) -> None:
        if fatal:  # no GUI change can help: `serve` reports it on its terminal and exits
            self.fatal_error = message
            self.failed.set()
        self.run.worker_failed(message)

    # ---- life cycle ---------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the threads and the server."""
        self._stop.set()
        self.analyst.stop()
        self.run.stop_publishing()
        with self.lock:
            self.replays.end(resume=False)
            self.worker.stop()
        self.upload_guard.close()
        with _quiet():
            self.server.stop()
        self.uploads.close()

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


def serve(host: str = "127.0.0.1", port: int = 8080, settings: RunSettings | None = None,
          pile: OpenedPile | None = None) -> int:
    """Run the app until interrupted (Ctrl-C); with ``pile``, show it instead of depositing.

    Returns 0 when stopped, 1 when the engine cannot start at all (the cause on stderr).
    """
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    app = App(settings, host=host, port=port, quiet=True, pile=pile)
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
