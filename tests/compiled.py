"""Inner kernels (`sdbd.jit.helper`, no Python entry point) made callable from tests, and the
descent's kernels as the twin tests call them.

``from_python(f)`` compiles a one-line kernel that calls ``f`` with the same arguments, so the
test runs the helper's own compiled code. ``python_view(module)`` wraps a module the same way:
its helpers come back callable, everything else unchanged. ``make_pile``, ``descent_state`` and
``roll`` are the one place where the rolling twins' tests meet the kernels' signatures.
"""

from __future__ import annotations

import functools
import types

import numpy as np
from numba import njit

from sdbd.descent.modes import contact_list
from sdbd.descent.one_contact import roll_on_one
from sdbd.descent.state import MOVING, NONE, STATE
from sdbd.descent.two_contacts import roll_on_two
from sdbd.jit import HelperDispatcher
from sdbd.pile import Pile


@functools.cache
def from_python(helper):
    """``helper`` callable from Python (an ordinary function or kernel is returned as it is)."""
    if not isinstance(helper, HelperDispatcher):
        return helper

    @njit
    def call(*args):
        return helper(*args)

    return call


def python_view(module: types.ModuleType) -> types.SimpleNamespace:
    """The module's public names, helpers made callable from Python."""
    return types.SimpleNamespace(**{name: from_python(value) if isinstance(value, HelperDispatcher) else value
                                    for name, value in vars(module).items() if not name.startswith("__")})


# ---- the descent's kernels as the twin tests call them -------------------------------------------
# The tests of tests/naive.py's twins call the engine's kernels through these few functions only,
# so that a change of the kernels' signatures is met here.


def make_pile(centres, radii, box, rmax, height=1000.0):
    """The `PileArrays` of fixed spheres (centres (M, 3), wrapped into the cell here; radii (M,))
    in a cell of periods ``box``, with the grid ready up to ``height``."""
    centres = np.asarray(centres, float).copy()
    centres[:, 0] %= box[0]
    centres[:, 1] %= box[1]
    pile = Pile(tuple(box), rmax)
    pile.add(centres, np.asarray(radii, float), particle=-1)
    pile.reserve_height(height)
    return pile.kernel_arrays()


def descent_state(contacts=(), tabu=(-1, -1, 0)):
    """A (1,) `STATE` array: moving on ``contacts`` ((cluster sphere, fixed sphere) pairs), with
    the tabu contact ``tabu`` = (cluster sphere, fixed sphere, while rolling 1 / in a fall 0)."""
    states = np.zeros(1, STATE)
    state = states[0]
    state["status"] = MOVING
    state["contacts"] = len(contacts)
    state["contact_sphere"] = state["fixed_sphere"] = NONE
    for i, (sphere, fixed) in enumerate(contacts):
        state["contact_sphere"][i], state["fixed_sphere"][i] = sphere, fixed
    state["tabu_sphere"], state["tabu_fixed"], state["tabu_rolling"] = tabu
    state["event"] = state["event_sphere"] = state["event_fixed"] = NONE
    return states


@njit(cache=True)
def _roll(world, radii, centre, pile, states, rules, rng):
    contacts = contact_list(12 * len(radii) + 16)
    c = (centre[0], centre[1], centre[2])
    if states[0].contacts == 1:
        a, n, angle = roll_on_one(world, radii, c, pile, states[0], rules, rng, contacts)
    else:
        a, n, angle = roll_on_two(world, radii, c, pile, states[0], rules, rng, contacts)
    return np.array(a), np.array(n), angle


def roll(world, radii, centre, pile, states, rules, rng):
    """One rotation event of the cluster (world centres (K, 3), radii (K,), its cm) on the
    contacts of ``states[0]`` (one: `roll_on_one`, two: `roll_on_two`), which it updates; returns
    the axis point, the axis direction and the angle."""
    return _roll(np.asarray(world, float), np.asarray(radii, float), np.asarray(centre, float), pile, states,
                 rules, rng)
