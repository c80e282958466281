"""Physics exchange: unpacking pymunk's batched reads, unicycle commands and their saturation, the batched
velocity write."""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .common import _wrap


@njit
def unpack_robots(state, rows, columns, poses, velocities):  # pragma: no cover - compiled
    """Robots' (N, 3) poses (m, m, rad) and (N, 3) velocities (m/s, m/s, rad/s) from their rows of `state`.

    The robots' rows of one batched pymunk read (robotsim.physics.Physics.read): for each robot k, row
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
def unpack_state(records, state, rows, columns, poses, velocities):  # pragma: no cover - compiled
    """A batched pymunk read's flat records copied into `state` (bodies, 6), then unpack_robots of it.

    One batched pymunk read (robotsim.physics.Physics.read): its flat records (bodies x 6, pymunk's buffer)
    copied into `state` (bodies, 6), which command() edits and writes back, then unpack_robots of it."""
    stride = state.shape[1]
    if records.shape[0] != state.shape[0] * stride:
        raise ValueError("the batched read's records do not fit the bodies' rows")
    for r in range(state.shape[0]):
        for c in range(stride):
            state[r, c] = records[r * stride + c]
    unpack_robots(state, rows, columns, poses, velocities)


@njit
def velocity_records(state, source, robot_rows, control_rows, angle_column, spin_column, vx_column,
                     set_spin_column, speed, turn_rate, dt, write):  # pragma: no cover - compiled
    """The batched velocity write (bodies, 3) (m/s, m/s, rad/s): last read, control bodies set to commands.

    The batched velocity write (robotsim.physics.Physics.command) into `write` (bodies, 3): every body's
    vx, vy, omega as last read (`state`'s columns `source`), and each robot k's control body (row
    control_rows[k]) set to speed[k] along the heading predicted one step of `dt` s on, angle + omega dt of
    its robot's row robot_rows[k] of `state` (which removes a step of lag in turning), and to turn_rate[k].
    The physics keeps one write array for the whole run, handed to pymunk once, instead of a new array (and
    its hand-over) every physics step."""
    # unsigned indices: no negative-index fix-up at each gather and store
    s0, s1, s2 = np.uint64(source[0]), np.uint64(source[1]), np.uint64(source[2])
    for r in range(state.shape[0]):
        write[r, 0] = state[r, s0]
        write[r, 1] = state[r, s1]
        write[r, 2] = state[r, s2]
    angle, spin = np.uint64(angle_column), np.uint64(spin_column)
    vx, vy, set_spin = np.uint64(vx_column), np.uint64(vx_column + 1), np.uint64(set_spin_column)
    for k in range(control_rows.shape[0]):
        robot, control = np.uint64(robot_rows[k]), np.uint64(control_rows[k])
        aim = state[robot, angle] + state[robot, spin] * dt
        write[control, vx] = speed[k] * math.cos(aim)
        write[control, vy] = speed[k] * math.sin(aim)
        write[control, set_spin] = turn_rate[k]


@njit
def unicycle_commands(u, lookahead, max_speed, max_turn_rate, speed, turn_rate):  # pragma: no cover - compiled
    """(N,) forward speeds v (m/s) and (N,) turn rates (rad/s) of the (N, 2) point commands, clipped, into outs.

    robotsim.actuation.point_to_unicycle in one pass: speed[i] = u_x and turn_rate[i] = u_y / lookahead,
    each clipped to +-its limit."""
    for i in range(u.shape[0]):
        speed[i] = min(max(u[i, 0], -max_speed[i]), max_speed[i])
        turn_rate[i] = min(max(u[i, 1] / lookahead, -max_turn_rate[i]), max_turn_rate[i])


@njit
def command_saturation(speed, turn_rate, lookahead, max_speed, max_turn_rate, fraction):  # pragma: no cover
    """(some look-ahead speed at its limit, some turn rate at its limit, the largest |turn rate| in rad/s).

    Over (N,) unicycle commands: whether some robot's look-ahead point speed sqrt(v^2 + (l omega)^2) is at
    `fraction` of its max_speed or above, whether some |omega| is at `fraction` of its max_turn_rate or
    above, and the largest |omega| (0 for no robots): robotsim.applies.Validity's per-step check."""
    speed_hit = turn_hit = False
    largest = 0.0
    for i in range(speed.shape[0]):
        omega = abs(turn_rate[i])
        v, w, limit = speed[i], lookahead * omega, fraction * max_speed[i]
        if v * v + w * w >= limit * limit:  # limits are >= 0: the squares compare as the norms do
            speed_hit = True
        if omega >= fraction * max_turn_rate[i]:
            turn_hit = True
        if omega > largest:
            largest = omega
    return speed_hit, turn_hit, largest
