"""Sizes computed from the inputs and refused before anything is built (issue 18, class 1): the
spheres of a library shape from its parameters, the voxels of a mesh conversion from the mesh's
bounding box and the resolution, the cases of a sweep from its lists and ranges, and a sweep's
cases submitted to the cluster in bounded batches.

Each refusal is checked to allocate little (tracemalloc's peak, which numpy reports to), not timed.
"""

from __future__ import annotations

import math
import random
import tracemalloc

import numpy as np
import pytest

from sdbd import shape_library as library
from sdbd.cli import main
from sdbd.config import MAX_CLUSTER_SPHERES, MAX_MESH_VOXELS, MAX_SWEEP_CASES
from sdbd.errors import ConfigError
from sdbd.mesh import mesh_available
from sdbd.shape_library import LIBRARY, spheres_of
from sdbd.shapes import Shape

REFUSAL_BYTES = 2**20
"""What a refusal may allocate at most (tracemalloc's peak): a shape of 10 001 spheres holds
240 kB of centres alone, a refused one of 400 000 spheres built first 9.6 MB."""


def _peak(call) -> tuple[object, int]:
    """(what ``call`` raised or returned, the peak bytes it allocated)."""
    tracemalloc.start()
    try:
        try:
            outcome = call()
        except ConfigError as error:
            outcome = error
        return outcome, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _parameters(rng: random.Random, name: str) -> dict:
    """Random parameters of a library shape within its ranges, the size parameters over magnitudes
    from the defaults to far beyond the sphere limit."""
    values = {}
    for parameter in LIBRARY[name].parameters:
        if parameter.integer:
            values[parameter.name] = rng.choice([parameter.low, parameter.low + 1, rng.randint(int(parameter.low), 40)])
            if parameter.name in ("n", "spheres") and rng.random() < 0.3:
                values[parameter.name] = rng.choice([5000, 10_000, 10_001, 10**6, 10**40])
            continue
        low = parameter.low + (1e-3 if parameter.open_low else 0.0)
        high = min(parameter.high, 1e300)
        if rng.random() < 0.5 or not math.isfinite(parameter.high):
            value = low * 10 ** rng.uniform(0, 2.5) if low > 0 else 10 ** rng.uniform(-2, 2.5)
            if rng.random() < 0.15:
                value = rng.choice([1e3, 1e7, 1e300])
        else:
            value = rng.uniform(low, high)
        values[parameter.name] = min(max(value, low), high - 1e-9 if parameter.open_high else high)
    return values


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_the_spheres_of_a_library_shape_follow_from_its_parameters(name):
    """For seeded parameters of every library shape: the count `spheres_of` gives without building
    is the built shape's when it is within the limit, and the constructor refuses it, naming the
    shape and the limit, without allocating, when it is beyond."""
    rng = random.Random(f"sizes-{name}")
    built = refused = 0
    for _ in range(40 if name not in ("sphere", "dimer") else 3):
        parameters = _parameters(rng, name)
        constructor = getattr(library, name)
        counted = spheres_of(name, **parameters)
        if counted <= MAX_CLUSTER_SPHERES:
            try:
                shape = constructor(**parameters)
            except ConfigError as error:  # a rod of one sphere with aspect > 1, a helix coiled into itself
                assert error.parameter in ("spheres", "centres", "radii"), error
                continue
            assert len(shape.radii) == counted, parameters
            built += 1
        else:
            outcome, peak = _peak(lambda: constructor(**parameters))
            assert isinstance(outcome, ConfigError), parameters
            assert outcome.parameter == f"shape {name}" and f"at most {MAX_CLUSTER_SPHERES} spheres" in outcome.allowed
            assert peak < REFUSAL_BYTES, (parameters, peak)
            refused += 1
    if name not in ("sphere", "dimer", "trimer"):
        assert built >= 3 and refused >= 3, (built, refused)  # the draws reach both sides of the limit


@pytest.mark.parametrize("spec", ["oblate:aspect=1e3", "oblate:aspect=60", "helix:turns=1e7", "rod:aspect=1e300",
                                  "prolate:aspect=1e300", "disc:aspect=1e200", "tetrapod:arm=1e300",
                                  "helix:radius=1e300", "rod:aspect=2,spheres=100000", "spiky:n=1000000",
                                  "cube:n=100000000000000000000"])
def test_a_shape_beyond_the_limit_is_refused_before_it_is_built(spec):
    outcome, peak = _peak(lambda: Shape.from_name(spec))
    assert isinstance(outcome, ConfigError) and f"at most {MAX_CLUSTER_SPHERES} spheres" in outcome.allowed, outcome
    assert peak < REFUSAL_BYTES, peak


FACES = {
    "deposit": lambda spec: ["deposit", "0.01", "1", "3", spec, "3", "1", "t", "--quiet"],
    "species": lambda spec: ["deposit", "0.01", "1", "3", "1", "3", "1", "t", "--species", spec, "1", "--quiet"],
    "shape": lambda spec: ["shape", spec, "--out", "c.txt"],
    "sweep": lambda spec: ["sweep", "s.toml", "--out", "o"],
}


@pytest.mark.parametrize("face", sorted(FACES))
@pytest.mark.parametrize("spec", ["oblate:aspect=1e3", "helix:turns=1e7", "rod:aspect=1e300"])
def test_every_face_refuses_a_shape_beyond_the_limit(face, spec, tmp_path, monkeypatch, capsys, tools):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(f'[grid]\nshape = "{spec}"\ncount = 2\n')
    outcome, peak = _peak(lambda: main(FACES[face](spec)))
    assert outcome == 2
    tools.assert_clean_error(capsys.readouterr().err, "spheres per particle", f"at most {MAX_CLUSTER_SPHERES}")
    assert peak < 20 * REFUSAL_BYTES, peak  # the command's own start (argument parsing, the input file)
    assert not (tmp_path / "c.txt").exists() and not (tmp_path / "o").exists()


# ---- mesh conversion: the voxels from the bounding box and the resolution -------------------------


@pytest.mark.parametrize("extents, resolution", [((1, 1, 1), 10), ((1, 2, 3), 7), ((1, 1, 20), 5), ((3, 1, 2.5), 12), ((1, 1, 1), 60), ((2, 1, 7), 33)])
def test_the_voxel_count_is_that_of_trimesh_s_voxelisation(extents, resolution):
    """`grid_voxels` against the grid trimesh makes (multisphere voxelises with
    ``mesh.voxelized(min(extents) / resolution).fill()`` and pads 2 voxels a side)."""
    trimesh = pytest.importorskip("trimesh")
    from sdbd.mesh import PADDING, grid_voxels

    box = trimesh.creation.box(extents)
    shape = box.voxelized(min(box.extents) / resolution).fill().matrix.shape
    made = math.prod(n + 2 * PADDING for n in shape)
    assert made <= grid_voxels(box.extents, resolution), (shape, grid_voxels(box.extents, resolution))
    pitch = min(box.extents) / resolution
    assert all(math.ceil(e / pitch) - 1 <= n <= math.ceil(e / pitch) + 2 for e, n in zip(box.extents, shape)), shape


@pytest.mark.parametrize("extents, options", [((1, 1, 1), ["--resolution", "1500"]), ((1, 1, 1e5), []),
                                              ((60, 60, 3600), ["--resolution", "200"])])
def test_a_conversion_beyond_the_voxel_budget_is_refused_before_voxelising(extents, options, tmp_path, monkeypatch,
                                                                           capsys, tools):
    trimesh = pytest.importorskip("trimesh")
    if not mesh_available():
        pytest.skip("the optional multisphere package is not installed")
    monkeypatch.chdir(tmp_path)
    trimesh.creation.box(extents).export(tmp_path / "m.stl")
    for argv in (["shape", "m.stl", *options, "--out", "c.txt"],
                 ["deposit", "0.01", "1", "3", "1", "3", "1", "t", "--mesh", "m.stl", *options, "--quiet"]):
        outcome, peak = _peak(lambda: main(argv))
        assert outcome == 2
        line = tools.assert_clean_error(capsys.readouterr().err, "resolution", f"at most {MAX_MESH_VOXELS} voxels")
        assert "for this mesh" in line
        assert peak < 20 * REFUSAL_BYTES, peak


def test_the_app_s_upload_is_held_to_the_same_budget(tmp_path):
    """The page's upload calls `sdbd.mesh.convert` with the defaults: a 60 x 60 x 3600 rod (684
    bytes of STL) is refused before it is voxelised."""
    trimesh = pytest.importorskip("trimesh")
    if not mesh_available():
        pytest.skip("the optional multisphere package is not installed")
    from sdbd.mesh import convert

    trimesh.creation.box((60, 60, 3600)).export(tmp_path / "rod.stl")
    outcome, peak = _peak(lambda: convert(tmp_path / "rod.stl"))
    assert isinstance(outcome, ConfigError) and outcome.parameter == "resolution", outcome
    assert peak < 20 * REFUSAL_BYTES, peak


# ---- sweeps: the cases counted before any is made, submitted in bounded batches -----------------


@pytest.mark.parametrize("lines, named", [
    ("seed = {first = 0, last = 999999}", "at most 10000 values"),
    ("dphi = {first = 0.01, last = 0.1, num = 100000000}", "at most 10000 values"),
    ("n = {first = -1e308, last = 1e308, step = 1e-300}", "at most 10000 values"),
    ("seed = {first = 0, last = 99}\ndphi = {first = 0.01, last = 0.1, num = 200}", "20000 cases"),
    ("seed = {first = 1, last = 5000}\n[[cases]]\nshape = \"spiky\"\nseed = {first = 1, last = 5001}", "10001 cases in all"),
    ("seed = [" + ",".join(map(str, range(200))) + "]\nn = [" + ",".join(map(str, range(1, 52))) + "]", "10200 cases"),
])
def test_a_sweep_of_too_many_cases_is_refused_before_any_case_is_made(lines, named, tmp_path, monkeypatch):
    from sdbd.sweep import spec as sweep_spec
    from sdbd.sweep.spec import load_spec

    made = []
    real = sweep_spec.case_of
    monkeypatch.setattr(sweep_spec, "case_of", lambda *args: made.append(1) or real(*args))
    (tmp_path / "s.toml").write_text(f'[grid]\nshape = "sphere"\ncount = 2\n{lines}\n')
    outcome, peak = _peak(lambda: load_spec(tmp_path / "s.toml"))
    assert isinstance(outcome, ConfigError), outcome
    assert named in f"{outcome.value} {outcome.allowed}" and str(MAX_SWEEP_CASES) in outcome.allowed, outcome
    assert not made and peak < 5 * REFUSAL_BYTES, (len(made), peak)


def test_a_sweep_at_the_limit_is_expanded(tmp_path):
    from sdbd.sweep.spec import load_spec

    (tmp_path / "s.toml").write_text('[grid]\nshape = "sphere"\ncount = 2\nseed = {first = 1, last = 100}\n'
                                     'dphi = {first = 0.01, last = 0.1, num = 100}\n')
    cases = load_spec(tmp_path / "s.toml")
    assert len(cases) == MAX_SWEEP_CASES == 100 * 100
    assert {case.config.seed for case in cases} == set(range(1, 101))


@pytest.mark.slow
def test_the_cases_are_submitted_in_bounded_batches(tmp_path, monkeypatch, warm_numba):
    """With `SUBMITTED_AHEAD` = 2, at most 2 cases are on the cluster, besides the one just back,
    whenever one is submitted (before, all 7 were submitted at once); every case is done."""
    from distributed import Client, LocalCluster

    from sdbd.sweep import runner

    monkeypatch.setattr(runner, "SUBMITTED_AHEAD", 2)
    written = []
    real_write = runner.write_case
    monkeypatch.setattr(runner, "write_case", lambda *args: written.append(1) or real_write(*args))
    spec = {"grid": {"shape": "sphere", "count": 2, "seed": {"first": 1, "last": 7}}}
    ahead = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        real_submit = client.submit

        def submit(*args, **kwargs):
            future = real_submit(*args, **kwargs)
            ahead.append(len(submitted) + 1 - len(written))
            submitted.append(future)
            return future

        submitted: list = []
        client.submit = submit
        table = runner.run_sweep(spec, tmp_path / "out", client=client, progress=False, echo=lambda text: None)
    assert len(submitted) == 7 and (table["status"] == "done").all()
    assert max(ahead) <= 3, ahead
