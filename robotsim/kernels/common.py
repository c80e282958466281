"""Kernels several domains share: grouping rows by value, angle wrapping, complex turns."""

from __future__ import annotations

import numpy as np

from .._jit import njit

_TWO_PI = 2 * np.pi
_INVERSE_TWO_PI = 1.0 / _TWO_PI


@njit
def group_by(rows, n):  # pragma: no cover - compiled
    """(n + 1,) int64 offsets and (C,) int64 order grouping the (C,) `rows` (values 0..n-1) by value, stably."""
    start = np.zeros(n + 1, dtype=np.int64)
    for c in range(rows.shape[0]):
        start[rows[c] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:n].copy()
    order = np.empty(rows.shape[0], dtype=np.int64)
    for c in range(rows.shape[0]):
        order[fill[rows[c]]] = c
        fill[rows[c]] += 1
    return start, order


@njit
def _run_starts(rows, n):  # pragma: no cover - compiled
    """(n + 1,) int64 offsets of each value's run in the (C,) `rows` and whether rows ascend, in one pass.

    (n + 1,) offsets of each value's run in `rows` (values in 0..n-1), and whether rows ascend, in one
    pass: for ascending rows, rows start[i] .. start[i + 1] - 1 hold value i, what group_by's counting
    gives (for others the offsets mean nothing). Each row stores its own end, start[rows[c] + 1] = c + 1
    (the last store of a run wins), and the runs of absent values are filled from the left: no count
    through memory (an increment of the same counter row after row waits for its own store every row),
    and one pass over rows that are cold in cache (a pass to check the order, then one to count, cost
    more in a run than the work itself)."""
    start = np.zeros(n + 1, dtype=np.int64)
    ascending = True
    previous = rows[0] if rows.shape[0] else 0
    for c in range(rows.shape[0]):
        value = rows[c]
        ascending &= previous <= value
        previous = value
        start[np.uint64(value + 1)] = c + 1  # unsigned: no negative-index fix-up
    last = 0
    for i in range(n):
        last = max(last, start[i + 1])
        start[i + 1] = last
    return start, ascending


@njit
def _wrap(angle):  # pragma: no cover - compiled
    """One angle (rad) wrapped to (-pi, pi], as robotsim.geometry.wrap_angle wraps it.

    robotsim.geometry.wrap_angle of one angle, the same operations: to (-pi, pi]."""
    wrapped = angle - _TWO_PI * np.rint(angle * _INVERSE_TWO_PI)
    if wrapped <= -np.pi:
        wrapped += _TWO_PI
    if wrapped > np.pi:
        wrapped -= _TWO_PI
    return wrapped


@njit
def _turn_into(x, y, tr, ti):  # pragma: no cover - compiled
    """The complex product (x + iy)(tr + i ti) as a pair of floats (a rotation when |t| = 1)."""
    return x * tr - y * ti, x * ti + y * tr
