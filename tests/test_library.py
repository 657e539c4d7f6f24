"""The shape library: geometry of each named shape, its centre of mass, names and specs."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from sdbd import shape_library as library
from sdbd.errors import ConfigError
from sdbd.random_stream import RandomStream
from sdbd.shape_library import LIBRARY
from sdbd.shapes import Shape, generate
from sdbd.voxels import union_properties

NEW = ("rod", "disc", "prolate", "oblate", "tetrapod", "helix", "dimer", "trimer")


#: spheres of each shape with its defaults (n = 3), as docs/shapes.md lists them
SPHERES = {"sphere": 1, "spiky": 6 * 3 - 5, "cube": 3**3 - 1**3, "rod": 5, "disc": 23, "prolate": 13, "oblate": 81,
           "tetrapod": 17, "helix": 27, "dimer": 2, "trimer": 3}


def test_every_library_name_builds_through_from_name():
    assert set(LIBRARY) == set(SPHERES)
    for name in LIBRARY:
        shape = Shape.from_name(name, 3)
        assert len(shape.radii) == SPHERES[name] and shape.name == name
    for alias, name in (("spherocylinder", "rod"), ("coin", "disc"), ("spiral", "helix"), ("1", "spiky")):
        assert Shape.from_name(alias, 3).name == name


def test_original_shapes_by_spec_equal_the_constructors():
    assert np.array_equal(Shape.from_name("spiky:n=5", 3).centres, library.spiky(5).centres)
    assert np.array_equal(Shape.from_name("cube", 4).centres, library.cube(4).centres)
    assert Shape.from_name("sphere").jitter is False


@pytest.mark.parametrize("name", NEW)
def test_centre_of_mass_is_the_unions(name):
    """The explicit centre of mass (by symmetry or sampled) is that of the union, sampled finer."""
    shape = Shape.from_name(name)
    cm = shape.centre_of_mass_of(shape.centres, shape.radii)
    sampled = union_properties(shape.centres, shape.radii, 400).centre_of_mass
    assert np.linalg.norm(cm - sampled) < 0.05


@pytest.mark.parametrize("name", NEW)
def test_jitter_is_small_and_moves_every_sphere(name):
    shape = Shape.from_name(name)
    assert shape.jitter and shape.jitter_size == pytest.approx(2e-4 * shape.radii.min())
    centres, radii = generate(shape, RandomStream(3).state)
    shift = np.abs(centres - shape.centres)
    assert (shift.max(axis=1) > 0).all() and shift.max() <= shape.jitter_size
    assert ((shape.radii - radii) >= 0).all() and (shape.radii - radii).max() <= shape.jitter_size


def test_rod_length_and_spacing():
    rod = library.rod(4.0)
    x = rod.centres[:, 0]
    assert x.max() - x.min() + 2 * rod.radii.max() == pytest.approx(240.0, abs=0.02)
    assert np.diff(np.sort(x)).max() <= 30.0 + 1e-9
    assert np.allclose(rod.centres[:, 1:], 0)


def test_disc_is_flat_round_and_as_wide_as_asked():
    disc = library.disc(3.0)
    rho = np.hypot(disc.centres[:, 0], disc.centres[:, 1])
    assert np.allclose(disc.centres[:, 2], 0)
    assert rho.max() + disc.radii.max() == pytest.approx(90.0, abs=0.01)


@pytest.mark.parametrize("aspect", [2.0, 3.0])
def test_prolate_spheres_lie_inside_the_spheroid_and_fill_it(aspect):
    shape = library.prolate(aspect)
    a, b = 30 * aspect, 30.0
    # sample each sphere's surface: every point inside the spheroid (inscribed spheres)
    directions = np.random.default_rng(1).normal(size=(400, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for c, r in zip(shape.centres, shape.radii):
        p = c + 0.9999 * r * directions
        assert ((p[:, 0] / a) ** 2 + (p[:, 1] ** 2 + p[:, 2] ** 2) / b**2 <= 1 + 1e-6).all()
    volume = 4 / 3 * math.pi * a * b * b
    error = union_properties(shape.centres, shape.radii, 240).volume / volume - 1
    assert -0.02 < error < 0


def test_oblate_fills_its_spheroid():
    shape = library.oblate(2.0)
    volume = 4 / 3 * math.pi * 60 * 60 * 30
    error = union_properties(shape.centres, shape.radii, 240).volume / volume - 1
    assert -0.04 < error < 0


def test_tetrapod_arms_along_tetrahedral_directions():
    shape = library.tetrapod(2.0)
    tips = shape.centres[np.argsort(-np.linalg.norm(shape.centres, axis=1))[:4]]
    assert np.linalg.norm(tips, axis=1) == pytest.approx(np.full(4, 120.0))
    cosines = (tips @ tips.T)[np.triu_indices(4, 1)] / 120.0**2
    np.testing.assert_allclose(cosines, -1 / 3, atol=1e-12)


def test_helix_turns_and_pitch():
    shape = library.helix(turns=2.0, radius=60.0, pitch=90.0)
    z = shape.centres[:, 2]
    assert z.max() - z.min() == pytest.approx(180.0)
    assert np.hypot(shape.centres[:, 0], shape.centres[:, 1]) == pytest.approx(np.full(len(z), 60.0))
    assert np.linalg.norm(np.diff(shape.centres, axis=0), axis=1).max() <= 30.0


def test_dimer_and_trimer_overlap_and_angle():
    dimer = library.dimer(0.25)
    assert np.linalg.norm(dimer.centres[1] - dimer.centres[0]) == pytest.approx(45.0)
    trimer = library.trimer(0.5, 90.0)
    bonds = trimer.centres[[0, 2]] - trimer.centres[1]
    assert np.linalg.norm(bonds, axis=1) == pytest.approx([30.0, 30.0])
    assert bonds[0] @ bonds[1] == pytest.approx(0.0, abs=1e-9)
    line = library.trimer(0.0)
    assert np.ptp(line.centres[:, 0]) == pytest.approx(120.0)


@pytest.mark.parametrize(
    "spec, parameter",
    [
        ("rod:aspect=0.5", "aspect"),
        ("rod:aspect=x", "aspect"),
        ("rod:length=3", "shape rod"),
        ("dimer:overlap=1", "overlap"),
        ("trimer:angle=0", "angle"),
        ("helix:pitch=-1", "pitch"),
        ("blob", "shape"),
        ("rod:aspect", "shape"),
        ("7", "particle"),
    ],
)
def test_bad_specs_name_the_parameter(spec, parameter):
    with pytest.raises(ConfigError) as error:
        Shape.from_name(spec)
    assert error.value.parameter == parameter


def test_every_constructor_takes_the_parameters_of_its_registry_entry():
    """The registry (the data the command's help and the app's fields are made from) and the
    functions agree: the same parameters, in order, with the same defaults."""
    for name, entry in LIBRARY.items():
        signature = inspect.signature(getattr(library, name)).parameters
        assert [(p.name, p.default) for p in signature.values()] == [(p.name, p.default) for p in entry.parameters]


@pytest.mark.parametrize("name", list(LIBRARY))
def test_constructors_allow_exactly_the_registry_ranges(name):
    """Each default is allowed; a value past either end of a parameter's range (or at an open
    end) is refused with the registry's text, naming the parameter."""
    entry, build = LIBRARY[name], getattr(library, name)
    for parameter in entry.parameters:
        assert parameter.check(parameter.default) == parameter.default
        outside = [parameter.low if parameter.open_low else parameter.low - 0.5]
        if math.isfinite(parameter.high):
            outside.append(parameter.high if parameter.open_high else parameter.high + 0.5)
        for value in outside:
            value = int(value - 0.5) if parameter.integer else value
            with pytest.raises(ConfigError) as error:
                build(**{parameter.name: value})
            assert (error.value.parameter, error.value.allowed) == (parameter.name, parameter.allowed)


@pytest.mark.parametrize(
    "call, parameter, allowed",
    [
        (lambda: library.spiky(0), "n", "a whole number >= 1 is allowed"),
        (lambda: library.cube(1), "n", "a whole number >= 2 is allowed"),
        (lambda: library.rod(spheres=-1), "spheres", "a whole number >= 0 (0: automatic)"),
        (lambda: library.rod(spheres=2.0), "spheres", "a whole number >= 0 (0: automatic)"),
        (lambda: library.rod(0.5), "aspect", "a number in [1, inf)"),
        (lambda: library.prolate(1.0), "aspect", "a number in (1, inf)"),
        (lambda: library.oblate(spacing=2.0), "spacing", "a number in [0.05, 2)"),
        (lambda: library.trimer(angle=180.5), "angle", "a number in (0, 180]"),
        (lambda: library.dimer(float("nan")), "overlap", "a finite number"),
        (lambda: library.helix(turns=True), "turns", "a finite number"),
    ],
)
def test_constructor_errors_say_what_is_allowed(call, parameter, allowed):
    with pytest.raises(ConfigError) as error:
        call()
    assert (error.value.parameter, error.value.allowed) == (parameter, allowed)


def test_closed_ends_of_the_ranges_are_allowed():
    assert library.trimer(angle=180.0).name == "trimer" and library.dimer(0.0).radii.size == 2
    assert library.rod(1.0, spheres=1).radii.size == 1 and len(library.cube(2).radii) == 8
