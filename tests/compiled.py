"""Inner kernels (`sdbd.jit.helper`, no Python entry point) made callable from tests.

``from_python(f)`` compiles a one-line kernel that calls ``f`` with the same arguments, so the
test runs the helper's own compiled code. ``python_view(module)`` wraps a module the same way:
its helpers come back callable, everything else unchanged.
"""

from __future__ import annotations

import functools
import types

from numba import njit

from sdbd.jit import HelperDispatcher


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
