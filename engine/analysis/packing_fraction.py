"""Packing fraction of a pile: φ(z) in slabs from the floor, the bulk value of the slab between
the floor's and the surface's layers with its block-average error, the particle diameter that sets
that slab, and the weights that count overlapping clusters with their true volume.

Slab volumes are exact sphere-slab intersections, vectorised with numpy; the particles' extent is
a small numba kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..jit import njit
from ..neighbours import NearPairs, image_near, minimum_image, near_pairs
from ..packing import Packing
from ._common import particle_starts, positive

MAX_BINS = 100_000
"""Slabs of phi(z) and blocks of the bulk slab at most: thicker slabs beyond (a pile a million
radii tall, or a file of tiny spheres), so memory stays bounded whatever the heights."""
EXACT_EXTENT_SPHERES = 256
"""Particles of up to this many spheres get their exact diameter (all sphere pairs); larger ones
the diameter of the sphere about their centroid that holds them (an upper bound, O(K))."""
UNION_CELLS = 64
"""Voxels per particle length for the union volume of a particle whose spheres overlap."""


def _volume_below(t: np.ndarray | float, z: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Volume of each sphere below the plane ``z = t`` (spherical cap, exact)."""
    u = np.clip(t - (z - r), 0.0, 2.0 * r)
    return np.pi * u * u * (3.0 * r - u) / 3.0


def _slab_volumes(
    z: np.ndarray, r: np.ndarray, z0: float, dz: float, k: int, open_bottom: bool,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Sphere volume inside each of the ``k`` slabs ``[z0 + i dz, z0 + (i+1) dz]``.

    With ``open_bottom`` the first slab also takes any volume below ``z0`` (so that the slabs of a
    profile from the floor sum to the total volume even for spheres a rounding error below it).
    ``weights`` (per sphere) scale each sphere's volume (`sphere_volume_weights`).
    """
    if weights is None:
        weights = np.ones(len(r))
    volume = np.zeros(k)
    lo = np.clip(np.floor((z - r - z0) / dz), 0, k - 1).astype(np.int64)
    hi = np.clip(np.floor((z + r - z0) / dz), 0, k - 1).astype(np.int64)
    for offset in range(int((hi - lo).max(initial=-1)) + 1):
        slab = lo + offset
        inside = slab <= hi
        s, zs, rs = slab[inside], z[inside], r[inside]
        upper = _volume_below(z0 + (s + 1) * dz, zs, rs)
        lower = _volume_below(z0 + s * dz, zs, rs)
        if open_bottom:
            lower[s == 0] = 0.0
        volume += np.bincount(s, weights=(upper - lower) * weights[inside], minlength=k)
    return volume


def sphere_volume_weights(packing: Packing, near: NearPairs | None = None) -> np.ndarray:
    """(M,) per sphere: its particle's volume (the union of its spheres) over its spheres' summed
    volume; 1 where a particle's spheres do not overlap (the original's shapes, single spheres).

    Packing fractions weight each sphere's volume by this, so that overlapping clusters (rods,
    converted meshes) are not counted twice where their spheres overlap: each particle gets its
    true volume, spread over height as its spheres are. The union is sampled on a voxel grid
    (`sdbd.voxels`, UNION_CELLS per length, ~0.1 %); the ratio does not change with size, so
    particles of one shape (up to the jitter) share one sampling. ``near``: sphere pairs from
    `sdbd.neighbours.near_pairs` with a margin >= 0, if found already.
    """
    from ..voxels import union_properties

    weights = np.ones(packing.n_spheres)
    if packing.n_spheres < 2 or not np.any(np.diff(packing.particle) == 0):
        return weights
    near = near_pairs(packing, 0.0) if near is None else near
    i, j, g = near.i, near.j, near.gap  # empty when a degenerate pile has too many to list
    own = (packing.particle[i] == packing.particle[j]) & (packing.particle[i] >= 0) & (g < 0)
    starts = particle_starts(packing)
    lx, ly = packing.box
    ratios: dict[tuple, float] = {}
    for p in np.unique(packing.particle[i[own]]):
        spheres = slice(starts[p], starts[p + 1])
        centres, radii = packing.centres[spheres].copy(), packing.radii[spheres]
        centres[:, 0] = image_near(centres[:, 0], centres[0, 0], lx)
        centres[:, 1] = image_near(centres[:, 1], centres[0, 1], ly)
        scale = float(radii.max())
        distances = np.linalg.norm(centres[:, None] - centres[None], axis=-1)[np.triu_indices(len(radii), 1)]
        key = (len(radii), tuple(np.round(np.sort(radii) / scale, 3)), tuple(np.round(np.sort(distances) / scale, 3)))
        if key not in ratios:
            union = union_properties(centres, radii, UNION_CELLS).volume
            ratios[key] = union / float((4.0 / 3.0 * np.pi * radii**3).sum())
        weights[spheres] = ratios[key]
    return weights


@njit(cache=True)
def _max_extent_kernel(centres, radii, starts, lx, ly, exact_up_to):  # pragma: no cover - jitted
    """Largest ``|si - sj| + Ri + Rj`` (or ``2 Ri``) over the sphere pairs of each particle; for
    particles of more than ``exact_up_to`` spheres, twice the largest ``|si - s0| + Ri`` about
    their centroid ``s0`` (minimum image about the first sphere), an upper bound."""
    best = 0.0
    for p in range(len(starts) - 1):
        first, last = starts[p], starts[p + 1]
        if last - first > exact_up_to:
            sx = 0.0
            sy = 0.0
            sz = 0.0
            for a in range(first, last):
                sx += minimum_image(centres[a, 0] - centres[first, 0], lx)
                sy += minimum_image(centres[a, 1] - centres[first, 1], ly)
                sz += centres[a, 2] - centres[first, 2]
            k = last - first
            for a in range(first, last):
                dx = minimum_image(centres[a, 0] - centres[first, 0], lx) - sx / k
                dy = minimum_image(centres[a, 1] - centres[first, 1], ly) - sy / k
                dz = centres[a, 2] - centres[first, 2] - sz / k
                best = max(best, 2.0 * (np.sqrt(dx * dx + dy * dy + dz * dz) + radii[a]))
            continue
        for a in range(first, last):
            best = max(best, 2.0 * radii[a])
            for b in range(a + 1, last):
                dx = minimum_image(centres[b, 0] - centres[a, 0], lx)
                dy = minimum_image(centres[b, 1] - centres[a, 1], ly)
                dz = centres[b, 2] - centres[a, 2]
                best = max(best, np.sqrt(dx * dx + dy * dy + dz * dz) + radii[a] + radii[b])
    return best


def phi_profile(
    packing: Packing, dz: float | None = None, z_max: float | None = None,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Packing fraction of horizontal slabs of thickness ``dz`` from the floor up.

    Exact sphere-slab intersection volumes, so ``phi.sum() * Lx * Ly * dz`` is the total sphere
    volume whenever ``z_max`` reaches the top of the pile (the default).

    Parameters
    ----------
    dz : slab thickness; default a third of the largest radius (10 for R = 30).
    z_max : top of the profile; default the highest sphere top ``max(z + R)``.
    weights : per-sphere volume weights, default `sphere_volume_weights` (particle volumes).

    Returns
    -------
    z_edges : (K + 1,) float ndarray, ``0, dz, ..., K dz`` with ``K dz >= z_max``.
    phi : (K,) float ndarray, sphere volume in each slab over ``Lx Ly dz``.
    """
    z, r = packing.centres[:, 2], packing.radii
    if dz is None:
        dz = float(r.max()) / 3.0 if len(r) else 10.0
    dz = positive("dz", dz)
    top = float((z + r).max()) if len(r) else dz
    z_max = top if z_max is None else positive("z-max", z_max)
    if z_max / dz > MAX_BINS:
        dz = z_max / MAX_BINS
    k = max(1, math.ceil(z_max / dz))
    lx, ly = packing.box
    weights = sphere_volume_weights(packing) if weights is None else weights
    phi = _slab_volumes(z, r, 0.0, dz, k, open_bottom=True, weights=weights) / (lx * ly * dz)
    return np.arange(k + 1) * dz, phi


def particle_diameter(packing: Packing) -> float:
    """Diameter of the particles: the largest extent ``|si - sj| + Ri + Rj`` within a particle.

    ``2 R`` for single spheres, about 300 for spiky n = 3; the unit of the bulk slab's margins.
    Exact for particles of up to `EXACT_EXTENT_SPHERES` spheres, an upper bound beyond (O(K)).
    """
    if packing.n_particles == 0:
        return float("nan")
    lx, ly = packing.box
    return float(
        _max_extent_kernel(
            packing.centres, packing.radii, particle_starts(packing), lx, ly, EXACT_EXTENT_SPHERES
        )
    )


@dataclass(frozen=True)
class BulkPhi:
    """Bulk packing fraction of the slab ``[lower, upper]``, with its block-average error.

    ``error`` is the standard error of the packing fractions of ``blocks`` equal sub-slabs, each at
    least one particle size thick; it is nan when fewer than 4 fit. ``reason`` says why a value is
    nan ('' when both are numbers).
    """

    value: float
    error: float
    lower: float
    upper: float
    particle_size: float
    blocks: int
    reason: str


def bulk_phi(
    packing: Packing,
    particle_size: float | None = None,
    *,
    lower: float | None = None,
    upper: float | None = None,
    weights: np.ndarray | None = None,
) -> BulkPhi:
    """Sphere volume inside the slab ``[lower, upper]`` over the slab volume ``Lx Ly (upper - lower)``.

    Defaults as the reference: ``lower = 2 sizes``, ``upper = H - 3 sizes``, with H the filling
    height and the size `particle_diameter` unless ``particle_size`` is given; ``weights`` as in
    `phi_profile`.
    """
    if particle_size is None:
        size = particle_diameter(packing)
    else:
        size = positive("particle size", particle_size)
    height = packing.filling_height()
    lower = 2.0 * size if lower is None else float(lower)
    upper = height - 3.0 * size if upper is None else float(upper)
    if not upper > lower:
        reason = (
            f"pile too thin: slab [{lower:.6g}, {upper:.6g}] is empty "
            f"(H = {height:.6g}, particle size {size:.6g})"
        )
        return BulkPhi(math.nan, math.nan, lower, upper, size, 0, reason)
    thickness = upper - lower
    blocks = max(1, int(min(thickness / size, MAX_BINS)))
    lx, ly = packing.box
    z, r = packing.centres[:, 2], packing.radii
    weights = sphere_volume_weights(packing) if weights is None else weights
    volumes = _slab_volumes(z, r, lower, thickness / blocks, blocks, open_bottom=False, weights=weights)
    value = float(volumes.sum() / (lx * ly * thickness))
    if blocks < 4:
        return BulkPhi(
            value,
            math.nan,
            lower,
            upper,
            size,
            blocks,
            f"slab holds {blocks} particle sizes; the error estimate needs >= 4",
        )
    block_phi = volumes / (lx * ly * thickness / blocks)
    error = float(block_phi.std(ddof=1) / math.sqrt(blocks))
    return BulkPhi(value, error, lower, upper, size, blocks, "")
