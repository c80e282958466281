"""Frames and measurements: what each robot senses, turned into its own frame (relative only)."""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .common import _turn_into, _wrap


@njit
def into_receiver_frames(positions, compass, receiver, sender):  # pragma: no cover - compiled
    """(K, 2) offsets (m) of each pair's sender in its receiver's frame and (K,) complex relative headings.

    frames_into with the arrays made here."""
    count = receiver.shape[0]
    relative = np.empty((count, 2))
    heading = np.empty(count, dtype=np.complex128)
    frames_into(positions, compass, receiver, sender, relative, heading)
    return relative, heading


@njit
def frames_into(positions, compass, receiver, sender, relative, heading):  # pragma: no cover - compiled
    """Each pair's (K, 2) sender offset in its receiver's frame into relative, its (K,) relative heading into heading.

    Each pair's world offset p_sender - p_receiver (taken from `positions`) turned into its receiver's
    frame, into relative (K, 2), and exp(1j (theta_sender - theta_receiver)) into heading (K,): one complex
    product each with conj(compass[receiver]), (x + iy) and compass[sender]. These are the proximity
    measurements; what each sensed robot reports (radius, max_speed) the sensor gathers for the readers that
    declare it."""
    for c in range(receiver.shape[0]):
        ui, uj = np.uint64(receiver[c]), np.uint64(sender[c])  # unsigned: no negative-index fix-up
        turn = compass[ui]
        tr, ti = turn.real, -turn.imag
        relative[c, 0], relative[c, 1] = _turn_into(positions[uj, 0] - positions[ui, 0],
                                                    positions[uj, 1] - positions[ui, 1], tr, ti)
        own = compass[uj]
        hr, hi = _turn_into(own.real, own.imag, tr, ti)
        heading[c] = complex(hr, hi)


@njit
def graph_measurements(positions, compass, receiver, sender, weight, max_speed, n):  # pragma: no cover
    """A step's graph edges in receivers' frames: (E, 2) offsets (m), (E,) headings, (n,) budgets (m/s), in-degrees.

    graph_into with the arrays made here."""
    count = receiver.shape[0]
    relative = np.empty((count, 2))
    heading = np.empty(count, dtype=np.complex128)
    budget = np.empty(n)
    in_degree = np.empty(n)
    graph_into(positions, compass, receiver, sender, weight, max_speed, relative, heading, budget, in_degree)
    return relative, heading, budget, in_degree


@njit
def graph_into(positions, compass, receiver, sender, weight, max_speed, relative, heading, budget,
               in_degree):  # pragma: no cover - compiled
    """A step's graph edges in receivers' frames into relative (E, 2), heading (E,), budget and in_degree (n,).

    The graph measurements of one step: frames_into's relative positions and headings (the world offsets
    taken from `positions`), the (n,) in-degrees, sum of the weights into each receiver, and each robot's
    budget max_speed_i / in-degree_i (n,), inf for none. What each sender reports (speed, turn rate,
    budget) is not written per edge here: the sensor gathers it per edge only for the readers that declare
    it (Law.reports, robotsim.reports).

    The in-degree of a run of edges into one receiver is summed in a register and stored at the run's end
    (a sum through memory waits for its own store every edge); a receiver met again later goes on from its
    stored sum, so the edges may come in any order."""
    n = budget.shape[0]
    in_degree[:] = 0.0
    current = -1
    total = 0.0
    for c in range(receiver.shape[0]):
        i, j = receiver[c], sender[c]
        ui, uj = np.uint64(i), np.uint64(j)  # unsigned: indexing without the negative-index fix-up
        if i != current:
            if current >= 0:
                in_degree[current] = total
            current = i
            total = in_degree[ui]
        total += weight[c]
        turn = compass[ui]
        tr, ti = turn.real, -turn.imag
        relative[c, 0], relative[c, 1] = _turn_into(positions[uj, 0] - positions[ui, 0],
                                                    positions[uj, 1] - positions[ui, 1], tr, ti)
        own = compass[uj]
        hr, hi = _turn_into(own.real, own.imag, tr, ti)
        heading[c] = complex(hr, hi)
    if current >= 0:
        in_degree[current] = total
    for i in range(n):
        budget[i] = max_speed[i] / in_degree[i] if in_degree[i] > 0 else math.inf


@njit
def odometry(before, poses, compass_before, compass_now, out, turn):  # pragma: no cover - compiled
    """Each robot's (N, 3) motion since `before` in its earlier frame (m, m, rad) into out, its (N,) turn into turn.

    Each robot's own motion since `before` (N, 3) into out (N, 3): the displacement turned into the
    earlier frame, (dx + i dy) conj(compass_before), and the heading change wrapped; and into turn (N,) the
    turn as a unit complex number, compass_now conj(compass_before)."""
    for i in range(poses.shape[0]):
        br, bi = compass_before[i].real, -compass_before[i].imag
        out[i, 0], out[i, 1] = _turn_into(poses[i, 0] - before[i, 0], poses[i, 1] - before[i, 1], br, bi)
        out[i, 2] = _wrap(poses[i, 2] - before[i, 2])
        tr, ti = _turn_into(compass_now[i].real, compass_now[i].imag, br, bi)
        turn[i] = complex(tr, ti)


@njit
def own_motion(before, poses, compass_before, compass_now, velocities, moved, odometry_out, turn_out,
               speed_out):  # pragma: no cover - compiled
    """Each robot's (N,) forward speed (m/s) into speed_out, and with `moved` its odometry (odometry kernel).

    What each robot senses of its own motion, in one pass (robotsim.simulation.Simulation.measure): with
    `moved`, the odometry kernel's displacement and turn since `before` into odometry_out (N, 3) and
    turn_out (N,) (not when robots came or went: then only speeds), and its forward speed along its heading
    into speed_out (N,), vx cos + vy sin."""
    if moved:
        odometry(before, poses, compass_before, compass_now, odometry_out, turn_out)
    for i in range(poses.shape[0]):
        speed_out[i] = velocities[i, 0] * compass_now[i].real + velocities[i, 1] * compass_now[i].imag


@njit
def wall_offsets(positions, arena, walls, reach, obstacles):  # pragma: no cover - compiled
    """(K,) robot and (K, 2) world offset (m) of each wall and obstacle surface point within `reach` m.

    The closest wall and obstacle surface points within `reach` (m) of each robot: (K,) robot and (K, 2)
    world offset, walls first (x = 0, x = width, y = 0, y = height, each over all robots), then each
    obstacle (cx, cy, radius) over all robots: the order the safety filter's half-planes take."""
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


@njit
def wall_measurements(positions, arena, walls, reach, obstacles, compass):  # pragma: no cover - compiled
    """wall_offsets' (K,) robots and (K, 2) surface offsets (m) turned into each robot's own frame.

    wall_offsets' surface points turned into each robot's frame: (K,) robot and (K, 2) offsets, each
    (x + iy) conj(compass[robot]) (what robotsim.geometry.rotate_unit does to wall_offsets' answer)."""
    robot, offset = wall_offsets(positions, arena, walls, reach, obstacles)
    for k in range(robot.shape[0]):
        turn = compass[robot[k]]
        offset[k, 0], offset[k, 1] = _turn_into(offset[k, 0], offset[k, 1], turn.real, -turn.imag)
    return robot, offset


@njit
def sensed_measurements(graph_positions, compass_sensed, receiver, sender, weight, max_speed, near_positions,
                        compass, near_receiver, near_sender, positions, arena, walls, reach, obstacles, relative,
                        heading, budget, in_degree, near_relative, near_heading):  # pragma: no cover - compiled
    """A step's graph, proximity and wall measurements in one call, the first six into the outputs given.

    The sensor's compiled work of one step (robotsim.sensing.Sensor.measure) in one call: graph_into of the
    graph's edges in the sensed frames (`compass_sensed`: the delayed compass under delay; the world offsets
    from `graph_positions`) into relative (E, 2), heading (E,), budget and in_degree (N,); frames_into of the
    safety range's pairs (offsets from `near_positions`, the search's) into near_relative (P, 2) and
    near_heading (P,); and wall_measurements of the walls and obstacles, both in the current frames
    (`compass`), whose count is known only here: returns their (K,) robots and (K, 2) offsets. The caller
    makes the outputs whose sizes it knows (cheaper than arrays returned from here)."""
    graph_into(graph_positions, compass_sensed, receiver, sender, weight, max_speed, relative, heading, budget,
               in_degree)
    frames_into(near_positions, compass, near_receiver, near_sender, near_relative, near_heading)
    return wall_measurements(positions, arena, walls, reach, obstacles, compass)
