"""``sdbd analyze FILE``: the figures of a finished pile, as a table, as JSON, and as plots."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rich.console import Console
from rich.table import Table

from ..analysis import Analysis, analyse
from ..analysis.container import deposited, height_profile, radial_profile
from ..atomic import atomic_write
from ..container import Container
from ..drop_region import Source
from ..errors import ConfigError
from ..packing_files import is_pile_file, load_pile, read_packing, spheres_per_particle
from ..reading import head
from ..segregation import SpeciesFigures, species_figures
from . import outputs

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_LABELS = {
    "particles": "particles",
    "spheres": "spheres",
    "box": "cell Lx, Ly",
    "filling_height": "filling height H (2 z_cm)",
    "phi_total": "phi over 0..H",
    "particle_size": "particle size",
    "bulk_phi": "bulk phi",
    "bulk_phi_error": "bulk phi error (block average)",
    "bulk_slab": "bulk slab [z_lo, z_hi]",
    "bulk_blocks": "bulk blocks",
    "bulk_phi_note": "bulk phi note",
    "mean_contacts": "contacts per particle",
    "contact_distribution": "particles with 0, 1, ... contacts",
    "floor_fraction": "fraction touching the floor",
    "mean_neighbours": "neighbouring particles",
    "orientation_s2": "orientation S2 (long axis vs z)",
    "orientation_note": "orientation note",
    "surface_mean": "surface height, mean",
    "surface_roughness": "surface roughness (rms)",
    "overlaps": "overlapping pairs",
    "below_floor": "spheres below the floor",
    "worst_overlap": "worst overlap",
    "pair_search_note": "pair search note",
    "core_phi": "core phi (container, beyond 4 diameters from the wall)",
    "mean_phi": "mean phi over the container",
    "angle_of_repose_deg": "angle of repose (degrees)",
}


def add_parser(subparsers) -> None:
    """Register ``analyze`` with its options on the ``sdbd`` sub-command parsers."""
    parser = subparsers.add_parser(
        "analyze",
        help="figures of a pile: bulk phi, filling height, contacts, orientation, overlaps",
        description="Analyse a pile file (.npz) or an original positions file (x y z R lines).",
    )
    add_input_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plots", metavar="DIR", help="write phi(z), contact and orientation PNGs")


def say_per_particle(args: argparse.Namespace, packing) -> None:
    """On stderr, once the command has done its work (an error stays the only line): how a
    positions file read without ``--per-particle`` was grouped into particles (its state file's
    count, or one sphere each)."""
    import sys

    if args.per_particle is None and not is_pile_file(args.file):
        print(f"sdbd {args.command}: {args.file}: {spheres_per_particle(args.file, packing.n_spheres)[1]}",
              file=sys.stderr)


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """FILE, --per-particle and --cell: how to read a packing (shared with ``export``)."""
    parser.add_argument("file", metavar="FILE", help="pile file (.npz) or positions file (.gz ok)")
    parser.add_argument(
        "--per-particle",
        type=int,
        metavar="K",
        help="spheres per particle in a positions file (13 for spiky n = 3; default: as the run's "
        "details/state<TAG> beside positions/positions<TAG> says, else 1)",
    )
    parser.add_argument(
        "--cell",
        type=float,
        nargs=2,
        metavar=("LX", "LY"),
        help="periods of a positions file's cell (default: the input file here, else 3000 3000)",
    )


def _text(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return " ".join(_text(v) for v in value)
    return str(value)


def _table(summary: dict, title: str) -> Table:
    table = Table(title=title, show_header=False)
    table.add_column("quantity", style="bold")
    table.add_column("value")
    for key, value in summary.items():
        if value != "" and not isinstance(value, dict):
            table.add_row(_LABELS.get(key, key), _text(value))
    return table


def _save(figure: Figure, path: Path) -> None:
    with atomic_write(path, "wb") as handle:
        figure.savefig(handle, format="png", dpi=120)


def write_plots(analysis: Analysis, directory: Path) -> list[Path]:
    """phi(z), the contact distribution and the orientation histogram as PNGs in ``directory``."""
    from matplotlib.figure import Figure  # here, not at the top: `sdbd deposit` builds this parser too

    paths = [directory / name for name in ("phi_profile.png", "contacts.png", "orientation.png")]
    edges, phi = analysis.profile
    figure = Figure(figsize=(6, 4), layout="constrained")
    axes = figure.add_subplot()
    axes.plot(phi, 0.5 * (edges[1:] + edges[:-1]))
    if np.isfinite(analysis.bulk.value):
        axes.axhspan(analysis.bulk.lower, analysis.bulk.upper, alpha=0.15, label="bulk slab")
        axes.axvline(analysis.bulk.value, ls="--", label=f"bulk phi {analysis.bulk.value:.4f}")
        axes.legend()
    axes.set(xlabel="packing fraction phi", ylabel="height z", title="phi(z)")
    _save(figure, paths[0])

    figure = Figure(figsize=(6, 4), layout="constrained")
    axes = figure.add_subplot()
    distribution = analysis.contacts.distribution
    axes.bar(np.arange(len(distribution)), distribution)
    axes.set(
        xlabel="contacts with other particles",
        ylabel="particles",
        title=f"contacts per particle, mean {analysis.contacts.mean_contacts:.3f}",
    )
    _save(figure, paths[1])

    figure = Figure(figsize=(6, 4), layout="constrained")
    axes = figure.add_subplot()
    orientation = analysis.orientation
    axes.stairs(orientation.histogram, orientation.bin_edges, fill=True)
    axes.set(
        xlabel="|cos theta| of the long axis with z",
        ylabel="particles",
        title=f"orientation, S2 = {orientation.s2:.3f}",
    )
    if orientation.reason:
        axes.text(0.5, 0.5, orientation.reason, ha="center", wrap=True, transform=axes.transAxes)
    _save(figure, paths[2])
    return paths


def read_species(path) -> SpeciesFigures | None:
    """The species figures of a pile file written with a mixture (or a size distribution); None
    for other files."""
    if head(path, "file") != b"PK\x03\x04":
        return None
    packing, metadata = load_pile(path)
    if "species" not in metadata:
        return None
    try:
        return species_figures(packing, metadata["particle_species"], metadata["species"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError("pile file", str(path), "species metadata written by sdbd deposit") from None


def _species_table(figures: SpeciesFigures) -> Table:
    table = Table(title="species")
    for column in ("species", "count", "number fraction", "volume fraction", "contacts", "mean height"):
        table.add_column(column)
    for s, name in enumerate(figures.names):
        table.add_row(
            name, str(figures.counts[s]), f"{figures.number_fractions[s]:.4f}",
            f"{figures.volume_fractions[s]:.4f}", _text(float(figures.mean_contacts[s])),
            _text(float(figures.mean_height[s])),
        )
    return table


def write_species_plots(figures: SpeciesFigures, directory: Path) -> list[Path]:
    """The segregation profile (number fraction of each species against height) as a PNG."""
    from matplotlib.figure import Figure

    path = directory / "segregation.png"
    figure = Figure(figsize=(6, 4), layout="constrained")
    axes = figure.add_subplot()
    middle = 0.5 * (figures.edges[1:] + figures.edges[:-1])
    for s, name in enumerate(figures.names):
        axes.plot(figures.composition[:, s], middle, marker="o", ms=3, label=f"{name} ({figures.number_fractions[s]:.2f})")
    axes.set(xlabel="number fraction in the slab", ylabel="height z", title="composition against height", xlim=(0, 1))
    axes.legend()
    _save(figure, path)
    return [path]


def read_metadata(path) -> dict:
    """The metadata of a pile file (a container, floor or source among them), {} for others."""
    if head(path, "file") != b"PK\x03\x04":
        return {}
    return load_pile(path)[1]


def surroundings_figures(packing, analysis: Analysis, metadata: dict) -> tuple[dict, object, object]:
    """The container's φ(r), core and mean φ, and a heap's h(r) and angle of repose, for a pile
    file written with ``--container`` or a point or disc ``--source``: (JSON figures, the
    `RadialProfile` or None, the `HeightProfile` or None)."""
    figures, radial, heap = {}, None, None
    diameter = analysis.bulk.particle_size
    if metadata.get("container"):
        container = Container.parse(metadata["container"])
        radial = radial_profile(packing, container.kind, container.half_widths(), analysis.bulk.lower,
                                analysis.bulk.upper, diameter)
        figures["radial_profile"] = {"distance_from_wall": radial.distance.tolist(), "phi": radial.phi.tolist(),
                                     "slab": [radial.lower, radial.upper]}
        figures["core_phi"] = radial.core_phi
        figures["mean_phi"] = radial.mean_phi
    source = Source.parse(metadata["source"]) if metadata.get("source") else None
    if source is not None and source.kind in ("point", "disc"):
        heap = height_profile(packing, (source.x, source.y), diameter)
        figures["height_profile"] = {"radius": heap.radius.tolist(), "height": heap.height.tolist()}
        figures["angle_of_repose_deg"] = heap.angle_of_repose_deg
    return {key: (None if isinstance(value, float) and not np.isfinite(value) else value) for key, value in figures.items()}, radial, heap


def write_surroundings_plots(radial, heap, directory: Path) -> list[Path]:
    """φ(r) from the wall and h(r) about the source as PNGs (those that apply)."""
    from matplotlib.figure import Figure

    written = []
    if radial is not None:
        figure = Figure(figsize=(6, 4), layout="constrained")
        axes = figure.add_subplot()
        axes.plot(radial.distance / radial.diameter, radial.phi)
        axes.axhline(radial.mean_phi, ls="--", label=f"mean phi {radial.mean_phi:.4f}")
        if np.isfinite(radial.core_phi):
            axes.axhline(radial.core_phi, ls=":", label=f"core phi {radial.core_phi:.4f}")
        axes.set(xlabel="distance from the wall / particle diameter", ylabel="packing fraction phi",
                 title=f"phi(r), slab z in [{radial.lower:.4g}, {radial.upper:.4g}]")
        axes.legend()
        written.append(directory / "radial_profile.png")
        _save(figure, written[-1])
    if heap is not None:
        figure = Figure(figsize=(6, 4), layout="constrained")
        axes = figure.add_subplot()
        axes.plot(heap.radius, heap.height, marker="o", ms=3)
        axes.set(xlabel="distance from the source", ylabel="highest sphere top",
                 title=f"h(r), angle of repose {heap.angle_of_repose_deg:.1f} deg", aspect="equal")
        written.append(directory / "height_profile.png")
        _save(figure, written[-1])
    return written


def run(args: argparse.Namespace) -> int:
    """Read the packing, analyse it, print the table (or JSON) and write the plots (their folder
    is tried first; a failed write names the path). Fixed spheres (walls, floor, boundary) are
    left out of every figure."""
    if args.plots:
        outputs.probe("plots", str(Path(args.plots) / "phi_profile.png"))
    packing = deposited(read_packing(args.file, args.per_particle, args.cell))
    analysis = analyse(packing)
    summary = analysis.summary()
    extra, radial, heap = surroundings_figures(packing, analysis, read_metadata(args.file))
    summary.update(extra)
    species = read_species(args.file)
    console = Console(stderr=args.json)
    if args.json:
        if species is not None:
            summary.update(species.summary())
        print(json.dumps(summary, allow_nan=False))
    else:
        console.print(_table(summary, str(args.file)))
        if species is not None:
            console.print(_species_table(species))
    if args.plots:
        try:
            written = write_plots(analysis, Path(args.plots))
            written += write_surroundings_plots(radial, heap, Path(args.plots))
            if species is not None:
                written += write_species_plots(species, Path(args.plots))
        except OSError as error:
            name = error.filename or args.plots
            raise ConfigError("plots", args.plots, f"a folder the plots can be written to ({outputs.failure(str(name), error)})") from None
        for path in written:
            console.print(f"wrote {path}")
    say_per_particle(args, packing)
    return 0
