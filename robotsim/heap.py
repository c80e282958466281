"""Keep the step's freed arrays in the process's heap (glibc), instead of handing them back to the system.

Each control step allocates fresh per-edge arrays (the Measurements ownership rule, docs/laws.md): tens of
thousands of rows when robots pack, a few hundred kilobytes to megabytes each. glibc's malloc serves blocks
above its mmap threshold (128 KB at first, raised on the fly as such blocks are freed) with a fresh mapping
and trims the heap's free top above its trim threshold, so depending on the allocation history a step's
arrays were mapped and unmapped, or the heap grown and trimmed, every step, and every page faulted in anew:
a packed N = 1000 step read 1.6-1.9 ms from one process to the next and 1.5 ms with the thresholds fixed,
N = 10000 13-15 ms against 10 ms (docs/performance.md, "The heap"). Fixed thresholds (what glibc's own
MALLOC_MMAP_THRESHOLD_ and MALLOC_TRIM_THRESHOLD_ variables set) make the freed blocks come back at the next
step, already in memory. The cost: up to TRIM_THRESHOLD of freed heap stays with the process.

A user's own malloc settings (those variables, or glibc tunables) are left alone, and nothing is done where the
C library is not glibc.
"""

from __future__ import annotations

import ctypes
import os
import platform

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_arrays"]

MMAP_THRESHOLD = 64 << 20  # bytes: blocks below this come from the heap (a packed N = 10000 step's largest: ~4 MB)
TRIM_THRESHOLD = 128 << 20  # bytes: the heap's free top is handed back to the system only beyond this
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameter numbers (malloc.h)
_USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_",
                  "MALLOC_ARENA_MAX")
_state: dict[str, bool] = {}


def keep_freed_arrays() -> bool:
    """Fix glibc's mmap and trim thresholds for this process, once; True if they are set (now or before)."""
    if "done" not in _state:
        _state["done"] = _apply()
    return _state["done"]


def _apply() -> bool:
    if any(name in os.environ for name in _USER_SETTINGS) or "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", ""):
        return False  # the user chose
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
