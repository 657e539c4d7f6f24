"""A case of a sweep and its name: what the pile depends on (its identity: parameters, files by
content, shapes by their geometry) and the readable folder name that ends in a hash of it, so a
case's folder belongs to exactly one set of parameters."""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..config import Config
    from ..errors import ConfigError
    from ..mixture import SizeDistribution
    from ..shapes import Shape


@dataclass(frozen=True)
class Case:
    """One deposition of a sweep.

    ``parameters`` are what the user wrote, normalised (shape by its canonical name, n blank for
    shapes that ignore it, files as given); ``identity`` is what the pile depends on (files by
    content); ``folder`` is a readable name with a hash of ``identity``, so a case's folder belongs
    to exactly one set of parameters.
    """

    parameters: dict
    identity: dict
    config: Config | None
    folder: str
    error: str | None = None
    """Why the values are not a valid case (then no `Config`): see `invalid_case`."""

    @property
    def key(self) -> str:
        """Hash of the identity (the last part of the folder name)."""
        return self.folder.rsplit("_", 1)[-1]


def shape_digest(shape: Shape) -> str:
    """SHA-256 of everything a `Shape` holds (its dataclass fields, arrays by their bytes), so two
    specs that give the same particle are one case and two that differ never share a folder."""
    digest = hashlib.sha256()
    for item in fields(shape):
        value = getattr(shape, item.name)
        digest.update(item.name.encode())
        if isinstance(value, np.ndarray):
            digest.update(str(value.shape).encode() + np.ascontiguousarray(value, dtype=np.float64).tobytes())
        else:
            digest.update(repr(value).encode())
    return digest.hexdigest()[:16]


def distribution_identity(size: SizeDistribution | None) -> dict | None:
    """What a size distribution draws (a table by its sizes and fractions, not its file name)."""
    if size is None:
        return None
    return {
        "kind": size.kind, "mean": float(size.mean), "spread": float(size.spread),
        "sizes": [float(v) for v in size.sizes], "fractions": [float(v) for v in size.fractions],
    }


def folder_name(parameters: dict, identity: dict) -> str:
    """``spiky_n3_dphi0.01_count200_seed1_<hash>``; the non-default extras when set."""
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:10]
    parts = [_safe(parameters["shape"])]
    if parameters.get("mesh"):
        parts[0] = "mesh-" + parts[0]
    if parameters.get("species"):
        parts.append(_part(parameters["species"].replace("; ", "+"))[:80])
    if parameters.get("size"):
        parts.append("size-" + _part(parameters["size"])[:40])
    if parameters["n"] is not None:
        parts.append(f"n{parameters['n']}")
    parts += [f"dphi{parameters['dphi']:.15g}", f"count{parameters['count']}"]
    if (parameters["lx"], parameters["ly"]) != (3000.0, 3000.0):
        lx, ly = parameters["lx"], parameters["ly"]
        parts.append(f"cell{lx:.15g}" if lx == ly else f"cell{lx:.15g}x{ly:.15g}")
    if parameters["redrop"] == 0:
        parts.append("redrop0")
    if parameters["rng"] != "reference":
        parts.append(_safe(parameters["rng"]))
    if parameters["boundary"]:
        parts.append("boundary-" + _safe(Path(parameters["boundary"]).stem))
    for name in ("container", "floor", "source"):
        if parameters.get(name):
            parts.append(_part(parameters[name].replace("=", "").replace(":", "-").replace(",", "-"))[:40])
    parts.append(f"seed{parameters['seed']}")
    return "_".join(parts)[: FOLDER_CHARACTERS - len(digest) - 1] + "_" + digest


def invalid_case(where: str, values: dict, error: ConfigError) -> Case:
    """A combination of values that is not a valid case: no `Config`, no parameters (the values
    may not fit the table's columns), ``error`` its `ConfigError`, and a folder named after the
    block and a hash of the values, where the runner records it as failed."""
    given = json.dumps(values, sort_keys=True, default=str)
    digest = hashlib.sha256(f"{where} {given}".encode()).hexdigest()[:10]
    identity = {"block": where, "values": given}
    return Case({}, identity, None, f"invalid_{_safe(where)}_{digest}", error=f"{type(error).__name__}: {error}")


FOLDER_CHARACTERS = 200
"""Longest case folder name (file systems allow 255 bytes); the hash at its end keeps it unique."""


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-." else "-" for c in str(text))


def _part(text: str) -> str:
    """A folder name part of free text (a mixture, a distribution): `_safe`, runs of '-' as one."""
    return re.sub("-+", "-", _safe(text)).strip("-")
