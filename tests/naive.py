"""Slow, obviously correct twins of the engine's geometric kernels, written from the model's
definitions rather than from the engine's formulas (rotations with scipy, roots by dense
sampling and bisection, motions and opening rates from velocities)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

EZ = np.array([0.0, 0.0, 1.0])


def minimum_image(delta, box):
    """Displacements ``(..., 3)`` (or ``(..., 2)``) with x and y replaced by the shortest of
    ``d - L``, ``d``, ``d + L`` (each ``|d| < 1.5 L``): the engine folds with ``rint`` instead
    (`sdbd.neighbours.fold`)."""
    out = np.array(delta, dtype=np.float64)
    for axis, period in enumerate(box):
        images = out[..., axis, None] + period * np.array([-1.0, 0.0, 1.0])
        out[..., axis] = np.take_along_axis(images, np.abs(images).argmin(axis=-1)[..., None], axis=-1)[..., 0]
    return out


def rotate(x, a, n, phi):
    """Rotate ``x`` by ``phi`` (a scalar or an array of angles) about the axis through ``a``
    along ``n`` (scipy's rotation vector)."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    rotvec = np.multiply.outer(phi, n)
    return np.asarray(a, float) + Rotation.from_rotvec(rotvec).apply(np.asarray(x, float) - a)


def roots(f, lo=-np.pi, hi=np.pi, samples=20001):
    """All sign changes of the vectorised ``f`` on [lo, hi], refined by bisection."""
    grid = np.linspace(lo, hi, samples)
    values = f(grid)
    found = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        found.append(brentq(lambda t: float(f(t)), grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15))
    return found


def distance_roots(x, a, n, q, reach):
    return roots(lambda t: np.linalg.norm(rotate(x, a, n, t) - q, axis=-1) - reach)


def height_roots(x, a, n, height):
    return roots(lambda t: rotate(x, a, n, t)[..., 2] - height)


def _motion(kind, fixed, c, i=None, j=None):
    """Angular velocity (axis point, omega) of a candidate motion, or None for the fall.

    One contact: the cm moves along the steepest descent on the sphere |c - p_i| = const, i.e.
    along the tangent projection of -e_z. Pair: rotation about the line p_i p_j, oriented so
    that the cm descends.
    """
    if kind == "fall":
        return None
    if kind == "single":
        r = c - fixed[i]
        rhat = r / np.linalg.norm(r)
        v = -EZ + rhat[2] * rhat  # tangent projection of -e_z
        omega = np.cross(r, v) / np.dot(r, r)
        return fixed[i], omega
    axis = fixed[j] - fixed[i]
    omega = axis / np.linalg.norm(axis)
    if np.cross(omega, c - fixed[i])[2] > 0:
        omega = -omega
    return fixed[i], omega


def _velocity(motion, x):
    if motion is None:
        return -EZ
    point, omega = motion
    return np.cross(omega, x - point)


def opening(motion, d, p):
    """Cosine between the velocity of cluster sphere centre ``d`` and the outward normal d - p."""
    v = _velocity(motion, d)
    speed = np.linalg.norm(v)
    if speed == 0:
        return 0.0
    return float(np.dot(v, d - p) / (speed * np.linalg.norm(d - p)))


def steepness(motion, c):
    v = _velocity(motion, c)
    return float(v[2] / np.linalg.norm(v))


def select_mode(fixed, moving, c, threshold=0.0):
    """The steepest motion that opens every other contact: ("fall",), ("single", i),
    ("pair", i, j) with i < j, or ("stable",)."""
    fixed = np.asarray(fixed, float)
    moving = np.asarray(moving, float)
    m = len(fixed)
    candidates = [("fall", None, None)]
    candidates += [("single", i, None) for i in range(m)]
    candidates += [("pair", i, j) for i in range(m) for j in range(i + 1, m)]
    best, best_gamma = ("stable",), np.inf
    for kind, i, j in candidates:
        motion = _motion(kind, fixed, c, i, j)
        others = [k for k in range(m) if k not in (i, j)]
        if all(opening(motion, moving[k], fixed[k]) > threshold for k in others):
            gamma = steepness(motion, c)
            if gamma < best_gamma - 1e-12:
                best = (kind,) + tuple(x for x in (i, j) if x is not None)
                best_gamma = gamma
    return best


def contacts_by_proximity(world, radii, centres, fixed_radii, box, eps_contact, tabu=(-1, -1)):
    """Contacts of a cluster by their definition: every cluster sphere k against every fixed
    sphere j in every periodic image (shifts -1, 0, 1 periods in x and y), touching when the gap
    ``|x_k - (s_j + shift)| - R_k - R_j`` is below ``eps_contact``; the ``tabu`` pair (k, j)
    left out. Returns ``(floor, found)``: the first cluster sphere with ``z - R < eps_contact``
    (or None), and the contacts as a list of ``(k, j, image of s_j)``."""
    floor = next((k for k in range(len(radii)) if world[k, 2] - radii[k] < eps_contact), None)
    found = []
    for k in range(len(radii)):
        for j in range(len(fixed_radii)):
            if (k, j) == tuple(tabu):
                continue
            for i in (-1, 0, 1):
                for m in (-1, 0, 1):
                    q = centres[j] + (i * box[0], m * box[1], 0.0)
                    if np.linalg.norm(world[k] - q) - radii[k] - fixed_radii[j] < eps_contact:
                        found.append((k, j, q))
    return floor, found
