"""The app's server: page served, GUI settings restart the pile, bad values change nothing,
reset during a run is safe, an engine error is shown and the server keeps running, a pile file
or a positions file is shown instead of a deposition.

GUI callbacks are triggered the way viser does it for a browser: by assigning the handles'
values (a button's ``value = True`` is a click).
"""

from __future__ import annotations

import io
import json
import time
import urllib.request

import numpy as np
import pytest

from sdbd.app.cli import build_parser, pile_from_args, settings_from_args
from sdbd.app.framing import UNIT
from sdbd.app.server import App
from sdbd.app.settings import RunSettings
from sdbd.app.worker import DONE, ERROR, PAUSED, RUNNING, STOPPED
from sdbd.config import Config
from sdbd.deposition import Deposition
from sdbd.errors import ConfigError
from sdbd.packing import Packing
from sdbd.packing_files import save_pile, write_positions
from sdbd.shape_library import spiky

from .waiting import wait_for


def small(count: int = 40, **changes) -> RunSettings:
    """Spiky n = 3 particles in the 3000 x 3000 cell, seed 1."""
    return RunSettings(count=str(count), **changes)


@pytest.fixture
def app(warm_numba):  # compiled kernels first: the cache is keyed on the engine's sources
    app = App(small(), port=0, quiet=True, tick=0.05, analysis_interval=0.3)
    yield app
    app.close()


def click(button) -> None:
    button.value = True


def upload(button, name: str, content: bytes) -> None:
    """An upload as viser's file-transfer handler delivers it: the value set, then the callbacks
    (viser refuses a server-side assignment of an upload button's value)."""
    from viser import GuiEvent, UploadedFile

    button._impl.value = UploadedFile(name, content)
    for callback in button._impl.update_cb:
        callback(GuiEvent(None, None, button))


@pytest.fixture(scope="module")
def positions_file(tmp_path_factory):
    """A positions file of 30 spiky n = 3 particles (13 spheres each)."""
    deposition = Deposition(Config(shape=spiky(3), count=30))
    deposition.run()
    path = tmp_path_factory.mktemp("piles") / "spiky30.txt"
    write_positions(path, deposition.packing())
    return path


def file_packing(path, per_particle: int = 13) -> Packing:
    """The packing of a positions file, read with numpy only, in the 3000 x 3000 cell."""
    data = np.loadtxt(path, ndmin=2)
    return Packing.uniform(data[:, :3], data[:, 3], (3000.0, 3000.0), per_particle=per_particle)


def streamed(app) -> tuple[np.ndarray, np.ndarray]:
    """Centres and radii (engine units) of the instances the streamer sent to the scene."""
    handles = [chunk.handles[0] for chunk in app.streamer._chunks]
    centres = np.concatenate([h.batched_positions for h in handles]) / UNIT
    radii = np.concatenate([h.batched_scales for h in handles]) / UNIT
    return centres, radii


def test_serves_the_client_page(app):
    with urllib.request.urlopen(app.url, timeout=10) as response:
        page = response.read().decode("utf-8", "replace")
        assert response.status == 200
    assert page.lstrip().lower().startswith("<!doctype html>")
    assert "<div id=\"root\"" in page or "root" in page


def test_default_pile_arrives_and_figures_update(app):
    wait_for(lambda: app.worker.status().state == DONE)
    wait_for(lambda: app.run.publish() == 0 and app.streamer.count == 40 * 13)
    assert app.streamer.n_chunks == 1
    wait_for(lambda: app.pile.figures.filling_height is not None, timeout=20)
    app.run.refresh_status(force=True)
    text = app.gui.gui_figures.content
    assert "40" in text and "filling height" in text
    assert app.gui.gui_progress.value == pytest.approx(100.0)
    z, phi = app.gui.gui_phi_plot.data
    assert len(z) == len(phi) > 3 and np.nanmax(phi) > 0.05


def test_gui_settings_restart_the_pile(app):
    first = app.worker.run_id
    app.gui.form.gui_particle.value = "cube"
    app.gui.form.gui_parameters[("cube", "n")].value = 2
    app.gui.form.gui_count.value = 25
    app.gui.form.gui_seed.value = 7
    app.gui.form.gui_dphi.value = 0.02
    app.gui.form.gui_cell.value = 2400.0
    click(app.gui.gui_start)
    assert app.worker.run_id == first + 1
    config = app.worker.config
    assert (config.shape.name, len(config.shape.radii), config.count, config.seed, config.dphi) == ("cube", 8, 25, 7, 0.02)
    assert config.cell.lx == pytest.approx(2400.0)
    wait_for(lambda: app.worker.status().state == DONE)
    wait_for(lambda: app.run.publish() == 0 and app.streamer.count == 25 * 8)
    particles = app.streamer.arrays()[2]
    assert particles.max() == 24
    assert "cube" in app.gui.gui_message.content


@pytest.mark.parametrize(
    "setting, value, words",
    [
        (lambda form: form.gui_parameters[("spiky", "n")], 40, "cell"),  # n too large for the cell
        (lambda form: form.gui_dphi, 2.0, "dphi"),  # Δφ out of (0, π/2)
        (lambda form: form.gui_count, 0, "count"),
        (lambda form: form.gui_seed, -1, "seed"),
    ],
)
def test_bad_values_show_the_message_and_change_nothing(app, setting, value, words):
    wait_for(lambda: app.worker.status().state == DONE)
    wait_for(lambda: app.run.publish() == 0 and app.streamer.count == 40 * 13)
    run, config, spheres = app.worker.run_id, app.worker.config, app.streamer.count
    setting(app.gui.form).value = value
    click(app.gui.gui_start)
    message = app.gui.gui_message.content
    assert words in message and "not allowed" in message, message
    assert app.worker.run_id == run and app.worker.config is config
    app.run.publish()
    assert app.streamer.count == spheres


def test_malformed_upload_changes_nothing(app):
    app.run.load_custom_shape("../evil dir/cluster.txt", b"0 0 0 30\n1 2 3\n")
    message = app.gui.gui_message.content
    assert "cluster.txt line 2" in message and "x y z R" in message, message
    assert "/tmp" not in message and "evil dir" not in message
    assert app.gui.particle_file() is None
    assert app.gui.form.gui_particle.value == "spiky"

    app.run.load_custom_shape("dimer.txt", b"# a dimer\n0 0 0 30\n60 0 0 30\n")
    assert app.gui.particle_file().name == "dimer.txt"
    assert app.gui.form.gui_particle.value == "cluster file"
    assert "2 spheres" in app.gui.gui_message.content
    app.gui.form.gui_count.value = 10
    click(app.gui.gui_start)
    assert app.worker.config.shape.name == "dimer"
    wait_for(lambda: app.worker.status().state == DONE)


def test_pause_resume_reset_during_a_run(app):
    app.gui.form.gui_count.value = 5000
    app.gui.gui_speed.value = 200  # particles per second
    click(app.gui.gui_start)
    wait_for(lambda: app.worker.status().settled > 5)
    app.gui.gui_controls.value = "Pause"
    wait_for(lambda: app.worker.status().state == PAUSED)
    settled = app.worker.status().settled
    time.sleep(0.3)
    assert app.worker.status().settled == settled  # paused means between two particles
    app.run.publish()
    app.run.refresh_status(force=True)
    assert f"paused after {settled:,} particles" in app.gui.gui_figures.content
    assert app.pile.particles_shown == settled  # every particle settled before the pause is shown
    app.gui.gui_controls.value = "Resume"
    wait_for(lambda: app.worker.status().settled > settled + 5)
    rate = app.worker.status().rate
    assert 20 < rate < 400, rate  # the speed limit (200 per second) holds

    app.gui.gui_controls.value = "Reset"
    assert app.worker.status().state == STOPPED
    app.run.publish()
    assert app.streamer.count == 0
    time.sleep(0.2)
    assert app.run.publish() == 0 and app.streamer.count == 0  # nothing of the old run comes back

    app.gui.gui_speed.value = 0
    for _ in range(5):  # start and reset in quick succession
        click(app.gui.gui_start)
        app.gui.gui_controls.value = "Reset"
    click(app.gui.gui_start)
    wait_for(lambda: app.worker.status().state == RUNNING)
    with urllib.request.urlopen(app.url, timeout=10) as response:
        assert response.status == 200


class _Failing:
    """A deposition that fails at its fourth particle."""

    def __init__(self, config):
        self.inner = Deposition(config)

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def step(self):
        if self.inner.settled == 3:
            raise RuntimeError("kernel exploded")
        return self.inner.step()


def test_worker_exception_is_shown_and_the_server_keeps_running():
    app = App(small(), port=0, quiet=True, tick=0.05, deposition_factory=_Failing)
    try:
        wait_for(lambda: app.worker.status().state == ERROR)
        app.run.publish()
        assert "kernel exploded" in app.gui.gui_message.content
        assert "Engine error" in app.gui.gui_message.content
        assert app.streamer.count == 3 * 13  # what settled before the error stays
        with urllib.request.urlopen(app.url, timeout=10) as response:
            assert response.status == 200
        app.worker._factory = Deposition
        click(app.gui.gui_start)
        wait_for(lambda: app.worker.status().state == DONE)
    finally:
        app.close()


def test_replay_controls(app):
    wait_for(lambda: app.worker.status().state == DONE)
    app.run.publish()
    app.gui.gui_trace_index.value = 30
    click(app.gui.gui_trace_particle)
    state = app.replays.state
    assert state is not None and state.replay.trace.settled.index == 30
    assert int(np.sum(state.pile_particle < 30)) == len(state.pile_radii) == 30 * 13
    # default: the app's pile hidden, the pile near the path drawn ghosted by the replay
    assert app.streamer._limit == 0
    near = state.scene.near_indices
    assert 0 < len(near) < 30 * 13 and state.scene.near.opacity < 1
    app.gui.gui_replay_pile.value = "ghosted, whole pile"  # the pile as the particle found it
    state = app.replays.state
    assert app.streamer._limit == 30 * 13 and app.streamer._opacity < 1 and state.scene.near is None
    app.gui.gui_replay_pile.value = "ghosted, only near the particle"
    state = app.replays.state
    assert not app.gui.gui_event.disabled and app.gui.gui_event.max == state.replay.n_events
    assert "before event 1 of" in app.gui.gui_replay_info.content
    click(app.gui.gui_next)
    assert state.position == 1.0 and app.gui.gui_event.value == 1
    app.gui.gui_event.value = state.replay.n_events
    n = state.replay.n_events
    assert f"after event {n} of {n}: settled" in app.gui.gui_replay_info.content
    app.gui.gui_event.value = 1  # position k: after event k, and names event k
    assert "after event 1 of" in app.gui.gui_replay_info.content
    assert state.replay.describe(0) in app.gui.gui_replay_info.content
    app.gui.gui_event.value = 0
    app.gui.gui_fps.value = 60
    app.gui.gui_frames_per_event.value = 2
    app.gui.gui_playing.value = True
    wait_for(lambda: not state.playing, timeout=30)
    assert state.position == state.replay.n_events
    page = app.exports.replay_html(None)
    assert page.startswith("<!doctype html>") and "__VISER_EMBED_DATA__" in page and "sdbd" in page

    click(app.gui.gui_trace_particle)  # a second trace replaces the first
    app.gui.gui_trace_index.value = 0  # the first particle fell on the bare floor
    click(app.gui.gui_trace_particle)
    assert app.replays.state.replay.trace.settled.index == 0 and app.streamer._limit == 0
    click(app.gui.gui_trace_next)  # all deposited: the engine's message, nothing breaks
    assert "no next particle" in app.gui.gui_message.content  # said where the user looks:
    assert "no next particle" in app.gui.gui_replay_info.content  # the replay panel too
    click(app.gui.gui_close_replay)
    assert app.replays.state is None and app.streamer._limit is None and app.streamer._opacity is None
    page = app.exports.pile_html(None)
    assert "__VISER_EMBED_DATA__" in page and "<title>sdbd pile</title>" in page


def test_trace_next_pauses_and_close_resumes():
    app = App(small(2000), port=0, quiet=True, tick=0.05, start=False)
    try:
        app.worker.speed_limit = 300  # before the run starts, or the pile may be done first
        app.run.start(small(2000))
        wait_for(lambda: app.worker.status().settled > 20)
        click(app.gui.gui_trace_next)
        assert app.replays.state is not None
        # "paused" once the worker thread stands between two particles (it may be in its speed-limit sleep)
        wait_for(lambda: app.worker.status().state == PAUSED, timeout=30)
        index = app.replays.state.replay.trace.settled.index
        assert index >= 20
        app.gui.gui_close_replay.value = True
        wait_for(lambda: app.worker.status().state == RUNNING)
    finally:
        app.close()


def test_download_pile_roundtrip(app, tmp_path):
    from sdbd.packing_files import load_pile

    wait_for(lambda: app.worker.status().state == DONE)
    data = app.exports.pile_file(None)
    path = tmp_path / "pile.npz"
    path.write_bytes(data)
    packing, metadata = load_pile(path)
    assert packing.n_particles == 40 and metadata["shape"] == "spiky"
    assert metadata["settings"] == {"count": "40"}  # what differs from the defaults


def test_open_positions_file_shows_its_spheres_and_figures(positions_file):
    app = App(small(), port=0, quiet=True, tick=0.05, analysis_interval=0.3, chunk_size=128)
    try:
        expected = file_packing(positions_file)
        app.gui.gui_per_particle.value = 13
        upload(app.gui.gui_open, positions_file.name, positions_file.read_bytes())
        assert app.pile.opened is not None and app.pile.opened.name == "spiky30.txt"
        assert "Viewing **spiky30.txt**" in app.gui.gui_message.content
        assert app.streamer.count == 390 and app.streamer.n_chunks == 4
        centres, radii = streamed(app)
        assert len(radii) == 390
        np.testing.assert_allclose(centres, expected.centres, rtol=1e-6, atol=1e-3)
        np.testing.assert_allclose(radii, expected.radii, rtol=1e-6)
        np.testing.assert_array_equal(app.streamer.arrays()[2], expected.particle)
        time.sleep(0.2)
        assert app.run.publish() == 0 and app.streamer.count == 390  # the worker deposits nothing

        wait_for(lambda: app.pile.figures.filling_height is not None, timeout=20)
        assert app.pile.figures.filling_height == pytest.approx(expected.filling_height(), rel=1e-12)
        z, phi = app.gui.gui_phi_plot.data  # φ(z) of exactly these spheres: it sums to their volume
        volume = float(np.sum(4.0 / 3.0 * np.pi * expected.radii**3))
        assert len(z) == len(phi) > 3
        assert np.sum(phi) * (z[1] - z[0]) * 3000.0 * 3000.0 == pytest.approx(volume, rel=1e-9)
        app.run.refresh_status(force=True)
        assert "viewing spiky30.txt" in app.gui.gui_figures.content
        assert "**30**" in app.gui.gui_figures.content

        app.gui.gui_colour.value = "by number of contacts"
        wait_for(lambda: app.streamer.colouring.contacts is not None and len(app.streamer.colouring.contacts) == 30)
        app.gui.gui_colour.value = "by deposition order"
        assert app.streamer.colouring.particle_count == 30
        app.gui.gui_colour.value = "by height"
        assert app.streamer.colouring.height_scale == pytest.approx(float(np.max(expected.centres[:, 2] + expected.radii)))

        click(app.gui.gui_trace_next)  # no descents to replay: the message, nothing else
        assert "no descents to replay" in app.gui.gui_message.content and app.replays.state is None
        app.gui.gui_trace_index.value = 3
        click(app.gui.gui_trace_particle)
        assert "no descents to replay" in app.gui.gui_message.content and app.replays.state is None
        assert "no descents" in app.gui.gui_replay_info.content
        with np.load(io.BytesIO(app.exports.pile_file(None))) as pile:  # the file's own spheres, read by numpy
            np.testing.assert_array_equal(pile["centres"], expected.centres)
            np.testing.assert_array_equal(pile["radii"], expected.radii)
            np.testing.assert_array_equal(pile["particle"], np.repeat(np.arange(30), 13))
            assert json.loads(str(pile["header"]))["metadata"] == {"source": "spiky30.txt", "settled": 30}

        click(app.gui.gui_start)  # "Start new pile" deposits again
        assert app.pile.opened is None
        wait_for(lambda: app.worker.status().state == DONE)
        wait_for(lambda: app.run.publish() == 0 and app.streamer.count == 40 * 13)
        assert "trace a particle" in app.gui.gui_replay_info.content
    finally:
        app.close()


def test_open_pile_file(positions_file, tmp_path):
    path = tmp_path / "spiky30.npz"
    packing = file_packing(positions_file)
    save_pile(path, packing, {"shape": "spiky"})
    app = App(small(), port=0, quiet=True, start=False, tick=0.05, analysis_interval=0.3)
    try:
        app.gui.gui_per_particle.value = 5  # a pile file has its own particles: not used
        upload(app.gui.gui_open, "spiky30.npz", path.read_bytes())
        assert app.pile.opened is not None and app.pile.opened.packing.n_particles == 30
        np.testing.assert_array_equal(app.streamer.arrays()[0], packing.centres)
        wait_for(lambda: app.pile.figures.filling_height is not None, timeout=20)
        assert app.pile.figures.filling_height == pytest.approx(packing.filling_height(), rel=1e-12)
    finally:
        app.close()


def test_malformed_pile_file_shows_the_message_and_changes_nothing(app, positions_file):
    wait_for(lambda: app.worker.status().state == DONE)
    wait_for(lambda: app.run.publish() == 0 and app.streamer.count == 40 * 13)
    before = app.streamer.arrays()
    run, chunks = app.worker.run_id, [chunk.handles[0] for chunk in app.streamer._chunks]

    upload(app.gui.gui_open, "../evil dir/bad.txt", b"0 0 30 30\n1 2 3\n")
    message = app.gui.gui_message.content
    assert "Not opened" in message and "bad.txt line 2" in message and "x y z R" in message, message
    assert "/tmp" not in message and "evil dir" not in message

    app.gui.gui_per_particle.value = 7  # does not divide the 390 spheres
    upload(app.gui.gui_open, positions_file.name, positions_file.read_bytes())
    message = app.gui.gui_message.content
    assert "per-particle" in message and "390" in message and "spiky30.txt" in message, message
    assert "/tmp" not in message

    assert app.pile.opened is None and app.worker.run_id == run
    assert [chunk.handles[0] for chunk in app.streamer._chunks] == chunks
    for old, new in zip(before, app.streamer.arrays()):
        np.testing.assert_array_equal(old, new)


def test_serve_load_arguments(positions_file, tmp_path, tools):
    def parse(*words):
        return build_parser().parse_args(["serve", "--port", "0", *map(str, words)])

    args = parse("--load", positions_file, "--per-particle", 13, "--cell", 3000, 3000)
    pile = pile_from_args(args)
    assert pile.name == str(positions_file) and pile.packing.n_particles == 30
    assert pile.packing.box == (3000.0, 3000.0)
    assert settings_from_args(args).config().cell.lx == pytest.approx(3000.0)
    assert pile_from_args(parse("--load", positions_file, "--per-particle", 13, "--cell", 3000)).packing.box == (3000.0, 3000.0)
    assert pile_from_args(parse()) is None
    with pytest.raises(ConfigError, match="per-particle"):
        pile_from_args(parse("--load", positions_file, "--per-particle", 7))
    with pytest.raises(ConfigError, match="cell"):
        pile_from_args(parse("--load", positions_file, "--per-particle", 13, "--cell", 600, 600))
    with pytest.raises(ConfigError, match="square"):
        settings_from_args(parse("--cell", 3000, 2400))

    with App(settings_from_args(args), port=0, quiet=True, pile=pile) as app:  # what serve starts
        assert app.pile.opened is pile and app.worker.run_id == 0 and app.streamer.count == 390
        with urllib.request.urlopen(app.url, timeout=10) as response:
            assert response.status == 200

    result = tools.run(["serve", "--port", "0", "--load", "missing.txt"], tmp_path, timeout=60)
    assert result.returncode == 2
    tools.assert_clean_error(result.stderr, "missing.txt")


def test_a_trace_that_cannot_be_made_says_why_in_the_replay_panel(app):
    wait_for(lambda: app.worker.status().state == DONE)
    app.gui.gui_trace_index.value = 400  # only 40 deposited
    click(app.gui.gui_trace_particle)
    assert app.replays.state is None
    assert "Not replayed" in app.gui.gui_replay_info.content and "400" in app.gui.gui_replay_info.content
    app.replays.trace_particle(2.5)
    assert "whole number" in app.gui.gui_replay_info.content and app.replays.state is None


def test_selecting_a_particle_shows_what_the_engine_reported(app, positions_file):
    wait_for(lambda: app.worker.status().state == DONE)
    wait_for(lambda: app.run.publish() == 0 and app.pile.particles_shown == 40)
    centres, radii, particle, _ = app.streamer.arrays()
    top = int(np.argmax(centres[:, 2]))
    above = centres[top] * UNIT + np.array([0.0, 0.0, 100.0])
    index = app.selection.clicked(type("Click", (), {"ray_origin": above, "ray_direction": (0.0, 0.0, -1.0),
                                                     "client": None})())
    assert index == particle[top]
    record = app.pile.records.get(index)
    text = app.gui.gui_selection.content
    assert f"**particle {index}**" in text and f"events: {record.events}" in text
    assert not app.gui.gui_replay_selected.disabled and app.gui.gui_trace_index.value == index
    click(app.gui.gui_replay_selected)
    assert app.replays.state.replay.trace.settled.index == index
    assert app.replays.state.replay.trace.settled.events == record.events  # the same descent

    app.gui.gui_per_particle.value = 13
    upload(app.gui.gui_open, positions_file.name, positions_file.read_bytes())
    app.selection.select(3)
    assert "read from a file: no descent record" in app.gui.gui_selection.content
    assert app.gui.gui_replay_selected.disabled


def test_opening_a_downloaded_pile_sets_the_fields_to_its_parameters(tmp_path):
    app = App(RunSettings(particle="cube", n="2", count="12", seed="7", dphi="0.02", cell="900"),
              port=0, quiet=True, tick=0.05, analysis_interval=60.0)
    try:
        wait_for(lambda: app.worker.status().state == DONE)
        data = app.exports.pile_file(None)
        form = app.gui.form
        form.gui_particle.value, form.gui_seed.value, form.gui_count.value = "rod", 1, 500
        upload(app.gui.gui_open, "cubes.npz", data)
        assert app.pile.opened is not None and app.pile.opened.name == "cubes.npz"
        assert form.gui_particle.value == "cube" and form.gui_parameters[("cube", "n")].value == 2
        assert (form.gui_seed.value, form.gui_count.value, form.gui_dphi.value, form.gui_cell.value) == (7, 12, 0.02, 900.0)
        click(app.gui.gui_start)  # Start new pile makes that pile again
        assert app.worker.config.seed == 7 and len(app.worker.config.shape.radii) == 8
    finally:
        app.close()
