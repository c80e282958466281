"""The compiled kernels against plain references: numpy's own formulas and brute force.

A kernel's rotations (complex products) agree with numpy's to rounding (numpy may fuse a multiply-add); the
rest, sums in the same order, selections and orders, exactly."""


import numpy as np

from robotsim.geometry import rotate_unit, unit_complex
from robotsim.kernels import filter_commands, graph_measurements, group_by, into_receiver_frames, radius_queries

from test_qp import brute_force


def close(got, want):
    """Equal to rounding: a few ulps of numbers of order one (the rotations' products)."""
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_sensing_kernels_agree_with_numpys_formulas():
    rng = np.random.default_rng(5)
    n, k = 300, 5000
    positions = rng.uniform(0, 10, size=(n, 3))[:, :2]  # a strided view, as poses[:, :2] is
    order = np.lexsort((rng.integers(0, n, k), rng.integers(0, n, k)))
    receiver, sender = rng.integers(0, n, k), rng.integers(0, n, k)
    receiver, sender = np.sort(receiver), sender[order]  # any order: the kernel keeps the candidates' order
    offset = positions.take(sender, axis=0) - positions.take(receiver, axis=0)
    d2 = offset[:, 0] * offset[:, 0] + offset[:, 1] * offset[:, 1]
    radii = np.array([3.0, 1.5, 0.4, 0.0])  # nested or not, any order; the last keeps coincident pairs only
    once = np.array([False, True, True, False])
    start, got_receiver, got_sender, pair_start, pairs = radius_queries(positions, receiver, sender, radii * radii,
                                                                        once)
    for q, radius in enumerate(radii):
        keep = (d2 <= radius * radius).nonzero()[0]
        rows = slice(start[q], start[q + 1])
        np.testing.assert_array_equal(got_receiver[rows], receiver[keep])
        np.testing.assert_array_equal(got_sender[rows], sender[keep])
        unordered = pairs[pair_start[q]:pair_start[q + 1]]
        if once[q]:
            one_way = keep[receiver[keep] < sender[keep]]
            np.testing.assert_array_equal(unordered, np.column_stack((receiver[one_way], sender[one_way])))
        else:
            assert len(unordered) == 0
    assert start[1] - start[0] > start[2] - start[1] > start[3] - start[2] > 0  # the test sees each radius
    compass = unit_complex(rng.uniform(-4, 4, n))
    back = compass.conj()
    # the frames: each pair's offset taken from the positions (numpy's take-and-subtract), then turned
    relative, heading = into_receiver_frames(positions, compass, receiver, sender)
    close(relative, rotate_unit(offset, back.take(receiver)))
    close(heading, compass.take(sender) * back.take(receiver))
    # the graph's measurements: the same frames, the in-degrees (np.bincount's sums) and the budgets
    weight, max_speed = rng.uniform(0.1, 2, k), rng.uniform(0.1, 1, n)
    graph_receiver = receiver % (n - 30)  # the last 30 robots measure nobody: their budget is inf
    graph_offset = positions.take(sender, axis=0) - positions.take(graph_receiver, axis=0)
    got = graph_measurements(positions, compass, graph_receiver, sender, weight, max_speed, n)
    in_degree = np.bincount(graph_receiver, weights=weight, minlength=n)
    budget = np.full(n, np.inf)
    np.divide(max_speed, in_degree, out=budget, where=in_degree > 0)
    assert np.isinf(budget).any()
    close(got[0], rotate_unit(graph_offset, back.take(graph_receiver)))
    close(got[1], compass.take(sender) * back.take(graph_receiver))
    np.testing.assert_array_equal(got[2], budget)
    np.testing.assert_array_equal(got[3], in_degree)


def test_group_by_is_a_stable_counting_sort():
    rows = np.array([2, 0, 2, 1, 0, 2])
    start, order = group_by(rows, 4)
    np.testing.assert_array_equal(start, [0, 2, 3, 6, 6])
    np.testing.assert_array_equal(order, [1, 4, 3, 0, 2, 5])


def _filtered_without_pairs(seed: int, n: int, most_rows: int, *, lowest_bound: float, zero_normals: float = 0.0):
    """Random commands, limits and half-planes (fewer than `most_rows` a robot, bounds drawn from
    [lowest_bound, 1), a `zero_normals` fraction of normals zero) for n robots, and filter_commands' answer
    with no proximity pairs (so no deadlock rule): (u, max_speed, turn, rows, normals, bounds, out)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(0, 0.6, size=(n, 2))
    max_speed = rng.uniform(0.2, 0.8, n)
    turn = rng.uniform(0.1, 0.5, n)
    rows = np.repeat(np.arange(n), rng.integers(0, most_rows, n))
    normals = rng.normal(0, 1.0, size=(len(rows), 2))
    if zero_normals:
        normals[rng.random(len(rows)) < zero_normals] = 0.0
    bounds = rng.uniform(lowest_bound, 1.0, size=len(rows))
    none = np.zeros(0, dtype=np.int64)
    out = np.empty((n, 2))
    side, until = np.zeros(n), np.zeros(n, dtype=np.int64)
    filter_commands(u, u, False, max_speed, turn, rows, normals, bounds, none, np.zeros((0, 2)), np.zeros(0),
                    np.zeros(0), np.zeros(0, dtype=np.bool_), 1.0, side, until, 1, 150, out)
    return u, max_speed, turn, rows, normals, bounds, out


def test_filter_is_the_exact_qp_then_the_unicycle_projection_on_random_problems():
    # no proximity pairs: the deadlock rule finds no blocker, so each command is the slide QP's optimum
    # (over the disc's box and the half-planes), then u_x clipped to what z_x u_x <= b allows
    n = 300
    # b >= 0: u = 0 is always allowed
    u, max_speed, turn, rows, normals, bounds, out = _filtered_without_pairs(8, n, 7, lowest_bound=0.0)
    moved = 0
    for i in range(n):
        mine = rows == i
        slide = brute_force(u[i], np.array([max_speed[i], max_speed[i]]), normals[mine], bounds[mine])
        zx, b = normals[mine, 0], bounds[mine]
        hi = min([bi / z for z, bi in zip(zx, b) if z > 1e-12], default=np.inf)
        lo = max([bi / z for z, bi in zip(zx, b) if z < -1e-12], default=-np.inf)
        expected = (np.clip(np.clip(slide[0], -max_speed[i], max_speed[i]), lo, hi),
                    np.clip(slide[1], -turn[i], turn[i]))
        np.testing.assert_allclose(out[i], expected, atol=1e-7)
        moved += np.abs(out[i] - u[i]).max() > 1e-3
    assert moved > n // 2


def test_wall_offsets_against_a_loop_over_robots_walls_and_obstacles():
    from robotsim.kernels import wall_offsets

    rng = np.random.default_rng(4)
    positions = rng.uniform(0, 6, size=(200, 2))
    obstacles = np.array([[2.0, 2.0, 0.5], [4.5, 1.0, 0.3]])
    reach = 0.8
    expected_robot, expected_offset = [], []
    for wall, (axis, sign) in enumerate(((0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0))):
        for i, p in enumerate(positions):
            gap = (p[axis], 6.0 - p[axis])[int(sign > 0)]
            if gap < reach:
                offset = [0.0, 0.0]
                offset[axis] = sign * gap
                expected_robot.append(i)
                expected_offset.append(offset)
    for cx, cy, radius in obstacles:
        for i, (x, y) in enumerate(positions):
            dist = np.hypot(cx - x, cy - y)
            if dist - radius < reach:
                expected_robot.append(i)
                expected_offset.append([(cx - x) * (dist - radius) / dist, (cy - y) * (dist - radius) / dist])
    robot, offset = wall_offsets(positions, np.array([6.0, 6.0]), True, reach, obstacles)
    np.testing.assert_array_equal(robot, expected_robot)
    np.testing.assert_allclose(offset, expected_offset, rtol=0, atol=1e-15)
    assert len(robot) > 50
    robot, offset = wall_offsets(positions, np.zeros(2), False, reach, np.zeros((0, 3)))
    assert robot.shape == (0,) and offset.shape == (0, 2)


def _rendezvous_rates_numpy(offset, receiver, sender, heading_unit, relative, turn, weight, cap):
    """The rendezvous estimator's edge sums in numpy: complex products and np.bincount."""
    offset_c = offset.copy().view(np.complex128)[:, 0]
    reported = offset_c.take(sender) * heading_unit
    relative_c = relative.copy().view(np.complex128)[:, 0]
    if turn is not None:
        edge_turn = turn.take(receiver)
        relative_c = relative_c * edge_turn
        reported = reported * edge_turn
    difference = relative_c + reported - offset_c.take(receiver)
    edge_gain = weight * np.minimum(cap.take(receiver), cap.take(sender))
    n = len(offset)
    rate = np.empty((n, 2))
    rate[:, 0] = np.bincount(receiver, weights=edge_gain * difference.real, minlength=n)
    rate[:, 1] = np.bincount(receiver, weights=edge_gain * difference.imag, minlength=n)
    return rate


def test_rendezvous_kernel_agrees_with_numpy_with_and_without_delayed_frames():
    from robotsim.kernels import rendezvous_rates

    rng = np.random.default_rng(11)
    n, k = 200, 3000
    offset = rng.normal(size=(n, 2))
    receiver, sender = rng.integers(0, n, k), rng.integers(0, n, k)
    heading_unit = unit_complex(rng.uniform(-4, 4, k))
    relative = rng.normal(size=(k, 2)) * 3
    weight = rng.uniform(0.1, 2, k)
    cap = rng.uniform(0.1, 5, n)
    turn = np.exp(-1j * rng.uniform(-0.3, 0.3, n))
    by_receiver = np.argsort(receiver, kind="stable")  # as the sensor hands edges: runs by receiver
    for frames in (None, turn):
        for edges in (np.arange(k), by_receiver):  # the sums kept in registers over a run, or met again
            r, s = receiver[edges], sender[edges]
            h, p, w = heading_unit[edges], relative[edges], weight[edges]
            got = rendezvous_rates(offset, r, s, h, p, np.zeros(0, complex) if frames is None else frames, w, cap)
            want = _rendezvous_rates_numpy(offset, r, s, h, p, frames, w, cap)
            close(got, want)
    # a robot with no in-edges gets a zero rate
    assert np.all(rendezvous_rates(offset, receiver[:0], sender[:0], heading_unit[:0], relative[:0],
                                   np.zeros(0, complex), weight[:0], cap) == 0)


def test_odometry_and_largest_move_agree_with_numpy():
    from robotsim.geometry import wrap_angle
    from robotsim.kernels import largest_move_squared, odometry

    rng = np.random.default_rng(8)
    n = 500
    before = np.column_stack((rng.uniform(0, 10, (n, 2)), rng.uniform(-np.pi, np.pi, n)))
    poses = before + np.column_stack((rng.normal(0, 0.05, (n, 2)), rng.normal(0, 2.5, n)))
    poses[:5, 2] = before[:5, 2] + np.array([np.pi, -np.pi, 3 * np.pi, 0.0, -3 * np.pi])  # the wrap's ends
    poses[:, 2] = wrap_angle(poses[:, 2])
    compass_before, compass_now = unit_complex(before[:, 2]), unit_complex(poses[:, 2])
    out, turn = np.empty((n, 3)), np.empty(n, dtype=np.complex128)
    odometry(before, poses, compass_before, compass_now, out, turn)
    back = compass_before.conj()
    close(out[:, :2], rotate_unit(poses[:, :2] - before[:, :2], back))
    np.testing.assert_array_equal(out[:, 2], wrap_angle(poses[:, 2] - before[:, 2]))
    close(turn, compass_now * back)
    d = poses[:, :2] - before[:, :2]
    assert largest_move_squared(poses[:, :2], before[:, :2]) == (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).max()
    poses[7, 0] = np.nan  # a robot gone to nan forces a rebuild
    assert np.isnan(largest_move_squared(poses[:, :2], before[:, :2]))


def test_filter_slide_is_solve_one_bit_for_bit_with_the_relaxed_retry():
    # filter_commands asks solve_one's first question itself (no call for robots with nothing binding):
    # its slide must stay solve_one's, bit for bit, infeasible starts (b < 0, zero normals) and their
    # relaxed retry included. No proximity pairs: no deadlock rule, so out = the slide, then the unicycle step.
    from robotsim.kernels import solve_one
    from robotsim.kernels.safety import _forward_interval

    n = 400
    # zero normals (infeasible where b < 0) and b < 0 somewhere: infeasible starts
    u, max_speed, turn, rows, normals, bounds, out = _filtered_without_pairs(21, n, 9, lowest_bound=-0.4,
                                                                             zero_normals=0.03)
    start = np.searchsorted(rows, np.arange(n + 1))
    scratch_a, scratch_b, key = np.empty((64, 2)), np.empty(64), np.empty(64)
    infeasible = kinds = 0
    for i in range(n):
        a, b, h = normals[start[i]:start[i + 1]], bounds[start[i]:start[i + 1]], max_speed[i]
        sx, sy, bad = solve_one(u[i, 0], u[i, 1], h, h, a, b, 0, len(b), scratch_a, scratch_b, key)
        if bad:
            sx, sy, _ = solve_one(u[i, 0], u[i, 1], h, h, a, np.maximum(b, 0.0), 0, len(b), scratch_a, scratch_b,
                                  key)
            infeasible += 1
        lo, hi = _forward_interval(a, b, 0, len(b), -np.inf)
        if lo > hi:
            lo, hi = _forward_interval(a, b, 0, len(b), 0.0)
        expected = (min(max(min(max(sx, -h), h), lo), max(lo, hi)), min(max(sy, -turn[i]), turn[i]))
        assert (out[i, 0], out[i, 1]) == expected, i
        kinds |= 1 if bad else (2 if (sx, sy) != (min(max(u[i, 0], -h), h), min(max(u[i, 1], -h), h)) else 4)
    assert infeasible > 20 and kinds == 7  # infeasible, binding and free robots are all there


def test_run_starts_are_the_counting_sorts_offsets_and_tell_the_order():
    from robotsim.kernels.common import _run_starts

    rng = np.random.default_rng(4)
    for n, k in ((1, 0), (1, 5), (7, 0), (7, 3), (50, 400), (50, 20)):  # values absent at either end too
        rows = np.sort(rng.integers(0, n, k))
        for laid in (rows, rows.astype(np.int32)):
            start, ascending = _run_starts(laid, n)
            assert ascending
            np.testing.assert_array_equal(start, group_by(rows, n)[0])
    assert not _run_starts(np.array([0, 2, 1]), 3)[1] and not _run_starts(np.array([1, 0]), 2)[1]
    assert _run_starts(np.zeros(0, dtype=np.int64), 4)[1]


def _barrier_numpy(i, z, k, w, distance, share, rho, gamma, reach):
    """The centre barriers built with numpy, as a reference: rows grouped by robot by a stable sort of the
    pairs' then the walls' rows, b = share gamma (|z|^2 - D^2) / 2 and gamma (|w|^2 - rho^2) / 2."""
    zz = z[:, 0] * z[:, 0] + z[:, 1] * z[:, 1]
    dist = np.sqrt(zz)
    robot_b = share * gamma * (zz - distance * distance) / 2.0
    wall_b = gamma * (w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1] - rho * rho) / 2.0
    rows = np.concatenate((i, k))
    order = rows.argsort(kind="stable")
    normals, bounds = np.concatenate((z, w)), np.concatenate((robot_b, wall_b))
    return rows[order], normals[order], bounds[order], dist, dist < distance + reach


def _barrier_constraints(i, z, k, w, distance, share, rho, gamma, reach, n):
    """kernels.barrier_constraints into fresh outputs: (rows, normals, bounds, dist, touching)."""
    from robotsim.kernels import barrier_constraints

    total = len(i) + len(k)
    out = (np.empty(total, dtype=np.int64), np.empty((total, 2)), np.empty(total), np.empty(len(i)),
           np.empty(len(i), dtype=bool))
    barrier_constraints(i, z, k, w, distance, share, rho, gamma, reach, n, *out)
    return out


def test_barrier_constraints_are_numpys_rows_for_sorted_and_unsorted_pairs():

    rng = np.random.default_rng(12)
    n, pairs, walls = 80, 900, 60
    i = np.sort(rng.integers(0, n - 5, pairs))  # the last robots sense nobody
    z = rng.normal(0, 0.5, (pairs, 2))
    k = rng.integers(0, n, walls)  # the walls come wall by wall, not by robot
    w = rng.normal(0, 0.3, (walls, 2))
    distance = rng.uniform(0.2, 0.3, pairs)
    for share, rho in ((np.array([0.5]), np.array([0.12])), (rng.uniform(0, 1, pairs), rng.uniform(0.1, 0.2, walls))):
        for order in (np.arange(pairs), rng.permutation(pairs)):  # as sensed (by receiver), and any order
            one_share = share if len(share) == 1 else share[order]
            got = _barrier_constraints(i[order], z[order], k, w, distance[order], one_share, rho, 2.0, 0.3, n)
            want = _barrier_numpy(i[order], z[order], k, w, distance[order], one_share if len(share) > 1 else 0.5,
                                  rho if len(rho) > 1 else rho[0], 2.0, 0.3)
            for value, expected in zip(got, want):
                np.testing.assert_array_equal(value, expected)


def test_filter_gives_the_same_bits_whatever_the_order_of_the_robots_pair_runs():
    # the sensor hands the proximity pairs sorted by receiver (each robot's a run, found without a sort);
    # the same pairs with the robots' runs in another order (faulty sensing may) go through the counting
    # sort, and every command, count and escape memory must come out the same, the deadlock rule busy
    rng = np.random.default_rng(9)
    n = 200
    positions = rng.normal(0, 1.0, (n, 2))  # a dense cluster: robots 0.2 m wide, many touching
    d = positions[None, :, :] - positions[:, None, :]
    near = (np.hypot(d[..., 0], d[..., 1]) < 0.7) & ~np.eye(n, dtype=bool)
    receiver, sender = near.nonzero()
    z = d[receiver, sender]
    distance = np.full(len(receiver), 0.22)
    rows, normals, bounds, dist, touching = _barrier_constraints(
        receiver, z, np.zeros(0, dtype=np.int64), np.zeros((0, 2)), distance, np.array([0.5]), np.array([0.1]),
        2.0, 0.3, n)
    targets = -positions + rng.normal(0, 0.1, (n, 2))  # everyone wants the middle
    u = 0.5 * targets / np.hypot(targets[:, 0], targets[:, 1])[:, None]
    max_speed, turn = np.full(n, 0.5), np.full(n, 1.2)
    runs = rng.permutation(n)  # the robots' runs shuffled, each robot's pairs kept in their order
    shuffled = np.lexsort((np.arange(len(receiver)), runs[receiver]))
    answers = []
    for order in (np.arange(len(receiver)), shuffled):
        side, until = np.zeros(n), np.zeros(n, dtype=np.int64)
        until[::7] = 10  # some robots escaping already
        out = np.empty((n, 2))
        counts = filter_commands(u, targets, True, max_speed, turn, rows, normals, bounds, receiver[order],
                                 z[order], distance[order], dist[order], touching[order], 1.0, side, until, 5,
                                 150, out)
        answers.append((counts, out, side, until))
    assert answers[0][0][1] > 0 and answers[0][0][0] > n // 2  # robots turned by the deadlock rule, most changed
    assert answers[0][0] == answers[1][0]
    for got, want in zip(answers[1][1:], answers[0][1:]):
        np.testing.assert_array_equal(got, want)


def test_the_filter_refuses_half_planes_not_grouped_by_robot():
    import pytest

    n = 3
    u, out = np.zeros((n, 2)), np.empty((n, 2))
    rows = np.array([1, 0, 2])  # the runs of rows are each robot's half-planes: they must come sorted
    none = np.zeros(0, dtype=np.int64)
    with pytest.raises(ValueError, match="sorted"):
        filter_commands(u, u, False, np.ones(n), np.ones(n), rows, np.ones((3, 2)), np.ones(3), none,
                        np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.bool_), 1.0, np.zeros(n),
                        np.zeros(n, dtype=np.int64), 1, 150, out)
