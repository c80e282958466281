"""The one place robotsim compiles: numba's njit with the settings every kernel shares.

cache=True writes the machine code next to the module (or to NUMBA_CACHE_DIR), so only the first process
on a machine pays the compile; error_model="numpy" makes a float division by zero give inf or nan as numpy
does, instead of raising (and keeps the check out of the inner loops). No fastmath: the kernels must give
the same bits as the arithmetic they replace, so nothing is reassociated, and a multiply-add is fused only
where a kernel asks for it (fma, below).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from typing import TypeVar, cast

import numba
import numba.extending

__all__ = ["njit", "fma"]

F = TypeVar("F", bound=Callable)


def njit(function: F) -> F:
    """`function` compiled lazily on first call, cached across processes."""
    # a Dispatcher, called like `function`: that is what callers need to know of it
    return cast(F, numba.njit(cache=True, error_model="numpy", nogil=True)(function))


def _exact_fma(a: float, b: float, c: float) -> float:
    """a * b + c rounded once, in Python (Fraction arithmetic is exact; its float() rounds correctly)."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c
    return float(Fraction(a) * Fraction(b) + Fraction(c))


@numba.extending.intrinsic
def _fma(_typingctx, _a, _b, _c):  # pragma: no cover - compiled (the arguments are numba types, unused)
    """a * b + c rounded once (LLVM's llvm.fma: the CPU's fused multiply-add, or an exact software one).

    numpy's complex product uses fused multiply-adds where the CPU has them ((a + ib)(c + id) has real part
    fma(a, c, -(b d)) and imaginary part fma(a, d, b c)); kernels that replace such products use this, so
    they give the same bits, and the same bits on every CPU."""
    signature = numba.types.float64(numba.types.float64, numba.types.float64, numba.types.float64)

    def codegen(_context, builder, _sig, args):
        return builder.fma(*args)

    return signature, codegen


# With NUMBA_DISABLE_JIT=1 (to step through a kernel in a debugger) the kernels run as Python, which cannot
# call an LLVM intrinsic: the exact Python version stands in.
# (_fma is typed by numba as its typing function, typingctx included; to callers it takes three floats.)
fma: Callable[[float, float, float], float] = (
    _exact_fma if getattr(numba.config, "DISABLE_JIT", False) else cast(Callable[[float, float, float], float], _fma))
