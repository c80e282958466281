"""The one place robotsim compiles: numba's njit with the settings every kernel shares, and its disk cache.

Every kernel compiles lazily, on its first call with new argument types, and is cached on disk. numba's own
cache (cache=True) checks a cached function against its own source file only, not against the kernels it
calls: a caller in one file would keep a stale compiled callee from another. So the cache here is keyed on
every source file of the kernel's package (robotsim/kernels/*.py) and this file: each cache file's name
carries a hash of them all, so editing any kernel makes every kernel miss and compile again, and the files of
other hashes are removed as their replacements are written. Where the files go is numba's choice, unchanged:
NUMBA_CACHE_DIR if set, else __pycache__ beside the sources if writable, else numba's user-wide cache
directory (~/.cache/numba).

A kernel called from another kernel is compiled for that call without the CPython wrapper (which unboxes
every argument and boxes the results for a call from Python, and which a call from compiled code never runs),
by a second dispatcher of its own with cache files of their own; a kernel that Python already called with
the same argument types serves calls from kernels with that code instead.

error_model="numpy" makes a float division by zero give inf or nan as numpy does, instead of raising (and
keeps the check out of the inner loops). No fastmath: nothing is reassociated and nan and inf keep their
meaning, and the same build gives the same bits on the same kind of machine.
"""

from __future__ import annotations

import functools
import glob
import hashlib
import inspect
import os
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar, cast

import numba
import numba.core.caching
import numba.core.registry
import numba.core.sigutils
import numba.core.types

__all__ = ["njit", "sources_key", "is_compiled", "cache_dirs", "signatures", "before_compile"]

F = TypeVar("F", bound=Callable)


@functools.cache
def sources_key(package: str) -> str:
    """A hash (16 hex digits) of every *.py file in the directory `package` and of this file: what a cached
    kernel of that package was compiled from."""
    digest = hashlib.sha256()
    for path in [*sorted(Path(package).glob("*.py")), Path(__file__)]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _package_of(function: Callable) -> str:
    """The directory of `function`'s source file: its kernel package."""
    return os.path.dirname(os.path.abspath(inspect.getfile(function)))


class _PackageKeyedImpl(numba.core.caching.CompileResultCacheImpl):
    """numba's cache of compile results, with file names that carry the hash of the kernel's package."""

    variant = ""  # what tells apart the files of a kernel's code for calls from other kernels (_CalleeImpl)

    def get_filename_base(self, fullname: str, abiflags: str) -> str:
        return f"{super().get_filename_base(fullname, abiflags)}{self.variant}.{sources_key(self._package)}"

    def __init__(self, py_func: Callable) -> None:
        self._package = _package_of(py_func)  # before the base class names the files
        super().__init__(py_func)


# package directory -> the directories its kernels' caches live in (numba's locator chose them; one, normally)
_CACHE_DIRS: dict[str, set[str]] = {}


def cache_dirs(package: str) -> set[str]:
    """The directories the caches of `package`'s kernels (those defined so far) read and write."""
    return set(_CACHE_DIRS.get(package, ()))


def is_compiled(package: str) -> bool:
    """Whether kernels of `package` (a directory) compiled from its present sources are on disk: a cache index
    file carrying sources_key(package) exists where its kernels' caches look. False also before any kernel of
    the package was defined (imported). One directory listing: cheap enough to ask before every run."""
    key = f".{sources_key(package)}.nbi"
    for directory in cache_dirs(package):
        try:
            names = os.listdir(directory)
        except OSError:  # not made yet: nothing was compiled there
            continue
        if any(name.endswith(key) for name in names):
            return True
    return False


class PackageKeyedCache(numba.core.caching.FunctionCache):
    """A kernel's disk cache, valid only for the present sources of its whole package (see the module's text)."""

    _impl_class = _PackageKeyedImpl

    def __init__(self, py_func: Callable) -> None:
        super().__init__(py_func)
        _CACHE_DIRS.setdefault(_package_of(py_func), set()).add(self.cache_path)

    def save_overload(self, sig, data) -> None:  # type: ignore[no-untyped-def]  # numba's signature
        super().save_overload(sig, data)
        self._remove_other_keys()

    def _remove_other_keys(self) -> None:
        """Delete this kernel's cache files of other source hashes (index .nbi and data .nbc)."""
        base = self._impl.filename_base
        name, _, rest = base.rpartition("-")  # "module.qualname", "line.pyXY.key"
        key = rest.rsplit(".", 1)[-1]
        for path in glob.glob(os.path.join(glob.escape(self.cache_path), glob.escape(name) + "-*.nb[ic]")):
            if f".{key}." not in os.path.basename(path):
                try:
                    os.remove(path)
                except OSError:  # another process removed it first, or the directory is read-only
                    pass


class _CalleeImpl(_PackageKeyedImpl):
    variant = ".callee"


class _CalleeCache(PackageKeyedCache):
    """The disk cache of a kernel's code for calls from other kernels, in files of its own."""

    _impl_class = _CalleeImpl


_OPTIONS = {"nopython": True, "boundscheck": None, "error_model": "numpy", "nogil": True, "no_cfunc_wrapper": True}


class _CalleeDispatcher(numba.core.registry.CPUDispatcher):
    """A kernel's code for calls from other kernels only: compiled without the CPython wrapper (the unboxing of
    every argument and boxing of the results, about a third of a small kernel's compile), which such a call
    never runs. Never handed to Python code: a call from Python would find no wrapper."""

    def enable_caching(self) -> None:
        self._cache = _CalleeCache(self.py_func)


# Called with a kernel's name before the kernel compiles (or loads) for a call from Python, when set: what
# robotsim.precompile sets for the length of its block, to share the first run's compiling with a second process.
before_compile: Callable[[str], None] | None = None


class _KernelDispatcher(numba.core.registry.CPUDispatcher):
    """numba's CPU dispatcher whose enable_caching() installs the package-keyed cache, and which compiles for
    a call from another kernel with literal argument types widened, and (unless Python called it with those
    types already) without the CPython wrapper (_CalleeDispatcher)."""

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]  # numba's arguments
        super().__init__(*args, **kwargs)
        self._callee: _CalleeDispatcher | None = None

    def enable_caching(self) -> None:
        self._cache = PackageKeyedCache(self.py_func)

    def compile(self, sig):  # numba's signature
        """numba's compile (a load from the disk cache when it holds the code), after before_compile's hook,
        if one is set, had its say: it may wait for another process compiling this kernel into the cache."""
        hook = before_compile
        if hook is not None:
            hook(self.py_func.__name__)
        return super().compile(sig)

    def for_kernels(self) -> _CalleeDispatcher:
        """The dispatcher of this kernel's code for calls from other kernels (made on first need)."""
        if self._callee is None:
            self._callee = _CalleeDispatcher(py_func=self.py_func, locals=dict(self.locals),
                                             targetoptions={**self.targetoptions, "no_cpython_wrapper": True})
            self._callee.enable_caching()
        return self._callee

    def get_call_template(self, args, kws):
        """numba's call template for a call from compiled code, for the arguments' non-literal types: a kernel
        called with a constant, or with a loop variable that starts as one (numba types it as the constant
        on its first pass), would otherwise compile once more for each such value (no kernel dispatches on
        a literal). Compiled for Python with those types already, that code serves; else for_kernels'."""
        unliteral = numba.core.types.unliteral
        args = tuple(unliteral(arg) for arg in args)
        kws = {name: unliteral(arg) for name, arg in kws.items()}
        _, folded = self.fold_argument_types(args, kws)
        if tuple(folded) in self.overloads:
            return super().get_call_template(args, kws)
        return self.for_kernels().get_call_template(args, kws)

    def all_signatures(self) -> list[tuple]:
        """The signatures compiled or loaded for Python's calls, then those for calls from other kernels."""
        return [*self.signatures, *(self._callee.signatures if self._callee is not None else ())]

    def get_overload(self, sig):
        """The compiled function for `sig` that a call from compiled code links: Python's, else for_kernels'."""
        args, _ = numba.core.sigutils.normalize_signature(sig)
        if tuple(args) in self.overloads:
            return super().get_overload(sig)
        return self.for_kernels().get_overload(sig)


def signatures(kernel: Callable) -> list[tuple]:
    """Every argument-type signature `kernel` (an njit kernel) is compiled or loaded for in this process: for
    calls from Python, then for calls from other kernels (a signature in both was compiled twice)."""
    if not isinstance(kernel, _KernelDispatcher):
        return []
    return kernel.all_signatures()


def njit(function: F) -> F:
    """`function` compiled lazily on first call (nopython), cached on disk keyed on its package's sources."""
    # NUMBA_DISABLE_JIT=1 (to step through a kernel in a debugger): the plain Python function
    if getattr(numba.config, "DISABLE_JIT", False):
        return function
    # what numba.njit(error_model="numpy", nogil=True, no_cfunc_wrapper=True) builds, with the dispatcher class
    # above. no_cfunc_wrapper: numba otherwise builds and compiles a C-callable wrapper of every kernel (for
    # numba.cfunc-style first-class function use, which no caller makes), a part of each kernel's compile.
    dispatcher = _KernelDispatcher(py_func=function, locals={}, targetoptions=dict(_OPTIONS))
    dispatcher.enable_caching()
    # a Dispatcher, called like `function`: that is what callers need to know of it
    return cast(F, dispatcher)
