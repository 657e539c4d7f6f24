"""The live figures of a pile and the words the panel shows them in; no viser, no threads.

`compute` turns the spheres shown into `Figures` (φ(z), bulk φ, filling height, contacts), each
stamped with the particle count it was computed at; `status_markdown` writes the status panel
and marks figures computed at fewer particles than are shown as stale; `plain` writes numbers in
plain notation (``19,780``, ``910.1``, ``0.587``; never ``1.978e+04``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from sdbd import analysis
from sdbd.packing import Packing

#: Figures computed at fewer particles than this fraction of the pile shown are marked stale.
STALE_FRACTION = 0.98


def plain(value: float | None, digits: int = 4) -> str:
    """``value`` with about ``digits`` significant digits in plain notation, thousands grouped
    (``–`` for None or not finite): 19780.3 → ``19,780``, 910.12 → ``910.1``, 0.58734 → ``0.5873``."""
    if value is None or not math.isfinite(float(value)):
        return "–"
    value = float(value)
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(0, digits - 1 - magnitude)
    text = f"{value:,.{decimals}f}"
    return "0" if float(text.replace(",", "")) == 0 else text


@dataclass
class Figures:
    """What the analyst computed, and at how many particles (``particles``) of the pile."""

    particles: int = 0
    spheres: int = 0
    filling_height: float | None = None
    bulk_phi: float | None = None
    bulk_error: float | None = None
    bulk_note: str = ""
    mean_contacts: float | None = None
    seconds: float = 0.0
    phi_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    phi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contacts_per_particle: np.ndarray | None = None

    @property
    def computed(self) -> bool:
        return self.spheres > 0


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def compute(packing: Packing) -> Figures:
    """The figures of ``packing`` (φ(z) in slabs of a third of the largest radius, at least 1/400
    of the filling height)."""
    t0 = time.monotonic()
    height = packing.filling_height()
    dz = max(float(packing.radii.max()) / 3.0, height / 400.0)
    z_edges, phi = analysis.phi_profile(packing, dz=dz)
    bulk = analysis.bulk_phi(packing)
    contacts = analysis.contacts(packing)
    return Figures(
        particles=packing.n_particles,
        spheres=packing.n_spheres,
        filling_height=height,
        bulk_phi=_finite(bulk.value),
        bulk_error=_finite(bulk.error),
        bulk_note=bulk.reason,
        mean_contacts=_finite(contacts.mean_contacts),
        seconds=time.monotonic() - t0,
        phi_z=0.5 * (z_edges[:-1] + z_edges[1:]),
        phi=np.asarray(phi, dtype=np.float64),
        contacts_per_particle=contacts.per_particle,
    )


def is_stale(figures: Figures, particles_shown: int) -> bool:
    """True when ``figures`` were computed on clearly fewer particles than are shown."""
    return figures.particles < STALE_FRACTION * particles_shown


@dataclass(frozen=True)
class RunLine:
    """What the status panel says about the run (from the worker's status)."""

    words: str  # "running", "paused after 123 particles", ...
    settled: int
    count: int
    rate: float | None = None  # particles per second (None: a pile read from a file)
    total_events: int | None = None
    first_step_seconds: float | None = None
    source: str | None = None  # name of a pile read from a file
    box: tuple[float, float] | None = None


def status_markdown(run: RunLine, figures: Figures, particles_shown: int, spheres_shown: int,
                    chunks: int) -> str:
    """The status panel: the run, then the figures with the particle count they belong to."""
    lines = [f"**Status:** {run.words}", ""]
    if run.source is not None:
        lx, ly = run.box
        lines.append(f"- particles: **{run.settled:,}** in a {lx:g} x {ly:g} cell, read from the file")
    else:
        lines.append(f"- particles settled: **{run.settled:,}** / {run.count:,}")
        if run.rate is not None:
            lines.append(f"- particles per second: **{run.rate:,.0f}**")
    if not figures.computed:
        stamp = "figures: not computed yet" if particles_shown else "figures: no pile yet"
        lines.append(f"- {stamp}")
    else:
        stamp = f"figures at **{figures.particles:,}** particles"
        if is_stale(figures, particles_shown):
            stamp = f"⏳ stale: {stamp} (of {particles_shown:,} shown), updating"
        lines.append(f"- {stamp}:")
        bulk = plain(figures.bulk_phi, 3)
        if figures.bulk_phi is not None and figures.bulk_error is not None:
            bulk += f" ± {plain(figures.bulk_error, 1)}"
        elif figures.bulk_phi is None and figures.bulk_note:
            bulk = "– (pile still too thin)"
        lines += [
            f"  - filling height H: **{plain(figures.filling_height)}**",
            f"  - bulk packing fraction: **{bulk}**",
            f"  - mean contacts per particle: {plain(figures.mean_contacts, 3)}",
        ]
    if run.total_events is not None:
        per = plain(run.total_events / run.settled, 3) if run.settled else "–"
        lines.append(f"- events: {run.total_events:,} ({per} per particle)")
    lines.append(f"- spheres shown: {spheres_shown:,} in {chunks} chunks")
    if run.first_step_seconds is not None:
        lines.append(f"- first particle after {run.first_step_seconds:.1f} s")
    return "\n".join(lines)
