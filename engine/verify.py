"""Agreement with the original program, particle by particle (spec §9.4, §12.16).

Each particle ``k`` is drawn as the original drew it, dropped onto the pile made of the first
``k`` particles of the original's own positions file, redropped as the original would, and its
final spheres compared with the file's particle ``k`` (minimum image in x and y). Rounding cannot
accumulate from one particle to the next, so every particle of a faithful engine must match.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .config import Cell, Config
from .deposition import Deposition
from .errors import ConfigError
from .neighbours import minimum_image_array
from .packing import Packing
from .shapes import Shape

#: Largest deviation (length units) at which a particle counts as landing where the original put it.
MATCH_TOLERANCE = 1e-6


@dataclass
class Verification:
    """Outcome of `verify`; ``deviations[k]`` is the largest coordinate difference of particle k."""

    particles: int
    matched: int
    tolerance: float
    max_deviation: float
    first_mismatch: int | None
    events_mean: float
    redrops: int
    mismatches: list[dict] = field(default_factory=list)

    def summary(self) -> str:
        verdict = "all match" if self.matched == self.particles else (
            f"first mismatch at particle {self.first_mismatch}"
        )
        return (
            f"{self.matched}/{self.particles} particles within {self.tolerance:g} of the original "
            f"(max deviation {self.max_deviation:.3g}; {self.events_mean:.2f} events per particle; "
            f"{self.redrops} redrops); {verdict}"
        )

    def to_dict(self) -> dict:
        return asdict(self)


def deviation(a: np.ndarray, b: np.ndarray, box: tuple[float, float]) -> float:
    """Largest coordinate difference between two sets of sphere centres, minimum image in x, y."""
    return float(np.abs(minimum_image_array(a - b, box)).max())


def verify(
    reference: Packing,
    shape: Shape,
    dphi: float,
    seed: int,
    *,
    cell: Cell,
    check: int | None = None,
    tolerance: float = MATCH_TOLERANCE,
    progress=None,
) -> Verification:
    """Drop each particle of ``reference`` (a positions file of the original, all its particles,
    grouped by the shape's sphere count) onto the original's own sediment and compare.

    ``check`` limits the comparison to the first particles; the stream is still drawn for all
    particles of the file, as the original drew it (redrops come after all draws).
    """
    per_particle = len(shape.radii)
    if reference.n_spheres == 0 or reference.n_spheres % per_particle:
        raise ConfigError(
            "POSITIONS",
            f"{reference.n_spheres} spheres",
            f"a whole number of particles of {per_particle} spheres ({shape.name})",
        )
    total = reference.n_spheres // per_particle
    if check is not None and not 1 <= check <= total:
        raise ConfigError("count", check, f"a number of particles in 1..{total}")
    limit = total if check is None else check
    run = Deposition(Config(shape=shape, count=total, dphi=dphi, seed=seed, cell=cell))
    deviations = np.empty(limit)
    events = 0
    redrops = 0
    mismatches = []
    for k in range(limit):
        theirs = reference.centres[k * per_particle : (k + 1) * per_particle]
        mine = run.simulate_next()
        deviations[k] = deviation(mine.centres, theirs.copy(), cell.box)
        events += mine.events
        redrops += mine.redrops
        if deviations[k] > tolerance:
            mismatches.append(
                {
                    "particle": k,
                    "deviation": float(deviations[k]),
                    "events": mine.events,
                    "status": mine.status_name,
                    "redrops": mine.redrops,
                }
            )
        run.place_next(theirs, reference.radii[k * per_particle : (k + 1) * per_particle])
        if progress is not None:
            progress(k + 1, limit)
    matched = int(np.count_nonzero(deviations <= tolerance))
    return Verification(
        particles=limit,
        matched=matched,
        tolerance=tolerance,
        max_deviation=float(deviations.max()),
        first_mismatch=mismatches[0]["particle"] if mismatches else None,
        events_mean=events / limit,
        redrops=redrops,
        mismatches=mismatches,
    )
