"""The app's shape choices: library shapes in the dropdown, mesh uploads (no server needed)."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from sdbd import ConfigError, Shape
from sdbd.app.settings import RunSettings
from sdbd.app.settings_form import PARTICLES
from sdbd.app.upload_files import convert_mesh, uploaded
from sdbd.mesh import mesh_available
from sdbd.shape_library import LIBRARY


def test_every_library_shape_is_in_the_dropdown_and_builds():
    assert set(LIBRARY) >= {"sphere", "spiky", "cube", "rod", "disc", "prolate", "oblate", "tetrapod", "helix", "dimer", "trimer"}
    assert PARTICLES[: len(LIBRARY)] == tuple(LIBRARY)
    for name in LIBRARY:
        config = RunSettings(particle=name, count="10", cell="1500").config()
        assert config.shape.name == name


def shape_from_upload(name: str, content: bytes) -> Shape:
    """The shape an uploaded mesh becomes with the default conversion (as the page converts it)."""
    with uploaded(name, content, "mesh.stl") as path:
        return convert_mesh(path).shape


@pytest.mark.skipif(not mesh_available(), reason="needs sdbd[mesh]")
def test_a_mesh_upload_becomes_a_cluster_and_a_bad_one_names_the_file():
    mesh = trimesh.creation.icosphere(subdivisions=3)
    mesh.apply_scale([60.0, 30.0, 30.0])
    data = io.BytesIO()
    mesh.export(data, file_type="stl")
    shape = shape_from_upload("grain.stl", data.getvalue())
    assert shape.name == "grain" and len(shape.radii) >= 2 and shape.jitter
    np.testing.assert_allclose(shape.centre_of_mass, 0)
    with pytest.raises(ConfigError) as error:
        shape_from_upload("broken.stl", b"solid x\nnot a facet\n")
    assert "broken.stl" in str(error.value) and "/tmp" not in str(error.value)


def test_colour_by_species():
    from sdbd.app.colours import UNKNOWN, Colouring, species_colours

    particle = np.array([0, 0, 1, 1, 2, -1])
    colours = species_colours(particle, np.array([0, 1, 0]))
    assert (colours[0] == colours[1]).all() and (colours[0] == colours[4]).all()
    assert not (colours[0] == colours[2]).all()
    assert (colours[5] == UNKNOWN).all()
    assert (species_colours(particle, None) == UNKNOWN).all()
    colouring = Colouring(mode="species", species=np.array([1, 0, 1]))
    np.testing.assert_array_equal(colouring.colours(np.zeros((6, 3)), np.ones(6), particle)[2], colours[0])


def test_pile_species_from_a_mixture_pile_file(tmp_path, monkeypatch):
    from sdbd.cli import main
    from sdbd.packing_files import pile_species

    monkeypatch.chdir(tmp_path)
    assert main(["deposit", "0.01", "1", "3", "1", "30", "1", "m", "--quiet", "--pile", "m.npz",
                 "--species", "sphere", "0.5", "--species", "dimer", "0.5"]) == 0
    species = pile_species(tmp_path / "m.npz")
    assert len(species) == 30 and set(species.tolist()) == {0, 1}
    assert pile_species(tmp_path / "positions" / "positionsm") is None


def _capsule_stl() -> bytes:
    """A low-resolution trimesh capsule (radius 30, 60 between the cap centres) as STL bytes."""
    mesh = trimesh.creation.capsule(height=60.0, radius=30.0, count=[8, 8])
    data = io.BytesIO()
    mesh.export(data, file_type="stl")
    return data.getvalue()


@pytest.mark.slow  # a mesh conversion in the app
@pytest.mark.skipif(not mesh_available(), reason="needs sdbd[mesh]")
def test_app_shows_an_uploaded_mesh_and_its_cluster_until_a_pile_starts(warm_numba):
    from sdbd.app.server import App

    from .test_app_server import click, upload

    app = App(RunSettings(count="5"), port=0, quiet=True, tick=0.05, start=False)
    try:
        scene = app.server.scene
        upload(app.gui.form.gui_upload, "capsule.stl", _capsule_stl())
        spheres = sum(1 for k in range(10_000) if scene.get_handle_by_name(f"/preview/sphere_{k}") is not None)
        assert app.gui.form.gui_particle.value == "mesh file" and spheres >= 1
        assert scene.get_handle_by_name("/preview/mesh") is not None
        assert all(scene.get_handle_by_name(f"/preview/sphere_{k}") is not None for k in range(spheres))
        message = app.gui.gui_message.content
        for words in ("capsule", f"spheres: {spheres}", "mesh volume", "cluster volume", "Dice coefficient",
                      "principal moments"):
            assert words in message, words
        click(app.gui.gui_start)
        assert app.pile.config.shape.name == "capsule" and len(app.pile.config.shape.radii) == spheres
        assert scene.get_handle_by_name("/preview/mesh") is None
        assert scene.get_handle_by_name("/preview/sphere_0") is None and app.preview.handles == []
    finally:
        app.close()


def test_a_cluster_upload_is_previewed_without_a_mesh():
    from sdbd.app.server import App

    from .test_app_server import upload

    app = App(RunSettings(count="5"), port=0, quiet=True, tick=0.05, start=False)
    try:
        upload(app.gui.form.gui_upload, "dimer.txt", b"0 0 0 30\n60 0 0 30\n")
        scene = app.server.scene
        assert scene.get_handle_by_name("/preview/sphere_1") is not None
        assert scene.get_handle_by_name("/preview/mesh") is None
        assert "Converted from the mesh" not in app.gui.gui_message.content
    finally:
        app.close()


def _colours_by_particle(app) -> dict[int, set]:
    """Colours the streamer sent, per particle."""
    colours = np.concatenate([chunk.handles[0].batched_colors for chunk in app.streamer._chunks])
    _, _, particle, _ = app.streamer.arrays()
    out: dict[int, set] = {}
    for p, c in zip(particle, colours):
        out.setdefault(int(p), set()).add(tuple(int(v) for v in c))
    return out


def test_the_live_app_colours_a_mixture_by_species_with_a_legend(warm_numba):
    from sdbd.app.colours import COLOUR_LABELS, UNKNOWN
    from sdbd.app.server import App
    from sdbd.app.worker import DONE

    from .waiting import wait_for

    settings = RunSettings(species=(("sphere", "0.5"), ("dimer", "0.5")), count="24", seed="3")
    app = App(settings, port=0, quiet=True, tick=0.05)
    try:
        wait_for(lambda: app.worker.status().state == DONE and app.pile.particles_shown == 24, timeout=120)
        app.gui.gui_colour.value = COLOUR_LABELS["species"]
        app.streamer.flush()
        drawn = app.worker.with_deposition(lambda d: np.array(d.species[:24]))
        assert set(drawn.tolist()) == {0, 1}
        colours = _colours_by_particle(app)
        assert all(len(c) == 1 for c in colours.values())
        by_species = {k: {next(iter(colours[p])) for p in range(24) if drawn[p] == k} for k in (0, 1)}
        assert len(by_species[0]) == 1 and len(by_species[1]) == 1 and by_species[0] != by_species[1]
        assert tuple(int(v) for v in UNKNOWN) not in by_species[0] | by_species[1]
        legend = app.gui.gui_legend.content
        assert "sphere" in legend and "dimer" in legend
    finally:
        app.close()


def test_an_opened_mixture_pile_file_is_coloured_by_its_species(tmp_path, monkeypatch, warm_numba):
    from sdbd.app.colours import COLOUR_LABELS
    from sdbd.app.server import App
    from sdbd.cli import main
    from sdbd.packing_files import pile_species

    from .test_app_server import upload

    monkeypatch.chdir(tmp_path)
    assert main(["deposit", "0.01", "1", "3", "1", "20", "1", "m", "--quiet", "--pile", "m.npz",
                 "--species", "sphere", "0.5", "--species", "dimer", "0.5"]) == 0
    species = pile_species(tmp_path / "m.npz")
    app = App(RunSettings(count="5"), port=0, quiet=True, tick=0.05, start=False)
    try:
        upload(app.gui.gui_open, "m.npz", (tmp_path / "m.npz").read_bytes())
        assert app.pile.opened is not None and app.pile.opened.name == "m.npz"
        app.gui.gui_colour.value = COLOUR_LABELS["species"]
        colours = _colours_by_particle(app)
        shown = {k: {next(iter(colours[p])) for p in range(len(species)) if species[p] == k} for k in (0, 1)}
        assert len(shown[0]) == 1 and len(shown[1]) == 1 and shown[0] != shown[1]
        legend = app.gui.gui_legend.content
        assert "sphere" in legend and "dimer" in legend
    finally:
        app.close()
    from sdbd.app.cli import build_parser, pile_from_args

    loaded = pile_from_args(build_parser().parse_args(["serve", "--load", str(tmp_path / "m.npz")]))
    np.testing.assert_array_equal(loaded.species, species)
    assert loaded.species_names == ("sphere", "dimer")


_HIDING = '''
import sys


import importlib.util

_find_spec = importlib.util.find_spec


class NotInstalled:
    """The modules of these packages cannot be found (importing them fails, importlib's
    find_spec says None), as before `pip install 'sdbd[mesh]'`."""

    def __init__(self, *packages):
        self.packages = packages
        importlib.util.find_spec = self.find_spec_of_importlib

    def hidden(self, name):
        return self in sys.meta_path and name.split(".")[0] in self.packages

    def find_spec(self, name, path=None, target=None):
        if self.hidden(name):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

    def find_spec_of_importlib(self, name, package=None):
        return None if self.hidden(name) else _find_spec(name, package)


def upload(name, content):
    import pathlib, tempfile
    from sdbd.app.upload_files import convert_mesh
    from sdbd import ConfigError
    path = pathlib.Path(tempfile.mkdtemp()) / name
    path.write_bytes(content)
    try:
        return f"converted: {len(convert_mesh(path).shape.radii)} spheres"
    except ConfigError as error:
        return f"refused: {error}"
'''


def _run_python(source: str) -> str:
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-c", source], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.mark.slow
@pytest.mark.skipif(not mesh_available(), reason="needs sdbd[mesh]")
def test_the_mesh_extra_installed_while_the_server_runs(tmp_path):
    """multisphere installed after the server started: the next upload works (its import is
    retried). SciPy installed too, after trimesh was imported (the server imports it at start):
    trimesh keeps a stand-in for SciPy, so the page says to restart, in those words."""
    stl = tmp_path / "capsule.stl"
    stl.write_bytes(_capsule_stl())
    later_multisphere = _run_python(_HIDING + f'''
hidden = NotInstalled("multisphere")
sys.meta_path.insert(0, hidden)
content = open({str(stl)!r}, "rb").read()
print(upload("capsule.stl", content))
sys.meta_path.remove(hidden)  # pip install 'sdbd[mesh]' (SciPy was there before)
print(upload("capsule.stl", content))
''')
    before, after = later_multisphere.strip().splitlines()
    assert before.startswith("refused") and "pip install 'sdbd[mesh]'" in before, before
    assert after.startswith("converted"), after
    later_scipy = _run_python(_HIDING + f'''
hidden = NotInstalled("multisphere", "scipy", "skimage")
sys.meta_path.insert(0, hidden)
import trimesh  # the server's, at its start
sys.meta_path.remove(hidden)  # pip install 'sdbd[mesh]' brings multisphere, SciPy, scikit-image
print(upload("capsule.stl", open({str(stl)!r}, "rb").read()))
''')
    assert "restart the server" in later_scipy and "installed while the server runs" in later_scipy, later_scipy
