"""Law kernels: the rendezvous estimator's step and the convergence test's numbers."""

from __future__ import annotations

import math

import numpy as np

from .._jit import fma, njit
from .common import _turn_into


@njit
def rendezvous_rates(offset, receiver, sender, heading_unit, relative, turn, weight, cap):  # pragma: no cover
    """(N, 2) rendezvous estimator rates (m/s) in each receiver's frame: the weighted, capped edge sums.

    The rendezvous estimator's edge sums (robotsim.laws.rendezvous): the (N, 2) rate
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


@njit
def rendezvous_step(offset, rate, elapsed, move, odometry, odometry_turn, receiver, sender, heading_unit, relative,
                    frame_turn, weight, in_degree, gain, period, max_speed):  # pragma: no cover - compiled
    """The rendezvous law's step: (N, 2) estimates (m), their rate (m/s), targets (m), commands (m/s).

    The rendezvous estimator's whole step (robotsim.laws.rendezvous) in one pass, the numpy code's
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


@njit
def _block_sum(values, start, n):  # pragma: no cover - compiled
    """Sum of values[start:start + n], n <= 128, as numpy's pairwise summation sums one block.

    values[start:start + n], n <= 128, summed as numpy's pairwise summation sums a block: sequentially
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
    """Where numpy's pairwise summation splits n > 128 values."""
    half = n // 2
    return half - half % 8


@njit
def _pairwise_sum(values, start, n):  # pragma: no cover - compiled
    """Sum of values[start:start + n] in numpy's pairwise order.

    values[start:start + n] summed as numpy's add-reduction of a contiguous float64 array sums them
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
    """max(largest, value), nan if either is nan."""
    if largest != largest or value != value:
        return math.nan
    return value if value > largest else largest


@njit
def _column_means(values, pairwise):  # pragma: no cover - compiled
    """(k,) column means of the (N, k) `values`.

    (k,) the mean of each column of `values` (N, k) as np.add.reduce(values, axis=0) / N sums them: each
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
    """RMS distance (units of `values`) of the (N, k) rows from their mean.

    RMS over rows of the distance of each row of `values` (N, k), k < 8, to the rows' mean: the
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
    """(largest centre distance from the centroid (m), mean speed (m/s), largest max_speed (m/s)) of N > 0.

    (largest distance of a centre from the centroid (m), mean speed (m/s), largest max_speed (m/s)) of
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


@njit
def point_condition(poses, compass, lookahead, velocities, max_speed, pairwise):  # pragma: no cover - compiled
    """(look-ahead points' RMS disagreement (m), spread (m), mean speed (m/s), largest max_speed (m/s)).

    The convergence test's numbers for look-ahead points in one pass (robotsim.laws.Law.condition of a law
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
