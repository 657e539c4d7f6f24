"""Geometry kernels shared by every event (spec §2): vectors, rotations, circles, the sinusoid solver.

Every event of the model reduces to a point moving on a circle about an axis, reaching either a
distance from a fixed point (E-dist) or a height (E-height); both are one equation
``alpha cos(phi) + beta sin(phi) = gamma`` solved with ``atan2``/``arccos`` (no division by an axis
component, guarded normalisations).

Vectors are tuples ``(x, y, z)`` of float64: numba keeps them in registers, so the event kernels
allocate nothing. Read a row of an array as a vector with `row`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .jit import helper, njit

#: Below this length a vector is treated as zero when normalising.
TINY = 1e-300

ZERO = (0.0, 0.0, 0.0)

#: `solve_sinusoid`'s ``strict``: a tangent solution is no root (STRICT) or a double root (TANGENT_ROOTS).
#: numpy booleans, not the literals True/False, for which numba would compile the solver once each.
STRICT, TANGENT_ROOTS = np.bool_(True), np.bool_(False)


@helper
def row(array, k):
    """Row ``k`` of an (M, 3) array as a vector."""
    return (array[k, 0], array[k, 1], array[k, 2])


@helper
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@helper
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@helper
def scale(s, a):
    """``s * a`` for a scalar ``s``."""
    return (s * a[0], s * a[1], s * a[2])


@helper
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@helper
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@helper
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@helper
def unit(a):
    """``a/|a|``, or the zero vector when ``|a|`` vanishes (callers test for that)."""
    length = norm(a)
    if length < TINY:
        return ZERO
    return (a[0] / length, a[1] / length, a[2] / length)


@helper
def horizontal_axis(c, p):
    """Unit axis ``e_z x (c - p)`` of the one-contact rotation (spec §3.2); zero if c is above p."""
    return unit((-(c[1] - p[1]), c[0] - p[0], 0.0))


@helper
def wrap_angle(phi):
    """Map an angle into (-pi, pi]."""
    while phi > math.pi:
        phi -= 2.0 * math.pi
    while phi <= -math.pi:
        phi += 2.0 * math.pi
    return phi


@njit(cache=True)
def turn_pose(direction, angle, point, rotation, centre):
    """Rotate a pose in place by ``angle`` about the axis through ``point`` with unit ``direction``
    (Rodrigues): ``rotation <- Rot rotation`` (3, 3), ``centre <- point + Rot (centre - point)`` (3,).

    Written out (no BLAS, which numba would take from scipy); the settle loop and
    `sdbd.trace.Trace.pose` share it, so a replayed pose is the engine's to the last bit.
    """
    cp = math.cos(angle)
    sp = math.sin(angle)
    t = 1.0 - cp
    x, y, z = direction[0], direction[1], direction[2]
    m00, m01, m02 = t * x * x + cp, t * x * y - sp * z, t * x * z + sp * y
    m10, m11, m12 = t * x * y + sp * z, t * y * y + cp, t * y * z - sp * x
    m20, m21, m22 = t * x * z - sp * y, t * y * z + sp * x, t * z * z + cp
    for j in range(3):
        r0, r1, r2 = rotation[0, j], rotation[1, j], rotation[2, j]
        rotation[0, j] = m00 * r0 + m01 * r1 + m02 * r2
        rotation[1, j] = m10 * r0 + m11 * r1 + m12 * r2
        rotation[2, j] = m20 * r0 + m21 * r1 + m22 * r2
    d0, d1, d2 = centre[0] - point[0], centre[1] - point[1], centre[2] - point[2]
    centre[0] = point[0] + m00 * d0 + m01 * d1 + m02 * d2
    centre[1] = point[1] + m10 * d0 + m11 * d1 + m12 * d2
    centre[2] = point[2] + m20 * d0 + m21 * d1 + m22 * d2


def rotation_matrix(n, phi) -> np.ndarray:
    """(3, 3) matrix of the right-handed rotation by ``phi`` about the unit direction ``n``."""
    matrix = np.eye(3)
    turn_pose((float(n[0]), float(n[1]), float(n[2])), float(phi), ZERO, matrix, np.zeros(3))
    return matrix


@helper
def rotate_point(x, a, n, phi):
    """Rotate point ``x`` by ``phi`` about the axis through ``a`` with unit direction ``n``."""
    r = sub(x, a)
    cp = math.cos(phi)
    sp = math.sin(phi)
    along = (1.0 - cp) * dot(n, r)
    across = cross(n, r)
    return (
        a[0] + along * n[0] + cp * r[0] + sp * across[0],
        a[1] + along * n[1] + cp * r[1] + sp * across[1],
        a[2] + along * n[2] + cp * r[2] + sp * across[2],
    )


class Circle(NamedTuple):
    """The circle of a point about an axis: ``x(phi) = foot + rho (cos(phi) u + sin(phi) w)``."""

    foot: tuple
    rho: float
    u: tuple
    w: tuple


@helper
def circle_frame(x, a, n):
    """`Circle` of point ``x`` about the axis ``(a, n)``; for a point on the axis ``rho`` is 0 and
    ``u = w = 0``."""
    along = dot(sub(x, a), n)
    foot = (a[0] + along * n[0], a[1] + along * n[1], a[2] + along * n[2])
    radial = sub(x, foot)
    rho = norm(radial)
    if rho < TINY:
        return Circle(foot, 0.0, ZERO, ZERO)
    u = (radial[0] / rho, radial[1] / rho, radial[2] / rho)
    return Circle(foot, rho, u, cross(n, u))


@helper
def point_on_circle(circle, phi):
    cp = math.cos(phi)
    sp = math.sin(phi)
    foot, rho, u, w = circle
    return (
        foot[0] + rho * (cp * u[0] + sp * w[0]),
        foot[1] + rho * (cp * u[1] + sp * w[1]),
        foot[2] + rho * (cp * u[2] + sp * w[2]),
    )


@helper
def solve_sinusoid(alpha, beta, gamma, strict, min_amplitude):
    """Roots of ``alpha cos(phi) + beta sin(phi) = gamma`` in (-pi, pi].

    Returns ``(count, phi1, phi2)``. With ``strict`` a tangent solution (``|gamma| = A``) is no
    root; an amplitude ``A < min_amplitude`` (the function is constant) has no root.
    """
    amplitude = math.hypot(alpha, beta)
    if amplitude < min_amplitude or amplitude < TINY:
        return 0, 0.0, 0.0
    ratio = gamma / amplitude
    if strict:
        if not (-1.0 < ratio < 1.0):
            return 0, 0.0, 0.0
    elif not (-1.0 <= ratio <= 1.0):
        return 0, 0.0, 0.0
    base = math.atan2(beta, alpha)
    half = math.acos(ratio)
    return 2, wrap_angle(base - half), wrap_angle(base + half)


@helper
def distance_roots(circle, q, reach, eps):
    """(E-dist): angles at which the circle point is at distance ``reach`` from ``q``.

    No root for a point on the axis, a fixed centre on the axis (constant distance, ``A < eps``) or
    a tangent graze.
    """
    foot, rho, u, w = circle
    if rho < TINY:
        return 0, 0.0, 0.0
    d = sub(q, foot)
    alpha = dot(u, d)
    beta = dot(w, d)
    gamma = (dot(d, d) + rho * rho - reach * reach) / (2.0 * rho)
    return solve_sinusoid(alpha, beta, gamma, STRICT, eps)


@helper
def height_roots(circle, height):
    """(E-height): angles at which the circle point reaches ``height``."""
    foot, rho, u, w = circle
    return solve_sinusoid(rho * u[2], rho * w[2], height - foot[2], TANGENT_ROOTS, 0.0)


@helper
def _arc_range(foot, a, b, ce, se, end, margin):
    """Range of ``foot + a cos t + b sin t`` over t in [0, end], inflated by ``margin``."""
    v1 = a * ce + b * se
    low = min(a, v1)
    high = max(a, v1)
    if math.hypot(a, b) > 0.0:
        t_max = math.atan2(b, a)
        for t in (t_max, t_max + math.pi, t_max - math.pi, t_max + 2.0 * math.pi):
            if 0.0 <= t <= end:
                value = a * math.cos(t) + b * math.sin(t)
                low = min(low, value)
                high = max(high, value)
    return foot + low - margin, foot + high + margin


@helper
def arc_box(circle, end, margin):
    """Bounding box ``(lo, hi)`` of the arc ``t`` in [0, end] of the `Circle`, inflated by
    ``margin``: exact per coordinate (end points and the extremes that fall inside the arc)."""
    foot, rho, u, w = circle
    ce = math.cos(end)
    se = math.sin(end)
    x0, x1 = _arc_range(foot[0], rho * u[0], rho * w[0], ce, se, end, margin)
    y0, y1 = _arc_range(foot[1], rho * u[1], rho * w[1], ce, se, end, margin)
    z0, z1 = _arc_range(foot[2], rho * u[2], rho * w[2], ce, se, end, margin)
    return (x0, y0, z0), (x1, y1, z1)


@helper
def signed_angle(v, target, n):
    """Signed angle about ``n`` that turns ``v`` onto ``target`` (both perpendicular to ``n``)."""
    return math.atan2(dot(n, cross(v, target)), dot(v, target))
