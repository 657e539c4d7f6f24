"""The fixed spheres in real headless Chromium (Debian's /usr/bin/chromium, software WebGL): a
container's walls and a rough floor are drawn ghosted, in their own colour, so that the pile
stays visible through the walls; the legend names them.

The test fails with the ghosting switched off (`sdbd.app.colours.FIXED_OPACITY` set to None:
opaque walls hide the pile; checked once by hand, see the report of the change).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from PIL import Image

from sdbd.app.export import BACKGROUND, CHROMIUM, render, wait_until_drawn

pytestmark = [pytest.mark.browser, pytest.mark.slow]
if not os.path.exists(CHROMIUM):
    pytest.skip(f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
playwright_api = pytest.importorskip("playwright.sync_api")

from sdbd.app.colours import FIXED, PALETTE, legend_html
from sdbd.app.framing import UNIT, CameraView, look_at_wxyz
from sdbd.app.server import App
from sdbd.app.settings import RunSettings

from .test_app_browser import FLAGS
from .test_app_browser_drawn import open_page
from .waiting import wait_for


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield browser
        browser.close()


def coloured(image: np.ndarray) -> np.ndarray:
    """Pixels of a particle: near one of the palette's colours, lit or shaded (a strong hue;
    the fixed spheres' pale blue grey, ghosted over the background, is far from all of them)."""
    pixels = image.reshape(-1, 1, 3).astype(float)
    hue = pixels / np.maximum(pixels.sum(axis=-1, keepdims=True), 1.0)
    palette = PALETTE.astype(float) / PALETTE.sum(axis=1, keepdims=True)
    near = np.abs(hue - palette[None]).sum(axis=-1).min(axis=1) < 0.06
    chroma = image.reshape(-1, 3).max(axis=1).astype(int) - image.reshape(-1, 3).min(axis=1)
    return (near & (chroma > 40)).reshape(image.shape[:2])


def test_walls_and_a_rough_floor_are_ghosted_and_the_pile_stays_visible(browser, warm_numba, tmp_path):
    """150 spheres in a cylinder of diameter 480 on a rough floor, seen from the side at the
    pile's height, through the wall: with the walls drawn, at least 30 % of the pile's coloured
    pixels are still seen, if paler (opaque walls hide nearly all of them), and the walls are drawn (pixels above
    the pile differ from the background) in a pale colour (no particle colour there)."""
    settings = RunSettings(particle="sphere", count="150", seed="3", cell="900",
                           container="cylinder:diameter=480", floor="rough")
    app = App(settings, port=0, quiet=True, tick=0.1, analysis_interval=60.0)
    try:
        wait_for(lambda: app.worker.status().state == "done", timeout=300)
        wait_for(lambda: app.run.publish() == 0 and app.pile.particles_shown == 150)
        pile = app.pile
        assert pile.streamer.count == 150 and pile.fixed.count > 300  # walls and floor, apart
        html = legend_html(pile.legend())
        assert "fixed spheres" in html and "#%02x%02x%02x" % tuple(FIXED) in html
        page, client = open_page(browser, app)
        target = np.array([450.0, 450.0, 0.5 * pile.top]) * UNIT
        position = target + np.array([0.0, -1500.0, 0.0]) * UNIT
        view = CameraView(position, target, look_at_wxyz(position, target), np.radians(40.0))
        shots = {}
        for name, hidden in (("without walls", True), ("ghosted walls", False)):
            pile.fixed.set_hidden(hidden)
            wait_until_drawn(client, view, size=(120, 80), timeout=300)
            shots[name] = render(client, view, 480, 320, timeout=300)
            Image.fromarray(shots[name]).save(tmp_path / f"{name.replace(' ', '_')}.png")  # to look at
        page.close()
    finally:
        app.close()
    alone, through = (coloured(shots[name]).sum() for name in ("without walls", "ghosted walls"))
    assert alone > 500, alone  # the pile fills a good part of the view
    assert through > 0.3 * alone, (through, alone)
    # the walls reach above the pile: there they are drawn, and pale
    rows = np.flatnonzero(coloured(shots["without walls"]).any(axis=1))
    above = shots["ghosted walls"][: max(rows.min() - 4, 1), 170:310].astype(int)
    drawn = np.abs(above - np.array(BACKGROUND)).sum(axis=-1) > 12
    assert drawn.mean() > 0.2, drawn.mean()
    assert not coloured(above.astype(np.uint8)).any()
    # pale: lighter than the pile (measured: a median grey of 174 against the pile's 116)
    pile_light = np.median(shots["without walls"][coloured(shots["without walls"])].mean(axis=1))
    assert np.median(above[drawn].mean(axis=1)) > pile_light + 30
