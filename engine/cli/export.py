"""``sdbd export FILE --out OUT``: convert a pile to VTK, XYZ, LAMMPS data, CSV, .npz or positions."""

from __future__ import annotations

import argparse

from ..errors import ConfigError
from ..export import SUFFIXES, export
from ..packing_files import read_packing
from . import outputs
from .analyze import add_input_arguments, say_per_particle


def add_parser(subparsers) -> None:
    """Register ``export`` with its options on the ``sdbd`` sub-command parsers."""
    parser = subparsers.add_parser(
        "export",
        help="write a pile as VTK, extended XYZ, LAMMPS data, CSV, .npz or positions",
        description="Convert a pile file (.npz) or an original positions file; the format "
        f"follows the suffix of OUT ({', '.join(SUFFIXES)}), or --format positions.",
    )
    add_input_arguments(parser)
    parser.add_argument("--out", required=True, metavar="OUT", help="file to write")
    parser.add_argument(
        "--format",
        choices=["positions"],
        help="write the original's positions format (x y z R lines) whatever the suffix",
    )


def run(args: argparse.Namespace) -> int:
    """Read the packing and write it to ``--out`` (tried first; a failed write names the path)."""
    outputs.probe("out", args.out)
    outputs.check_distinct({"FILE": args.file, "out": args.out})
    packing = read_packing(args.file, args.per_particle, args.cell)
    try:
        export(packing, args.out, format=args.format)
    except OSError as error:
        raise ConfigError("out", args.out, f"a file that can be written ({outputs.failure(args.out, error)})") from None
    print(f"wrote {args.out}: {packing.n_spheres} spheres, {packing.n_particles} particles")
    say_per_particle(args, packing)
    return 0
