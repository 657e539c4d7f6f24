"""The run settings: one model for the page, ``sdbd serve``/``screenshot`` and ``sdbd deposit``.

Every option of ``sdbd deposit`` (but its output files) reaches ``serve``, ``screenshot`` and
the page; a pile started in the page is, byte for byte, the positions file of ``sdbd deposit``
with the same options (written here by hand, not by the code under test).
"""

from __future__ import annotations

import pytest

from sdbd import ConfigError
from sdbd.app.cli import build_parser, settings_from_args
from sdbd.app.settings import (
    DEPOSIT_ONLY,
    OPTIONS,
    RunSettings,
    deposit_actions,
    settings_metadata,
    settings_of_pile,
)
from sdbd.app.settings_form import OPTION_FIELDS
from sdbd.packing_files import load_pile, write_positions

from .waiting import wait_for


def test_every_deposit_option_reaches_serve_screenshot_and_the_page():
    actions = deposit_actions()
    pile_options = {dest for dest, action in actions.items()
                    if dest != "tag" and not set(action.option_strings) & set(DEPOSIT_ONLY)}
    assert pile_options == {option.name for option in OPTIONS}  # a new deposit option needs a line in OPTIONS
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for command in ("serve", "screenshot"):
        flags = {flag for action in commands[command]._actions for flag in action.option_strings}
        for option in OPTIONS:
            expected = "--no-redrop" if option.name == "redrop" else option.serve
            assert expected in flags, (command, option)
            action = actions[option.name]
            if action.option_strings:  # deposit's own help text, copied
                copied = next(a for a in commands[command]._actions if option.serve in a.option_strings)
                assert copied.help == action.help
    for option in OPTIONS:  # the page has a field for each
        assert option.widget is not None or option.name in OPTION_FIELDS, option


def test_serve_options_are_deposit_options():
    args = build_parser().parse_args([
        "serve", "--shape", "rod:aspect=4", "--count", "30", "--seed", "5", "--dphi", "0.02",
        "--size-distribution", "lognormal(1,0.2)", "--rng", "numpy", "--cell", "1500", "--no-redrop"])
    settings = settings_from_args(args)
    assert settings == RunSettings(particle="rod:aspect=4", count="30", seed="5", dphi="0.02",
                                   size_distribution="lognormal(1,0.2)", rng="numpy", cell="1500", redrop="0")
    config = settings.config()
    assert (config.shape.name, config.count, config.seed, config.redrop, config.cell.lx) == ("rod", 30, 5, False, 1500.0)
    assert len(config.shape.radii) == 7  # aspect 4: 7 spheres of the rod
    mixture = settings_from_args(build_parser().parse_args(
        ["screenshot", "--out", "x.png", "--species", "spiky:n=3", "0.5", "--species", "cube:n=2", "0.5"]))
    assert mixture.species == (("spiky:n=3", "0.5"), ("cube:n=2", "0.5"))
    with pytest.raises(ConfigError, match="species fractions"):
        settings_from_args(build_parser().parse_args(
            ["serve", "--species", "spiky", "0.5", "--species", "cube", "0.4"]))
    with pytest.raises(ConfigError, match="aspect"):
        RunSettings(particle="rod:aspect=0.5").config()


def test_a_pile_file_keeps_the_settings_that_differ_from_the_defaults():
    settings = RunSettings(particle="helix:turns=3", count="50", seed="9", size_distribution="normal(1,0.1)")
    metadata = settings_metadata(settings)
    assert metadata == {"particle": "helix:turns=3", "count": "50", "seed": "9", "size_distribution": "normal(1,0.1)"}
    assert settings_of_pile({"settings": metadata, "count": 50}, 50) == settings
    # a pile file of sdbd deposit --pile, or of the page before it kept its settings
    old = settings_of_pile({"shape": "cube", "spheres_per_particle": 8, "dphi": 0.02, "seed": 3, "count": 12}, 12)
    assert (old.particle, old.n, old.dphi, old.seed, old.count) == ("cube", "2", "0.02", "3", "12")
    assert settings_of_pile({}, 10) is None


def test_the_equivalent_command_line():
    settings = RunSettings(particle="trimer:angle=90", count="200", seed="4",
                           species=(), size_distribution="uniform(1,0.1)")
    assert settings.deposit_command() == ("sdbd deposit 0.01 4 3 trimer:angle=90 200 1 page "
                                          "--size-distribution 'uniform(1,0.1)'")
    # the command runs as shown: the shell's words are deposit's arguments
    import shlex

    from sdbd.app.cli import build_parser

    args = build_parser().parse_args(shlex.split(settings.deposit_command())[1:])
    assert (args.size_distribution, args.particle, args.count) == ("uniform(1,0.1)", "trimer:angle=90", "200")
    walled = RunSettings(count="20", container="cylinder:diameter=1200", floor="rough", source="disc:x=1500,y=1500,radius=100")
    assert walled.deposit_command() == ("sdbd deposit 0.01 1 3 spiky 20 1 page --container cylinder:diameter=1200 "
                                        "--floor rough --source disc:x=1500,y=1500,radius=100")
    args = build_parser().parse_args(shlex.split(walled.deposit_command())[1:])
    assert (args.container, args.floor, args.source) == ("cylinder:diameter=1200", "rough", "disc:x=1500,y=1500,radius=100")


# ---- the page against sdbd deposit ------------------------------------------------------------


def _click(button) -> None:
    button.value = True


@pytest.mark.slow
@pytest.mark.parametrize("case", ["library shape with parameters", "mixture", "size distribution",
                                  "cylinder on a rough floor", "disc source"])
def test_a_pile_started_in_the_page_is_the_deposit_pile_byte_for_byte(case, tmp_path, monkeypatch, tools, warm_numba):
    """The page's fields set by hand, *Start new pile* clicked; the pile downloaded from the page
    written as a positions file equals, byte for byte, the positions file of the deposit command
    written here by hand."""
    from sdbd.app.server import App

    monkeypatch.chdir(tmp_path)  # no input file: the 3000 x 3000 cell on both sides
    deposit = {
        "library shape with parameters": ["0.02", "5", "3", "rod:aspect=4,spheres=5", "40", "1", "t"],
        "mixture": ["0.01", "3", "3", "1", "40", "1", "t", "--species", "spiky:n=2", "0.6",
                    "--species", "cube:n=2,size=normal(1,0.05)", "0.4"],
        "size distribution": ["0.01", "8", "3", "0", "60", "0", "t", "--size-distribution", "lognormal(1,0.2)"],
        "cylinder on a rough floor": ["0.01", "4", "2", "1", "30", "1", "t", "--container", "cylinder:diameter=900",
                                      "--floor", "rough:radius=20"],
        "disc source": ["0.01", "6", "2", "1", "40", "1", "t", "--source", "disc:x=1500,y=1400,radius=200"],
    }[case]
    app = App(RunSettings(count="5"), port=0, quiet=True, tick=0.05, analysis_interval=60.0, start=False)
    try:
        form = app.gui.form
        if case == "library shape with parameters":
            form.gui_particle.value = "rod"
            form.gui_parameters[("rod", "aspect")].value = 4.0
            form.gui_parameters[("rod", "spheres")].value = 5
            form.gui_dphi.value, form.gui_seed.value, form.gui_count.value = 0.02, 5, 40
        elif case == "mixture":
            form.gui_particle.value = "mixture"
            first, second = form.rows[:2]
            first.shape.value, first.parameters.value, first.fraction.value = "spiky", "n=2", 0.6
            second.shape.value, second.parameters.value, second.fraction.value = "cube", "n=2", 0.4
            second.size.value = "normal(1,0.05)"
            form.gui_seed.value, form.gui_count.value = 3, 40
        elif case == "cylinder on a rough floor":
            container, container_numbers = form.gui_surroundings["container"]
            floor, floor_numbers = form.gui_surroundings["floor"]
            container.value = "cylinder"
            container_numbers["diameter"].value = 900.0
            floor.value = "rough"
            floor_numbers["radius"].value = 20.0
            form.gui_parameters[("spiky", "n")].value = 2
            form.gui_seed.value, form.gui_count.value = 4, 30
        elif case == "disc source":
            source, numbers = form.gui_surroundings["source"]
            source.value = "disc"
            numbers["x"].value, numbers["y"].value, numbers["radius"].value = 1500.0, 1400.0, 200.0
            form.gui_parameters[("spiky", "n")].value = 2
            form.gui_seed.value, form.gui_count.value = 6, 40
        else:
            form.gui_particle.value = "sphere"
            form.gui_size_kind.value = "lognormal"
            form.gui_size_mean.value, form.gui_size_spread.value = 1.0, 0.2
            form.gui_seed.value, form.gui_count.value, form.gui_redrop.value = 8, 60, False
        _click(app.gui.gui_start)
        assert "Not started" not in app.gui.gui_message.content, app.gui.gui_message.content
        wait_for(lambda: app.worker.status().state == "done", timeout=300)
        pile_file = tmp_path / "page.npz"
        pile_file.write_bytes(app.exports.pile_file(None))
        command = form.gui_command.content
    finally:
        app.close()
    packing, _ = load_pile(pile_file)
    write_positions(tmp_path / "page.txt", packing)
    result = tools.run(["deposit", *deposit, "--quiet"], tmp_path)
    assert result.returncode == 0, result.stderr
    ours = (tmp_path / "page.txt").read_bytes()
    theirs = (tmp_path / "positions" / "positionst").read_bytes()
    assert len(ours) > 1000 and ours == theirs
    # the page said which command makes the same pile
    assert command.count("sdbd deposit") == 1
    if case == "library shape with parameters":
        assert "sdbd deposit 0.02 5 3 rod:aspect=4,spheres=5 40 1 page" in command
    if case == "cylinder on a rough floor":
        assert "sdbd deposit 0.01 4 2 spiky 30 1 page --container cylinder:diameter=900 --floor rough:radius=20" in command
        assert load_pile(pile_file)[1]["fixed"] == packing.n_spheres - 30 * 7  # the walls and the floor
    if case == "disc source":
        assert "--source disc:x=1500,y=1400,radius=200" in command


@pytest.mark.slow
def test_a_bad_container_floor_or_source_in_the_page_gets_the_deposit_error(tmp_path, monkeypatch, tools, warm_numba):
    """A container wider than the cell, a floor spacing below a diameter, a disc outside the cell:
    the page does not start and says what ``sdbd deposit`` with the same option says."""
    from sdbd.app.server import App

    monkeypatch.chdir(tmp_path)
    app = App(RunSettings(count="5"), port=0, quiet=True, tick=0.05, analysis_interval=60.0, start=False)
    cases = [("container", "cylinder", {"diameter": 4000.0}, ["--container", "cylinder:diameter=4000"]),
             ("floor", "rough", {"spacing": 30.0}, ["--floor", "rough:spacing=30"]),
             ("source", "disc", {"x": 3500.0, "y": 1500.0, "radius": 100.0}, ["--source", "disc:x=3500,y=1500,radius=100"])]
    try:
        form = app.gui.form
        for option, kind, numbers, flags in cases:
            chosen, fields = form.gui_surroundings[option]
            chosen.value = kind
            for key, value in numbers.items():
                fields[key].value = value
            _click(app.gui.gui_start)
            said = app.gui.gui_message.content
            result = tools.run(["deposit", "0.01", "1", "3", "1", "5", "1", "t", *flags, "--quiet"], tmp_path)
            assert result.returncode == 2
            (line,) = result.stderr.strip().splitlines()
            assert said.endswith("Not started: " + line.removeprefix("sdbd deposit: error: ")), (said, line)
            chosen.value = chosen.options[0]  # back to none, flat, uniform
    finally:
        app.close()


def test_the_help_and_every_help_text_list_the_registry_shapes():
    """The in-app help and ``--help`` of deposit, serve and screenshot name every library shape
    (and the in-app help every parameter), from the registry."""
    import re

    from sdbd.app.gui import help_markdown
    from sdbd.shape_library import LIBRARY

    text = help_markdown()
    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    helps = {name: re.sub(r"\s+", " ", commands[name].format_help()) for name in ("deposit", "serve", "screenshot")}
    for name, entry in LIBRARY.items():
        assert f"**{name}**" in text, name
        for parameter in entry.parameters:
            assert f"*{parameter.name}* {parameter.meaning}" in text
        for command, words in helps.items():
            shown = f"{name} ({', '.join(p.name for p in entry.parameters)})" if entry.parameters else name
            assert shown in words, (command, shown)


def test_the_page_shows_the_settings_it_was_started_with(tmp_path, warm_numba):
    """``sdbd serve`` with deposit's options fills the page's fields; read back, they are the
    same settings (the cell side written out)."""
    from sdbd.app.server import App

    boundary = tmp_path / "floor.txt"
    boundary.write_text("1500 1500 30 30\n")
    table = tmp_path / "sizes.txt"
    table.write_text("1.0 0.5\n1.2 0.5\n")
    cases = [
        RunSettings(particle="rod:aspect=4", count="5", seed="3", dphi="0.02", boundary=str(boundary)),
        RunSettings(particle="sphere", count="7", size_distribution=f"table({table})", redrop="0", rng="numpy"),
        RunSettings(species=(("spiky:n=2", "0.5"), ("cube:n=2,size=normal(1,0.05)", "0.5")), count="6"),
        RunSettings(particle="spiky", n="4", count="3", size_distribution="normal(1,0.1)"),
        RunSettings(count="5", container="box:lx=1200,ly=900,wall_radius=35", floor="rough:spacing=70",
                    source="line:x0=1300,y0=1500,x1=1700,y1=1500"),
        RunSettings(count="5", container="cylinder:diameter=1000,height=2000", source="point:x=1500,y=1500"),
    ]
    app = App(cases[0], port=0, quiet=True, start=False, tick=0.05, analysis_interval=60.0)
    try:
        assert "floor.txt" in app.gui.form.gui_boundary_text.content  # the first, shown at the start
        for settings in cases:
            app.gui.show_settings(settings)
            assert app.gui.read_settings() == settings.with_changes(cell="3000"), settings
        # only the chosen kinds' numbers are shown (the last case: a cylinder, a flat floor, a point)
        shown = {option: {key for key, handle in numbers.items() if handle.visible}
                 for option, (_, numbers) in app.gui.form.gui_surroundings.items()}
        assert shown == {"container": {"diameter", "wall_radius", "height"}, "floor": set(), "source": {"x", "y"}}
        app.gui.show_settings(cases[-2])
        shown = {option: {key for key, handle in numbers.items() if handle.visible}
                 for option, (_, numbers) in app.gui.form.gui_surroundings.items()}
        assert shown == {"container": {"lx", "ly", "wall_radius", "height"}, "floor": {"radius", "spacing"},
                         "source": {"x0", "y0", "x1", "y1"}}
    finally:
        app.close()
