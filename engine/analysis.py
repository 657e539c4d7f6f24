"""Analysis of a finished pile: packing fraction, contacts, orientation, surface, overlaps.

Everything works on a `Packing` (periodic in x and y with the minimum image, floor at z = 0) and
is vectorised with numpy; the two pair searches (sphere pairs by a cell list, the extent of each
particle) are small numba kernels. `summarize` gathers the figures the reference reports (see
``shared/reference/README.md``: bulk packing fraction, filling height, contacts, floor contacts) into
one JSON-serialisable dict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import TOLERANCES
from .errors import ConfigError
from .jit import njit
from .neighbours import NearPairs, fold, image_near, minimum_image, minimum_image_array, near_pairs
from .packing import Packing

AXIS_GAP = 0.01
"""Relative gap ``(g3 - g2) / g3`` of the two largest gyration eigenvalues below which a particle
has no distinct long axis (spiky and cube particles are isotropic) and is left out of S2."""
ORIENTATION_BINS = 10
"""Bins of the |cos theta| histogram on [0, 1]."""
MAX_BINS = 100_000
"""Slabs of phi(z) and blocks of the bulk slab at most: thicker slabs beyond (a pile a million
radii tall, or a file of tiny spheres), so memory stays bounded whatever the heights."""
MAX_COLUMNS = 1_000_000
"""Columns of the height map at most (8 MB); wider columns beyond (a huge cell)."""
EXACT_EXTENT_SPHERES = 256
"""Particles of up to this many spheres get their exact diameter (all sphere pairs); larger ones
the diameter of the sphere about their centroid that holds them (an upper bound, O(K))."""


# --------------------------------------------------------------------------- helpers


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise ConfigError(name, value, "a finite number > 0")
    return float(value)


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


UNION_CELLS = 64
"""Voxels per particle length for the union volume of a particle whose spheres overlap."""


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
    from .voxels import union_properties

    weights = np.ones(packing.n_spheres)
    if packing.n_spheres < 2 or not np.any(np.diff(packing.particle) == 0):
        return weights
    near = near_pairs(packing, 0.0) if near is None else near
    i, j, g = near.i, near.j, near.gap  # empty when a degenerate pile has too many to list
    own = (packing.particle[i] == packing.particle[j]) & (packing.particle[i] >= 0) & (g < 0)
    starts = _particle_starts(packing)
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


def _mean(values: np.ndarray) -> float:
    """Mean of per-particle values, nan for no particles."""
    return float(values.mean()) if len(values) else math.nan


def _bodies(packing: Packing) -> np.ndarray:
    """Rigid body of each sphere: its particle, or one body of its own per boundary sphere."""
    body = packing.particle.copy()
    boundary = np.flatnonzero(body < 0)
    body[boundary] = packing.n_particles + np.arange(len(boundary))
    return body


def _particle_starts(packing: Packing) -> np.ndarray:
    """(P + 1,) index of the first sphere of each deposited particle, and the end."""
    return np.searchsorted(packing.particle, np.arange(packing.n_particles + 1), side="left")


# --------------------------------------------------------------------------- kernels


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


# --------------------------------------------------------------------------- packing fraction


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
    dz = _positive("dz", dz)
    top = float((z + r).max()) if len(r) else dz
    z_max = top if z_max is None else _positive("z-max", z_max)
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
            packing.centres, packing.radii, _particle_starts(packing), lx, ly, EXACT_EXTENT_SPHERES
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
        size = _positive("particle size", particle_size)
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


# --------------------------------------------------------------------------- contacts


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


def _contacts_from(packing: Packing, near: NearPairs, gap: float) -> Contacts:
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
    gap = _positive("gap", gap)
    return _contacts_from(packing, near_pairs(packing, gap), gap)


# --------------------------------------------------------------------------- orientation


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
    first = _particle_starts(packing)[:-1]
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


# --------------------------------------------------------------------------- surface


@dataclass(frozen=True)
class HeightMap:
    """Top surface of the pile sampled at the centres of ``nx x ny`` columns.

    ``heights[i, j]`` is the highest sphere surface point above the column centre
    ``((i + 1/2) Lx / nx, (j + 1/2) Ly / ny)`` (0 = bare floor); ``roughness`` is its rms
    deviation from ``mean``.
    """

    heights: np.ndarray
    mean: float
    roughness: float


def height_map(packing: Packing, bins: int | tuple[int, int]) -> HeightMap:
    """Height of the top surface above a grid of column centres, its mean and rms roughness."""
    nx, ny = (bins, bins) if np.ndim(bins) == 0 else bins
    for name, value in (("bins x", nx), ("bins y", ny)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ConfigError(name, value, "a whole number >= 1")
    lx, ly = packing.box
    hx, hy = lx / nx, ly / ny
    heights = np.zeros(nx * ny)
    if packing.n_spheres:
        x, y, z = packing.centres.T
        r = packing.radii
        ix, iy = np.floor(x / hx).astype(np.int64), np.floor(y / hy).astype(np.int64)
        reach_x = math.ceil(r.max() / hx) + 1
        reach_y = math.ceil(r.max() / hy) + 1
        for di in range(-min(reach_x, nx), min(reach_x, nx) + 1):
            cx = ix + di
            dx = x - (cx + 0.5) * hx
            dx = fold(dx, lx)
            near_x = dx * dx < r * r
            for dj in range(-min(reach_y, ny), min(reach_y, ny) + 1):
                cy = iy + dj
                dy = y - (cy + 0.5) * hy
                dy = fold(dy, ly)
                rho2 = dx * dx + dy * dy
                hit = near_x & (rho2 < r * r)
                column = (cx[hit] % nx) * ny + cy[hit] % ny
                np.maximum.at(heights, column, z[hit] + np.sqrt(r[hit] ** 2 - rho2[hit]))
    heights = heights.reshape(nx, ny)
    return HeightMap(heights, float(heights.mean()), float(heights.std()))


# --------------------------------------------------------------------------- overlaps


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


def _audit_from(packing: Packing, near: NearPairs, tolerance: float) -> OverlapAudit:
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
    tolerance = _positive("tolerance", tolerance)
    return _audit_from(packing, near_pairs(packing, -tolerance), tolerance)


# --------------------------------------------------------------------------- summary


def _json_value(value):
    """``value`` with every nan (also inside lists) replaced by None."""
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return None if isinstance(value, float) and math.isnan(value) else value


@dataclass(frozen=True)
class Analysis:
    """All analyses of one packing, computed once (the sphere pairs are searched once)."""

    packing: Packing
    bulk: BulkPhi
    profile: tuple[np.ndarray, np.ndarray]
    contacts: Contacts
    orientation: Orientation
    surface: HeightMap
    overlaps: OverlapAudit
    weights: np.ndarray | None = None  # per-sphere volume weights (`sphere_volume_weights`)

    def summary(self) -> dict:
        """The figures as a JSON-serialisable dict; nan values become None (``null``)."""
        packing = self.packing
        lx, ly = packing.box
        height = packing.filling_height()
        weights = np.ones(packing.n_spheres) if self.weights is None else self.weights
        volume = float((4.0 / 3.0 * np.pi * packing.radii**3 * weights).sum())
        figures = {
            "particles": packing.n_particles,
            "spheres": packing.n_spheres,
            "box": [lx, ly],
            "filling_height": height,
            "phi_total": volume / (lx * ly * height) if height > 0 else math.nan,
            "particle_size": self.bulk.particle_size,
            "bulk_phi": self.bulk.value,
            "bulk_phi_error": self.bulk.error,
            "bulk_slab": [self.bulk.lower, self.bulk.upper],
            "bulk_blocks": self.bulk.blocks,
            "bulk_phi_note": self.bulk.reason,
            "mean_contacts": self.contacts.mean_contacts,
            "contact_distribution": self.contacts.distribution.tolist(),
            "floor_fraction": self.contacts.floor_fraction,
            "mean_neighbours": self.contacts.mean_neighbours,
            "orientation_s2": self.orientation.s2,
            "orientation_note": self.orientation.reason,
            "surface_mean": self.surface.mean,
            "surface_roughness": self.surface.roughness,
            "overlaps": self.overlaps.count,
            "below_floor": len(self.overlaps.below_floor),
            "worst_overlap": self.overlaps.worst,
            "pair_search_note": self.overlaps.note,
        }
        return {key: _json_value(value) for key, value in figures.items()}


def analyse(packing: Packing, particle_size: float | None = None) -> Analysis:
    """Run every analysis with the project's tolerances (contact gap, overlap tolerance).

    The height map samples columns about one sphere radius wide (at most `MAX_COLUMNS` of them).
    """
    gap, tolerance = TOLERANCES.eps_contact, TOLERANCES.overlap
    near = near_pairs(packing, max(gap, -tolerance), -tolerance)
    weights = sphere_volume_weights(packing, near)
    r_max = float(packing.radii.max()) if packing.n_spheres else 1.0
    nx, ny = (max(1.0, min(side / r_max, MAX_COLUMNS)) for side in packing.box)
    shrink = max(1.0, math.sqrt(nx * ny / MAX_COLUMNS))
    bins = (max(1, round(nx / shrink)), max(1, round(ny / shrink)))
    return Analysis(
        packing=packing,
        bulk=bulk_phi(packing, particle_size, weights=weights),
        profile=phi_profile(packing, weights=weights),
        contacts=_contacts_from(packing, near, gap),
        orientation=orientation_order(packing),
        surface=height_map(packing, bins),
        overlaps=_audit_from(packing, near, tolerance),
        weights=weights,
    )


def summarize(packing: Packing, per_particle_size: float | None = None) -> dict:
    """The pile's figures (see `Analysis.summary`); ``per_particle_size`` overrides the particle
    size that sets the bulk slab (default: the particle diameter)."""
    return analyse(packing, per_particle_size).summary()
