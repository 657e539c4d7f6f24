"""The app's controllers without a server or a browser: each gets its collaborators explicitly,
here the stand-ins of `tests.fakes` (a recording scene, GUI and clients) and the real engine
thread."""

from __future__ import annotations

import threading
import types

import numpy as np
import pytest

from sdbd.app.camera import CameraControl
from sdbd.app.export import Exports
from sdbd.app.pile_view import PileView
from sdbd.app.replay_control import ReplayControl
from sdbd.app.run import RunControl
from sdbd.app.scene import CellOutline, ParticlePreview, SphereStreamer, fixed_streamer
from sdbd.app.selection import SELECTED_DIM, Selection
from sdbd.app.settings import RunSettings
from sdbd.app.upload_files import UploadFolder
from sdbd.app.worker import DONE, Worker

from .fakes import FakeClient, FakeServer, Recorder
from .waiting import wait_for


def pile_view(server, settings: RunSettings) -> PileView:
    streamer = SphereStreamer(server, "/pile", 64)
    return PileView(streamer, fixed_streamer(server, chunk_size=64), lambda box, height: CellOutline(server, box, height), lambda html: None,
                    settings=settings, config=settings.config())


@pytest.fixture
def parts(warm_numba):
    """A run controller on a recording GUI, the real worker, a pile of spiky n = 2 particles."""
    server = FakeServer()
    settings = RunSettings(n="2", count="6", cell="900")
    pile = pile_view(server, settings)
    gui = Recorder(read_settings=lambda: parts.next_settings)
    replays = types.SimpleNamespace(state=None, end=lambda resume=False: None)
    worker = Worker()
    uploads = UploadFolder()
    run = RunControl(worker=worker, pile=pile, gui=gui, camera=Recorder(), replays=replays,
                     preview=ParticlePreview(server), uploads=uploads, lock=threading.RLock(),
                     clients=lambda: [])
    parts = types.SimpleNamespace(server=server, pile=pile, gui=gui, worker=worker, run=run,
                                  next_settings=settings)
    yield parts
    worker.stop()
    uploads.close()


def test_run_control_starts_the_page_settings_and_refuses_a_bad_one(parts):
    run, gui = parts.run, parts.gui
    parts.next_settings = RunSettings(n="2", count="0", cell="900")
    assert not run.start_from_gui()
    (message, kind), = gui.said("show_message")
    assert "Not started" in message and "count" in message and kind == "error"
    assert parts.worker.run_id == 0  # nothing started

    parts.next_settings = RunSettings(n="2", count="6", cell="900", seed="4")
    assert run.start_from_gui()
    assert parts.worker.config.seed == 4 and parts.worker.config.count == 6
    wait_for(lambda: parts.worker.status().state == DONE, timeout=120)
    wait_for(lambda: run.publish() == 0 and parts.pile.particles_shown == 6)
    assert parts.pile.streamer.count == 6 * 7
    assert parts.server.scene.shown("/pile/chunk_")  # the spheres reached the scene
    # the status line is refreshed at most STATUS_RATE times a second: the next publish says done
    wait_for(lambda: run.publish() == 0 and any("done" in text for text, *_ in gui.said("show_status")))


def test_run_control_keeps_an_uploaded_cluster_and_previews_it(parts):
    parts.run.load_custom_shape("../x y/dimer.txt", b"0 0 0 30\n60 0 0 30\n")
    (kept, *_), = parts.gui.said("set_particle_file")
    assert kept.name == "x_y_dimer.txt" or kept.name == "dimer.txt"
    assert kept.path.read_bytes() == b"0 0 0 30\n60 0 0 30\n"
    spheres = parts.server.scene.shown("/preview/sphere_")
    assert len(spheres) == 2 and parts.server.scene.shown("/preview/frame")
    parts.run.load_custom_shape("bad.txt", b"0 0 0\n")
    message, kind = parts.gui.said("show_message")[-1]
    assert kind == "error" and "bad.txt line 1" in message and str(parts.run.uploads.folder) not in message


def test_camera_presets_and_a_replay_restores_the_pose():
    pile = types.SimpleNamespace(box=(3000.0, 3000.0), top=2000.0)
    client = FakeClient()
    camera = CameraControl(FakeServer().initial_camera, pile, lambda: [client], replay_shown=lambda: False)
    camera.connected(client)
    camera.preset(client, "top")
    top_view = camera.view("top", camera.window(client))
    np.testing.assert_allclose(client.camera.position, top_view.position)
    assert not camera.following(client)
    camera.remember()
    camera.move(client, (9.0, 9.0, 9.0), (1.0, 1.0, 1.0))  # a replay looks elsewhere
    camera.restore()
    np.testing.assert_allclose(client.camera.position, top_view.position)
    np.testing.assert_allclose(client.camera.look_at, top_view.look_at)


def in_view(view, points, aspect: float, unit: float = 1 / 60) -> np.ndarray:
    """Whether each point (engine units) lies in the camera's field of view (OpenCV convention:
    +z forward, +x right, +y down)."""
    w, x, y, z = view.wxyz
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    local = (np.asarray(points) * unit - view.position) @ rotation  # camera frame
    half = np.tan(view.fov / 2)
    return (local[:, 2] > 0) & (np.abs(local[:, 0] / local[:, 2]) <= half * aspect * (1 + 1e-9)) \
        & (np.abs(local[:, 1] / local[:, 2]) <= half * (1 + 1e-9))


def test_framed_views_keep_a_preview_in_view():
    pile = types.SimpleNamespace(box=(3000.0, 3000.0), top=3000.0)
    preview = np.array([[x, y, z] for x in (-800.0, -100.0) for y in (-800.0, -100.0) for z in (0.0, 600.0)])
    cell = np.array([[x, y, z] for x in (0.0, 3000.0) for y in (0.0, 3000.0) for z in (0.0, 3000.0)])
    for preset in ("top", "side", "isometric"):
        plain = CameraControl(FakeServer().initial_camera, pile, list, lambda: False).view(preset, (1.6, 1280))
        framed = CameraControl(FakeServer().initial_camera, pile, list, lambda: False,
                               also_frame=lambda: preview).view(preset, (1.6, 1280))
        assert in_view(framed, preview, 1.6).all() and in_view(framed, cell, 1.6).all(), preset
        if preset == "side":
            assert not in_view(plain, preview, 1.6).all()  # framing the cell alone misses it


def test_selection_highlights_every_sphere_of_the_particle():
    server = FakeServer()
    pile = pile_view(server, RunSettings(count="5"))
    centres = np.array([[100.0, 100.0, 30.0], [160.0, 100.0, 30.0], [1000.0, 1000.0, 30.0], [220.0, 100.0, 30.0]])
    pile.add_spheres(centres, np.full(4, 30.0), np.array([0, 1, 2, 1]))
    gui, replayed = Recorder(), []
    selection = Selection(pile, server.scene, gui, replay=lambda index, client: replayed.append(index))
    assert selection.select(1) == 1
    marker = server.scene.shown("/selected")["/selected"]
    assert len(marker.batched_positions) == 2  # both spheres of particle 1
    assert pile.streamer._dim == SELECTED_DIM  # the rest of the pile dimmed meanwhile
    (text, replayable), = gui.said("show_selection")
    assert "particle 1" in text and replayable
    selection.replay(None)
    assert replayed == [1]
    selection.clear()
    assert not server.scene.shown("/selected") and pile.streamer._dim == 0.0


def test_replay_control_traces_shows_and_closes_without_a_server(warm_numba):
    server = FakeServer()
    settings = RunSettings(n="2", count="8", cell="900", seed="3")
    pile = pile_view(server, settings)
    worker = Worker()
    worker.start(pile.config)
    wait_for(lambda: worker.status().state == DONE, timeout=120)
    client = FakeClient()
    camera = CameraControl(server.initial_camera, pile, lambda: [client], replay_shown=lambda: True)
    camera.connected(client)
    before = client.camera.position.copy()
    gui = Recorder(pile_mode=lambda: "near", follow_particle=lambda: False, replay_timing=lambda: (60.0, 2))
    replays = ReplayControl(worker=worker, pile=pile, server=server, gui=gui, camera=camera,
                            lock=threading.RLock(), guard=lambda what, action, *args: action(*args),
                            hide_selection=lambda: None, on_change=lambda: None, stopping=lambda: False)
    replay = replays.trace_particle(5, client)
    assert replay is not None and replay.trace.settled.index == 5
    assert server.scene.shown("/replay/particle")
    assert gui.said("show_replay_started")[0][0] == replay.n_events
    assert not np.allclose(client.camera.position, before)  # the camera looks at the particle
    replays.close()
    assert not server.scene.shown("/replay/")
    np.testing.assert_allclose(client.camera.position, before)  # and back where it was
    worker.stop()


def test_downloads_are_named_by_the_pile_parameters():
    server = FakeServer()
    pile = pile_view(server, RunSettings(count="40", seed="7", dphi="0.02"))
    exports = Exports(pile, Worker(), Recorder(), lambda: None)
    pile.particles_shown = 40
    assert exports.download_stem() == "spiky-n3-dphi0.02-seed7-40"
    pile.particles_shown = 12
    assert exports.download_stem() == "spiky-n3-dphi0.02-seed7-40-at12"
