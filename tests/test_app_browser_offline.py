"""The offline HTML export of a replay, opened from file:// in real headless Chromium (Debian's
/usr/bin/chromium, software WebGL): Play at the last event restarts the descent, as the page's
Play does (`test_app_browser_drawn`), and the view shows the particle where it started.

The page is viser's recording player: a play/pause button and a time field (typing a time
seeks there and pauses). `sdbd.app.export.replay_html` records one frame per event here, each
0.6 s after the one before, then 3 s on the settled particle. viser's player loops a timed
recording, which is what restarts it; the test fails for a static page (the recording's sleeps
removed: no player; checked once by hand).
"""

from __future__ import annotations

import io
import os

import numpy as np
import pytest
from PIL import Image

from sdbd.app.export import CHROMIUM

pytestmark = [pytest.mark.browser, pytest.mark.slow]
if not os.path.exists(CHROMIUM):
    pytest.skip(f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
pytest.importorskip("playwright.sync_api")

from sdbd.app.export import replay_html
from sdbd.app.replay import Replay
from sdbd.config import Config
from sdbd.deposition import Deposition
from sdbd.shape_library import spiky


LINGER = 0.6  # s of recording per event (`replay_html`'s first frame of each event)
PLAY = "button:has(svg.tabler-icon-player-play-filled), button:has(svg.tabler-icon-player-pause-filled)"


@pytest.fixture(scope="module")
def replay_page(warm_numba, tmp_path_factory):
    """The offline HTML of particle 14's descent (8 events: it slides and rolls on earlier ones)."""
    deposition = Deposition(Config(shape=spiky(2), count=40, seed=3))
    deposition.run(20)
    trace = deposition.trace_particle(14)
    pile = deposition.pile
    keep = pile.particle < 14
    replay = Replay(trace, deposition.config.cell.box)
    assert replay.n_events >= 5
    path = tmp_path_factory.mktemp("offline") / "replay.html"
    path.write_text(replay_html(replay, pile.centres[keep], pile.radii[keep], deposition.config.cell.box,
                                frames_per_event=1))
    return path, replay.n_events


def test_play_at_the_last_event_of_the_offline_replay_restarts_it(browser, replay_page, tmp_path):
    path, events = replay_page
    page = browser.new_page(viewport={"width": 800, "height": 600})
    try:
        page.goto(path.as_uri())
        time_field = page.locator("input").first  # the player's time (s)
        time_field.wait_for(timeout=120_000)
        page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")  # "software WebGL"
        play = page.locator(PLAY)
        canvas = page.locator("canvas").first

        def now() -> float:
            return float(time_field.input_value())

        def view() -> np.ndarray:
            """The canvas once two shots 0.5 s apart agree (software WebGL draws slowly)."""
            shot = None
            for _ in range(60):
                page.wait_for_timeout(500)
                again = np.asarray(Image.open(io.BytesIO(canvas.screenshot())).convert("RGB")).astype(int)
                if shot is not None and np.array_equal(shot, again):
                    return again
                shot = again
            raise AssertionError("the view did not settle within 30 s")

        time_field.fill("0.1")  # seeks and pauses: the particle where it starts
        start = view()
        last = events * LINGER + 0.1
        time_field.fill(f"{last:.1f}")  # the last event: the particle settled
        settled = view()
        assert np.abs(settled - start).sum(axis=-1).astype(bool).sum() > 200  # the two views differ
        assert abs(now() - last) < 0.05  # paused there

        page.locator("input").nth(2).click()  # the playback speed: half (room to pause in time)
        page.get_by_role("option", name="0.5x").click(timeout=30_000)
        play.dispatch_event("click")
        # back before the first event: paused there from within the page (no round trip), once
        # the player has drawn a frame after wrapping to 0 (it resets the scene at that frame)
        page.wait_for_function(
            """([play, linger]) => {
                const time = parseFloat(document.querySelector("input").value);
                if (!(time > 0.05 && time < linger)) return false;
                document.querySelector(play).click();
                return true;
            }""", arg=[PLAY, LINGER], timeout=30_000, polling=10)
        restarted = view()
        for name, image in (("start", start), ("settled", settled), ("restarted", restarted)):
            Image.fromarray(image.astype(np.uint8)).save(tmp_path / f"{name}.png")  # to look at
        assert now() <= LINGER  # (shown to 0.1 s)
        changed = np.abs(restarted - start).sum(axis=-1) > 30
        assert changed.sum() < 0.2 * (np.abs(settled - start).sum(axis=-1) > 30).sum(), changed.sum()
    finally:
        page.close()
