"""Checkpoints: the pile, the random stream and the identity of a run, saved atomically.

A run resumed from a checkpoint continues exactly as the uninterrupted run would (same pile in
the same order, same stream state), so its output files are byte-identical. The checkpoint records
the run's identity (`run_identity`): every parameter of its `Config`, exactly (floats as JSON keeps
them, arrays by their SHA-256), and what the caller adds, such as the SHA-256 of every input file
the command read. Resuming with anything different is refused and the error names what differs;
so is a damaged checkpoint, and one of an older format (whose identity was incomplete).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os

import numpy as np

from .atomic import atomic_write
from .config import Config
from .deposition import Deposition
from .errors import ConfigError
from .mixture import SizeDistribution
from .packing import Packing
from .packing_files import load_npz, sphere_problem
from .shapes import Shape

FORMAT = "sdbd-checkpoint-2"
"""Version 2 records every parameter and input file; version 1 (a lossy text of some) is refused."""
ARRAYS = ("centres", "radii", "particle", "stream")


def _array_digest(array) -> str:
    array = np.ascontiguousarray(array, dtype=np.float64)
    return hashlib.sha256(f"{array.shape};".encode() + array.tobytes()).hexdigest()


def _shape_identity(shape: Shape) -> dict:
    """Everything a shape holds: its arrays by their bytes, the rest as it is."""
    return {
        "name": shape.name, "spheres": len(shape.radii), "centres": _array_digest(shape.centres),
        "radii": _array_digest(shape.radii), "jitter": shape.jitter, "jitter_size": shape.jitter_size,
        "centre_of_mass": None if shape.centre_of_mass is None else shape.centre_of_mass.tolist(),
    }


def _size_identity(size: SizeDistribution | None) -> dict | None:
    if size is None:
        return None
    return {"kind": size.kind, "mean": float(size.mean), "spread": float(size.spread),
            "sizes": [float(v) for v in size.sizes], "fractions": [float(v) for v in size.fractions]}


def run_identity(config: Config, inputs: dict | None = None) -> dict:
    """What a run's pile depends on, as JSON values that compare exactly: Δφ, seed, count, redrop,
    stream, the whole cell, the tolerances, the shape (or every species: shape, fraction, size
    distribution), the boundary spheres, the container, floor and source, the drop position's
    function by name, and ``inputs`` (what the caller adds: the SHA-256 of the files it read,
    options)."""
    if config.species:
        particle = {"species": [
            {"label": s.label, "shape": _shape_identity(s.shape), "fraction": float(s.fraction),
             "size": _size_identity(s.size)} for s in config.species]}
    else:
        particle = {"shape": _shape_identity(config.shape), "size": _size_identity(config.size)}
    boundary = None
    if config.boundary is not None:
        boundary = {"centres": _array_digest(np.reshape(config.boundary[0], (-1, 3))),
                    "radii": _array_digest(np.reshape(config.boundary[1], -1))}
    drop = config.drop_position
    identity = {
        "dphi": float(config.dphi), "seed": int(config.seed), "count": int(config.count),
        "redrop": bool(config.redrop), "rng": config.rng,
        "cell": dataclasses.asdict(config.cell), "tolerances": dataclasses.asdict(config.tolerances),
        **particle, "boundary": boundary,
        "drop_position": None if drop is None else f"{getattr(drop, '__module__', '')}.{getattr(drop, '__qualname__', repr(drop))}",
        "inputs": inputs or {},
        # the container, floor and source by their canonical texts, where given
        **{name: getattr(config, name).text() for name in ("container", "floor", "source")
           if getattr(config, name) is not None},
    }
    return json.loads(json.dumps(identity))  # as the checkpoint holds it: lists, not tuples


def differences(saved, current, where: str = "") -> list[str]:
    """The keys (dotted, ``size.spread``) at which two identities differ."""
    if isinstance(saved, dict) and isinstance(current, dict):
        found = []
        for key in sorted(set(saved) | set(current), key=str):
            found += differences(saved.get(key), current.get(key), f"{where}.{key}" if where else str(key))
        return found
    if isinstance(saved, list) and isinstance(current, list) and len(saved) == len(current):
        found = []
        for index, (a, b) in enumerate(zip(saved, current)):
            found += differences(a, b, f"{where}[{index}]")
        return found
    return [] if saved == current else [where or "everything"]


DIGEST_CHUNK = 16 * 2**20
"""Bytes hashed at a time (between two looks at ``abort``)."""


def _digest(arrays: dict, abort=None) -> str:
    """SHA-256 of the arrays (dtype, shape and bytes, in a fixed order): an edited or rebuilt
    checkpoint (a sphere moved) no longer matches the one its run wrote."""
    digest = hashlib.sha256()
    for name in ARRAYS:
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape};".encode())
        data = memoryview(array).cast("B") if array.size else b""
        for start in range(0, len(data), DIGEST_CHUNK):
            if abort is not None:
                abort()
            digest.update(data[start : start + DIGEST_CHUNK])
    return digest.hexdigest()


class _Interruptible:
    """A file whose every write first calls ``abort`` (which raises to drop the write): numpy
    writes an array of a zip member in 16 MiB pieces, so a stop drops a checkpoint of any size
    within one piece."""

    def __init__(self, handle, abort) -> None:
        self._handle = handle
        self._abort = abort

    def write(self, data):
        self._abort()
        return self._handle.write(data)

    def __getattr__(self, name):
        return getattr(self._handle, name)


def save_checkpoint(path: str | os.PathLike, run: Deposition, inputs: dict | None = None, abort=None) -> None:
    """Write ``run``'s pile, stream and counters with its identity (`run_identity` of its
    configuration and ``inputs``) to ``path`` atomically. ``abort()``, called between pieces of
    the work, may raise to drop the write (the checkpoint at ``path`` then stays as it was)."""
    arrays = {
        "centres": run.pile.centres,
        "radii": run.pile.radii,
        "particle": run.pile.particle,
        "stream": run.stream.get_state(),
    }
    meta = {
        "format": FORMAT,
        "identity": run_identity(run.config, inputs),
        "settled": run.settled,
        "events": run.total_events,
        "redrops": run.redrops,
        "digest": _digest(arrays, abort),
    }
    with atomic_write(path, "wb") as handle:
        np.savez(
            handle if abort is None else _Interruptible(handle, abort), **arrays,
            meta=np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8),
        )


def load_checkpoint(path: str | os.PathLike, run: Deposition, inputs: dict | None = None) -> None:
    """Restore a fresh ``run`` from ``path``; the checkpoint must hold the same identity
    (`run_identity` of the run's configuration and ``inputs``), else a `ConfigError` naming what
    differs."""
    if not os.path.exists(path):
        raise ConfigError("checkpoint", str(path), "an existing checkpoint file to resume from")
    arrays = load_npz(path, "checkpoint", ARRAYS + ("meta",))
    try:
        meta = json.loads(bytes(arrays.pop("meta")).decode())
    except (ValueError, TypeError, UnicodeDecodeError, RecursionError) as error:
        raise ConfigError("checkpoint", str(path), f"a checkpoint written by sdbd (unreadable: {error})") from None
    written = meta.get("format") if isinstance(meta, dict) else None
    if written != FORMAT:
        older = isinstance(written, str) and written.startswith("sdbd-checkpoint-")
        why = (f"this one is {written}, from an older sdbd whose checkpoints did not record every input; "
               "start the run again without --resume") if older else "this is not one"
        raise ConfigError("checkpoint", str(path), f"a checkpoint of format {FORMAT} ({why})")
    counters = [meta.get(key) for key in ("settled", "events", "redrops")]
    if not all(isinstance(value, int) and not isinstance(value, bool) and value >= 0 for value in counters):
        raise ConfigError("checkpoint", str(path), "a checkpoint written by sdbd (its counters are damaged)")
    try:
        intact = meta.get("digest") == _digest(arrays)
    except (TypeError, ValueError):
        intact = False
    if not intact:
        raise ConfigError("checkpoint", str(path), "a checkpoint as sdbd wrote it (its arrays were changed)")
    saved = meta.get("identity")
    if not isinstance(saved, dict):
        raise ConfigError("checkpoint", str(path), "a checkpoint written by sdbd (its identity is damaged)")
    differ = differences(saved, run_identity(run.config, inputs))
    if differ:
        shown = ", ".join(differ[:8]) + (f" and {len(differ) - 8} more" if len(differ) > 8 else "")
        raise ConfigError("checkpoint", str(path), f"a checkpoint of this same run (it differs in: {shown})")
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
