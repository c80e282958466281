"""The box-and-half-plane QP of the safety filter, solved exactly, one robot at a time.

For every robot i the problem is

    minimise |u - n_i|^2   subject to   |u_x| <= box_i,x,  |u_y| <= box_i,y,   a_k . u <= b_k  (k in K_i)

with a handful of half-planes K_i. It is solved exactly by the incremental (Seidel) method: start from the
optimum over the box (a clip); take the half-planes one at a time; if the current optimum violates half-plane
k, move to the best point on the line a_k . u = b_k that the box and half-planes 0..k-1 allow (a clipped 1D
problem). Because the objective is strictly convex, the optimum of a problem with one more constraint is
either the old optimum or lies on the new constraint's line, so after the last half-plane the robot holds the
exact optimum.

Half-planes are taken in order of decreasing violation at the box optimum, so the first ones usually settle
the answer and the later ones are only tested. Half-planes that contain the whole box are dropped first.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

TOLERANCE = 1e-12  # m/s: a constraint counts as violated beyond this
PARALLEL = 1e-15  # a direction component (or slope) below this counts as zero


@njit
def solve_one(nx, ny, hx, hy, a, b, first, stop, work_a, work_b, key):  # pragma: no cover - compiled
    """The exact optimum (x, y) (m/s) and infeasible flag of one robot's QP over rows first..stop-1.

    nominal (nx, ny), box half-widths (hx, hy), half-planes a[c] . u <= b[c] for the K rows c =
    first..stop-1 of a (C, 2) and b (C,); work_a, work_b, key are scratch of at least 2K rows. The
    half-planes are taken in order of decreasing violation at the box optimum (stably; a nan violation
    last), each row's place counted without branches (how many rows have a larger violation, or an equal
    one earlier): an insertion sort mispredicts a branch per row, which costs more than the solve itself."""
    x = min(max(nx, -hx), hx)
    y = min(max(ny, -hy), hy)
    bad = False
    needy = False
    rows = stop - first
    count = 0
    for c in range(first, stop):  # the half-planes that can bind, kept in input order in scratch rows K..2K-1
        uc = np.uint64(c)  # unsigned: indexing without the negative-index fix-up
        ax, ay, bc = a[uc, 0], a[uc, 1], b[uc]
        binds = abs(ax) * hx + abs(ay) * hy > bc  # else it holds on the whole box: it can never bind
        zero = ax * ax + ay * ay < 1e-24
        bad |= binds & zero  # a zero normal with b < 0: no command meets it
        keep = binds & (not zero)
        violation = ax * x + ay * y - bc
        needy |= keep & (violation > TOLERANCE * (1.0 + abs(bc)))  # is the box optimum violated at all?
        kept = np.uint64(rows + count)  # every row is written, the kept ones advance: no branch to mispredict
        key[kept] = violation if violation == violation else -math.inf  # nan: never binds, sorts last
        work_a[kept, 0] = ax
        work_a[kept, 1] = ay
        work_b[kept] = bc
        count += keep
    if not needy:
        return x, y, bad
    return _ordered_solve(nx, ny, hx, hy, x, y, bad, rows, count, work_a, work_b, key)


@njit
def _ordered_solve(nx, ny, hx, hy, x, y, bad, rows, count, work_a, work_b, key):  # pragma: no cover - compiled
    """solve_one after its first pass: order the binding half-planes, then Seidel's pass; (x, y, infeasible).

    The `count` half-planes that can bind are in scratch rows rows..rows + count - 1 (input order; key
    their violations at the box optimum (x, y)); they are ordered into rows 0..count-1 and solved by
    Seidel's pass from (x, y); `bad`: infeasible so far."""
    for c in range(count):  # each row's place by decreasing violation, stable
        source = np.uint64(rows + c)  # unsigned: indexing without the negative-index fix-up
        violation = key[source]
        place = 0
        for d in range(count):
            other = key[np.uint64(rows + d)]
            place += (other > violation) | ((other == violation) & (d < c))
        target = np.uint64(place)
        key[target] = violation
        work_a[target, 0] = work_a[source, 0]
        work_a[target, 1] = work_a[source, 1]
        work_b[target] = work_b[source]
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
