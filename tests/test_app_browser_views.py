"""The app's views in real headless Chromium (playwright, Debian's /usr/bin/chromium, software
WebGL): click a sphere to select its particle, the replayed particle visible at every event,
stale figures marked, fast typing reaches the next run, one-click downloads and a centred PNG.

Scenes are small (a few hundred spheres): software WebGL draws slowly.
"""

from __future__ import annotations

import os
import re
import time

import numpy as np
import pytest

from sdbd.app.export import BACKGROUND, CHROMIUM, composite, wait_until_drawn

pytestmark = [pytest.mark.browser, pytest.mark.slow]
if not os.path.exists(CHROMIUM):
    pytest.skip(f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
pytest.importorskip("playwright.sync_api")

from PIL import Image

from sdbd.app.framing import UNIT, CameraView, panel_fraction
from sdbd.app.run import SOFTWARE_SPHERE_BUDGET
from sdbd.app.server import App
from sdbd.app.settings import RunSettings
from sdbd.packing_files import load_pile

from .browsers import CLICK, open_page
from .waiting import wait_for



def small(count: int, **changes) -> RunSettings:
    """Spiky n = 2 particles (7 spheres) in a narrow cell: a dense pile of few spheres."""
    return RunSettings(n="2", count=str(count), seed="2", cell="600", **changes)



@pytest.fixture(scope="module")
def app(warm_numba):
    """A finished pile of 100 particles (700 spheres); the kernels compiled first (the cache is
    keyed on the engine's sources)."""
    app = App(small(100), port=0, quiet=True, tick=0.1, analysis_interval=0.5)
    wait_for(lambda: app.worker.status().state == "done", timeout=180)
    wait_for(lambda: app.run.publish() == 0 and app.pile.particles_shown == 100)
    yield app
    app.close()


def particle_pixels(image: np.ndarray) -> int:
    """Pixels of the replayed particle's blue (the pile is ghosted grey, contacts orange/red)."""
    rgb = image.reshape(-1, 3).astype(int)
    return int(np.sum((rgb[:, 2] - rgb[:, 0] > 70) & (rgb[:, 2] > 110)))


def test_click_on_a_sphere_selects_its_particle_and_offers_its_replay(browser, app):
    page, client = open_page(browser, app)
    centres, radii, particle, _ = app.streamer.arrays()
    top = int(np.argmax(centres[:, 2] + radii))  # nothing lies above this sphere
    expected = int(particle[top])
    target = centres[top] * UNIT
    # look almost straight down on it, from 1500 units above: it is in the middle of the canvas
    app.camera.move(client, target + np.array([0.0, -40.0, 1500.0]) * UNIT, target)
    time.sleep(1.0)
    canvas = page.locator("canvas").first.bounding_box()
    page.mouse.click(canvas["x"] + canvas["width"] / 2, canvas["y"] + canvas["height"] / 2)
    wait_for(lambda: app.selection.index == expected, timeout=30)
    record = app.pile.records.get(expected)
    panel = page.get_by_text(f"particle {expected:,}", exact=True)
    panel.wait_for(timeout=30_000)
    text = app.gui.gui_selection.content
    assert f"events: {record.events:,}" in text and f"final status: {record.status}" in text
    assert f"contacts when it settled: {record.contacts}" in text and "height" in text

    page.get_by_role("button", name="Replay this particle").click(timeout=CLICK)
    wait_for(lambda: app.replays.state is not None, timeout=60)
    assert app.replays.state.replay.trace.settled.index == expected
    app.replays.close()

    # the camera follows the pile's top until the user moves it; Frame the pile follows again
    page.get_by_role("button", name="Frame the pile").click(timeout=CLICK)
    wait_for(lambda: app.camera.following(client), timeout=10)
    framed = app.camera.view("follow", app.camera.window(client))
    wait_for(lambda: np.allclose(client.camera.position, framed.position, atol=1e-3), timeout=60)
    x, y = canvas["x"] + canvas["width"] / 3, canvas["y"] + canvas["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 120, y + 40, steps=8)
    page.mouse.up()
    wait_for(lambda: not app.camera.following(client), timeout=30)
    page.close()


def test_replayed_particle_is_visible_at_every_event(browser, app, tmp_path):
    page, client = open_page(browser, app)
    # the particle of the last 30 that made the most events (at most 30 of them)
    index = max(range(70, 100), key=lambda i: min(app.pile.records.get(i).events, 30))
    replay = app.replays.trace_particle(index, client)
    assert replay is not None and replay.n_events >= 4, replay and replay.n_events
    time.sleep(0.5)
    camera = client.camera
    # the browser builds the replay's new meshes over a few frames: wait until two renders agree
    wait_until_drawn(client, CameraView(np.asarray(camera.position), np.asarray(camera.look_at),
                                        np.asarray(camera.wxyz), camera.fov), size=(160, 120))
    counts = []
    for k in range(replay.n_events + 1):
        app.replays.seek(k)
        labels = {label.text for label in app.replays.state.scene.labels if label.visible}
        words = app.gui.gui_replay_info.content
        assert (f"after event {k} of" if k else "before event 1 of") in words
        for label in labels:  # the highlighted spheres carry the names the event text uses
            assert re.sub("^→ ", "", label) in words, (label, words)
        time.sleep(0.4)  # the client applies the update
        camera = client.camera  # follows the particle
        image = composite(client.get_render(120, 160, position=camera.position, wxyz=camera.wxyz,
                                            fov=camera.fov, transport_format="png", timeout=120))
        counts.append(particle_pixels(image))
        if k in (0, replay.n_events):
            Image.fromarray(image).save(tmp_path / f"replay-{k}.png")  # to look at
    assert min(counts) >= 25, counts  # of 19 200 pixels, at every event
    app.replays.close()
    page.close()


def test_one_click_downloads_and_a_centred_png(browser, app, tmp_path):
    page, client = open_page(browser, app, accept_downloads=True)
    with page.expect_download(timeout=60_000) as download:
        page.get_by_role("button", name="Download pile (.npz)").click(timeout=CLICK)
    path = download.value.path()
    packing, metadata = load_pile(path)
    assert packing.n_particles == 100 and metadata["settled"] == 100

    app.camera.frame(client)
    time.sleep(1.0)
    width = client.camera.image_width
    for _ in range(2):  # twice: the toasts replace each other
        with page.expect_download(timeout=300_000) as download:
            page.get_by_role("button", name="Save view as PNG").click(timeout=CLICK)
        image = np.asarray(Image.open(download.value.path()).convert("RGB"))
    assert image.shape[1] == round(width * (1 - panel_fraction(width)))
    content = np.argwhere(np.abs(image.astype(int) - np.array(BACKGROUND)).sum(axis=2) > 30)
    left, right = content[:, 1].min(), content[:, 1].max()
    middle = 0.5 * (left + right) / image.shape[1]
    assert 0.4 < middle < 0.6, (left, right, image.shape)  # the cell is centred in the PNG
    Image.fromarray(image).save(tmp_path / "view.png")  # to look at
    page.get_by_text("Saved the view").first.wait_for(timeout=30_000)
    assert page.get_by_text("Saved the view").count() == 1
    page.close()


def test_stale_figures_are_marked_then_refreshed(browser, warm_numba):
    app = App(small(400), port=0, quiet=True, tick=0.1, analysis_interval=3600.0, start=False)
    try:
        app.worker.speed_limit = 8  # before the run starts: unlimited, the 400 settle within a second
        app.run.start(small(400))
        page, _ = open_page(browser, app)
        wait_for(lambda: app.run.publish() >= 0 and app.pile.particles_shown >= 10, timeout=180)
        figures = app.analyst.analyse()
        at = figures.particles
        page.get_by_text(f"figures at {at:,} particles", exact=False).first.wait_for(timeout=30_000)
        wait_for(lambda: app.run.publish() >= 0 and app.pile.particles_shown > at / 0.98 + 2, timeout=60)
        app.run.refresh_status(force=True)
        page.get_by_text("stale", exact=False).first.wait_for(timeout=30_000)
        assert f"figures at **{at:,}** particles" in app.gui.gui_figures.content
        app.run.pause()  # the pile stops growing: fresh figures stay fresh
        wait_for(lambda: app.worker.status().state == "paused", timeout=30)
        app.run.publish()
        later = app.analyst.analyse().particles
        assert later == app.pile.particles_shown > at
        page.get_by_text(f"figures at {later:,} particles", exact=False).first.wait_for(timeout=30_000)
        assert "stale" not in app.gui.gui_figures.content
        assert f"at {later:,} particles" in app.gui.gui_phi_plot.title
        page.close()
    finally:
        app.close()


def test_values_typed_fast_are_the_values_the_next_run_uses(browser, warm_numba):
    app = App(small(20), port=0, quiet=True, tick=0.1, start=False)
    try:
        page, _ = open_page(browser, app)
        # this browser draws in software (SwiftShader): it says so, and fewer spheres are meshes
        wait_for(lambda: app.streamer.sphere_budget == SOFTWARE_SPHERE_BUDGET, timeout=30)
        budget = page.get_by_role("textbox", name="Spheres drawn as meshes", exact=True)
        wait_for(lambda: budget.input_value() == str(SOFTWARE_SPHERE_BUDGET), timeout=30)
        seed = page.get_by_role("textbox", name="Seed", exact=True)
        count = page.get_by_role("textbox", name="Particles", exact=True)
        for seed_value, count_value in ((23, 41), (457, 52), (98, 63), (5, 27), (716, 38)):
            # type the seed, Tab into the next field at once, type, Enter, click Start: the last
            # keystroke of each field comes less than 50 ms before the next message
            seed.click(timeout=CLICK)
            page.keyboard.press("Control+A")
            page.keyboard.type(str(seed_value), delay=8)
            page.keyboard.press("Tab")
            page.keyboard.press("Control+A")
            page.keyboard.type(str(count_value), delay=8)
            page.get_by_role("button", name="Start new pile").click(timeout=CLICK)
            assert (seed.input_value(), count.input_value()) == (str(seed_value), str(count_value))
            wait_for(lambda: app.worker.config is not None and app.worker.config.count == count_value, timeout=10)
            time.sleep(0.3)
            assert (app.worker.config.seed, app.worker.config.count) == (seed_value, count_value)
        page.close()
    finally:
        app.close()
