"""The ``sdbd`` command: the engine's sub-commands (``sdbd.cli``) plus the browser app's
``serve`` and ``screenshot``.

This is the console script's entry point (``[project.scripts] sdbd = "sdbd.app.cli:main"``): the
command is assembled here, where both packages are visible, so the engine never imports the app.
Nothing here imports viser: ``sdbd deposit`` stays light, and ``serve``/``screenshot`` import
the server and the exporter only when they run. Each ``add_*_parser`` adds its sub-command and
sets ``func``, whose run function returns the exit code; a `ConfigError` becomes a one-line
message and exit code 2 (``sdbd.cli.dispatch``).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING

from sdbd.config import Cell, Config, parse_number
from sdbd.errors import ConfigError

# numpy and numba (sdbd.deposition, sdbd.shapes, sdbd.packing_files) are imported where
# used: ``sdbd`` handles Ctrl-C from its first line on (sdbd.cli.dispatch)
if TYPE_CHECKING:  # pragma: no cover
    from .server import OpenedPile


def _add_pile_arguments(parser: argparse.ArgumentParser, count: int) -> None:
    group = parser.add_argument_group("the pile")
    group.add_argument("--shape", default="spiky", help="sphere, spiky (default) or cube")
    group.add_argument("--n", default="3", help="size parameter of spiky and cube particles (default 3)")
    group.add_argument("--custom", metavar="FILE", help="cluster file of 'x y z R' lines (replaces --shape)")
    group.add_argument("--count", default=str(count), help=f"number of particles (default {count})")
    group.add_argument("--seed", default="1", help="seed of the random stream (default 1)")
    group.add_argument("--dphi", default="0.01", help="Δφ step in radians (default 0.01)")
    group.add_argument(
        "--cell", nargs="+", metavar=("LX", "LY"),
        help="side of the square periodic cell (default 3000); with --load, the periods LX LY of a "
        "positions file's cell (one value: square; default: the input file here, else 3000 3000)")
    group.add_argument("--no-redrop", action="store_true", help="freeze collapsed particles")


def _load_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--load", metavar="PILEFILE", help=f"{what} this pile file (.npz) or positions file (.gz ok) instead of depositing")
    parser.add_argument("--per-particle", type=int, metavar="K", help="spheres per particle of a positions file (--load; default 1)")


def cell_from_args(args: argparse.Namespace) -> tuple[float, float] | None:
    """The periods given with ``--cell`` (one side: a square), or None."""
    if args.cell is None:
        return None
    if len(args.cell) > 2:
        raise ConfigError("cell", " ".join(args.cell), "one side, or the two periods LX LY")
    values = [parse_number("cell", value, float) for value in args.cell]
    return values[0], values[-1]


def config_from_args(args: argparse.Namespace) -> Config:
    """The validated `Config` of the pile options (a new pile deposits in a square cell of side
    LX)."""
    box = cell_from_args(args)
    from sdbd.shapes import Shape

    if box is not None and box[0] != box[1] and not args.load:
        raise ConfigError("cell", box, "one side: a pile is deposited in a square cell (LX LY only with --load)")
    if args.custom:
        shape = Shape.from_file(args.custom)
    else:
        shape = Shape.from_name(args.shape, parse_number("n", args.n, int))
    return Config(
        shape=shape,
        count=parse_number("count", args.count, int),
        dphi=parse_number("dphi", args.dphi, float),
        seed=parse_number("seed", args.seed, int),
        redrop=not args.no_redrop,
        cell=Cell.square(3000.0 if box is None else box[0]),
    )


def pile_from_args(args: argparse.Namespace) -> OpenedPile | None:
    """The pile file of ``--load`` read as ``sdbd analyze`` reads it, or None without ``--load``."""
    if not args.load:
        return None
    from sdbd.packing_files import read_packing

    from .gui import pile_file_species
    from .server import OpenedPile

    packing = read_packing(args.load, args.per_particle, cell_from_args(args))
    species, names = pile_file_species(args.load) or (None, ())
    return OpenedPile(args.load, packing, species, names)


# ---- serve ------------------------------------------------------------------------------------


def add_serve_parser(subparsers) -> None:
    """Register ``serve``."""
    parser = subparsers.add_parser(
        "serve",
        help="start the browser app: a live pile, controls, figures and descent replays",
        description="Start the web app and begin depositing the default pile at once "
        "(spiky n = 3, 4 000 particles, 3000 x 3000 cell, seed 1, Δφ 0.01: about as tall as wide, "
        "52 000 spheres), or show a finished pile "
        "with --load; open the printed URL.",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; 0.0.0.0 for all)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    _load_arguments(parser, "show")
    _add_pile_arguments(parser, count=4_000)
    parser.set_defaults(func=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    from .server import serve

    config = config_from_args(args)
    return serve(args.host, args.port, config, pile_from_args(args))


# ---- screenshot -------------------------------------------------------------------------------


def add_screenshot_parser(subparsers) -> None:
    """Register ``screenshot``."""
    parser = subparsers.add_parser(
        "screenshot",
        help="deposit (or load) a pile and write a PNG of its 3D view through headless Chromium",
        description="Deposit a pile (or load one with --load) and render it in headless Chromium "
        "(/usr/bin/chromium, software WebGL). The default camera frames the whole pile. "
        "Software rendering takes about 1 s per 2 000 spheres.",
    )
    parser.add_argument("--out", required=True, metavar="FILE.png", help="PNG to write")
    parser.add_argument("--width", type=int, default=1280, help="image width in pixels (default 1280)")
    parser.add_argument("--height", type=int, default=960, help="image height in pixels (default 960)")
    parser.add_argument(
        "--camera", metavar="AZ,EL[,ZOOM]",
        help="camera azimuth and elevation in degrees, optional zoom (default 35,22,1)",
    )
    parser.add_argument(
        "--colour", "--color", dest="colour", default="particle",
        choices=["particle", "height", "contacts", "order", "species"],
        help="colour mode (default particle; species: of a mixture's pile file, --load)",
    )
    _load_arguments(parser, "render")
    _add_pile_arguments(parser, count=1500)
    parser.set_defaults(func=run_screenshot)


def run_screenshot(args: argparse.Namespace) -> int:
    from . import export

    camera = export.Camera.parse(args.camera)
    for name in ("width", "height"):
        value = getattr(args, name)
        if not 16 <= value <= 8192:
            raise ConfigError(name, value, "16 to 8192 pixels")
    from sdbd.cli import outputs

    outputs.probe("out", args.out)  # before the pile and the browser: they may take minutes
    t0 = time.monotonic()
    if args.load:
        from sdbd.packing_files import read_packing

        packing = read_packing(args.load, args.per_particle, cell_from_args(args))
        what = f"{args.load}: {packing.n_particles} particles"
    else:
        from sdbd.deposition import Deposition

        config = config_from_args(args)
        deposition = Deposition(config)
        deposition.run()
        packing = deposition.packing()
        what = f"{config.shape.name}, {config.count} particles, seed {config.seed}"
    t1 = time.monotonic()
    contacts = None
    if args.colour == "contacts":
        from sdbd.analysis import contacts as find_contacts

        contacts = find_contacts(packing).per_particle
    species = None
    if args.load and args.colour == "species":
        from sdbd.packing_files import pile_species

        species = pile_species(args.load)
    if export.chromium_path() is None:
        print("sdbd screenshot: error: needs Chromium at /usr/bin/chromium (Debian package 'chromium') "
              "or $SDBD_CHROMIUM", file=sys.stderr)
        return 1
    timings = export.screenshot(
        args.out, packing.centres, packing.radii, packing.particle, packing.box,
        width=args.width, height=args.height, camera=camera, colour=args.colour, contacts=contacts,
        species=species,
    )
    print(
        f"wrote {args.out} ({args.width} x {args.height}): {what}, {timings['spheres']} spheres; "
        f"pile {t1 - t0:.1f} s, browser {timings['browser']:.1f} s, render {timings['render']:.1f} s"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The full ``sdbd`` parser: the engine's sub-commands, then ``serve`` and ``screenshot``."""
    from sdbd import cli as engine_cli

    return engine_cli.build_parser(extra=(add_serve_parser, add_screenshot_parser))


def main(argv: list[str] | None = None) -> int:
    """Run one ``sdbd`` sub-command; return its exit code."""
    from sdbd import cli as engine_cli

    return engine_cli.dispatch(build_parser, argv)
