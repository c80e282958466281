"""The one place robotsim compiles: numba's njit with the settings every kernel shares.

cache=True writes the machine code next to the module (or to NUMBA_CACHE_DIR), so only the first process
on a machine pays the compile; error_model="numpy" makes a float division by zero give inf or nan as numpy
does, instead of raising (and keeps the check out of the inner loops). No fastmath: the kernels must give
the same bits as the arithmetic they replace, so nothing is reassociated, and a multiply-add is fused only
where a kernel asks for it (fma, below).

Loading the first cached kernel sets up numba's CPU target (its typing and lowering registries, about 0.2 s of
CPU in every process). Part of that set-up is numba's probe for BLAS (numba.np.arraymath imports
scipy.linalg.cython_blas, to know whether its np.dot may call BLAS), and importing scipy.linalg costs about
0.13 s of CPU more: more than half the set-up, for kernels that call no BLAS. `_SkipNumbasBlasProbe` answers
that one probe "no BLAS" when scipy.linalg is not loaded yet (see its docstring for what that changes).
"""

from __future__ import annotations

import importlib.abc
import math
import sys
from collections.abc import Callable, Sequence
from fractions import Fraction
from types import FrameType, ModuleType
from typing import TypeVar, cast

import numba
import numba.extending

__all__ = ["njit", "fma"]

F = TypeVar("F", bound=Callable)

PROBING_MODULE = "numba.np.arraymath"  # numba's module whose import probes for BLAS (its _HAVE_BLAS)
PROBED_MODULE = "scipy.linalg"  # it imports scipy.linalg.cython_blas; a finder sees the parent package first


class _SkipNumbasBlasProbe(importlib.abc.MetaPathFinder):
    """An import hook that fails one import: numba's BLAS probe, scipy.linalg imported from numba.np.arraymath's
    import on this thread (another thread's import of scipy.linalg goes through).

    numba then records that it has no BLAS (numba.np.arraymath._HAVE_BLAS), which changes one thing: np.convolve
    and np.correlate in code numba compiles later in this process sum with a plain loop. robotsim's kernels
    call neither, nor np.dot. numba's linear algebra (np.dot, np.linalg in a user's own numba code) is
    unaffected: it imports scipy.linalg itself when it compiles, and the hook is gone by then (it removes itself
    after the probe, and never acts when scipy.linalg is loaded already, as the probe then costs nothing; nor
    when anything but the probe is the first to import scipy.linalg)."""

    def find_spec(self, fullname: str, path: Sequence[str] | None,  # noqa: ARG002 - the finder protocol
                  target: ModuleType | None = None) -> None:  # noqa: ARG002
        if fullname != PROBED_MODULE:
            return None
        _remove_blas_hook()  # asked once (a finder is asked only while scipy.linalg is not loaded)
        if _imported_from(PROBING_MODULE):
            raise ImportError(f"{PROBED_MODULE} not loaded for numba's BLAS probe (robotsim._jit)", name=fullname)
        return None


def _imported_from(module: str) -> bool:
    """True when code of `module` is on this thread's stack (its import is running here, not in another thread)."""
    frame: FrameType | None = sys._getframe(1)
    while frame is not None:
        if frame.f_globals.get("__name__") == module:
            return True
        frame = frame.f_back
    return False


_BLAS_HOOK = _SkipNumbasBlasProbe()


def _remove_blas_hook() -> None:
    try:
        sys.meta_path.remove(_BLAS_HOOK)
    except ValueError:  # removed already (by another thread's import)
        pass


if PROBING_MODULE not in sys.modules:  # numba's target is not set up yet in this process
    sys.meta_path.insert(0, _BLAS_HOOK)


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
