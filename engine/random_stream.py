"""The random stream: MT19937 with its state in a plain array, so numba kernels can draw from it.

The reference draws everything from one GSL ``mt19937`` stream (spec §9.4): a uniform is the raw
32-bit output divided by 2**32, a symmetric draw is ``2*u - 1``. Keeping the generator state in a
``uint32`` array of shape (625,) — the 624-word key followed by the position ``pos`` (as in
numpy's ``MT19937.state['state']``) — lets the Python driver and the numba kernels share one
stream and lets a checkpoint store it as one array.
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import ConfigError
from .jit import helper, njit

N_WORDS = 624
"""Words of the MT19937 key; ``state[N_WORDS]`` is the position of the next word."""
STATE_SIZE = N_WORDS + 1
GSL_DEFAULT_SEED = 4357
"""GSL replaces the seed 0 by this value (``gsl_rng_set``)."""
MODES = ("reference", "numpy")

_M = 397
_MATRIX_A = 0x9908B0DF
_UPPER = 0x80000000
_LOWER = 0x7FFFFFFF
_TWO_32 = 4294967296.0


def _pack(mt: np.random.MT19937) -> np.ndarray:
    """The (625,) uint32 state of a numpy MT19937 bit generator."""
    inner = mt.state["state"]
    state = np.empty(STATE_SIZE, dtype=np.uint32)
    state[:N_WORDS] = inner["key"]
    state[N_WORDS] = inner["pos"]
    return state


def reference_state(seed: int) -> np.ndarray:
    """State of GSL's ``mt19937`` after ``gsl_rng_set(r, seed)`` (seed 0 means 4357).

    Returns
    -------
    (625,) uint32: key, then pos (= 624, the first draw regenerates the block).
    """
    mt = np.random.MT19937()
    mt._legacy_seeding(GSL_DEFAULT_SEED if seed == 0 else seed)  # same recurrence as GSL
    return _pack(mt)


def numpy_state(seed: int) -> np.ndarray:
    """State of ``np.random.MT19937(seed)`` (SeedSequence seeding): a modern, non-reference mode."""
    return _pack(np.random.MT19937(seed))


@helper
def _regenerate(state: np.ndarray) -> None:
    """Replace the 624-word key by the next block (the MT19937 twist), in place."""
    for i in range(N_WORDS):
        y = (np.int64(state[i]) & _UPPER) | (np.int64(state[(i + 1) % N_WORDS]) & _LOWER)
        value = np.int64(state[(i + _M) % N_WORDS]) ^ (y >> 1)
        if y & 1:
            value ^= _MATRIX_A
        state[i] = value


@njit(cache=True, nogil=True)
def next_uint32(state: np.ndarray) -> np.uint32:
    """Next raw 32-bit output; advances ``state`` (625,) in place, exactly like numpy/GSL."""
    pos = np.int64(state[N_WORDS])
    if pos >= N_WORDS:
        _regenerate(state)
        pos = 0
    y = np.int64(state[pos])
    state[N_WORDS] = pos + 1
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return np.uint32(y)


@njit(cache=True, nogil=True)
def uniform(state: np.ndarray) -> float:
    """Uniform draw in [0, 1): raw / 2**32 (GSL's ``gsl_rng_uniform``)."""
    return np.float64(next_uint32(state)) / _TWO_32


@njit(cache=True, nogil=True)
def symmetric(state: np.ndarray) -> float:
    """Symmetric draw in [-1, 1): ``2*uniform - 1``."""
    return 2.0 * uniform(state) - 1.0


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed < 2**32:
        raise ConfigError("seed", seed, "a whole number from 0 to 2**32 - 1 is allowed")
    return int(seed)


def _check_state(state: object) -> np.ndarray:
    """A copy of a saved state as (625,) uint32, or ConfigError("rng state", ...)."""
    try:
        array = np.asarray(state)
        valid = (
            array.shape == (STATE_SIZE,)
            and np.issubdtype(array.dtype, np.integer)
            and int(array.min()) >= 0
            and int(array[:N_WORDS].max()) < 2**32
            and int(array[N_WORDS]) <= N_WORDS
        )
    except (TypeError, ValueError):
        valid = False
    if not valid:
        raise ConfigError(
            "rng state",
            "<array>" if isinstance(state, np.ndarray) else state,
            f"{STATE_SIZE} whole numbers: 624 key words < 2**32, then the position 0..624",
        )
    return array.astype(np.uint32)


class RandomStream:
    """One MT19937 stream: ``mode="reference"`` reproduces the original (GSL seeding),
    ``mode="numpy"`` uses numpy's SeedSequence seeding.

    ``.state`` is the (625,) uint32 array that the numba kernels (`next_uint32`, `uniform`,
    `symmetric`) advance in place; pass it to kernels, and the stream moves on with them.
    """

    def __init__(self, seed: int = 1, mode: str = "reference") -> None:
        self.seed = _check_seed(seed)
        if mode not in MODES:
            raise ConfigError("rng", mode, f"one of {', '.join(MODES)}")
        self.mode = mode
        self.state = reference_state(self.seed) if mode == "reference" else numpy_state(self.seed)

    def raw(self) -> int:
        """Next raw 32-bit output."""
        return int(next_uint32(self.state))

    def uniform(self) -> float:
        """Next uniform draw in [0, 1)."""
        return float(uniform(self.state))

    def symmetric(self) -> float:
        """Next symmetric draw in [-1, 1)."""
        return float(symmetric(self.state))

    def copy(self) -> "RandomStream":
        """An independent stream at the same point (same seed, mode and state)."""
        twin = object.__new__(RandomStream)
        twin.seed, twin.mode, twin.state = self.seed, self.mode, self.state.copy()
        return twin

    def get_state(self) -> np.ndarray:
        """A copy of the (625,) uint32 state, for checkpoints."""
        return self.state.copy()

    def set_state(self, state: np.ndarray) -> None:
        """Continue from a state saved by `get_state` (validated; ConfigError "rng state")."""
        self.state[:] = _check_state(state)

    def __repr__(self) -> str:
        return f"RandomStream(seed={self.seed}, mode={self.mode!r}, pos={int(self.state[N_WORDS])})"
