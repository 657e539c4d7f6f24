"""The GUI panels: deposition settings and controls, opening a pile file, live figures, view and
camera, exports, the selected particle, the descent replay, help.

`Gui` owns every handle: the rest of the app reads the settings and shows its results through
the methods below (``read_config``, ``show_status``, ``show_replay_position``, ...) and never
touches a handle. Each callback delegates to one of the app's controllers (``sdbd.app.run``,
``sdbd.app.camera``, ``app.exports``, ``app.replays``, ``sdbd.app.selection``). Callbacks run on viser's
thread pool; a value the app sets here never calls the app back (`_quietly`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sdbd.config import Cell, Config
from sdbd.errors import ConfigError
from sdbd.packing import Packing
from sdbd.packing_files import load_pile, read_packing
from sdbd.reading import head
from sdbd.shape_library import LIBRARY
from sdbd.shapes import Shape

from . import assets
from .scene import COLOUR_LABELS, COLOUR_MODES, SPHERE_BUDGET

if TYPE_CHECKING:  # pragma: no cover
    from .server import App

log = logging.getLogger("sdbd.app")

BUILT_IN = tuple(LIBRARY)
"""The library's shapes (sdbd.shape_library), chosen by name with their default parameters."""
SHAPES = BUILT_IN + ("custom",)
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")
"""Uploads with these suffixes are meshes, converted to clusters by sdbd.mesh (sdbd[mesh])."""
PAPER_URL = "https://doi.org/10.1016/j.jcp.2015.12.031"
_COLOUR_BY_LABEL = {label: mode for mode, label in COLOUR_LABELS.items()}
CAMERA_PRESETS = ("Top", "Side", "Isometric", "Follow")
#: How the pile is shown during a replay (labels of the dropdown, in order).
REPLAY_PILE = {
    "near": "ghosted, only near the particle",
    "ghost": "ghosted, whole pile",
    "solid": "solid, dimmed (may hide the particle)",
}
_REPLAY_PILE_BY_LABEL = {label: mode for mode, label in REPLAY_PILE.items()}


def _number(value):
    """A GUI number as the engine expects it: integral floats become ints (the engine then
    rejects 2.5 particles with its own message)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


@dataclass(frozen=True)
class Settings:
    """What the deposition folder says, before validation."""

    shape: str
    n: object
    dphi: object
    seed: object
    count: object
    cell: object
    redrop: bool


def config_from_settings(settings: Settings, custom: Shape | None) -> Config:
    """Build and validate a `Config`; raises `ConfigError` with the engine's message."""
    n = _number(settings.n)
    if settings.shape == "custom":
        if custom is None:
            raise ConfigError("shape", "custom", "upload a cluster file (lines 'x y z R') first")
        shape = custom
    else:
        shape = Shape.from_name(settings.shape, n)
    side = _number(settings.cell)
    if not isinstance(side, (int, float)) or isinstance(side, bool):
        raise ConfigError("cell", side, "a number > 0")
    cell = Cell.square(float(side))
    return Config(
        shape=shape, count=_number(settings.count), dphi=float(settings.dphi) if isinstance(settings.dphi, (int, float)) else settings.dphi,
        seed=_number(settings.seed), redrop=bool(settings.redrop), cell=cell,
    )


def upload_name(name: str, default: str) -> str:
    """The file name of an upload, safe to use as a file name and to show."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", Path(name or default).name)
    return safe if safe.strip(".") else default


@contextlib.contextmanager
def _uploaded(name: str, content: bytes, default: str) -> Iterator[Path]:
    """A temporary copy of an upload under its own name; errors name the file as the user knows
    it (not the temporary copy)."""
    safe = upload_name(name, default)
    with tempfile.TemporaryDirectory(prefix="sdbd-upload-") as folder:
        path = Path(folder) / safe
        path.write_bytes(content)
        try:
            yield path
        except ConfigError as error:
            def rename(text):
                return text.replace(str(path), safe) if isinstance(text, str) else text

            raise ConfigError(rename(str(error.parameter)), rename(error.value), rename(error.allowed)) from None


def custom_from_upload(name: str, content: bytes):
    """A custom shape from an uploaded file of lines ``x y z R``, or from a mesh (STL, OBJ, PLY,
    ...; converted in its own units with the default settings of `sdbd.mesh.convert`):
    ``(shape, fit)``, with ``fit`` the `sdbd.mesh.MeshFit` of a mesh (its report and the scaled
    mesh, for the preview) or None."""
    with _uploaded(name, content, "cluster.txt") as path:
        if path.suffix.lower() in MESH_SUFFIXES:
            from sdbd.mesh import convert

            fit = convert(path)
            return fit.shape, fit
        return Shape.from_file(path), None


def shape_from_upload(name: str, content: bytes) -> Shape:
    """The shape of `custom_from_upload`."""
    return custom_from_upload(name, content)[0]


def _library_shape(shape: Shape) -> bool:
    """Whether ``shape`` is a library shape with its default parameters (spiky and cube: any n),
    i.e. one the shape dropdown can make again."""
    if shape.name not in BUILT_IN:
        return False
    if shape.name in ("spiky", "cube", "sphere"):
        return True
    default = Shape.from_name(shape.name)
    return default.centres.shape == shape.centres.shape and np.allclose(default.centres, shape.centres)


def packing_from_upload(name: str, content: bytes, per_particle: object) -> Packing:
    """A finished pile from an uploaded sdbd pile file (``.npz``) or positions file (lines
    ``x y z R``, ``.gz`` ok), read as ``sdbd analyze`` reads it; ``per_particle`` groups the
    spheres of a positions file only (a pile file has its own particles)."""
    with _uploaded(name, content, "pile.txt") as path:
        pile_file = content[:4] == b"PK\x03\x04" or path.suffix == ".npz"  # as read_packing tells
        return read_packing(path, None if pile_file else _number(per_particle))


def pile_file_species(path) -> tuple[np.ndarray, tuple[str, ...]] | None:
    """The species index of each particle and the species' names recorded in a pile file by
    ``sdbd deposit --pile`` (a mixture or a size distribution), or None (none recorded, or a
    positions file)."""
    if head(path, "pile file") != b"PK\x03\x04":
        return None
    _, metadata = load_pile(path)
    if "particle_species" not in metadata or "species" not in metadata:
        return None
    return (np.asarray(metadata["particle_species"], dtype=np.int64),
            tuple(str(n) for n in metadata["species"]))


def species_from_upload(name: str, content: bytes) -> tuple[np.ndarray, tuple[str, ...]] | None:
    """`pile_file_species` of an uploaded file."""
    with _uploaded(name, content, "pile.npz") as path:
        return pile_file_species(path)


def describe_config(config: Config) -> str:
    shape = config.shape
    spheres = len(shape.radii)
    return (f"{shape.name} ({spheres} sphere{'s' if spheres != 1 else ''}), {config.count:,} particles, "
            f"cell {config.cell.lx:g} x {config.cell.ly:g}, Δφ {config.dphi:g}, seed {config.seed}")


class Gui:
    """All panels of the app; ``app``'s controllers receive the actions."""

    def __init__(self, app: App, config: Config) -> None:
        self.app = app
        self.server = server = app.server
        self.custom_shape: Shape | None = None if _library_shape(config.shape) else config.shape
        self._quiet = threading.local()  # set while the app changes a value (no callback then)
        self._toasts: dict[int, object] = {}  # one notification per client, replaced
        self._configure_theme()

        # ---- deposition ----
        with server.gui.add_folder("Deposition"):
            self.gui_message = server.gui.add_markdown("")
            shape_name = config.shape.name if _library_shape(config.shape) else "custom"
            self.gui_shape = server.gui.add_dropdown("Shape", SHAPES, initial_value=shape_name,
                                                     hint="particle: the original's sphere, spiky hexapod, hollow cube, a library shape (docs/shapes.md), or a cluster or mesh you upload")
            n = _infer_n(config.shape)
            self.gui_n = server.gui.add_number("n", n, step=1, hint="spheres per half-axis (spiky) or per edge (cube)")
            self.gui_upload = server.gui.add_upload_button(
                "Upload cluster file", icon=None,
                hint="text file, one sphere per line: x y z R ('#' comments), or a mesh (STL, OBJ, PLY; needs sdbd[mesh])")
            self.gui_dphi = server.gui.add_number("Δφ (rad)", float(config.dphi), step=0.001,
                                                  hint="finite rotation step, 0 < Δφ < π/2")
            self.gui_seed = server.gui.add_number("Seed", int(config.seed), step=1)
            self.gui_count = server.gui.add_number("Particles", int(config.count), step=100)
            self.gui_cell = server.gui.add_number("Cell side", float(config.cell.lx), step=60.0,
                                                  hint="side of the square periodic cell (sphere radius is 30)")
            self.gui_redrop = server.gui.add_checkbox("Redrop collapsed", bool(config.redrop))
            self.gui_start = server.gui.add_button("Start new pile", color="blue",
                                                   hint="apply the settings above and deposit a new pile")
            self.gui_controls = server.gui.add_button_group("Run", ("Pause", "Resume", "Reset"))
            self.gui_speed = server.gui.add_number("Speed limit (particles/s)", 0, min=0, step=10,
                                                   hint="0: as fast as the engine goes")

        # ---- a finished pile from a file ----
        with server.gui.add_folder("Open a pile", expand_by_default=False):
            self.gui_per_particle = server.gui.add_number(
                "Spheres per particle", 1, min=1, step=1,
                hint="of a positions file: consecutive spheres that make one particle (13 for spiky n = 3)")
            self.gui_open = server.gui.add_upload_button(
                "Open pile file", icon=None,
                hint="an sdbd pile (.npz) or a positions file of lines x y z R (.gz ok), shown instead of depositing")

        # ---- live figures ----
        with server.gui.add_folder("Live figures"):
            self.gui_progress = server.gui.add_progress_bar(0.0, animated=False)
            self.gui_figures = server.gui.add_markdown("")
            self.gui_phi_plot = server.gui.add_uplot(
                (np.zeros(2), np.zeros(2)),
                (
                    {"label": "height z"},
                    {"label": "φ(z)", "stroke": "#265cd6", "width": 1.5, "fill": "rgba(38,92,214,0.12)"},
                ),
                title="packing fraction against height",
                scales={"x": {"time": False}, "y": {"auto": True}},
                axes=({"label": "height z"}, {"label": "φ"}),
                aspect=1.6,
            )

        # ---- view, camera and export ----
        with server.gui.add_folder("View and export"):
            self.gui_colour = server.gui.add_dropdown(
                "Colour", tuple(COLOUR_LABELS[m] for m in COLOUR_MODES), initial_value=COLOUR_LABELS["particle"])
            self.gui_legend = server.gui.add_html("")
            self.gui_camera = server.gui.add_button_group("Camera", CAMERA_PRESETS)
            self.gui_frame = server.gui.add_button(
                "Frame the pile", hint="move your camera to see the whole pile (and follow its top again)")
            self.gui_budget = server.gui.add_number(
                "Spheres drawn as spheres", SPHERE_BUDGET, min=0, step=50_000,
                hint="beyond this, the oldest (lowest) spheres are drawn as points; lower it in a browser without a GPU")
            # hidden: each browser reports its WebGL renderer here (static/renderer.js)
            self.gui_renderer = server.gui.add_text("WebGL renderer", "", visible=False)
            self.gui_save_png = server.gui.add_button(
                "Save view as PNG", hint="the 3D view alone, downloaded at once (software rendering: a few seconds)")
            self.gui_save_html = server.gui.add_button("Export pile as offline HTML",
                                                       hint="one self-contained file that opens from disk")
            self.gui_save_pile = server.gui.add_button("Download pile (.npz)",
                                                       hint="sdbd pile file: centres, radii, particles, cell")

        # ---- the particle clicked in the view ----
        with server.gui.add_folder("Selected particle"):
            self.gui_selection = server.gui.add_markdown("Click a sphere in the view to select its particle.")
            self.gui_replay_selected = server.gui.add_button("Replay this particle", disabled=True,
                                                             hint="re-simulate its descent on the pile it found")

        # ---- replay ----
        with server.gui.add_folder("Descent replay", expand_by_default=False):
            self.gui_trace_next = server.gui.add_button("Trace the next particle")
            self.gui_particle = server.gui.add_number("Particle #", 0, min=0, step=1)
            self.gui_trace_particle = server.gui.add_button("Trace this particle",
                                                            hint="re-simulate an earlier particle on the pile it found")
            self.gui_replay_info = server.gui.add_markdown("No replay: trace a particle.")
            self.gui_event = server.gui.add_slider("After event", 0, 1, 1, 0, disabled=True,
                                                   hint="k: the particle as it is after its k-th event (0: dropped)")
            self.gui_previous = server.gui.add_button("Previous event", disabled=True, icon="player-track-prev")
            self.gui_next = server.gui.add_button("Next event", disabled=True, icon="player-track-next")
            self.gui_playing = server.gui.add_checkbox("Play", False, disabled=True)
            self.gui_replay_pile = server.gui.add_dropdown(
                "Pile", tuple(REPLAY_PILE.values()), initial_value=REPLAY_PILE["near"],
                hint="how the pile is drawn around the replayed particle")
            self.gui_follow = server.gui.add_checkbox("Camera follows the particle", True)
            self.gui_fps = server.gui.add_slider("Frames per second", 1, 60, 1, 30)
            self.gui_frames_per_event = server.gui.add_slider("Frames per event", 1, 60, 1, 12)
            self.gui_height_plot = server.gui.add_uplot(
                (np.zeros(2), np.zeros(2)),
                ({"label": "event"}, {"label": "cm height", "stroke": "#de2626", "width": 1.5}),
                title="centre-of-mass height after each event",
                scales={"x": {"time": False}, "y": {"auto": True}},
                axes=({"label": "event"}, {"label": "z"}),
                aspect=1.6,
                visible=False,
            )
            self.gui_replay_html = server.gui.add_button("Export replay as offline HTML", disabled=True)
            self.gui_close_replay = server.gui.add_button("Close replay", disabled=True)

        # ---- help ----
        with server.gui.add_folder("Help", expand_by_default=False):
            server.gui.add_markdown(assets.read_text("help.md"))

        self._wire()
        run_javascript(server, assets.read_text("renderer.js").replace("__UUID__", self.gui_renderer._impl.uuid))

    # ---- look --------------------------------------------------------------------------------

    def _configure_theme(self) -> None:
        from viser.theme import TitlebarButton, TitlebarConfig, TitlebarImage

        logo = assets.data_uri("logo_small.svg")
        titlebar = TitlebarConfig(
            buttons=(
                TitlebarButton(text="Paper", icon="Description", href=PAPER_URL),
            ),
            image=TitlebarImage(image_url_light=logo, image_url_dark=None, image_alt="sdbd", href=None),
        )
        self.server.gui.configure_theme(
            titlebar_content=titlebar, control_width="medium", show_logo=False,
            show_share_button=False, brand_color=(38, 92, 214),
        )
        set_page_title_and_icon(self.server, "sdbd", assets.data_uri("favicon.svg"))
        run_javascript(self.server, assets.read_text("inputs.js"))

    # ---- callbacks ------------------------------------------------------------------------------

    def _wire(self) -> None:
        app = self.app

        def on(handle, action, kind: str = "on_update"):
            """Call ``action(event)`` when the user acts on ``handle`` (not when the app sets
            it); an exception is shown in the GUI, not raised into viser."""
            def callback(event) -> None:
                if not getattr(self._quiet, "on", False):
                    app.guarded(handle.label or "action", action, event)

            getattr(handle, kind)(callback)

        on(self.gui_start, lambda e: app.run.start_from_gui(), "on_click")
        on(self.gui_controls, lambda e: {"Pause": app.run.pause, "Resume": app.run.resume,
                                         "Reset": app.run.reset}[e.target.value](), "on_click")
        on(self.gui_speed, lambda e: app.run.set_speed_limit(self.gui_speed.value))
        on(self.gui_upload, lambda e: app.run.load_custom_shape(self.gui_upload.value.name, self.gui_upload.value.content), "on_upload")
        on(self.gui_open, lambda e: app.run.open_upload(self.gui_open.value.name, self.gui_open.value.content,
                                                         self.gui_per_particle.value), "on_upload")
        on(self.gui_colour, lambda e: app.run.set_colour_mode(_COLOUR_BY_LABEL[self.gui_colour.value]))
        on(self.gui_camera, lambda e: app.camera.preset(e.client, e.target.value.lower()), "on_click")
        on(self.gui_frame, lambda e: app.camera.frame(e.client), "on_click")
        on(self.gui_budget, lambda e: app.run.set_sphere_budget(self.gui_budget.value))
        on(self.gui_renderer, lambda e: app.run.browser_renderer(self.gui_renderer.value, e.client))
        on(self.gui_save_png, lambda e: app.exports.save_view_png(e.client), "on_click")
        on(self.gui_save_html, lambda e: app.exports.pile_html(e.client), "on_click")
        on(self.gui_save_pile, lambda e: app.exports.pile_file(e.client), "on_click")
        on(self.gui_replay_selected, lambda e: app.selection.replay(e.client), "on_click")
        on(self.gui_trace_next, lambda e: app.replays.trace_next(e.client), "on_click")
        on(self.gui_trace_particle, lambda e: app.replays.trace_particle(self.gui_particle.value, e.client), "on_click")
        on(self.gui_event, lambda e: app.replays.seek(self.gui_event.value))
        on(self.gui_previous, lambda e: app.replays.step(-1), "on_click")
        on(self.gui_next, lambda e: app.replays.step(1), "on_click")
        on(self.gui_playing, lambda e: app.replays.play(self.gui_playing.value))
        on(self.gui_replay_pile, lambda e: app.replays.set_pile_mode(self.pile_mode()))
        on(self.gui_follow, lambda e: app.replays.refresh())
        on(self.gui_replay_html, lambda e: app.exports.replay_html(e.client), "on_click")
        on(self.gui_close_replay, lambda e: app.replays.close(), "on_click")

    @contextlib.contextmanager
    def _quietly(self):
        """Change handles without calling the app back (viser runs callbacks of server-side
        assignments too)."""
        previous = getattr(self._quiet, "on", False)
        self._quiet.on = True
        try:
            yield
        finally:
            self._quiet.on = previous

    # ---- reading --------------------------------------------------------------------------------

    def settings(self) -> Settings:
        return Settings(
            shape=self.gui_shape.value, n=self.gui_n.value, dphi=self.gui_dphi.value,
            seed=self.gui_seed.value, count=self.gui_count.value, cell=self.gui_cell.value,
            redrop=self.gui_redrop.value,
        )

    def read_config(self) -> Config:
        return config_from_settings(self.settings(), self.custom_shape)

    def replay_timing(self) -> tuple[float, int]:
        """Frames per second and frames per event of replay playback."""
        return max(1.0, float(self.gui_fps.value)), max(1, int(self.gui_frames_per_event.value))

    def pile_mode(self) -> str:
        return _REPLAY_PILE_BY_LABEL[self.gui_replay_pile.value]

    def follow_particle(self) -> bool:
        return bool(self.gui_follow.value)

    # ---- showing --------------------------------------------------------------------------------

    def show_message(self, text: str, kind: str = "info") -> None:
        """A message at the top of the deposition folder (``kind``: info, error)."""
        prefix = "⚠️ " if kind == "error" and text else ""
        self.gui_message.content = f"{prefix}{text}"

    def notify(self, client, title: str, body: str, kind: str = "info") -> None:
        """A toast in ``client``'s window; it replaces this client's previous toast (they do not
        pile up over the view). Toasts show plain text: markdown's bold marks are dropped."""
        if client is None:
            return
        try:
            old = self._toasts.pop(client.client_id, None)
            if old is not None:
                with contextlib.suppress(Exception):
                    old.remove()
            self._toasts[client.client_id] = client.add_notification(
                title, body.replace("**", ""), color="red" if kind == "error" else "blue",
                auto_close_seconds=12 if kind == "error" else 6)
        except Exception:  # a client that just left
            log.debug("notification to a leaving client dropped", exc_info=True)

    def show_status(self, markdown: str, progress: float, animated: bool) -> None:
        self.gui_figures.content = markdown
        self.gui_progress.value = float(min(100.0, max(0.0, progress)))
        self.gui_progress.animated = animated

    def show_profile(self, z: np.ndarray, phi: np.ndarray, particles: int) -> None:
        """The φ(z) plot, titled with the particle count it belongs to."""
        self.gui_phi_plot.data = (np.asarray(z, dtype=np.float64), np.asarray(phi, dtype=np.float64))
        self.gui_phi_plot.title = f"packing fraction against height, at {particles:,} particles"

    def show_legend(self, html: str) -> None:
        self.gui_legend.content = html

    def set_colour_mode(self, mode: str) -> None:
        with self._quietly():
            self.gui_colour.value = COLOUR_LABELS[mode]

    def set_sphere_budget(self, value: int) -> None:
        with self._quietly():
            self.gui_budget.value = int(value)

    def set_custom_shape(self, shape: Shape) -> None:
        self.custom_shape = shape
        with self._quietly():
            self.gui_shape.value = "custom"

    def show_selection(self, markdown: str, replayable: bool) -> None:
        self.gui_selection.content = markdown
        self.gui_replay_selected.disabled = not replayable

    def show_replay_text(self, markdown: str) -> None:
        self.gui_replay_info.content = markdown

    def show_replay_started(self, n_events: int, heights: np.ndarray) -> None:
        """Enable the replay controls for ``n_events`` events; plot the cm heights."""
        with self._quietly():
            for handle in (self.gui_event, self.gui_previous, self.gui_next, self.gui_playing,
                           self.gui_replay_html, self.gui_close_replay):
                handle.disabled = False
            self.gui_event.max = max(1, n_events)
            self.gui_event.value = 0
            self.gui_playing.value = False
        self.gui_height_plot.data = (np.arange(len(heights), dtype=np.float64), np.asarray(heights, dtype=np.float64))
        self.gui_height_plot.visible = True

    def show_replay_position(self, after_events: int) -> None:
        with self._quietly():
            self.gui_event.value = int(after_events)

    def show_replay_stopped(self) -> None:
        """Playback reached its end or was stopped."""
        with self._quietly():
            self.gui_playing.value = False

    def show_replay_closed(self, text: str) -> None:
        with self._quietly():
            for handle in (self.gui_event, self.gui_previous, self.gui_next, self.gui_playing,
                           self.gui_replay_html, self.gui_close_replay):
                handle.disabled = True
            self.gui_playing.value = False
        self.gui_height_plot.visible = False
        self.gui_replay_info.content = text

    def set_particle_to_trace(self, particle: int) -> None:
        """Put ``particle`` into the *Particle #* field (a click in the view chose it)."""
        with self._quietly():
            self.gui_particle.value = int(particle)


def _infer_n(shape: Shape) -> int:
    """The size parameter of a built-in shape (spiky: 6n - 5 spheres; cube: n^3 - (n-2)^3)."""
    k = len(shape.radii)
    if shape.name == "spiky":
        return (k + 5) // 6
    if shape.name == "cube":
        for n in range(2, 200):
            if n**3 - max(n - 2, 0) ** 3 == k:
                return n
    return 3


def run_javascript(server, source: str) -> None:
    """Run ``source`` in every browser, now and in those that connect later.

    viser has no public call for this; it sends the same `RunJavascriptMessage` that
    ``add_plotly`` uses to load plotly.js (replayed to every client that connects later).
    """
    from viser import _messages

    server.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))


def set_page_title_and_icon(server, title: str, icon_uri: str) -> None:
    """Set the browser tab's title and favicon."""
    run_javascript(server, (
        f"(function(){{document.title={json.dumps(title)};"
        "var l=document.querySelector(\"link[rel~='icon']\");"
        "if(!l){l=document.createElement('link');l.rel='icon';document.head.appendChild(l);}"
        f"l.href={json.dumps(icon_uri)};}})();"
    ))
