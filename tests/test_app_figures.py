"""The live figures' words: plain numbers, the particle count each figure belongs to, stale ones
marked; a colour bar with numbers and units for every colour mode; the replay's words for a
timeline position."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sdbd.app.figures import Figures, RunLine, is_stale, plain, status_markdown
from sdbd.app.colours import COLOUR_MODES, Colouring, legend, legend_html


@pytest.mark.parametrize("value, digits, text", [
    (19780.3, 4, "19,780"),
    (910.12, 4, "910.1"),
    (0.58734, 3, "0.587"),
    (0.0021, 1, "0.002"),
    (11_900.0, 4, "11,900"),
    (5.2, 3, "5.20"),
    (0.0, 4, "0"),
    (None, 4, "–"),
    (float("nan"), 4, "–"),
    (-3.14159, 3, "-3.14"),
])
def test_plain_notation(value, digits, text):
    assert plain(value, digits) == text
    assert "e" not in plain(value, digits)


def _figures(particles: int) -> Figures:
    return Figures(particles=particles, spheres=13 * particles, filling_height=19780.3, bulk_phi=0.58734,
                   bulk_error=0.0021, mean_contacts=5.987)


def test_status_says_the_count_of_its_figures_and_marks_stale_ones():
    run = RunLine("running", 13_846, 20_000, rate=120.0, total_events=500_000)
    fresh = status_markdown(run, _figures(13_846), 13_846, 13 * 13_846, 44)
    assert "figures at **13,846** particles" in fresh and "stale" not in fresh
    assert "**19,780**" in fresh and "0.587 ± 0.002" in fresh
    assert not re.search(r"\de[+-]\d", fresh)
    old = status_markdown(run, _figures(12_127), 13_846, 13 * 13_846, 44)
    assert "stale" in old and "figures at **12,127** particles (of 13,846 shown)" in old
    assert is_stale(_figures(910), 12_127) and not is_stale(_figures(12_127), 12_127)
    empty = status_markdown(run, Figures(), 3, 39, 1)
    assert "not computed yet" in empty and "filling height" not in empty


@pytest.mark.parametrize("mode", COLOUR_MODES)
def test_every_colour_mode_has_a_legend_with_numbers_and_units(mode):
    colouring = Colouring(mode=mode, height_scale=4000.0, particle_count=4000,
                          contacts=np.array([0, 3, 7]), contacts_scale=8.0)
    html = legend_html(legend(colouring, radius=30.0))
    words = re.sub("<[^>]+>", " ", html)
    if mode == "particle":
        assert html.count("background:#") == 18 and "one colour per particle" in words
        return
    if mode == "species":  # a swatch per named species; without species, says so
        assert "no species" in words
        named = legend_html(legend(Colouring(mode=mode, species=np.array([0, 1]), species_names=("sphere", "rod"))))
        assert named.count("background:#") == 2 and "sphere" in named and "rod" in named
        return
    assert "linear-gradient" in html
    top = {"height": "4,000", "order": "3,999", "contacts": "8"}[mode]
    assert "0" in words.split() and top in words.split(), words
    unit = {"height": "length unit of the input; a sphere's radius is 30", "order": "particle index",
            "contacts": "contacts of each particle"}[mode]
    assert unit in words
