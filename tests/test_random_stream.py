"""The numba MT19937 stream against numpy's and GSL's/C++'s published outputs."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from sdbd.errors import ConfigError
from sdbd.random_stream import (
    RandomStream,
    next_uint32,
    numpy_state,
    reference_state,
    symmetric,
    uniform,
)


def legacy_numpy(seed: int) -> np.random.MT19937:
    mt = np.random.MT19937()
    mt._legacy_seeding(seed)
    return mt


@njit
def draw_many(state: np.ndarray, count: int) -> np.ndarray:
    """Draws from inside a kernel: the stream must be usable from numba code."""
    out = np.empty(count, dtype=np.uint32)
    for i in range(count):
        out[i] = next_uint32(state)
    return out


@pytest.mark.parametrize("seed", [1, 2, 84328, 4357, 2**32 - 1])
def test_reference_stream_equals_numpy_legacy_seeding(seed: int) -> None:
    state = reference_state(seed)
    ours = draw_many(state, 2500)  # crosses four block regenerations
    assert np.array_equal(ours, legacy_numpy(seed).random_raw(2500))


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_numpy_mode_equals_numpy_seedsequence(seed: int) -> None:
    stream = RandomStream(seed, mode="numpy")
    ours = np.array([stream.raw() for _ in range(2100)])
    assert np.array_equal(ours, np.random.MT19937(seed).random_raw(2100))


def test_published_values() -> None:
    # GSL's own test suite: mt19937, seed 4357, the 1000th gsl_rng_get is 1186927261.
    assert draw_many(reference_state(4357), 1000)[-1] == 1186927261
    # C++ standard [rand.predef]: mt19937 with the default seed 5489, 10000th output 4123659995.
    assert draw_many(reference_state(5489), 10000)[-1] == 4123659995


def test_seed_zero_is_gsl_default() -> None:
    assert np.array_equal(reference_state(0), reference_state(4357))
    assert not np.array_equal(reference_state(1), reference_state(4357))


def test_state_layout() -> None:
    state = reference_state(1)
    assert state.dtype == np.uint32 and state.shape == (625,)
    mt = legacy_numpy(1)
    assert np.array_equal(state[:624], mt.state["state"]["key"])
    assert state[624] == mt.state["state"]["pos"] == 624
    assert numpy_state(3)[624] == np.random.MT19937(3).state["state"]["pos"]


def test_uniform_and_symmetric_are_scaled_raw_outputs() -> None:
    raws = legacy_numpy(7).random_raw(3000)
    state = reference_state(7)
    u = np.array([uniform(state) for _ in range(1500)])
    s = np.array([symmetric(state) for _ in range(1500)])
    assert np.array_equal(u, raws[:1500] / 2.0**32)
    assert np.array_equal(s, 2.0 * (raws[1500:] / 2.0**32) - 1.0)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert s.min() >= -1.0 and s.max() < 1.0
    assert s.min() < -0.99 and s.max() > 0.99


def test_stream_class_methods_advance_one_shared_state() -> None:
    stream = RandomStream(5)
    raws = legacy_numpy(5).random_raw(3)
    assert stream.uniform() == raws[0] / 2.0**32
    assert stream.symmetric() == 2.0 * raws[1] / 2.0**32 - 1.0
    assert next_uint32(stream.state) == raws[2]  # a kernel moves the stream on


def test_copy_and_checkpoint() -> None:
    stream = RandomStream(11)
    for _ in range(700):
        stream.raw()
    twin = stream.copy()
    saved = stream.get_state()
    first = [stream.raw() for _ in range(1000)]
    assert [twin.raw() for _ in range(1000)] == first
    restored = RandomStream(99)
    restored.set_state(saved)
    assert [restored.raw() for _ in range(1000)] == first
    assert saved[624] == 700 - 624  # get_state returned a copy, untouched by later draws


@pytest.mark.parametrize("seed", [-1, 2**32, 1.5, "1", True, None])
def test_bad_seed(seed: object) -> None:
    with pytest.raises(ConfigError) as error:
        RandomStream(seed)  # type: ignore[arg-type]
    assert error.value.parameter == "seed"


def test_bad_mode() -> None:
    with pytest.raises(ConfigError) as error:
        RandomStream(1, mode="gsl")
    assert error.value.parameter == "rng"


@pytest.mark.parametrize(
    "state",
    [
        np.zeros(624, np.uint32),
        np.full(625, -1),
        np.append(np.zeros(624, np.int64), 625),
        "x",
        np.zeros(625) + 0.5,
    ],
)
def test_bad_checkpoint_state(state: object) -> None:
    stream = RandomStream(1)
    with pytest.raises(ConfigError) as error:
        stream.set_state(state)  # type: ignore[arg-type]
    assert error.value.parameter == "rng state"
