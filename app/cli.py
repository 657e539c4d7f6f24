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

from sdbd.errors import ConfigError

# numpy and numba (sdbd.deposition, sdbd.shapes, sdbd.packing_files) are imported where
# used: ``sdbd`` handles Ctrl-C from its first line on (sdbd.cli.dispatch)
if TYPE_CHECKING:  # pragma: no cover
    from .pile_view import OpenedPile
    from .settings import RunSettings


def _pile_arguments(parser: argparse.ArgumentParser, count: int) -> None:
    from .settings import add_run_arguments

    add_run_arguments(parser, count)


def _load_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--load", metavar="PILEFILE", help=f"{what} this pile file (.npz) or positions file (.gz ok) instead of depositing")
    parser.add_argument("--per-particle", type=int, metavar="K", help="spheres per particle of a positions file (--load; default: as the run's details/state<TAG> beside positions/positions<TAG> says, else 1)")


def settings_from_args(args: argparse.Namespace) -> RunSettings:
    """The run settings of the pile options (those of ``sdbd deposit``), validated: a bad one is
    the engine's `ConfigError` now, before a server or a browser starts."""
    from .settings import RunSettings

    if args.load:  # --cell gives the file's periods then, not a square side
        cell = args.cell
        args.cell = None
        try:
            settings = RunSettings.from_arguments(args)
        finally:
            args.cell = cell
        return settings
    settings = RunSettings.from_arguments(args)
    settings.config()
    return settings


def pile_from_args(args: argparse.Namespace) -> OpenedPile | None:
    """The pile file of ``--load`` read as ``sdbd analyze`` reads it, or None without ``--load``."""
    if not args.load:
        return None
    from sdbd.packing_files import read_packing

    from .pile_view import OpenedPile
    from .settings import cell_periods
    from .upload_files import pile_file_metadata, pile_file_species

    packing = read_packing(args.load, args.per_particle, cell_periods(args))
    species, names = pile_file_species(args.load) or (None, ())
    return OpenedPile(args.load, packing, species, names, pile_file_metadata(args.load))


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
    _pile_arguments(parser, count=4_000)
    parser.set_defaults(func=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    from .server import serve

    settings = settings_from_args(args)
    return serve(args.host, args.port, settings, pile_from_args(args))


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
    parser.add_argument("--caption", action="store_true",
                        help="add a strip below the view: the colour bar (or palette) and what the pile is")
    parser.add_argument(
        "--colour", "--color", dest="colour", default="particle",
        choices=["particle", "height", "contacts", "order", "species"],
        help="colour mode (default particle; species: of a mixture's pile file, --load)",
    )
    _load_arguments(parser, "render")
    _pile_arguments(parser, count=1500)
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
    species = None
    if args.load:
        opened = pile_from_args(args)
        packing, species = opened.packing, opened.species
        what = f"{args.load}: {packing.n_particles} particles"
    else:
        from sdbd import Deposition

        from .settings import describe_config

        config = settings_from_args(args).config()
        deposition = Deposition(config)
        deposition.run()
        packing = deposition.packing()
        what = describe_config(config)
        if config.mixture is not None:
            species = deposition.species[: deposition.settled]
    t1 = time.monotonic()
    contacts = None
    if args.colour == "contacts":
        from sdbd.analysis import contacts as find_contacts

        contacts = find_contacts(packing).per_particle
    if export.chromium_path() is None:
        print("sdbd screenshot: error: needs Chromium at /usr/bin/chromium (Debian package 'chromium') "
              "or $SDBD_CHROMIUM", file=sys.stderr)
        return 1
    timings = export.screenshot(
        args.out, packing.centres, packing.radii, packing.particle, packing.box,
        width=args.width, height=args.height, camera=camera, colour=args.colour, contacts=contacts,
        species=species if args.colour == "species" else None, caption=what if args.caption else None,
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
