"""The run settings: one model of a deposition's options for the page, ``sdbd serve``,
``sdbd screenshot`` and ``sdbd deposit``.

A `RunSettings` holds every option of a deposition as ``sdbd deposit`` spells it on its command
line (texts, as typed): ``DPHI SEED N PARTICLE COUNT REDROP`` and the options ``--custom``,
``--mesh`` with its conversion options, ``--size-distribution``, ``--species``, ``--boundary``,
``--container``, ``--floor``, ``--source`` (``name:key=value`` texts), ``--rng``, ``--threads``, and the square
cell's side. `RunSettings.config` turns it into the engine's `Config`
through the engine's own parser of ``sdbd deposit`` and its `configuration`
(``sdbd.cli.deposit``): a pile started in the page, by ``sdbd serve --species ...`` or by
``sdbd deposit`` with the same options is the same pile, byte for byte, and a bad value gets
the same message. `RunSettings.deposit_command` is that command line, shown in the page.

`OPTIONS` lists the options of ``sdbd deposit`` that the app takes: ``serve`` and
``screenshot`` copy each one's flag, metavar and help from the engine's parser
(`add_run_arguments`), so a new engine option is one line here, one field of `RunSettings` and,
when it needs more than a generic field, a line in the page (`sdbd.app.gui`).
"""

from __future__ import annotations

import argparse
import shlex
from dataclasses import dataclass, fields, replace

from sdbd import Cell, Config, ConfigError
from sdbd.config import parse_number


@dataclass(frozen=True)
class Option:
    """One option of ``sdbd deposit`` the app takes.

    ``name`` is the `RunSettings` field and ``flag`` deposit's flag (None for a positional,
    named by ``name``); ``serve`` is the flag of ``sdbd serve``/``screenshot``; ``widget`` says
    how the page offers it when no special field does (``"number"``, ``"text"``, ``"choice"``
    with ``choices``, ``"flag"``), None when the page has its own fields for it.
    """

    name: str
    flag: str | None
    serve: str
    widget: str | None = None
    label: str = ""
    choices: tuple[str, ...] = ()


#: The options, in the order of ``sdbd deposit``'s command line.
OPTIONS: tuple[Option, ...] = (
    Option("dphi", None, "--dphi"),
    Option("seed", None, "--seed"),
    Option("n", None, "--n"),
    Option("particle", None, "--shape"),
    Option("count", None, "--count"),
    Option("redrop", None, "--redrop"),
    Option("custom", "--custom", "--custom"),
    Option("mesh", "--mesh", "--mesh"),
    Option("size", "--size", "--size"),
    Option("scale", "--scale", "--scale"),
    Option("spheres", "--spheres", "--spheres"),
    Option("precision", "--precision", "--precision"),
    Option("resolution", "--resolution", "--resolution"),
    Option("no_volume_match", "--no-volume-match", "--no-volume-match"),
    Option("size_distribution", "--size-distribution", "--size-distribution"),
    Option("species", "--species", "--species"),
    Option("boundary", "--boundary", "--boundary"),
    Option("rng", "--rng", "--rng", widget="choice", label="Random stream", choices=("reference", "numpy")),
    Option("container", "--container", "--container"),
    Option("floor", "--floor", "--floor"),
    Option("source", "--source", "--source"),
    Option("threads", "--threads", "--threads", widget="text", label="Threads"),
)
#: Options of ``sdbd deposit`` that are about its output files, not the pile: the app has none.
DEPOSIT_ONLY = ("--pile", "--no-positions", "--checkpoint", "--every", "--resume", "--quiet")
#: Mesh conversion options (`sdbd.mesh.convert`), with the mesh only.
MESH_OPTIONS = ("size", "scale", "spheres", "precision", "resolution", "no_volume_match")
#: The tag the equivalent ``sdbd deposit`` command writes its files under.
TAG = "page"


@dataclass(frozen=True)
class RunSettings:
    """Every option of a deposition, as ``sdbd deposit`` takes it (texts; None: not given).

    ``cell`` is the side of the square periodic cell (None: deposit's own, from the ``input``
    file of the working folder or the original's 3000 x 3000). Files (``custom``, ``mesh``,
    ``boundary``, a ``table(FILE)`` size distribution, ``mesh:path=FILE`` species) are paths.
    """

    dphi: str = "0.01"
    seed: str = "1"
    n: str = "3"
    particle: str = "spiky"
    count: str = "4000"
    redrop: str = "1"
    custom: str | None = None
    mesh: str | None = None
    size: str | None = None
    scale: str | None = None
    spheres: str | None = None
    precision: str | None = None
    resolution: str | None = None
    no_volume_match: bool = False
    size_distribution: str | None = None
    species: tuple[tuple[str, str], ...] = ()
    boundary: str | None = None
    container: str | None = None
    floor: str | None = None
    source: str | None = None
    rng: str = "reference"
    threads: str = "1"
    cell: str | None = None

    # ---- the engine's view -----------------------------------------------------------------

    def deposit_arguments(self, tag: str = TAG) -> list[str]:
        """The arguments of the equivalent ``sdbd deposit`` command (after ``deposit``)."""
        positional = [self.dphi, self.seed, self.n, self.particle, self.count, self.redrop, tag]
        options: list[str] = []
        default = RunSettings()
        for option in OPTIONS:
            value = getattr(self, option.name)
            if option.flag is None or value is None or value == getattr(default, option.name):
                continue
            if value is True:
                options.append(option.flag)
            elif option.name == "species":
                for spec, fraction in value:
                    options += [option.flag, str(spec), str(fraction)]
            else:
                options.append(f"{option.flag}={value}")
        return [*options, "--", *(str(p) for p in positional)]

    def deposit_command(self, tag: str = TAG) -> str:
        """``sdbd deposit ...`` as a shell line (files under their paths)."""
        arguments = self.deposit_arguments(tag)
        cut = arguments.index("--")
        ordered = arguments[cut + 1:] + arguments[:cut]  # positionals first, as people write it
        words = []
        for argument in ordered:
            flag, equals, value = argument.partition("=")
            if argument.startswith("--") and equals and not value.startswith("-"):
                words += [flag, value]  # --flag value, as people write it (a value like -1 keeps the =)
            else:
                words.append(argument)
        return "sdbd deposit " + " ".join(shlex.quote(w) for w in words)

    def config(self) -> Config:
        """The validated `Config`, made as ``sdbd deposit`` makes it (`ConfigError` with the
        engine's message otherwise); a given ``cell`` replaces the input file's."""
        from sdbd.cli.deposit import configuration

        args = _deposit_parser().parse_args(["deposit", *self.deposit_arguments()])
        args.quiet = True
        cell = None if self.cell is None else Cell.square(parse_number("cell", self.cell, float))
        config, _, _ = configuration(args, cell=cell)
        return config

    # ---- what it is, in words -------------------------------------------------------------

    @property
    def kind(self) -> str:
        """What makes the particles: ``"species"``, ``"mesh"``, ``"custom"`` or ``"library"``."""
        if self.species:
            return "species"
        if self.mesh:
            return "mesh"
        if self.custom:
            return "custom"
        return "library"

    def with_changes(self, **changes) -> RunSettings:
        return replace(self, **changes)

    # ---- the command lines of serve and screenshot ------------------------------------------

    @classmethod
    def from_arguments(cls, args: argparse.Namespace) -> RunSettings:
        """The settings of the options `add_run_arguments` added (``sdbd serve``, ``screenshot``)."""
        values = {}
        for option in OPTIONS:
            value = getattr(args, option.name, None)
            if value is None:
                continue
            if option.name == "species":
                value = tuple((str(spec), str(fraction)) for spec, fraction in value)
            values[option.name] = value
        if getattr(args, "no_redrop", False):
            values["redrop"] = "0"
        if getattr(args, "cell", None):
            if len(args.cell) != 1:
                raise ConfigError("cell", " ".join(args.cell), "one side: a pile is deposited in a square cell")
            values["cell"] = args.cell[0]
        return cls(**values)

    @classmethod
    def of_deposit(cls, args: argparse.Namespace) -> RunSettings:
        """The settings of a parsed ``sdbd deposit`` command line (its output options aside)."""
        values = {option.name: getattr(args, option.name) for option in OPTIONS
                  if getattr(args, option.name, None) is not None}
        if "species" in values:
            values["species"] = tuple((str(s), str(f)) for s, f in values["species"])
        return cls(**values)


FIELDS = tuple(f.name for f in fields(RunSettings))
#: Fields that name files (kept by their name only in a pile file's metadata).
FILE_FIELDS = ("custom", "mesh", "boundary")


def settings_metadata(settings: RunSettings, name_of=lambda path: path) -> dict:
    """The settings as a pile file's metadata (JSON): the fields that differ from the defaults,
    files by ``name_of`` their paths."""
    default = RunSettings()
    out = {}
    for name in FIELDS:
        value = getattr(settings, name)
        if value == getattr(default, name):
            continue
        if name in FILE_FIELDS and value is not None:
            value = name_of(value)
        out[name] = [list(pair) for pair in value] if name == "species" else value
    return out


def settings_of_pile(metadata: dict, n_particles: int) -> RunSettings | None:
    """The settings a pile file's metadata records: the page's own (``settings``), else what
    ``sdbd deposit --pile`` or an older page wrote (shape, Δφ, seed, count); None when it says
    nothing of them (a positions file)."""
    recorded = metadata.get("settings")
    if isinstance(recorded, dict):
        values = {k: v for k, v in recorded.items() if k in FIELDS and k not in FILE_FIELDS}
        if "species" in values:
            values["species"] = tuple((str(s), str(f)) for s, f in values["species"])
        values["count"] = str(metadata.get("count", values.get("count", n_particles)))
        return RunSettings(**values)
    if not any(key in metadata for key in ("dphi", "seed", "shape")):
        return None
    values = {"count": str(metadata.get("count", n_particles))}
    for key in ("dphi", "seed"):
        if key in metadata:
            values[key] = str(metadata[key])
    shape = metadata.get("shape")
    if isinstance(shape, str):
        from sdbd.shape_library import LIBRARY

        if shape in LIBRARY:
            values["particle"] = shape
            spheres = metadata.get("spheres_per_particle")
            if shape == "spiky" and isinstance(spheres, int) and (spheres + 5) % 6 == 0:
                values["n"] = str((spheres + 5) // 6)
            elif shape == "cube" and isinstance(spheres, int):
                values["n"] = next((str(n) for n in range(2, 200) if n**3 - max(n - 2, 0) ** 3 == spheres), "3")
    return RunSettings(**values)


class _Refusing(argparse.ArgumentParser):
    """The engine's deposit parser, raising `ConfigError` instead of exiting the server."""

    def error(self, message: str):
        raise ConfigError("settings", message, "the options of sdbd deposit")


_PARSER: argparse.ArgumentParser | None = None


def _deposit_parser() -> argparse.ArgumentParser:
    """A parser holding the engine's ``deposit`` sub-command alone (`sdbd.cli.deposit.add_parser`)."""
    global _PARSER
    if _PARSER is None:
        from sdbd.cli import Parser, deposit

        class Quiet(_Refusing, Parser):
            pass

        parser = Quiet(prog="sdbd")
        commands = parser.add_subparsers(dest="command", required=True)
        deposit.add_parser(commands)
        _PARSER = parser
    return _PARSER


def deposit_actions() -> dict[str, argparse.Action]:
    """The engine's ``deposit`` arguments by dest (positionals and options)."""
    parser = _deposit_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {action.dest: action for action in commands.choices["deposit"]._actions
            if action.dest != "help"}


def add_run_arguments(parser: argparse.ArgumentParser, count: int) -> None:
    """The pile options of ``sdbd serve`` and ``sdbd screenshot``: deposit's positionals as flags
    (``--dphi``, ``--seed``, ``--n``, ``--shape``, ``--count``, ``--no-redrop``), ``--cell``, and
    deposit's options with deposit's own flags, metavars and help (`OPTIONS`)."""
    actions = deposit_actions()
    group = parser.add_argument_group("the pile (the options of sdbd deposit)")
    defaults = RunSettings()
    for option in OPTIONS:
        action = actions[option.name]
        help_text = action.help or ""
        if option.name == "count":
            group.add_argument("--count", help=f"{help_text} (default {count})", default=str(count))
        elif option.name == "redrop":
            group.add_argument("--no-redrop", action="store_true", help="freeze collapsed particles (REDROP 0)")
        elif option.flag is None:
            default = getattr(defaults, option.name)
            group.add_argument(option.serve, dest=option.name, metavar=option.name.upper(),
                               help=f"{help_text} (default {default})")
        elif isinstance(action, argparse._StoreTrueAction):
            group.add_argument(option.serve, dest=option.name, action="store_true", help=help_text)
        else:
            kwargs = {"dest": option.name, "metavar": action.metavar, "help": help_text}
            if isinstance(action, argparse._AppendAction):
                kwargs.update(action="append", nargs=action.nargs)
            group.add_argument(option.serve, **kwargs)
    group.add_argument(
        "--cell", nargs="+", metavar=("LX", "LY"),
        help="side of the square periodic cell (default: the input file here, else 3000); with "
        "--load, the periods LX LY of a positions file's cell (one value: square)")


def mesh_options(options: dict):
    """The `sdbd.mesh.MeshOptions` of the mesh options of `RunSettings` (texts, as ``sdbd
    deposit`` takes them), parsed as ``sdbd deposit`` parses them."""
    from sdbd.mesh import MeshOptions

    numbers = {name: options.get(name) for name in MESH_OPTIONS if name != "no_volume_match"}
    return MeshOptions.parse(**numbers, match_volume=not options.get("no_volume_match"))


def cell_periods(args: argparse.Namespace) -> tuple[float, float] | None:
    """The periods given with ``--cell`` (one side: a square), or None."""
    if args.cell is None:
        return None
    if len(args.cell) > 2:
        raise ConfigError("cell", " ".join(args.cell), "one side, or the two periods LX LY")
    values = [parse_number("cell", value, float) for value in args.cell]
    return values[0], values[-1]


def describe_config(config: Config) -> str:
    """The run in a line: particle, count, cell, Δφ, seed."""
    mixture = config.mixture
    if mixture is not None and len(mixture) > 1:
        what = "mixture of " + ", ".join(f"{s.name} {s.fraction:g}" for s in mixture)
    else:
        shape = config.shape
        spheres = len(shape.radii)
        what = f"{shape.name} ({spheres} sphere{'s' if spheres != 1 else ''})"
        if mixture is not None and mixture[0].size is not None:
            what += f", sizes {mixture[0].size.describe()}"
    return (f"{what}, {config.count:,} particles, cell {config.cell.lx:g} x {config.cell.ly:g}, "
            f"Δφ {config.dphi:g}, seed {config.seed}")


def file_name_stem(config: Config) -> str:
    """A download's name from the run's parameters: ``spiky-n3-dphi0.01-seed1-4000``."""
    mixture = config.mixture
    if mixture is not None and len(mixture) > 1:
        what = "mixture-" + "-".join(s.shape.name for s in mixture)
    else:
        what = config.shape.name
        n = _size_parameter(config)
        if n is not None:
            what += f"-n{n}"
    return _safe(f"{what}-dphi{config.dphi:g}-seed{config.seed}-{config.count}")


def _size_parameter(config: Config) -> int | None:
    """n of a spiky or cube particle (from its sphere count), else None."""
    shape = config.shape
    k = len(shape.radii)
    if shape.name == "spiky" and (k + 5) % 6 == 0:
        return (k + 5) // 6
    if shape.name == "cube":
        for n in range(2, 200):
            if n**3 - max(n - 2, 0) ** 3 == k:
                return n
    return None


def _safe(text: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "sdbd"

