"""Orientational order of the particles' long axes: the nematic order S2 along z and the
histogram of |cos θ|."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..neighbours import minimum_image_array
from ..packing import Packing
from ._common import particle_starts

AXIS_GAP = 0.01
"""Relative gap ``(g3 - g2) / g3`` of the two largest gyration eigenvalues below which a particle
has no distinct long axis (spiky and cube particles are isotropic) and is left out of S2."""
ORIENTATION_BINS = 10
"""Bins of the |cos theta| histogram on [0, 1]."""


@dataclass(frozen=True)
class Orientation:
    """Orientational order of the particles' long axes with respect to z.

    The long axis is the principal axis of the smallest moment of inertia (largest eigenvalue of
    the R^3-weighted gyration tensor of the sphere centres): for a rod, its length. Particles
    without a distinct one (single spheres; isotropic shapes such as spiky and cube, whose two
    largest gyration eigenvalues differ by less than `AXIS_GAP`) are left out.

    Attributes
    ----------
    s2 : ``<(3 cos^2 theta - 1) / 2>`` over the counted particles (1 = all vertical, -1/2 = all
        horizontal, 0 = isotropic); nan when none counts.
    axes : (P, 3) float, unit long axis per particle (nan where left out), ``z >= 0``.
    cos_theta : (P,) float, ``|cos theta|`` of the axis with z (nan where left out).
    histogram : (ORIENTATION_BINS,) int64, counts of ``|cos theta|``; ``bin_edges`` on [0, 1].
    reason : why s2 is nan ('' otherwise).
    """

    s2: float
    axes: np.ndarray
    cos_theta: np.ndarray
    histogram: np.ndarray
    bin_edges: np.ndarray
    reason: str


def orientation_order(packing: Packing) -> Orientation:
    """Principal axes of every particle and the nematic order S2 of their long axes along z.

    Sphere centres are unwrapped with the minimum image around the particle's first sphere.
    """
    p = packing.n_particles
    deposited = packing.particle >= 0
    pid = packing.particle[deposited]
    centres, w = packing.centres[deposited], packing.radii[deposited] ** 3
    first = particle_starts(packing)[:-1]
    rel = minimum_image_array(centres - packing.centres[first][pid], packing.box)
    weight = np.bincount(pid, weights=w, minlength=p)
    with np.errstate(invalid="ignore", divide="ignore"):
        cm = (
            np.column_stack(
                [np.bincount(pid, weights=w * rel[:, a], minlength=p) for a in range(3)]
            )
            / weight[:, None]
        )
        d = rel - cm[pid]
        gyration = np.empty((p, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                gyration[:, a, b] = gyration[:, b, a] = (
                    np.bincount(pid, weights=w * d[:, a] * d[:, b], minlength=p) / weight
                )
    axes = np.full((p, 3), np.nan)
    several = np.flatnonzero(np.bincount(pid, minlength=p) > 1)
    values, vectors = np.linalg.eigh(gyration[several])
    long_axis = vectors[:, :, 2] * np.where(vectors[:, 2, 2] < 0, -1.0, 1.0)[:, None]
    distinct = (values[:, 2] - values[:, 1]) > AXIS_GAP * values[:, 2]
    axes[several[distinct]] = long_axis[distinct]
    cos_theta = axes[:, 2]
    counted = cos_theta[np.isfinite(cos_theta)]
    edges = np.linspace(0.0, 1.0, ORIENTATION_BINS + 1)
    histogram = np.histogram(counted, bins=edges)[0]
    if len(counted) == 0:
        reason = "no particle has a distinct long axis (single spheres or isotropic shapes)"
        return Orientation(math.nan, axes, cos_theta, histogram, edges, reason)
    s2 = float(np.mean(1.5 * counted**2 - 0.5))
    return Orientation(s2, axes, cos_theta, histogram, edges, "")
