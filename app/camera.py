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
from typing import TYPE_CHECKING

import numpy as np

from .scene import CameraView, frame_pile

if TYPE_CHECKING:  # pragma: no cover
    from .server import App

log = logging.getLogger("sdbd.app")

#: Pixels at the right of the window that viser's control panel covers (``control_width``
#: "medium": 20 em of 16 px, and its margin).
PANEL_PIXELS = 336
#: Margin of the framed pile (a fraction of the half-size): room for the title bar at the top.
TITLEBAR_MARGIN = 0.12
#: Window width assumed before a browser reports its own.
DEFAULT_WIDTH = 1280


def panel_fraction(width: float | None) -> float:
    """Fraction of a window ``width`` pixels wide that the control panel covers."""
    return min(0.45, PANEL_PIXELS / float(width or DEFAULT_WIDTH))
#: (azimuth, elevation) in degrees of the presets; "follow" is the isometric view that follows.
PRESETS = {"top": (0.0, 89.0), "side": (0.0, 4.0), "isometric": (35.0, 22.0), "follow": (35.0, 22.0)}
#: The pile's top must grow by this factor before following cameras are re-framed.
REFRAME_GROWTH = 1.25
#: Scene-unit distance below which a reported camera pose is the one we set.
SAME_POSE = 1e-3


class CameraControl:
    """Camera handling for every connected browser (thread-safe)."""

    def __init__(self, app: App) -> None:
        self.app = app
        self._lock = threading.Lock()
        self._set: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # the pose we last set per client
        self._synced: dict[int, bool] = {}  # the client has reported that pose since
        self._following: dict[int, bool] = {}
        self._preset: dict[int, str] = {}
        self._framed_top = 0.0

    # ---- what to look at ----------------------------------------------------------------------

    def view(self, preset: str, window: tuple[float, float | None], top: float | None = None) -> CameraView:
        """The preset's view of the whole pile in a window of (aspect, width in pixels), the
        pile centred in the part the control panel leaves free."""
        azimuth, elevation = PRESETS[preset]
        top = max(self.app.top if top is None else top, 1.0)
        aspect, width = window
        return frame_pile(self.app.box, top, aspect=aspect, azimuth=azimuth, elevation=elevation,
                          offset=panel_fraction(width), margin=TITLEBAR_MARGIN)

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
            initial = self.app.server.initial_camera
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
            for table in (self._set, self._synced, self._following, self._preset):
                table.pop(client.client_id, None)

    def _camera_moved(self, camera) -> None:
        cid = camera.client.client_id
        with self._lock:
            expected = self._set.get(cid)
            if expected is None:
                return
            position, look_at = expected
            moved = (np.linalg.norm(np.asarray(camera.position) - position) > SAME_POSE * max(1.0, np.linalg.norm(position))
                     or np.linalg.norm(np.asarray(camera.look_at) - look_at) > SAME_POSE * max(1.0, np.linalg.norm(look_at)))
            if not moved:
                self._synced[cid] = True
            elif self._synced.get(cid, False):
                # a pose other than ours, after the client had taken ours: the user moved it
                # (the reports before that are the client's start-up pose and transitions)
                self._following[cid] = False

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
        view = self.view(name, self.window(client))
        with self._lock:
            self._preset[client.client_id] = name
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
        view = self.view(name, self.window(client), top)
        self.move(client, view.position, view.look_at)
        with self._lock:
            self._following[client.client_id] = True

    def frame_all(self) -> None:
        """Frame every browser (a new pile: the column the initial camera shows; a file opened:
        the whole pile)."""
        top = self.app.top if self.app.top > 0 else self._framed_top
        for client in self.app.clients():
            with self._lock:
                self._preset[client.client_id] = "follow"
            self.frame(client, top)

    # ---- the growing pile ---------------------------------------------------------------------

    def reset(self) -> None:
        """A new, empty pile: frame a short column of the new cell for browsers connecting now."""
        self._framed_top = 0.4 * min(self.app.box)
        self.update_initial(self._framed_top)

    def update_initial(self, top: float) -> None:
        """The camera of browsers that connect from now on."""
        view = self.view("isometric", (16 / 10, None), top)
        camera = self.app.server.initial_camera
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
        if self.app.replays.state is not None:
            return
        for client in self.app.clients():
            if self.following(client):
                with self._lock:
                    name = self._preset.get(client.client_id, "follow")
                view = self.view(name if name != "top" else "follow", self.window(client), height)
                self.move(client, view.position, view.look_at)
