"""``sdbd sweep SPEC.toml --out DIR``: many depositions as Dask tasks, one results table, plots.

The spec's lists are swept as a grid (see `sdbd.sweep.spec`); each case is the run ``sdbd
deposit`` makes with the same parameters. By default a local Dask cluster of one single-threaded
worker process per core runs them; ``--scheduler ADDRESS`` uses a running cluster. Rerunning skips
the complete cases; failed ones are recorded with their error and retried on the next run.
"""

from __future__ import annotations

import argparse

from ..config import parse_number
from ..errors import ConfigError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="run a parameter sweep (a TOML grid of depositions) on Dask, with a results table and plots",
        description=__doc__.split("\n\n")[1],
    )
    parser.add_argument("spec", metavar="SPEC.toml", help="the sweep: [grid] of parameters, lists swept")
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder (resumed when it exists)")
    parser.add_argument("--workers", metavar="K", help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="use the running Dask scheduler at ADDRESS (tcp://host:port)")
    parser.add_argument(
        "--dashboard", metavar="HOST:PORT", default="127.0.0.1:0",
        help="dashboard address of the local cluster (default: a free port on 127.0.0.1)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress, only errors")


def run(args: argparse.Namespace) -> int:
    from ..sweep.spec import load_spec

    cases = load_spec(args.spec)  # bad specs fail here (counted, every value checked in one case), before any cluster starts
    workers = None if args.workers is None else parse_number("workers", args.workers, int)
    try:
        from ..sweep.runner import run_sweep
    except ImportError as error:
        raise ConfigError("sweep", f"missing module {error.name}", "pip install 'sdbd' with its dependencies (dask[distributed], pandas, pyarrow)") from None
    echo = (lambda text: None) if args.quiet else None
    table = run_sweep(
        cases, args.out, workers=workers, scheduler=args.scheduler, dashboard=args.dashboard,
        progress=not args.quiet, echo=echo,
    )
    return 1 if (table["status"] == "failed").any() else 0
