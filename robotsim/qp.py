"""Exact, batched 2D quadratic programs: min |u_i - n_i|^2 subject to a box and a few half-planes per robot.

For every robot i (rows of `nominal`) the problem is

    minimise |u - n_i|^2   subject to   |u_x| <= box_i,x,  |u_y| <= box_i,y,   a_k . u <= b_k  (k in K_i)

with a handful of half-planes K_i. It is solved exactly by the incremental (Seidel) method, one robot at a
time in compiled code (numba): start from the optimum over the box (a clip); take the half-planes one at a
time; if the current optimum violates half-plane k, move to the best point on the line a_k . u = b_k that
the box and half-planes 0..k-1 allow (a clipped 1D problem). Because the objective is strictly convex, the
optimum of a problem with one more constraint is either the old optimum or lies on the new constraint's
line, so after the last half-plane the robot holds the exact optimum.

Half-planes are taken in order of decreasing violation at the box optimum, so the first ones usually settle
the answer and the later ones are only tested. Half-planes that contain the whole box are dropped first.

(An earlier version ran the same method batched over robots with numpy, one Python pass per constraint
slot; in packed clusters, a dozen half-planes per robot, that cost about 3 ms a step at N = 1000, almost all
of it numpy call overhead. The compiled loop does the same arithmetic in the same order.)
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["solve_box_halfplanes", "group_starts", "solve_one", "TOLERANCE"]

TOLERANCE = 1e-12  # m/s: a constraint counts as violated beyond this
PARALLEL = 1e-15  # a direction component (or slope) below this counts as zero


def group_starts(rows: np.ndarray) -> np.ndarray:
    """Indices where a new value starts in the sorted (C,) `rows` (np.r_ is several times slower)."""
    change = np.empty(len(rows), dtype=bool)
    change[:1] = True
    np.not_equal(rows[1:], rows[:-1], out=change[1:])
    return change.nonzero()[0]


def solve_box_halfplanes(nominal: np.ndarray, box: np.ndarray, rows: np.ndarray, normals: np.ndarray,
                         bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-row projections of `nominal` (N, 2) onto box (N, 2) half-widths intersected with half-planes.

    rows (C,) says which robot constraint c belongs to (any order); normals (C, 2) and bounds (C,) are a_c
    and b_c. Returns (solution (N, 2), infeasible (N,) bool). An infeasible row keeps its optimum over the
    box and the half-planes taken before the one that emptied it.
    """
    nominal = np.ascontiguousarray(nominal, dtype=np.float64).reshape(-1, 2)
    box = np.ascontiguousarray(box, dtype=np.float64).reshape(-1, 2)
    rows = np.ascontiguousarray(rows, dtype=np.int64).reshape(-1)
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 2)
    bounds = np.ascontiguousarray(bounds, dtype=np.float64).reshape(-1)
    if len(box) != len(nominal) or len(normals) != len(rows) or len(bounds) != len(rows):
        raise ValueError(f"shapes do not match: nominal {nominal.shape}, box {box.shape}, rows {rows.shape}, "
                         f"normals {normals.shape}, bounds {bounds.shape}")
    if len(rows) and (rows.min() < 0 or rows.max() >= len(nominal)):
        raise ValueError(f"rows must index the {len(nominal)} rows of nominal")
    solution = np.empty_like(nominal)
    infeasible = np.zeros(len(nominal), dtype=np.bool_)
    _solve_all(nominal, box, rows, normals, bounds, solution, infeasible)
    return solution, infeasible


@njit
def _solve_all(nominal, box, rows, normals, bounds, solution, infeasible):  # pragma: no cover - compiled
    """Group the constraints by row (a stable counting sort) and solve every row."""
    n = nominal.shape[0]
    count = np.zeros(n + 1, dtype=np.int64)
    for c in range(rows.shape[0]):
        count[rows[c] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    fill = count[:n].copy()
    a = np.empty((rows.shape[0], 2))
    b = np.empty(rows.shape[0])
    for c in range(rows.shape[0]):
        slot = fill[rows[c]]
        fill[rows[c]] += 1
        a[slot, 0] = normals[c, 0]
        a[slot, 1] = normals[c, 1]
        b[slot] = bounds[c]
    work_a = np.empty((rows.shape[0], 2))
    work_b = np.empty(rows.shape[0])
    key = np.empty(rows.shape[0])
    for i in range(n):
        start, stop = count[i], count[i + 1]
        x, y, bad = solve_one(nominal[i, 0], nominal[i, 1], box[i, 0], box[i, 1], a[start:stop], b[start:stop],
                              float(i), work_a, work_b, key)
        solution[i, 0] = x
        solution[i, 1] = y
        infeasible[i] = bad


@njit
def solve_one(nx, ny, hx, hy, a, b, tie, work_a, work_b, key):  # pragma: no cover - compiled
    """The exact optimum (x, y, infeasible) of one robot's problem: nominal (nx, ny), box half-widths
    (hx, hy), half-planes a (K, 2) . u <= b (K,). work_a, work_b, key are scratch of at least K rows;
    `tie` is the robot's number, which the ordering key adds (as the batched numpy solver's sort did)."""
    x = min(max(nx, -hx), hx)
    y = min(max(ny, -hy), hy)
    bad = False
    count = 0
    needy = False
    for c in range(a.shape[0]):
        ax, ay, bc = a[c, 0], a[c, 1], b[c]
        if not abs(ax) * hx + abs(ay) * hy > bc:
            continue  # the half-plane holds on the whole box: it can never bind
        if ax * ax + ay * ay < 1e-24:
            bad = True  # a zero normal with b < 0: no command meets it
            continue
        violation = ax * x + ay * y - bc
        if violation > TOLERANCE * (1.0 + abs(bc)):
            needy = True
        # insertion by decreasing violation (stable: ties keep their order)
        k = tie + (0.5 - math.atan(violation) / math.pi)
        j = count
        while j > 0 and key[j - 1] > k:
            key[j] = key[j - 1]
            work_a[j, 0] = work_a[j - 1, 0]
            work_a[j, 1] = work_a[j - 1, 1]
            work_b[j] = work_b[j - 1]
            j -= 1
        key[j] = k
        work_a[j, 0] = ax
        work_a[j, 1] = ay
        work_b[j] = bc
        count += 1
    if not needy:
        return x, y, bad
    for k in range(count):
        ax, ay, bk = work_a[k, 0], work_a[k, 1], work_b[k]
        if not ax * x + ay * y > bk + TOLERANCE * (1.0 + abs(bk)):
            continue
        a2 = ax * ax + ay * ay
        ratio = bk / a2
        qx, qy = ax * ratio, ay * ratio  # the line's point nearest the origin
        s = 1.0 / math.sqrt(a2)
        dx, dy = ay * -s, ax * s  # unit direction along the line, (-a_y, a_x)
        lo, hi = -math.inf, math.inf
        outside = False
        if abs(dx) > PARALLEL:
            t1, t2 = (-hx - qx) / dx, (hx - qx) / dx
            lo, hi = min(t1, t2), max(t1, t2)
        elif abs(qx) > hx + TOLERANCE:
            outside = True
        if abs(dy) > PARALLEL:
            t1, t2 = (-hy - qy) / dy, (hy - qy) / dy
            lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
        elif abs(qy) > hy + TOLERANCE:
            outside = True
        if outside:
            lo = math.inf
        for j in range(k):  # the earlier half-planes: (a_j . d) t <= b_j - a_j . q
            bx, by, bj = work_a[j, 0], work_a[j, 1], work_b[j]
            slope = bx * dx + by * dy
            room = bj - (bx * qx + by * qy)
            if slope > PARALLEL:
                hi = min(hi, room / slope)
            elif slope < -PARALLEL:
                lo = max(lo, room / slope)
            elif room < -TOLERANCE * (1.0 + abs(bj)):
                lo = math.inf
        if lo > hi + 1e-12:
            bad = True  # infeasible: the row keeps its optimum so far
            continue
        target = dx * (nx - qx) + dy * (ny - qy)
        t = min(max(target, lo), max(lo, hi))
        x, y = qx + dx * t, qy + dy * t
    return x, y, bad
