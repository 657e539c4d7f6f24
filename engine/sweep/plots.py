"""Plots of a sweep's figures against each swept parameter, mean and spread across seeds (PNG).

For every parameter that takes more than one value (seed aside) and every figure of `FIGURES`,
one plot ``plots/<figure>_vs_<parameter>.png``: one line per combination of the other swept
parameters (e.g. per shape), the mean over seeds with error bars of one standard deviation across
seeds, and each seed's value as a faint dot. Lines whose values do not overlap (2 to 4 of them)
get side-by-side panels with their own y axis.
"""

from __future__ import annotations

import io
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure  # no pyplot: no display, no global state

from ..atomic import atomic_write

FIGURES = {
    "bulk_phi": "bulk packing fraction φ",
    "filling_height": "filling height H",
    "mean_contacts": "mean contacts per particle",
    "events_per_particle": "events per particle",
}
SWEEPABLE = (
    "shape", "n", "dphi", "count", "lx", "ly", "redrop", "rng", "custom", "boundary", "mesh", "mesh_options",
    "size", "species",
)
_LABELS = {"dphi": "Δφ (rad)", "lx": "cell Lx", "ly": "cell Ly", "particle": "particle"}


def swept(table: pd.DataFrame) -> list[str]:
    """The parameters (seed aside) that take more than one value among the done cases."""
    return [name for name in SWEEPABLE if table[name].nunique(dropna=True) > 1]


def plot_sweep(table: pd.DataFrame, folder: Path) -> list[Path]:
    """Write the plots of the done cases of ``table`` into ``folder``; returns their paths."""
    done = table[table["status"] == "done"].copy()
    if done.empty:
        return []
    done["particle"] = [
        f"{shape} n={n}" if n is not pd.NA else f"{shape}" for shape, n in zip(done["shape"], done["n"])
    ]
    parameters = swept(done) or ["shape"]
    written = []
    for x in parameters:
        # lines by particle ("spiky n=3"), unless n is on the x axis; shape itself as "particle"
        others = [p for p in parameters if p not in (x, "shape", "n")]
        others = (["shape"] if x == "n" else ["particle"]) + others if x != "shape" else others
        axis = "particle" if x == "shape" else x
        for figure, label in FIGURES.items():
            if done[figure].notna().any():
                path = folder / f"{figure}_vs_{x}.png"
                _plot(done, axis, others, figure, label, path)
                written.append(path)
    return written


def _plot(done: pd.DataFrame, x: str, others: list[str], figure: str, label: str, path: Path) -> None:
    numeric = pd.api.types.is_numeric_dtype(done[x])
    lines = []  # (legend name, rows with the figure and x), one per combination of the others
    for key, group in done.groupby(others, dropna=False, sort=True) if others else [((), done)]:
        key = key if isinstance(key, tuple) else (key,)
        name = ", ".join(_text(v) if o in ("shape", "particle") else f"{o} {_text(v)}" for o, v in zip(others, key))
        data = group.dropna(subset=[figure, x])
        if not data.empty:
            lines.append((name, data))
    # lines whose values lie far apart (spheres and spiky particles) each get a panel of their own,
    # so the spread across seeds stays visible
    panels = len(lines) if 2 <= len(lines) <= 4 and _apart([d[figure] for _, d in lines]) else 1
    fig = Figure(figsize=(5.5 if panels == 1 else 3.6 * panels, 3.8), dpi=100)
    axes = fig.subplots(1, panels, squeeze=False)[0]
    for index, (name, data) in enumerate(lines):
        ax = axes[index if panels > 1 else 0]
        positions = data[x] if numeric else data[x].astype(str)
        stats = data.groupby(positions)[figure].agg(["mean", "std"]).reset_index()
        errorbar = ax.errorbar(
            stats[x], stats["mean"], yerr=stats["std"].fillna(0.0), marker="o", capsize=3, label=name or None,
            linestyle="-" if numeric else "none", color=f"C{index}",  # no lines between categories
        )
        ax.plot(positions, data[figure], ".", color=errorbar[0].get_color(), alpha=0.35)
    seeds = done.groupby([x, *others], dropna=False)["seed"].nunique()
    for ax in axes:
        if numeric and done[x].min() > 0 and done[x].max() / done[x].min() >= 10:
            ax.set_xscale("log")
        ax.set_xlabel(_LABELS.get(x, x))
        if not numeric and done[x].astype(str).str.len().max() > 12:  # mixtures, distributions
            ax.tick_params(axis="x", labelrotation=20, labelsize=7)
            for tick in ax.get_xticklabels():
                tick.set_horizontalalignment("right")
        if others:
            ax.legend(fontsize=8)  # a legend even for one line: it names the particle
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(label)
    fig.suptitle(f"{label}: mean ± s.d. over {_seed_text(seeds)} seeds (dots: each seed)", fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    with atomic_write(path, "wb") as handle:
        handle.write(buffer.getvalue())


def _apart(values: list[pd.Series]) -> bool:
    """No two of the value ranges overlap."""
    ranges = sorted((float(v.min()), float(v.max())) for v in values)
    return all(high < low for (_, high), (low, _) in zip(ranges, ranges[1:]))


def _text(value) -> str:
    return "–" if value is None or value is pd.NA or (isinstance(value, float) and value != value) else f"{value}"


def _seed_text(seeds: pd.Series) -> str:
    low, high = int(seeds.min()), int(seeds.max())
    return f"{low}" if low == high else f"{low}–{high}"
