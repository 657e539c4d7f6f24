"""Slow, obviously correct twins of the engine's geometric kernels, written from the model's
definitions (``/work/shared/spec/model.md``) rather than from the engine's formulas (rotations with
scipy, roots by dense sampling and bisection, motions and opening rates from velocities, every
fixed sphere tried in every periodic image): the mode selection, the contacts by proximity, the
fall, the collisions along an arc, and the event that ends a rotation on one and on two contacts
(every candidate of spec §4.1 and §4.2, the validity window of §2, the highest cm first)."""

from __future__ import annotations

from dataclasses import dataclass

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


# ---- periodic images, the fall, collisions along an arc (spec §1.3, §4.0, §4.1 R1-b) ------------

#: the floor, as the fixed sphere of a contact
GROUND = -2
#: samples of a rotation's angle range when looking for the crossings of a condition
SAMPLES = 20001


def images(box):
    """The nine periodic shifts of a cell of periods ``box``: -1, 0, 1 periods in x and in y."""
    return [np.array((box[0] * i, box[1] * j, 0.0)) for i in (-1, 0, 1) for j in (-1, 0, 1)]


def nearest_image(s, c, box):
    """The image of fixed centre ``s`` horizontally closest to ``c`` (spec §1.3)."""
    return min((np.asarray(s, float) + shift for shift in images(box)), key=lambda q: np.hypot(*(q - c)[:2]))


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def crossings(f, lo, hi, samples=SAMPLES):
    """Where the vectorised ``f`` changes sign on [lo, hi] (dense sampling, then bisection): a list
    of ``(angle, falling)``, ``falling`` when ``f`` goes from positive to negative."""
    grid = np.linspace(lo, hi, samples)
    values = f(grid)
    found = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        root = brentq(lambda t: float(f(np.array([t]))[0]), grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)
        found.append((root, bool(values[i] > 0)))
    return found


def fall(world, radii, centres, fixed_radii, box, eps_z, tabu=(-1, -1)):
    """The free fall (spec §4.0): every cluster sphere ``k`` against every fixed sphere ``j`` in
    every periodic image (F1, the ``tabu`` pair (k, j) left out) and against the floor (F2).
    Returns ``(drop, k, j, q)``, the shortest drop, its cluster sphere, the fixed sphere hit (or
    `GROUND`) and the image of its centre (None for the floor)."""
    world = np.asarray(world, float)
    floor = [world[k, 2] - radii[k] for k in range(len(radii))]
    k = int(np.argmin(floor))
    best = (floor[k], k, GROUND, None)
    for k in range(len(radii)):
        for j in range(len(fixed_radii)):
            if (k, j) == tuple(tabu):
                continue
            for shift in images(box):
                q = centres[j] + shift
                sigma = np.hypot(*(world[k, :2] - q[:2]))
                reach = radii[k] + fixed_radii[j]
                if sigma < reach:
                    drop = world[k, 2] - (q[2] + np.sqrt(reach**2 - sigma**2))
                    if drop > -eps_z and drop < best[0]:
                        best = (drop, k, j, q)
    return best


def collisions(world, radii, a, n, centres, fixed_radii, box, skip_fixed=(), skip_pair=None, lo=-np.pi, hi=np.pi):
    """Every angle in [lo, hi] at which cluster sphere ``k``, rotated about the axis through ``a``
    along ``n``, comes to the contact distance ``R_k + S_j`` of fixed sphere ``j`` in some
    periodic image ``q`` while entering it (their distance falls through it): ``(angle, k, j,
    q)`` for every cluster sphere and every fixed sphere but those of ``skip_fixed`` and the
    pair ``skip_pair`` = (k, j) (spec §4.1 R1-b, §4.2 R2-a; roots by sampling the rotation)."""
    world = np.asarray(world, float)
    n = unit(n)
    grid = np.linspace(lo, hi, SAMPLES)
    found = []
    for k in range(len(radii)):
        path = rotate(world[k], a, n, grid)
        foot = a + np.dot(world[k] - a, n) * n
        rho = np.linalg.norm(world[k] - foot)
        for j in range(len(fixed_radii)):
            if j in skip_fixed or (k, j) == skip_pair:
                continue
            reach = radii[k] + fixed_radii[j]
            for shift in images(box):
                q = centres[j] + shift
                h = np.dot(q - foot, n)
                if np.hypot(h, np.linalg.norm(q - foot - h * n) - rho) > reach + 1e-6:
                    continue  # farther than the contact distance from every point of the circle
                gap = np.linalg.norm(path - q, axis=1) - reach
                for i in np.flatnonzero((gap[:-1] > 0) & (gap[1:] <= 0)):
                    root = brentq(lambda t: float(np.linalg.norm(rotate(world[k], a, n, t) - q) - reach),
                                  grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)
                    found.append((root, k, j, q))
    return found


# ---- rolling on one and on two contacts: the event that ends the rotation (spec §2-§4) -----------


@dataclass
class Event:
    """The event that ends a rotation and the state it leaves (spec §4.3).

    ``kind`` is one of "dphi", "collision", "horizontal", "bottom", "ground", "disconnect";
    ``angle`` the rotation angle; ``sphere`` and ``fixed`` the contact it concerns (the cluster
    sphere and the fixed sphere hit, the contact released or reaching the horizontal, the cluster
    sphere reaching the floor with `GROUND`; None for "dphi" and "bottom"); ``image`` the fixed
    centre hit by a collision. After it: ``status`` ("moving", "on the floor", "locked",
    "hanging"), ``contacts`` the (cluster sphere, fixed sphere) pairs of the next motion (none
    for a fall) or of the stable state, and ``tabu`` (t_d, t_p, f), (-1, -1, 0) for none."""

    kind: str
    angle: float
    sphere: int | None
    fixed: int | None
    status: str
    contacts: list
    tabu: tuple = (-1, -1, 0)
    image: np.ndarray | None = None
    cz: float = -np.inf


class Rolling:
    """One rotation about the axis through ``a`` along the unit ``n`` of the cluster whose
    centre of mass starts at ``c``: the validity window of an angle (spec §2) and the candidates
    in their insertion order; the event is the one leaving the cm highest, the first on ties."""

    def __init__(self, c, a, n, eps_z):
        self.c, self.a, self.n, self.eps_z = np.asarray(c, float), np.asarray(a, float), unit(n), eps_z
        self.candidates = []

    def at(self, x, phi):
        return rotate(x, self.a, self.n, phi)

    def right_side(self, phi):
        h = np.cross(EZ, self.n)
        return np.dot(h, self.c - self.a) * np.dot(h, self.at(self.c, phi) - self.a) >= 0.0

    def no_rise(self, phi):
        return self.at(self.c, phi)[2] < self.c[2] + self.eps_z

    def valid(self, phi):
        return self.right_side(phi) and self.no_rise(phi)

    def offer(self, event):
        event.cz = float(self.at(self.c, event.angle)[2])
        self.candidates.append(event)

    def event(self):
        best = self.candidates[0]
        for candidate in self.candidates[1:]:
            if candidate.cz > best.cz:
                best = candidate
        return best

    def heights(self, x, level):
        """Crossings of the height ``level`` by point ``x`` along the rotation (over (-pi, pi])."""
        return crossings(lambda t: self.at(x, t)[..., 2] - level, -np.pi, np.pi)


def _after_mode(mode, entries):
    """The state a mode selection on the contact list ``entries`` leaves: (status, contacts)."""
    if mode[0] == "fall":
        return "moving", []
    if mode[0] == "single":
        return "moving", [entries[mode[1]]]
    if mode[0] == "pair":
        return "moving", [entries[mode[1]], entries[mode[2]]]
    return "locked", list(entries[:3])


def _ground(rotation, world, radii, contacts):
    """R1-e, R2-f: a cluster sphere reaching the floor, for both crossings, in the window."""
    for k in range(len(radii)):
        for phi, _ in rotation.heights(world[k], radii[k]):
            if rotation.valid(phi):
                rotation.offer(Event("ground", phi, k, GROUND, "on the floor", contacts + [(k, GROUND)]))


def roll_on_one(world, radii, c, centres, fixed_radii, box, contact, tabu, dphi, tolerances):
    """Rolling on one contact (spec §3.2, §4.1): the rotation about the horizontal axis through the
    fixed centre perpendicular to the vertical plane through it and the cm, and its event.

    ``contact`` is (cluster sphere d1, fixed sphere p1); ``tabu`` (t_d, t_p, f). Returns
    ``(a, n, event)``: the axis point (the fixed centre's image nearest the cm), its direction
    and the `Event`."""
    world, c = np.asarray(world, float), np.asarray(c, float)
    d1, p1 = contact
    p = nearest_image(centres[p1], c, box)
    n = unit(np.cross(EZ, c - p))
    rotation = Rolling(c, p, n, tolerances.eps_z)
    x1 = world[d1]
    if x1[2] < p[2] and rotation.right_side(dphi) and rotation.at(x1, dphi)[2] < p[2]:  # R1-a
        rotation.offer(Event("dphi", dphi, None, None, "moving", []))
    skip = (tabu[0], tabu[1]) if tabu[2] == 1 else None
    for phi, k, j, q in collisions(world, radii, p, n, centres, fixed_radii, box, (p1,), skip):  # R1-b
        if rotation.valid(phi):
            entries = [(d1, p1), (k, j)]
            mode = select_mode([p, q], [rotation.at(x1, phi), rotation.at(world[k], phi)], rotation.at(c, phi),
                               tolerances.eps_t)
            status, after = _after_mode(mode, entries)
            rotation.offer(Event("collision", phi, k, j, status, after, image=q))
    for phi, falling in rotation.heights(x1, p[2]):  # R1-c: d1 down through the level of p
        if falling and rotation.valid(phi):
            rotation.offer(Event("horizontal", phi, d1, p1, "moving", [], tabu=(d1, p1, 0)))
    towards = unit(c - p)  # R1-d: the cm right below p
    rotation.offer(Event("bottom", float(np.arccos(-towards[2])), None, None, "hanging", [(d1, p1)]))
    _ground(rotation, world, radii, [(d1, p1)])  # R1-e
    return p, n, rotation.event()


def g1(p_i, c, d_j, p_j):
    """Opening rate of contact (d_j, p_j) under the rotation on contact i (spec §3.5), for arrays
    of configurations along the last axis too."""
    n1 = np.cross(EZ, c - p_i)
    n1 = n1 / np.linalg.norm(n1, axis=-1, keepdims=True)
    lever, normal = d_j - p_i, d_j - p_j
    return np.sum(np.cross(n1, lever) * normal, axis=-1) / (
        np.linalg.norm(lever, axis=-1) * np.linalg.norm(normal, axis=-1))


def _disconnect(rotation, keep, lose, dphi, eps_t):
    """R2-b: the rotation on the pair turns into the rotation on ``keep`` alone once that one
    would open contact ``lose`` (g1 = 0, condition (25)); condition (31) decides whether the
    release is clean or delayed by one Δφ. ``keep`` and ``lose`` are (d, p, fixed centre, cluster
    centre)."""
    (dk, pk, qk, _), (dl, pl, ql, xl) = keep, lose
    c = rotation.c
    if not g1(qk, c, xl, ql) < 0.0:
        return
    def rate(t):
        return g1(qk, rotation.at(c, t), rotation.at(xl, t), ql)

    for phi, _ in crossings(rate, -np.pi, np.pi):
        if not rotation.right_side(phi):
            continue
        c_root, x_root = rotation.at(c, phi), rotation.at(xl, phi)
        half_turn = rotate(x_root, qk, np.cross(EZ, c_root - qk), np.pi)  # ψ = π of the single rotation
        if np.linalg.norm(half_turn - ql) > np.linalg.norm(x_root - ql):  # ψ = 0 a minimum: clean
            if rotation.no_rise(phi):
                rotation.offer(Event("disconnect", phi, dl, pl, "moving", [(dk, pk)], tabu=(dl, pl, 1)))
        else:  # (31): one Δφ more, then clearly opening
            later = phi + dphi
            if rotation.valid(later) and g1(qk, rotation.at(c, later), rotation.at(xl, later), ql) > eps_t:
                rotation.offer(Event("disconnect", later, dl, pl, "moving", [(dk, pk)]))


def roll_on_two(world, radii, c, centres, fixed_radii, box, contacts, dphi, tolerances):
    """Rolling on two contacts (spec §3.3, §4.2): the rotation about the line through the two fixed
    centres, oriented so that the cm descends, and its event.

    ``contacts`` is ((d1, p1), (d2, p2)). Returns ``(a, m, event)``: the axis point (the first
    fixed centre's image nearest the cm), its direction and the `Event`."""
    world, c = np.asarray(world, float), np.asarray(c, float)
    (d1, p1), (d2, p2) = contacts
    q1, q2 = nearest_image(centres[p1], c, box), nearest_image(centres[p2], c, box)
    m = unit(q2 - q1)
    if np.dot(EZ, np.cross(m, c - q1)) > 0.0:
        m = -m
    rotation = Rolling(c, q1, m, tolerances.eps_z)
    x1, x2 = world[d1], world[d2]
    entries = [(d1, p1), (d2, p2)]
    for phi, k, j, q in collisions(world, radii, q1, m, centres, fixed_radii, box, (p1, p2)):  # R2-a
        if rotation.valid(phi):
            moving = [rotation.at(x1, phi), rotation.at(x2, phi), rotation.at(world[k], phi)]
            mode = select_mode([q1, q2, q], moving, rotation.at(c, phi), tolerances.eps_t)
            status, after = _after_mode(mode, entries + [(k, j)])
            rotation.offer(Event("collision", phi, k, j, status, after, image=q))
    _disconnect(rotation, (d1, p1, q1, x1), (d2, p2, q2, x2), dphi, tolerances.eps_t)  # R2-b: lose 2,
    _disconnect(rotation, (d2, p2, q2, x2), (d1, p1, q1, x1), dphi, tolerances.eps_t)  # then lose 1
    mode = select_mode([q1, q2], [x1, x2], c, tolerances.eps_t)  # R2-c
    if mode[0] != "pair" and rotation.right_side(dphi):
        mode = select_mode([q1, q2], [rotation.at(x1, dphi), rotation.at(x2, dphi)], rotation.at(c, dphi),
                           tolerances.eps_t)
        if mode[0] != "pair":
            rotation.offer(Event("dphi", dphi, None, None, *_after_mode(mode, entries)))
    for (x_up, q_up, d_up, p_up), (x_other, q_other) in (((x1, q1, d1, p1), (x2, q2)), ((x2, q2, d2, p2), (x1, q1))):
        if x_up[2] > q_up[2]:  # R2-d: x_up reaches its level while the other is below its own
            for phi, _ in rotation.heights(x_up, q_up[2]):
                if rotation.right_side(phi) and rotation.at(x_other, phi)[2] < q_other[2] and rotation.no_rise(phi):
                    rotation.offer(Event("horizontal", phi, d_up, p_up, "moving", [], tabu=(d_up, p_up, 0)))
    foot = q1 + np.dot(c - q1, m) * m  # R2-e: the cm right below the axis
    lowest = unit(m * m[2] - EZ)
    start = unit(c - foot)
    bottom = np.arctan2(np.dot(m, np.cross(start, lowest)), np.dot(start, lowest))
    rotation.offer(Event("bottom", float(bottom), None, None, "hanging", list(entries)))
    _ground(rotation, world, radii, list(entries))  # R2-f
    return q1, m, rotation.event()
