"""The safety filter's compiled pass: barrier half-planes, the slide QP, the deadlock rule, the unicycle.

robotsim.safety builds the inputs and says what the rule means; filter_commands runs it robot by robot, so a
step is a handful of calls whatever N and however packed the robots are. For robot i, with its half-planes
a . u <= b (normals z, the sensed offsets):

1. slide: the exact QP  min |u - u_nom|^2  over the disc's box |u_x|, |u_y| <= max_speed and the half-planes
   (robotsim.kernels.qp.solve_one); if it is infeasible (started inside a margin), again with b relaxed to
   max(b, 0).
2. deadlock: i is blocked when its nominal command exceeds DEADLOCK_FLOOR max_speed and the slide keeps less
   than DEADLOCK_KEPT of it (or it is escaping already); not if a touching robot sits on its goal, nor if it
   is in a pocket (touching robots ahead of it on both sides of the line to its goal). A blocked robot's
   blocker is the touching robot most directly in the way of its command; it slides round it at full speed
   on the side already chosen, else the goal's side, else the traffic convention; the escape is filtered by
   the same QP and kept where it frees the robot more than its own command (or, once started, at all).
3. unicycle: min |u - wanted|^2 s.t. z_x u_x <= b and the box, separable: u_x clipped to the interval the
   half-planes allow (relaxed as in 1 if empty), u_y clipped to l max_turn_rate.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .common import _run_starts, group_by
from .qp import TOLERANCE, _ordered_solve, solve_one

DEADLOCK_KEPT = 0.1  # a robot is blocked when the filter keeps less than this share of its command
DEADLOCK_FLOOR = 0.02  # blocked only if the nominal command exceeds this share of max_speed
POCKET_STEP = 0.25  # a touching robot is ahead when it is this many contact distances nearer the goal
GOAL_TAKEN = 1.0  # a goal within this many contact distances D+ of the blocking robot's centre is taken
AHEAD_SLOPE = 1e-12  # |z_x| below this: a sensed robot abeam, which no forward speed brings nearer


@njit
def _qp(nx, ny, h, a, b, first, stop, work_a, work_b, key, relaxed_b):  # pragma: no cover - compiled
    """One robot's slide QP over the box |u| <= h (m/s), retried with b relaxed if empty: (x, y, infeasible).

    Its half-planes are rows first..stop-1; the retry relaxes b to max(b, 0) (into relaxed_b)."""
    x, y, bad = solve_one(nx, ny, h, h, a, b, first, stop, work_a, work_b, key)
    if bad:
        for c in range(first, stop):
            relaxed_b[c] = max(b[c], 0.0)
        x, y, _ = solve_one(nx, ny, h, h, a, relaxed_b, first, stop, work_a, work_b, key)
    return x, y, bad


@njit
def filter_commands(u, targets, has_targets, max_speed, turn_box, rows, normals, bounds, near_receiver, near_z,
                    pair_distance, pair_dist, touching, convention, side_memory, until, step,
                    escape_steps, out):  # pragma: no cover - compiled
    """Safety-filtered (N, 2) commands (m/s) into out from sorted half-planes: (changed, blocked, relaxed).

    Filtered commands into out (N, 2); returns (robots changed, robots blocked, robots relaxed in the
    unicycle step). rows (C,) must be sorted; near_* (P,) are the proximity pairs; side_memory and until
    (N,) are the deadlock rule's memory, updated in place; step is this step's number."""
    n = u.shape[0]
    start, ascending = _run_starts(rows, n)
    if not ascending:  # the robots' half-planes are taken as runs of rows
        raise ValueError("filter_commands: rows must be sorted")
    # each robot's touching pairs (only those enter the deadlock rule), in the pairs' order: listed once
    # without branches, so the rule's loops do not branch on touching or not, which comes in no order.
    # The pairs come sorted by receiver from the sensor (then each robot's are a run: no sort needed); the
    # faulty-sensing path may hand them in another order, grouped by a stable counting sort then.
    touch_start = np.empty(n + 1, dtype=np.int64)
    touch_pairs = np.empty(near_receiver.shape[0] + 1, dtype=np.int64)
    listed = 0
    pair_start, ascending = _run_starts(near_receiver, n)
    if ascending:
        for i in range(n):
            touch_start[i] = listed
            for p in range(pair_start[i], pair_start[i + 1]):
                touch_pairs[np.uint64(listed)] = p
                listed += touching[np.uint64(p)]
    else:
        pair_start, pair_order = group_by(near_receiver, n)
        for i in range(n):
            touch_start[i] = listed
            for q in range(pair_start[i], pair_start[i + 1]):
                p = pair_order[q]
                touch_pairs[listed] = p
                listed += touching[p]
    touch_start[n] = listed
    work_a = np.empty((2 * rows.shape[0], 2))  # solve_one's scratch: two rows per half-plane
    work_b = np.empty(2 * rows.shape[0])
    key = np.empty(2 * rows.shape[0])
    relaxed_b = np.empty(rows.shape[0])
    # (a robot's half-planes are passed as the whole arrays and its row range, not as slices: a slice
    # handed to a call costs its reference counting, about a third of the pass for a spread swarm)
    changed = 0
    blocked_count = 0
    relaxed_count = 0
    for i in range(n):
        c0, c1 = start[i], start[i + 1]
        vmax = max_speed[i]
        ux, uy = u[i, 0], u[i, 1]
        # 1. the slide
        # solve_one's first pass here, not in a call: for most robots of a spread swarm no half-plane binds
        # at the box optimum, and a call (with its arrays) costs more than the pass.
        sx = min(max(ux, -vmax), vmax)
        sy = min(max(uy, -vmax), vmax)
        bad = needy = False
        rows_i = c1 - c0
        count = 0
        for c in range(c0, c1):
            uc = np.uint64(c)  # unsigned: indexing without the negative-index fix-up (here and below)
            ax, ay, bc = normals[uc, 0], normals[uc, 1], bounds[uc]
            binds = abs(ax) * vmax + abs(ay) * vmax > bc
            zero = ax * ax + ay * ay < 1e-24
            bad |= binds & zero
            keep = binds & (not zero)
            violation = ax * sx + ay * sy - bc
            needy |= keep & (violation > TOLERANCE * (1.0 + abs(bc)))
            slot = np.uint64(rows_i + count)
            key[slot] = violation if violation == violation else -math.inf  # as solve_one orders them
            work_a[slot, 0] = ax
            work_a[slot, 1] = ay
            work_b[slot] = bc
            count += keep
        if needy:
            sx, sy, bad = _ordered_solve(ux, uy, vmax, vmax, sx, sy, bad, rows_i, count, work_a, work_b, key)
        if bad:  # infeasible (started inside a margin): again with b relaxed to max(b, 0), as _qp does
            for c in range(c0, c1):
                relaxed_b[c] = max(bounds[c], 0.0)
            sx, sy, _ = solve_one(ux, uy, vmax, vmax, normals, relaxed_b, c0, c1, work_a, work_b, key)
        # 2. the deadlock rule
        # blocked: |u| > DEADLOCK_FLOOR vmax and (|s| < DEADLOCK_KEPT |u| or escaping), compared as squares
        # (two hypotenuses, libm calls, would be a third of the rule for a spread swarm)
        escaping = until[i] >= step
        nominal_square = ux * ux + uy * uy
        blocked = nominal_square > (DEADLOCK_FLOOR * vmax) ** 2 and (
            escaping or sx * sx + sy * sy < DEADLOCK_KEPT * DEADLOCK_KEPT * nominal_square)
        if has_targets:
            gx, gy = targets[i, 0], targets[i, 1]
        else:
            gx, gy = ux, uy
        p0, p1 = touch_start[i], touch_start[i + 1]
        if blocked and has_targets:  # a touching robot sits on the goal: the cluster is packed there
            for q in range(p0, p1):
                touching_pair = np.uint64(touch_pairs[np.uint64(q)])
                zx, zy = near_z[touching_pair, 0], near_z[touching_pair, 1]
                if _within(gx - zx, gy - zy, GOAL_TAKEN * pair_distance[touching_pair]):
                    blocked = False
                    break
        if blocked:  # a pocket: touching robots ahead on both sides of the line to the goal
            left = right = False
            goal_distance = math.hypot(gx, gy)
            for q in range(p0, p1):
                touching_pair = np.uint64(touch_pairs[np.uint64(q)])
                zx, zy = near_z[touching_pair, 0], near_z[touching_pair, 1]
                if _within(gx - zx, gy - zy, goal_distance - POCKET_STEP * pair_distance[touching_pair]):
                    cross = gx * zy - gy * zx
                    if cross > 0:
                        left = True
                    elif cross < 0:
                        right = True
            if left and right:
                blocked = False
        if blocked:
            # the two hypotenuses only for robots still blocked here (about one in ten of those found blocked
            # above, in a packed cluster: most are let go by the goal and pocket tests, which need neither)
            nominal = math.hypot(ux, uy)
            kept = math.hypot(sx, sy)
            # the blocker: the touching robot most directly in the way of the command
            scale = max(nominal, 1e-12)
            dx, dy = ux / scale, uy / scale
            best = -math.inf
            blocker = -1
            for q in range(p0, p1):
                p = touch_pairs[q]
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
                fx, fy, _ = _qp(ex, ey, vmax, normals, bounds, c0, c1, work_a, work_b, key, relaxed_b)
                size = math.hypot(fx, fy)
                better = size > kept or (escaping and size > DEADLOCK_KEPT * nominal)
            else:
                better = False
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
        lo, hi = _forward_interval(normals, bounds, c0, c1, -math.inf)
        if lo > hi:
            relaxed_count += 1
            lo, hi = _forward_interval(normals, bounds, c0, c1, 0.0)
        ox = min(max(wx, lo), max(lo, hi))
        out[i, 0] = ox
        out[i, 1] = wy
        if abs(ox - ux) > 1e-9 or abs(wy - uy) > 1e-9:
            changed += 1
    return changed, blocked_count, relaxed_count


@njit
def barrier_constraints(near_receiver, z, wall_receiver, w, distance, share, rho, gamma, reach, n, rows, normals,
                        bounds, dist, touching):  # pragma: no cover - compiled
    """A step's barrier half-planes grouped by robot into (C,) rows, (C, 2) normals, (C,) bounds, (P,) |z|, touching.

    The centre barriers of one step (robotsim.safety.SafetyFilter.constraints) of n robots as half-planes
    z . u <= b grouped by robot, into rows, normals and bounds (C = P + K: the pairs' and the walls'):
    each robot's proximity pairs in their order, then its walls in theirs (a stable sort of the rows); and
    per proximity pair (P,) its centre distance |z| into dist and whether it is touching, |z| < D + reach,
    into touching. distance (P,) is the pair's barrier distance D; share (P,) or (1,) each robot's share of
    a pair's barrier; rho (K,) or (1,) the wall distance. b = share gamma (|z|^2 - D^2) / 2 for robots,
    gamma (|w|^2 - rho^2) / 2 for walls. The caller makes the outputs (cheaper than arrays made here)."""
    pairs = near_receiver.shape[0]
    walls = wall_receiver.shape[0]
    if rows.shape[0] != pairs + walls or dist.shape[0] != pairs or touching.shape[0] != pairs:
        raise ValueError("barrier_constraints: the outputs do not fit the pairs and walls")
    # each robot's walls (few, in wall order, not by robot) counted, and how many walls come before its rows
    wall_count = np.zeros(n, dtype=np.int64)
    for q in range(walls):
        wall_count[wall_receiver[q]] += 1
    wall_before = np.empty(n, dtype=np.int64)
    before = 0
    for i in range(n):
        wall_before[i] = before
        before += wall_count[i]
    one_share = share.shape[0] == 1
    # One pass over the pairs, as the sensor hands them, sorted by receiver: a pair's row is then its number
    # plus the walls of the robots before its own (no count through memory, and no pass just to group them).
    # Pairs in another order (faulty sensing may reorder them) are placed again below, by a counting sort.
    pair_end = np.zeros(n + 1, dtype=np.int64)  # one past each robot's last pair (sorted pairs)
    ascending = True
    previous = near_receiver[0] if pairs else 0
    for p in range(pairs):
        zx, zy = z[p, 0], z[p, 1]
        zz = zx * zx + zy * zy
        d = distance[p]
        dist[p] = math.sqrt(zz)
        touching[p] = dist[p] < d + reach
        s = share[0] if one_share else share[p]
        i = near_receiver[p]
        ascending &= previous <= i
        previous = i
        ui = np.uint64(i)  # unsigned: indexing without the negative-index fix-up
        pair_end[np.uint64(i + 1)] = p + 1
        place = np.uint64(p + wall_before[ui])
        rows[place] = i
        normals[place, 0] = zx
        normals[place, 1] = zy
        bounds[place] = s * gamma * (zz - d * d) / 2.0
    fill = np.empty(n, dtype=np.int64)  # where each robot's next row goes
    if ascending:  # its walls after its pairs: the runs' ends filled from the left for robots with none
        last = 0
        for i in range(n):
            last = max(last, pair_end[i + 1])
            fill[i] = last + wall_before[i]
    else:  # a stable counting sort of the pairs by receiver
        count = np.zeros(n + 1, dtype=np.int64)
        for p in range(pairs):
            count[near_receiver[p] + 1] += 1
        for i in range(n):
            count[i + 1] += count[i]
            fill[i] = count[i] + wall_before[i]
        for p in range(pairs):
            zx, zy = z[p, 0], z[p, 1]
            d = distance[p]
            s = share[0] if one_share else share[p]
            i = near_receiver[p]
            row = fill[i]
            fill[i] = row + 1
            rows[row] = i
            normals[row, 0] = zx
            normals[row, 1] = zy
            bounds[row] = s * gamma * ((zx * zx + zy * zy) - d * d) / 2.0
    one_rho = rho.shape[0] == 1
    for q in range(walls):
        wx, wy = w[q, 0], w[q, 1]
        r = rho[0] if one_rho else rho[q]
        i = wall_receiver[q]
        row = fill[i]
        fill[i] = row + 1
        rows[row] = i
        normals[row, 0] = wx
        normals[row, 1] = wy
        bounds[row] = gamma * (wx * wx + wy * wy - r * r) / 2.0


@njit
def _within(x, y, limit):  # pragma: no cover - compiled
    """|(x, y)| < limit, by squares (no square root): false for limit <= 0."""
    return limit > 0 and x * x + y * y < limit * limit


@njit
def _forward_interval(a, b, first, stop, floor):  # pragma: no cover - compiled
    """(lo, hi) (m/s): the forward speeds u_x with z_x u_x <= max(b, floor) for rows first..stop-1.

    floor -inf: the half-planes as they are; 0: relaxed, so that u_x = 0 is allowed. (A float, not a flag:
    a constant flag passed from another kernel would compile a specialisation for each of its values.)"""
    lo, hi = -math.inf, math.inf
    for c in range(first, stop):  # the quotient taken for every row and kept by a select, not a branch on
        uc = np.uint64(c)  # the sign of z_x (robots ahead and behind come in no order); unsigned: no fix-up
        zx = a[uc, 0]
        bound = max(b[uc], floor)
        quotient = bound / zx
        hi = min(hi, quotient) if zx > AHEAD_SLOPE else hi
        lo = max(lo, quotient) if zx < -AHEAD_SLOPE else lo
    return lo, hi
