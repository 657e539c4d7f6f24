"""The descent replay reproduces the engine's trace and moves exactly along each event's path.

`app.replay.Replay` is plain numpy (no viser): poses at event boundaries must equal the trace's
rows, and within an event every sphere must stay on the event's circle (rotation) or vertical
line (fall).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdbd.app.framing import UNIT as UNIT_
from sdbd.app.replay import Replay
from sdbd.config import Config
from sdbd.deposition import Deposition
from sdbd.descent.state import EVENT_NAMES
from sdbd.shape_library import spiky

BOX = (3000.0, 3000.0)
TOL = 1e-9


@pytest.fixture(scope="module")
def pile() -> Deposition:
    deposition = Deposition(Config(shape=spiky(3), count=120, seed=3))
    deposition.run(100)
    return deposition


@pytest.fixture(scope="module")
def traces(pile):
    """A long descent (58 events), one with six event kinds and a periodic wrap, the next one."""
    return {"long": pile.trace_particle(60), "kinds": pile.trace_particle(36), "next": pile.trace_next()}


@pytest.fixture(scope="module")
def wrapped():
    """A particle dropped at x = 5: its centre of mass leaves the cell and is wrapped."""
    deposition = Deposition(Config(shape=spiky(3), count=20, seed=3, drop_position=lambda s, b: (5.0, 1500.0)))
    deposition.run(10)
    trace = deposition.trace_next()
    assert np.any(trace.events["wrap"] != 0), "fixture must exercise a wrap"
    return trace


def _all(traces, wrapped):
    return list(traces.values()) + [wrapped]


def test_boundaries_equal_trace_rows(traces, wrapped):
    for trace in _all(traces, wrapped):
        replay = Replay(trace, BOX)
        assert replay.n_events == len(trace.events)
        assert np.allclose(replay.boundary(0).rotation, trace.start_rotation, atol=TOL, rtol=0)
        assert np.allclose(replay.boundary(0).centre, trace.start_centre, atol=TOL, rtol=0)
        for i in range(replay.n_events):
            row = trace.events[i]
            pose = replay.pose(i, 1.0)  # moved along event i from the pose after event i - 1
            # the engine's own motion rule: the recorded pose to the last bit
            assert np.array_equal(pose.rotation, row["rotation"])
            assert np.array_equal(pose.centre, row["centre"])
            start = replay.pose(i, 0.0)
            assert np.allclose(start.centre, replay.boundary(i).centre, atol=TOL, rtol=0)


def test_final_pose_is_the_settled_particle(traces, wrapped):
    for trace in _all(traces, wrapped):
        replay = Replay(trace, BOX)
        settled = trace.settled
        assert np.allclose(replay.boundary(replay.n_events).centre, settled.centre_of_mass, atol=TOL, rtol=0)
        assert np.allclose(replay.spheres_at(replay.n_events), settled.centres, atol=1e-7, rtol=0)


def test_rotations_stay_on_their_circles(traces, wrapped):
    checked = 0
    for trace in _all(traces, wrapped):
        replay = Replay(trace, BOX)
        for i in range(replay.n_events):
            m = replay.motion(i)
            if m.is_fall or abs(m.angle) < 1e-12:
                continue
            n = m.axis / np.linalg.norm(m.axis)
            radial, axial = [], []
            for t in np.linspace(0.0, 1.0, 9)[:-1]:  # t = 1 adds the periodic shift
                spheres = replay.pose(i, t).spheres(replay.offsets)
                relative = spheres - m.point
                along = relative @ n
                axial.append(along)
                radial.append(np.linalg.norm(relative - np.outer(along, n), axis=1))
            radial, axial = np.array(radial), np.array(axial)
            scale = 1.0 + np.abs(radial).max()
            assert np.ptp(radial, axis=0).max() < 1e-9 * scale, f"event {i}: distance from the axis changed"
            assert np.ptp(axial, axis=0).max() < 1e-9 * scale, f"event {i}: axial coordinate changed"
            checked += 1
    assert checked > 10


def test_rotation_is_not_linear_between_poses(traces):
    replay = Replay(traces["long"], BOX)
    i = max(range(replay.n_events), key=lambda k: abs(replay.motion(k).angle))
    m = replay.motion(i)
    assert abs(m.angle) > 0.05
    half = replay.pose(i, 0.5)
    expected_turn = Rotation.from_rotvec(0.5 * m.angle * m.axis / np.linalg.norm(m.axis)).as_matrix()
    assert np.allclose(half.rotation, expected_turn @ replay.boundary(i).rotation, atol=TOL)
    linear = 0.5 * (replay.pose(i, 0.0).centre + replay.pose(i, 1.0 - 1e-15).centre)
    assert np.linalg.norm(half.centre - linear) > 1e-6  # on the arc, not on the chord


def test_falls_are_vertical(traces, wrapped):
    falls = 0
    for trace in _all(traces, wrapped):
        replay = Replay(trace, BOX)
        for i in range(replay.n_events):
            m = replay.motion(i)
            if not m.is_fall:
                continue
            before = replay.pose(i, 0.0)
            for t in (0.25, 0.5, 0.75):
                pose = replay.pose(i, t)
                assert np.array_equal(pose.rotation, before.rotation)
                assert np.allclose(pose.centre[:2], before.centre[:2], atol=0, rtol=0)
                assert pose.centre[2] == pytest.approx(before.centre[2] - t * m.drop, abs=TOL)
            falls += 1
    assert falls >= 4


def test_timeline_positions(traces):
    replay = Replay(traces["kinds"], BOX)
    assert np.allclose(replay.pose_at(2.5).centre, replay.pose(2, 0.5).centre)
    assert np.allclose(replay.pose_at(3).centre, replay.boundary(3).centre)
    assert np.allclose(replay.pose_at(1e9).centre, replay.boundary(replay.n_events).centre)
    wrapped = replay.spheres_at(1.5)
    assert np.all((wrapped[:, :2] >= 0) & (wrapped[:, :2] <= 3000.0))


def test_cm_path_has_no_jump_across_the_cell(wrapped):
    replay = Replay(wrapped, BOX)
    for piece in replay.cm_path():
        steps = np.linalg.norm(np.diff(piece, axis=0), axis=1)
        assert steps.max() < 500.0  # a wrap would jump by 3000
    heights = replay.cm_heights()
    assert len(heights) == replay.n_events + 1
    assert heights[-1] < heights[0]
    assert replay.cm_segments().shape[1:] == (2, 3)


def test_descriptions_in_words(traces):
    replay = Replay(traces["kinds"], BOX)
    words = [replay.describe(i) for i in range(replay.n_events)]
    assert words[0].startswith("fall")
    assert any("rolling on 2 contacts (sphere" in w for w in words)
    assert any("→ collision with sphere" in w for w in words)
    for i, text in enumerate(words):
        assert EVENT_NAMES[int(replay.events[i]["state"]["event"])].split(" → ")[0] in text
    assert "stops:" in words[-1]
    contacts = replay.contacts_before(replay.n_events - 1)
    assert contacts and all(isinstance(p, int) for _, p in contacts)
    assert "events" in replay.summary()


def test_timeline_words_and_highlights(traces):
    from sdbd.app.replay_control import moment

    replay = Replay(traces["kinds"], BOX)
    n = replay.n_events
    for k in range(n + 1):
        words, now = moment(replay, k)
        assert (f"after event {k} of {n}" if k else f"before event 1 of {n}") in words
        assert now.pile_contacts == tuple(p for _, p in replay.contacts_after(k) if p >= 0)
        assert now.own_contacts == tuple(d for d, _ in replay.contacts_after(k))
        for p in now.pile_contacts:  # each highlighted sphere is named in the words
            assert f"sphere {p}" in words
        if k < n:
            assert f"next, event {k + 1}: {replay.describe(k)}" in words
            words, during = moment(replay, k + 0.5)
            assert f"during event {k + 1} of {n}" in words and replay.describe(k) in words
            assert (during.axis is None) == replay.motion(k).is_fall
            if during.axis is not None:
                point, direction = during.axis
                assert np.linalg.norm(direction) == pytest.approx(1.0)
                np.testing.assert_allclose(point, replay.motion(k).point)


def test_a_particle_across_the_cell_boundary_is_drawn_whole(wrapped):
    """Dropped at x = 5, the particle straddles the cell's x = 0 face: the replay draws it as
    one rigid body with its centre in the cell and its periodic image across the face, each copy
    whole (its spheres were wrapped one by one before: a sphere alone on the far side)."""
    from sdbd.app.replay_control import moment
    from sdbd.app.replay_scene import IMAGES, ReplayScene

    from .fakes import FakeServer

    replay = Replay(wrapped, (3000.0, 3000.0))
    scene = ReplayScene(FakeServer(), replay, np.zeros((0, 3)), np.zeros(0))
    k = len(replay.radii)
    for position, copies in ((0.0, 2), (float(replay.n_events), None)):
        scene.show(position, moment(replay, position)[1])
        drawn = np.asarray(scene.particle.batched_positions, dtype=np.float64).reshape(IMAGES, k, 3) / UNIT_
        used = np.asarray(scene.particle.batched_scales).reshape(IMAGES, k).any(axis=1)
        body = replay.pose_at(position).spheres(replay.offsets)  # the rigid body, not wrapped
        for copy in drawn[used]:  # each copy is the body shifted by whole periods
            shift = (copy - body)[:, :2]
            assert np.abs(shift - shift[0]).max() < 0.01
            np.testing.assert_allclose(shift[0] / 3000.0, np.round(shift[0] / 3000.0), atol=1e-5)
        centres = drawn[used].mean(axis=1)
        assert ((centres[:, 0] >= 0) & (centres[:, 0] < 3000)).sum() == 1  # one copy has its centre in the cell
        if copies is not None:
            assert used.sum() == copies  # the particle and its image across x = 0
