"""Size distributions and mixtures: the draws, their order in the stream, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from sdbd import shape_library as library
from sdbd.cli import main
from sdbd.config import Cell, Config
from sdbd.deposition import Deposition
from sdbd.errors import ConfigError
from sdbd.mixture import SizeDistribution, Species, SpeciesDraw, draw_species, parse_size, parse_species, species_table
from sdbd.random_stream import RandomStream
from sdbd.shapes import Shape, generate
from sdbd.source import ParticleSource, random_rotation

CELL = Cell.square(1500.0)


def draws(distribution: SizeDistribution, count: int = 20000, seed: int = 5) -> np.ndarray:
    stream = RandomStream(seed)
    return np.array([distribution.draw(stream) for _ in range(count)])


@pytest.mark.parametrize("kind", ["uniform", "normal", "lognormal"])
def test_mean_and_spread_of_the_factor(kind):
    factors = draws(SizeDistribution(kind, 1.0, 0.2))
    n = len(factors)
    assert abs(factors.mean() - 1.0) < 4 * 0.2 / math.sqrt(n)
    # the truncation at 4 spreads removes about 1e-4 of a normal's variance (more of a lognormal's)
    assert factors.std() == pytest.approx(0.2, rel=0.04)
    distribution = SizeDistribution(kind, 1.0, 0.2)
    assert factors.min() >= distribution.lower and factors.max() <= distribution.upper


def test_lognormal_is_skewed_and_positive():
    factors = draws(SizeDistribution("lognormal", 1.0, 0.5))
    assert (factors > 0).all()
    assert np.median(factors) < factors.mean()


def test_table_fractions(tmp_path):
    (tmp_path / "sizes.txt").write_text("# size fraction\n0.8 0.25\n1.0 0.5\n1.5 0.25\n")
    distribution = parse_size(f"table({tmp_path / 'sizes.txt'})")
    factors = draws(distribution)
    for size, fraction in ((0.8, 0.25), (1.0, 0.5), (1.5, 0.25)):
        share = np.mean(factors == size)
        assert abs(share - fraction) < 4 * math.sqrt(fraction * (1 - fraction) / len(factors))
    assert distribution.upper == 1.5


def test_one_species_without_a_size_makes_the_original_draws():
    plain = Deposition(Config(shape=library.spiky(3), count=20, seed=3))
    one = Deposition(Config(species=(Species(library.spiky(3), 1.0),), count=20, seed=3))
    for a, b in zip(plain.particles, one.particles):
        assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.rotation, b.rotation)
        assert np.array_equal(a.centre, b.centre)
    assert np.array_equal(plain.stream.state, one.stream.state)


def test_documented_draw_order():
    """Species (one uniform), size factor, then the original's jitter, drop x, y, rotation."""
    spiky, cube = library.spiky(3), library.cube(3)
    size = SizeDistribution("uniform", 1.0, 0.1)
    species = (Species(spiky, 0.3, size), Species(cube, 0.7))
    source = ParticleSource(spiky, CELL.box, RandomStream(11), species=species)
    drawn = source.draw_all(30)
    stream = RandomStream(11)
    for particle in drawn:
        index = 0 if stream.uniform() < 0.3 else 1
        assert particle.species == index
        factor = 1.0 + math.sqrt(3) * 0.1 * stream.symmetric() if index == 0 else 1.0
        shape = species[index].shape
        centres, radii = generate(shape, stream.state)
        cm = shape.centre_of_mass_of(centres, radii)
        np.testing.assert_allclose(particle.radii, factor * radii, rtol=1e-15)
        np.testing.assert_allclose(particle.offsets, factor * (centres - cm), rtol=0, atol=1e-12)
        x = CELL.lx / 2 + CELL.lx / 2 * stream.symmetric() + factor * cm[0]
        y = CELL.ly / 2 + CELL.ly / 2 * stream.symmetric() + factor * cm[1]
        np.testing.assert_allclose(particle.centre[:2], [x, y], rtol=1e-15)
        assert np.array_equal(particle.rotation, random_rotation(stream.state))


@njit
def _compiled_draws(table, state, species, factors):
    for i in range(len(species)):
        species[i], factors[i] = draw_species(table, state)


@pytest.mark.parametrize("size", [
    SizeDistribution("uniform", 1.3, 0.2), SizeDistribution("normal", 1.0, 0.3), SizeDistribution("lognormal", 1.0, 0.2),
    SizeDistribution("lognormal", 3.7, 2.5), SizeDistribution("table", sizes=(0.8, 1.0, 1.3), fractions=(0.25, 0.5, 0.25)),
])
def test_compiled_species_draws_are_the_python_draws_bit_for_bit(size):
    """`draw_species` (blocks of particles) makes the draws and the arithmetic of `SpeciesDraw`:
    the same species, the same factors to the last bit, the stream at the same place (normal and
    lognormal factors pass through log1p, cos and exp, and redraws outside the tails)."""
    species = (Species(library.sphere(), 0.3, size), Species(library.spiky(3), 0.2),
               Species(library.sphere(), 0.5, SizeDistribution("normal", 2.0, 0.7)))
    python, compiled = RandomStream(3), RandomStream(3)
    expected = [SpeciesDraw(species).draw(python) for _ in range(20000)]
    indices, factors = np.empty(20000, np.int64), np.empty(20000)
    _compiled_draws(species_table(species), compiled.state, indices, factors)
    assert indices.tolist() == [e[0] for e in expected] and set(indices.tolist()) == {0, 1, 2}
    assert np.array_equal(factors, [e[1] for e in expected])
    assert np.array_equal(python.state, compiled.state)


def test_same_seed_same_mixture_pile():
    config = Config(
        species=(Species(library.spiky(3), 0.5), Species(Shape.from_name("rod"), 0.5, SizeDistribution("normal", 1, 0.1))),
        count=40, seed=2, cell=CELL,
    )
    a, b = Deposition(config), Deposition(config)
    a.run(), b.run()
    assert np.array_equal(a.packing().centres, b.packing().centres)
    assert np.array_equal(a.species, b.species)


def test_grid_and_search_radius_follow_the_largest_particle():
    small, large = library.sphere(), library.spiky(3)
    config = Config(species=(Species(small, 0.5, SizeDistribution("uniform", 2.0, 0.2)), Species(large, 0.5)), cell=CELL)
    assert config.rmax == pytest.approx(30.0 * (2.0 + math.sqrt(3) * 0.2))
    assert config.extent == pytest.approx(max(large.extent, 30.0 * (2.0 + math.sqrt(3) * 0.2)))
    run = Deposition(config)
    assert run.pile.rmax == pytest.approx(config.rmax)


@pytest.mark.parametrize(
    "make, parameter",
    [
        (lambda: SizeDistribution("gamma", 1, 0.1), "size distribution"),
        (lambda: SizeDistribution("normal", 0.0, 0.1), "size mean"),
        (lambda: SizeDistribution("lognormal", -1.0, 0.1), "size mean"),
        (lambda: SizeDistribution("normal", 1.0, -0.1), "size spread"),
        (lambda: SizeDistribution("uniform", 1.0, 0.7), "size spread"),
        (lambda: SizeDistribution("table", sizes=(1.0, 2.0), fractions=(0.5, 0.4)), "size table"),
        (lambda: SizeDistribution("table", sizes=(0.0, 2.0), fractions=(0.5, 0.5)), "size table"),
        (lambda: parse_size("lognormal(1)"), "size distribution"),
        (lambda: parse_species("spiky:m=3", "0.5"), "shape spiky"),
        (lambda: parse_species("spikey", "0.5"), "shape"),
        (lambda: parse_species("spiky", "half"), "species fraction"),
        (lambda: Config(species=(Species(library.sphere(), 0.5), Species(library.spiky(3), 0.6)), cell=CELL), "species fractions"),
    ],
)
def test_bad_distributions_and_species(make, parameter):
    with pytest.raises(ConfigError) as error:
        make()
    assert error.value.parameter == parameter


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--size-distribution", "weibull(1,0.2)"], "size distribution"),
        (["--size-distribution", "normal(0,0.2)"], "size mean"),
        (["--size-distribution", "normal(-2,0.2)"], "size mean"),
        (["--species", "spiky:n=3", "0.5", "--species", "cube:n=3", "0.4"], "sum"),
        (["--species", "spiky:n=3", "0.5", "--species", "cub:n=3", "0.5"], "cub"),
        (["--species", "spiky:nn=3", "0.5", "--species", "cube:n=3", "0.5"], "nn"),
        (["--mesh", "nowhere.stl"], "nowhere.stl"),
        (["--size", "60"], "without --mesh"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, extra, word):
    monkeypatch.chdir(tmp_path)
    code = main(["deposit", "0.01", "1", "3", "1", "10", "1", "t", *extra])
    _, err = capsys.readouterr()
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err and word in lines[0], err


def test_cli_mixture_writes_species_into_the_pile_and_analyze_reports_them(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["deposit", "0.01", "4", "3", "1", "60", "1", "m", "--quiet", "--pile", "m.npz",
            "--species", "sphere:size=lognormal(1,0.2)", "0.5", "--species", "dimer", "0.5"]
    assert main(args) == 0
    assert main(["analyze", "m.npz", "--json", "--plots", "plots"]) == 0
    out, _ = capsys.readouterr()
    import json

    summary = json.loads(out.strip().splitlines()[-1])
    counts = [s["count"] for s in summary["species"]]
    assert sum(counts) == 60 and summary["overlaps"] == 0
    fractions = [s["volume_fraction"] for s in summary["species"]]
    assert sum(fractions) == pytest.approx(1.0)
    assert (tmp_path / "plots" / "segregation.png").stat().st_size > 1000
    composition = np.array(summary["segregation_composition"], dtype=float)
    filled = ~np.isnan(composition[:, 0])
    np.testing.assert_allclose(composition[filled].sum(axis=1), 1.0)


def test_mixture_checkpoint_resumes_to_the_same_pile(tmp_path):
    from sdbd.checkpoint import load_checkpoint, save_checkpoint

    config = Config(species=(Species(library.spiky(3), 0.5), Species(Shape.from_name("dimer"), 0.5)), count=40, seed=8, cell=CELL)
    whole = Deposition(config)
    whole.run()
    first = Deposition(config)
    first.run(17)
    save_checkpoint(tmp_path / "ck.npz", first, {"case": 1})
    resumed = Deposition(config)
    load_checkpoint(tmp_path / "ck.npz", resumed, {"case": 1})
    resumed.run()
    assert np.array_equal(resumed.packing().centres, whole.packing().centres)


@pytest.mark.parametrize("kind", ["lognormal", "normal", "uniform"])
@pytest.mark.parametrize("mean", [0.1, 3.0, 7.0, 0.05, 1.0])
@pytest.mark.parametrize("spread", [0.0, 1e-300])
def test_a_spread_of_zero_draws_the_mean(kind, mean, spread):
    """lognormal(0.1,0) drew exp(log(0.1)), which rounds off 0.1, outside the window [0.1, 0.1],
    for ever (found by the numbers family of tests/test_fuzz.py)."""
    from sdbd.random_stream import RandomStream

    size = SizeDistribution(kind, mean, spread)
    stream = RandomStream(1)
    assert [size.draw(stream) for _ in range(5)] == pytest.approx([mean] * 5, rel=1e-15)
