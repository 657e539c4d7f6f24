"""Particle templates (spec §9.1): counts, generation order, jitter, validation."""

from __future__ import annotations

from itertools import product
from pathlib import Path

import numpy as np
import pytest

from sdbd.errors import ConfigError
from sdbd.random_stream import RandomStream, reference_state
from sdbd.shape_library import cube, sphere, spiky
from sdbd.shapes import Shape, generate


def legacy_raws(seed: int, count: int) -> np.ndarray:
    mt = np.random.MT19937()
    mt._legacy_seeding(seed)
    return mt.random_raw(count) / 2.0**32


def min_gap(centres: np.ndarray, radii: np.ndarray) -> float:
    delta = centres[:, None, :] - centres[None, :, :]
    gap = np.linalg.norm(delta, axis=-1) - (radii[:, None] + radii[None, :])
    return float(gap[np.triu_indices(len(radii), 1)].min())


def test_counts() -> None:
    assert len(sphere().radii) == 1
    assert len(spiky(3).radii) == 13
    assert len(cube(5).radii) == 98
    for n in range(1, 8):
        assert len(spiky(n).radii) == 6 * n - 5
    for n in range(2, 8):
        assert len(cube(n).radii) == n**3 - (n - 2) ** 3


def test_sphere() -> None:
    shape = sphere()
    assert shape.name == "sphere" and not shape.jitter
    assert np.array_equal(shape.centres, [[0.0, 0.0, 0.0]])
    assert shape.radii[0] == 30.0
    assert shape.extent == 30.0 and shape.max_radius == 30.0


def test_spiky_order() -> None:
    expected = [
        (0, 0, 0), (60, 0, 0), (120, 0, 0),
        (-60, 0, 0), (-120, 0, 0),
        (0, 60, 0), (0, 120, 0),
        (0, -60, 0), (0, -120, 0),
        (0, 0, 60), (0, 0, 120),
        (0, 0, -60), (0, 0, -120),
    ]  # fmt: skip
    shape = spiky(3)
    assert np.array_equal(shape.centres, np.array(expected, dtype=float))
    assert np.allclose(shape.radii, 29.994, rtol=0, atol=1e-13)
    assert shape.jitter and shape.name == "spiky"
    assert np.array_equal(spiky(1).centres, [[0.0, 0.0, 0.0]])


def test_cube_order() -> None:
    face_z = [(i, j) for i in range(3) for j in range(3)]
    expected = (
        [(i, j, 0) for i, j in face_z]
        + [(i, j, 2) for i, j in face_z]
        + [(0, 0, 1), (1, 0, 1), (2, 0, 1)]
        + [(0, 2, 1), (1, 2, 1), (2, 2, 1)]
        + [(0, 1, 1), (2, 1, 1)]
    )
    assert np.array_equal(cube(3).centres, 60.0 * np.array(expected))
    # n = 4: face y = 0 runs x index outer, inner z rows inner; face x = 0 inner y outer.
    cube4 = cube(4).centres / 60.0
    assert np.array_equal(cube4[32:40], [(i, 0, j) for i in range(4) for j in (1, 2)])
    assert np.array_equal(cube4[48:52], [(0, i, j) for i in (1, 2) for j in (1, 2)])


@pytest.mark.parametrize("n", [2, 4, 5])
def test_cube_is_the_hollow_shell(n: int) -> None:
    points = {tuple(p) for p in (cube(n).centres / 60.0).astype(int)}
    shell = {p for p in product(range(n), repeat=3) if any(c in (0, n - 1) for c in p)}
    assert points == shell and len(cube(n).centres) == len(shell)


def test_generate_draw_order_and_ranges() -> None:
    shape = spiky(2)
    state = reference_state(3)
    centres, radii = generate(shape, state)
    u = legacy_raws(3, 4 * 7).reshape(7, 4)  # per sphere: z, y, x shifts, then the radius
    s = 2.0 * u[:, :3] - 1.0
    shift = 0.006 * s[:, ::-1]
    assert np.allclose(centres, shape.centres + shift, rtol=0, atol=1e-13)
    assert np.allclose(radii, 29.994 - 0.006 * u[:, 3], rtol=0, atol=1e-13)
    assert state[624] == 28  # exactly 28 draws consumed


def test_sphere_makes_no_draws() -> None:
    state = reference_state(1)
    before = state.copy()
    centres, radii = generate(sphere(), state)
    assert np.array_equal(state, before)
    assert np.array_equal(centres, [[0.0, 0.0, 0.0]]) and radii[0] == 30.0


@pytest.mark.parametrize("shape", [spiky(3), cube(4)], ids=["spiky3", "cube4"])
def test_generated_particles_do_not_overlap(shape: Shape) -> None:
    stream = RandomStream(8)
    for _ in range(50):
        centres, radii = generate(shape, stream.state)
        assert np.all(np.abs(centres - shape.centres) <= 0.006)
        assert np.all((radii > 29.988) & (radii <= 29.994))
        assert min_gap(centres, radii) >= -1e-12
        cm = shape.centre_of_mass_of(centres, radii)
        assert (np.linalg.norm(centres - cm, axis=1) + radii).max() <= shape.extent


def test_custom_jitter_shrinks_template_radii() -> None:
    shape = Shape.custom([[0, 0, 0], [100, 0, 0]], [20.0, 40.0], jitter=True)
    state = reference_state(4)
    centres, radii = generate(shape, state)
    u = legacy_raws(4, 8).reshape(2, 4)[:, 3]
    assert np.allclose(radii, [20.0, 40.0] - 0.006 * u, rtol=0, atol=1e-13)


def test_custom_without_jitter_is_the_template() -> None:
    shape = Shape.custom([[0, 0, 0], [0, 0, 70]], [30.0, 35.0])
    state = reference_state(4)
    centres, radii = generate(shape, state)
    assert np.array_equal(centres, shape.centres) and np.array_equal(radii, [30.0, 35.0])
    assert state[624] == 624


def test_centre_of_mass() -> None:
    shape = Shape.custom([[0, 0, 0], [10, 0, 0]], [1.0, 2.0])
    assert np.allclose(shape.centre_of_mass_of(shape.centres, shape.radii), [80 / 9, 0, 0])
    explicit = Shape.custom([[0, 0, 0], [1, 0, 0]], [1.0, 1.0], centre_of_mass=[0.25, 0, 0])
    cm = explicit.centre_of_mass_of(explicit.centres, explicit.radii)
    assert np.array_equal(cm, [0.25, 0, 0])
    assert explicit.extent == pytest.approx(1.75)


def test_spiky_extent() -> None:
    assert spiky(3).extent == pytest.approx(120 + 29.994 + 2 * 3**0.5 * 0.006)
    assert spiky(3).max_radius == pytest.approx(29.994)


def test_shape_arrays_are_read_only() -> None:
    shape = spiky(2)
    with pytest.raises(ValueError):
        shape.centres[0, 0] = 1.0


def test_from_name() -> None:
    for code, name in [(0, "sphere"), (1, "spiky"), (2, "cube"), ("1", "spiky"), ("Cube", "cube")]:
        shape = Shape.from_name(code, 3)
        assert shape.name == name
    assert np.array_equal(Shape.from_name(1, 4).centres, spiky(4).centres)
    assert np.array_equal(Shape.from_name("cube", 3).centres, cube(3).centres)


@pytest.mark.parametrize(
    ("make", "parameter"),
    [
        (lambda: spiky(0), "n"),
        (lambda: spiky(2.0), "n"),
        (lambda: spiky(True), "n"),
        (lambda: cube(1), "n"),
        (lambda: Shape.from_name("spiky", -3), "n"),
        (lambda: Shape.from_name("blob", 3), "shape"),
        (lambda: Shape.from_name(3, 3), "particle"),
        (lambda: Shape.from_name("7", 3), "particle"),
        (lambda: Shape.from_name(-1, 3), "particle"),
        (lambda: Shape.custom(np.zeros((0, 3)), np.zeros(0)), "centres"),
        (lambda: Shape.custom([[0, 0, np.nan]], [1.0]), "centres"),
        (lambda: Shape.custom([[0, 0]], [1.0]), "centres"),
        (lambda: Shape.custom([[0, 0, 0]], [0.0]), "radii"),
        (lambda: Shape.custom([[0, 0, 0]], [np.inf]), "radii"),
        (lambda: Shape.custom([[0, 0, 0]], [1.0, 2.0]), "radii"),
        (lambda: Shape.custom([[0, 0, 0], [50, 0, 0]], [30.0, 30.0]), "centres"),
        (lambda: Shape.custom([[0, 0, 0], [60, 0, 0]], [30.0, 30.0], jitter=True), "centres"),
        (lambda: Shape.custom([[0, 0, 0]], [1.0], centre_of_mass=[0, 0]), "centre_of_mass"),
        (lambda: Shape.custom([[0, 0, 0]], [1.0], centre_of_mass=[0, 0, np.nan]), "centre_of_mass"),
    ],
)
def test_validation_names_the_parameter(make, parameter: str) -> None:
    with pytest.raises(ConfigError) as error:
        make()
    assert error.value.parameter == parameter


def test_touching_spheres_are_allowed() -> None:
    assert len(Shape.custom([[0, 0, 0], [60, 0, 0]], [30.0, 30.0]).radii) == 2
    # axis neighbours at the built-in gap survive the worst jitter (exact touching)
    assert Shape.custom([[0, 0, 0], [0, 60, 0]], [29.994, 29.994], jitter=True).jitter
    # overlapping spheres are fine with an explicit centre of mass
    lens = Shape.custom([[0, 0, 0], [10, 0, 0]], [30.0, 30.0], centre_of_mass=[5, 0, 0])
    assert len(lens.radii) == 2


def test_from_file(tmp_path: Path) -> None:
    path = tmp_path / "dumbbell.txt"
    path.write_text("# a dumbbell\n\n0 0 0 30\n  60 0 0 25   # second\n")
    shape = Shape.from_file(path)
    assert shape.name == "dumbbell" and not shape.jitter
    assert np.array_equal(shape.centres, [[0, 0, 0], [60, 0, 0]])
    assert np.array_equal(shape.radii, [30.0, 25.0])


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("0 0 0 30\n0 0 x 30\n", "line 2"),
        ("0 0 0 30\n\n0 0 30\n", "line 3"),
        ("0 0 0 -1\n", "line 1"),
        ("0 0 0 30 4\n", "line 1"),
        ("0 0 nan 30\n", "line 1"),
        ("# only a comment\n", "shape file"),
        ("0 0 0 30\n# gap\n0 0 50 30\n", "lines 1 and 3"),
    ],
)
def test_bad_file_names_file_and_line(tmp_path: Path, text: str, where: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        Shape.from_file(path)
    assert str(path) in error.value.parameter and where in error.value.parameter


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as error:
        Shape.from_file(tmp_path / "none.txt")
    assert error.value.parameter == "shape file"
