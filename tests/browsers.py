"""Start-up of the browser tests (playwright, Debian's /usr/bin/chromium, software WebGL): the
Chromium flags, the click timeout, and a page opened on an app. The ``browser`` fixture (one
Chromium per test module) is in conftest.py."""

from __future__ import annotations

from .waiting import wait_for

#: Software WebGL draws slowly and playwright waits for steady frames before it clicks.
CLICK = 90_000
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 900, "height": 600}


def open_page(browser, app, accept_downloads: bool = False, viewport=VIEWPORT):
    """A page on ``app`` (an `sdbd.app.server.App`) and the viser client it became, once the
    page shows its panels, has reported its camera and installed static/view.js."""
    page = browser.new_page(viewport=viewport, accept_downloads=accept_downloads)
    before = set(app.server.get_clients())
    page.goto(app.url)
    (client_id,) = wait_for(lambda: tuple(set(app.server.get_clients()) - before)[:1])
    page.get_by_role("button", name="Start new pile").wait_for(timeout=60_000)
    client = app.server.get_clients()[client_id]
    wait_for(lambda: client.camera.image_width > 0, timeout=30)
    wait_for(lambda: page.evaluate("window.__sdbdView && window.__sdbdView.installed"), timeout=60)
    return page, client
