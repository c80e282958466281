"""robotsim.kernels, loaded on first use and then kept.

Validating a world (`robotsim check`) must not load numba and the compiled kernels, so the modules that call
them import them when a step first needs them; an import statement on every call would cost a step a few
microseconds, so the module is looked up once.
"""

from __future__ import annotations

from functools import cache
from types import ModuleType


@cache
def kernels() -> ModuleType:
    """The robotsim.kernels module, imported on the first call."""
    from . import kernels as module

    return module
