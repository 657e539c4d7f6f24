"""The particle source against the original's own output files (spec §9.2-9.4, §7.4).

The files in tests/data were written by the original program (seed 1, cell 3000 x 3000): one line
``x y z R`` per fixed sphere, a particle's spheres consecutive, x and y wrapped sphere by sphere.
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from sdbd.errors import ConfigError
from sdbd.random_stream import RandomStream, reference_state
from sdbd.shape_library import cube, sphere, spiky
from sdbd.source import Particle, ParticleSource, random_rotation

DATA = Path(__file__).parent / "data"
L = 3000.0


def load(name: str, per_particle: int) -> np.ndarray:
    """(N, K, 4) rows x y z R of a reference positions file."""
    with gzip.open(DATA / name, "rt") as handle:
        rows = np.loadtxt(handle)
    return rows.reshape(-1, per_particle, 4)


def minimum_image(delta: np.ndarray) -> np.ndarray:
    delta = np.array(delta, dtype=float)
    delta[..., :2] -= L * np.round(delta[..., :2] / L)
    return delta


def pair_distances(centres: np.ndarray) -> np.ndarray:
    return np.linalg.norm(minimum_image(centres[:, None, :] - centres[None, :, :]), axis=-1)


def legacy_stream(seed: int) -> np.random.MT19937:
    mt = np.random.MT19937()
    mt._legacy_seeding(seed)
    return mt


def numpy_twin(stream: RandomStream) -> np.random.MT19937:
    """A numpy generator at the same point as ``stream``: expected draws computed independently."""
    mt = np.random.MT19937()
    mt.state = {
        "bit_generator": "MT19937",
        "state": {"key": stream.state[:624].copy(), "pos": int(stream.state[624])},
    }
    return mt


class Draws:
    """Uniform and symmetric draws from a numpy MT19937 (an implementation independent of ours)."""

    def __init__(self, mt: np.random.MT19937) -> None:
        self.mt = mt

    def u(self) -> float:
        return int(self.mt.random_raw()) / 2.0**32

    def s(self) -> float:
        return 2.0 * self.u() - 1.0

    def vector(self) -> np.ndarray:
        while True:
            a = np.array([self.s(), self.s(), self.s()])
            if 0.5 <= np.linalg.norm(a) <= 1.0:
                return a

    def rotation(self) -> np.ndarray:
        e1 = self.vector()
        e1 /= np.linalg.norm(e1)
        while True:
            b = self.vector()
            if abs(b @ e1) >= 0.1:
                break
        e2 = b - (b @ e1) * e1
        e2 /= np.linalg.norm(e2)
        return np.column_stack([e1, e2, np.cross(e1, e2)])


def fell_straight(world: np.ndarray, radii: np.ndarray, fixed: np.ndarray) -> bool:
    """Whether a particle falling vertically from above reaches the floor without touching any of
    the ``fixed`` (M, 4) spheres: the geometry of a vertical sweep, independent of the engine."""
    z_floor = world[:, 2] - (world[:, 2] - radii).min()
    for centre, z, radius in zip(world, z_floor, radii):
        h = np.hypot(*minimum_image(fixed[:, :2] - centre[:2]).T)
        reach = radius + fixed[:, 3]
        near = h < reach
        if np.any(fixed[near, 2] > z - np.sqrt(reach[near] ** 2 - h[near] ** 2)):
            return False
    return True


@pytest.fixture(scope="module")
def spiky_file() -> np.ndarray:
    return load("spiky3_seed1_N1000.txt.gz", 13)


@pytest.fixture(scope="module")
def spiky_particles() -> list[Particle]:
    return ParticleSource(spiky(3), (L, L), RandomStream(1)).draw_all(1000)


def test_spiky_particles_are_the_references(
    spiky_file: np.ndarray, spiky_particles: list[Particle]
) -> None:
    """Radii to the file's 15 digits, and every particle's rigid body to 1e-7."""
    radii = np.array([p.radii for p in spiky_particles])
    assert np.allclose(radii, spiky_file[:, :, 3], rtol=1e-12, atol=0)
    for reference, particle in zip(spiky_file, spiky_particles):
        ours = pair_distances(particle.world(0.0))
        assert np.abs(ours - pair_distances(reference[:, :3])).max() < 1e-7


def test_spiky_drop_positions_and_orientations(
    spiky_file: np.ndarray, spiky_particles: list[Particle]
) -> None:
    """A particle whose vertical fall meets nothing ends exactly as drawn, on the floor (this checks
    the drop position and the rotation convention); every other one must have been deflected."""
    straight = 0
    fixed = spiky_file.reshape(-1, 4)
    for k, (reference, particle) in enumerate(zip(spiky_file, spiky_particles)):
        world = particle.world(0.0)
        free = fell_straight(world, particle.radii, fixed[: 13 * k])
        drawn_xy = np.abs(minimum_image(reference[:, :2] - world[:, :2])).max() < 1e-8
        lift = reference[:, 2] - world[:, 2]
        rigid_z = np.ptp(lift) < 1e-8 and abs((reference[:, 2] - reference[:, 3]).min()) < 1e-8
        assert free == (drawn_xy and rigid_z), k
        straight += free
    assert straight >= 40  # 49 in this file; particle 0 falls on the empty floor
    assert fell_straight(spiky_particles[0].world(0.0), spiky_particles[0].radii, fixed[:0])


def test_spheres_drop_positions() -> None:
    reference = load("spheres_seed1_N1000.txt.gz", 1)[:, 0, :]
    particles = ParticleSource(sphere(), (L, L), RandomStream(1)).draw_all(1000)
    drop = np.array([p.centre[:2] for p in particles])
    assert all(np.array_equal(p.world(30.0), [[*p.centre[:2], 30.0]]) for p in particles)
    assert np.all(reference[:, 3] == 30.0)
    distance = np.hypot(*minimum_image(reference[:, :2] - drop).T)
    assert np.all(distance < 120.0)
    exact = distance < 1e-9
    assert exact.mean() > 0.5  # 57 % fall straight onto the floor in this file
    for k in range(len(reference)):
        free = fell_straight(np.array([[*drop[k], 30.0]]), np.array([30.0]), reference[:k])
        assert free == (exact[k] and reference[k, 2] == 30.0), k


def test_long_run_radii_and_bodies() -> None:
    """Δφ = 0.003, N = 4000, with three redrops: redropping keeps each particle's perturbation."""
    reference = load("spiky3_dphi0.003_seed1_N4000.txt.gz", 13)
    particles = ParticleSource(spiky(3), (L, L), RandomStream(1)).draw_all(4000)
    radii = np.array([p.radii for p in particles])
    assert np.allclose(radii, reference[:, :, 3], rtol=1e-12, atol=0)
    for k in (0, 1977, 3037, 3321, 3999):  # the redropped ones, and the ends
        ours = pair_distances(particles[k].world(0.0))
        assert np.abs(ours - pair_distances(reference[k, :, :3])).max() < 1e-7


def test_first_drop_puts_the_reference_point_at_the_drop_position() -> None:
    stream = RandomStream(21)
    draws = Draws(numpy_twin(stream))
    particle = ParticleSource(cube(3), (L, 2000.0), stream).draw()
    jitter = []
    for _ in range(26):
        dz, dy, dx = (0.006 * draws.s() for _ in range(3))
        jitter.append((dx, dy, dz))
        draws.u()
    ddx = L / 2 + L / 2 * draws.s()
    ddy = 1000.0 + 1000.0 * draws.s()
    rotation = draws.rotation()
    assert np.allclose(particle.rotation, rotation, rtol=0, atol=1e-14)
    first_sphere = particle.centre + particle.offsets[0]  # unrotated: the generation frame
    expected = [ddx + jitter[0][0], ddy + jitter[0][1]]
    assert np.allclose(first_sphere[:2], expected, rtol=0, atol=1e-10)
    assert particle.centre[2] == 0.0
    # the centre of the cube is about 60 (+ jitter) from the corner
    assert np.allclose(particle.centre[:2] - [ddx, ddy], 60.0, atol=0.01)
    assert np.allclose(particle.offsets.mean(axis=0), 0.0, atol=0.01)


def test_world() -> None:
    particle = ParticleSource(spiky(2), (L, L), RandomStream(2)).draw()
    world = particle.world(500.0)
    weights = particle.radii**3
    assert np.allclose(weights @ world / weights.sum(), particle.centre + [0, 0, 500.0], atol=1e-10)
    relative = (particle.offsets - particle.offsets[0]) @ particle.rotation.T
    assert np.allclose(world - world[0], relative)
    assert np.allclose(pair_distances(world), pair_distances(particle.offsets))


def test_redrop() -> None:
    stream = RandomStream(5)
    source = ParticleSource(spiky(3), (L, L), stream)
    original = source.draw_all(3)[1]
    draws = Draws(numpy_twin(stream))
    again = source.redrop(original)
    ddx = L / 2 + L / 2 * draws.s()
    ddy = L / 2 + L / 2 * draws.s()
    new_rotation = draws.rotation()
    assert np.array_equal(again.offsets, original.offsets)
    assert np.array_equal(again.radii, original.radii)
    assert np.allclose(again.centre, [ddx, ddy, 0.0], rtol=0, atol=1e-12)  # the cm goes there
    assert np.allclose(again.rotation, new_rotation @ original.rotation, rtol=0, atol=1e-14)
    twin = draws.mt.state["state"]
    assert np.array_equal(stream.state[:624], twin["key"]) and stream.state[624] == twin["pos"]


def test_sphere_particles_still_draw_position_and_rotation() -> None:
    stream = RandomStream(1)
    draws = Draws(legacy_stream(1))
    particles = ParticleSource(sphere(), (L, L), stream).draw_all(3)
    for particle in particles:
        ddx, ddy = L / 2 + L / 2 * draws.s(), L / 2 + L / 2 * draws.s()
        draws.rotation()
        assert np.allclose(particle.centre, [ddx, ddy, 0.0], rtol=0, atol=1e-12)
        assert np.array_equal(particle.offsets, [[0.0, 0.0, 0.0]])


def test_rotation_matches_independent_draws_and_is_proper() -> None:
    state = reference_state(9)
    draws = Draws(legacy_stream(9))
    for _ in range(200):
        rotation = random_rotation(state)
        assert np.allclose(rotation, draws.rotation(), rtol=0, atol=1e-14)
        assert np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-13)
        assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-13)


def test_rotation_is_isotropic() -> None:
    state = reference_state(17)
    rotations = np.array([random_rotation(state) for _ in range(20000)])
    for column in range(3):
        axis = rotations[:, :, column]
        assert np.all(np.abs(axis.mean(axis=0)) < 0.02)
        assert np.all(np.abs((axis**2).mean(axis=0) - 1 / 3) < 0.01)


def test_custom_drop_position() -> None:
    calls = []

    def along_a_line(stream: RandomStream, box: tuple[float, float]) -> tuple[float, float]:
        calls.append(box)
        return 100.0, box[1] + 250.0 * stream.uniform()  # beyond the cell: taken modulo Ly

    stream = RandomStream(3)
    u_expected = legacy_stream(3).random_raw(1)[0] / 2.0**32
    particle = ParticleSource(sphere(), (L, 2000.0), stream, along_a_line).draw()
    assert calls == [(L, 2000.0)]
    assert np.allclose(particle.centre, [100.0, 250.0 * u_expected, 0.0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("result", [(np.nan, 1.0), (1.0, np.inf), (1.0,), "ab", None])
def test_bad_drop_position(result: object) -> None:
    source = ParticleSource(sphere(), (L, L), RandomStream(1), lambda stream, box: result)
    with pytest.raises(ConfigError) as error:
        source.draw()
    assert error.value.parameter == "drop_position"


def test_bad_source_arguments() -> None:
    with pytest.raises(ConfigError) as error:
        ParticleSource(sphere(), (L, L), RandomStream(1), 5)  # type: ignore[arg-type]
    assert error.value.parameter == "drop_position"
    for box in [(0.0, L), (L, np.inf), (L,), "ab"]:
        with pytest.raises(ConfigError) as error:
            ParticleSource(sphere(), box, RandomStream(1))  # type: ignore[arg-type]
        assert error.value.parameter == "box"
