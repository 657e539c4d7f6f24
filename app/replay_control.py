"""The descent replay in the app: trace a particle, step, seek, play, follow it with the camera,
close; and what a timeline position means in words (`moment`).

Timeline position ``k`` (a whole number) is the particle *after event k* (0: as dropped);
``k + t`` with 0 < t < 1 is *during event k + 1*. The slider shows whole positions, playback
moves through the fractions. The pile is hidden while a replay is shown and the pile near the
particle's path is drawn ghosted around it (`sdbd.app.replay_scene.ReplayScene`), so the particle stays
visible; the *Pile* setting can show the whole pile ghosted or solid instead.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sdbd import ConfigError
from sdbd.trace import GROUND

from .framing import UNIT, frame_points, panel_fraction
from .replay import Replay
from .replay_scene import Moment, ReplayScene
from .worker import RUNNING, STARTING

log = logging.getLogger("sdbd.app")

#: How far the pile is blended towards grey in the "solid" pile mode.
REPLAY_DIM = 0.6
#: Opacity of the whole pile in the "ghost" pile mode.
WHOLE_PILE_OPACITY = 0.25


def moment(replay: Replay, position: float) -> tuple[str, Moment]:
    """The words (markdown) and the highlights of timeline ``position`` (see the module)."""
    n = replay.n_events
    position = min(max(float(position), 0.0), float(n))
    k = math.floor(position)
    during = position > k and k < n

    def rotation_axis(i: int):
        if not 0 <= i < n:
            return None
        motion = replay.motion(i)
        if motion.is_fall:
            return None
        direction = np.asarray(motion.axis, dtype=np.float64)
        return np.asarray(motion.point, dtype=np.float64), direction / np.linalg.norm(direction)

    if during:
        pairs = replay.contacts_before(k)
        hit = replay.hit(k)
        head = f"**during event {k + 1} of {n}**: {replay.describe(k)}"
        label = f"during event {k + 1}/{n}: {replay.describe(k)}"
        axis = rotation_axis(k)
        words = head
    else:
        pairs = replay.contacts_after(k)
        hit = replay.hit(k - 1) if k > 0 else None
        axis = rotation_axis(k)  # the coming rotation's axis
        if k == 0:
            head = f"**before event 1 of {n}**: as dropped"
            label = "dropped"
        elif k == n:
            head = (f"**after event {n} of {n}: settled**, "
                    f"{replay.trace.settled.status_name}; last: {replay.describe(n - 1)}")
            label = f"settled after {n} events: {replay.trace.settled.status_name}"
        else:
            head = f"**after event {k} of {n}**: {replay.describe(k - 1)}"
            label = f"after event {k}/{n}: {replay.describe(k - 1)}"
        words = head if k >= n else f"{head}\n\nnext, event {k + 1}: {replay.describe(k)}"
        if axis is not None:
            words += " (axis drawn in green)"
    cm = replay.pose_at(position).centre
    words += f"\n\ncentre of mass at height {cm[2]:.1f}"
    pile = tuple(p for _, p in pairs if p >= 0)
    own = tuple(d for d, _ in pairs)
    hit = hit if hit is not None and hit != GROUND and hit >= 0 else None
    return words, Moment(label=label, pile_contacts=pile, own_contacts=own, hit=hit, axis=axis)


@dataclass
class ReplayState:
    """One replay being shown."""

    replay: Replay
    scene: ReplayScene
    pile_centres: np.ndarray
    pile_radii: np.ndarray
    pile_particle: np.ndarray
    was_running: bool
    position: float = 0.0
    playing: bool = False
    stop: threading.Event = field(default_factory=threading.Event)


class ReplayControl:
    """Traces and shows descents; ``state`` is the replay shown, or None.

    Parameters
    ----------
    worker : the engine thread (`sdbd.app.worker.Worker`): paused to trace, resumed after.
    pile : the `sdbd.app.pile_view.PileView` shown (the cell, its spheres).
    server : where the replay is drawn (a viser server: its scene and ``atomic``).
    gui : the panels (replay controls and texts, ``pile_mode``, ``replay_timing``, ...).
    camera : the `sdbd.app.camera.CameraControl` (moves, remembers and restores the cameras).
    lock : the app's lock.
    guard : ``(what, action, *args)``: runs ``action`` and shows an error instead of raising.
    hide_selection : removes the selected particle's highlight (the replay shows it).
    on_change : called after a replay was shown or closed (the status line says so).
    stopping : ``() -> bool``: the app is closing (playback stops).
    """

    def __init__(self, *, worker, pile, server, gui, camera, lock, guard: Callable,
                 hide_selection: Callable[[], None], on_change: Callable[[], None],
                 stopping: Callable[[], bool]) -> None:
        self.worker = worker
        self.pile = pile
        self.server = server
        self.gui = gui
        self.camera = camera
        self.lock = lock
        self._guard = guard
        self._hide_selection = hide_selection
        self._on_change = on_change
        self._stopping = stopping
        self.state: ReplayState | None = None
        self._camera_cm: dict[int, np.ndarray] = {}  # last cm each following camera was moved to

    # ---- tracing -------------------------------------------------------------------------------

    def trace_next(self, client=None) -> Replay | None:
        """Pause, re-simulate the next particle with every event, and show its descent."""
        return self._guard("trace the next particle", self._traced, None, client)

    def trace_particle(self, index, client=None) -> Replay | None:
        """Pause, re-simulate particle ``index`` on the pile it found, and show its descent."""
        if isinstance(index, float) and index.is_integer():
            index = int(index)
        if not isinstance(index, int) or isinstance(index, bool):
            self._tell(f"Not replayed: {ConfigError('particle', index, 'a whole number')}", client)
            return None
        return self._guard("trace this particle", self._traced, index, client)

    def _traced(self, index: int | None, client) -> Replay | None:
        try:
            return self._trace(index, client)
        except ConfigError as error:  # e.g. a particle not deposited yet: said where one looks
            self._tell(f"Not replayed: {error}", client)
            return None

    def _tell(self, text: str, client, kind: str = "error") -> None:
        """Say why nothing is replayed: in the replay panel, the status line and a toast."""
        gui = self.gui
        gui.show_replay_text(("⚠️ " if kind == "error" else "") + text)
        gui.show_message(text, kind)
        gui.notify(client, "Descent replay", text, kind)

    def _trace(self, index: int | None, client) -> Replay | None:
        pile = self.pile
        with self.lock:
            if pile.opened is not None:
                self._tell(
                    f"Not replayed: **{pile.opened.name}** was read from a file and has no descents to "
                    "replay (the engine replays only particles it deposited); press **Start new pile** "
                    "to deposit a pile.", client)
                return None
            worker = self.worker
            status = worker.status()
            was_running = self.state.was_running if self.state is not None else status.state in (RUNNING, STARTING)

            def trace(deposition):
                if index is None:
                    if deposition.done:
                        return None
                    result = deposition.trace_next()
                    keep = slice(None)
                else:
                    result = deposition.trace_particle(index)
                    keep = deposition.pile.particle < index
                pile = deposition.pile
                return result, pile.centres[keep].copy(), pile.radii[keep].copy(), pile.particle[keep].copy()

            worker.pause()
            try:
                found = worker.with_deposition(trace)
            except RuntimeError as error:  # no pile yet
                self._tell(f"Not replayed: {error}.", client)
                return None
            except Exception:  # the engine's message (a ConfigError) reaches the GUI
                if was_running:
                    worker.resume()
                raise
            if found is None:
                if was_running:
                    worker.resume()
                count = pile.config.count
                self._tell(
                    f"Not replayed: the pile is finished (all {count:,} particles deposited), so there "
                    f"is no next particle. Trace an earlier one: enter 0 to {count - 1:,} in "
                    "**Particle #** and press **Trace this particle**, or click a particle in the view.",
                    client)
                return None
            trace_result, centres, radii, particle = found
            self._end(resume=False)
            self._hide_selection()
            replay = Replay(trace_result, pile.config.cell.box)
            mode = self.gui.pile_mode()
            scene = ReplayScene(self.server, replay, centres, radii, near=mode == "near")
            self.state = ReplayState(replay, scene, centres, radii, particle, was_running)
            self._show_pile(mode)
            self.gui.show_replay_started(replay.n_events, replay.cm_heights())
            self._camera_cm.clear()
            self._show(0.0)
            self.gui.show_message(f"Replay of {replay.summary()}. Press **Resume** or **Close replay** to go on.")
        pile.streamer.flush()
        self._focus(replay)
        self.gui.reveal_replay(self.camera.clients())
        self._on_change()
        return replay

    def _show_pile(self, mode: str) -> None:
        """The app's pile during the replay: hidden ("near": the replay draws the pile near the
        path), ghosted ("ghost") or dimmed ("solid"); always as the traced particle found it."""
        streamer, state = self.pile.streamer, self.state
        streamer.show_prefix(0 if mode == "near" else len(state.pile_radii))
        streamer.set_opacity(WHOLE_PILE_OPACITY if mode == "ghost" else None)
        streamer.set_dimmed(REPLAY_DIM if mode == "solid" else 0.0)

    def set_pile_mode(self, mode: str) -> None:
        """Change how the pile is drawn during the replay shown (rebuilds its scene nodes)."""
        with self.lock:
            state = self.state
            if state is None:
                return
            state.scene.remove()
            state.scene = ReplayScene(self.server, state.replay, state.pile_centres, state.pile_radii,
                                      near=mode == "near")
            self._show_pile(mode)
            self._show(state.position, move_slider=False)
        self.pile.streamer.flush()

    # ---- showing -------------------------------------------------------------------------------

    def _focus(self, replay: Replay) -> None:
        """Move every browser's camera to see the traced particle's whole path (it is dropped
        just above the pile); from there the camera follows the particle if asked."""
        points = np.concatenate([replay.spheres_at(0), replay.spheres_at(replay.n_events)])
        size = float(np.ptp(points, axis=0).max()) + 2 * float(replay.radii.max())
        extent = self.state.scene.extent if self.state is not None else size
        self.camera.remember()
        for client in self.camera.clients():
            aspect, width = self.camera.window(client)
            view = frame_points(points, distance=max(2.5 * size, 12.0 * extent, 600.0), aspect=aspect,
                                offset=panel_fraction(width))
            self.camera.move(client, view.position, view.look_at)

    def _show(self, position: float, move_slider: bool = True) -> None:
        state = self.state
        if state is None:
            return
        replay = state.replay
        position = min(max(position, 0.0), float(replay.n_events))
        state.position = position
        words, now = moment(replay, position)
        state.scene.show(position, now)
        self.gui.show_replay_text(f"**{replay.summary()}**\n\n{words}")
        if move_slider:
            self.gui.show_replay_position(math.floor(position))
        if self.gui.follow_particle():
            self._follow(replay, position)

    def _follow(self, replay: Replay, position: float) -> None:
        """Move each camera by the particle's displacement since the last frame (keeps the
        user's angle and distance)."""
        cm = self.state.scene.drawn_centre(position)
        for client in self.camera.clients():
            last = self._camera_cm.get(client.client_id)
            self._camera_cm[client.client_id] = cm
            if last is None:
                continue
            shift = (cm - last) * UNIT
            if not np.any(np.abs(shift) > 1e-9):
                continue
            try:
                self.camera.move(client, np.asarray(client.camera.position) + shift,
                                     np.asarray(client.camera.look_at) + shift)
            except Exception:  # a client that just left
                log.debug("camera follow skipped", exc_info=True)

    def refresh(self) -> None:
        with self.lock:
            if self.state is not None:
                self._camera_cm.clear()
                self._show(self.state.position, move_slider=False)

    def seek(self, value) -> None:
        with self.lock:
            if self.state is not None:
                self._show(float(value), move_slider=False)

    def step(self, direction: int) -> None:
        with self.lock:
            if self.state is None:
                return
            position = self.state.position
            target = math.floor(position) + 1 if direction > 0 else math.ceil(position) - 1
            self._show(float(target))

    def play(self, playing: bool) -> None:
        with self.lock:
            state = self.state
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

    def _play(self, state: ReplayState) -> None:
        try:
            while not state.stop.is_set() and not self._stopping():
                fps, per_event = self.gui.replay_timing()
                t0 = time.monotonic()
                with self.lock:
                    if self.state is not state:
                        return
                    position = min(state.position + 1.0 / per_event, float(state.replay.n_events))
                    self._show(position)
                    if position >= state.replay.n_events:
                        break
                state.stop.wait(max(0.0, 1.0 / fps - (time.monotonic() - t0)))
        except Exception:
            log.exception("replay playback failed")
        finally:
            state.playing = False
            if self.state is state:
                self.gui.show_replay_stopped()

    # ---- closing -------------------------------------------------------------------------------

    def close(self) -> None:
        with self.lock:
            self._end(resume=True)
        self.pile.streamer.flush()
        self._on_change()

    def end(self, resume: bool = False) -> None:
        """Close the replay shown, if any (the lock held); resume the run when asked and it
        ran before the trace."""
        self._end(resume)

    def _end(self, resume: bool) -> None:
        state = self.state
        if state is None:
            return
        state.stop.set()
        self.state = None
        state.scene.remove()
        streamer = self.pile.streamer
        streamer.show_prefix(None)
        streamer.set_opacity(None)
        streamer.set_dimmed(0.0)
        self.gui.show_replay_closed(self.hint())
        self.camera.restore()
        if resume and state.was_running:
            self.worker.resume()

    def hint(self) -> str:
        """What the replay panel says when no replay is shown."""
        if self.pile.opened is not None:
            return "No replay: a pile read from a file has no descents to replay."
        return "No replay: trace a particle, or click one in the view."
