"""The record of one particle's descent, event by event, and its pose at any moment.

Event ``k`` starts from the pose after event ``k - 1`` (the start pose for ``k = 0``) and is either
a vertical fall by ``drop`` or a rotation by ``angle`` about the axis through ``axis_point`` along
``axis_direction``. At a fraction ``t`` of it::

    fall:      R(t) = R,                     c(t) = c - (0, 0, t drop)
    rotation:  R(t) = Rot(n, t angle) R,     c(t) = a + Rot(n, t angle) (c - a)

and at ``t = 1`` the periodic shift the engine applied (``wrap``) is added to the centre of mass.
The rotation is the settle loop's own (`sdbd.geometry.turn_pose`), so ``pose(k, 1)`` is the
engine's pose after event ``k`` to the last bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .descent.state import EVENT_NAMES, FALL_ON_GROUND, GROUND, MOVING, NONE, STATUS_NAMES, TRACE_EVENT
from .geometry import turn_pose

# the vocabulary of a trace row: event and status codes and names, the floor and "no sphere"
__all__ = ["EVENT_NAMES", "FALL_ON_GROUND", "GROUND", "MOVING", "NONE", "STATUS_NAMES", "TRACE_EVENT", "Trace"]

if TYPE_CHECKING:
    from .results import Settled
    from .source import Particle


@dataclass(frozen=True)
class Trace:
    """Every event of one particle's descent, for replay.

    Attributes
    ----------
    particle : Particle
        The particle as dropped (``offsets`` (K, 3), ``radii`` (K,)).
    start_rotation, start_centre : (3, 3) and (3,) float64
        The pose before the first event.
    events : (E,) structured array of `sdbd.descent.state.TRACE_EVENT`
        Row ``k``: the state after event ``k`` (``state``, a `sdbd.descent.state.STATE` record:
        ``state["status"]``, ``["contacts"]``, ``["contact_sphere"]``, ``["fixed_sphere"]``,
        ``["event"]``, ...), its motion (``axis_point``, ``axis_direction``, ``angle``,
        ``drop``), the pose after it (``rotation``, ``centre``) and ``wrap``.
    total_events : int
        Events of the descent; more than ``len(events)`` when the trace buffer was too short.
    settled : Settled
        Where the particle ended.
    """

    particle: Particle
    start_rotation: np.ndarray
    start_centre: np.ndarray
    events: np.ndarray
    total_events: int
    settled: Settled

    def __post_init__(self) -> None:
        if self.events.dtype != TRACE_EVENT:
            raise TypeError("Trace.events must be an array of sdbd.descent.state.TRACE_EVENT")

    def __len__(self) -> int:
        return len(self.events)

    @property
    def truncated(self) -> bool:
        """The descent had more events than the trace holds."""
        return self.total_events > len(self.events)

    def pose_after(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(rotation, centre)`` after ``k`` events (``k = 0``: the start pose), copies."""
        if k == 0:
            return self.start_rotation.copy(), self.start_centre.copy()
        row = self.events[k - 1]
        return row["rotation"].copy(), row["centre"].copy()

    def pose(self, event: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(rotation (3, 3), centre (3,))`` at fraction ``t`` in [0, 1] of event ``event``,
        moved along the event's own path; ``t = 0`` is the pose before it, ``t = 1`` the pose
        after it (the periodic wrap included)."""
        if not 0 <= event < len(self.events):
            raise IndexError(f"event {event} is not in 0..{len(self.events) - 1}")
        t = min(max(float(t), 0.0), 1.0)
        rotation, centre = self.pose_after(event)
        row = self.events[event]
        if not np.any(row["axis_direction"]):  # a fall
            centre[2] -= t * float(row["drop"])
        else:
            point = tuple(float(v) for v in row["axis_point"])
            direction = tuple(float(v) for v in row["axis_direction"])
            turn_pose(direction, t * float(row["angle"]), point, rotation, centre)
        if t == 1.0:
            centre[0] += float(row["wrap"][0])
            centre[1] += float(row["wrap"][1])
        return rotation, centre

    def spheres(self, rotation: np.ndarray, centre: np.ndarray) -> np.ndarray:
        """(K, 3) world sphere centres of a pose (not wrapped)."""
        return centre + np.asarray(self.particle.offsets) @ np.asarray(rotation).T
