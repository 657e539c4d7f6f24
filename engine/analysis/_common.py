"""What the analyses share: the check of a positive argument and where each particle's spheres
start in a `Packing`."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..packing import Packing


def positive(name: str, value: float) -> float:
    """``value`` as a float, or `ConfigError` naming ``name`` unless it is a finite number > 0."""
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise ConfigError(name, value, "a finite number > 0")
    return float(value)


def particle_starts(packing: Packing) -> np.ndarray:
    """(P + 1,) index of the first sphere of each deposited particle, and the end."""
    return np.searchsorted(packing.particle, np.arange(packing.n_particles + 1), side="left")
