"""Exports: a PNG of the 3D view through headless Chromium, offline HTML pages, and the app's
one-click downloads (`Exports`).

`screenshot` builds the pile's scene on a private viser server on a free port, opens it in
Debian's ``/usr/bin/chromium`` (software WebGL: no GPU needed), and asks that client for a render
of the requested size from a camera that frames the whole pile. `pile_html` and `replay_html`
record a scene with viser's serializer into one self-contained page that plays from ``file://``
(a replay drawn as the app draws it, with the event text beside the particle).

Software rendering is slow (measured here, shadows and environment map off, 2 cores): a render
takes about 1.5 s for 2 600 spheres, 11 s for 20 000 and 40 s for 10^5, and loading the scene into
the browser (until two small previews agree) as long again or longer (85 s for 10^5).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import shutil
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import assets
from .colours import FIXED
from .framing import UNIT, CameraView, frame_pile, frame_points
from .scene import CellOutline, SphereStreamer, fixed_streamer

log = logging.getLogger("sdbd.app")

CHROMIUM = "/usr/bin/chromium"
BACKGROUND = (246, 247, 249)
CITATION = (
    'N. Topic &amp; T. P&ouml;schel, "Steepest descent ballistic deposition of complex shaped '
    'particles", J. Comput. Phys. 308 (2016) 421&ndash;437'
)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


def chromium_path() -> str | None:
    """The Chromium executable: ``$SDBD_CHROMIUM``, Debian's ``/usr/bin/chromium``, or on PATH."""
    for candidate in (os.environ.get("SDBD_CHROMIUM"), CHROMIUM, shutil.which("chromium")):
        if candidate and os.path.exists(candidate):
            return candidate
    return None


def chromium_flags(width: int, height: int, user_data_dir: str) -> list[str]:
    """Flags for headless Chromium with software WebGL (SwiftShader), no network chatter."""
    return [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--mute-audio",
        f"--user-data-dir={user_data_dir}",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--window-size={width},{height}",
    ]


@contextlib.contextmanager
def headless_client(server, width: int, height: int, timeout: float = 60.0):
    """Open ``server`` in headless Chromium and yield its `viser.ClientHandle`."""
    executable = chromium_path()
    if executable is None:
        raise RuntimeError(
            f"headless export needs Chromium ({CHROMIUM}; Debian package 'chromium') or "
            "$SDBD_CHROMIUM pointing at a Chromium executable"
        )
    before = set(server.get_clients())
    url = f"http://127.0.0.1:{server.get_port()}/"
    noisy = logging.getLogger("websockets.server")
    level = noisy.level
    noisy.setLevel(logging.CRITICAL)  # Chromium's speculative connections fail their handshake
    profile = tempfile.mkdtemp(prefix="sdbd-chromium-")
    process = subprocess.Popen(
        [executable, *chromium_flags(width, height, profile), url],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + timeout
        client = None
        while client is None:
            fresh = [c for cid, c in server.get_clients().items() if cid not in before]
            if fresh:
                client = fresh[0]
                break
            if process.poll() is not None:
                raise RuntimeError(f"Chromium exited with code {process.returncode} before connecting")
            if time.monotonic() > deadline:
                raise TimeoutError(f"Chromium did not connect to {url} within {timeout:g} s")
            time.sleep(0.05)
        yield client
    finally:
        noisy.setLevel(level)
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        shutil.rmtree(profile, ignore_errors=True)


def configure_for_export(server) -> None:
    """Cheap lighting for software WebGL: no shadows, no environment map (10x faster)."""
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    server.scene.configure_environment_map(hdri=None)


def set_camera_range(target, view: CameraView, extent: float) -> None:
    """Near/far planes (scene units) suited to a scene of size ``extent`` seen from ``view``."""
    distance = float(np.linalg.norm(view.position - view.look_at))
    target.near = max(0.01, 0.001 * distance)
    target.far = max(1000.0, 4.0 * (distance + extent))


def composite(rgba: np.ndarray, background=BACKGROUND) -> np.ndarray:
    """(H, W, 3) uint8 of an RGB or RGBA render, composited on ``background``."""
    rgba = np.asarray(rgba)
    if rgba.shape[-1] == 3:
        return rgba.astype(np.uint8)
    alpha = rgba[..., 3:4].astype(np.float64) / 255.0
    out = rgba[..., :3] * alpha + np.array(background, dtype=np.float64) * (1.0 - alpha)
    return np.round(out).astype(np.uint8)


def render(client, view: CameraView, width: int, height: int, background=BACKGROUND,
           timeout: float = 600.0) -> np.ndarray:
    """(H, W, 3) uint8 render of ``client``'s scene from ``view``, composited on ``background``."""
    rgba = client.get_render(
        height, width, wxyz=view.wxyz, position=view.position, fov=view.fov,
        transport_format="png", timeout=timeout,
    )
    return composite(rgba, background)


def wait_until_drawn(client, view: CameraView, tries: int = 8, size: tuple[int, int] = (96, 72),
                     timeout: float = 600.0) -> int:
    """Render small previews until two in a row agree: the browser builds the sphere batches of
    a scene it just received over a few frames, and a capture taken too early misses some.
    Returns the number of previews."""
    width, height = size
    previous = None
    for attempt in range(1, tries + 1):
        image = render(client, view, width, height, timeout=timeout).astype(np.int16)
        if previous is not None and np.abs(image - previous).max() <= 2:
            return attempt
        previous = image
    return tries


def write_png(path, image: np.ndarray) -> None:
    """Write the image as a PNG, atomically (a failed write leaves no half file)."""
    from sdbd.atomic import atomic_write

    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "wb") as handle:
        handle.write(png_bytes(image))


def png_bytes(image: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


def _font(size: int):
    """DejaVu Sans (shipped with matplotlib: it has Δ and φ), else Pillow's own font."""
    from PIL import ImageFont

    try:
        from matplotlib import font_manager

        return ImageFont.truetype(font_manager.findfont("DejaVu Sans", fallback_to_default=True), size)
    except Exception:  # pragma: no cover - matplotlib is a dependency
        return ImageFont.load_default(size=size)


def annotate(image: np.ndarray, legend=None, caption: str = "") -> np.ndarray:
    """The image with a strip below it: the colour mode's legend (`sdbd.app.colours.Legend`: a
    colour bar with its ticks, or swatches) and a caption line (what the pile is)."""
    from PIL import Image, ImageDraw

    height, width = image.shape[:2]
    font = _font(max(11, min(18, width // 60)))
    line = int(font.size * 1.45)
    margin = max(8, width // 80)
    rows = 0
    if legend is not None:
        rows += (2 if legend.stops else 0) + (1 if legend.swatches else 0) + 1 + (1 if legend.fixed else 0)
    rows += 1 if caption else 0
    if rows == 0:
        return image
    strip = Image.new("RGB", (width, rows * line + 2 * margin), BACKGROUND)
    draw = ImageDraw.Draw(strip)
    y = margin
    text_colour = (40, 44, 52)
    if legend is not None and legend.stops:
        bar = np.asarray(legend.stops, dtype=np.float64)
        span = width - 2 * margin
        t = np.linspace(0.0, len(bar) - 1.0, span)
        low = np.floor(t).astype(int).clip(0, len(bar) - 1)
        high = np.minimum(low + 1, len(bar) - 1)
        colours = np.round(bar[low] + (bar[high] - bar[low]) * (t - low)[:, None]).astype(np.uint8)
        strip.paste(Image.fromarray(np.repeat(colours[None], int(0.7 * line), axis=0)), (margin, y))
        y += line
        for k, tick in enumerate(legend.ticks):
            x = margin + span * k / max(len(legend.ticks) - 1, 1)
            left = x - draw.textlength(tick, font=font) * (k / max(len(legend.ticks) - 1, 1))
            draw.text((left, y), tick, fill=text_colour, font=font)
        y += line
    if legend is not None and legend.swatches:
        x = margin
        for colour, name in legend.swatches:
            draw.rectangle((x, y + 2, x + line - 6, y + line - 4), fill=tuple(colour))
            x += line - 2
            if name:
                draw.text((x, y), name, fill=text_colour, font=font)
                x += draw.textlength(name, font=font) + line // 2
        y += line
    if legend is not None:
        draw.text((margin, y), legend.text, fill=text_colour, font=font)
        y += line
    if legend is not None and legend.fixed:
        draw.rectangle((margin, y + 2, margin + line - 6, y + line - 4), fill=tuple(int(c) for c in FIXED))
        draw.text((margin + line - 2, y), legend.fixed, fill=text_colour, font=font)
        y += line
    if caption:
        draw.text((margin, y), caption, fill=text_colour, font=font)
    return np.concatenate([image[..., :3], np.asarray(strip)], axis=0)


@dataclass(frozen=True)
class Camera:
    """A camera given on the command line: ``AZIMUTH,ELEVATION[,ZOOM]`` in degrees."""

    azimuth: float = 35.0
    elevation: float = 22.0
    zoom: float = 1.0

    @classmethod
    def parse(cls, text: str | None) -> Camera:
        from sdbd.errors import ConfigError

        if not text:
            return cls()
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if not 2 <= len(values) <= 3 or not all(math.isfinite(v) for v in values):
            raise ConfigError("camera", text, "AZIMUTH,ELEVATION[,ZOOM] in degrees, e.g. 35,22 or 35,22,1.5")
        if len(values) == 3 and values[2] <= 0:
            raise ConfigError("camera", text, "a zoom > 0")
        if not -90 <= values[1] <= 90:
            raise ConfigError("camera", text, "an elevation in [-90, 90] degrees")
        return cls(*values)

    def view(self, box, top: float, width: int, height: int, unit: float = UNIT) -> CameraView:
        return frame_pile(box, top, aspect=width / height, azimuth=self.azimuth,
                          elevation=self.elevation, zoom=self.zoom, unit=unit)

    def unit_for(self, box, top: float, width: int, height: int) -> float:
        """Scene units per engine unit: `UNIT`, smaller for piles so tall that the render
        camera's fixed far plane (1000 scene units) would clip them."""
        view = self.view(box, top, width, height, unit=1.0)
        reach = float(np.linalg.norm(view.position - view.look_at)) + math.hypot(*box, max(top, 1.0))
        return min(UNIT, 900.0 / reach)


def build_pile(server, centres, radii, particle, box, *, colour: str = "particle",
               particle_count: int | None = None, contacts=None, colours=None, species=None,
               chunk_size: int = 4096, material: str = "standard", lod: str = "off",
               unit: float = UNIT) -> tuple[SphereStreamer, SphereStreamer]:
    """Add a whole pile to ``server``'s scene (chunks, cell outline, floor); ``colours`` (N, 3)
    uint8, if given, replace the colour mode's. Its fixed spheres (particle index -1: walls, a
    rough floor, boundary spheres) are drawn ghosted (`fixed_streamer`). Returns the particles'
    streamer and the fixed spheres'."""
    fixed = np.asarray(particle) < 0
    ghosts = fixed_streamer(server, chunk_size=chunk_size, material=material, lod=lod, unit=unit)
    if fixed.any():
        ghosts.append(centres[fixed], radii[fixed], particle[fixed])
        ghosts.flush()
        centres, radii, particle = centres[~fixed], radii[~fixed], particle[~fixed]
        colours = None if colours is None else np.asarray(colours)[~fixed]
    streamer = SphereStreamer(server, "/pile", chunk_size, material=material, lod=lod, unit=unit)
    top = float(np.max(centres[:, 2] + radii)) if len(radii) else 0.0
    streamer.set_colouring(
        mode=colour,
        height_scale=max(top, 1.0),
        particle_count=int(particle_count or (particle.max() + 1 if len(particle) else 1)),
        contacts=contacts,
        species=species,
    )
    streamer.append(centres, radii, particle)
    if colours is not None:
        streamer.set_colours(colours)
    streamer.flush()
    CellOutline(server, box, max(top, 0.1 * min(box)), unit=unit)
    return streamer, ghosts


def screenshot(
    out,
    centres: np.ndarray,
    radii: np.ndarray,
    particle: np.ndarray,
    box: tuple[float, float],
    *,
    width: int = 1280,
    height: int = 960,
    camera: Camera | None = None,
    colour: str = "particle",
    contacts=None,
    species=None,
    timeout: float = 600.0,
    caption: str | None = None,
) -> dict:
    """Write a PNG of the pile (with a ``caption``: and the colour mode's legend, in the strip
    of `annotate` below it); returns timings in seconds (``scene``, ``browser``, ``render``)."""

    camera = camera or Camera()
    top = float(np.max(centres[:, 2] + radii)) if len(radii) else 0.0
    unit = camera.unit_for(box, top, width, height)
    view = camera.view(box, top, width, height, unit)
    extent = math.hypot(*box, top) * unit
    t0 = time.monotonic()
    server = _private_server()
    try:
        configure_for_export(server)
        streamer, ghosts = build_pile(server, centres, radii, particle, box, colour=colour, contacts=contacts,
                              species=species, material="standard", unit=unit)
        set_camera_range(server.initial_camera, view, extent)
        server.initial_camera.position = view.position
        server.initial_camera.look_at = view.look_at
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.initial_camera.fov = view.fov
        t1 = time.monotonic()
        with headless_client(server, width, height) as client:
            wait_until_drawn(client, view, timeout=timeout)
            t2 = time.monotonic()
            image = render(client, view, width, height, timeout=timeout)
            t3 = time.monotonic()
    finally:
        _stop(server)
    if caption is not None:
        from .colours import legend

        radius = float(np.max(radii)) if len(radii) else None
        image = annotate(image, legend(streamer.colouring, radius, ghosts.count), caption)
    write_png(out, image)
    return {"scene": t1 - t0, "browser": t2 - t1, "render": t3 - t2, "spheres": len(radii)}


# --------------------------------------------------------------------------- offline HTML


def _template_parts() -> tuple[str, str]:
    text = assets.read_text("export_template.html")
    head = text.split("<!-- HEAD -->", 1)[1].split("<!-- /HEAD -->", 1)[0]
    body = text.split("<!-- BODY -->", 1)[1].split("<!-- /BODY -->", 1)[0]
    return head, body


def brand_page(page: str, title: str, caption: str) -> str:
    """Put sdbd's title, favicon and caption (static/export_template.html) on a viser page."""
    import html

    head, body = _template_parts()
    values = {
        "{title}": html.escape(title),
        "{favicon}": assets.data_uri("favicon.svg"),
        "{logo}": assets.data_uri("logo_small.svg"),
        "{caption}": caption,
        "{citation}": CITATION,
    }
    for key, value in values.items():
        head, body = head.replace(key, value), body.replace(key, value)
    page = page.replace("<title>Viser</title>", "", 1)
    start = page.find('<link\n      rel="icon"')
    if start >= 0:  # drop viser's own favicon
        end = page.find("/>", start)
        page = page[:start] + page[end + 2:]
    cut = page.index("</head>")
    page = page[:cut] + head + page[cut:]
    body_at = page.find("<body")
    if body_at >= 0:
        body_at = page.index(">", body_at) + 1
        page = page[:body_at] + body + page[body_at:]
    return page


def _private_server():
    """A viser server on a free local port, without its start-up banner."""
    import io

    import viser

    from .gui import run_javascript

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    run_javascript(server, assets.read_text("view.js"))  # sphere points drawn as spheres (also offline)
    return server


def _stop(server) -> None:
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def _place_camera(server, box, top: float, camera: Camera | None = None) -> None:
    view = (camera or Camera()).view(box, top, 5, 4)  # fits most windows
    set_camera_range(server.initial_camera, view, math.hypot(*box, top) * UNIT)
    server.initial_camera.position = view.position
    server.initial_camera.look_at = view.look_at
    server.initial_camera.up = (0.0, 0.0, 1.0)
    server.initial_camera.fov = view.fov


def pile_html(centres, radii, particle, box, *, colour: str = "particle", contacts=None,
              colours=None, caption: str = "", title: str = "sdbd pile") -> str:
    """A self-contained HTML page showing the pile (opens from file://)."""
    server = _private_server()
    try:
        top = float(np.max(centres[:, 2] + radii)) if len(radii) else 0.0
        _place_camera(server, box, top)
        build_pile(server, centres, radii, particle, box, colour=colour, contacts=contacts,
                   colours=colours)
        page = server.get_scene_serializer().as_html()
    finally:
        _stop(server)
    return brand_page(page, title, caption)


def replay_html(replay, pile_centres, pile_radii, box, *, frames_per_event: int = 6,
                fps: float = 24.0, max_frames: int = 3000, caption: str = "",
                title: str = "sdbd descent replay") -> str:
    """A self-contained HTML animation of a traced descent, drawn as the app draws it: the pile
    near the path ghosted, the touched spheres highlighted and labelled, the rotation axis, the
    centre-of-mass path, and the event text beside the particle; the camera frames the path."""
    from .replay_control import moment
    from .replay_scene import ReplayScene

    server = _private_server()
    try:
        scene = ReplayScene(server, replay, pile_centres, pile_radii, near=True)
        end = replay.spheres_at(replay.n_events)
        start = replay.spheres_at(0)
        points = np.concatenate([end, start if start[:, 2].min() - end[:, 2].max() < 1500 else end + [0, 0, 1500]])
        size = float(np.ptp(points, axis=0).max()) + 2 * float(replay.radii.max())
        view = frame_points(points, distance=max(2.5 * size, 600.0))
        set_camera_range(server.initial_camera, view, size * UNIT)
        server.initial_camera.position = view.position
        server.initial_camera.look_at = view.look_at
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.initial_camera.fov = view.fov
        events = replay.n_events
        per_event = max(1, min(frames_per_event, max_frames // max(events, 1)))
        serializer = server.get_scene_serializer()
        for k in range(events):
            for s in range(per_event):
                position = k + s / per_event
                scene.show(position, moment(replay, position)[1])
                serializer.insert_sleep(0.6 if s == 0 else 1.0 / fps)  # linger after each event
        scene.show(float(events), moment(replay, float(events))[1])
        serializer.insert_sleep(3.0)
        page = serializer.as_html()
    finally:
        _stop(server)
    return brand_page(page, title, caption)


# --------------------------------------------------------------------------- the app's downloads


class Exports:
    """The app's one-click downloads: the 3D view as PNG, the pile as offline HTML or as an sdbd
    pile file, the replay shown as offline HTML. Each file is sent to the browser that asked and
    saved at once, named by the pile's parameters (`download_stem`); a failure shows one toast
    in that browser.

    Parameters
    ----------
    pile : the `sdbd.app.pile_view.PileView` shown.
    worker : the engine thread (the deposition's own pile file).
    gui : the panels (``notify``, ``show_message``, ``replay_timing``, ``png_caption``).
    replay_state : ``() -> ReplayState | None``: the replay shown.
    names : the user's name of a kept upload from its path (the pile file's metadata).
    """

    def __init__(self, pile, worker, gui, replay_state, names=lambda path: path) -> None:
        self.names = names  # the user's name of a kept upload, from its path
        self.pile = pile
        self.worker = worker
        self.gui = gui
        self.replay_state = replay_state

    def _send(self, client, name: str, data: bytes) -> None:
        if client is not None:
            client.send_file_download(name, data, save_immediately=True)

    def _failed(self, client, title: str, error: Exception) -> None:
        log.exception(title)
        self.gui.show_message(f"{title}: {type(error).__name__}: {error}", "error")
        self.gui.notify(client, title, str(error), "error")

    def download_stem(self) -> str:
        """The name of the pile's downloads, from its parameters: ``spiky-n3-dphi0.01-seed1-4000``
        (a deposition: shape, n, Δφ, seed, particles settled), or the opened file's stem."""
        from .settings import file_name_stem

        pile = self.pile
        if pile.opened is not None:
            return Path(pile.opened.name).name.split(".")[0] or "pile"
        stem = file_name_stem(pile.config)
        settled = pile.particles_shown
        if settled != pile.config.count:  # a pile still growing, paused or stopped
            stem += f"-at{settled}"
        return stem

    def caption(self) -> str:
        """What the pile shown is, in a line (the PNG's and the HTML page's caption)."""
        pile = self.pile
        if pile.opened is not None:
            return f"{pile.opened.name}; {pile.opened.packing.n_particles:,} particles"
        from .settings import describe_config

        return describe_config(pile.config) + f"; {pile.particles_shown:,} settled"

    def save_view_png(self, client, width: int | None = None, height: int | None = None) -> bytes | None:
        """Render ``client``'s current view of the 3D scene and download it as PNG: the part of
        the canvas the control panel does not cover (the views the app sets put the pile in its
        middle), composited on the background."""
        from .framing import panel_fraction

        if client is None:
            return None
        try:
            width = width or int(client.camera.image_width or 1280)
            height = height or int(client.camera.image_height or 960)
            self.gui.notify(client, "Saving the view", "rendering the PNG…")
            rgba = np.asarray(client.get_render(height, width, transport_format="png", timeout=300))
            keep = max(1, int(round(width * (1.0 - panel_fraction(width)))))
            image = composite(rgba[:, :keep])
            if self.gui.png_annotated():
                image = annotate(image, self.pile.legend(), self.caption())
            data = png_bytes(image)
            name = f"{self.download_stem()}-view.png"
            self._send(client, name, data)
            self.gui.notify(client, "Saved the view", f"{name}, {image.shape[1]} x {image.shape[0]} pixels")
            return data
        except Exception as error:
            self._failed(client, "Saving the view failed", error)
            return None

    def pile_html(self, client) -> str | None:
        pile = self.pile
        try:
            centres, radii, particle, colours = pile.streamer.arrays()
            if self.replay_state() is not None:  # the pile's own colours, not the replay's dimming
                colours = pile.streamer.colouring.colours(centres, radii, particle)
            fixed = pile.fixed.arrays()  # the walls and floor first, as in the engine's files
            centres, radii, particle, colours = (np.concatenate([f, p]) for f, p in zip(fixed, (centres, radii, particle, colours)))
            page = pile_html(centres, radii, particle, pile.box, colours=colours, caption=self.caption())
            self._send(client, f"{self.download_stem()}.html", page.encode("utf-8"))
            return page
        except Exception as error:
            self._failed(client, "HTML export failed", error)
            return None

    def pile_file(self, client) -> bytes | None:
        """The pile as an sdbd pile file, with its run's parameters as metadata (opening it
        again sets the page's fields to them)."""
        from sdbd.packing_files import save_pile

        from .settings import settings_metadata

        pile = self.pile
        try:
            if pile.opened is not None:
                packing = pile.opened.packing
                metadata = {**pile.opened.metadata, "source": pile.opened.name, "settled": packing.n_particles}
            else:
                from sdbd.cli.deposit import fixed_metadata

                packing, fixed = self.worker.with_deposition(lambda d: (d.packing(), fixed_metadata(d)))
                config = pile.config
                metadata = {"shape": config.shape.name, "spheres_per_particle": len(config.shape.radii),
                            "count": config.count, "dphi": config.dphi, "seed": config.seed,
                            "settled": packing.n_particles,
                            "settings": settings_metadata(pile.settings, self.names), **fixed}
            with tempfile.TemporaryDirectory(prefix="sdbd-") as folder:
                path = Path(folder) / "pile.npz"
                save_pile(path, packing, metadata)
                data = path.read_bytes()
            self._send(client, f"{self.download_stem()}.npz", data)
            return data
        except Exception as error:
            self._failed(client, "Pile download failed", error)
            return None

    def replay_html(self, client) -> str | None:
        state = self.replay_state()
        if state is None:
            return None
        try:
            fps, per_event = self.gui.replay_timing()
            page = replay_html(state.replay, state.pile_centres, state.pile_radii, self.pile.config.cell.box,
                               frames_per_event=per_event, fps=fps, caption=state.replay.summary())
            name = f"{self.download_stem()}-replay-{state.replay.trace.settled.index}.html"
            self._send(client, name, page.encode("utf-8"))
            return page
        except Exception as error:
            self._failed(client, "Replay export failed", error)
            return None
