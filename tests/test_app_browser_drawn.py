"""What the user sees, in real headless Chromium (Debian's /usr/bin/chromium, software WebGL):
spheres look the same as meshes and as sphere points (no seam), the φ(z) plot shows its curve,
an uploaded particle's preview is visible in every camera preset, a selected particle is
unmistakable, a replay opens its controls, downloads are named by the pile, and an idle page
draws no frames and gets no messages.

Each test fails with its fix switched off (checked once by hand: see the report of the change).
Scenes are small: software WebGL draws slowly.
"""

from __future__ import annotations

import contextlib
import io
import os
import time

import numpy as np
import pytest
from PIL import Image

from sdbd.app.export import CHROMIUM

pytestmark = [pytest.mark.browser, pytest.mark.slow]
if not os.path.exists(CHROMIUM):
    pytest.skip(f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)
pytest.importorskip("playwright.sync_api")

from sdbd.app import assets
from sdbd.app.export import BACKGROUND, configure_for_export, free_port, render, wait_until_drawn
from sdbd.app.framing import UNIT, CameraView, look_at_wxyz, panel_fraction
from sdbd.app.gui import run_javascript
from sdbd.app.scene import SphereStreamer
from sdbd.app.server import App
from sdbd.app.settings import RunSettings

from .browsers import CLICK, VIEWPORT, open_page
from .waiting import wait_for



@contextlib.contextmanager
def bare_server():
    """A viser server with the app's lights and its view script, nothing else."""
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        configure_for_export(server)
        run_javascript(server, assets.read_text("view.js"))
        yield server
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def connect(browser, server, width: int = 640, height: int = 400):
    page = browser.new_page(viewport={"width": width, "height": height})
    page.goto(f"http://127.0.0.1:{server.get_port()}/")
    (client,) = wait_for(lambda: tuple(server.get_clients().values())[:1], timeout=60)
    wait_for(lambda: page.evaluate("window.__sdbdView && window.__sdbdView.installed"), timeout=60)
    return page, client


def covered(image: np.ndarray) -> np.ndarray:
    """Pixels that differ clearly from the background."""
    return np.abs(image.astype(int) - np.array(BACKGROUND)).sum(axis=-1) > 30


def test_spheres_beyond_the_budget_look_like_the_meshes(browser, tmp_path):
    """Two 8 x 8 layers of spheres of radius 30, 90 apart, side by side: the left one is the
    older chunk, beyond the sphere budget (sphere points), the right one meshes. Seen from
    above, both cover the same share of their half and have the same mean colour: the old
    points (flat discs twice the diameter) covered about four times as much."""
    with bare_server() as server:
        page, client = connect(browser, server)
        streamer = SphereStreamer(server, "/pile", 64, sphere_budget=64)
        grid = np.array([[90.0 * i, 90.0 * j, 30.0] for i in range(8) for j in range(8)])
        centres = np.concatenate([grid, grid + [900.0, 0.0, 0.0]])
        streamer.append(centres, np.full(128, 30.0), np.zeros(128, dtype=np.int64))
        streamer.set_colours(np.tile(np.array([[200, 120, 60]], dtype=np.uint8), (128, 1)))
        streamer.flush()
        assert streamer._chunks[0].impostors and not streamer._chunks[1].impostors
        target = np.array([795.0, 315.0, 30.0]) * UNIT
        position = target + np.array([0.0, -1.0, 1150.0]) * UNIT
        view = CameraView(position, target, look_at_wxyz(position, target), np.radians(40.0))
        wait_until_drawn(client, view, size=(120, 60), timeout=300)
        image = render(client, view, 480, 240, timeout=300)
        Image.fromarray(image).save(tmp_path / "seam.png")  # to look at
        left, right = covered(image[:, :240]), covered(image[:, 240:])
        share = left.mean() / right.mean()
        assert right.mean() > 0.15 and 0.9 < share < 1.1, (left.mean(), right.mean())
        colour = image[:, :240][left].mean(axis=0) - image[:, 240:][right].mean(axis=0)
        assert np.abs(colour).max() < 20, colour  # lit the same way (measured: 14 of 255 at most)
        page.close()


def test_a_mesh_around_a_sphere_point_is_in_front_of_it(browser):
    """300 blue spheres drawn as meshes, then as sphere points, a tenth of them inside a yellow
    mesh sphere 4 % larger (the selection's highlight): the yellow covers about as much either
    way. A sphere point's depth computed from the projection in the shader lost ~1e-5 near 1,
    more than the 4 % gap, so the points hid the highlight (27 yellow pixels against 3706 over
    meshes; 3747 with the depth taken from the rasteriser's)."""
    from sdbd.app.framing import frame_pile
    from sdbd.app.scene import unit_sphere

    rng = np.random.default_rng(2)
    centres = np.column_stack([rng.uniform(0, 600, 300), rng.uniform(0, 600, 300), rng.uniform(30, 600, 300)])
    marked = centres[::10]
    view = frame_pile((600.0, 600.0), 630.0, aspect=1.0)
    shown = {}
    with bare_server() as server:
        page, client = connect(browser, server, 600, 600)
        vertices, faces = unit_sphere(2)
        server.scene.add_batched_meshes_simple(
            "/selected", vertices, faces,
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (len(marked), 1)),
            batched_positions=(marked * UNIT).astype(np.float32),
            batched_scales=np.full(len(marked), 1.04 * 30.0 * UNIT, dtype=np.float32),
            batched_colors=np.tile(np.array([255, 214, 0], dtype=np.uint8), (len(marked), 1)),
            lod="off", cast_shadow=False, receive_shadow=False)
        for budget in (None, 0):
            streamer = SphereStreamer(server, "/pile", 64, sphere_budget=budget)
            streamer.append(centres, np.full(300, 30.0), np.arange(300))
            streamer.set_colours(np.tile(np.array([[90, 120, 200]], dtype=np.uint8), (300, 1)))  # no yellow of its own
            streamer.flush()
            wait_until_drawn(client, view, size=(100, 100), timeout=300)
            shown[budget] = yellow(render(client, view, 300, 300, timeout=300))
            streamer.clear()
        page.close()
    assert shown[None] > 1000 and shown[0] > 0.85 * shown[None], shown


def test_frames_for_a_change_keep_to_their_time_and_the_rest_is_drawn_whole(browser):
    """With a frame budget no frame can meet (1 ms), a camera move is drawn at a lower pixel
    ratio, down to 0.3 of the screen's, and once the page rests one frame is drawn at the full
    ratio; the camera messages keep reporting the canvas's full size. A click on a panel over
    the view draws nothing (it used to wake the view for 0.4 s of frames)."""
    with bare_server() as server:
        page, client = connect(browser, server)
        streamer = SphereStreamer(server, "/pile", 64, sphere_budget=0)
        grid = np.array([[90.0 * i, 90.0 * j, 30.0] for i in range(8) for j in range(8)])
        streamer.append(grid, np.full(64, 30.0), np.zeros(64, dtype=np.int64))
        streamer.flush()
        width = page.evaluate("window.__sdbdView.canvas.width")
        page.evaluate("window.__sdbdView.targetMs = 1")
        for k in range(6):
            client.camera.position = tuple(np.array([300.0 + 40 * k, -900.0, 900.0]) * UNIT)
            client.camera.look_at = tuple(np.array([315.0, 315.0, 30.0]) * UNIT)
            time.sleep(0.3)
        wait_for(lambda: page.evaluate("window.__sdbdView.ratio") < 0.5, timeout=30)
        assert page.evaluate("window.__sdbdView.canvas.width") < 0.5 * width
        assert client.camera.image_width == width  # what the server sizes PNGs by
        wait_for(lambda: page.evaluate("window.__sdbdView.refined") >= 1, timeout=30)
        assert page.evaluate("window.__sdbdView.canvas.width") == width
        time.sleep(2.0)
        before = page.evaluate("window.__sdbdView.drawn")
        page.evaluate("""(function () {  // a panel over the view, as viser's are
            var panel = document.createElement("div");
            panel.style.cssText = "position:fixed;left:0;top:0;width:80px;height:80px;z-index:9999;background:#fff";
            document.body.appendChild(panel);
        })()""")
        for _ in range(12):  # over 3 s, so that viser's heartbeats (1 a second) fall in any wake
            page.mouse.move(20, 20)
            page.mouse.click(20, 20)
            time.sleep(0.25)
        assert page.evaluate("window.__sdbdView.drawn") == before
        page.close()


# ---- the app ---------------------------------------------------------------------------------

CHART = """() => Object.values(window.__viserTestpoints.uplots || {}).map(e => {
  const c = e.chart, x = c.data[0], y = c.data[1];
  return {n: x.length, x: [x[0], x[x.length - 1]], ymax: Math.max(...y), sx: [c.scales.x.min, c.scales.x.max],
          sy: [c.scales.y.min, c.scales.y.max]}; })"""


def small(count: int, **changes) -> RunSettings:
    """Spiky n = 2 particles (7 spheres) in a narrow cell: a dense pile of few spheres."""
    return RunSettings(n="2", count=str(count), seed="2", cell="600", **changes)


@pytest.fixture(scope="module")
def finished(warm_numba):
    """A finished pile of 60 particles (420 spheres)."""
    app = App(small(60), port=0, quiet=True, tick=0.1, analysis_interval=0.5)
    wait_for(lambda: app.worker.status().state == "done", timeout=180)
    wait_for(lambda: app.run.publish() == 0 and app.pile.particles_shown == 60)
    yield app
    app.close()


def client_view(client) -> CameraView:
    camera = client.camera
    return CameraView(np.asarray(camera.position), np.asarray(camera.look_at), np.asarray(camera.wxyz), camera.fov)


def seen(client, width: int = 450) -> np.ndarray:
    """What ``client`` shows left of the control panel (a render from its own camera)."""
    height = round(width * client.camera.image_height / client.camera.image_width)
    view = client_view(client)
    wait_until_drawn(client, view, size=(width // 4, height // 4), timeout=300)
    image = render(client, view, width, height, timeout=300)
    return image[:, : round(width * (1 - panel_fraction(client.camera.image_width)))]


def test_the_phi_plot_shows_its_curve(browser, warm_numba):
    """During and after a run watched at a speed limit, the plot's axes hold its data (they
    stayed at the empty plot's ranges, a blank plot, when only the data changed)."""
    app = App(small(300), port=0, quiet=True, tick=0.1, analysis_interval=0.5, start=False)
    try:
        page, _ = open_page(browser, app)
        app.worker.speed_limit = 60
        page.get_by_role("button", name="Start new pile").click(timeout=CLICK)
        checked = 0
        while app.worker.status().state != "done" or checked < 2:
            time.sleep(1.0)
            z, phi = app.gui.gui_phi_plot.data
            if len(z) < 3:
                continue
            wait_for(lambda: page.evaluate(CHART)[0]["n"] >= len(z), timeout=30)
            (chart,) = [c for c in page.evaluate(CHART) if c["n"] > 2][:1]
            assert chart["sx"][0] is not None and chart["sx"][0] <= chart["x"][0] + 1e-6, chart
            assert chart["sx"][1] >= chart["x"][1] - 1e-6, chart
            assert chart["sy"][0] <= 0.0 and chart["sy"][1] >= chart["ymax"], chart
            checked += 1
        assert f"at {app.pile.figures.particles:,} particles" in app.gui.gui_phi_plot.title
        page.close()
    finally:
        app.close()


def preview_pixels(image: np.ndarray) -> int:
    """Pixels of the preview's second sphere (the palette's orange, lit), not in the viridis
    colours of the pile coloured by height."""
    rgb = image.reshape(-1, 3).astype(int)
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    return int(np.sum((r > 110) & (g < 0.6 * r) & (b < 0.3 * r)))


def test_an_uploaded_particle_is_visible_in_every_preset(browser, finished, tmp_path):
    app = finished
    page, client = open_page(browser, app)
    try:
        app.run.set_colour_mode("height")
        app.run.load_custom_shape("trimer.txt", b"-60 0 0 30\n0 0 0 30\n60 0 0 30\n")
        assert app.preview.corners() is not None
        for preset in ("follow", "top", "side", "isometric"):
            app.camera.preset(client, preset)
            wait_for(lambda: np.allclose(client.camera.position, app.camera.view(preset, app.camera.window(client)).position,
                                         atol=1e-3), timeout=60)
            image = seen(client, width=900)  # the preview is small: at 450 wide it was 28-40 pixels
            Image.fromarray(image).save(tmp_path / f"preview-{preset}.png")  # to look at
            assert preview_pixels(image) > 30, preset
    finally:
        app.preview.clear()
        app.run.set_colour_mode("particle")
        page.close()


def coloured(image: np.ndarray) -> int:
    """Pixels of a colour (not the greys of the background, the floor and the cell's lines)."""
    rgb = image.reshape(-1, 3).astype(int)
    return int(np.sum(rgb.max(axis=1) - rgb.min(axis=1) > 40))


def yellow_mask(image: np.ndarray) -> np.ndarray:
    """Where the image shows the selection's yellow, lit or in shade (the hue: red and green
    high, blue low)."""
    rgb = image.astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 40) & (g > 0.6 * r) & (g < 1.1 * r) & (b < 0.55 * r) & (rgb.max(axis=-1) - rgb.min(axis=-1) > 40)


def yellow(image: np.ndarray) -> int:
    """Pixels of the selection's yellow."""
    return int(yellow_mask(image).sum())


def projected(client, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (x right, y down) of ``points`` (engine units) in ``client``'s canvas,
    from the camera the browser reports (OpenCV convention; ``fov`` is the vertical one)."""
    camera = client.camera
    w, x, y, z = camera.wxyz
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    local = (points * UNIT - np.asarray(camera.position)) @ rotation  # columns: right, down, forward
    focal = 0.5 * camera.image_height / np.tan(0.5 * camera.fov)
    return np.stack([0.5 * camera.image_width + focal * local[:, 0] / local[:, 2],
                     0.5 * camera.image_height + focal * local[:, 1] / local[:, 2]], axis=1)


def test_a_tall_window_frames_the_whole_pile(browser, finished):
    """In a portrait window the pile's bounding box projects inside the canvas in every preset
    (the view was framed for the 16:10 window assumed before the browser reports its size, and
    cut the pile's sides off)."""
    app = finished
    page, client = open_page(browser, app, viewport={"width": 600, "height": 1000})
    try:
        lx, ly = app.pile.box
        corners = np.array([[x, y, z] for x in (0.0, lx) for y in (0.0, ly) for z in (0.0, app.pile.top)])
        wait_for(lambda: client.camera.image_height > client.camera.image_width, timeout=30)

        def inside() -> bool:
            pixels = projected(client, corners)
            return bool(np.all(pixels >= 0) and np.all(pixels <= [client.camera.image_width, client.camera.image_height]))

        wait_for(inside, timeout=30)  # as the page opens (following the pile)
        for preset in ("isometric", "side", "top"):
            app.camera.preset(client, preset)
            wait_for(lambda: np.allclose(client.camera.position, app.camera.view(preset, app.camera.window(client)).position,
                                         atol=1e-3), timeout=60)
            assert inside(), (preset, projected(client, corners), client.camera.image_width, client.camera.image_height)
    finally:
        page.close()


def test_an_upload_button_is_shown_only_where_it_applies(browser, finished):
    """*Upload cluster or mesh* shows for a cluster or mesh file only, *Upload size table* for
    a size table only: viser's upload buttons ignore ``visible`` (both showed for every shape)."""
    app = finished
    page, client = open_page(browser, app)
    form = app.gui.form
    particle = page.get_by_role("button", name="Upload cluster or mesh")
    table = page.get_by_role("button", name="Upload size table")
    try:
        page.get_by_label("Particle").first.wait_for(timeout=60_000)
        steps = (("Particle", "spiky", particle, False), ("Particle", "cluster file", particle, True),
                 ("Particle", "mesh file", particle, True), ("Particle", "rod", particle, False),
                 ("Sizes", "one size", table, False), ("Sizes", "table", table, True), ("Sizes", "normal", table, False))
        for field, choice, button, shown in steps:  # (an earlier test may have left a file chosen)
            page.get_by_label(field).first.click(timeout=CLICK)
            page.get_by_role("option", name=choice, exact=True).click(timeout=CLICK)
            button.wait_for(state="visible" if shown else "hidden", timeout=30_000)
            assert button.is_visible() == shown, (field, choice)
        assert not particle.is_visible()
    finally:
        form.gui_particle.value, form.gui_size_kind.value = "spiky", "one size"
        page.close()


def test_a_selected_particle_is_unmistakable(browser, finished, tmp_path):
    """All spheres of the selected particle turn yellow and nothing else in the view looks like
    them (the pile is dimmed: the palette's own yellow fades); *alone* hides the pile, *ghosted*
    shows the particle through it. (The translucent shell of before turned ~150 pixels yellow
    or tinted, its front sphere only; without the dimming the palette's yellow particles looked
    selected too.)"""
    app = finished
    page, client = open_page(browser, app)
    try:
        centres, radii, particle, _ = app.streamer.arrays()
        index = int(particle[np.argmax(centres[:, 2])])
        app.camera.preset(client, "isometric")
        time.sleep(1.0)
        before = seen(client)
        app.selection.select(index)
        selected = seen(client)
        app.gui.gui_selection_display.value = "alone"
        alone = seen(client)
        app.gui.gui_selection_display.value = "with the pile ghosted"
        ghosted = seen(client)
        for name, image in (("selected", selected), ("alone", alone), ("ghosted", ghosted)):
            Image.fromarray(image).save(tmp_path / f"selection-{name}.png")  # to look at
        assert yellow(alone) > 150 and yellow(alone) > 0.8 * coloured(alone)  # the particle alone
        assert yellow(before) > 0  # the palette has a yellow of its own
        particle, shown = yellow_mask(alone), yellow_mask(selected)
        assert (shown & particle).sum() > 0.6 * particle.sum(), ((shown & particle).sum(), particle.sum())  # its spheres, yellow where seen
        assert (shown & ~particle).sum() < 0.25 * particle.sum(), ((shown & ~particle).sum(), particle.sum())  # nothing else
        assert yellow(ghosted) > 0.8 * yellow(alone)  # seen through the ghosted pile
        pile = np.abs(ghosted.astype(int) - alone.astype(int)).sum(axis=-1) > 20
        assert pile.sum() > 3 * yellow(alone)  # the pile is still there, ghosted
    finally:
        app.selection.clear()
        page.close()


def test_a_replay_opens_its_controls_play_at_the_end_restarts_and_close_restores_the_camera(browser, finished):
    app = finished
    page, client = open_page(browser, app)
    try:
        slider = page.get_by_role("slider").first
        assert not slider.is_visible()  # the replay folder starts closed
        app.camera.preset(client, "isometric")
        wait_for(lambda: np.allclose(client.camera.position,
                                     app.camera.view("isometric", app.camera.window(client)).position, atol=1e-3), timeout=60)
        before = np.asarray(client.camera.position).copy()
        app.selection.select(40)
        page.get_by_role("button", name="Replay this particle").click(timeout=CLICK)
        wait_for(lambda: app.replays.state is not None, timeout=60)
        slider.wait_for(state="visible", timeout=30_000)
        wait_for(lambda: slider.bounding_box() is not None
                 and 0 <= slider.bounding_box()["y"] < VIEWPORT["height"] - 20, timeout=30)  # scrolled to
        state = app.replays.state
        app.gui.gui_fps.value = 5  # slow enough that the test sees it playing
        app.gui.gui_frames_per_event.value = 1
        app.replays.seek(state.replay.n_events)
        page.get_by_role("checkbox", name="Play").click(timeout=CLICK)
        wait_for(lambda: state.playing, timeout=30)
        assert state.position < state.replay.n_events  # restarted from the beginning
        wait_for(lambda: not state.playing, timeout=120)
        page.get_by_role("button", name="Close replay").click(timeout=CLICK)
        wait_for(lambda: app.replays.state is None, timeout=30)
        wait_for(lambda: np.allclose(client.camera.position, before, atol=1e-3), timeout=60)
    finally:
        app.replays.close()
        app.selection.clear()
        page.close()


def test_downloads_are_named_by_the_pile(browser, finished):
    app = finished
    page, client = open_page(browser, app, accept_downloads=True)
    try:
        with page.expect_download(timeout=60_000) as download:
            page.get_by_role("button", name="Download pile (.npz)").click(timeout=CLICK)
        assert download.value.suggested_filename == "spiky-n2-dphi0.01-seed2-60.npz"
        with page.expect_download(timeout=300_000) as download:
            page.get_by_role("button", name="Save view as PNG").click(timeout=CLICK)
        assert download.value.suggested_filename == "spiky-n2-dphi0.01-seed2-60-view.png"
        image = np.asarray(Image.open(download.value.path()).convert("RGB"))
        assert image.shape[0] > client.camera.image_height  # the colour bar and caption below the view
        with page.expect_download(timeout=300_000) as download:
            page.get_by_role("button", name="Export pile as offline HTML").click(timeout=CLICK)
        assert download.value.suggested_filename == "spiky-n2-dphi0.01-seed2-60.html"
    finally:
        page.close()


def test_an_idle_page_draws_no_frames_and_gets_no_messages(browser, finished):
    """Nothing changes: the page draws no frame (viser's heartbeat asks for one a second) and
    the server sends nothing."""
    app = finished
    page, client = open_page(browser, app)
    sent = []
    queue = app.server._websock_server.queue_message
    try:
        seen(client)  # the scene has arrived and been drawn
        time.sleep(3.0)
        app.server._websock_server.queue_message = lambda message: (sent.append(type(message).__name__), queue(message))
        start = page.evaluate("[window.__sdbdView.drawn, window.__sdbdView.skipped]")
        time.sleep(8.0)
        end = page.evaluate("[window.__sdbdView.drawn, window.__sdbdView.skipped]")
        assert end[0] == start[0], (start, end)  # no frame drawn
        assert end[1] - start[1] >= 4, (start, end)  # the heartbeats came and were skipped
        assert sent == [], sent
    finally:
        app.server._websock_server.queue_message = queue
        page.close()
