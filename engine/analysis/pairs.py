"""What the close sphere pairs of a pile say (`sdbd.neighbours.near_pairs`): the contacts between
particles (and with the floor), and the overlaps the original's state file counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import TOLERANCES
from ..neighbours import NearPairs, near_pairs
from ..packing import Packing
from ._common import positive


def _mean(values: np.ndarray) -> float:
    """Mean of per-particle values, nan for no particles."""
    return float(values.mean()) if len(values) else math.nan


def _bodies(packing: Packing) -> np.ndarray:
    """Rigid body of each sphere: its particle, or one body of its own per boundary sphere."""
    body = packing.particle.copy()
    boundary = np.flatnonzero(body < 0)
    body[boundary] = packing.n_particles + np.arange(len(boundary))
    return body


@dataclass(frozen=True)
class Contacts:
    """Contacts between different particles (a particle's own spheres do not count).

    Attributes
    ----------
    pairs : (K, 2) int64, sphere indices ``i < j`` of touching spheres of different bodies.
    gaps : (K,) float, their surface gaps (``< gap``; negative = overlap).
    per_particle : (P,) int64, sphere-sphere contacts of each particle with other bodies.
    distribution : (max + 1,) int64, number of particles with 0, 1, ... contacts.
    mean_contacts : contacts per particle, floor excluded (``2 K / P`` without boundary spheres).
    on_floor : (P,) bool, particles with a sphere whose bottom ``z - R`` is below ``gap``.
    floor_fraction : fraction of particles on the floor.
    neighbours : (P,) int64, distinct other bodies each particle touches.
    mean_neighbours : their mean.
    """

    pairs: np.ndarray
    gaps: np.ndarray
    per_particle: np.ndarray
    distribution: np.ndarray
    mean_contacts: float
    on_floor: np.ndarray
    floor_fraction: float
    neighbours: np.ndarray
    mean_neighbours: float
    reason: str = ""


def _ends_per_particle(a: np.ndarray, b: np.ndarray, p: int) -> np.ndarray:
    """(p,) number of pairs ``(a, b)`` that end at each deposited particle (bodies ``< p``)."""
    ends = np.concatenate([a, b])
    return np.bincount(ends[ends < p], minlength=p).astype(np.int64)


def contacts_from(packing: Packing, near: NearPairs, gap: float) -> Contacts:
    """`Contacts` from the sphere pairs ``near`` found with a margin >= ``gap``; a degenerate pile
    whose pairs are not listed gets its floor contacts only (``reason`` says why)."""
    p = packing.n_particles
    bottoms = packing.centres[:, 2] - packing.radii
    deposited = packing.particle >= 0
    on_floor = np.zeros(p, dtype=bool)
    on_floor[packing.particle[deposited & (bottoms < gap)]] = True
    if not near.listed:
        zeros = np.zeros(p, np.int64)
        return Contacts(
            pairs=np.empty((0, 2), np.int64), gaps=np.empty(0), per_particle=zeros,
            distribution=np.empty(0, np.int64), mean_contacts=math.nan, on_floor=on_floor,
            floor_fraction=_mean(on_floor), neighbours=zeros, mean_neighbours=math.nan,
            reason=near.note(),
        )
    i, j, g = near.i, near.j, near.gap
    keep = g < gap
    body = _bodies(packing)
    bi, bj = body[i[keep]], body[j[keep]]
    inter = bi != bj
    pairs = np.column_stack([i[keep][inter], j[keep][inter]])
    bi, bj = bi[inter], bj[inter]
    n_bodies = p + int((packing.particle < 0).sum())

    counts = _ends_per_particle(bi, bj, p)
    # distinct body pairs; sort + diff, as np.unique (hash based in numpy 2) is 10x slower here
    linked = np.sort(np.minimum(bi, bj) * n_bodies + np.maximum(bi, bj))
    linked = linked[np.concatenate([[True], linked[1:] != linked[:-1]])] if len(linked) else linked
    neighbours = _ends_per_particle(linked // n_bodies, linked % n_bodies, p)
    return Contacts(
        pairs=pairs,
        gaps=g[keep][inter],
        per_particle=counts,
        distribution=np.bincount(counts),
        mean_contacts=_mean(counts),
        on_floor=on_floor,
        floor_fraction=_mean(on_floor),
        neighbours=neighbours,
        mean_neighbours=_mean(neighbours),
    )


def contacts(packing: Packing, gap: float = TOLERANCES.eps_contact) -> Contacts:
    """Sphere-sphere contacts (surface gap ``< gap``, minimum image) between different particles,
    and floor contacts; found with a cell list."""
    gap = positive("gap", gap)
    return contacts_from(packing, near_pairs(packing, gap), gap)


@dataclass(frozen=True)
class OverlapAudit:
    """Overlaps of the finished pile, as the original's state file counts them.

    Attributes
    ----------
    pairs : (K, 2) int64, sphere pairs ``i < j`` with ``|si - sj| < Si + Sj - tolerance`` (minimum
        image; pairs within one particle included).
    depths : (K,) float, their overlaps ``Si + Sj - |si - sj|``.
    below_floor : (F,) int64, spheres with ``z - R < -tolerance``.
    count : K.
    worst : largest overlap of a pair or depth below the floor (0 when none).
    """

    pairs: np.ndarray
    depths: np.ndarray
    below_floor: np.ndarray
    count: int
    worst: float
    note: str = ""


def audit_from(packing: Packing, near: NearPairs, tolerance: float) -> OverlapAudit:
    """`OverlapAudit` from the sphere pairs ``near`` found with a margin >= -tolerance and the
    overlap margin -tolerance; unlisted pairs (a degenerate pile) are counted only."""
    bottoms = packing.centres[:, 2] - packing.radii
    below = np.flatnonzero(bottoms < -tolerance)
    deepest_floor = float(-bottoms[below].min(initial=0.0))
    if not near.listed:
        deepest_pair = -near.smallest if near.smallest < -tolerance else 0.0
        return OverlapAudit(np.empty((0, 2), np.int64), np.empty(0), below, near.overlapping,
                            max(deepest_pair, deepest_floor), near.note())
    same = (packing.particle[near.i] == packing.particle[near.j]) & (packing.particle[near.i] >= 0)
    bad = (near.gap < -tolerance) & ~same  # a cluster's own spheres may overlap (rods, meshes)
    depths = -near.gap[bad]
    worst = max(float(depths.max(initial=0.0)), deepest_floor)
    return OverlapAudit(np.column_stack([near.i[bad], near.j[bad]]), depths, below, int(bad.sum()), worst)


def overlap_audit(packing: Packing, tolerance: float = TOLERANCES.overlap) -> OverlapAudit:
    """Pairs of spheres overlapping by more than ``tolerance`` and spheres below the floor."""
    tolerance = positive("tolerance", tolerance)
    return audit_from(packing, near_pairs(packing, -tolerance), tolerance)
