"""Law kernels: the rendezvous estimator's step and the convergence test's numbers."""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .common import _turn_into


@njit
def rendezvous_rates(offset, receiver, sender, heading_unit, relative, turn, weight, cap):  # pragma: no cover
    """(N, 2) rendezvous estimator rates (m/s) in each receiver's frame: the weighted, capped edge sums.

    The rendezvous estimator's edge sums (robotsim.laws.rendezvous): the (N, 2) rate
    sum_j a_ij min(cap_i, cap_j) (p_ij + e_j h_ij - e_i) of each receiver i, in its own frame.

    offset (N, 2) the estimates e (own frame); receiver, sender (E,); heading_unit (E,) h_ij = exp(1j
    (theta_j - theta_i)); relative (E, 2) the sensed offsets p_ij; turn (N,) complex turns into each
    receiver's current frame (delayed measurements) or (0,) for none; weight (E,) a_ij; cap (N,) gains.
    The sum of a run of edges into one receiver is kept in registers and stored at the run's end (a sum
    through memory waits for its own store every edge); a receiver met again later goes on from its
    stored sum, so the edges may come in any order."""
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
        rx, ry = _turn_into(ex, ey, hr, hi)  # e_j turned into the receiver's frame
        px, py = relative[c, 0], relative[c, 1]
        if turned:
            tr, ti = turn[ui].real, turn[ui].imag
            px, py = _turn_into(px, py, tr, ti)
            rx, ry = _turn_into(rx, ry, tr, ti)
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

    The rendezvous estimator's whole step (robotsim.laws.rendezvous) in one pass: (estimates e (N, 2),
    their rate, a copy of e for the safety filter's targets, the command u (N, 2)).

    With `move`, each estimate first moves on at last step's rate for `elapsed` s and is carried with the
    robot's own odometry, (e + rate elapsed - d) conj(turn), when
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
        cap[i] = min(gain, 0.5 / (period * max(in_degree[i], 1e-12)))
    new_rate = rendezvous_rates(own, receiver, sender, heading_unit, relative, frame_turn, weight, cap)
    command = np.empty((n, 2))
    for i in range(n):
        ux = new_rate[i, 0] + gain * own[i, 0]
        uy = new_rate[i, 1] + gain * own[i, 1]
        norm = math.hypot(ux, uy)
        scale = max_speed[i] / norm if norm > max_speed[i] else 1.0
        command[i, 0] = ux * scale
        command[i, 1] = uy * scale
    return own, new_rate, own.copy(), command


@njit
def _column_means(values):  # pragma: no cover - compiled
    """(k,) column means of the (N, k) `values`, N > 0."""
    count, width = values.shape
    mean = np.zeros(width)
    for i in range(count):
        for k in range(width):
            mean[k] += values[i, k]
    for k in range(width):
        mean[k] /= count
    return mean


@njit
def rms_disagreement(values):  # pragma: no cover - compiled
    """RMS distance (units of `values`) of the (N, k) rows from their mean, N > 0: sqrt(mean |v_i - v_mean|^2).

    The look-ahead points' disagreement (robotsim.laws.Law.disagreement)."""
    count, width = values.shape
    mean = _column_means(values)
    total = 0.0
    for i in range(count):
        for k in range(width):
            centred = values[i, k] - mean[k]
            total += centred * centred
    return math.sqrt(total / count)


@njit
def spread_and_speed(poses, velocities, max_speed):  # pragma: no cover - compiled
    """(largest centre distance from the centroid (m), mean speed (m/s), largest max_speed (m/s)) of N > 0.

    poses (N, 3), velocities (N, 3), max_speed (N,): what the convergence test of point laws reads
    (robotsim.laws.Law.condition, Group.at_rest). A nan among the centres or limits makes its number nan, so
    a robot thrown out of the world never counts as converged. The spread is the square root of the largest
    squared distance: one square root, not one per robot."""
    count = poses.shape[0]
    # the centroid, summed in row order as _column_means sums; not _column_means(poses[:, :2]): that strided,
    # read-only slice would compile _column_means a second time
    cx = cy = 0.0
    for i in range(count):
        cx += poses[i, 0]
        cy += poses[i, 1]
    cx /= count
    cy /= count
    top = -math.inf
    odd = False
    speed_sum = 0.0
    for i in range(count):
        dx, dy = poses[i, 0] - cx, poses[i, 1] - cy
        square = dx * dx + dy * dy
        top = max(top, square)
        odd |= square != square
        speed_sum += math.hypot(velocities[i, 0], velocities[i, 1])
    fastest = -math.inf
    for i in range(max_speed.shape[0]):
        if max_speed[i] != max_speed[i]:
            fastest = math.nan
            break
        fastest = max(fastest, max_speed[i])
    spread = math.nan if odd else math.sqrt(top)
    return spread, speed_sum / count, fastest


@njit
def point_condition(poses, compass, lookahead, velocities, max_speed):  # pragma: no cover - compiled
    """(look-ahead points' RMS disagreement (m), spread (m), mean speed (m/s), largest max_speed (m/s)).

    The convergence test's numbers for look-ahead points in one pass (robotsim.laws.Law.condition of a law
    that drives them) of N > 0 robots: the points are poses[:, :2] + compass lookahead (m), their
    rms_disagreement; the spread and speeds as spread_and_speed takes them."""
    count = poses.shape[0]
    points = np.empty((count, 2))
    for i in range(count):
        points[i, 0] = poses[i, 0] + compass[i].real * lookahead
        points[i, 1] = poses[i, 1] + compass[i].imag * lookahead
    spread, mean_speed, fastest = spread_and_speed(poses, velocities, max_speed)
    return rms_disagreement(points), spread, mean_speed, fastest
