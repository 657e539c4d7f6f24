"""The app in real headless Chromium (playwright, Debian's /usr/bin/chromium, software WebGL).

Two browsers at once: the scene arrives and renders spheres in the chosen colours, clicks on GUI
controls take effect, and a browser that disconnects harms nothing.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from sdbd.app.export import CHROMIUM

pytestmark = pytest.mark.browser
if not os.path.exists(CHROMIUM):
    pytest.skip(f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
playwright_api = pytest.importorskip("playwright.sync_api")

from sdbd.app.export import render
from sdbd.app.framing import frame_pile
from sdbd.app.server import App
from sdbd.app.settings import RunSettings
from sdbd.app.worker import PAUSED, RUNNING

from .browsers import CLICK, FLAGS
from .waiting import wait_for



@pytest.fixture(scope="module")
def app(warm_numba):
    # compiled kernels first (the cache is keyed on the engine's sources); small spiky particles, added slowly: software WebGL redraws the scene at every change
    settings = RunSettings(n="2", count="3000")
    app = App(settings, port=0, quiet=True, tick=0.2, start=False)
    app.worker.speed_limit = 15  # keep the run going while the test clicks (set before it starts)
    app.run.start(settings)
    yield app
    app.close()


@pytest.fixture(scope="module")
def browsers():
    """Two separate Chromium processes (a background tab of one browser gets no frames)."""
    with playwright_api.sync_playwright() as p:
        pair = [p.chromium.launch(executable_path=CHROMIUM, args=FLAGS) for _ in range(2)]
        yield pair
        for browser in pair:
            browser.close()


def sphere_pixels(image: np.ndarray) -> np.ndarray:
    """Pixels that differ clearly from the background (its corner) and from the grey floor."""
    flat = image.reshape(-1, 3).astype(int)
    background = image[1, 1].astype(int)
    spread = flat.max(axis=1) - flat.min(axis=1)  # the floor and the lines are grey
    return flat[(np.abs(flat - background).sum(axis=1) > 40) & (spread > 25)]


@pytest.mark.slow  # two browsers, 25 s
def test_two_browsers_scene_colours_clicks_and_a_disconnect(app, browsers):
    known: dict = {}
    for browser in browsers:  # connect one after the other to know which client is which
        page = browser.new_page(viewport={"width": 720, "height": 540})
        before = set(app.server.get_clients())
        page.goto(app.url)
        (client_id,) = wait_for(lambda before=before: tuple(set(app.server.get_clients()) - before)[:1])
        known[page] = app.server.get_clients()[client_id]
    first, second = known
    wait_for(lambda: app.streamer.count >= 30 * 7)
    first.get_by_role("button", name="Pause").wait_for(timeout=30_000)
    clients = list(known.values())

    # the 3D view shows spheres in particle colours
    view = frame_pile(app.pile.config.cell.box, 200.0, aspect=4 / 3, elevation=40.0, zoom=1.4)
    client = known[first]
    image = render(client, view, 320, 240, timeout=120)
    spheres = sphere_pixels(image)
    assert len(spheres) > 0.02 * 320 * 240, "no spheres drawn"
    assert len({tuple(c // 40) for c in spheres}) > 10, "spheres should carry many particle colours"
    warm = float(np.mean(spheres[:, 0] - spheres[:, 2]))

    # a click on Pause in the first browser pauses the engine
    first.get_by_role("button", name="Pause").click(timeout=CLICK)
    wait_for(lambda: app.worker.status().state == PAUSED, timeout=10)

    # choosing "by height" in the second browser recolours the pile for everyone
    second.get_by_label("Colour").first.click(timeout=CLICK)
    second.get_by_role("option", name="by height").click(timeout=CLICK)
    wait_for(lambda: app.streamer.colouring.mode == "height", timeout=10)
    app.run.publish()
    time.sleep(0.5)
    image = render(client, view, 320, 240, timeout=120)
    spheres = sphere_pixels(image)
    assert len(spheres) > 0.02 * 320 * 240
    cool = float(np.mean(spheres[:, 0] - spheres[:, 2]))
    assert cool < warm - 20, (warm, cool)  # viridis: blues and greens instead of the warm palette

    # the first browser leaves; the second still works and can resume
    first.close()
    wait_for(lambda: len(app.server.get_clients()) == len(clients) - 1, timeout=20)
    second.get_by_role("button", name="Resume").click(timeout=CLICK)
    wait_for(lambda: app.worker.status().state == RUNNING, timeout=10)
    count = app.streamer.count
    wait_for(lambda: app.streamer.count > count, timeout=20)
    assert known[second].client_id in app.server.get_clients()
    image = render(known[second], view, 320, 240, timeout=120)
    assert len(sphere_pixels(image)) > 0.02 * 320 * 240
    second.close()
