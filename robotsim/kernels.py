"""Every compiled kernel of robotsim, in one module (numba).

Kernels are compiled on first call and cached on disk (robotsim._jit). numba checks a cached function
against its own source file only, not against the kernels it calls: with kernels spread over several files,
editing a callee in one file would leave a stale caller cached from another. In one file, any edit
recompiles them all.

The QP (used by robotsim.qp and the safety filter)
--------------------------------------------------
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

The safety filter (robotsim.safety builds its inputs)
-----------------------------------------------------
The slide QP, the deadlock rule and the unicycle projection in one compiled pass. robotsim.safety builds
the barrier half-planes (arrays over constraints) and says what the rule means; filter_commands runs it,
robot by robot, in compiled code, so that a step is a handful of calls whatever N and
however packed the robots are. For robot i, with its half-planes a . u <= b (normals z, the sensed offsets):

1. slide: the exact QP  min |u - u_nom|^2  over the disc's box |u_x|, |u_y| <= max_speed and the half-planes
   (solve_one); if it is infeasible (started inside a margin), again with b relaxed to max(b, 0).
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

from ._jit import fma, njit

__all__ = ["solve_all", "solve_one", "filter_commands", "group_by"]

TOLERANCE = 1e-12  # m/s: a constraint counts as violated beyond this
PARALLEL = 1e-15  # a direction component (or slope) below this counts as zero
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
def _run_starts(rows, n):  # pragma: no cover - compiled
    """(n + 1,) offsets of each value's run in `rows` (values in 0..n-1), and whether rows ascend, in one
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
def _qp(nx, ny, h, a, b, first, stop, tie, relaxed_tie, work_a, work_b, key, relaxed_b):  # pragma: no cover
    """slide QP of one robot (its half-planes are rows first..stop-1) over the box |u| <= h per axis,
    retried with b relaxed to max(b, 0) if empty: (x, y, was infeasible)."""
    x, y, bad = solve_one(nx, ny, h, h, a, b, first, stop, tie, work_a, work_b, key)
    if bad:
        for c in range(first, stop):
            relaxed_b[c] = max(b[c], 0.0)
        x, y, _ = solve_one(nx, ny, h, h, a, relaxed_b, first, stop, relaxed_tie, work_a, work_b, key)
    return x, y, bad


@njit
def filter_commands(u, targets, has_targets, max_speed, turn_box, rows, normals, bounds, near_receiver, near_z,
                    pair_distance, pair_dist, touching, convention, side_memory, until, step,
                    escape_steps, out):  # pragma: no cover - compiled
    """Filtered commands into out (N, 2); returns (robots changed, robots blocked, robots relaxed in the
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
    infeasible_slide = 0  # robots whose slide was infeasible so far (the relaxed solve's row number)
    sub_count = 0  # blocked robots so far (the escape solve's row number)
    infeasible_escape = 0
    for i in range(n):
        c0, c1 = start[i], start[i + 1]
        vmax = max_speed[i]
        ux, uy = u[i, 0], u[i, 1]
        # 1. the slide
        # solve_one's first pass here, not in a call: for most robots of a spread swarm no half-plane binds
        # at the box optimum, and a call (with its arrays) costs more than the pass. The same arithmetic.
        sx = min(max(ux, -vmax), vmax)
        sy = min(max(uy, -vmax), vmax)
        bad = needy = odd = False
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
            odd |= keep & (violation != violation)
            slot = np.uint64(rows_i + count)
            key[slot] = violation
            work_a[slot, 0] = ax
            work_a[slot, 1] = ay
            work_b[slot] = bc
            count += keep
        if needy:
            sx, sy, bad = _ordered_solve(ux, uy, vmax, vmax, sx, sy, bad, odd, rows_i, count, float(i), work_a,
                                         work_b, key)
        if bad:  # infeasible (started inside a margin): again with b relaxed to max(b, 0), as _qp does
            for c in range(c0, c1):
                relaxed_b[c] = max(bounds[c], 0.0)
            sx, sy, _ = solve_one(ux, uy, vmax, vmax, normals, relaxed_b, c0, c1, float(infeasible_slide),
                                  work_a, work_b, key)
        if bad:
            infeasible_slide += 1
        # 2. the deadlock rule
        # blocked: |u| > DEADLOCK_FLOOR vmax and (|s| < DEADLOCK_KEPT |u| or escaping), decided by squares
        # where they decide it (two hypotenuses, libm calls, were a third of the rule for a spread swarm)
        escaping = until[i] >= step
        blocked = _hypot_above(ux, uy, DEADLOCK_FLOOR * vmax) and (
            escaping or _share_below(sx, sy, ux, uy, DEADLOCK_KEPT))
        if has_targets:
            gx, gy = targets[i, 0], targets[i, 1]
        else:
            gx, gy = ux, uy
        p0, p1 = touch_start[i], touch_start[i + 1]
        if blocked and has_targets:  # a touching robot sits on the goal: the cluster is packed there
            for q in range(p0, p1):
                touching_pair = np.uint64(touch_pairs[np.uint64(q)])
                zx, zy = near_z[touching_pair, 0], near_z[touching_pair, 1]
                if _hypot_below(gx - zx, gy - zy, GOAL_TAKEN * pair_distance[touching_pair]):
                    blocked = False
                    break
        if blocked:  # a pocket: touching robots ahead on both sides of the line to the goal
            left = right = False
            goal_distance = math.hypot(gx, gy)
            for q in range(p0, p1):
                touching_pair = np.uint64(touch_pairs[np.uint64(q)])
                zx, zy = near_z[touching_pair, 0], near_z[touching_pair, 1]
                if _hypot_below(gx - zx, gy - zy, goal_distance - POCKET_STEP * pair_distance[touching_pair]):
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
            local = float(sub_count)
            sub_count += 1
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
                fx, fy, escape_bad = _qp(ex, ey, vmax, normals, bounds, c0, c1, local, float(infeasible_escape),
                                         work_a, work_b, key, relaxed_b)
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
        lo, hi = _forward_interval(normals, bounds, c0, c1, False)
        if lo > hi:
            relaxed_count += 1
            lo, hi = _forward_interval(normals, bounds, c0, c1, True)
        ox = min(max(wx, lo), max(lo, hi))
        out[i, 0] = ox
        out[i, 1] = wy
        if abs(ox - ux) > 1e-9 or abs(wy - uy) > 1e-9:
            changed += 1
    return changed, blocked_count, relaxed_count


@njit
def barrier_constraints(near_receiver, z, wall_receiver, w, distance, share, rho, gamma, reach, n):
    # pragma: no cover - compiled
    """The centre barriers of one step (robotsim.safety.SafetyFilter.constraints) as half-planes
    z . u <= b grouped by robot: (C,) rows, (C, 2) normals, (C,) bounds, each robot's proximity pairs in
    their order, then its walls in theirs (a stable sort of the rows, as numpy's argsort(kind="stable") of
    the two concatenated); and per proximity pair (P,) its centre distance |z| and whether it is touching,
    |z| < D + reach. distance (P,) is the pair's barrier distance D; share (P,) or (1,) each robot's share
    of a pair's barrier; rho (K,) or (1,) the wall distance. b = share gamma (|z|^2 - D^2) / 2 for robots,
    gamma (|w|^2 - rho^2) / 2 for walls, in numpy's order of operations."""
    pairs = near_receiver.shape[0]
    walls = wall_receiver.shape[0]
    # each robot's walls (few, in wall order, not by robot) counted, and how many walls come before its rows
    wall_count = np.zeros(n, dtype=np.int64)
    for q in range(walls):
        wall_count[wall_receiver[q]] += 1
    wall_before = np.empty(n, dtype=np.int64)
    before = 0
    for i in range(n):
        wall_before[i] = before
        before += wall_count[i]
    total = pairs + walls
    rows = np.empty(total, dtype=np.int64)
    normals = np.empty((total, 2))
    bounds = np.empty(total)
    dist = np.empty(pairs)
    touching = np.empty(pairs, dtype=np.bool_)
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
    else:  # a stable counting sort of the pairs by receiver, the same rows in numpy's order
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
    return rows, normals, bounds, dist, touching


@njit
def _hypot_below(x, y, limit):  # pragma: no cover - compiled
    """math.hypot(x, y) < limit, exactly, with the hypotenuse itself (a libm call, several times a product)
    taken only when x^2 + y^2 is within a relative 1e-9 of limit^2 (their rounding is below 1e-15)."""
    if not limit > 0:
        return math.hypot(x, y) < limit
    square = x * x + y * y
    bound = limit * limit
    if square < bound * (1.0 - 1e-9):
        return True
    if square > bound * (1.0 + 1e-9):
        return False
    return math.hypot(x, y) < limit


@njit
def _hypot_above(x, y, limit):  # pragma: no cover - compiled
    """math.hypot(x, y) > limit, exactly, as _hypot_below: x^2 + y^2 decides unless it is within a relative
    1e-9 of limit^2 (or limit is outside 1e-140..1e140, where the squares could leave float range)."""
    if 1e-140 < limit < 1e140:
        square = x * x + y * y
        bound = limit * limit
        if square > bound * (1.0 + 1e-9):
            return True
        if square < bound * (1.0 - 1e-9):
            return False
    return math.hypot(x, y) > limit


@njit
def _share_below(x, y, ux, uy, share):  # pragma: no cover - compiled
    """math.hypot(x, y) < share * math.hypot(ux, uy), exactly: the squares decide unless they are within a
    relative 1e-9 of each other (their roundings are below 1e-15) or |u|^2 is outside 1e-280..1e280."""
    nominal_square = ux * ux + uy * uy
    if 1e-280 < nominal_square < 1e280:
        square = x * x + y * y
        bound = share * share * nominal_square
        if square < bound * (1.0 - 1e-9):
            return True
        if square > bound * (1.0 + 1e-9):
            return False
    return math.hypot(x, y) < share * math.hypot(ux, uy)


@njit
def _forward_interval(a, b, first, stop, relaxed):  # pragma: no cover - compiled
    """The forward speeds u_x with z_x u_x <= b for every half-plane of rows first..stop-1 (b relaxed to
    max(b, 0) if asked)."""
    lo, hi = -math.inf, math.inf
    for c in range(first, stop):  # the quotient taken for every row and kept by a select, not a branch on
        uc = np.uint64(c)  # the sign of z_x (robots ahead and behind come in no order); unsigned: no fix-up
        zx = a[uc, 0]
        bound = max(b[uc], 0.0) if relaxed else b[uc]
        quotient = bound / zx
        hi = min(hi, quotient) if zx > AHEAD_SLOPE else hi
        lo = max(lo, quotient) if zx < -AHEAD_SLOPE else lo
    return lo, hi


@njit
def solve_all(nominal, box, rows, normals, bounds, solution, infeasible):  # pragma: no cover - compiled
    """Group the constraints by row (a stable counting sort) and solve every row."""
    n = nominal.shape[0]
    count, order = group_by(rows, n)
    a = np.empty((rows.shape[0], 2))
    b = np.empty(rows.shape[0])
    for slot in range(rows.shape[0]):
        c = order[slot]
        a[slot, 0] = normals[c, 0]
        a[slot, 1] = normals[c, 1]
        b[slot] = bounds[c]
    work_a = np.empty((2 * rows.shape[0], 2))  # solve_one's scratch: two rows per half-plane
    work_b = np.empty(2 * rows.shape[0])
    key = np.empty(2 * rows.shape[0])
    for i in range(n):
        start, stop = count[i], count[i + 1]
        x, y, bad = solve_one(nominal[i, 0], nominal[i, 1], box[i, 0], box[i, 1], a, b, start, stop,
                              float(i), work_a, work_b, key)
        solution[i, 0] = x
        solution[i, 1] = y
        infeasible[i] = bad


@njit
def _sort_key(tie, violation):  # pragma: no cover - compiled
    """The batched numpy solver's sort key: the robot's number plus a number in (0, 1) that falls as the
    violation grows. Its rounding merges violations less than about 1e-16 (tie + 1) apart; symmetric worlds
    (a ring of robots) have such near-ties, and ordering them as it did keeps their trajectories' bits."""
    return tie + (0.5 - math.atan(violation) / math.pi)


@njit
def _later(tie, earlier, violation):  # pragma: no cover - compiled
    """Whether a half-plane of violation `earlier` sorts after one of `violation` by _sort_key. Far apart, the
    violations decide (the key falls as they grow); the arctangent is taken only when the keys' rounding
    (under 1e-15 (tie + 1) for the two) could merge or swap them: |atan v - atan w| / pi >= |v - w| /
    (pi (1 + max(v^2, w^2)))."""
    gap = violation - earlier
    if abs(gap) > 1.8e-15 * (tie + 1.0) * math.pi * (1.0 + max(earlier * earlier, violation * violation)):
        return gap > 0
    return _sort_key(tie, earlier) > _sort_key(tie, violation)


@njit
def _near_tie(tie, first, second):  # pragma: no cover - compiled
    """Whether _later must compare the keys of two violations (they are not far apart, or one is nan)."""
    gap = second - first
    return not abs(gap) > 1.8e-15 * (tie + 1.0) * math.pi * (1.0 + max(first * first, second * second))


@njit
def solve_one(nx, ny, hx, hy, a, b, first, stop, tie, work_a, work_b, key):  # pragma: no cover - compiled
    """The exact optimum (x, y, infeasible) of one robot's problem: nominal (nx, ny), box half-widths
    (hx, hy), half-planes a[c] . u <= b[c] for the K rows c = first..stop-1 of a (C, 2) and b (C,).
    work_a, work_b, key are scratch of at least 2K rows;
    `tie` is the robot's number, which the ordering key adds (as the batched numpy solver's sort did).

    The half-planes are ordered by decreasing violation at the box optimum, stably, as _later orders them.
    Each row's place is counted without branches (how many rows have a larger violation, or an equal one
    earlier): an insertion sort mispredicts a branch per row, which cost more than the solve itself. Where
    two neighbours in that order are not far apart (or a violation is nan) _later's keys decide, so the
    rows are sorted by _later itself; otherwise every pair is far apart (the gaps and thresholds are
    monotone along the order), _later orders by the violations alone, and the two orders are the same."""
    x = min(max(nx, -hx), hx)
    y = min(max(ny, -hy), hy)
    bad = False
    needy = False
    odd = False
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
        odd |= keep & (violation != violation)
        kept = np.uint64(rows + count)  # every row is written, the kept ones advance: no branch to mispredict
        key[kept] = violation
        work_a[kept, 0] = ax
        work_a[kept, 1] = ay
        work_b[kept] = bc
        count += keep
    if not needy:
        return x, y, bad
    return _ordered_solve(nx, ny, hx, hy, x, y, bad, odd, rows, count, tie, work_a, work_b, key)


@njit
def _ordered_solve(nx, ny, hx, hy, x, y, bad, odd, rows, count, tie, work_a, work_b, key):  # pragma: no cover
    """solve_one from its first pass: the `count` half-planes that can bind in scratch rows rows..rows +
    count - 1 (input order, key their violations at the box optimum (x, y), odd: one is nan), ordered
    into rows 0..count-1 and solved by Seidel's pass from (x, y); `bad` so far."""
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
    near = odd
    for k in range(1, count):
        near |= _near_tie(tie, key[k - 1], key[k])
    if near:  # insertion by _later's order, stable (key holds the violations)
        for c in range(count):
            violation = key[rows + c]
            ax, ay, bc = work_a[rows + c, 0], work_a[rows + c, 1], work_b[rows + c]
            j = c
            while j > 0 and _later(tie, key[j - 1], violation):
                key[j] = key[j - 1]
                work_a[j, 0] = work_a[j - 1, 0]
                work_a[j, 1] = work_a[j - 1, 1]
                work_b[j] = work_b[j - 1]
                j -= 1
            key[j] = violation
            work_a[j, 0] = ax
            work_a[j, 1] = ay
            work_b[j] = bc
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


# ---------------------------------------------------------------------------------------------- sensing


@njit
def _first_at_least(ordered, value):  # pragma: no cover - compiled
    """The first index of the ascending `ordered` whose value is >= value (a binary search)."""
    low, high = 0, ordered.shape[0]
    while low < high:
        middle = (low + high) // 2
        if ordered[middle] < value:
            low = middle + 1
        else:
            high = middle
    return low


@njit
def _cell_sweep(positions, limit, cell_x, cell_y, rows, columns, order, sorted_key, fill, sender, counting):
    # pragma: no cover - compiled
    """pairs_within_radius' pass over each robot's 3 x 3 cells: counting, fill[i] += 1 per neighbour of i;
    else sender[fill[i]] = j, fill[i] += 1. Each robot's count is kept in a register (an increment through
    memory waits for its own store every neighbour), and every candidate is written, the neighbours
    advancing the count, without a branch on a comparison that comes out either way (sender must have a
    spare row at its end for the last robot's last write)."""
    for i in range(positions.shape[0]):
        xi, yi = positions[i, 0], positions[i, 1]
        low_y, high_y = max(cell_y[i] - 1, 0), min(cell_y[i] + 1, rows - 1)
        found = fill[i]
        for column in range(max(cell_x[i] - 1, 0), min(cell_x[i] + 1, columns - 1) + 1):
            first = _first_at_least(sorted_key, column * rows + low_y)
            last = _first_at_least(sorted_key, column * rows + high_y + 1)
            for t in range(first, last):
                j = order[np.uint64(t)]  # unsigned indices: no negative-index fix-up
                uj = np.uint64(j)
                dx = positions[uj, 0] - xi
                dy = positions[uj, 1] - yi
                if not counting:
                    sender[np.uint64(found)] = j
                found += (j != i) & (dx * dx + dy * dy <= limit)
        fill[i] = found


@njit
def pairs_within_radius(positions, radius):  # pragma: no cover - compiled
    """Every pair of robots at most `radius` (m) apart, both ways, as directed index arrays receiver (K,)
    and sender (K,) sorted by receiver, then sender: the Verlet list's build, from a uniform cell grid.
    The two are int32 (robot numbers fit; the list is kept for tens of steps, 8 bytes a pair instead of 16).

    Cells of side `radius` (or wider, so that the cell numbers of a far-flung group still fit in an int64:
    a wider cell is as exact, only slower) over the robots' bounding box; robots sorted by cell, so each
    robot's 3 x 3 block of cells is three runs of the sorted order, found by binary search. A pair is kept
    when dx dx + dy dy <= radius^2. Positions must be finite."""
    n = positions.shape[0]
    limit = radius * radius
    xmin = ymin = math.inf
    xmax = ymax = -math.inf
    for i in range(n):
        xmin = min(xmin, positions[i, 0])
        xmax = max(xmax, positions[i, 0])
        ymin = min(ymin, positions[i, 1])
        ymax = max(ymax, positions[i, 1])
    side_x = max(radius, (xmax - xmin) / 2.0 ** 24)
    side_y = max(radius, (ymax - ymin) / 2.0 ** 24)
    columns = int((xmax - xmin) / side_x) + 1 if n else 1
    rows = int((ymax - ymin) / side_y) + 1 if n else 1
    cell_x = np.empty(n, dtype=np.int64)
    cell_y = np.empty(n, dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        cell_x[i] = min(int((positions[i, 0] - xmin) / side_x), columns - 1)
        cell_y[i] = min(int((positions[i, 1] - ymin) / side_y), rows - 1)
        key[i] = cell_x[i] * rows + cell_y[i]
    order = np.argsort(key)
    sorted_key = key[order]
    count = np.zeros(n + 1, dtype=np.int64)
    _cell_sweep(positions, limit, cell_x, cell_y, rows, columns, order, sorted_key, count[1:], count[1:], True)
    for i in range(n):  # count each robot's neighbours, then fill them in
        count[i + 1] += count[i]
    sender = np.empty(count[n] + 1, dtype=np.int32)  # one spare row: every candidate is written
    _cell_sweep(positions, limit, cell_x, cell_y, rows, columns, order, sorted_key, count[:n].copy(), sender,
                False)
    sender = sender[:count[n]]
    receiver = np.empty(count[n], dtype=np.int32)
    most = 0
    for i in range(n):
        most = max(most, count[i + 1] - count[i])
    ordered = np.empty(most, dtype=np.int32)
    for i in range(n):  # the few neighbours of robot i sorted: each one's place counted without branches
        a, b = count[i], count[i + 1]  # (the robots are distinct, so the places are too; an insertion sort
        for t in range(a, b):  # mispredicted a branch per neighbour, which come in no order of number)
            j = sender[np.uint64(t)]
            place = 0
            for u in range(a, b):
                place += sender[np.uint64(u)] < j
            ordered[np.uint64(place)] = j
            receiver[np.uint64(t)] = i
        for t in range(a, b):
            sender[np.uint64(t)] = ordered[np.uint64(t - a)]
    return receiver, sender


@njit
def radius_queries(positions, receiver, sender, limits, once):  # pragma: no cover - compiled
    """Every neighbour query of a step in one call over the Verlet list's candidate pairs.

    receiver, sender (C,) are the candidates (sorted by receiver, then sender); limits (R,) squared radii;
    once (R,) bool. For query k the candidates with |p_sender - p_receiver|^2 <= limits[k] are kept, in
    the candidates' order: directed pairs (receiver, sender) in rows start[k]:start[k + 1] of the two
    row outputs, and where once[k], the same pairs with receiver < sender as (K, 2) unordered pairs in rows
    pair_start[k]:pair_start[k + 1] of the last. The squared distances are the numpy formulas' (a
    difference, then dx dx + dy dy). No offsets are written: whoever needs a row's world offset takes it
    from the positions, the same difference (the measurement kernels as they turn it into the receiver's
    frame, NeighbourSearch.neighbours for everyone else), which saves 16 B a row of stores here and of
    loads there.

    The queries are taken widest first: the widest computes each candidate's squared distance from the
    positions, and each narrower one filters the answer of the smallest wider one taken so far, so that
    its comparisons run over what the wider one kept. The filters write every row and advance by the
    comparison's outcome instead of branching on it: about half the candidates pass, and a mispredicted
    branch per candidate cost more than the rest of the work (measured: 193 against 60-odd us for the
    safety range's 22,000 candidates in the packed case). Memory traffic is the rest of the cost (48,600
    candidates in, 60,000 rows out, packed at N = 1000), so no per-candidate array is kept beyond the
    kept candidates' numbers and squared distances. The kept candidates'
    numbers are int32 (fewer than 2^31 candidates: 16 GB of them), and every gather and store indexes
    with unsigned integers (numba's fix-up of negative indices is a few instructions each)."""
    count = receiver.shape[0]
    if count >= 2 ** 31:  # the kept candidates' numbers are int32 (half the traffic of int64)
        raise ValueError("radius_queries: 2^31 candidate pairs or more")
    queries = limits.shape[0]
    widest_first = np.argsort(-limits, kind="mergesort")
    kept_of = [np.empty(0, dtype=np.int32) for _ in range(queries)]  # candidate numbers kept by each query
    source = np.empty(0, dtype=np.int32)
    source_d2 = np.empty(0)
    for q in range(queries):
        k = widest_first[q]
        limit = limits[k]
        # every candidate is written, the kept ones advance the row: no branch to mispredict on a coin-flip
        # comparison; each query keeps its squared distances beside its candidates for the next one
        if q == 0:  # the widest: the geometry of every candidate, from the positions
            chosen = np.empty(count + 1, dtype=np.int32)
            chosen_d2 = np.empty(count + 1)
            row = 0
            for c in range(count):
                # unsigned indices (here and below): no negative-index fix-up at each gather and store
                i, j = np.uint64(receiver[c]), np.uint64(sender[c])
                dx = positions[j, 0] - positions[i, 0]
                dy = positions[j, 1] - positions[i, 1]
                d2 = dx * dx + dy * dy
                chosen[np.uint64(row)] = c
                chosen_d2[np.uint64(row)] = d2
                row += d2 <= limit
        else:
            chosen = np.empty(source.shape[0] + 1, dtype=np.int32)
            chosen_d2 = np.empty(source.shape[0] + 1)
            row = 0
            for c in range(source.shape[0]):
                d2 = source_d2[c]
                chosen[np.uint64(row)] = source[c]
                chosen_d2[np.uint64(row)] = d2
                row += d2 <= limit
        chosen = chosen[:row]
        kept_of[k] = chosen
        source = chosen
        source_d2 = chosen_d2[:row]
    start = np.zeros(queries + 1, dtype=np.int64)
    pair_start = np.zeros(queries + 1, dtype=np.int64)
    for k in range(queries):
        start[k + 1] = start[k] + kept_of[k].shape[0]
        one_way = 0
        if once[k]:
            chosen = kept_of[k]
            for c in range(chosen.shape[0]):
                one_way += receiver[chosen[c]] < sender[chosen[c]]
        pair_start[k + 1] = pair_start[k] + one_way
    out_receiver = np.empty(start[queries], dtype=np.int64)
    out_sender = np.empty(start[queries], dtype=np.int64)
    out_pairs = np.empty((pair_start[queries] + 1, 2), dtype=np.int64)  # one spare row, as above
    for k in range(queries):
        chosen = kept_of[k]
        row = start[k]
        pair_row = pair_start[k]
        pairs_too = once[k]
        for c in range(chosen.shape[0]):
            index = np.uint64(chosen[c])
            i, j = receiver[index], sender[index]
            out = np.uint64(row + c)
            out_receiver[out] = i
            out_sender[out] = j
            if pairs_too:
                out_pairs[np.uint64(pair_row), 0] = i
                out_pairs[np.uint64(pair_row), 1] = j
                pair_row += i < j
    return start, out_receiver, out_sender, pair_start, out_pairs[:pair_start[queries]]


@njit
def _turn_into(x, y, tr, ti):  # pragma: no cover - compiled
    """(x + iy)(tr + i ti) as numpy's complex product forms it: fma(x, tr, -(y ti)) + i fma(x, ti, y tr)."""
    return fma(x, tr, -(y * ti)), fma(x, ti, y * tr)


@njit
def into_receiver_frames(positions, back, compass, receiver, sender):  # pragma: no cover - compiled
    """Each pair's world offset p_sender - p_receiver (taken from `positions`, the difference numpy's
    take-and-subtract gives) turned into its receiver's frame, (K, 2), and exp(1j (theta_sender -
    theta_receiver)), (K,): one complex product each, (x + iy) back[receiver] and compass[sender]
    back[receiver], as numpy forms it: fma(a, c, -(b d)) + i fma(a, d, b c). These are the proximity
    measurements; what each sensed robot reports (radius, max_speed) the record gathers on first read."""
    count = receiver.shape[0]
    relative = np.empty((count, 2))
    heading = np.empty(count, dtype=np.complex128)
    for c in range(count):
        ui, uj = np.uint64(receiver[c]), np.uint64(sender[c])  # unsigned: no negative-index fix-up
        turn = back[ui]
        tr, ti = turn.real, turn.imag
        relative[c, 0], relative[c, 1] = _turn_into(positions[uj, 0] - positions[ui, 0],
                                                    positions[uj, 1] - positions[ui, 1], tr, ti)
        own = compass[uj]
        hr, hi = _turn_into(own.real, own.imag, tr, ti)
        heading[c] = complex(hr, hi)
    return relative, heading


@njit
def graph_measurements(positions, back, compass, receiver, sender, weight, max_speed, n):  # pragma: no cover
    """The graph measurements of one step: into_receiver_frames' relative positions and headings (the world
    offsets taken from `positions`), the (n,) in-degrees, sum of the weights into each receiver edge by
    edge from 0 (np.bincount's order and bits), and each robot's budget max_speed_i / in-degree_i (n,), inf
    for none. What each sender reports (speed, turn rate, budget) is not written per edge here: the record
    gathers it on first read (robotsim.sensing.Measurements), as the rendezvous law never reads it (24 B an
    edge of stores saved, a second pass over the edges with them).

    The in-degree of a run of edges into one receiver is summed in a register and stored at the run's end
    (a sum through memory waits for its own store every edge); a receiver met again later goes on from its
    stored sum, so the additions are the same."""
    count = receiver.shape[0]
    in_degree = np.zeros(n)
    relative = np.empty((count, 2))
    heading = np.empty(count, dtype=np.complex128)
    current = -1
    total = 0.0
    for c in range(count):
        i, j = receiver[c], sender[c]
        ui, uj = np.uint64(i), np.uint64(j)  # unsigned: indexing without the negative-index fix-up
        if i != current:
            if current >= 0:
                in_degree[current] = total
            current = i
            total = in_degree[ui]
        total += weight[c]
        turn = back[ui]
        tr, ti = turn.real, turn.imag
        relative[c, 0], relative[c, 1] = _turn_into(positions[uj, 0] - positions[ui, 0],
                                                    positions[uj, 1] - positions[ui, 1], tr, ti)
        own = compass[uj]
        hr, hi = _turn_into(own.real, own.imag, tr, ti)
        heading[c] = complex(hr, hi)
    if current >= 0:
        in_degree[current] = total
    budget = np.empty(n)
    for i in range(n):
        budget[i] = max_speed[i] / in_degree[i] if in_degree[i] > 0 else math.inf
    return relative, heading, budget, in_degree


_TWO_PI = 2 * np.pi
_INVERSE_TWO_PI = 1.0 / _TWO_PI


@njit
def _wrap(angle):  # pragma: no cover - compiled
    """robotsim.geometry.wrap_angle of one angle, the same operations: to (-pi, pi]."""
    wrapped = angle - _TWO_PI * np.rint(angle * _INVERSE_TWO_PI)
    if wrapped <= -np.pi:
        wrapped += _TWO_PI
    if wrapped > np.pi:
        wrapped -= _TWO_PI
    return wrapped


@njit
def odometry(before, poses, compass_before, compass_now, out, turn):  # pragma: no cover - compiled
    """Each robot's own motion since `before` (N, 3) into out (N, 3): the displacement turned into the
    earlier frame, (dx + i dy) conj(compass_before), and the heading change wrapped; and into turn (N,) the
    turn as a unit complex number, compass_now conj(compass_before): numpy's complex products (fma)."""
    for i in range(poses.shape[0]):
        br, bi = compass_before[i].real, -compass_before[i].imag
        out[i, 0], out[i, 1] = _turn_into(poses[i, 0] - before[i, 0], poses[i, 1] - before[i, 1], br, bi)
        out[i, 2] = _wrap(poses[i, 2] - before[i, 2])
        tr, ti = _turn_into(compass_now[i].real, compass_now[i].imag, br, bi)
        turn[i] = complex(tr, ti)


@njit
def largest_move_squared(positions, anchor):  # pragma: no cover - compiled
    """max over robots of |positions - anchor|^2 (m^2), dx dx + dy dy as numpy forms it; -inf for none, nan
    if any is nan (as numpy's max: a robot thrown out of the world forces a rebuild)."""
    largest = -math.inf
    for i in range(positions.shape[0]):
        dx = positions[i, 0] - anchor[i, 0]
        dy = positions[i, 1] - anchor[i, 1]
        square = dx * dx + dy * dy
        if not square <= largest:
            if square != square:
                return math.nan
            largest = square
    return largest


# ---------------------------------------------------------------------------------------------- laws


@njit
def rendezvous_rates(offset, receiver, sender, heading_unit, relative, turn, weight, cap):  # pragma: no cover
    """The rendezvous estimator's edge sums (robotsim.laws.rendezvous): the (N, 2) rate
    sum_j a_ij min(cap_i, cap_j) (p_ij + e_j h_ij - e_i) of each receiver i, in its own frame.

    offset (N, 2) the estimates e (own frame); receiver, sender (E,); heading_unit (E,) h_ij = exp(1j
    (theta_j - theta_i)); relative (E, 2) the sensed offsets p_ij; turn (N,) complex turns into each
    receiver's current frame (delayed measurements) or (0,) for none; weight (E,) a_ij; cap (N,) gains.
    The complex products are numpy's, fma(a, c, -(b d)) + i fma(a, d, b c), and the sums run edge by edge
    from 0 as np.bincount's do: the same bits as the numpy it replaced. The sum of a run of edges into one
    receiver is kept in registers and stored at the run's end (a sum through memory waits for its own
    store every edge); a receiver met again later goes on from its stored sum: the same additions."""
    n = offset.shape[0]
    rate = np.zeros((n, 2))
    turned = turn.shape[0] > 0
    current = -1
    sum_x = sum_y = 0.0
    for c in range(receiver.shape[0]):
        i, j = receiver[c], sender[c]
        ui, uj = np.uint64(i), np.uint64(j)  # unsigned: indexing without the negative-index fix-up
        if i != current:
            if current >= 0:
                rate[current, 0] = sum_x
                rate[current, 1] = sum_y
            current = i
            sum_x, sum_y = rate[ui, 0], rate[ui, 1]
        hr, hi = heading_unit[c].real, heading_unit[c].imag
        ex, ey = offset[uj, 0], offset[uj, 1]
        rx = fma(ex, hr, -(ey * hi))  # e_j turned into the receiver's frame
        ry = fma(ex, hi, ey * hr)
        px, py = relative[c, 0], relative[c, 1]
        if turned:
            tr, ti = turn[ui].real, turn[ui].imag
            px, py = fma(px, tr, -(py * ti)), fma(px, ti, py * tr)
            rx, ry = fma(rx, tr, -(ry * ti)), fma(rx, ti, ry * tr)
        dx = (px + rx) - offset[ui, 0]
        dy = (py + ry) - offset[ui, 1]
        gain = weight[c] * min(cap[ui], cap[uj])
        sum_x += gain * dx
        sum_y += gain * dy
    if current >= 0:
        rate[current, 0] = sum_x
        rate[current, 1] = sum_y
    return rate


# ---------------------------------------------------------------------------------------------- physics


@njit
def smallest_clearance(positions, radii, pairs):  # pragma: no cover - compiled
    """min over pairs (a, b) of |c_a - c_b| - r_a - r_b (m); inf for no pairs."""
    best = math.inf
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        dx = positions[a, 0] - positions[b, 0]
        dy = positions[a, 1] - positions[b, 1]
        gap = math.sqrt(dx * dx + dy * dy) - radii[a] - radii[b]
        best = min(best, gap)
    return best


@njit
def nearest_centre_gap(positions, radii):  # pragma: no cover - compiled
    """min over robots i of |c_i - c_j| - r_i - r_j (m) with j the robot whose centre is nearest i's, over
    all pairs (for a few robots: what a KD-tree's two-nearest query gave); inf for fewer than two."""
    n = positions.shape[0]
    best = math.inf
    for i in range(n):
        nearest = math.inf
        other = -1
        for j in range(n):
            if j == i:
                continue
            dx = positions[j, 0] - positions[i, 0]
            dy = positions[j, 1] - positions[i, 1]
            distance = math.sqrt(dx * dx + dy * dy)
            if distance < nearest:
                nearest = distance
                other = j
        if other >= 0:
            best = min(best, nearest - radii[i] - radii[other])
    return best


@njit
def wall_offsets(positions, arena, walls, reach, obstacles):  # pragma: no cover - compiled
    """The closest wall and obstacle surface points within `reach` (m) of each robot: (K,) robot and (K, 2)
    world offset, walls first (x = 0, x = width, y = 0, y = height, each over all robots), then each
    obstacle (cx, cy, radius) over all robots: the order the numpy version built them in."""
    n = positions.shape[0]
    count = 0
    for w in range(4 if walls else 0):
        for i in range(n):
            if _wall_gap(positions, arena, w, i) < reach:
                count += 1
    for o in range(obstacles.shape[0]):
        for i in range(n):
            dx, dy = obstacles[o, 0] - positions[i, 0], obstacles[o, 1] - positions[i, 1]
            if math.hypot(dx, dy) - obstacles[o, 2] < reach:
                count += 1
    robot = np.empty(count, dtype=np.int64)
    offset = np.zeros((count, 2))
    k = 0
    for w in range(4 if walls else 0):
        for i in range(n):
            gap = _wall_gap(positions, arena, w, i)
            if gap < reach:
                robot[k] = i
                offset[k, w // 2] = (1.0 if w % 2 else -1.0) * gap
                k += 1
    for o in range(obstacles.shape[0]):
        for i in range(n):
            dx, dy = obstacles[o, 0] - positions[i, 0], obstacles[o, 1] - positions[i, 1]
            dist = math.hypot(dx, dy)
            if dist - obstacles[o, 2] < reach:
                scale = (dist - obstacles[o, 2]) / max(dist, 1e-12)
                robot[k] = i
                offset[k, 0] = dx * scale
                offset[k, 1] = dy * scale
                k += 1
    return robot, offset


@njit
def _wall_gap(positions, arena, wall, i):  # pragma: no cover - compiled
    """Distance (m) from robot i's centre to wall 0 (x = 0), 1 (x = width), 2 (y = 0) or 3 (y = height)."""
    if wall == 0:
        return positions[i, 0]
    if wall == 1:
        return arena[0] - positions[i, 0]
    if wall == 2:
        return positions[i, 1]
    return arena[1] - positions[i, 1]


# ---------------------------------------------------------------------------------------------- metrics


@njit
def _block_sum(values, start, n):  # pragma: no cover - compiled
    """values[start:start + n], n <= 128, summed as numpy's pairwise summation sums a block: sequentially
    below 8 values, else in eight running sums combined pairwise, then the rest."""
    if n < 8:
        total = 0.0
        for i in range(start, start + n):
            total += values[i]
        return total
    r0, r1, r2, r3 = values[start], values[start + 1], values[start + 2], values[start + 3]
    r4, r5, r6, r7 = values[start + 4], values[start + 5], values[start + 6], values[start + 7]
    i = 8
    whole = n - n % 8
    while i < whole:
        k = start + i
        r0 += values[k]
        r1 += values[k + 1]
        r2 += values[k + 2]
        r3 += values[k + 3]
        r4 += values[k + 4]
        r5 += values[k + 5]
        r6 += values[k + 6]
        r7 += values[k + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        total += values[start + i]
        i += 1
    return total


@njit
def _pairwise_half(n):  # pragma: no cover - compiled
    """Where numpy's pairwise summation splits n > 128 values: half of them, rounded down to a multiple of 8."""
    half = n // 2
    return half - half % 8


@njit
def _pairwise_sum(values, start, n):  # pragma: no cover - compiled
    """values[start:start + n] summed as numpy's add-reduction of a contiguous float64 array sums them
    (pairwise summation: blocks of up to 128 values, _block_sum, whose sums are added as the halves they
    were split into), so the reductions below give np.add.reduce's bits; a reduction's result is 0.0 plus
    this. The halving runs on an explicit stack (numba's cache does not take recursive functions)."""
    if n <= 128:
        return _block_sum(values, start, n)
    stack_start = np.empty(64, dtype=np.int64)  # depth <= log2(n / 128) + 1, far below 64
    stack_n = np.empty(64, dtype=np.int64)
    left_done = np.zeros(64, dtype=np.bool_)
    left_sum = np.empty(64)
    depth = 0
    stack_start[0], stack_n[0] = start, n
    while True:
        m = stack_n[depth]
        if m > 128:  # split: the left half first
            child = depth + 1
            stack_start[child], stack_n[child], left_done[child] = stack_start[depth], _pairwise_half(m), False
            depth = child
            continue
        value = _block_sum(values, stack_start[depth], m)
        depth -= 1
        while depth >= 0 and left_done[depth]:  # a right half: add it to its left half's sum, and up
            value = left_sum[depth] + value
            depth -= 1
        if depth < 0:
            return value
        left_sum[depth], left_done[depth] = value, True  # a left half: now its right half
        half = _pairwise_half(stack_n[depth])
        child = depth + 1
        stack_start[child], stack_n[child], left_done[child] = stack_start[depth] + half, stack_n[depth] - half, False
        depth = child


@njit
def _nan_max(largest, value):  # pragma: no cover - compiled
    """max as ndarray.max takes it: a nan anywhere makes the result nan."""
    if largest != largest or value != value:
        return math.nan
    return value if value > largest else largest


@njit
def _column_means(values, pairwise):  # pragma: no cover - compiled
    """(k,) the mean of each column of `values` (N, k) as np.add.reduce(values, axis=0) / N sums them: each
    column pairwise when the rows are numpy's inner loop (`pairwise`: one column, or columns laid out
    contiguously), else down the rows with one running sum per column (rows laid out contiguously)."""
    count, width = values.shape
    mean = np.zeros(width)
    if pairwise:
        for k in range(width):
            mean[k] = 0.0 + _pairwise_sum(values[:, k], 0, count)
    else:
        for i in range(count):
            for k in range(width):
                mean[k] += values[i, k]
    for k in range(width):
        mean[k] /= count
    return mean


@njit
def rms_disagreement(values, pairwise):  # pragma: no cover - compiled
    """RMS over rows of the distance of each row of `values` (N, k), k < 8, to the rows' mean: the
    look-ahead points' disagreement (robotsim.laws.Law.disagreement), with numpy's order of operations
    (the column sums as _column_means says, each row's squares in order, as numpy sums rows shorter than
    8 in any layout, and the N squared distances pairwise, as np.add.reduce does), so the same bits as
    sqrt(mean(|v - mean(v)|^2)) in numpy."""
    count, width = values.shape
    mean = _column_means(values, pairwise)
    distances = np.empty(count)
    for i in range(count):
        total = 0.0
        for k in range(width):
            centred = values[i, k] - mean[k]
            total += centred * centred
        distances[i] = total
    return math.sqrt((0.0 + _pairwise_sum(distances, 0, count)) / count)


@njit
def spread_and_speed(poses, velocities, max_speed, pairwise):  # pragma: no cover - compiled
    """(largest distance of a centre from the centroid (m), mean speed (m/s), largest max_speed (m/s)) of
    N > 0 robots (poses (N, 3), velocities (N, 3), max_speed (N,)): what the convergence test of point laws
    reads (robotsim.laws.Law.condition, Group.at_rest), in numpy's order of operations (the centroid as
    _column_means sums it, the mean speed pairwise, as np.add.reduce does), so the same bits.

    The spread is the largest of the centres' hypotenuses, found by their squares: a centre whose square
    is below (1 - 1e-9) times the largest cannot have the largest hypotenuse (the roundings of both are
    below 1e-15), so the hypotenuse (a libm call) is taken only for the few near the top; for every centre
    where a square is nan or could leave float range (libm's hypot then answers what the squares
    cannot: hypot(nan, inf) is inf)."""
    count = poses.shape[0]
    centroid = _column_means(poses[:, :2], pairwise)
    cx, cy = centroid[0], centroid[1]
    speeds = np.empty(count)
    fastest = -math.inf
    top = -math.inf
    odd = False
    for i in range(count):
        dx, dy = poses[i, 0] - cx, poses[i, 1] - cy
        square = dx * dx + dy * dy
        top = max(top, square)
        odd |= square != square
        speeds[i] = math.hypot(velocities[i, 0], velocities[i, 1])
    near_top = top * (1.0 - 1e-9) if 1e-280 < top < 1e280 and not odd else -math.inf
    spread = -math.inf
    for i in range(count):
        dx, dy = poses[i, 0] - cx, poses[i, 1] - cy
        if not dx * dx + dy * dy < near_top:
            spread = _nan_max(spread, math.hypot(dx, dy))
    for i in range(max_speed.shape[0]):
        fastest = _nan_max(fastest, max_speed[i])
    return spread, (0.0 + _pairwise_sum(speeds, 0, count)) / count, fastest


# ---------------------------------------------------------------------------------------------- laws, whole steps


@njit
def rendezvous_step(offset, rate, elapsed, move, odometry, odometry_turn, receiver, sender, heading_unit, relative,
                    frame_turn, weight, in_degree, gain, period, max_speed):  # pragma: no cover - compiled
    """The rendezvous estimator's whole step (robotsim.laws.rendezvous) in one pass, the numpy code's
    arithmetic in its order: (estimates e (N, 2), their rate, a copy of e for the safety filter's targets,
    the command u (N, 2)).

    With `move`, each estimate first moves on at last step's rate for `elapsed` s and is carried with the
    robot's own odometry, (e + rate elapsed - d) conj(turn) (numpy's complex product: fma), when
    `odometry` (N, 3) and `odometry_turn` (N,) are given (else (0, 3) and (0,)); then the edge sums
    (rendezvous_rates) with each edge's gain capped at min(gain, 0.5 / (period max(d_i, 1e-12))), and
    u = rate + gain e, each row scaled down to at most max_speed (robotsim.actuation.saturate_norm)."""
    n = offset.shape[0]
    own = np.empty((n, 2))
    carried = odometry.shape[0] == n and odometry_turn.shape[0] == n
    for i in range(n):
        x, y = offset[i, 0], offset[i, 1]
        if move:
            x = x + rate[i, 0] * elapsed
            y = y + rate[i, 1] * elapsed
            if carried:
                turn = odometry_turn[i]
                x, y = _turn_into(x - odometry[i, 0], y - odometry[i, 1], turn.real, -turn.imag)
        own[i, 0], own[i, 1] = x, y
    cap = np.empty(n)
    for i in range(n):
        degree = in_degree[i] if in_degree[i] >= 1e-12 or in_degree[i] != in_degree[i] else 1e-12
        limit = 0.5 / (period * degree)
        cap[i] = limit if limit < gain or limit != limit else gain
    new_rate = rendezvous_rates(own, receiver, sender, heading_unit, relative, frame_turn, weight, cap)
    command = np.empty((n, 2))
    for i in range(n):
        ux = new_rate[i, 0] + gain * own[i, 0]
        uy = new_rate[i, 1] + gain * own[i, 1]
        norm = math.hypot(ux, uy)
        scale = 1.0
        if norm > 0:
            share = max_speed[i] / norm
            if share < 1.0 or share != share:
                scale = share
        command[i, 0] = ux * scale
        command[i, 1] = uy * scale
    return own, new_rate, own.copy(), command


# ---------------------------------------------------------------------------------------------- sensing, whole steps


@njit
def wall_measurements(positions, arena, walls, reach, obstacles, back):  # pragma: no cover - compiled
    """wall_offsets' surface points turned into each robot's frame: (K,) robot and (K, 2) offsets, each
    (x + iy) back[robot] as numpy's complex product forms it (fma), the same bits as turning
    wall_offsets' answer with robotsim.geometry.rotate_unit."""
    robot, offset = wall_offsets(positions, arena, walls, reach, obstacles)
    for k in range(robot.shape[0]):
        turn = back[robot[k]]
        offset[k, 0], offset[k, 1] = _turn_into(offset[k, 0], offset[k, 1], turn.real, turn.imag)
    return robot, offset


@njit
def own_motion(before, poses, compass_before, compass_now, velocities, moved, odometry_out, turn_out,
               speed_out):  # pragma: no cover - compiled
    """What each robot senses of its own motion, in one pass (robotsim.simulation.Simulation.measure): with
    `moved`, the odometry kernel's displacement and turn since `before` into odometry_out (N, 3) and
    turn_out (N,) (not when robots came or went: then only speeds), and its forward speed along its heading
    into speed_out (N,), vx cos + vy sin as numpy forms it (two products, then their sum; no fma)."""
    if moved:
        odometry(before, poses, compass_before, compass_now, odometry_out, turn_out)
    for i in range(poses.shape[0]):
        speed_out[i] = velocities[i, 0] * compass_now[i].real + velocities[i, 1] * compass_now[i].imag


# ---------------------------------------------------------------------------------------------- actuation


@njit
def _np_maximum(a, b):  # pragma: no cover - compiled
    """np.maximum of two floats as its loops take it: nan if either is, the second on a tie (so of 0.0 and
    -0.0 the second)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a > b else b


@njit
def _np_minimum(a, b):  # pragma: no cover - compiled
    """np.minimum of two floats as its loops take it: nan if either is, the second on a tie."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a < b else b


@njit
def unicycle_commands(u, lookahead, max_speed, max_turn_rate):  # pragma: no cover - compiled
    """robotsim.actuation.point_to_unicycle in one pass: (N,) v = u_x and (N,) omega = u_y / lookahead,
    each clipped to +-its limit as np.minimum(np.maximum(x, -limit), limit) clips it (the same bits)."""
    n = u.shape[0]
    speed = np.empty(n)
    turn_rate = np.empty(n)
    _unicycle_into(u, lookahead, max_speed, max_turn_rate, speed, turn_rate)
    return speed, turn_rate


# ---------------------------------------------------------------------------------------------- physics exchange


@njit
def unpack_robots(state, rows, columns, poses, velocities):  # pragma: no cover - compiled
    """The robots' rows of one batched pymunk read (robotsim.physics.Physics.read): for each robot k, row
    rows[k] of state (bodies, 6), its x, y, angle into poses[k] (the angle wrapped to (-pi, pi] as
    robotsim.geometry.wrap_angle wraps it) and vx, vy, omega into velocities[k]; `columns` says where each
    of the six sits in a record."""
    # unsigned indices: no negative-index fix-up at each of the seven gathers a robot
    x, y, angle = np.uint64(columns[0]), np.uint64(columns[1]), np.uint64(columns[2])
    vx, vy, spin = np.uint64(columns[3]), np.uint64(columns[4]), np.uint64(columns[5])
    for k in range(rows.shape[0]):
        r = np.uint64(rows[k])
        poses[k, 0] = state[r, x]
        poses[k, 1] = state[r, y]
        poses[k, 2] = _wrap(state[r, angle])
        velocities[k, 0] = state[r, vx]
        velocities[k, 1] = state[r, vy]
        velocities[k, 2] = state[r, spin]


@njit
def aim_angles(state, rows, angle_column, spin_column, dt):  # pragma: no cover - compiled
    """(N,) each robot's heading predicted one step on, angle + omega dt, from its record (row rows[k] of
    the batched read `state`): where robotsim.physics.Physics.command aims the control body."""
    aim = np.empty(rows.shape[0])
    angle, spin = np.uint64(angle_column), np.uint64(spin_column)  # unsigned: no negative-index fix-up
    for k in range(rows.shape[0]):
        r = np.uint64(rows[k])
        aim[k] = state[r, angle] + state[r, spin] * dt
    return aim


@njit
def point_condition(poses, compass, lookahead, velocities, max_speed, pairwise):  # pragma: no cover - compiled
    """The convergence test's numbers for look-ahead points in one pass (robotsim.laws.Law.condition of a law
    that drives them): (the points' RMS disagreement, the centres' spread (m), mean speed (m/s), largest
    max_speed (m/s)) of N > 0 robots. The points are poses[:, :2] + compass lookahead (each product rounded,
    then the sum, as numpy forms them from the compass), laid out by rows as numpy's new arrays are, so
    rms_disagreement's sums; the spread and speeds as spread_and_speed takes them (`pairwise`: the poses'
    layout, _column_means)."""
    count = poses.shape[0]
    points = np.empty((count, 2))
    for i in range(count):
        points[i, 0] = poses[i, 0] + compass[i].real * lookahead
        points[i, 1] = poses[i, 1] + compass[i].imag * lookahead
    spread, mean_speed, fastest = spread_and_speed(poses, velocities, max_speed, pairwise)
    return rms_disagreement(points, False), spread, mean_speed, fastest


# ---------------------------------------------------------------------------------------------- the step's glue
# (fifth round, small N: work that was a Python-level sequence of calls, one call each)


@njit
def smallest_clearance_within(candidate_positions, positions, radii, receiver, sender, limit):
    # pragma: no cover - compiled
    """(any pair within, smallest gap): the clearance accounting's nearest gap when no pair is within contact
    reach, in one pass over the Verlet list's directed candidates (receiver, sender). The pairs are those
    with receiver < sender and |c_sender - c_receiver|^2 <= limit at `candidate_positions` (the search's, as
    radius_queries keeps them: the same difference, then dx dx + dy dy), in the candidates' order; the gap of
    each is smallest_clearance's at `positions` (now), so the result is smallest_clearance over
    radius_queries' unordered pairs of that radius, bit for bit, without the query's arrays."""
    best = math.inf
    found = False
    for c in range(receiver.shape[0]):
        i, j = receiver[c], sender[c]
        if i >= j:
            continue
        dx = candidate_positions[j, 0] - candidate_positions[i, 0]
        dy = candidate_positions[j, 1] - candidate_positions[i, 1]
        if not dx * dx + dy * dy <= limit:
            continue
        found = True
        gx = positions[i, 0] - positions[j, 0]
        gy = positions[i, 1] - positions[j, 1]
        gap = math.sqrt(gx * gx + gy * gy) - radii[i] - radii[j]
        best = min(best, gap)
    return found, best


@njit
def barrier_filter(u, targets, has_targets, max_speed, turn_box, near_receiver, near_z, wall_receiver, wall_z,
                   distance, share, rho, gamma, reach, convention, side_memory, until, step, escape_steps, out):
    # pragma: no cover - compiled
    """The safety filter of one step (robotsim.safety.SafetyFilter without robust tightening) in one call:
    barrier_constraints' half-planes, then filter_commands over them, into out (N, 2); returns what
    filter_commands returns. The half-planes, the pairs' distances and touching flags stay inside: the two
    calls from Python boxed five arrays and unboxed them again (about 0.5 us each at small N)."""
    rows, normals, bounds, dist, touching = barrier_constraints(near_receiver, near_z, wall_receiver, wall_z,
                                                                distance, share, rho, gamma, reach, u.shape[0])
    return filter_commands(u, targets, has_targets, max_speed, turn_box, rows, normals, bounds, near_receiver,
                           near_z, distance, dist, touching, convention, side_memory, until, step, escape_steps,
                           out)


@njit
def sensed_measurements(graph_positions, back_sensed, compass_sensed, receiver, sender, weight, max_speed,
                        near_positions, back, compass, near_receiver, near_sender, positions, arena, walls, reach,
                        obstacles):  # pragma: no cover - compiled
    """The sensor's compiled work of one step (robotsim.sensing.Sensor.measure) in one call:
    graph_measurements of the graph's edges in the sensed frames (`back_sensed`, `compass_sensed`: delayed
    ones under delay; the world offsets from `graph_positions`), into_receiver_frames of the safety range's
    pairs (offsets from `near_positions`, the search's) and wall_measurements of the walls and obstacles,
    both in the current frames (`back`, `compass`). Returns their eight arrays in that order. One dispatch
    instead of three, with the arguments they share passed once."""
    relative, heading, budget, in_degree = graph_measurements(graph_positions, back_sensed, compass_sensed,
                                                              receiver, sender, weight, max_speed, back.shape[0])
    near_relative, near_heading = into_receiver_frames(near_positions, back, compass, near_receiver, near_sender)
    wall_receiver, wall_relative = wall_measurements(positions, arena, walls, reach, obstacles, back)
    return relative, heading, budget, in_degree, near_relative, near_heading, wall_receiver, wall_relative


@njit
def _unicycle_into(u, lookahead, max_speed, max_turn_rate, speed, turn_rate):  # pragma: no cover - compiled
    """unicycle_commands' v and omega into speed (N,) and turn_rate (N,)."""
    for i in range(u.shape[0]):
        speed[i] = _np_minimum(_np_maximum(u[i, 0], -max_speed[i]), max_speed[i])
        turn_rate[i] = _np_minimum(_np_maximum(u[i, 1] / lookahead, -max_turn_rate[i]), max_turn_rate[i])


@njit
def unicycle_aim(u, lookahead, max_speed, max_turn_rate, state, rows, angle_column, spin_column, dt, speed,
                 turn_rate):  # pragma: no cover - compiled
    """A control step's actuation up to numpy's cosines (robotsim.physics.Physics.command_point) in one
    call: unicycle_commands of u into speed and turn_rate (N,), and aim_angles of the last read, returned."""
    _unicycle_into(u, lookahead, max_speed, max_turn_rate, speed, turn_rate)
    return aim_angles(state, rows, angle_column, spin_column, dt)


@njit
def velocity_records(state, source, control_rows, vx_column, spin_column, speed, cos_aim, sin_aim, turn_rate,
                     write):  # pragma: no cover - compiled
    """The batched velocity write (robotsim.physics.Physics.command) into `write` (bodies, 3): every body's
    vx, vy, omega as last read (`state`'s columns `source`), the control bodies' rows (`control_rows`) set to
    speed along (cos_aim, sin_aim) and turn_rate. The physics keeps one write array for the whole run, handed
    to pymunk once, instead of a new array (and its hand-over) every physics step."""
    # unsigned indices: no negative-index fix-up at each gather and store
    s0, s1, s2 = np.uint64(source[0]), np.uint64(source[1]), np.uint64(source[2])
    for r in range(state.shape[0]):
        write[r, 0] = state[r, s0]
        write[r, 1] = state[r, s1]
        write[r, 2] = state[r, s2]
    vx, vy, spin = np.uint64(vx_column), np.uint64(vx_column + 1), np.uint64(spin_column)
    for k in range(control_rows.shape[0]):
        control = np.uint64(control_rows[k])
        write[control, vx] = speed[k] * cos_aim[k]
        write[control, vy] = speed[k] * sin_aim[k]
        write[control, spin] = turn_rate[k]


@njit
def radius_queries_bounded(positions, receiver, sender, limits, once, bounds):  # pragma: no cover - compiled
    """radius_queries with its two row-start arrays written into bounds (2 R + 2,) int64 (start, then
    pair_start) instead of returned: three arrays come back to Python, not five (each returned array is
    boxed, about 0.5 us at small N)."""
    start, out_receiver, out_sender, pair_start, out_pairs = radius_queries(positions, receiver, sender, limits,
                                                                            once)
    queries = limits.shape[0]
    for k in range(queries + 1):
        bounds[k] = start[k]
        bounds[queries + 1 + k] = pair_start[k]
    return out_receiver, out_sender, out_pairs


@njit
def sensed_with_own_motion(before, poses, compass_before, velocities, moved, odometry_out, turn_out, speed_out,
                           graph_positions, back, compass, receiver, sender, weight, max_speed, near_positions,
                           near_receiver, near_sender, positions, arena, walls, reach,
                           obstacles):  # pragma: no cover - compiled
    """A step's measurements without delay in one call: own_motion (each robot's speed into speed_out, its
    odometry into odometry_out and turn_out when `moved`), then sensed_measurements with every frame the
    current one (`back`, `compass`: conj(compass) and the compass of `poses`). Returns sensed_measurements'
    eight arrays."""
    own_motion(before, poses, compass_before, compass, velocities, moved, odometry_out, turn_out, speed_out)
    # (the three kernels called here, not through sensed_measurements: each level of calls is compiled again
    # with its callees, which the first process on a machine pays)
    relative, heading, budget, in_degree = graph_measurements(graph_positions, back, compass, receiver, sender,
                                                              weight, max_speed, back.shape[0])
    near_relative, near_heading = into_receiver_frames(near_positions, back, compass, near_receiver, near_sender)
    wall_receiver, wall_relative = wall_measurements(positions, arena, walls, reach, obstacles, back)
    return relative, heading, budget, in_degree, near_relative, near_heading, wall_receiver, wall_relative


@njit
def unpack_state(records, state, rows, columns, poses, velocities):  # pragma: no cover - compiled
    """One batched pymunk read (robotsim.physics.Physics.read): its flat records (bodies x 6, pymunk's buffer)
    copied into `state` (bodies, 6), which command() edits and writes back, then unpack_robots of it."""
    stride = state.shape[1]
    if records.shape[0] != state.shape[0] * stride:
        raise ValueError("the batched read's records do not fit the bodies' rows")
    for r in range(state.shape[0]):
        for c in range(stride):
            state[r, c] = records[r * stride + c]
    unpack_robots(state, rows, columns, poses, velocities)
