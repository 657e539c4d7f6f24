"""``sdbd deposit DPHI SEED N PARTICLE COUNT REDROP TAG``: the original program's run.

Positional arguments as the original's (``sdbd deposit 0.01 84328 3 1 1000 1 tmp``), the `input`
file of the working directory when present, and the original's three output files:
``positions/positions<TAG>`` (overwritten, atomically), ``details/state<TAG>`` and ``cms/cms<TAG>``
(one line appended per run). Ctrl-C or SIGTERM writes the particles settled so far. Every output
is tried before the run; a write that fails at the end still leaves the others. Checkpoints
(``--checkpoint FILE --every K``, ``--resume``) make a long run restartable with identical output.
"""

from __future__ import annotations

import argparse
import contextlib
import re
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from ..atomic import append_line
from ..checkpoint import load_checkpoint, save_checkpoint
from ..config import (
    CLUSTER_FILE_BYTES, INPUT_FILE_BYTES, MESH_FILE_BYTES, SIZE_TABLE_BYTES, Cell, Config, default_input, parse_number,
    positions_text_limit,
)
from ..container import Container
from ..deposition import ContainerOverflow, Deposition
from ..drop_region import Source
from ..errors import ConfigError
from ..floor import Floor
from ..mesh import MeshOptions, convert
from ..mixture import parse_size, parse_species
from ..packing_files import read_positions, save_pile, write_positions
from ..reading import file_digest
from ..shape_library import library_help
from ..shapes import Shape
from . import outputs
from .streaming import OverlapTally, PositionsWriter

_POSITIONAL = (
    ("dphi", "Δφ step in radians, in (0, pi/2), e.g. 0.01"),
    ("seed", "seed of the random stream"),
    ("n", "size parameter: spheres per half-axis + 1 (spiky), per edge (cube); ignored by the other shapes"),
    ("particle", "0 sphere, 1 spiky, 2 cube, or a library shape spec NAME[:key=value,...] "
     f"(e.g. rod:aspect=4) of {library_help()}; see docs/shapes.md"),
    ("count", "number of particles"),
    ("redrop", "1: redrop collapsed particles, 0: freeze them"),
    ("tag", "suffix of the output file names"),
)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "deposit",
        help="run a deposition like the original program (same arguments, input file, outputs)",
        description=__doc__.split("\n\n")[1],
    )
    for name, text in _POSITIONAL:
        parser.add_argument(name, metavar=name.upper(), help=text)
    parser.add_argument("--custom", metavar="FILE", help="cluster file of 'x y z R' lines (replaces PARTICLE and N)")
    add_mesh_arguments(parser, "--mesh", "triangle mesh (STL, OBJ, PLY, ...) converted to a sphere cluster (replaces PARTICLE and N; needs sdbd[mesh])")
    parser.add_argument(
        "--size-distribution", metavar="DIST",
        help="scale each particle by a factor from uniform(MEAN,SPREAD), normal(MEAN,SPREAD), lognormal(MEAN,SPREAD) or table(FILE of 'size fraction' lines); SPREAD is the standard deviation",
    )
    parser.add_argument(
        "--species", nargs=2, action="append", metavar=("SHAPE", "FRACTION"),
        help="a species of a mixture (repeat; number fractions sum to 1): SHAPE is a shape spec, e.g. 'spiky:n=3', 'cube:n=3,size=normal(1,0.1)', 'mesh:path=grain.stl,diameter=60' (replaces PARTICLE and N)",
    )
    parser.add_argument(
        "--boundary", metavar="FILE",
        help="fixed spheres placed before deposition ('x y z R' lines: a rough floor, walls); written first in the positions file",
    )
    parser.add_argument(
        "--threads", metavar="K",
        help="threads that settle the pile together (default 1: the serial kernel; 'auto': the cores this process may use); the outputs are the same for every K",
    )
    parser.add_argument(
        "--container", metavar="SPEC",
        help="walls of fixed spheres round the pile, centred in the cell: 'cylinder:diameter=D' or 'box:lx=A,ly=B', optionally ',wall_radius=r,height=H' (default: the particles' sphere radius, a height computed from COUNT); written first in the positions file",
    )
    parser.add_argument(
        "--floor", metavar="SPEC",
        help="'flat' (the original's sticky ground, default) or 'rough[:radius=r,spacing=s]': a random close layer of fixed spheres from SEED, on which particles roll",
    )
    parser.add_argument(
        "--source", metavar="SPEC",
        help="where the centres of mass are dropped: 'uniform' (default: the cell, or the container's opening), 'point:x=X,y=Y', 'disc:x=X,y=Y,radius=R', 'rect:x0=..,y0=..,x1=..,y1=..', 'line:x0=..,y0=..,x1=..,y1=..'",
    )
    parser.add_argument("--rng", default="reference", help="'reference' (the original's stream, default) or 'numpy'")
    parser.add_argument("--pile", metavar="FILE", help="also write the pile as an sdbd pile file (.npz)")
    parser.add_argument(
        "--no-positions", action="store_true",
        help="do not write the positions text file (with --pile: the pile file alone holds the pile; 10^8 spheres are ~5 GB of text)",
    )
    parser.add_argument("--checkpoint", metavar="FILE", help="save a checkpoint to FILE every --every particles")
    parser.add_argument("--every", metavar="K", default="100", help="checkpoint interval in particles (default 100)")
    parser.add_argument("--resume", action="store_true", help="continue from --checkpoint FILE")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


MESH_FLAGS = ("size", "scale", "spheres", "precision", "resolution")
"""The mesh conversion options given as numbers (`add_mesh_arguments`), as `MeshOptions` names them."""


def mesh_options(args: argparse.Namespace) -> MeshOptions:
    """The `MeshOptions` of the mesh conversion flags (`add_mesh_arguments`), checked."""
    return MeshOptions.parse(**{name: getattr(args, name) for name in MESH_FLAGS}, match_volume=not args.no_volume_match)


def add_mesh_arguments(parser, flag: str, text: str) -> None:
    """The mesh and its conversion options (shared by ``deposit --mesh`` and ``shape``)."""
    parser.add_argument(flag, metavar="MESH", help=text)
    group = parser.add_argument_group("mesh conversion (multisphere)")
    group.add_argument("--size", metavar="D", help="diameter of the volume-equivalent sphere, in the cell's units (default: the mesh's own units)")
    group.add_argument("--scale", metavar="F", help="scale the mesh's coordinates by F instead")
    group.add_argument("--spheres", metavar="K", help="at most K spheres (the precision criterion is then off unless --precision is given)")
    group.add_argument("--precision", metavar="P", help="voxel precision in (0, 1] at which to stop adding spheres (default 0.9)")
    group.add_argument("--resolution", metavar="DIV", help="voxels across the mesh's shortest bounding-box edge (default 60)")
    group.add_argument("--no-volume-match", action="store_true", help="keep multisphere's radii (by default they are offset so the union has the mesh's volume)")


def particle_configuration(args) -> tuple[dict, dict]:
    """The shape keywords of `Config` (shape, size, species) and the mesh conversion options."""
    options = mesh_options(args)
    chosen = [flag for flag, value in (("--custom", args.custom), ("--mesh", args.mesh), ("--species", args.species)) if value]
    if len(chosen) > 1:
        raise ConfigError(chosen[1], "given with " + chosen[0], "one of --custom, --mesh, --species")
    if options.given() and not args.mesh:
        raise ConfigError(next(iter(options.given())).replace("_", "-"), "without --mesh", "mesh conversion options only with --mesh")
    keywords: dict = {}
    if args.species:
        n = parse_number("n", args.n, int)
        keywords["species"] = tuple(parse_species(spec, fraction, n) for spec, fraction in args.species)
    elif args.mesh:
        fit = convert(args.mesh, options)
        keywords["shape"] = fit.shape
        if not args.quiet:
            print("\n".join(f"mesh {args.mesh}: {line}" for line in fit.report.lines()), file=sys.stderr)
    elif args.custom:
        keywords["shape"] = Shape.from_file(args.custom)
    else:
        n = parse_number("n", args.n, int)
        text = str(args.particle).strip()
        particle = parse_number("particle", text, int) if text.lstrip("+-").isdigit() else text
        try:
            keywords["shape"] = Shape.from_name(particle, n)
        except ConfigError as error:
            if error.parameter != "shape":
                raise
            raise ConfigError("particle", text, "0 (sphere), 1 (spiky), 2 (cube) or " + error.allowed) from None
    if args.size_distribution:
        size = parse_size(args.size_distribution)
        if args.species:
            raise ConfigError("size-distribution", args.size_distribution, "a size per species in a mixture (SHAPE:...,size=DIST)")
        keywords["size"] = size
    return keywords, options


_MESH_IN_SPEC = re.compile(r"(?:^|[:,])\s*path\s*=\s*([^,]*)")
"""The mesh file of a species spec ``mesh:path=FILE,...``."""


def input_files(args, config: Config) -> dict[str, str]:
    """The SHA-256 of every file the run read, by what it is: the input file, --custom, --mesh,
    --boundary, each size table and each species' mesh (for a checkpoint's identity)."""
    files = {}
    if Path("input").exists() and not Path("input").is_dir():
        files["input"] = file_digest("input", "input", INPUT_FILE_BYTES)
    for name, path, limit in (("custom", args.custom, CLUSTER_FILE_BYTES), ("mesh", args.mesh, MESH_FILE_BYTES),
                              ("boundary", args.boundary, positions_text_limit())):
        if path:
            files[name] = file_digest(path, name, limit)
    sizes = [config.size] + [s.size for s in config.species]
    for size in sizes:
        if size is not None and size.kind == "table":
            files[f"size table {size.source}"] = file_digest(size.source, "size table", SIZE_TABLE_BYTES)
    for spec, _ in args.species or ():
        if spec.strip().lower().startswith("mesh:"):
            for path in _MESH_IN_SPEC.findall(spec.partition(":")[2]):
                files[f"mesh {path.strip()}"] = file_digest(path.strip(), "species mesh", MESH_FILE_BYTES)
    return files


@contextlib.contextmanager
def progress_bar(label: str, enabled: bool):
    """A rich progress bar with particles per second on a terminal; yields ``advance(done, total)``."""
    if not enabled:
        yield lambda done, total: None
        return
    columns = (
        TextColumn(f"[bold]{label}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]:.0f} particles/s"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, transient=False) as progress:
        task = progress.add_task(label, total=None, rate=0.0)
        start = time.perf_counter()

        def advance(done: int, total: int) -> None:
            elapsed = time.perf_counter() - start
            progress.update(task, completed=done, total=total, rate=done / elapsed if elapsed > 0 else 0.0)

        yield advance


STOP_SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Signals that stop a run with the particles settled so far written, and their exit codes."""
POLL = 0.05
"""Seconds between two looks of the main thread at the worker (signals are handled between)."""


class Stopper:
    """What SIGINT and SIGTERM do during ``deposit``: before a run is attached (the particles are
    being drawn) they abort at once (KeyboardInterrupt: nothing settled, nothing written); then
    they call `Deposition.request_stop`, so the run ends with whole particles, which are written."""

    def __init__(self) -> None:
        self.caught: list[int] = []
        self.deposition: Deposition | None = None

    def __call__(self, signum, frame) -> None:
        self.caught.append(signum)
        if self.deposition is None:
            raise KeyboardInterrupt
        self.deposition.request_stop()

    def attach(self, deposition: Deposition) -> None:
        self.deposition = deposition

    @property
    def exit_code(self) -> int:
        return STOP_SIGNALS[self.caught[0]]


@contextlib.contextmanager
def stop_on_signals():
    """SIGINT and SIGTERM handled by a `Stopper` (yielded) inside the block."""
    stopper = Stopper()
    previous = {number: signal.signal(number, stopper) for number in STOP_SIGNALS}
    try:
        yield stopper
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


def run_in_worker(work, *args) -> None:
    """Run ``work(*args)`` in a worker thread (the kernels release the GIL) while the main thread
    waits in short steps, so a signal handler runs at once; re-raise what the worker raised."""
    raised: list[BaseException] = []

    def target():
        try:
            work(*args)
        except BaseException as error:  # handed to the main thread, re-raised there
            raised.append(error)

    worker = threading.Thread(target=target, name="sdbd-deposit", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(POLL)
    if raised:
        raise raised[0]


def configuration(args: argparse.Namespace, cell: Cell | None = None) -> tuple[Config, dict, object]:
    """The validated configuration, what a checkpoint's identity adds to it (`sdbd.checkpoint`:
    the digests of the files read, the mesh options) and the input file; ``cell`` replaces the
    input file's cell (the app's square cell side)."""
    dphi = parse_number("dphi", args.dphi, float)
    seed = parse_number("seed", args.seed, int)
    count = parse_number("count", args.count, int)
    redrop = parse_number("redrop", args.redrop, int)
    if redrop not in (0, 1):
        raise ConfigError("redrop", args.redrop, "0 (freeze) or 1 (redrop) is allowed")
    threads = 1 if args.threads is None else None if args.threads == "auto" else parse_number("threads", args.threads, int)
    inputs = default_input(".")
    if cell is not None:
        inputs = replace(inputs, cell=cell)
    keywords, options = particle_configuration(args)
    boundary = None
    if args.boundary:
        fixed = read_positions(args.boundary, 1, inputs.cell.box)
        boundary = (fixed.centres, fixed.radii)
    surroundings = surroundings_configuration(args)
    try:
        config = Config(
            count=count, dphi=dphi, seed=seed, redrop=bool(redrop), cell=inputs.cell,
            rng=args.rng, boundary=boundary, threads=threads, **keywords, **surroundings,
        )
    except ConfigError as error:
        if error.parameter == "size":
            raise ConfigError("size-distribution", args.size_distribution, error.allowed) from None
        if error.parameter != "cell" or cell is not None:
            raise
        if Path("input").is_file():
            where = "cell of the input file input (nx*dx x ny*dy)"
        else:
            where = "cell (the default; no input file sets nx, dx, ny, dy)"
        raise ConfigError(where, error.value, error.allowed) from None
    return config, {"files": input_files(args, config), "mesh options": options.given()}, inputs


def surroundings_configuration(args: argparse.Namespace) -> dict:
    """The container, floor and source keywords of `Config` from ``--container``, ``--floor``,
    ``--source`` (parsed: a bad one is a `ConfigError` naming it)."""
    keywords = {}
    for name, kind in (("container", Container), ("floor", Floor), ("source", Source)):
        text = getattr(args, name, None)
        if text is not None:
            keywords[name] = kind.parse(text)
    return keywords


def surroundings_identity(config: Config) -> dict:
    """The container, floor and source of ``config`` as their canonical texts, those given only."""
    return {name: getattr(config, name).text() for name in ("container", "floor", "source") if getattr(config, name) is not None}


def species_metadata(run: Deposition) -> dict:
    """The species' names and each settled particle's species, for the pile file (none without
    a mixture)."""
    mixture = run.config.mixture
    if mixture is None:
        return {}
    return {"species": [s.name for s in mixture], "particle_species": run.species[: run.settled].tolist()}


def fixed_metadata(run: Deposition) -> dict:
    """How many fixed spheres lead the pile (walls, floor, boundary file) and the container,
    floor and source that made them, for the pile file (nothing without fixed spheres)."""
    if not run.fixed_counts:
        return {}
    return {"fixed": sum(run.fixed_counts.values()), "fixed_parts": dict(run.fixed_counts), **surroundings_identity(run.config)}


def filling_height(run: Deposition) -> float:
    """The cms file's height: of every sphere, as the original's (a boundary file's spheres
    count), but of the particles alone in a container or on a rough floor, whose fixed spheres
    would make it their own height."""
    return run.packing().filling_height(fixed=run.config.surroundings is None)


def output_names(inputs, tag: str, args: argparse.Namespace) -> dict[str, str]:
    """The files this run writes, by the name the errors use."""
    names = {} if args.no_positions else {"positions file": inputs.positions_prefix + tag}
    names.update({"state file": inputs.details_prefix + tag, "cms file": inputs.cms_prefix + tag})
    if args.pile:
        names["--pile"] = args.pile
    if args.checkpoint:
        names["--checkpoint"] = args.checkpoint
    return names


def check_outputs(names: dict[str, str]) -> None:
    """Before the run: distinct files, each writable (tried, see `sdbd.cli.outputs`)."""
    outputs.check_distinct(names)
    for label, name in names.items():
        outputs.probe(label, name, append=label in ("state file", "cms file"))


def write_outputs(run: Deposition, inputs, tag: str, pile_file: str | None, writer: PositionsWriter | None,
                  tally: OverlapTally) -> list[str]:
    """The original's three files (positions renamed into place by ``writer``, which wrote it
    during the run, unless there is none: ``--no-positions``; state and cms appended) and the pile
    file; each is written even when another fails (a positions file the writer could not write is
    written whole once more). Returns the failures (path: reason)."""
    packing = run.packing()  # the pile's own arrays, not a copy
    failures: list[str] = []

    def attempt(name: str, write) -> None:
        try:
            write()
        except OSError as error:
            failures.append(outputs.failure(name, error))

    positions = inputs.positions_prefix + tag
    if writer is not None and writer.finish(run.pile.count) is not None:
        attempt(positions, lambda: write_positions(positions, packing))
    tally.update()
    state = inputs.details_prefix + tag
    attempt(state, lambda: append_line(
        state, f"  Number of complex particles:  {run.settled}  Number of intersections  {tally.pairs}"
    ))
    cms = inputs.cms_prefix + tag
    attempt(cms, lambda: append_line(cms, format(filling_height(run), ".15g")))
    if pile_file:
        metadata = {"tag": tag, "dphi": run.config.dphi, "seed": run.config.seed}
        metadata.update(species_metadata(run))
        metadata.update(fixed_metadata(run))
        attempt(pile_file, lambda: save_pile(pile_file, packing, metadata))
    return failures


MAX_CHUNK = 4096
"""Most particles settled in one kernel call of `deposit_loop` (the chunk adapts to ~0.1-0.5 s)."""


class CheckpointAborted(Exception):
    """A stop came while a checkpoint was written: the write is dropped, the last one stays."""


def deposit_loop(deposition: Deposition, args, every: int, recorded: dict, advance, failures: list,
                 writer: PositionsWriter | None, tally: OverlapTally, overflow: list | None = None) -> None:
    """Settle particles in adaptive chunks (~0.1-0.5 s per kernel call) until done or stopped,
    handing each chunk's spheres to ``writer`` (if any) and ``tally`` and saving a checkpoint (with
    ``recorded``: the files read, see `configuration`) every ``every`` particles; a checkpoint
    that cannot be written stops the run (its reason goes to ``failures``), and so does a pile that
    reaches the top of its container's walls (the message goes to ``overflow``); a stop while one
    is written drops it (the one before stays)."""
    config = deposition.config
    chunk = 1
    tally.update()  # the boundary's spheres and a resumed run's
    if writer is not None:
        writer.advance(deposition.pile.count, lambda: deposition.stop_requested)
    while not deposition.done and not deposition.stop_requested:
        if args.checkpoint:
            chunk = min(chunk, every - deposition.settled % every)
        began = time.perf_counter()
        try:
            deposition.run(chunk)
        except ContainerOverflow as error:
            if overflow is None:
                raise
            overflow.append(str(error))
            return
        took = time.perf_counter() - began
        chunk = min(MAX_CHUNK, 2 * chunk) if took < 0.1 else max(1, chunk // 2) if took > 0.5 else chunk
        tally.update()
        if writer is not None:
            writer.advance(deposition.pile.count, lambda: deposition.stop_requested)
        advance(deposition.settled, config.count)
        if args.checkpoint and deposition.settled % every == 0 and not deposition.stop_requested:
            try:
                save_checkpoint(args.checkpoint, deposition, recorded, abort=_aborting(deposition))
            except CheckpointAborted:
                pass
            except OSError as error:
                failures.append(outputs.failure(args.checkpoint, error))
                deposition.request_stop()


def _aborting(deposition: Deposition):
    def check() -> None:
        if deposition.stop_requested:
            raise CheckpointAborted
    return check


def run(args: argparse.Namespace) -> int:
    outputs.check_tag(args.tag)
    config, recorded, inputs = configuration(args)
    every = parse_number("every", args.every, int)
    if every < 1:
        raise ConfigError("every", args.every, "a whole number >= 1 is allowed")
    if args.resume and not args.checkpoint:
        raise ConfigError("resume", True, "--resume needs --checkpoint FILE")
    if args.no_positions and not args.pile:
        raise ConfigError("no-positions", True, "--no-positions needs --pile FILE (the pile must be written somewhere)")
    names = output_names(inputs, args.tag, args)
    check_outputs(names)
    failures: list[str] = []
    with stop_on_signals() as stopper:
        try:
            deposition = Deposition(config)  # draws every particle: seconds for a million
            if args.resume:
                load_checkpoint(args.checkpoint, deposition, recorded)
        except KeyboardInterrupt:
            print("sdbd deposit: interrupted before the first particle settled; nothing written", file=sys.stderr)
            return stopper.exit_code
        stopper.attach(deposition)
        start = time.perf_counter()
        writer = None if args.no_positions else PositionsWriter(names["positions file"], deposition.pile)
        tally = OverlapTally(deposition.pile, config.tolerances.overlap)
        overflow: list[str] = []
        try:
            with progress_bar("depositing", enabled=not args.quiet and sys.stderr.isatty()) as advance:
                run_in_worker(deposit_loop, deposition, args, every, recorded, advance, failures, writer, tally, overflow)
                failures += write_outputs(deposition, inputs, args.tag, args.pile, writer, tally)
        finally:
            if writer is not None:
                writer.discard()  # after finish: nothing left; after an exception: the temporary file
    elapsed = time.perf_counter() - start
    if overflow:
        print(f"sdbd deposit: error: {overflow[0]} (wrote the {deposition.settled} particles settled)", file=sys.stderr)
        return 2
    if failures:
        print(
            f"sdbd deposit: error: could not write {'; '.join(failures)} "
            f"(the other outputs hold the {deposition.settled} particles settled)",
            file=sys.stderr,
        )
        return 2
    if not args.quiet:
        print(
            f"{deposition.settled} particles in {elapsed:.1f} s, "
            f"{deposition.total_events / max(deposition.settled, 1):.2f} events per particle, "
            f"{deposition.redrops} redrops; H = {filling_height(deposition):.6g}; "
            f"wrote {names.get('positions file', args.pile)}",
            file=sys.stderr,
        )
    if stopper.caught:
        print(f"interrupted: wrote the {deposition.settled} particles settled so far", file=sys.stderr)
        return stopper.exit_code
    return 0
