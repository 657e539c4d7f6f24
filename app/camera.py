"""The browsers' cameras: the initial view, presets (top, side, isometric, follow), *Frame the
pile*, and following the top of a growing pile until the user moves the camera.

Each browser follows the pile's top (its camera is re-framed when the pile has grown by a
quarter) until its user moves the camera: viser reports every camera change, and a pose that is
not the one this module set last, reported after the browser had taken that one, means the user
moved it. *Frame the pile* and the *Follow*
preset make a camera follow again.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable

import numpy as np

from .framing import PRESETS, TITLEBAR_MARGIN, CameraView, frame_pile, panel_fraction

log = logging.getLogger("sdbd.app")

#: The pile's top must grow by this factor before following cameras are re-framed.
REFRAME_GROWTH = 1.25
#: Scene-unit distance below which a reported camera pose is the one we set.
SAME_POSE = 1e-3


class CameraControl:
    """Camera handling for every connected browser (thread-safe).

    Parameters
    ----------
    initial_camera : the server's camera for browsers that connect later (``server.initial_camera``).
    pile : the `sdbd.app.pile_view.PileView` shown (its cell and top).
    clients : ``() -> list`` of the connected browsers (viser client handles).
    replay_shown : ``() -> bool``: a replay places the cameras itself.
    also_frame : ``() -> (M, 3) array or None``: more points to keep in the framed views (an
        uploaded particle's preview beside the cell).
    """

    def __init__(self, initial_camera, pile, clients: Callable[[], list], replay_shown: Callable[[], bool],
                 also_frame: Callable[[], np.ndarray | None] = lambda: None) -> None:
        self.initial_camera = initial_camera
        self.pile = pile
        self.clients = clients
        self.replay_shown = replay_shown
        self.also_frame = also_frame
        self._lock = threading.Lock()
        self._set: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # the pose we last set per client
        self._synced: dict[int, bool] = {}  # the client has reported that pose since
        self._following: dict[int, bool] = {}
        self._preset: dict[int, str] = {}
        self._saved: dict[int, tuple[np.ndarray, np.ndarray, bool]] = {}  # poses before a replay
        self._window: dict[int, tuple[float, float | None]] = {}  # the window each was framed for
        self._framed_top = 0.0

    # ---- what to look at ----------------------------------------------------------------------

    def view(self, preset: str, window: tuple[float, float | None], top: float | None = None) -> CameraView:
        """The preset's view of the whole pile in a window of (aspect, width in pixels), the
        pile centred in the part the control panel leaves free."""
        azimuth, elevation = PRESETS[preset]
        top = max(self.pile.top if top is None else top, 1.0)
        aspect, width = window
        return frame_pile(self.pile.box, top, aspect=aspect, azimuth=azimuth, elevation=elevation,
                          offset=panel_fraction(width), margin=TITLEBAR_MARGIN, include=self.also_frame())

    @staticmethod
    def window(client) -> tuple[float, float | None]:
        """(aspect, width in pixels) of ``client``'s 3D canvas (a guess until it reports)."""
        try:
            camera = client.camera
            if camera.image_height and camera.image_width:
                return float(camera.image_width) / float(camera.image_height), float(camera.image_width)
        except Exception:
            pass
        return 16 / 10, None

    # ---- connections --------------------------------------------------------------------------

    def connected(self, client) -> None:
        """A new browser: it follows the top; its camera changes tell us when the user moves it."""
        cid = client.client_id
        with self._lock:
            self._following[cid] = True
            self._preset[cid] = "follow"
            initial = self.initial_camera
            self._set[cid] = (np.asarray(initial.position, dtype=np.float64),
                              np.asarray(initial.look_at, dtype=np.float64))
        try:
            client.camera.near = 0.05
            client.camera.far = 20_000.0
            client.camera.on_update(self._camera_moved)
        except Exception:  # the client left again
            log.debug("client %s left during connect", cid)

    def disconnected(self, client) -> None:
        with self._lock:
            for table in (self._set, self._synced, self._following, self._preset, self._saved, self._window):
                table.pop(client.client_id, None)

    def _camera_moved(self, camera) -> None:
        client = camera.client
        cid = client.client_id
        with self._lock:
            expected = self._set.get(cid)
            if expected is None:
                return
            window = self.window(client)
            # a following browser framed for another window shape (the 16:10 one assumed before
            # it reported its size, or a resized window): frame it again for its own
            reframe = (self._following.get(cid, True) and window[1] is not None
                       and self._window.get(cid, (16 / 10, None)) != window and not self.replay_shown())
            position, look_at = expected
            moved = (np.linalg.norm(np.asarray(camera.position) - position) > SAME_POSE * max(1.0, np.linalg.norm(position))
                     or np.linalg.norm(np.asarray(camera.look_at) - look_at) > SAME_POSE * max(1.0, np.linalg.norm(look_at)))
            if not moved:
                self._synced[cid] = True
            elif self._synced.get(cid, False):
                # a pose other than ours, after the client had taken ours: the user moved it
                # (the reports before that are the client's start-up pose and transitions)
                self._following[cid] = False
                reframe = False
        if reframe:
            self.frame(client, self._framed_top or None)

    def following(self, client) -> bool:
        with self._lock:
            return self._following.get(client.client_id, True)

    # ---- moving -------------------------------------------------------------------------------

    def move(self, client, position, look_at) -> None:
        """Put ``client``'s camera at ``position`` looking at ``look_at`` (scene units)."""
        position = np.asarray(position, dtype=np.float64)
        look_at = np.asarray(look_at, dtype=np.float64)
        with self._lock:
            self._set[client.client_id] = (position, look_at)
            self._synced[client.client_id] = False
        try:
            with client.atomic():
                client.camera.up_direction = (0.0, 0.0, 1.0)
                client.camera.position = tuple(position)
                client.camera.look_at = tuple(look_at)
        except Exception:  # a client that just left
            log.debug("camera move skipped", exc_info=True)

    def preset(self, client, name: str) -> None:
        """Move ``client``'s camera to a preset; "follow" (like *Frame the pile*) also follows
        the top again."""
        if client is None:
            return
        window = self.window(client)
        view = self.view(name, window)
        with self._lock:
            self._preset[client.client_id] = name
            self._window[client.client_id] = window
        self.move(client, view.position, view.look_at)
        with self._lock:
            self._following[client.client_id] = name == "follow"

    def frame(self, client, top: float | None = None) -> None:
        """Frame the whole pile (or the cell up to ``top``) from the client's current preset and
        follow its top again."""
        if client is None:
            return
        with self._lock:
            name = self._preset.get(client.client_id, "follow")
        window = self.window(client)
        view = self.view(name, window, top)
        with self._lock:
            self._window[client.client_id] = window
        self.move(client, view.position, view.look_at)
        with self._lock:
            self._following[client.client_id] = True

    def frame_all(self) -> None:
        """Frame every browser (a new pile: the column the initial camera shows; a file opened:
        the whole pile)."""
        top = self.pile.top if self.pile.top > 0 else self._framed_top
        for client in self.clients():
            with self._lock:
                self._preset[client.client_id] = "follow"
            self.frame(client, top)

    # ---- the growing pile ---------------------------------------------------------------------

    def reset(self) -> None:
        """A new, empty pile: frame a short column of the new cell for browsers connecting now."""
        self._framed_top = 0.4 * min(self.pile.box)
        self.update_initial(self._framed_top)

    def update_initial(self, top: float) -> None:
        """The camera of browsers that connect from now on."""
        view = self.view("isometric", (16 / 10, None), top)
        camera = self.initial_camera
        camera.near, camera.far = 0.05, 20_000.0
        camera.up = (0.0, 0.0, 1.0)
        camera.position = view.position
        camera.look_at = view.look_at
        camera.fov = view.fov

    def pile_grew(self, top: float, final: bool = False) -> None:
        """Keep the pile in the following browsers' views (and the initial camera's): when its
        top passes the height framed, frame `REFRAME_GROWTH` times its height (room to grow);
        ``final`` (the pile is done) frames its exact height. Not during a replay (it places the
        camera)."""
        if final:
            if math.isclose(top, self._framed_top) or top <= 0:
                return
            height = top
        else:
            if top <= self._framed_top:
                return
            height = REFRAME_GROWTH * top
        self._framed_top = height
        self.update_initial(height)
        if self.replay_shown():
            return
        for client in self.clients():
            if self.following(client):
                with self._lock:
                    name = self._preset.get(client.client_id, "follow")
                window = self.window(client)
                view = self.view(name if name != "top" else "follow", window, height)
                with self._lock:
                    self._window[client.client_id] = window
                self.move(client, view.position, view.look_at)

    # ---- around a replay ----------------------------------------------------------------------

    def remember(self) -> None:
        """Keep every browser's pose (a replay is about to move the cameras); a second call
        before `restore` keeps the first poses."""
        for client in self.clients():
            with self._lock:
                if client.client_id in self._saved:
                    continue
                try:
                    pose = (np.asarray(client.camera.position, dtype=np.float64),
                            np.asarray(client.camera.look_at, dtype=np.float64))
                except Exception:  # a client that just left
                    continue
                self._saved[client.client_id] = (*pose, self._following.get(client.client_id, True))

    def restore(self) -> None:
        """Put every browser's camera back where `remember` found it (a replay closed)."""
        with self._lock:
            saved, self._saved = self._saved, {}
        for client in self.clients():
            pose = saved.get(client.client_id)
            if pose is None:
                continue
            position, look_at, following = pose
            self.move(client, position, look_at)
            with self._lock:
                self._following[client.client_id] = following
