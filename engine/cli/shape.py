"""``sdbd shape MESH --out CLUSTER.txt``: a triangle mesh as a cluster of spheres, with its fit report.

The cluster file has the ``x y z R`` lines that ``sdbd deposit --custom`` reads, in the frame of the
cluster's centre of mass, with the centre of mass and the jitter size as directives. A library shape
spec (``rod:aspect=4``) instead of a mesh writes that shape's cluster.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import ConfigError
from ..mesh import convert, write_cluster
from ..shapes import Shape
from .deposit import add_mesh_arguments, mesh_options


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "shape",
        help="convert a mesh (STL, OBJ, PLY, ...) into a sphere cluster file for --custom, with a fit report",
        description="Convert a triangle mesh into a cluster of overlapping spheres (multisphere) for "
        "sdbd deposit --custom, and print how well it fits the mesh.",
    )
    add_mesh_arguments(parser, "mesh", "mesh file (needs sdbd[mesh]), or a library shape spec such as rod:aspect=4")
    parser.add_argument("--out", metavar="CLUSTER.txt", required=True, help="cluster file to write ('x y z R' lines)")
    parser.add_argument("--json", action="store_true", help="print the fit report as one JSON object")


def run(args: argparse.Namespace) -> int:
    options = mesh_options(args)
    out = Path(args.out)
    if out.is_dir():
        raise ConfigError("out", args.out, "a file path, not a folder")
    if not Path(args.mesh).exists() and not any(sep in args.mesh for sep in "/\\") and "." not in args.mesh.split(":")[0]:
        if options.given():
            raise ConfigError(next(iter(options.given())).replace("_", "-"), "with a library shape", "mesh conversion options only with a mesh file")
        shape = Shape.from_name(args.mesh)
        write_cluster(out, shape, [f"sdbd shape {args.mesh}: {len(shape.radii)} spheres"])
        print(f"wrote {out}: {shape.name}, {len(shape.radii)} spheres", file=sys.stderr)
        return 0
    fit = convert(args.mesh, options)
    lines = fit.report.lines()
    write_cluster(out, fit.shape, [f"sdbd shape {args.mesh}"] + lines)
    if args.json:
        print(json.dumps(fit.report.summary()))
    else:
        print("\n".join(lines))
    print(f"wrote {out}", file=sys.stderr)
    return 0
