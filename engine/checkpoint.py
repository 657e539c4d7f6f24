"""Checkpoints: the pile, the random stream and the configuration of a run, saved atomically.

A run resumed from a checkpoint continues exactly as the uninterrupted run would (same pile in
the same order, same stream state), so its output files are byte-identical. The configuration is
stored as a fingerprint (a JSON-able dict of everything that determines the run); resuming with
another configuration, or from a damaged file, is refused with a clear error.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from .atomic import atomic_write
from .deposition import Deposition
from .errors import ConfigError
from .packing import Packing
from .packing_files import load_npz, sphere_problem

FORMAT = "sdbd-checkpoint-1"
ARRAYS = ("centres", "radii", "particle", "stream")


def _digest(arrays: dict) -> str:
    """SHA-256 of the arrays (dtype, shape and bytes, in a fixed order): an edited or rebuilt
    checkpoint (a sphere moved) no longer matches the one its run wrote."""
    digest = hashlib.sha256()
    for name in ARRAYS:
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape};".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def save_checkpoint(path: str | os.PathLike, run: Deposition, fingerprint: dict) -> None:
    """Write ``run``'s pile, stream and counters with ``fingerprint`` to ``path`` atomically."""
    arrays = {
        "centres": run.pile.centres,
        "radii": run.pile.radii,
        "particle": run.pile.particle,
        "stream": run.stream.get_state(),
    }
    meta = {
        "format": FORMAT,
        "fingerprint": fingerprint,
        "settled": run.settled,
        "events": run.total_events,
        "redrops": run.redrops,
        "digest": _digest(arrays),
    }
    with atomic_write(path, "wb") as handle:
        np.savez(
            handle, **arrays, meta=np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
        )


def load_checkpoint(path: str | os.PathLike, run: Deposition, fingerprint: dict) -> None:
    """Restore a fresh ``run`` from ``path``; the checkpoint must carry the same ``fingerprint``."""
    if not os.path.exists(path):
        raise ConfigError("checkpoint", str(path), "an existing checkpoint file to resume from")
    arrays = load_npz(path, "checkpoint", ARRAYS + ("meta",))
    try:
        meta = json.loads(bytes(arrays.pop("meta")).decode())
    except (ValueError, TypeError, UnicodeDecodeError, RecursionError) as error:
        raise ConfigError("checkpoint", str(path), f"a checkpoint written by sdbd (unreadable: {error})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ConfigError("checkpoint", str(path), f"a checkpoint of format {FORMAT}")
    counters = [meta.get(key) for key in ("settled", "events", "redrops")]
    if not all(isinstance(value, int) and not isinstance(value, bool) and value >= 0 for value in counters):
        raise ConfigError("checkpoint", str(path), "a checkpoint written by sdbd (its counters are damaged)")
    try:
        intact = meta.get("digest") == _digest(arrays)
    except (TypeError, ValueError):
        intact = False
    if not intact:
        raise ConfigError("checkpoint", str(path), "a checkpoint as sdbd wrote it (its arrays were changed)")
    saved = meta.get("fingerprint", {})
    if saved != fingerprint:
        differ = sorted(k for k in set(saved) | set(fingerprint) if saved.get(k) != fingerprint.get(k))
        raise ConfigError(
            "checkpoint", str(path), f"a checkpoint of this same configuration (it differs in: {', '.join(differ)})"
        )
    try:
        packing = Packing(arrays["centres"], arrays["radii"], arrays["particle"], run.config.cell.box)
    except (ValueError, TypeError) as error:
        raise ConfigError("checkpoint", str(path), f"a checkpoint written by sdbd (damaged arrays: {error})") from None
    problem = sphere_problem(packing.centres, packing.radii)
    if problem:
        raise ConfigError("checkpoint", str(path), f"a checkpoint written by sdbd ({problem})")
    if packing.n_particles != meta["settled"]:
        raise ConfigError("checkpoint", str(path), "a consistent checkpoint (particle count differs)")
    run.restore(packing, arrays["stream"], int(meta["events"]), int(meta["redrops"]))
