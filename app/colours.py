"""Colours of the spheres and their legends: pure functions of arrays, no viser, no threads.

Colour modes (`COLOUR_MODES`): by particle (a categorical palette), by height (a colour map over
``[0, height_scale]``), by number of contacts (per particle, given by the caller), by deposition
order (particle index over the run's particle count), by species (a mixture's species index of
each particle, given by the caller, with the species' names for the legend). The fixed spheres
(a container's walls, a rough floor, boundary spheres) have one colour of their own, `FIXED`,
whatever the mode (``Colouring(mode="fixed")``), and are drawn see-through (`FIXED_OPACITY`) so
that the pile stays visible behind them.

A `Legend` says what the colours mean (a colour bar with its ticks, or named swatches, and a
line of text); `legend_html` writes it for the GUI and `sdbd.app.export` draws it into a PNG.
"""

from __future__ import annotations

import html
from dataclasses import dataclass

import numpy as np

from .figures import plain

COLOUR_MODES = ("particle", "height", "contacts", "order", "species")
COLOUR_LABELS = {
    "particle": "by particle",
    "height": "by height",
    "contacts": "by number of contacts",
    "order": "by deposition order",
    "species": "by species",
}
#: Colour of spheres whose value is not known yet (contacts before the first analysis).
UNKNOWN = np.array([170, 170, 170], dtype=np.uint8)
#: Colour of the fixed spheres (particle index -1: walls, a rough floor, boundary spheres) in
#: every colour mode: a pale blue grey that none of the palettes or colour maps uses.
FIXED = np.array([185, 205, 230], dtype=np.uint8)
#: Opacity of the fixed spheres: ghosted, the pile stays visible through a container's walls.
FIXED_OPACITY = 0.3
#: Colour the dimmed pile is blended towards during a replay.
DIM_TOWARDS = np.array([232, 232, 230], dtype=np.float64)
#: Exponent applied to palette colours (> 1 deepens) to make up for the bright default lights.
DEEPEN = 1.8


def _lut(name: str) -> np.ndarray:
    from matplotlib import colormaps

    return (colormaps[name](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)


_LUTS: dict[str, np.ndarray] = {}


def colour_map(values: np.ndarray, lo: float, hi: float, name: str = "viridis") -> np.ndarray:
    """(N, 3) uint8 colours of ``values`` through a matplotlib colour map over ``[lo, hi]``."""
    if name not in _LUTS:
        _LUTS[name] = _lut(name)
    span = hi - lo if hi > lo else 1.0
    index = np.clip((np.asarray(values, dtype=np.float64) - lo) / span, 0.0, 1.0)
    return _LUTS[name][np.round(index * 255).astype(np.int64)]


def _palette() -> np.ndarray:
    """A categorical palette: Tableau 20 without its greys (muted, distinct, print-friendly)."""
    hexes = ["4e79a7", "a0cbe8", "f28e2b", "ffbe7d", "59a14f", "8cd17d", "b6992d", "f1ce63", "499894",
             "86bcb6", "e15759", "ff9d9a", "b07aa1", "d4a6c8", "9d7660", "d7b5a6", "d37295", "fabfd2"]
    rgb = np.array([[int(h[i : i + 2], 16) for i in (0, 2, 4)] for h in hexes], dtype=np.float64)
    # the viewer's default lights brighten diffuse colours; deepen them so they keep their hue
    return np.round(255.0 * (rgb / 255.0) ** DEEPEN).astype(np.uint8)


PALETTE = _palette()


def particle_colours(particle: np.ndarray) -> np.ndarray:
    """Categorical colour of each sphere's particle; neighbours in deposition order differ."""
    particle = np.asarray(particle, dtype=np.int64)
    # a stride coprime with the palette's size: 18 consecutive particles get 18 different colours
    # far apart in the palette, and the pattern shifts from one round to the next
    size = len(PALETTE)
    index = (7 * particle + 5 * (particle // size)) % size
    colours = PALETTE[index]
    colours[particle < 0] = FIXED
    return colours


def species_colour(index) -> np.ndarray:
    """The colour of species ``index`` (an int or an array of them): every other palette entry,
    so that species differ strongly."""
    return PALETTE[(2 * np.asarray(index)) % len(PALETTE)]


def species_colours(particle: np.ndarray, species: np.ndarray | None) -> np.ndarray:
    """Colour of each sphere by its particle's species; grey where the species is not known
    (no mixture, boundary spheres)."""
    particle = np.asarray(particle, dtype=np.int64)
    out = np.empty((len(particle), 3), dtype=np.uint8)
    out[:] = UNKNOWN
    if species is not None:
        species = np.asarray(species, dtype=np.int64)
        known = (particle >= 0) & (particle < len(species))
        known[known] = species[particle[known]] >= 0  # -1: not settled yet
        out[known] = species_colour(species[particle[known]])
    return out


@dataclass
class Colouring:
    """What a colour mode needs besides the spheres: scales and per-particle values."""

    mode: str = "particle"
    height_scale: float = 1.0  # top of the height colour map
    particle_count: int = 1  # particles of the run (the order colour map's range)
    contacts: np.ndarray | None = None  # (P,) contact counts of the particles analysed so far
    contacts_scale: float = 8.0
    species: np.ndarray | None = None  # (P,) species index of each particle (a mixture's pile)
    species_names: tuple[str, ...] = ()  # name of each species index (the legend)

    def colours(self, centres: np.ndarray, radii: np.ndarray, particle: np.ndarray) -> np.ndarray:
        """(N, 3) uint8 colours of the spheres."""
        if self.mode == "particle":
            return particle_colours(particle)
        if self.mode == "fixed":  # the fixed spheres' own streamer (`sdbd.app.pile_view.PileView`)
            return np.tile(FIXED, (len(particle), 1))
        if self.mode == "height":
            return colour_map(centres[:, 2], 0.0, self.height_scale, "viridis")
        if self.mode == "order":
            return colour_map(particle, 0.0, max(self.particle_count - 1, 1), "plasma")
        if self.mode == "contacts":
            out = np.empty((len(particle), 3), dtype=np.uint8)
            out[:] = UNKNOWN
            if self.contacts is not None:
                known = (particle >= 0) & (particle < len(self.contacts))
                values = self.contacts[particle[known]]
                out[known] = colour_map(values, 0.0, self.contacts_scale, "turbo")
            return out
        if self.mode == "species":
            return species_colours(particle, self.species)
        raise ValueError(f"colour mode {self.mode!r} is not one of {', '.join(COLOUR_MODES)}")


def dimmed(colours: np.ndarray, amount: float) -> np.ndarray:
    """``colours`` blended towards a light grey by ``amount`` in [0, 1]."""
    if amount <= 0:
        return colours
    return np.round(colours * (1 - amount) + DIM_TOWARDS * amount).astype(np.uint8)


# --------------------------------------------------------------------------- legends


@dataclass(frozen=True)
class Legend:
    """What the colours of a mode mean: a colour bar (``stops`` from low to high, ``ticks`` as
    text under it) or named ``swatches``, and a line of text."""

    text: str
    stops: tuple[tuple[int, int, int], ...] = ()
    ticks: tuple[str, ...] = ()
    swatches: tuple[tuple[tuple[int, int, int], str], ...] = ()
    fixed: str = ""  # the fixed spheres' line (their colour, `FIXED`, before it), when there are any


def _rgb(colour) -> tuple[int, int, int]:
    return tuple(int(c) for c in colour)


def _bar(name: str, lo: float, hi: float, text: str, integer: bool = False) -> Legend:
    stops = tuple(_rgb(c) for c in colour_map(np.linspace(lo, hi, 9), lo, hi, name))
    ticks = tuple(f"{int(round(t)):,}" if integer else plain(t, 3) for t in np.linspace(lo, hi, 5))
    return Legend(text, stops=stops, ticks=ticks)


def legend(colouring: Colouring, radius: float | None = None, fixed: int = 0) -> Legend:
    """The legend of ``colouring``; ``radius`` (a sphere's, in the input's length unit) says
    what a length unit is; ``fixed`` fixed spheres shown add their line."""
    from dataclasses import replace

    item = _mode_legend(colouring, radius)
    if fixed:
        item = replace(item, fixed=f"fixed spheres ({fixed:,}: walls, rough floor, boundary), "
                                  "drawn see-through")
    return item


def _mode_legend(colouring: Colouring, radius: float | None) -> Legend:
    unit = f"length unit of the input; a sphere's radius is {radius:g}" if radius else "length unit of the input"
    mode = colouring.mode
    if mode == "particle":
        return Legend(f"one colour per particle ({len(PALETTE)} colours; particles deposited one "
                      "after the other differ)", swatches=tuple((_rgb(c), "") for c in PALETTE))
    if mode == "height":
        return _bar("viridis", 0.0, colouring.height_scale, f"height z of the sphere's centre ({unit})")
    if mode == "order":
        return _bar("plasma", 0.0, max(colouring.particle_count - 1, 1),
                    "deposition order: particle index (0 first)", integer=True)
    if mode == "contacts":
        known = "" if colouring.contacts is not None else "; grey until the first analysis"
        return _bar("turbo", 0.0, colouring.contacts_scale,
                    f"sphere contacts of each particle with other particles (floor not counted){known}",
                    integer=True)
    if mode == "species":
        names = colouring.species_names
        if colouring.species is None or not names:
            return Legend("grey: this pile has no species (species are known for a mixture or a "
                          "size distribution deposited here, or a pile file written by sdbd "
                          "deposit --pile with one)")
        return Legend("species of each particle",
                      swatches=tuple((_rgb(species_colour(k)), name) for k, name in enumerate(names)))
    raise ValueError(f"colour mode {mode!r} is not one of {', '.join(COLOUR_MODES)}")


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(int(c) for c in rgb)


def legend_html(item: Legend) -> str:
    """The legend as HTML for the GUI."""
    style = "font-size:0.78em;line-height:1.3;margin:2px 0 6px 0"
    parts = []
    if item.stops:
        stops = ", ".join(_hex(c) for c in item.stops)
        labels = "".join(f"<span>{html.escape(t, quote=False)}</span>" for t in item.ticks)
        parts.append(f'<div style="height:12px;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
                     f'<div style="display:flex;justify-content:space-between">{labels}</div>')
    if item.swatches and all(name == "" for _, name in item.swatches):
        parts.append("<div>" + "".join(
            f'<span style="display:inline-block;width:10px;height:12px;background:{_hex(c)}"></span>'
            for c, _ in item.swatches) + "</div>")
    elif item.swatches:
        parts.extend(
            f'<div><span style="display:inline-block;width:10px;height:12px;margin-right:4px;'
            f'background:{_hex(c)}"></span>{html.escape(name, quote=False)}</div>' for c, name in item.swatches)
    parts.append(f"<div>{html.escape(item.text, quote=False)}</div>")
    if item.fixed:
        parts.append(f'<div><span style="display:inline-block;width:10px;height:12px;margin-right:4px;'
                     f'background:{_hex(FIXED)}"></span>'
                     f'{html.escape(item.fixed, quote=False)}</div>')
    return f'<div style="{style}">' + "".join(parts) + "</div>"
