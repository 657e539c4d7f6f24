"""What rotations on one and on two contacts share: the axis frame, the validity window of an
angle (spec §2), the earliest collision with a fixed sphere, the floor, and the best candidate so
far.

A rotation is fixed by a point ``a`` on the axis and a unit direction ``n``. Along it the centre of
mass descends from angle 0 to the bottom of its circle. Candidates are compared by the height of
the centre of mass they lead to (higher = earlier); a later candidate replaces the best one only
when strictly higher, so ties go to the first inserted, as in the reference.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..geometry import (
    ZERO, Circle, arc_box, circle_frame, cross, distance_roots, dot, height_roots, point_on_circle, row, sub,
)
from ..jit import helper
from ..neighbours import box_cells, wrapped_cell
from .reads import note_column
from .state import NONE

#: Angle added to the arc searched for collisions beyond the earliest candidate known so far, so
#: that a collision tying with it (which wins, being inserted first) is still found.
ARC_SLACK = 1e-9
#: `Candidate.delayed` of a release at its root, and of one delayed by a step (condition (31)).
#: numpy booleans, not the literals False/True, for which numba would compile the offers once each.
AT_ROOT, DELAYED = np.bool_(False), np.bool_(True)


class Frame(NamedTuple):
    """One rotation about the axis through ``a`` along the unit ``n``: the circle of the centre of
    mass (`Circle` ``cm``), the normal ``h = e_z x n`` of the vertical plane through the axis, the
    cm's side of that plane at the start (``side0 = h . (c - a)``) and its start height ``cz``."""

    a: tuple
    n: tuple
    cm: Circle
    h: tuple
    side0: float
    cz: float


class Candidate(NamedTuple):
    """An event that may end the rotation: at ``angle``, with the cm at height ``cz``; of
    ``kind`` (an event code) for cluster sphere ``sphere`` and fixed sphere ``fixed`` (NONE for
    none). What else it carries depends on its kind (the other fields hold ZERO, NONE, AT_ROOT):

    * a collision: ``image``, the image of the fixed centre hit;
    * a contact released while rolling on two (``TWO_DISCONNECT``,
      `sdbd.descent.two_contacts.offer_release`): ``sphere`` and ``fixed`` are the released
      contact, ``released`` its slot (FIRST, SECOND), ``delayed`` whether the release waits one Δφ
      step (condition (31)) rather than happening at the root (which makes the grazing contact
      tabu);
    * a contact sphere reaching the level of its fixed centre (``TWO_HORIZONTAL``): ``sphere`` and
      ``fixed`` are that contact;
    * the Δφ step while rolling on two (``TWO_DPHI``, `sdbd.descent.two_contacts.offer_step`):
      ``next_mode`` and ``next_first``, the motion the mode selection chose for after the step,
      and its contact.
    """

    cz: float
    angle: float
    kind: int
    sphere: int
    fixed: int
    image: tuple
    released: int
    delayed: bool
    next_mode: int
    next_first: int


class Contact(NamedTuple):
    """Contact ``slot`` (FIRST, SECOND) of a rotation: cluster sphere ``sphere`` touching fixed
    sphere ``fixed``."""

    slot: int
    sphere: int
    fixed: int


class ClusterSpheres(NamedTuple):
    """The moving cluster's spheres: ``centres`` (K, 3) in the world, ``radii`` (K,)."""

    centres: np.ndarray
    radii: np.ndarray


class Excluded(NamedTuple):
    """Contacts a collision search must not find: the fixed spheres the rotation turns on
    (``pivot_1``, ``pivot_2``: its contacts, NONE for none), and the tabu contact, cluster sphere
    ``tabu_sphere`` touching fixed sphere ``tabu_fixed`` (NONE, NONE for none), which the last
    event released."""

    pivot_1: int
    pivot_2: int
    tabu_sphere: int
    tabu_fixed: int


@helper
def no_candidate():
    return Candidate(-math.inf, 0.0, NONE, NONE, NONE, ZERO, NONE, AT_ROOT, NONE, NONE)


@helper
def rotation_frame(c, a, n):
    """`Frame` of the rotation about (a, n) for the centre of mass ``c``."""
    h = (-n[1], n[0], 0.0)  # e_z x n: normal of the vertical plane through the axis
    return Frame(a, n, circle_frame(c, a, n), h, dot(h, sub(c, a)), c[2])


@helper
def cm_at(frame, phi):
    """Centre of mass after rotating by ``phi``."""
    return point_on_circle(frame.cm, phi)


@helper
def cm_height_at(frame, phi):
    foot, rho, u, w = frame.cm
    return foot[2] + rho * (math.cos(phi) * u[2] + math.sin(phi) * w[2])


@helper
def right_side(frame, phi):
    """The cm stays on its side of the vertical plane through the axis (has not swung past the
    bottom)."""
    return frame.side0 * dot(frame.h, sub(cm_at(frame, phi), frame.a)) >= 0.0


@helper
def no_rise(frame, phi, eps_z):
    return cm_height_at(frame, phi) < frame.cz + eps_z


@helper
def point_at(x, frame, phi):
    """Point ``x`` of the cluster after rotating by ``phi``."""
    return point_on_circle(circle_frame(x, frame.a, frame.n), phi)


@helper
def offer_event(best, frame, phi, kind, sphere, fixed):
    """``best``, or the event ``kind`` of cluster sphere ``sphere`` and fixed sphere ``fixed`` at
    angle ``phi`` if its cm is strictly higher: an event that carries nothing more."""
    cz = cm_height_at(frame, phi)
    if cz > best.cz:
        return Candidate(cz, phi, kind, sphere, fixed, ZERO, NONE, AT_ROOT, NONE, NONE)
    return best


@helper
def search_end(end, best):
    """Largest angle worth searching for collisions: the bottom, or just past the best."""
    if best.cz > -math.inf:
        return min(end, best.angle + ARC_SLACK)
    return end


@helper
def take_later(best, later):
    """Merge candidates inserted after the collisions (but computed before them, to bound the
    collision search): they replace the best only when strictly higher."""
    if later.cz > best.cz:
        return later
    return best


@helper
def earliest_collision(cluster, frame, end, excluded, pile, rules, best, kind):
    """The earlier of ``best`` and the first collision of a cluster sphere with a fixed sphere
    during the rotation by angles in [0, end] (spec §4.1 R1-b, §4.2 R2-a).

    Candidates are the fixed spheres whose centre lies in the box of each sphere's swept arc
    inflated by the sphere's radius and the search margin (cells first, then the box); each pair is
    solved exactly (E-dist) and a root is accepted when the cm stays on its side, does not rise,
    and the sphere is entering the fixed one (moving into it). Along the rotation the cm only
    descends, so earlier angles win: once a candidate is known, later spheres sweep only up to it.
    The walk over the cells is written out here for speed (see `sdbd.neighbours`).

    Parameters
    ----------
    cluster : ClusterSpheres
        The moving cluster's spheres at the start of the rotation: ``centres`` (K, 3) float64,
        ``radii`` (K,) float64.
    frame : Frame
        The rotation.
    end : float
        Largest angle searched.
    excluded : Excluded
        The contacts not to collide with: the fixed spheres the rotation turns on and the tabu
        contact.
    pile : PileArrays
        The fixed spheres and their grid.
    rules : Rules
        Its ``eps`` (tolerance of the distance roots) and ``eps_z`` (allowed rise of the cm).
    best : Candidate
        The best candidate so far (`no_candidate()` for none).
    kind : int
        Event code of a collision.

    Returns
    -------
    Candidate
        ``best``, or the collision (with the ``image`` of the fixed centre hit).
    """
    world, radii = cluster
    pivot_1, pivot_2, tabu_sphere, tabu_fixed = excluded
    eps = rules.eps
    eps_z = rules.eps_z
    a = frame.a
    n = frame.n
    grid = pile.grid
    centres = pile.centres
    next_in_cell = pile.next_in_cell
    head = pile.head
    for k in range(len(radii)):
        circle = circle_frame(row(world, k), a, n)
        lo, hi = arc_box(circle, search_end(end, best), radii[k] + grid.rmax)
        ix0, ix1, iy0, iy1, iz0, iz1 = box_cells(lo, hi, grid, head.shape[2])
        for ix in range(ix0, ix1 + 1):
            wx, shift_x = wrapped_cell(ix, grid.cells_x, grid.period_x)
            for iy in range(iy0, iy1 + 1):
                wy, shift_y = wrapped_cell(iy, grid.cells_y, grid.period_y)
                if iz0 <= iz1:
                    note_column(pile.reads, wx * grid.cells_y + wy, iz0, iz1, False)
                for iz in range(iz0, iz1 + 1):
                    j = head[wx, wy, iz]
                    while j >= 0:
                        q = (centres[j, 0] + shift_x, centres[j, 1] + shift_y, centres[j, 2])
                        if (
                            lo[0] <= q[0] <= hi[0] and lo[1] <= q[1] <= hi[1] and lo[2] <= q[2] <= hi[2]
                            and not (j == pivot_1 or j == pivot_2 or (k == tabu_sphere and j == tabu_fixed))
                        ):
                            roots, phi1, phi2 = distance_roots(circle, q, radii[k] + pile.radii[j], eps)
                            for root in range(roots):
                                phi = phi1 if root == 0 else phi2
                                cz = cm_height_at(frame, phi)
                                if not (cz > best.cz and cz < frame.cz + eps_z):
                                    continue
                                if not right_side(frame, phi):
                                    continue
                                x = point_on_circle(circle, phi)
                                if dot(cross(n, sub(x, a)), sub(x, q)) < 0.0:
                                    best = Candidate(cz, phi, kind, k, j, q, NONE, AT_ROOT, NONE, NONE)
                        j = next_in_cell[j]
    return best


@helper
def earliest_ground(cluster, frame, eps_z, best, kind):
    """The best of ``best`` and a sphere of the `ClusterSpheres` reaching the floor (spec R1-e,
    R2-f): (E-height) with h = R_k."""
    world, radii = cluster
    for k in range(len(radii)):
        circle = circle_frame(row(world, k), frame.a, frame.n)
        count, phi1, phi2 = height_roots(circle, radii[k])
        for root in range(count):
            phi = phi1 if root == 0 else phi2
            if right_side(frame, phi) and no_rise(frame, phi, eps_z):
                best = offer_event(best, frame, phi, kind, k, NONE)
    return best
