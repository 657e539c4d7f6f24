"""The page's form of the run settings: every option of ``sdbd deposit`` as a field, read into
a `sdbd.app.settings.RunSettings` and filled from one.

The particle is a library shape (its parameters from the registry, `sdbd.shape_library.LIBRARY`,
with their ranges; only the chosen shape's fields are shown, ``n`` only for spiky and cube), an
uploaded cluster file, an uploaded mesh (with its conversion options), or a mixture of species
(rows added and removed, each a shape spec, a number fraction and an optional size
distribution). Sizes (uniform, normal, lognormal, or an uploaded table), boundary spheres (an
uploaded file), a container (cylinder or box with walls of fixed spheres), the floor (flat or
rough) and the drop source (`Surrounding`: a kind and its numbers, only the chosen kind's shown,
written as the engine's ``name:key=value`` text), the random stream, Δφ, seed, count, cell side
and redrop complete it. The form shows the equivalent ``sdbd deposit`` command line.

Callbacks run on viser's thread pool; values the app sets here never call it back (``quiet``).
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sdbd import ConfigError
from sdbd.shape_library import LIBRARY, parse_spec

from .settings import OPTIONS, RunSettings
from .upload_files import Kept

CLUSTER, MESH, MIXTURE = "cluster file", "mesh file", "mixture"
#: The field of the form that offers each option of `sdbd.app.settings.OPTIONS` that has no
#: generic field (``Option.widget``): a new option without a widget needs a line here.
OPTION_FIELDS = {
    "dphi": "gui_dphi", "seed": "gui_seed", "n": "gui_parameters", "particle": "gui_particle",
    "count": "gui_count", "redrop": "gui_redrop", "custom": "gui_upload", "mesh": "gui_upload",
    "size": "gui_mesh_size", "scale": "gui_mesh_scale", "spheres": "gui_mesh_spheres",
    "precision": "gui_mesh_precision", "resolution": "gui_mesh_resolution",
    "no_volume_match": "gui_mesh_match", "size_distribution": "gui_size_kind", "species": "rows",
    "boundary": "gui_boundary", "container": "surroundings", "floor": "surroundings",
    "source": "surroundings",
}
PARTICLES = (*LIBRARY, CLUSTER, MESH, MIXTURE)
"""The particle dropdown: the library's shapes, then the particles made from files or species."""
SIZE_KINDS = ("one size", "uniform", "normal", "lognormal", "table")
MAX_SPECIES = 8
"""Species rows the mixture offers."""
MESH_DEFAULTS = {"precision": 0.9, "resolution": 60}


def text(value) -> str:
    """A field's value as the command line writes it: whole numbers without a decimal point,
    other numbers in their shortest exact form."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        if math.isfinite(value) and value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return repr(value)
    return str(value).strip()


def _number(value_text: str | None, default: float) -> float:
    try:
        value = float(value_text)
    except (TypeError, ValueError):
        return default
    return value if math.isfinite(value) else default


@dataclass(frozen=True)
class Surrounding:
    """One of ``--container``, ``--floor``, ``--source`` as fields: a dropdown of ``kinds`` (the
    engine's, `sdbd.container.KINDS` and so on: each kind's keys) and a number per key.

    ``none`` is the dropdown's entry for "not given" (no container), or None when the first kind
    is the engine's default (a flat floor, the uniform source), which the command line leaves
    out. ``optional`` keys mean "the engine's default" at 0 (left out of the text); the others
    are always written, so the engine checks every value it is given. ``defaults`` and
    ``hints`` are by key."""

    option: str
    label: str
    kinds: dict[str, tuple[str, ...]]
    none: str | None
    optional: tuple[str, ...]
    defaults: dict[str, float]
    hints: dict[str, str]

    @property
    def choices(self) -> tuple[str, ...]:
        return ((self.none,) if self.none else ()) + tuple(self.kinds)

    @property
    def keys(self) -> tuple[str, ...]:
        """Every key of every kind, once, in the kinds' order."""
        return tuple(dict.fromkeys(key for keys in self.kinds.values() for key in keys))

    def spec(self, kind: str, values: dict[str, float]) -> str | None:
        """The option's text for ``kind`` and the numbers of its fields (None: not given)."""
        if kind == self.none or (self.none is None and kind == next(iter(self.kinds))):
            return None
        given = [f"{key}={text(values[key])}" for key in self.kinds[kind]
                 if key not in self.optional or values[key] != 0]
        return f"{kind}:{','.join(given)}" if given else kind

    def parse(self, spec: str | None) -> tuple[str, dict[str, float]] | None:
        """``(kind, numbers)`` of an option's text (None: not given, or a text the engine refuses:
        the fields then keep their values and `RunSettings.config` says what is wrong)."""
        from sdbd.options_text import parse_options

        if spec is None:
            return (self.none or next(iter(self.kinds))), {}
        try:
            return parse_options(spec, self.option, self.kinds)
        except ConfigError:
            return None


def surroundings() -> tuple[Surrounding, ...]:
    """The container, floor and source fields, from the engine's kinds (default numbers for the
    library's 3000 x 3000 cell and spheres of radius 30)."""
    from sdbd import container, drop_region, floor

    return (
        Surrounding("container", "Container", container.KINDS, "none", ("wall_radius", "height"),
                    {"diameter": 1200.0, "lx": 1200.0, "ly": 1200.0, "wall_radius": 0.0, "height": 0.0},
                    {"diameter": "inner diameter of the cylinder", "lx": "inner side along x",
                     "ly": "inner side along y",
                     "wall_radius": "radius of the wall's fixed spheres (0: the particles' sphere radius)",
                     "height": "height of the walls (0: computed from the particles' count)"}),
        Surrounding("floor", "Floor", floor.KINDS, None, ("radius", "spacing"),
                    {"radius": 0.0, "spacing": 0.0},
                    {"radius": "radius of the floor's fixed spheres (0: the particles' sphere radius)",
                     "spacing": "least distance of two floor spheres' centres (0: a diameter, touching)"}),
        Surrounding("source", "Source", drop_region.KINDS, None, (),
                    {"x": 1500.0, "y": 1500.0, "radius": 300.0, "x0": 1200.0, "y0": 1200.0, "x1": 1800.0,
                     "y1": 1800.0},
                    {"x": "x of the drop point or the disc's centre (the cell is [0, Lx] x [0, Ly])",
                     "y": "y of the drop point or the disc's centre", "radius": "radius of the disc",
                     "x0": "x of the first corner or end", "y0": "y of the first corner or end",
                     "x1": "x of the opposite corner or the other end", "y1": "y of the opposite corner or the other end"}),
    )


SURROUNDING_HINTS = {
    "container": "walls of fixed spheres round the pile, centred in the cell (drawn see-through)",
    "floor": "flat: the original's sticky ground; rough: a random close layer of fixed spheres, on which particles roll",
    "source": "where the centres of mass are dropped: uniform over the cell (or the container's opening), "
              "a point, a disc, a rectangle or a line",
}


@dataclass
class _SpeciesRow:
    folder: object
    shape: object
    parameters: object
    fraction: object
    size: object


class SettingsForm:
    """The deposition settings' fields, built in the GUI container current at construction.

    Parameters
    ----------
    gui : ``server.gui``.
    on_upload_particle : ``(name, content)``: a cluster file or mesh was uploaded.
    on_mesh_options : the mesh conversion options changed (convert again).
    on_upload_boundary, on_upload_sizes : ``(name, content)``: a boundary or size-table file.
    guard : ``(what, action, *args)`` runs a callback, showing its error in the page.
    """

    def __init__(self, gui, *, on_upload_particle: Callable, on_mesh_options: Callable,
                 on_upload_boundary: Callable, on_upload_sizes: Callable, guard: Callable) -> None:
        self.gui = gui
        self._guard = guard
        self._quiet = threading.local()
        self.particle_file: Kept | None = None  # the uploaded cluster or mesh
        self._file_is_mesh = False
        self.boundary_file: Kept | None = None
        self.size_table: Kept | None = None
        self.species_shown = 2

        self.gui_particle = gui.add_dropdown(
            "Particle", PARTICLES, initial_value="spiky",
            hint="a library shape (docs/shapes.md), a cluster file or mesh you upload, or a mixture of species")
        self.gui_parameters: dict[tuple[str, str], object] = {}
        for name, entry in LIBRARY.items():
            for parameter in entry.parameters:
                self.gui_parameters[(name, parameter.name)] = gui.add_number(
                    parameter.name, parameter.default, min=_bound(parameter.low), max=_bound(parameter.high),
                    step=1 if parameter.integer else _step(parameter.default),
                    hint=f"{name}: {parameter.meaning}, {parameter.allowed.removesuffix(' is allowed')}", visible=False)
        self.gui_upload = gui.add_upload_button(
            "Upload cluster or mesh", icon=None,
            hint="a text file, one sphere per line: x y z R ('#' comments), or a mesh (STL, OBJ, PLY; needs sdbd[mesh])")
        self.gui_file = gui.add_markdown("", visible=False)
        with gui.add_folder("Mesh conversion", visible=False) as self.gui_mesh_folder:
            self.gui_mesh_size = gui.add_number(
                "Size (diameter)", 0.0, min=0.0, step=10.0,
                hint="diameter of the volume-equivalent sphere in the cell's units (0: the mesh's own units)")
            self.gui_mesh_scale = gui.add_number(
                "Scale", 0.0, min=0.0, step=0.1, hint="or scale the mesh's coordinates by this factor (0: use the size)")
            self.gui_mesh_spheres = gui.add_number(
                "Spheres at most", 0, min=0, step=1, hint="0: as many as the precision needs")
            self.gui_mesh_precision = gui.add_number(
                "Precision", MESH_DEFAULTS["precision"], min=0.01, max=1.0, step=0.01,
                hint="voxel precision in (0, 1] at which multisphere stops adding spheres")
            self.gui_mesh_resolution = gui.add_number(
                "Resolution", MESH_DEFAULTS["resolution"], min=4, step=10,
                hint="voxels across the mesh's shortest bounding-box edge")
            self.gui_mesh_match = gui.add_checkbox(
                "Match the volume", True, hint="offset the radii so the union has the mesh's volume")
        with gui.add_folder("Mixture", visible=False) as self.gui_mixture:
            self.gui_species_buttons = gui.add_button_group("Species", ("Add", "Remove last"))
            self.rows: list[_SpeciesRow] = []
            defaults = (("spiky", "n=3"), ("cube", "n=3"))
            for k in range(MAX_SPECIES):
                shape, parameters = defaults[k] if k < len(defaults) else ("sphere", "")
                with gui.add_folder(f"Species {k + 1}", visible=k < self.species_shown) as folder:
                    self.rows.append(_SpeciesRow(
                        folder,
                        gui.add_dropdown("Shape", tuple(LIBRARY), initial_value=shape),
                        gui.add_text("Parameters", parameters,
                                     hint="key=value,... of the shape, e.g. n=3 or aspect=4"),
                        gui.add_number("Fraction", 0.5 if k < 2 else 0.1, min=0.0, max=1.0, step=0.05,
                                       hint="number fraction; the fractions sum to 1"),
                        gui.add_text("Size", "", hint="optional size distribution: normal(1,0.1), "
                                     "lognormal(1,0.2), uniform(1,0.1)"),
                    ))
        self.gui_size_kind = gui.add_dropdown(
            "Sizes", SIZE_KINDS, initial_value=SIZE_KINDS[0],
            hint="scale each particle by a factor drawn from a distribution (SPREAD: its standard deviation)")
        self.gui_size_mean = gui.add_number("Mean size", 1.0, min=0.0, step=0.05, visible=False)
        self.gui_size_spread = gui.add_number("Spread", 0.1, min=0.0, step=0.01, visible=False,
                                              hint="standard deviation of the size factor")
        # (viser's upload buttons ignore `visible`: a folder shows and hides this one)
        with gui.add_folder("Size table", visible=False) as self.gui_size_table_folder:
            self.gui_size_table = gui.add_upload_button(
                "Upload size table", icon=None, hint="lines 'size fraction' (fractions sum to 1)")
            self.gui_size_table_text = gui.add_markdown("No size table uploaded.")
        self.gui_dphi = gui.add_number("Δφ (rad)", 0.01, step=0.001, hint="finite rotation step, 0 < Δφ < π/2")
        self.gui_seed = gui.add_number("Seed", 1, step=1)
        self.gui_count = gui.add_number("Particles", 4000, step=100)
        self.gui_cell = gui.add_number("Cell side", 3000.0, step=60.0,
                                       hint="side of the square periodic cell (the library's sphere radius is 30)")
        self.gui_redrop = gui.add_checkbox("Redrop collapsed", True)
        self.surroundings = surroundings()
        #: per option: its kind dropdown and a number field per key
        self.gui_surroundings: dict[str, tuple[object, dict[str, object]]] = {}
        with gui.add_folder("Container, floor and source", expand_by_default=False) as self.gui_surroundings_folder:
            for part in self.surroundings:
                kind = gui.add_dropdown(part.label, part.choices, initial_value=part.choices[0],
                                        hint=SURROUNDING_HINTS[part.option])
                numbers = {key: gui.add_number(key.replace("_", " "), part.defaults[key], min=0.0 if part.option != "source" else None,
                                               step=1.0, hint=part.hints[key], visible=False)
                           for key in part.keys}
                self.gui_surroundings[part.option] = (kind, numbers)
        with gui.add_folder("More options", expand_by_default=False) as self.gui_more:
            self.gui_boundary = gui.add_upload_button(
                "Upload boundary spheres", icon=None,
                hint="fixed spheres placed before deposition ('x y z R' lines: a rough floor, walls)")
            self.gui_boundary_text = gui.add_markdown("No boundary spheres.")
            self.gui_boundary_clear = gui.add_button("Remove boundary spheres", visible=False)
            self.gui_generic: dict[str, object] = {}
            defaults_ = RunSettings()
            for option in OPTIONS:  # the options with a plain field of their own
                if option.widget is None:
                    continue
                value = getattr(defaults_, option.name)
                if option.widget == "choice":
                    handle = gui.add_dropdown(option.label, option.choices, initial_value=value)
                elif option.widget == "flag":
                    handle = gui.add_checkbox(option.label, bool(value))
                elif option.widget == "number":
                    handle = gui.add_number(option.label, _number(value, 0.0))
                else:
                    handle = gui.add_text(option.label, "" if value is None else str(value))
                self.gui_generic[option.name] = handle
        self.gui_command = gui.add_markdown("")

        def on(handle, action, kind: str = "on_update") -> None:
            def callback(event) -> None:
                if not getattr(self._quiet, "on", False):
                    self._guard(handle.label or "action", action, event)

            getattr(handle, kind)(callback)

        on(self.gui_particle, lambda e: self._show_fields())
        on(self.gui_size_kind, lambda e: self._show_fields())
        for kind, _ in self.gui_surroundings.values():
            on(kind, lambda e: self._show_fields())
        on(self.gui_upload, lambda e: on_upload_particle(self.gui_upload.value.name, self.gui_upload.value.content), "on_upload")
        on(self.gui_boundary, lambda e: on_upload_boundary(self.gui_boundary.value.name, self.gui_boundary.value.content), "on_upload")
        on(self.gui_size_table, lambda e: on_upload_sizes(self.gui_size_table.value.name, self.gui_size_table.value.content), "on_upload")
        on(self.gui_boundary_clear, lambda e: self.set_boundary(None), "on_click")
        on(self.gui_species_buttons, lambda e: self._species_button(e.target.value), "on_click")
        for handle in (self.gui_mesh_size, self.gui_mesh_scale, self.gui_mesh_spheres, self.gui_mesh_precision,
                       self.gui_mesh_resolution, self.gui_mesh_match):
            on(handle, lambda e: on_mesh_options())
        for handle in self._all_value_fields():
            on(handle, lambda e: self.show_command())
        self._show_fields()

    # ---- quiet changes ------------------------------------------------------------------------

    @contextlib.contextmanager
    def quietly(self):
        """Change fields without calling the app back (viser runs the callbacks of server-side
        assignments too)."""
        previous = getattr(self._quiet, "on", False)
        self._quiet.on = True
        try:
            yield
        finally:
            self._quiet.on = previous

    def _all_value_fields(self) -> list:
        handles = [self.gui_particle, *self.gui_parameters.values(), self.gui_size_kind, self.gui_size_mean,
                   self.gui_size_spread, self.gui_dphi, self.gui_seed, self.gui_count, self.gui_cell,
                   self.gui_redrop, *self.gui_generic.values(), self.gui_mesh_size, self.gui_mesh_scale,
                   self.gui_mesh_spheres,
                   self.gui_mesh_precision, self.gui_mesh_resolution, self.gui_mesh_match]
        for _, numbers in self.gui_surroundings.values():
            handles += list(numbers.values())
        for row in self.rows:
            handles += [row.shape, row.parameters, row.fraction, row.size]
        return handles

    # ---- which fields apply ---------------------------------------------------------------------

    def _show_fields(self) -> None:
        particle = self.gui_particle.value
        for (name, _), handle in self.gui_parameters.items():
            handle.visible = name == particle
        self.gui_file.visible = particle in (CLUSTER, MESH)
        self.gui_file.content = self._file_words(particle)
        self.gui_mesh_folder.visible = particle == MESH
        self.gui_mixture.visible = particle == MIXTURE
        for k, row in enumerate(self.rows):
            row.folder.visible = k < self.species_shown
        mixture = particle == MIXTURE
        kind = self.gui_size_kind.value
        self.gui_size_kind.visible = not mixture  # a mixture's sizes are per species
        self.gui_size_mean.visible = self.gui_size_spread.visible = not mixture and kind in ("uniform", "normal", "lognormal")
        self.gui_size_table_folder.visible = not mixture and kind == "table"
        for part in self.surroundings:
            chosen, numbers = self.gui_surroundings[part.option]
            keys = part.kinds.get(chosen.value, ())
            for key, handle in numbers.items():
                handle.visible = key in keys
        self.show_command()

    def _file_words(self, particle: str) -> str:
        kept = self.particle_file
        wanted = "a mesh" if particle == MESH else "a cluster file"
        if kept is None or (particle == MESH) != self._file_is_mesh:
            return f"Upload {wanted} with **Upload cluster or mesh**."
        return f"{'Mesh' if particle == MESH else 'Cluster'}: **{kept.name}**"

    def _species_button(self, which: str) -> None:
        if which == "Add":
            self.species_shown = min(MAX_SPECIES, self.species_shown + 1)
        else:
            self.species_shown = max(1, self.species_shown - 1)
        self._show_fields()

    # ---- files ------------------------------------------------------------------------------------

    def set_particle_file(self, kept: Kept, mesh: bool) -> None:
        """An uploaded cluster (or mesh) is the particle now."""
        self.particle_file = kept
        self._file_is_mesh = mesh
        with self.quietly():
            self.gui_particle.value = MESH if mesh else CLUSTER
        self._show_fields()

    def set_boundary(self, kept: Kept | None) -> None:
        self.boundary_file = kept
        self.gui_boundary_text.content = ("No boundary spheres." if kept is None
                                          else f"Boundary spheres: **{kept.name}**")
        self.gui_boundary_clear.visible = kept is not None
        self.show_command()

    def set_size_table(self, kept: Kept) -> None:
        self.size_table = kept
        with self.quietly():
            self.gui_size_kind.value = "table"
        self.gui_size_table_text.content = f"Size table: **{kept.name}**"
        self._show_fields()

    def mesh_options(self) -> dict:
        """The mesh conversion options as ``sdbd deposit``'s texts (`RunSettings` fields)."""
        size = float(self.gui_mesh_size.value or 0)
        scale = float(self.gui_mesh_scale.value or 0)
        spheres = int(self.gui_mesh_spheres.value or 0)
        options = {
            "size": text(size) if size > 0 else None,
            "scale": text(scale) if scale > 0 else None,
            "spheres": text(spheres) if spheres > 0 else None,
            "precision": None if float(self.gui_mesh_precision.value) == MESH_DEFAULTS["precision"]
            else text(float(self.gui_mesh_precision.value)),
            "resolution": None if int(self.gui_mesh_resolution.value) == MESH_DEFAULTS["resolution"]
            else text(int(self.gui_mesh_resolution.value)),
            "no_volume_match": not self.gui_mesh_match.value,
        }
        return options

    # ---- reading ------------------------------------------------------------------------------

    def read(self) -> RunSettings:
        """The settings the fields say (not validated: `RunSettings.config` does)."""
        particle = self.gui_particle.value
        values: dict = {
            "dphi": text(self.gui_dphi.value), "seed": text(self.gui_seed.value),
            "count": text(self.gui_count.value), "redrop": "1" if self.gui_redrop.value else "0",
            "cell": text(self.gui_cell.value),
            "boundary": None if self.boundary_file is None else str(self.boundary_file.path),
        }
        for name, handle in self.gui_generic.items():
            values[name] = text(handle.value) if not isinstance(handle.value, bool) else handle.value
            if values[name] == "" and getattr(RunSettings, name) is None:
                values[name] = None  # an empty text field: the option not given
        if particle in LIBRARY:
            spec, n = self._library_spec(particle)
            values.update(particle=spec, n=n)
        elif particle == MIXTURE:
            values["species"] = tuple(self._species_spec(row) for row in self.rows[: self.species_shown])
        else:
            kept = self.particle_file if (particle == MESH) == self._file_is_mesh else None
            if kept is None:
                raise ConfigError("particle", particle, "upload a file first (Upload cluster or mesh)")
            if particle == MESH:
                values.update(mesh=str(kept.path), **self.mesh_options())
            else:
                values["custom"] = str(kept.path)
        if particle != MIXTURE:
            values["size_distribution"] = self._size_spec()
        for part in self.surroundings:
            kind, numbers = self.gui_surroundings[part.option]
            values[part.option] = part.spec(kind.value, {key: float(h.value or 0) for key, h in numbers.items()})
        return RunSettings(**values)

    def _library_spec(self, name: str) -> tuple[str, str]:
        """The PARTICLE spec of a library shape (its parameters that differ from the defaults)
        and N (spiky and cube: their n)."""
        n = "3"
        parts = []
        for parameter in LIBRARY[name].parameters:
            value = self.gui_parameters[(name, parameter.name)].value
            if parameter.name == "n":
                n = text(value)
            elif float(value) != float(parameter.default):
                parts.append(f"{parameter.name}={text(value)}")
        return (f"{name}:{','.join(parts)}" if parts else name), n

    def _species_spec(self, row: _SpeciesRow) -> tuple[str, str]:
        items = [p.strip() for p in str(row.parameters.value).split(",") if p.strip()]
        size = str(row.size.value).strip()
        if size:
            items.append(f"size={size}")
        name = row.shape.value
        return (f"{name}:{','.join(items)}" if items else name), text(row.fraction.value)

    def _size_spec(self) -> str | None:
        kind = self.gui_size_kind.value
        if kind == "one size":
            return None
        if kind == "table":
            return f"table({self.size_table.path})" if self.size_table is not None else "table()"
        return f"{kind}({text(self.gui_size_mean.value)},{text(self.gui_size_spread.value)})"

    # ---- showing ------------------------------------------------------------------------------

    def show(self, settings: RunSettings, names: Callable[[str | None], str | None] = lambda p: p) -> None:
        """Fill the fields from ``settings`` (files shown by ``names`` of their paths)."""
        with self.quietly():
            self.gui_dphi.value = _number(settings.dphi, 0.01)
            self.gui_seed.value = int(_number(settings.seed, 1))
            self.gui_count.value = int(_number(settings.count, 4000))
            self.gui_redrop.value = settings.redrop != "0"
            if settings.cell is not None:
                self.gui_cell.value = _number(settings.cell, 3000.0)
            for name, handle in self.gui_generic.items():
                value = getattr(settings, name)
                if value is not None:
                    handle.value = value
            if settings.species:
                self.gui_particle.value = MIXTURE
                self.species_shown = min(MAX_SPECIES, len(settings.species))
                for row, (spec, fraction) in zip(self.rows, settings.species):
                    self._show_species(row, spec, fraction)
            elif settings.mesh or settings.custom:
                path = settings.mesh or settings.custom
                self.particle_file = Kept(Path(path), names(path) or path)
                self._file_is_mesh = bool(settings.mesh)
                self.gui_particle.value = MESH if settings.mesh else CLUSTER
                if settings.mesh:
                    self.gui_mesh_size.value = _number(settings.size, 0.0)
                    self.gui_mesh_scale.value = _number(settings.scale, 0.0)
                    self.gui_mesh_spheres.value = int(_number(settings.spheres, 0))
                    self.gui_mesh_precision.value = _number(settings.precision, MESH_DEFAULTS["precision"])
                    self.gui_mesh_resolution.value = int(_number(settings.resolution, MESH_DEFAULTS["resolution"]))
                    self.gui_mesh_match.value = not settings.no_volume_match
            else:
                self._show_library(settings.particle, settings.n)
            self._show_size(settings.size_distribution, names)
            for part in self.surroundings:
                self._show_surrounding(part, getattr(settings, part.option))
        self.set_boundary(Kept(Path(settings.boundary), names(settings.boundary) or settings.boundary)
                          if settings.boundary else None)
        self._show_fields()

    def _show_library(self, spec: str, n: str) -> None:
        from sdbd.shape_library import ALIASES

        name, values = parse_spec(spec)
        name = ALIASES.get(name, name)
        if name not in LIBRARY:
            return
        self.gui_particle.value = name
        for parameter in LIBRARY[name].parameters:
            handle = self.gui_parameters[(name, parameter.name)]
            given = values.get(parameter.name, n if parameter.name == "n" else None)
            handle.value = _number(given, parameter.default)

    def _show_species(self, row: _SpeciesRow, spec: str, fraction: str) -> None:
        name, _, rest = str(spec).partition(":")
        items, size = [], ""
        depth, current = 0, ""
        for char in rest + ",":  # split at commas outside parentheses
            depth += (char == "(") - (char == ")")
            if char == "," and depth == 0:
                if current.strip().startswith("size="):
                    size = current.strip()[5:]
                elif current.strip():
                    items.append(current.strip())
                current = ""
            else:
                current += char
        if name in LIBRARY:
            row.shape.value = name
        row.parameters.value = ",".join(items)
        row.size.value = size
        row.fraction.value = _number(fraction, 0.5)

    def _show_surrounding(self, part: Surrounding, spec: str | None) -> None:
        parsed = part.parse(spec)
        if parsed is None:
            return
        kind, values = parsed
        chosen, numbers = self.gui_surroundings[part.option]
        chosen.value = kind
        for key in part.kinds.get(kind, ()):
            numbers[key].value = values.get(key, part.defaults[key] if key not in part.optional else 0.0)

    def _show_size(self, distribution: str | None, names) -> None:
        if not distribution:
            self.gui_size_kind.value = "one size"
            return
        kind, _, rest = distribution.partition("(")
        kind = kind.strip().lower()
        if kind in ("uniform", "normal", "lognormal"):
            self.gui_size_kind.value = kind
            mean, _, spread = rest.rstrip(")").partition(",")
            self.gui_size_mean.value = _number(mean, 1.0)
            self.gui_size_spread.value = _number(spread, 0.1)
        elif kind == "table":
            self.gui_size_kind.value = "table"
            path = rest[:-1].strip() if rest.endswith(")") else rest
            if path:
                self.size_table = Kept(Path(path), names(path) or path)
                self.gui_size_table_text.content = f"Size table: **{self.size_table.name}**"

    def show_command(self) -> None:
        """The equivalent ``sdbd deposit`` command under the fields."""
        try:
            settings = self.read()
        except ConfigError as error:
            self.gui_command.content = f"({error.allowed})"
            return
        names = {}
        for kept in (self.particle_file, self.boundary_file, self.size_table):
            if kept is not None:
                names[str(kept.path)] = kept.name
        command = settings.deposit_command()
        for path, name in names.items():
            command = command.replace(path, name)
        self.gui_command.content = f"The same pile from a terminal (in this folder):\n\n`{command}`"


def _bound(value: float) -> float | None:
    """A parameter's range end as a number field's min or max (None: open-ended)."""
    return float(value) if math.isfinite(value) else None


def _step(default: float) -> float:
    """A step of about a tenth of a parameter's default."""
    if default <= 0:
        return 0.1
    return float(10 ** math.floor(math.log10(default) - 1 + 1e-9)) if default >= 1 else 0.05
