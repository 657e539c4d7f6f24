"""Replay of one particle's descent: poses at event boundaries and exact motion within an event.

No viser here: this module turns an `sdbd.trace.Trace` into poses, sphere positions, a
centre-of-mass path and sentences, so it can be tested without a browser. The motion within an
event (a fall along a vertical line, or a rotation about the event's axis, never a linear
interpolation between poses) is the engine's own rule, `sdbd.trace.Trace.pose`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdbd.trace import EVENT_NAMES, FALL_ON_GROUND, GROUND, MOVING, NONE, STATUS_NAMES


@dataclass(frozen=True)
class Pose:
    """A rigid-body pose: rotation (3, 3) and centre of mass (3,)."""

    rotation: np.ndarray
    centre: np.ndarray

    def spheres(self, offsets: np.ndarray) -> np.ndarray:
        """(K, 3) world sphere centres ``c + offsets @ R.T`` (not wrapped)."""
        return self.centre + offsets @ self.rotation.T


@dataclass(frozen=True)
class Motion:
    """The motion of one event: a fall by ``drop`` or a rotation by ``angle`` about (point, axis)."""

    point: np.ndarray
    axis: np.ndarray
    angle: float
    drop: float
    wrap: np.ndarray  # (2,) shift added to the cm's x, y after the motion

    @property
    def is_fall(self) -> bool:
        return not np.any(self.axis)


class Replay:
    """Poses and descriptions of a traced descent.

    Parameters
    ----------
    trace : sdbd.trace.Trace
        ``particle.offsets`` (K, 3), ``particle.radii`` (K,), the start pose and ``events``.
    box : (float, float), optional
        Periods of the cell, to wrap sphere positions for display (`spheres_at(..., wrap=True)`).
    """

    def __init__(self, trace, box: tuple[float, float] | None = None) -> None:
        self.trace = trace
        self.box = box
        self.offsets = np.asarray(trace.particle.offsets, dtype=np.float64)
        self.radii = np.asarray(trace.particle.radii, dtype=np.float64)
        self.events = trace.events
        self._boundaries = [Pose(*trace.pose_after(k)) for k in range(len(self.events) + 1)]

    # ---- size and boundaries ----------------------------------------------------------------

    @property
    def n_events(self) -> int:
        return len(self.events)

    def boundary(self, k: int) -> Pose:
        """Pose after ``k`` events (``k = 0``: the start pose; ``k = n_events``: settled)."""
        return self._boundaries[k]

    def motion(self, i: int) -> Motion:
        row = self.events[i]
        return Motion(
            point=row["axis_point"].copy(),
            axis=row["axis_direction"].copy(),
            angle=float(row["angle"]),
            drop=float(row["drop"]),
            wrap=row["wrap"].copy(),
        )

    # ---- poses within an event ------------------------------------------------------------

    def pose(self, i: int, t: float) -> Pose:
        """Pose at fraction ``t`` in [0, 1] of event ``i``, moved along the event's own path.

        ``t = 0`` is the pose before the event; ``t = 1`` includes the periodic shift and equals
        the trace's row ``i``.
        """
        return Pose(*self.trace.pose(i, t))

    def pose_at(self, position: float) -> Pose:
        """Pose at a continuous position ``k + t`` on the timeline (``0 .. n_events``)."""
        position = min(max(float(position), 0.0), float(self.n_events))
        k = int(np.floor(position))
        if k >= self.n_events:
            return self._boundaries[-1]
        t = position - k
        return self._boundaries[k] if t == 0.0 else self.pose(k, t)

    def spheres_at(self, position: float, wrap: bool = True) -> np.ndarray:
        """(K, 3) sphere centres at timeline ``position``; x, y wrapped into the cell sphere by
        sphere when ``wrap`` and a box is known (as the pile is drawn)."""
        world = self.pose_at(position).spheres(self.offsets)
        if wrap and self.box is not None:
            world[:, 0] = np.mod(world[:, 0], self.box[0])
            world[:, 1] = np.mod(world[:, 1], self.box[1])
        return world

    # ---- the centre-of-mass path ------------------------------------------------------------

    def cm_heights(self) -> np.ndarray:
        """(n_events + 1,) height of the centre of mass at every event boundary."""
        return np.array([p.centre[2] for p in self._boundaries])

    def cm_path(self, points_per_radian: float = 20.0, max_points: int = 64) -> list[np.ndarray]:
        """The centre of mass's path as polylines, one (P, 3) array per event, each in the frame
        of the event's start (so a periodic shift never draws a jump across the cell); arcs of
        rotations are subdivided (``points_per_radian``, at most ``max_points`` per event)."""
        pieces = []
        for i in range(self.n_events):
            m = self.motion(i)
            steps = 1 if m.is_fall else int(min(max_points, max(2, abs(m.angle) * points_per_radian)))
            ts = np.linspace(0.0, 1.0, steps + 1)
            points = [self.pose(i, t).centre for t in ts[:-1]]
            end = self.pose(i, 1.0).centre - np.array([m.wrap[0], m.wrap[1], 0.0])
            points.append(end)
            pieces.append(np.array(points))
        return pieces

    def cm_segments(self, **kwargs) -> np.ndarray:
        """(S, 2, 3) line segments of `cm_path`, for ``add_line_segments``."""
        segments = [np.stack([p[:-1], p[1:]], axis=1) for p in self.cm_path(**kwargs) if len(p) > 1]
        return np.concatenate(segments) if segments else np.zeros((0, 2, 3))

    # ---- words ------------------------------------------------------------------------------

    def contacts_before(self, i: int) -> list[tuple[int, int]]:
        """Contacts ``(cluster sphere, pile sphere or GROUND)`` during event ``i`` (those left by
        event ``i - 1``; none before the first)."""
        if i <= 0:
            return []
        return self._contacts(self.events[i - 1])

    def contacts_after(self, k: int) -> list[tuple[int, int]]:
        """Contacts after ``k`` events."""
        return [] if k <= 0 else self._contacts(self.events[k - 1])

    @staticmethod
    def _contacts(row) -> list[tuple[int, int]]:
        state = row["state"]
        count = max(0, min(int(state["contacts"]), 3))
        return [
            (int(d), int(p))
            for d, p in zip(state["contact_sphere"][:count], state["fixed_sphere"][:count])
            if p != NONE
        ]

    def hit(self, i: int) -> int | None:
        """Pile sphere (or GROUND) that ends event ``i`` by a collision, else None."""
        p = int(self.events[i]["state"]["event_fixed"])
        return None if p == NONE else p

    def event_name(self, i: int) -> str:
        code = int(self.events[i]["state"]["event"])
        return EVENT_NAMES.get(code, f"event code {code}")

    def describe(self, i: int) -> str:
        """One line in words, e.g. ``rolling on 2 contacts (spheres 17, 230) → collision with
        sphere 1234``."""
        state = self.events[i]["state"]
        code = int(state["event"])
        name = self.event_name(i)
        before = self.contacts_before(i)
        if before:
            on = ", ".join(_sphere_word(p) for _, p in before)
            head, _, tail = name.partition(" → ")
            name = f"{head} ({on}) → {tail}" if tail else f"{name} ({on})"
        p = int(state["event_fixed"])
        if p != NONE and code != FALL_ON_GROUND and name.endswith("collision"):
            name += f" with {_sphere_word(p)}"
        m = self.motion(i)
        amount = f"fall {m.drop:.4g}" if m.is_fall else f"turn {np.degrees(m.angle):.4g}°"
        words = f"{name}; {amount}"
        status = int(state["status"])
        if status != MOVING:
            words += f"; stops: {STATUS_NAMES[status]}"
        return words

    def summary(self) -> str:
        settled = self.trace.settled
        return (
            f"particle {settled.index}: {self.n_events} events, {len(self.radii)} spheres, "
            f"ends {settled.status_name} with {settled.contacts} contacts"
        )


def _sphere_word(p: int) -> str:
    return "the floor" if p == GROUND else f"sphere {p}"
