"""Physics exchange: unpacking pymunk's batched reads, unicycle commands, the batched velocity write."""

from __future__ import annotations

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
def aim_angles(state, rows, angle_column, spin_column, dt):  # pragma: no cover - compiled
    """(N,) each robot's heading (rad) one step of `dt` s on, angle + omega dt, from its row of `state`.

    (N,) each robot's heading predicted one step on, angle + omega dt, from its record (row rows[k] of
    the batched read `state`): where robotsim.physics.Physics.command aims the control body."""
    aim = np.empty(rows.shape[0])
    angle, spin = np.uint64(angle_column), np.uint64(spin_column)  # unsigned: no negative-index fix-up
    for k in range(rows.shape[0]):
        r = np.uint64(rows[k])
        aim[k] = state[r, angle] + state[r, spin] * dt
    return aim


@njit
def velocity_records(state, source, control_rows, vx_column, spin_column, speed, cos_aim, sin_aim, turn_rate,
                     write):  # pragma: no cover - compiled
    """The batched velocity write (bodies, 3) (m/s, m/s, rad/s): last read, control bodies set to commands.

    The batched velocity write (robotsim.physics.Physics.command) into `write` (bodies, 3): every body's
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
def unicycle_commands(u, lookahead, max_speed, max_turn_rate):  # pragma: no cover - compiled
    """(N,) forward speeds v (m/s) and (N,) turn rates (rad/s) of the (N, 2) point commands, clipped.

    robotsim.actuation.point_to_unicycle in one pass: (N,) v = u_x and (N,) omega = u_y / lookahead,
    each clipped to +-its limit."""
    n = u.shape[0]
    speed = np.empty(n)
    turn_rate = np.empty(n)
    _unicycle_into(u, lookahead, max_speed, max_turn_rate, speed, turn_rate)
    return speed, turn_rate


@njit
def _unicycle_into(u, lookahead, max_speed, max_turn_rate, speed, turn_rate):  # pragma: no cover - compiled
    """unicycle_commands' (N,) v (m/s) and omega (rad/s) written into speed and turn_rate."""
    for i in range(u.shape[0]):
        speed[i] = min(max(u[i, 0], -max_speed[i]), max_speed[i])
        turn_rate[i] = min(max(u[i, 1] / lookahead, -max_turn_rate[i]), max_turn_rate[i])
