"""The sphere streamer sends only what changed, in fixed-size chunks, with the chosen colours.

A real `viser.ViserServer` on a free port; every message it queues is recorded (type, node name,
updated properties, instance count, inside ``server.atomic()`` or not).
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

viser = pytest.importorskip("viser")

from sdbd.app.export import free_port
from sdbd.app.colours import UNKNOWN, colour_map, particle_colours
from sdbd.app.framing import UNIT, frame_pile
from sdbd.app.scene import (
    RADIUS_CLASS_WIDTH,
    SPHERES_MARKER,
    CellOutline,
    SphereStreamer,
    cell_segments,
    radius_classes,
    whole_images,
)


@pytest.fixture(scope="module")
def server():
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield server
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


class Recorder:
    """Wraps the server's message queue and ``atomic``; ``sent`` lists what each flush queued."""

    def __init__(self, server) -> None:
        self.server = server
        self.sent: list[dict] = []
        self.depth = 0
        self._queue = server._websock_server.queue_message
        self._atomic = server.atomic
        server._websock_server.queue_message = self._record
        server.atomic = self._atomic_wrapper

    @contextlib.contextmanager
    def _atomic_wrapper(self):
        with self._atomic():
            self.depth += 1
            try:
                yield
            finally:
                self.depth -= 1

    def _record(self, message) -> None:
        kind = type(message).__name__
        entry = {"type": kind, "name": getattr(message, "name", None), "atomic": self.depth > 0}
        if kind == "SceneNodeUpdateMessage":
            entry["updates"] = set(message.updates)
            value = next(iter(message.updates.values()))
            entry["length"] = len(value) if hasattr(value, "__len__") else None
        elif kind == "BatchedMeshesMessage":
            entry["length"] = len(message.props.batched_positions)
        self.sent.append(entry)
        self._queue(message)

    def take(self) -> list[dict]:
        sent, self.sent = self.sent, []
        return sent

    def close(self) -> None:
        self.server._websock_server.queue_message = self._queue
        self.server.atomic = self._atomic


@pytest.fixture
def recorder(server):
    recorder = Recorder(server)
    yield recorder
    recorder.close()


_counter = iter(range(10_000))


def _streamer(server, chunk_size=4096, **kwargs) -> SphereStreamer:
    return SphereStreamer(server, f"/test{next(_counter)}", chunk_size, **kwargs)


def _spheres(start: int, count: int, per_particle: int = 1, seed: int = 0):
    rng = np.random.default_rng(seed + start)
    centres = rng.uniform(0, 3000, size=(count, 3))
    radii = rng.uniform(25, 30, size=count)
    particle = (start + np.arange(count)) // per_particle
    return centres, radii, particle


def _chunk_names(messages) -> set[str]:
    return {m["name"].rsplit("/", 1)[-1] for m in messages if m["name"]}


def test_ten_spheres_resend_only_the_filling_chunk(server, recorder):
    streamer = _streamer(server)
    streamer.append(*_spheres(0, 5000))
    streamer.flush()
    created = recorder.take()
    assert [m["type"] for m in created].count("BatchedMeshesMessage") == 2
    assert sorted(m["length"] for m in created if m["type"] == "BatchedMeshesMessage") == [904, 4096]

    streamer.append(*_spheres(5000, 10))
    assert streamer.flush() == [1]
    sent = recorder.take()
    assert _chunk_names(sent) == {"chunk_0001"}
    assert all(m["type"] == "SceneNodeUpdateMessage" for m in sent)
    updates = set().union(*(m["updates"] for m in sent))
    assert updates == {"batched_positions", "batched_wxyzs", "batched_scales", "batched_colors"}
    assert all(m["atomic"] for m in sent), "all arrays of one chunk change inside one atomic()"
    assert {m["length"] for m in sent} == {914}

    assert streamer.flush() == []  # nothing new: nothing sent
    assert recorder.take() == []


def test_chunk_boundaries(server, recorder):
    streamer = _streamer(server, chunk_size=8)
    centres, radii, particle = _spheres(0, 15)
    streamer.append(centres[:5], radii[:5], particle[:5])
    assert streamer.flush() == [0]
    streamer.append(centres[5:15], radii[5:15], particle[5:15])
    assert streamer.flush() == [0, 1]  # chunk 0 completed (8), chunk 1 created (7)
    sent = recorder.take()
    kinds = [m["type"] for m in sent if m["name"].endswith("chunk_0001")]
    assert "BatchedMeshesMessage" in kinds and "SceneNodeUpdateMessage" not in kinds
    streamer.append(*_spheres(15, 1))
    assert streamer.flush() == [1]
    assert _chunk_names(recorder.take()) == {"chunk_0001"}
    streamer.append(*_spheres(16, 1))  # sphere 16 opens chunk 2; chunks 0 and 1 stay as they are
    assert streamer.flush() == [2]

    handles = [c.handles[0] for c in streamer._chunks]
    assert [len(h.batched_positions) for h in handles] == [8, 8, 1]
    assert np.allclose(handles[0].batched_positions, centres[:8] * UNIT, rtol=1e-6)
    assert np.allclose(handles[1].batched_positions[:7], centres[8:15] * UNIT, rtol=1e-6)
    assert np.allclose(handles[1].batched_scales[:7], radii[8:15] * UNIT, rtol=1e-6)
    assert streamer.count == 17 and streamer.n_chunks == 3


def test_colour_modes(server, recorder):
    streamer = _streamer(server, chunk_size=64)
    centres, radii, particle = _spheres(0, 100, per_particle=10)
    streamer.set_colouring(mode="particle")
    streamer.append(centres, radii, particle)
    streamer.flush()
    recorder.take()

    def shown():
        return np.concatenate([c.handles[0].batched_colors for c in streamer._chunks])

    assert np.array_equal(shown(), particle_colours(particle))
    assert len({tuple(c) for c in particle_colours(np.arange(10))}) == 10  # neighbours differ

    streamer.set_colouring(mode="height", height_scale=3000.0)
    streamer.flush()
    sent = recorder.take()
    assert all(m["updates"] == {"batched_colors"} for m in sent), "a colour change resends colours only"
    assert np.array_equal(shown(), colour_map(centres[:, 2], 0.0, 3000.0, "viridis"))
    low, high = np.argmin(centres[:, 2]), np.argmax(centres[:, 2])
    assert shown()[low][2] > shown()[low][1]  # viridis: purple-blue at the floor
    assert shown()[high][1] > shown()[high][2]  # green-yellow at the top

    streamer.set_colouring(mode="order", particle_count=10)
    streamer.flush()
    assert np.array_equal(shown(), colour_map(particle, 0.0, 9.0, "plasma"))

    counts = np.arange(10) % 7
    streamer.set_colouring(mode="contacts", contacts=counts[:5], contacts_scale=6.0)
    streamer.flush()
    colours = shown()
    known = particle < 5
    assert np.array_equal(colours[known], colour_map(counts[particle[known]], 0.0, 6.0, "turbo"))
    assert np.all(colours[~known] == UNKNOWN), "particles not analysed yet are grey"

    recorder.take()
    streamer.set_colouring(mode="contacts")  # same colours: nothing to send
    assert streamer.flush() == []


def test_prefix_and_dimming(server, recorder):
    streamer = _streamer(server, chunk_size=10)
    streamer.append(*_spheres(0, 35))
    streamer.flush()
    recorder.take()
    streamer.show_prefix(12)  # the pile as particle 12 found it
    streamer.flush()
    handles = [c.handles[0] for c in streamer._chunks]
    assert [h.visible for h in handles] == [True, True, False, False]
    assert len(handles[1].batched_positions) == 2
    before = handles[0].batched_colors.copy()
    streamer.set_dimmed(0.6)
    streamer.flush()
    assert handles[0].batched_colors.mean() > before.mean()  # towards light grey
    streamer.set_dimmed(0.0)
    streamer.show_prefix(None)
    streamer.flush()
    assert [h.visible for h in handles] == [True, True, True, True]
    assert [len(h.batched_positions) for h in handles] == [10, 10, 10, 5]
    assert np.array_equal(handles[0].batched_colors, before)


def test_clear_removes_chunks(server, recorder):
    streamer = _streamer(server, chunk_size=10)
    streamer.append(*_spheres(0, 25))
    streamer.flush()
    recorder.take()
    streamer.clear()
    removed = [m for m in recorder.take() if m["type"] == "RemoveSceneNodeMessage"]
    assert len(removed) == 3
    assert streamer.count == 0 and streamer.n_chunks == 0
    streamer.append(*_spheres(0, 3))
    assert streamer.flush() == [0]


def test_cell_outline_and_camera(server):
    segments = cell_segments((3000.0, 2000.0), 500.0)
    assert segments.shape == (12, 2, 3)
    assert segments[..., 0].max() == 3000.0 and segments[..., 1].max() == 2000.0
    outline = CellOutline(server, (3000.0, 3000.0), 100.0, name="/test_cell")
    outline.raise_to(1000.0)
    assert outline.height >= 1000.0
    assert np.isclose(outline.edges.points[..., 2].max(), outline.height * UNIT)
    outline.remove()

    view = frame_pile((3000.0, 3000.0), 1200.0, aspect=4 / 3)
    target = np.array([1500.0, 1500.0, 600.0]) * UNIT
    assert np.linalg.norm(view.look_at - target) < 0.3 * np.linalg.norm(view.position - view.look_at)
    assert view.position[2] > view.look_at[2]  # looking down on the pile
    assert np.isclose(np.linalg.norm(view.wxyz), 1.0)


def test_beyond_the_sphere_budget_the_oldest_chunks_are_sphere_points(server, recorder):
    streamer = _streamer(server, chunk_size=100, sphere_budget=200)
    centres, radii, particle = _spheres(0, 450)
    streamer.append(centres, radii, particle)
    streamer.flush()
    made = ("PointCloudMessage", "BatchedMeshesMessage")

    def kinds(messages) -> dict:
        """Kind of each chunk sent (its sphere points: one cloud per radius class)."""
        out = {}
        for m in messages:
            if m["type"] in made:
                chunk = m["name"].rsplit("/", 1)[-1].split(SPHERES_MARKER)[0]
                out.setdefault(chunk, set()).add(m["type"])
        return out

    # the last two chunks (the filling one included) hold the budget's 200 spheres
    assert kinds(recorder.take()) == {"chunk_0000": {"PointCloudMessage"}, "chunk_0001": {"PointCloudMessage"},
                                      "chunk_0002": {"PointCloudMessage"}, "chunk_0003": {"BatchedMeshesMessage"},
                                      "chunk_0004": {"BatchedMeshesMessage"}}
    chunk = streamer._chunks[0]
    assert len(chunk.handles) > 1  # radii from 25 to 30: several classes of one point size each
    drawn = np.concatenate([cloud.points for cloud in chunk.handles]) / UNIT
    np.testing.assert_allclose(np.sort(drawn, axis=0), np.sort(centres[:100], axis=0), rtol=1e-6)
    for cloud, members in zip(chunk.handles, chunk.classes):
        # the point size is the radius (viser draws a point twice its size across)
        np.testing.assert_allclose(radii[:100][members] * UNIT, cloud.point_size, rtol=2 * RADIUS_CLASS_WIDTH)
        assert SPHERES_MARKER in cloud.name  # static/view.js shades these as spheres
    # the pile grows: the chunk that fell out of the budget becomes points, nothing else is resent
    streamer.append(*_spheres(450, 100))
    streamer.flush()
    sent = recorder.take()
    assert kinds(sent) == {"chunk_0003": {"PointCloudMessage"}, "chunk_0005": {"BatchedMeshesMessage"}}
    assert {n.split(SPHERES_MARKER)[0] for n in _chunk_names(sent)} == {"chunk_0003", "chunk_0004", "chunk_0005"}


def test_radius_classes_and_whole_images():
    radii = np.array([30.0, 30.0, 15.0, 30.0])
    assert [(r, list(m)) for r, m in radius_classes(radii)] == [(15.0, [2]), (30.0, [0, 1, 3])]
    many = np.linspace(20.0, 40.0, 50)
    for radius, members in radius_classes(many):
        assert np.all(np.abs(many[members] / radius - 1) <= RADIUS_CLASS_WIDTH)
    # a dimer across x = 0 of a 600-wide cell, its spheres wrapped one by one
    centres = np.array([[590.0, 300.0, 30.0], [20.0, 300.0, 30.0]])
    copies = whole_images(centres, np.full(2, 30.0), (600.0, 600.0))
    assert len(copies) == 2
    for copy in copies:
        assert copy[1, 0] - copy[0, 0] == pytest.approx(30.0)  # whole: its spheres side by side
    assert sorted(copy[:, 0].mean() for copy in copies) == pytest.approx([5.0, 605.0])  # in the cell, and its image
    inside = np.array([[300.0, 300.0, 30.0], [330.0, 300.0, 30.0]])
    assert len(whole_images(inside, np.full(2, 30.0), (600.0, 600.0))) == 1


def test_the_first_sphere_a_ray_meets():
    from sdbd.app.scene import first_hit

    centres = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [3.0, 0.0, 10.0]])
    radii = np.array([1.0, 1.0, 1.0])
    assert first_hit(centres, radii, (0.0, 0.0, 20.0), (0.0, 0.0, -1.0)) == 1  # the upper one
    assert first_hit(centres, radii, (0.0, 0.0, -20.0), (0.0, 0.0, 1.0)) == 0
    assert first_hit(centres, radii, (3.5, 0.0, 20.0), (0.0, 0.0, -2.0)) == 2
    assert first_hit(centres, radii, (0.0, 0.0, 20.0), (0.0, 0.0, 1.0)) is None  # behind the ray
    assert first_hit(centres, radii, (1.5, 0.0, 20.0), (0.0, 0.0, -1.0)) is None
