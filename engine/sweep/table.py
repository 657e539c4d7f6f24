"""The results table: one row per case, from the case records; written as CSV and Parquet."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from ..atomic import atomic_write
from ..config import positions_text_limit
from ..errors import ConfigError
from ..reading import read_text

PARAMETER_COLUMNS = (
    "shape", "n", "dphi", "seed", "count", "redrop", "lx", "ly", "rng", "custom", "boundary",
    "mesh", "mesh_options", "size", "species", "container", "floor", "source",
)
FIGURE_COLUMNS = (
    "bulk_phi", "bulk_phi_error", "filling_height", "mean_contacts", "phi_total", "floor_fraction",
    "orientation_s2", "surface_roughness", "overlaps", "bulk_phi_note",
)
RUN_COLUMNS = ("events_per_particle", "redrops", "cpu_seconds", "wall_seconds", "sdbd_version")
COLUMNS = PARAMETER_COLUMNS + FIGURE_COLUMNS + RUN_COLUMNS + ("status", "error", "folder")
_INTEGER_COLUMNS = ("n", "seed", "count", "redrop", "overlaps", "redrops")
_TEXT_COLUMNS = (
    "shape", "rng", "custom", "boundary", "mesh", "mesh_options", "size", "species", "container", "floor", "source",
    "bulk_phi_note",
    "sdbd_version", "status", "error", "folder",
)


def build_table(cases: Iterable[tuple[dict, str]], records: dict[str, dict]) -> pd.DataFrame:
    """The table of ``cases`` (each its parameters and folder name, in spec order); a case
    without a record has status ``missing``."""
    rows = []
    for parameters, folder in cases:
        record = records.get(folder)
        row = dict(parameters)
        if record is None:
            row.update(status="missing", folder=None)
        else:
            figures, run = record.get("figures") or {}, record.get("run") or {}
            row.update({name: figures.get(name) for name in FIGURE_COLUMNS})
            row.update({name: run.get(name) for name in RUN_COLUMNS})
            row.update(status=record["status"], error=record.get("error"), folder=record["folder"])
        rows.append(row)
    table = pd.DataFrame(rows).reindex(columns=list(COLUMNS))
    for name in _INTEGER_COLUMNS:
        table[name] = table[name].astype("Int64")  # nullable: n is blank for spheres, figures for failures
    for name in set(FIGURE_COLUMNS + RUN_COLUMNS) - set(_INTEGER_COLUMNS) - set(_TEXT_COLUMNS):
        table[name] = table[name].astype("float64")
    for name in _TEXT_COLUMNS:
        table[name] = table[name].astype("string")
    return table


def write_table(table: pd.DataFrame, out: Path) -> bool:
    """Write ``results.csv`` and ``results.parquet`` atomically; False when they already held
    this table (nothing is rewritten)."""
    csv_text = table.to_csv(index=False)
    csv_path, parquet_path = out / "results.csv", out / "results.parquet"
    try:
        unchanged = read_text(csv_path, "results", positions_text_limit(), errors="strict") == csv_text
        unchanged = unchanged and parquet_path.is_file()
    except ConfigError:  # missing, not a regular file, damaged: written again
        unchanged = False
    if unchanged:
        return False
    with atomic_write(parquet_path, "wb") as handle:
        table.to_parquet(handle, index=False, engine="pyarrow")
    with atomic_write(csv_path, "w", encoding="utf-8", newline="") as handle:
        handle.write(csv_text)
    return True
