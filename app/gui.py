"""The GUI panels: deposition settings and controls, opening a pile file, live figures, view and
camera, exports, the selected particle, the descent replay, help.

`Gui` owns every handle: the controllers read the settings and show their results through the
methods below (``read_settings``, ``show_status``, ``show_replay_position``, ...) and never touch
a handle. The deposition's fields are a `sdbd.app.settings_form.SettingsForm`. Each callback
delegates to one of the controllers it is given (``Actions``). Callbacks run on viser's thread
pool; a value the app sets here never calls the app back (the form's `quietly`, one flag for
every panel).
"""

from __future__ import annotations

import contextlib
import json
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import assets
from .colours import COLOUR_LABELS, COLOUR_MODES
from .scene import SPHERE_BUDGET
from .settings import RunSettings
from .settings_form import SettingsForm

log = logging.getLogger("sdbd.app")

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
REPLAY_FOLDER = "Descent replay"
#: How the pile is shown around a selected particle (labels of the dropdown, in order).
SELECTION_DISPLAY = {"pile": "with the pile", "alone": "alone", "ghost": "with the pile ghosted"}
_SELECTION_DISPLAY_BY_LABEL = {label: mode for mode, label in SELECTION_DISPLAY.items()}


@dataclass
class Actions:
    """The controllers the panels call (`sdbd.app.run.RunControl`, ``CameraControl``,
    ``ReplayControl``, ``Selection``, ``Exports``) and the guard that shows their errors."""

    run: Any
    camera: Any
    replays: Any
    selection: Any
    exports: Any
    guard: Any  # (what, action, *args)


class Gui:
    """All panels of the app; ``actions`` (set by `connect`) receive what the user does."""

    def __init__(self, server, settings: RunSettings, names=lambda path: path) -> None:
        self.server = server
        self.actions: Actions | None = None
        self._toasts: dict[int, object] = {}  # one notification per client, replaced
        self._configure_theme()

        # ---- deposition ----
        with server.gui.add_folder("Deposition"):
            self.gui_message = server.gui.add_markdown("")
            self.form = SettingsForm(
                server.gui, guard=self._guard,
                on_upload_particle=lambda name, content: self.actions.run.load_custom_shape(name, content),
                on_mesh_options=lambda: self.actions.run.convert_mesh_again(),
                on_upload_boundary=lambda name, content: self.actions.run.load_boundary(name, content),
                on_upload_sizes=lambda name, content: self.actions.run.load_size_table(name, content))
            self.gui_start = server.gui.add_button("Start new pile", color="blue",
                                                   hint="apply the settings above and deposit a new pile")
            self.gui_controls = server.gui.add_button_group("Run", ("Pause", "Resume", "Reset"))
            self.gui_speed = server.gui.add_number("Speed limit (particles/s)", 0, min=0, step=10,
                                                   hint="0: as fast as the engine goes; e.g. 20 to watch the pile grow")
        self.form.show(settings, names)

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
                "Spheres drawn as meshes", SPHERE_BUDGET, min=0, step=50_000,
                hint="beyond this, the oldest (lowest) spheres are drawn as shaded sphere points: the same look, "
                "less work for the browser; lower it in a browser without a GPU")
            # hidden: each browser reports its WebGL renderer here (static/renderer.js)
            self.gui_renderer = server.gui.add_text("WebGL renderer", "", visible=False)
            self.gui_save_png = server.gui.add_button(
                "Save view as PNG", hint="the 3D view, downloaded at once (software rendering: a few seconds)")
            self.gui_png_annotated = server.gui.add_checkbox(
                "PNG with colour bar and caption", True, hint="a strip below the view: the colours' legend and what the pile is")
            self.gui_save_html = server.gui.add_button("Export pile as offline HTML",
                                                       hint="one self-contained file that opens from disk")
            self.gui_save_pile = server.gui.add_button("Download pile (.npz)",
                                                       hint="sdbd pile file: centres, radii, particles, cell")

        # ---- the particle clicked in the view ----
        with server.gui.add_folder("Selected particle"):
            self.gui_selection = server.gui.add_markdown("Click a sphere in the view to select its particle.")
            self.gui_selection_display = server.gui.add_dropdown(
                "Show", tuple(SELECTION_DISPLAY.values()), initial_value=SELECTION_DISPLAY["pile"], disabled=True,
                hint="the selected particle with the pile, alone, or with the pile ghosted")
            self.gui_replay_selected = server.gui.add_button("Replay this particle", disabled=True,
                                                             hint="re-simulate its descent on the pile it found")

        # ---- replay ----
        with server.gui.add_folder(REPLAY_FOLDER, expand_by_default=False):
            self.gui_trace_next = server.gui.add_button("Trace the next particle")
            self.gui_trace_index = server.gui.add_number("Particle #", 0, min=0, step=1)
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
            server.gui.add_markdown(help_markdown())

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
        run_javascript(self.server, assets.read_text("view.js"))
        run_javascript(self.server, assets.read_text("panels.js"))

    # ---- callbacks ------------------------------------------------------------------------------

    def _guard(self, what: str, action, *args):
        if self.actions is None:
            return None
        return self.actions.guard(what, action, *args)

    def connect(self, actions: Actions) -> None:
        """Send what the user does to ``actions``."""
        self.actions = actions
        run, camera, replays, selection, exports = (actions.run, actions.camera, actions.replays,
                                                    actions.selection, actions.exports)

        def on(handle, action, kind: str = "on_update"):
            """Call ``action(event)`` when the user acts on ``handle`` (not when the app sets
            it); an exception is shown in the GUI, not raised into viser."""
            def callback(event) -> None:
                if not self.form.is_quiet():
                    actions.guard(handle.label or "action", action, event)

            getattr(handle, kind)(callback)

        on(self.gui_start, lambda e: run.start_from_gui(), "on_click")
        on(self.gui_controls, lambda e: {"Pause": run.pause, "Resume": run.resume,
                                         "Reset": run.reset}[e.target.value](), "on_click")
        on(self.gui_speed, lambda e: run.set_speed_limit(self.gui_speed.value))
        on(self.gui_open, lambda e: run.open_upload(self.gui_open.value.name, self.gui_open.value.content,
                                                     self.gui_per_particle.value), "on_upload")
        on(self.gui_colour, lambda e: run.set_colour_mode(_COLOUR_BY_LABEL[self.gui_colour.value]))
        on(self.gui_camera, lambda e: camera.preset(e.client, e.target.value.lower()), "on_click")
        on(self.gui_frame, lambda e: camera.frame(e.client), "on_click")
        on(self.gui_budget, lambda e: run.set_sphere_budget(self.gui_budget.value))
        on(self.gui_renderer, lambda e: run.browser_renderer(self.gui_renderer.value, e.client))
        on(self.gui_save_png, lambda e: exports.save_view_png(e.client), "on_click")
        on(self.gui_save_html, lambda e: exports.pile_html(e.client), "on_click")
        on(self.gui_save_pile, lambda e: exports.pile_file(e.client), "on_click")
        on(self.gui_replay_selected, lambda e: selection.replay(e.client), "on_click")
        on(self.gui_selection_display,
           lambda e: selection.set_display(_SELECTION_DISPLAY_BY_LABEL[self.gui_selection_display.value]))
        on(self.gui_trace_next, lambda e: replays.trace_next(e.client), "on_click")
        on(self.gui_trace_particle, lambda e: replays.trace_particle(self.gui_trace_index.value, e.client), "on_click")
        on(self.gui_event, lambda e: replays.seek(self.gui_event.value))
        on(self.gui_previous, lambda e: replays.step(-1), "on_click")
        on(self.gui_next, lambda e: replays.step(1), "on_click")
        on(self.gui_playing, lambda e: replays.play(self.gui_playing.value))
        on(self.gui_replay_pile, lambda e: replays.set_pile_mode(self.pile_mode()))
        on(self.gui_follow, lambda e: replays.refresh())
        on(self.gui_replay_html, lambda e: exports.replay_html(e.client), "on_click")
        on(self.gui_close_replay, lambda e: replays.close(), "on_click")

    # ---- reading --------------------------------------------------------------------------------

    def read_settings(self) -> RunSettings:
        """The deposition's settings as the fields say them (validated by `RunSettings.config`)."""
        return self.form.read()

    def mesh_options(self) -> dict:
        """The mesh conversion options of the form (`RunSettings` fields, ``sdbd deposit``'s texts)."""
        return self.form.mesh_options()

    def replay_timing(self) -> tuple[float, int]:
        """Frames per second and frames per event of replay playback."""
        return max(1.0, float(self.gui_fps.value)), max(1, int(self.gui_frames_per_event.value))

    def png_annotated(self) -> bool:
        return bool(self.gui_png_annotated.value)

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
        self._plot(self.gui_phi_plot, z, phi, f"packing fraction against height, at {particles:,} particles",
                   floor=0.0)

    def _plot(self, handle, x, y, title: str, floor: float | None = None) -> None:
        """New data in a plot, with axes that fit it.

        viser's plot keeps its axes' ranges when only its data change (the browser's chart is
        updated without rescaling), so a curve that grew out of its first ranges is drawn
        off the axes, a blank plot. Each update therefore gives the ranges of the data
        (``floor``: the y axis starts there) with the data, in one message batch: the chart is
        rebuilt with them."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        finite = np.isfinite(y)
        low = floor if floor is not None else (float(np.min(y[finite])) if finite.any() else 0.0)
        high = float(np.max(y[finite])) if finite.any() else 1.0
        pad = 0.06 * (high - low) if high > low else max(abs(high), 1.0) * 0.06
        x_range = (float(x[0]), float(x[-1])) if len(x) and x[-1] > x[0] else (0.0, 1.0)
        with self.server.atomic():
            handle.data = (x, y)
            handle.scales = {"x": {"time": False, "range": x_range},
                             "y": {"range": (low if floor is not None else low - pad, high + pad)}}
            handle.title = title

    def show_legend(self, html: str) -> None:
        self.gui_legend.content = html

    def set_colour_mode(self, mode: str) -> None:
        with self.form.quietly():
            self.gui_colour.value = COLOUR_LABELS[mode]

    def set_sphere_budget(self, value: int) -> None:
        with self.form.quietly():
            self.gui_budget.value = int(value)

    def set_particle_file(self, kept, mesh: bool) -> None:
        """An uploaded cluster file or mesh is the particle now."""
        self.form.set_particle_file(kept, mesh)

    def particle_file(self):
        """The uploaded cluster or mesh the form holds (`sdbd.app.upload_files.Kept`), or None."""
        return self.form.particle_file

    def set_boundary_file(self, kept) -> None:
        self.form.set_boundary(kept)

    def set_size_table(self, kept) -> None:
        self.form.set_size_table(kept)

    def show_opened_parameters(self, metadata: dict, packing) -> None:
        """A pile file was opened: its run's parameters go into the deposition's fields (when
        it records them), so that *Start new pile* makes such a pile again."""
        from .settings import settings_of_pile

        settings = settings_of_pile(metadata, packing.n_particles)
        if settings is not None:
            self.form.show(settings.with_changes(cell=repr(float(packing.box[0]))))

    def show_settings(self, settings: RunSettings, uploads=None) -> None:
        """Fill the deposition's fields from ``settings`` (a pile started or opened)."""
        self.form.show(settings, (lambda p: p) if uploads is None else uploads.name_of)

    def show_selection_display(self, mode: str, enabled: bool) -> None:
        with self.form.quietly():
            self.gui_selection_display.value = SELECTION_DISPLAY[mode]
            self.gui_selection_display.disabled = not enabled

    def show_selection(self, markdown: str, replayable: bool) -> None:
        self.gui_selection.content = markdown
        self.gui_replay_selected.disabled = not replayable

    def show_replay_text(self, markdown: str) -> None:
        self.gui_replay_info.content = markdown

    def show_replay_started(self, n_events: int, heights: np.ndarray) -> None:
        """Enable the replay controls for ``n_events`` events; plot the cm heights."""
        with self.form.quietly():
            for handle in (self.gui_event, self.gui_previous, self.gui_next, self.gui_playing,
                           self.gui_replay_html, self.gui_close_replay):
                handle.disabled = False
            self.gui_event.max = max(1, n_events)
            self.gui_event.value = 0
            self.gui_playing.value = False
        self._plot(self.gui_height_plot, np.arange(len(heights), dtype=np.float64), heights,
                   "centre-of-mass height after each event")
        self.gui_height_plot.visible = True

    def reveal_replay(self, clients) -> None:
        """Open the *Descent replay* folder in each of ``clients`` and scroll to it."""
        for client in clients:
            run_javascript_in(client, f"window.__sdbdReveal && window.__sdbdReveal({json.dumps(REPLAY_FOLDER)});")

    def show_replay_position(self, after_events: int) -> None:
        with self.form.quietly():
            self.gui_event.value = int(after_events)

    def show_replay_stopped(self) -> None:
        """Playback reached its end or was stopped."""
        with self.form.quietly():
            self.gui_playing.value = False

    def show_replay_closed(self, text: str) -> None:
        with self.form.quietly():
            for handle in (self.gui_event, self.gui_previous, self.gui_next, self.gui_playing,
                           self.gui_replay_html, self.gui_close_replay):
                handle.disabled = True
            self.gui_playing.value = False
        self.gui_height_plot.visible = False
        self.gui_replay_info.content = text

    def set_particle_to_trace(self, particle: int) -> None:
        """Put ``particle`` into the *Particle #* field (a click in the view chose it)."""
        with self.form.quietly():
            self.gui_trace_index.value = int(particle)


def help_markdown() -> str:
    """The in-app help (static/help.md) with the shape library's shapes and parameters, from the
    registry (`sdbd.shape_library.LIBRARY`)."""
    from sdbd.shape_library import LIBRARY

    lines = []
    for name, entry in LIBRARY.items():
        parameters = "; ".join(f"*{p.name}* {p.meaning}, {p.allowed.removesuffix(' is allowed')} (default {p.default:g})" for p in entry.parameters)
        lines.append(f"  - **{name}**: {entry.description}" + (f"; {parameters}" if parameters else ""))
    return assets.read_text("help.md").replace("{library}", "\n".join(lines))


def run_javascript(server, source: str) -> None:
    """Run ``source`` in every browser, now and in those that connect later.

    viser has no public call for this; it sends the same `RunJavascriptMessage` that
    ``add_plotly`` uses to load plotly.js (replayed to every client that connects later).
    """
    from viser import _messages

    server.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))


def run_javascript_in(client, source: str) -> None:
    """Run ``source`` in one browser now (not in those that connect later)."""
    from viser import _messages

    try:
        client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=source))
    except Exception:  # a client that just left
        log.debug("javascript for a leaving client dropped", exc_info=True)


def set_page_title_and_icon(server, title: str, icon_uri: str) -> None:
    """Set the browser tab's title and favicon."""
    run_javascript(server, (
        f"(function(){{document.title={json.dumps(title)};"
        "var l=document.querySelector(\"link[rel~='icon']\");"
        "if(!l){l=document.createElement('link');l.rel='icon';document.head.appendChild(l);}"
        f"l.href={json.dumps(icon_uri)};}})();"
    ))
