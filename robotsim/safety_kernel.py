"""The safety filter's per-robot work in one compiled pass (numba): the slide QP, the deadlock rule, the
unicycle projection.

robotsim.safety builds the barrier half-planes (arrays over constraints) and says what the rule means; this
module runs it, robot by robot, in compiled code, so that a step is a handful of calls whatever N and
however packed the robots are. For robot i, with its half-planes a . u <= b (normals z, the sensed offsets):

1. slide: the exact QP  min |u - u_nom|^2  over the disc's box |u_x|, |u_y| <= max_speed and the half-planes
   (robotsim.qp.solve_one); if it is infeasible (started inside a margin), again with b relaxed to max(b, 0).
2. deadlock: i is blocked when its nominal command exceeds DEADLOCK_FLOOR max_speed and the slide keeps less
   than DEADLOCK_KEPT of it (or it is escaping already); not if a touching robot sits on its goal, nor if it
   is in a pocket (touching robots ahead of it on both sides of the line to its goal). A blocked robot's
   blocker is the touching robot most directly in the way of its command; it slides round it at full speed
   on the side already chosen, else the goal's side, else the traffic convention; the escape is filtered by
   the same QP and kept where it frees the robot more than its own command (or, once started, at all).
3. unicycle: min |u - wanted|^2 s.t. z_x u_x <= b and the box, separable: u_x clipped to the interval the
   half-planes allow (relaxed as in 1 if empty), u_y clipped to l max_turn_rate.

The arithmetic is that of the numpy code it replaced, operation for operation, so trajectories are the same
bits (tests/test_determinism.py holds recordings of every shipped world made with the numpy path).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .qp import solve_one

__all__ = ["filter_commands", "group_by"]

DEADLOCK_KEPT = 0.1  # a robot is blocked when the filter keeps less than this share of its command
DEADLOCK_FLOOR = 0.02  # blocked only if the nominal command exceeds this share of max_speed
POCKET_STEP = 0.25  # a touching robot is ahead when it is this many contact distances nearer the goal
GOAL_TAKEN = 1.0  # a goal within this many contact distances D+ of the blocking robot's centre is taken
AHEAD_SLOPE = 1e-12  # |z_x| below this: a sensed robot abeam, which no forward speed brings nearer


@njit
def group_by(rows, n):  # pragma: no cover - compiled
    """(n + 1,) offsets and (C,) order that group `rows` (values in 0..n-1) by value, keeping their order
    within a group (a counting sort)."""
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
def _qp(nx, ny, h, a, b, tie, relaxed_tie, work_a, work_b, key, relaxed_b):  # pragma: no cover - compiled
    """slide QP of one robot over the box |u| <= h per axis, retried with b relaxed to max(b, 0) if empty:
    (x, y, was infeasible)."""
    x, y, bad = solve_one(nx, ny, h, h, a, b, tie, work_a, work_b, key)
    if bad:
        for c in range(b.shape[0]):
            relaxed_b[c] = max(b[c], 0.0)
        x, y, _ = solve_one(nx, ny, h, h, a, relaxed_b[:b.shape[0]], relaxed_tie, work_a, work_b, key)
    return x, y, bad


@njit
def filter_commands(u, targets, has_targets, max_speed, turn_box, rows, normals, bounds, near_receiver, near_z,
                    pair_distance, pair_dist, touching, convention, side_memory, until, step,
                    escape_steps, out):  # pragma: no cover - compiled
    """Filtered commands into out (N, 2); returns (robots changed, robots blocked, robots relaxed in the
    unicycle step). rows (C,) must be sorted; near_* (P,) are the proximity pairs; side_memory and until
    (N,) are the deadlock rule's memory, updated in place; step is this step's number."""
    n = u.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    for c in range(rows.shape[0]):
        start[rows[c] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    pair_start, pair_order = group_by(near_receiver, n)
    work_a = np.empty((rows.shape[0], 2))
    work_b = np.empty(rows.shape[0])
    key = np.empty(rows.shape[0])
    relaxed_b = np.empty(rows.shape[0])
    changed = 0
    blocked_count = 0
    relaxed_count = 0
    infeasible_slide = 0  # robots whose slide was infeasible so far (the relaxed solve's row number)
    sub_count = 0  # blocked robots so far (the escape solve's row number)
    infeasible_escape = 0
    for i in range(n):
        c0, c1 = start[i], start[i + 1]
        a = normals[c0:c1]
        b = bounds[c0:c1]
        vmax = max_speed[i]
        ux, uy = u[i, 0], u[i, 1]
        # 1. the slide
        sx, sy, bad = _qp(ux, uy, vmax, a, b, float(i), float(infeasible_slide), work_a, work_b, key, relaxed_b)
        if bad:
            infeasible_slide += 1
        # 2. the deadlock rule
        nominal = math.hypot(ux, uy)
        kept = math.hypot(sx, sy)
        escaping = until[i] >= step
        blocked = nominal > DEADLOCK_FLOOR * vmax and (kept < DEADLOCK_KEPT * nominal or escaping)
        if has_targets:
            gx, gy = targets[i, 0], targets[i, 1]
        else:
            gx, gy = ux, uy
        p0, p1 = pair_start[i], pair_start[i + 1]
        if blocked and has_targets:  # a touching robot sits on the goal: the cluster is packed there
            for q in range(p0, p1):
                p = pair_order[q]
                if touching[p] and math.hypot(gx - near_z[p, 0], gy - near_z[p, 1]) < GOAL_TAKEN * pair_distance[p]:
                    blocked = False
                    break
        if blocked:  # a pocket: touching robots ahead on both sides of the line to the goal
            left = right = False
            goal_distance = math.hypot(gx, gy)
            for q in range(p0, p1):
                p = pair_order[q]
                if not touching[p]:
                    continue
                zx, zy = near_z[p, 0], near_z[p, 1]
                if math.hypot(gx - zx, gy - zy) < goal_distance - POCKET_STEP * pair_distance[p]:
                    cross = gx * zy - gy * zx
                    if cross > 0:
                        left = True
                    elif cross < 0:
                        right = True
            if left and right:
                blocked = False
        if blocked:
            local = float(sub_count)
            sub_count += 1
            # the blocker: the touching robot most directly in the way of the command
            scale = max(nominal, 1e-12)
            dx, dy = ux / scale, uy / scale
            best = -math.inf
            blocker = -1
            for q in range(p0, p1):
                p = pair_order[q]
                if not touching[p]:
                    continue
                along = (near_z[p, 0] * dx + near_z[p, 1] * dy) / max(pair_dist[p], 1e-12)
                if along > 0 and along > best:
                    best = along
                    blocker = p
            side = 0.0
            ex, ey = ux, uy
            if blocker >= 0:
                unit_x = near_z[blocker, 0] / pair_dist[blocker]
                unit_y = near_z[blocker, 1] / pair_dist[blocker]
                cross = unit_x * gy - unit_y * gx  # > 0: the goal is left of the blocker
                if abs(cross) > 0.05 * math.hypot(gx, gy):
                    side = 1.0 if cross > 0 else -1.0
                else:
                    side = -convention
                if side_memory[i] != 0:
                    side = side_memory[i]
                ex, ey = -side * unit_y * nominal, side * unit_x * nominal
            if side != 0:
                fx, fy, escape_bad = _qp(ex, ey, vmax, a, b, local, float(infeasible_escape), work_a, work_b, key,
                                         relaxed_b)
                size = math.hypot(fx, fy)
                better = size > kept or (escaping and size > DEADLOCK_KEPT * nominal)
            else:
                escape_bad = bad  # the escape is the command itself: the same problem
                better = False
            if escape_bad:
                infeasible_escape += 1
            if better:
                sx, sy = fx, fy
                if not escaping:
                    until[i] = step + escape_steps
                side_memory[i] = side
                blocked_count += 1
            else:
                blocked = False
        if not blocked:
            until[i] = 0
        # 3. the unicycle: its centre moves at (u_x, 0), so the barriers bound u_x only
        wx = min(max(sx, -vmax), vmax)
        turn = turn_box[i]
        wy = min(max(sy, -turn), turn)
        lo, hi = _forward_interval(a, b, False)
        if lo > hi:
            relaxed_count += 1
            lo, hi = _forward_interval(a, b, True)
        ox = min(max(wx, lo), max(lo, hi))
        out[i, 0] = ox
        out[i, 1] = wy
        if abs(ox - ux) > 1e-9 or abs(wy - uy) > 1e-9:
            changed += 1
    return changed, blocked_count, relaxed_count


@njit
def _forward_interval(a, b, relaxed):  # pragma: no cover - compiled
    """The forward speeds u_x with z_x u_x <= b for every half-plane (b relaxed to max(b, 0) if asked)."""
    lo, hi = -math.inf, math.inf
    for c in range(a.shape[0]):
        zx = a[c, 0]
        bound = max(b[c], 0.0) if relaxed else b[c]
        if zx > AHEAD_SLOPE:
            hi = min(hi, bound / zx)
        elif zx < -AHEAD_SLOPE:
            lo = max(lo, bound / zx)
    return lo, hi
