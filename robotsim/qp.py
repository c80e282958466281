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
settle the answer; a row whose optimum so far meets all its later half-planes is finished early.
"""

from __future__ import annotations

import numpy as np

__all__ = ["solve_box_halfplanes"]

TOLERANCE = 1e-12  # m/s: a constraint counts as violated beyond this


def solve_box_halfplanes(nominal: np.ndarray, box: np.ndarray, rows: np.ndarray, normals: np.ndarray,
                         bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-row projections of `nominal` (N, 2) onto box (N, 2) half-widths intersected with half-planes.

    rows (C,) says which robot constraint c belongs to; normals (C, 2) and bounds (C,) are a_c and b_c.
    Returns (solution (N, 2), infeasible (N,) bool). An infeasible row keeps its box optimum.
    """
    nominal = np.asarray(nominal, dtype=float)
    count = len(nominal)
    solution = np.clip(nominal, -box, box)
    infeasible = np.zeros(count, dtype=bool)
    if len(rows) == 0 or count == 0:
        return solution, infeasible
    # Drop half-planes that contain the whole box (support function of the box <= b): they can never bind.
    support = np.abs(normals[:, 0]) * box[rows, 0] + np.abs(normals[:, 1]) * box[rows, 1]
    keep = support > bounds
    rows, normals, bounds = rows[keep], normals[keep], bounds[keep]
    if len(rows) == 0:
        return solution, infeasible
    # A zero normal with b < 0 cannot be met by any command.
    norm2 = normals[:, 0] ** 2 + normals[:, 1] ** 2
    degenerate = norm2 < 1e-24
    if degenerate.any():
        infeasible[rows[degenerate]] = True
        rows, normals, bounds, norm2 = rows[~degenerate], normals[~degenerate], bounds[~degenerate], \
            norm2[~degenerate]
    # Only rows whose box optimum violates something need work; the rest are optimal already.
    violation = np.einsum("ij,ij->i", normals, solution[rows]) - bounds
    needy = np.zeros(count, dtype=bool)
    needy[rows[violation > TOLERANCE * (1.0 + np.abs(bounds))]] = True
    keep = needy[rows]
    rows, normals, bounds, norm2, violation = rows[keep], normals[keep], bounds[keep], norm2[keep], violation[keep]
    if len(rows) == 0:
        return solution, infeasible
    # Slot layout: the robots that need work, most violated constraint first.
    order = np.lexsort((-violation, rows))
    rows, normals, bounds, norm2 = rows[order], normals[order], bounds[order], norm2[order]
    active, first, per_row = np.unique(rows, return_index=True, return_counts=True)
    slot = np.arange(len(rows)) - np.repeat(first, per_row)
    local = np.repeat(np.arange(len(active)), per_row)
    slots = int(per_row.max())
    A = np.zeros((len(active), slots, 2))
    B = np.ones((len(active), slots))
    A[local, slot] = normals
    B[local, slot] = bounds
    n = nominal[active]
    half = box[active]
    x = solution[active]
    bad = infeasible[active]
    live = np.arange(len(active))  # rows that may still violate a later slot
    for k in range(slots):
        if k in (2, 4, 8, 16, 32, 64):
            # Rows whose optimum over slots < k meets every later slot are finished (exact: nothing binds).
            later = np.einsum("ikj,ij->ik", A[live, k:], x[live]) - B[live, k:]
            live = live[(later > TOLERANCE * (1.0 + np.abs(B[live, k:]))).any(axis=1)]
            if live.size == 0:
                break
        ak = A[live, k]
        hit = live[np.einsum("ij,ij->i", ak, x[live]) - B[live, k] > TOLERANCE * (1.0 + np.abs(B[live, k]))]
        if hit.size == 0:
            continue
        a = A[hit, k]
        b = B[hit, k]
        a2 = a[:, 0] ** 2 + a[:, 1] ** 2
        q = a * (b / a2)[:, None]  # the line's point nearest the origin
        d = np.stack((-a[:, 1], a[:, 0]), axis=1) / np.sqrt(a2)[:, None]  # unit direction along the line
        lo = np.full(hit.size, -np.inf)
        hi = np.full(hit.size, np.inf)
        # the box, coordinate by coordinate
        for axis in range(2):
            da = d[:, axis]
            qa = q[:, axis]
            w = half[hit, axis]
            moving = np.abs(da) > 1e-15
            t1 = np.where(moving, (-w - qa) / np.where(moving, da, 1.0), -np.inf)
            t2 = np.where(moving, (w - qa) / np.where(moving, da, 1.0), np.inf)
            lo = np.maximum(lo, np.minimum(t1, t2))
            hi = np.minimum(hi, np.maximum(t1, t2))
            outside = ~moving & (np.abs(qa) > w + TOLERANCE)
            lo[outside] = np.inf
        # the earlier half-planes: (a_j . d) t <= b_j - a_j . q
        if k:
            Aj = A[hit, :k]
            slope = np.einsum("ikj,ij->ik", Aj, d)
            room = B[hit, :k] - np.einsum("ikj,ij->ik", Aj, q)
            up = slope > 1e-15
            down = slope < -1e-15
            with np.errstate(divide="ignore", invalid="ignore"):
                limit = room / slope
            hi = np.minimum(hi, np.where(up, limit, np.inf).min(axis=1))
            lo = np.maximum(lo, np.where(down, limit, -np.inf).max(axis=1))
            flat_bad = (~up & ~down & (room < -TOLERANCE * (1.0 + np.abs(B[hit, :k])))).any(axis=1)
            lo[flat_bad] = np.inf
        target = np.einsum("ij,ij->i", d, n[hit] - q)
        empty = lo > hi + 1e-12
        t = np.clip(target, lo, np.maximum(lo, hi))
        t = np.where(empty, 0.0, t)
        x[hit] = np.where(empty[:, None], x[hit], q + d * t[:, None])
        bad[hit] |= empty
    solution[active] = x
    infeasible[active] = bad
    return solution, infeasible
