"""The one place robotsim compiles: numba's njit with the settings every kernel shares.

cache=True writes the machine code next to the module (or to NUMBA_CACHE_DIR), so only the first process
on a machine pays the compile; error_model="numpy" makes a float division by zero give inf or nan as numpy
does, instead of raising (and keeps the check out of the inner loops). No fastmath: the kernels must give
the same bits as the arithmetic they replace, so no reassociation or fused multiply-adds.
"""

from __future__ import annotations

from typing import Callable, TypeVar

import numba

__all__ = ["njit"]

F = TypeVar("F", bound=Callable)


def njit(function: F) -> F:
    """`function` compiled lazily on first call, cached across processes."""
    return numba.njit(cache=True, error_model="numpy", nogil=True)(function)
