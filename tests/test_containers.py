"""Containers, rough floors and sources (issue 21): the value objects, their errors, and what the
engine does with them (walls hold every particle in, a rough floor makes particles roll, a
point source drops every particle on the one before)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdbd import Cell, Config, ConfigError, Deposition
from sdbd.container import Container
from sdbd.deposition import ContainerOverflow
from sdbd.drop_region import Source
from sdbd.floor import Floor
from sdbd.shape_library import cube, sphere, spiky


def min_distance(centres: np.ndarray, box=None) -> float:
    """Smallest centre distance of all pairs (brute force, minimum image when ``box``)."""
    d = centres[:, None, :] - centres[None, :, :]
    if box is not None:
        for axis in (0, 1):
            d[..., axis] -= box[axis] * np.rint(d[..., axis] / box[axis])
    dist = np.sqrt((d**2).sum(-1))
    dist[np.diag_indices(len(centres))] = np.inf
    return float(dist.min())


# ---- the value objects: text in, value out, errors naming the parameter ----

@pytest.mark.parametrize("text, value", [
    ("cylinder:diameter=1200", Container.cylinder(1200)),
    ("cylinder:diameter=600,wall_radius=20,height=900", Container.cylinder(600, wall_radius=20, height=900)),
    ("BOX:lx=600, ly=400", Container.box(600, 400)),
])
def test_container_text(text, value):
    assert Container.parse(text) == value
    assert Container.parse(value.text()) == value


@pytest.mark.parametrize("text, value", [
    ("flat", Floor()), ("rough", Floor.rough()), ("rough:radius=20,spacing=45", Floor.rough(20, 45)),
])
def test_floor_text(text, value):
    assert Floor.parse(text) == value
    assert Floor.parse(value.text()) == value


@pytest.mark.parametrize("text, value", [
    ("uniform", Source()),
    ("point:x=1500,y=1500", Source("point", x=1500, y=1500)),
    ("disc:x=10,y=20,radius=5", Source("disc", x=10, y=20, radius=5)),
    ("rect:x0=1,y0=2,x1=3,y1=4", Source("rect", x0=1, y0=2, x1=3, y1=4)),
    ("line:x0=1,y0=2,x1=3,y1=2", Source("line", x0=1, y0=2, x1=3, y1=2)),
])
def test_source_text(text, value):
    assert Source.parse(text) == value
    assert Source.parse(value.text()) == value


@pytest.mark.parametrize("keywords, parameter, words", [
    ({"container": "sphere:diameter=3"}, "container", "cylinder:diameter=..."),
    ({"container": "cylinder:radius=3"}, "container cylinder", "keys: diameter, wall_radius, height"),
    ({"container": "cylinder:diameter=abc"}, "container cylinder diameter", "a finite number"),
    ({"container": "cylinder:diameter=100,diameter=200"}, "container cylinder", "each key once"),
    ({"container": "box:lx=600"}, "container box", "box:lx=...,ly=..."),
    ({"container": "cylinder:diameter=-5"}, "container diameter", "a length in (0"),
    ({"container": "cylinder:diameter=2980"}, "container", "a container smaller than the cell"),
    ({"container": "cylinder:diameter=1200,wall_radius=0.01"}, "container wall_radius", "a radius in [0.03"),
    ({"container": "cylinder:diameter=1200,wall_radius=300"}, "container wall_radius", "gaps hold the particles back"),
    ({"container": "cylinder:diameter=200", "shape": spiky(3)}, "container", "an opening wider than the particle"),
    ({"floor": "rough:radius=30,spacing=40"}, "floor spacing", "at least the floor spheres' diameter 60"),
    ({"floor": "bumpy"}, "floor", "flat, rough"),
    ({"floor": "flat:radius=3"}, "floor flat", "keys: no keys"),
    ({"source": "point:x=1500"}, "source point", "point:x=...,y=..."),
    ({"source": "point:x=3500,y=10"}, "source", "a region inside the cell [0, 3000] x [0, 3000]"),
    ({"source": "disc:x=1500,y=1500,radius=0"}, "source radius", "a radius > 0"),
    ({"source": "disc:x=1500,y=1500,radius=580", "container": "cylinder:diameter=1200"}, "source",
     "a region inside the container cylinder:diameter=1200.0"),
    ({"source": "rect:x0=1,y0=1,x1=1,y1=1"}, "source rect", "two different corners"),
    ({"source": "point:x=1,y=1", "drop_position": lambda stream, box: (0, 0)}, "drop_position", "no drop_position with a source"),
    ({"container": 1200}, "container", "a Container or its text"),
])
def test_bad_input_names_the_parameter(keywords, parameter, words):
    keywords = {"shape": sphere(), "count": 10, **keywords}
    with pytest.raises(ConfigError) as raised:
        Config(**keywords)
    assert raised.value.parameter == parameter
    assert words in str(raised.value)


def test_defaults_are_the_original_run():
    """``floor=flat`` and ``source=uniform`` are the default run (one identity), and make the
    same pile bit for bit."""
    plain = Config(shape=sphere(), count=60, cell=Cell.square(600), seed=3)
    named = Config(shape=sphere(), count=60, cell=Cell.square(600), seed=3, floor="flat", source="uniform")
    assert named.floor is None and named.source is None
    a, b = Deposition(plain), Deposition(named)
    a.run(), b.run()
    assert np.array_equal(a.packing().centres, b.packing().centres)


# ---- walls ----

@pytest.mark.parametrize("container", [Container.cylinder(300), Container.cylinder(1000), Container.box(300, 500),
                                       Container.box(120, 120, wall_radius=20)])
def test_wall_layer_is_dense_and_touches_the_surface(container):
    radius = container.wall_radius or 30.0
    layer = container.layer(radius, 400.0)
    centres, radii = container.walls(layer, (3000.0, 3000.0))
    assert len(radii) == layer.count and np.all(radii == radius)
    assert layer.top >= 400.0 and radius <= centres[:, 2].min() <= 1.02 * radius
    assert layer.top >= (centres[:, 2] + radius).max()
    # no two wall spheres overlap, and neighbours along a ring touch (up to WALL_GAP, and the
    # raise of up to 0.02 r): the layer is dense
    assert 2 * radius <= min_distance(centres) <= 2 * radius * 1.02
    # no two neighbours at one height (the slot livelock, container.WALL_JITTER)
    ring = centres[: layer.per_ring, 2]
    assert np.all(np.abs(ring - np.roll(ring, 1)) > 0)
    # each wall sphere's surface touches the inner surface from outside
    d = centres[:, :2] - 1500.0
    if container.kind == "cylinder":
        assert np.allclose(np.hypot(d[:, 0], d[:, 1]), container.diameter / 2 + radius, rtol=0, atol=1e-9)
    else:
        a, b = container.half_widths()
        gap = np.hypot(np.maximum(np.abs(d[:, 0]) - (a - radius), 0), np.maximum(np.abs(d[:, 1]) - (b - radius), 0))
        assert np.allclose(gap, 2 * radius, atol=1e-9)  # the corner path of radius 2 r about the inset corner
    # every neighbour ring's spheres sit in the gaps of the one below: the passage is small
    assert 0 < layer.hole < 0.25 * radius


def sphere_radial_reach(packing, container: Container) -> np.ndarray:
    """How far each particle sphere reaches out from the axis: centre distance + radius (for a
    box: along x and y, the larger)."""
    deposited = packing.particle >= 0
    d = packing.centres[deposited, :2] - np.array(packing.box) / 2
    r = packing.radii[deposited]
    if container.kind == "cylinder":
        return np.hypot(d[:, 0], d[:, 1]) + r
    a, b = container.half_widths()
    return np.maximum(np.abs(d[:, 0]) + r - a, np.abs(d[:, 1]) + r - b)


@pytest.mark.slow
@pytest.mark.parametrize("shape, container, count", [
    (sphere(), Container.cylinder(300), 250),
    (spiky(3), Container.cylinder(800), 120),
    (cube(3), Container.box(500, 400), 80),
])
def test_no_particle_sphere_crosses_a_wall(shape, container, count):
    """Over many seeds, every sphere of every particle stays inside the surface through the
    wall spheres' centres (it may sink into the hollows of the layer, by less than a wall
    radius), no sphere overlaps another, and the walls reach above the pile."""
    for seed in range(1, 7):  # seed 5 of the cube case livelocked in a slot of a ring at one height
        config = Config(shape=shape, count=count, seed=seed, cell=Cell.square(1500), container=container)
        run = Deposition(config)
        run.run()
        packing = run.packing()
        r = config.surroundings.walls.radius
        reach = sphere_radial_reach(packing, container)
        limit = container.diameter / 2 + r if container.kind == "cylinder" else r
        assert reach.max() < limit, (seed, reach.max(), limit)
        assert run.pile.overlaps(config.tolerances.overlap) == (0, 0.0)
        top = float((packing.centres[:, 2] + packing.radii)[packing.particle >= 0].max())
        assert top < config.surroundings.walls.top


def test_drops_start_inside_the_container():
    """Uniform over the opening: every drawn centre of mass at least the extent inside."""
    config = Config(shape=spiky(3), count=400, cell=Cell.square(1500), container="cylinder:diameter=700")
    run = Deposition(config)
    centres = np.array([run.particles[i].centre[:2] for i in range(400)])
    rho = np.hypot(*(centres - 750).T)
    assert rho.max() <= 350 - config.extent
    assert rho.max() > 0.9 * (350 - config.extent)  # and spread over it, not bunched at the axis
    # uniform over the disc: half of the drops within 1/sqrt(2) of the radius
    assert 0.43 < np.mean(rho < (350 - config.extent) / math.sqrt(2)) < 0.57


def test_overflow_stops_the_run_with_what_settled():
    config = Config(shape=sphere(), count=200, cell=Cell.square(600), container="cylinder:diameter=200,height=300")
    run = Deposition(config)
    with pytest.raises(ContainerOverflow, match="larger height"):
        run.run()
    assert 0 < run.settled < 200
    top = float((run.pile.centres[:, 2] + run.pile.radii)[run.pile.particle >= 0].max())
    assert top < config.surroundings.walls.top


# ---- rough floor ----

def on_ground(packing) -> int:
    """Particles with a sphere touching the ground."""
    deposited = packing.particle >= 0
    low = packing.centres[deposited, 2] - packing.radii[deposited] < 1e-6
    return len(np.unique(packing.particle[deposited][low]))


def test_rough_floor_makes_particles_roll():
    """On a flat floor a sphere sticks where it first touches the ground; on a jammed layer of
    touching spheres of its own radius none can reach the ground, and they pile on the layer."""
    flat = Deposition(Config(shape=sphere(), count=300, seed=2, cell=Cell.square(900)))
    rough = Deposition(Config(shape=sphere(), count=300, seed=2, cell=Cell.square(900), floor="rough"))
    # the floor has its own stream: the particles are drawn the same
    assert np.array_equal(flat.particles[299].centre, rough.particles[299].centre)
    flat.run(), rough.run()
    layer = rough.fixed_counts["floor"]
    floor = rough.packing().centres[:layer]
    assert np.all(floor[:, 2] == 30.0)
    assert min_distance(floor, (900.0, 900.0)) >= 60.0
    assert layer > 0.5 * 900**2 / (math.pi * 30**2)  # jammed: above RSA's 0.547 coverage, less rounding
    assert on_ground(flat.packing()) > 100
    assert on_ground(rough.packing()) == 0
    assert rough.pile.overlaps(6e-7) == (0, 0.0)


def test_rough_floor_from_the_seed():
    make = lambda seed: Deposition(Config(shape=sphere(), count=1, seed=seed, cell=Cell.square(600), floor="rough:radius=20,spacing=50"))  # noqa: E731
    one, again, other = make(1), make(1), make(2)
    assert np.array_equal(one.pile.centres, again.pile.centres)
    assert not np.array_equal(one.pile.centres[:20], other.pile.centres[:20])
    assert np.all(one.pile.radii == 20.0) and min_distance(one.pile.centres, (600.0, 600.0)) >= 50.0


def test_rough_floor_in_a_container_stays_inside():
    run = Deposition(Config(shape=sphere(), count=1, cell=Cell.square(900), container="box:lx=400,ly=300", floor="rough"))
    walls, floor = run.fixed_counts["walls"], run.fixed_counts["floor"]
    centres = run.pile.centres[walls : walls + floor]
    assert np.all(np.abs(centres[:, 0] - 450) <= 200 - 30) and np.all(np.abs(centres[:, 1] - 450) <= 150 - 30)
    assert run.pile.overlaps(6e-7) == (0, 0.0)


# ---- sources ----

def test_point_source_apex_is_resolved_by_the_nudge():
    """A point source drops the second sphere exactly on the first one's apex: the rolling
    axis is undefined, the model nudges the fixed sphere by 6e-9 (eps * (xi1, xi2), two draws of
    the stream, spec §7.1), and the sphere rolls off away from the nudged centre, to the ground
    beside the first."""
    config = Config(shape=sphere(), count=2, seed=5, cell=Cell.square(600), source="point:x=300,y=300")
    run = Deposition(config)
    stream = run.stream.copy()
    xi = np.array([stream.symmetric(), stream.symmetric()])
    run.run()
    first, second = run.packing().centres
    assert np.array_equal(first, [300.0, 300.0, 30.0])
    offset = second - first
    assert offset[2] == pytest.approx(0.0, abs=1e-9)
    assert np.hypot(*offset[:2]) == pytest.approx(60.0, abs=1e-7)  # the event used the nudged centre: 6e-9 off
    assert np.allclose(offset[:2] / 60.0, -xi / np.hypot(*xi), atol=1e-6)
    assert run.stream.get_state().tobytes() == stream.get_state().tobytes()  # exactly the nudge's two draws


def test_small_disc_source_needs_no_nudge():
    """From a disc the second sphere lands off the apex and rolls away from the first along
    their offset; the stream is not drawn during the deposition."""
    config = Config(shape=sphere(), count=2, seed=5, cell=Cell.square(600), source="disc:x=300,y=300,radius=2")
    run = Deposition(config)
    before = run.stream.get_state()
    drop = run.particles[1].centre[:2]
    run.run()
    first, second = run.packing().centres
    assert np.hypot(*(first[:2] - 300)) <= 2.0
    direction = (drop - first[:2]) / np.hypot(*(drop - first[:2]))
    assert np.allclose((second - first)[:2] / 60.0, direction, atol=1e-9)
    assert np.array_equal(run.stream.get_state(), before)


@pytest.mark.parametrize("text, check", [
    ("rect:x0=100,y0=200,x1=400,y1=250", lambda p: (100 <= p[:, 0]).all() and (p[:, 0] <= 400).all()
     and (200 <= p[:, 1]).all() and (p[:, 1] <= 250).all() and np.ptp(p[:, 0]) > 250),
    ("line:x0=100,y0=200,x1=500,y1=400", lambda p: np.allclose(p[:, 1] - 200, (p[:, 0] - 100) / 2) and np.ptp(p[:, 0]) > 350),
    ("disc:x=300,y=300,radius=50", lambda p: (np.hypot(*(p - 300).T) <= 50).all() and np.hypot(*(p - 300).T).max() > 45),
])
def test_sources_place_the_centre_of_mass(text, check):
    """Every drawn centre of mass lies in the source's region, and the draws are those of the
    uniform drop (the particles' orientations are the original's)."""
    config = Config(shape=spiky(3), count=100, seed=4, cell=Cell.square(1200), source=text)
    run = Deposition(config)
    plain = Deposition(Config(shape=spiky(3), count=100, seed=4, cell=Cell.square(1200)))
    points = np.array([run.particles[i].centre[:2] for i in range(100)])
    assert check(points)
    assert np.array_equal(run.particles[99].rotation, plain.particles[99].rotation)
    assert np.array_equal(run.particles[99].offsets, plain.particles[99].offsets)
