"""Exact, batched 2D quadratic programs: min |u_i - n_i|^2 subject to a box and a few half-planes per robot.

For every robot i (rows of `nominal`) the problem is

    minimise |u - n_i|^2   subject to   |u_x| <= box_i,x,  |u_y| <= box_i,y,   a_k . u <= b_k  (k in K_i)

with a handful of half-planes K_i. It is solved exactly by the incremental (Seidel) method, batched over
robots: start from the optimum over the box (a clip); take the half-planes one slot at a time; a robot whose
current optimum violates its half-plane k moves to the best point on the line a_k . u = b_k that the box and
its half-planes 0..k-1 allow (a clipped 1D problem). Because the objective is strictly convex, the optimum of
a problem with one more constraint is either the old optimum or lies on the new constraint's line, so after
the last slot each row holds the exact optimum. The Python loop runs over constraint slots (at most the
largest K_i), never over robots; slots a robot does not use are padded with 0 . u <= 1.

Half-planes are taken in order of decreasing violation at the box optimum, so the first slots usually
settle the answer: later slots only test the rows that have that many half-planes, and move few of them.
"""

from __future__ import annotations

import numpy as np

from .geometry import dot2

__all__ = ["solve_box_halfplanes", "group_starts"]

TOLERANCE = 1e-12  # m/s: a constraint counts as violated beyond this
_TURN = np.array([-1.0, 1.0])  # (a_y, a_x) * _TURN = a turned by +90 degrees


def group_starts(rows: np.ndarray) -> np.ndarray:
    """Indices where a new value starts in the sorted (C,) `rows` (np.r_ is several times slower)."""
    change = np.empty(len(rows), dtype=bool)
    change[:1] = True
    np.not_equal(rows[1:], rows[:-1], out=change[1:])
    return change.nonzero()[0]


def solve_box_halfplanes(nominal: np.ndarray, box: np.ndarray, rows: np.ndarray, normals: np.ndarray,
                         bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-row projections of `nominal` (N, 2) onto box (N, 2) half-widths intersected with half-planes.

    rows (C,) says which robot constraint c belongs to; normals (C, 2) and bounds (C,) are a_c and b_c.
    Returns (solution (N, 2), infeasible (N,) bool). An infeasible row keeps its box optimum.
    """
    with np.errstate(divide="ignore", invalid="ignore"):  # once: entering it per slot costs more than the slot
        return _solve(nominal, box, rows, normals, bounds)


def _solve(nominal: np.ndarray, box: np.ndarray, rows: np.ndarray, normals: np.ndarray,
           bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nominal = np.asarray(nominal, dtype=float)
    count = len(nominal)
    solution = np.minimum(np.maximum(nominal, -box), box)  # (np.clip's wrapper costs more than the clip)
    infeasible = np.zeros(count, dtype=bool)
    if len(rows) == 0 or count == 0:
        return solution, infeasible
    # Drop half-planes that contain the whole box (support function of the box <= b): they can never bind.
    box_rows = box.take(rows, axis=0)
    support = dot2(np.abs(normals), box_rows)
    keep = (support > bounds).nonzero()[0]
    rows, normals, bounds = rows.take(keep), normals.take(keep, axis=0), bounds.take(keep)
    if len(rows) == 0:
        return solution, infeasible
    # A zero normal with b < 0 cannot be met by any command.
    degenerate = dot2(normals, normals) < 1e-24
    if np.count_nonzero(degenerate):
        infeasible[rows[degenerate]] = True
        rows, normals, bounds = rows[~degenerate], normals[~degenerate], bounds[~degenerate]
    # Only rows whose box optimum violates something need work; the rest are optimal already.
    violation = dot2(normals, solution.take(rows, axis=0)) - bounds
    needy = np.zeros(count, dtype=bool)
    needy[rows[violation > TOLERANCE * (1.0 + np.abs(bounds))]] = True
    keep = needy[rows].nonzero()[0]
    rows, normals = rows.take(keep), normals.take(keep, axis=0)
    bounds, violation = bounds.take(keep), violation.take(keep)
    if len(rows) == 0:
        return solution, infeasible
    # Slot layout: the robots that need work, most violated constraint first.
    # rows arrive sorted by robot; within a robot, most violated first. One float sort does both: the key
    # is the robot plus a number in (0, 1) that falls as the violation grows (ties only affect speed).
    order = (rows + (0.5 - np.arctan(violation) / np.pi)).argsort()
    rows, normals, bounds = rows.take(order), normals.take(order, axis=0), bounds.take(order)
    first = group_starts(rows)  # rows are sorted: each robot's first slot
    active = rows[first]
    per_row = np.empty_like(first)
    per_row[:-1] = first[1:] - first[:-1]
    per_row[-1] = len(rows) - first[-1]
    slot = np.arange(len(rows)) - first.repeat(per_row)
    local = np.arange(len(active)).repeat(per_row)
    slots = int(per_row.max())
    # slot-major, so that one slot of every row is a contiguous (R, 2) block
    A = np.zeros((slots, len(active), 2))
    B = np.empty((slots, len(active)))
    B.fill(1.0)  # padding: 0 . u <= 1
    flat = slot * len(active) + local  # (1D scatters: fancy (slot, row) assignment is several times slower)
    A.reshape(-1)[2 * flat] = normals[:, 0]
    A.reshape(-1)[2 * flat + 1] = normals[:, 1]
    B.reshape(-1)[flat] = bounds
    n = nominal.take(active, axis=0)
    half = box.take(active, axis=0)
    x = solution.take(active, axis=0)
    bad = infeasible[active]
    slack = TOLERANCE * (1.0 + np.abs(B))  # a half-plane counts as violated beyond b + slack
    reach = B + slack
    live = np.arange(len(active))  # the rows with a k-th half-plane (the others are padded there)
    for k in range(slots):
        if k:
            live = live[per_row.take(live) > k]
        Ak, Bk = A[k], B[k]
        hit = live[dot2(Ak.take(live, axis=0), x.take(live, axis=0)) > reach[k].take(live)]
        if hit.size == 0:
            continue
        a = Ak.take(hit, axis=0)
        b = Bk.take(hit)
        a2 = dot2(a, a)
        q = a * (b / a2)[:, None]  # the line's point nearest the origin
        d = a[:, ::-1] * (_TURN * (1.0 / np.sqrt(a2))[:, None])  # unit direction along the line, (-a_y, a_x)
        # the box, both coordinates at once
        half_hit = half.take(hit, axis=0)
        moving = np.abs(d) > 1e-15
        step = np.where(moving, d, 1.0)
        t1 = (-half_hit - q) / step
        t2 = (half_hit - q) / step
        low = np.where(moving, np.minimum(t1, t2), -np.inf)
        high = np.where(moving, np.maximum(t1, t2), np.inf)
        lo = np.maximum(low[:, 0], low[:, 1])  # (reductions over an axis of two are slow: two columns)
        hi = np.minimum(high[:, 0], high[:, 1])
        outside = ~moving & (np.abs(q) > half_hit + TOLERANCE)  # parallel to a side, outside it
        lo[outside[:, 0] | outside[:, 1]] = np.inf
        # the earlier half-planes: (a_j . d) t <= b_j - a_j . q
        if k:
            Aj = A[:k].take(hit, axis=1)
            slope = dot2(Aj, d)
            room = B[:k].take(hit, axis=1) - dot2(Aj, q)
            up = slope > 1e-15
            down = slope < -1e-15
            limit = room / slope
            hi = np.minimum(hi, np.where(up, limit, np.inf).min(axis=0))
            lo = np.maximum(lo, np.where(down, limit, -np.inf).max(axis=0))
            flat_bad = ~up & ~down & (room < -slack[:k].take(hit, axis=1))
            lo[np.logical_or.reduce(flat_bad, axis=0)] = np.inf
        target = dot2(d, n.take(hit, axis=0) - q)
        empty = lo > hi + 1e-12
        t = np.minimum(np.maximum(target, lo), np.maximum(lo, hi))
        moved = q + d * t[:, None]
        if np.count_nonzero(empty):  # infeasible: the row keeps its optimum so far
            moved[empty] = x.take(hit[empty], axis=0)
            bad[hit[empty]] = True
        x[hit] = moved
    solution[active] = x
    infeasible[active] = bad
    return solution, infeasible
