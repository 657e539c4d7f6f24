"""What a deposition gives back: one settled particle (`Settled`), the particles of one
`Deposition.run` call (`SettledParticles`), the outcome of every particle as arrays
(`ParticleOutcomes`), and the exception of a descent stopped on request (`RunStopped`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .descent.state import STATUS_NAMES

if TYPE_CHECKING:  # pragma: no cover
    from .deposition import Deposition


@dataclass(frozen=True)
class Settled:
    """One settled particle: where it ended and how it got there."""

    index: int
    centres: np.ndarray  # (K, 3), x and y wrapped into the cell sphere by sphere
    radii: np.ndarray  # (K,)
    centre_of_mass: np.ndarray  # (3,), in the cell
    rotation: np.ndarray  # (3, 3) final orientation (columns: body axes in the world)
    events: int  # settle-loop iterations, all drops of this particle included
    status: int  # see sdbd.descent.state
    contacts: int
    redrops: int
    species: int = 0  # index into the configuration's species (0 without a mixture)

    @property
    def status_name(self) -> str:
        return STATUS_NAMES[self.status]


@dataclass(frozen=True)
class ParticleOutcomes:
    """How each settled particle ended, one entry per particle (read-only views of the run's own
    arrays). Particles this engine did not settle itself (restored from a checkpoint, or put
    with `Deposition.place_next`) have -1 everywhere.

    Attributes
    ----------
    events : (P,) int64, settle-loop iterations, all drops included.
    status : (P,) int8, the final status (`sdbd.descent.state.STATUS_NAMES`).
    contacts : (P,) int8, contacts at the end.
    redrops : (P,) int32, redrops after collapses.
    """

    events: np.ndarray
    status: np.ndarray
    contacts: np.ndarray
    redrops: np.ndarray


class SettledParticles(Sequence):
    """The particles one `Deposition.run` call settled, as `Settled` objects made when asked
    for: their spheres come from the pile, their outcomes from the run's arrays, and only their
    final poses are kept here (a run of millions of particles makes no millions of objects)."""

    def __init__(self, run: Deposition, start: int, centres_of_mass: np.ndarray, rotations: np.ndarray) -> None:
        self._run = run
        self._start = start
        self._outcomes = run.outcomes()  # views of the run's arrays, final for these particles
        self._centres_of_mass = centres_of_mass
        self._rotations = rotations

    def __len__(self) -> int:
        return len(self._rotations)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        k = int(i) + len(self) if int(i) < 0 else int(i)
        if not 0 <= k < len(self):
            raise IndexError(f"settled particle {i} of {len(self)}")
        run, index = self._run, self._start + k
        spheres, outcomes = run.spheres_of(index), self._outcomes
        return Settled(
            index=index,
            centres=run.pile.centres[spheres].copy(),
            radii=run.pile.radii[spheres].copy(),
            centre_of_mass=self._centres_of_mass[k].copy(),
            rotation=self._rotations[k].copy(),
            events=int(outcomes.events[index]),
            status=int(outcomes.status[index]),
            contacts=int(outcomes.contacts[index]),
            redrops=int(outcomes.redrops[index]),
            species=int(run.species[index]),
        )


class RunStopped(Exception):
    """`Deposition.request_stop` was called while a particle descended: it was not placed (the
    stream is as before it), so the run holds whole particles and can go on."""
