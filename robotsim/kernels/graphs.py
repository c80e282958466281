"""Measured graphs: the counts and the directed spanning tree of one step's edges."""

from __future__ import annotations

import numpy as np

from .._jit import njit


@njit
def graph_counts(count, receiver, sender):  # pragma: no cover - compiled
    """(blind, unseen, spanning tree) of `count` robots and edges "receiver[e] measured sender[e]", in O(N + E).

    blind: robots that measured no one (in-degree 0); unseen: robots no one measured (out-degree 0);
    spanning tree: some robot reaches every robot along sender -> receiver edges. The edges are grouped by
    sender (a counting sort) and searched from each robot not reached yet: the last robot a search starts
    from reaches every robot if any robot does (it is then a root: every earlier search's robots are among
    what a root reaches, so a root's search would have been the last), which one more search from it
    checks. Edges may come in any order and more than once."""
    # (loops rather than np.zeros, slices and fills: each array operation is code numba compiles, a second of
    # a first run's compiling in all, for nothing a loop does not do as fast here)
    edges = receiver.shape[0]
    if count <= 0:
        return 0, 0, False
    start = np.empty(count + 1, dtype=np.int64)
    measured = np.empty(count, dtype=np.int64)
    seen = np.empty(count, dtype=np.int64)
    fill = np.empty(count, dtype=np.int64)
    for i in range(count):
        start[i] = 0
        measured[i] = 0
        seen[i] = 0
    start[count] = 0
    for e in range(edges):
        start[sender[e] + 1] += 1
        measured[receiver[e]] = 1
    blind = unseen = 0
    for i in range(count):
        blind += 1 - measured[i]
        unseen += start[i + 1] == 0
        start[i + 1] += start[i]
        fill[i] = start[i]
    reached_by = np.empty(edges, dtype=np.int64)  # each sender's receivers, grouped by sender
    for e in range(edges):
        s = sender[e]
        reached_by[fill[s]] = receiver[e]
        fill[s] += 1
    stack = np.empty(count, dtype=np.int64)
    last = 0
    for robot in range(count):
        if not seen[robot]:
            last = robot
            _search(robot, start, reached_by, seen, stack)
    for i in range(count):
        seen[i] = 0
    return blind, unseen, _search(last, start, reached_by, seen, stack) == count


@njit
def _search(first, start, reached_by, seen, stack):  # pragma: no cover - compiled
    """Mark in `seen` (1) every robot `first` reaches (itself included) not marked yet; returns how many."""
    seen[first] = 1
    stack[0] = first
    top, marked = 1, 1
    while top:
        top -= 1
        robot = stack[top]
        for k in range(start[robot], start[robot + 1]):
            other = reached_by[k]
            if not seen[other]:
                seen[other] = 1
                stack[top] = other
                top += 1
                marked += 1
    return marked
