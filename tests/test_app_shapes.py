"""The app's shape choices: library shapes in the dropdown, mesh uploads (no server needed)."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from app.gui import BUILT_IN, SHAPES, Settings, _library_shape, config_from_settings, shape_from_upload
from engine.errors import ConfigError
from engine.mesh import mesh_available
from engine.shapes import Shape


def settings(shape: str) -> Settings:
    return Settings(shape=shape, n=3, dphi=0.01, seed=1, count=10, cell=1500.0, redrop=True)


def test_every_library_shape_is_in_the_dropdown_and_builds():
    assert set(BUILT_IN) >= {"sphere", "spiky", "cube", "rod", "disc", "prolate", "oblate", "tetrapod", "helix", "dimer", "trimer"}
    assert SHAPES[-1] == "custom"
    for name in BUILT_IN:
        config = config_from_settings(settings(name), None)
        assert config.shape.name == name


def test_library_shapes_with_other_parameters_are_kept_as_custom():
    assert _library_shape(Shape.from_name("rod")) and _library_shape(Shape.spiky(5))
    assert not _library_shape(Shape.from_name("rod:aspect=6"))
    assert not _library_shape(Shape.custom([[0, 0, 0]], [10.0], name="rod"))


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
    from app.scene import UNKNOWN, Colouring, species_colours

    particle = np.array([0, 0, 1, 1, 2, -1])
    colours = species_colours(particle, np.array([0, 1, 0]))
    assert (colours[0] == colours[1]).all() and (colours[0] == colours[4]).all()
    assert not (colours[0] == colours[2]).all()
    assert (colours[5] == UNKNOWN).all()
    assert (species_colours(particle, None) == UNKNOWN).all()
    colouring = Colouring(mode="species", species=np.array([1, 0, 1]))
    np.testing.assert_array_equal(colouring.colours(np.zeros((6, 3)), np.ones(6), particle)[2], colours[0])


def test_pile_species_from_a_mixture_pile_file(tmp_path, monkeypatch):
    from engine.cli import main
    from engine.packing_files import pile_species

    monkeypatch.chdir(tmp_path)
    assert main(["deposit", "0.01", "1", "3", "1", "30", "1", "m", "--quiet", "--pile", "m.npz",
                 "--species", "sphere", "0.5", "--species", "dimer", "0.5"]) == 0
    species = pile_species(tmp_path / "m.npz")
    assert len(species) == 30 and set(species.tolist()) == {0, 1}
    assert pile_species(tmp_path / "positions" / "positionsm") is None
