"""pymunk world: static walls and obstacles, unicycle robot bodies (the tank pattern), batched state exchange.

Each robot is a dynamic disc joined to a kinematic control body by a PivotJoint and a GearJoint with
max_bias = 0 and a finite max_force: the joints act like wheel friction, so the disc follows the commanded
(v, omega) with no sideways slip, yet contacts still push it. State is read and commands written for all
bodies at once with pymunk.batch, never by a Python loop over bodies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pymunk
import pymunk.batch as batch

from .kernels import smallest_clearance, unpack_state, velocity_records
from .world import ArenaSpec

__all__ = ["Physics", "ROBOT", "WALL"]

ROBOT = 1  # collision type of robot discs
WALL = 2  # collision type of walls and obstacles

_FIELDS = (batch.BodyFields.POSITION | batch.BodyFields.ANGLE | batch.BodyFields.VELOCITY
           | batch.BodyFields.ANGULAR_VELOCITY)
_STRIDE = 6  # floats per body in _FIELDS
# Commands write velocities only: a pivot and a gear joint at the body centres with max_bias = 0 act on
# velocity errors alone, so the control bodies' positions never enter the physics (and setting positions
# and angles costs pymunk a transform per body).
_SET_FIELDS = batch.BodyFields.VELOCITY | batch.BodyFields.ANGULAR_VELOCITY


def _columns() -> np.ndarray:
    """Where x, y, angle, vx, vy, omega sit in a body record (pymunk 7.4 packs angle first; 7.3 in flag order)."""
    layout_of = getattr(batch, "get_body_layout", None)
    if layout_of is None:
        return np.arange(6)
    layout = layout_of(_FIELDS)
    position, angle = layout[batch.BodyFields.POSITION][0], layout[batch.BodyFields.ANGLE][0]
    velocity, spin = layout[batch.BodyFields.VELOCITY][0], layout[batch.BodyFields.ANGULAR_VELOCITY][0]
    assert layout.float_stride == _STRIDE
    return np.array([position, position + 1, angle, velocity, velocity + 1, spin])


_COLUMNS = _columns()  # record column of x, y, angle, vx, vy, omega


def _set_columns() -> tuple[int, int]:
    """Where vx (vy follows it) and omega sit in a record of _SET_FIELDS."""
    layout_of = getattr(batch, "get_body_layout", None)
    if layout_of is None:
        return 0, 2
    layout = layout_of(_SET_FIELDS)
    assert layout.float_stride == 3
    return layout[batch.BodyFields.VELOCITY][0], layout[batch.BodyFields.ANGULAR_VELOCITY][0]


_SET_VX, _SET_SPIN = _set_columns()
_X, _Y, _ANGLE, _VX, _VY, _SPIN = (int(c) for c in _COLUMNS)
_SET_SOURCE = np.array([{_SET_VX: _VX, _SET_VX + 1: _VY, _SET_SPIN: _SPIN}[k] for k in range(3)])  # read column of each


LINEAR_TRACTION = 20.0  # m/s^2: the most the wheels can accelerate a robot (pivot max_force = mass * this)
ANGULAR_TRACTION = 400.0  # rad/s^2: the same for turning (gear max_force = moment * this)


class Physics:
    """The pymunk space with N unicycle robots, in SI units (m, s, kg)."""

    def __init__(self, arena: ArenaSpec, positions: np.ndarray, headings: np.ndarray, radii: np.ndarray,
                 masses: np.ndarray) -> None:
        self.space = pymunk.Space(threaded=False)
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = 10
        self.arena = arena
        self._robots: list[pymunk.Body] = []
        self._controls: list[pymunk.Body] = []
        self._shapes: list[pymunk.Circle] = []
        self._joints: list[tuple[pymunk.Constraint, pymunk.Constraint]] = []
        self._radii = np.zeros(0)
        self.contacts_begun = 0  # robot-robot contacts begun
        self.wall_contacts_begun = 0
        self._add_static(arena)
        for k in range(len(positions)):
            self._add_body(positions[k], headings[k], radii[k], masses[k])
        self._set_slop()
        self.space.on_collision(ROBOT, ROBOT, begin=self._on_robot_contact)
        self.space.on_collision(ROBOT, WALL, begin=self._on_wall_contact)
        self._buffer = batch.Buffer()  # reads
        # writes: one Buffer for the whole run, pointed at each step's array (pymunk frees no Buffer's C
        # arrays: a new one per step leaked 160 bytes a step)
        self._write_buffer = batch.Buffer()
        self._refresh_order()

    # ---------------------------------------------------------------- construction

    def _add_static(self, arena: ArenaSpec) -> None:
        static = self.space.static_body
        shapes: list[pymunk.Shape] = []
        if arena.walls:
            w, h = arena.width, arena.height
            thickness = 0.05 * max(w, h)  # m; walls are thick segments just outside the arena
            t = thickness
            corners = [(-t, -t), (w + t, -t), (w + t, h + t), (-t, h + t)]
            for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
                shapes.append(pymunk.Segment(static, a, b, t))
        for cx, cy, r in arena.obstacles:
            shapes.append(pymunk.Circle(static, r, (cx, cy)))
        for shape in shapes:
            shape.collision_type = WALL
            shape.friction = 0.5
            shape.elasticity = 0.0
        self.space.add(*shapes)

    def _add_body(self, position: Sequence[float] | np.ndarray, heading: float, radius: float, mass: float) -> None:
        moment = pymunk.moment_for_circle(mass, 0.0, radius)
        body = pymunk.Body(mass, moment)
        body.position = (float(position[0]), float(position[1]))
        body.angle = float(heading)
        shape = pymunk.Circle(body, float(radius))
        shape.collision_type = ROBOT
        shape.friction = 0.3
        shape.elasticity = 0.0
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        control.angle = body.angle
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = mass * LINEAR_TRACTION
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = moment * ANGULAR_TRACTION
        self.space.add(body, shape, control, pivot, gear)
        self._robots.append(body)
        self._controls.append(control)
        self._shapes.append(shape)
        self._joints.append((pivot, gear))
        self._radii = np.append(self._radii, float(radius))

    def _set_slop(self) -> None:
        if len(self._radii):
            self.space.collision_slop = 0.01 * float(self._radii.min())  # m: 1% of a radius of tolerated overlap

    def _refresh_order(self) -> None:
        """Map pymunk's body iteration order to robot numbers (it changes when bodies are removed)."""
        self._buffer.clear()
        batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, self._buffer)
        ids = np.frombuffer(self._buffer.int_buf(), dtype=np.uintp).copy()
        row_of = {int(v): k for k, v in enumerate(ids)}
        self._robot_rows = np.array([row_of[b.id] for b in self._robots], dtype=np.int64)
        self._control_rows = np.array([row_of[b.id] for b in self._controls], dtype=np.int64)
        self._rows = len(ids)
        self._state = np.zeros((self._rows, _STRIDE))  # the last read, in pymunk's record layout (refilled by each)
        # the velocity write: one array per population, written in place every physics step and handed to
        # pymunk's write Buffer once, here (the Buffer keeps it exported while it points at it)
        self._write = np.zeros(self._rows * 3)
        self._write_records = self._write.reshape(self._rows, 3)
        self._write_buffer.set_float_buf(self._write)

    def add_robot(self, position: Sequence[float] | np.ndarray, heading: float, radius: float, mass: float) -> int:
        """Add a robot; returns its number."""
        self._add_body(position, heading, radius, mass)
        self._set_slop()
        self._refresh_order()
        return len(self._robots) - 1

    def remove_robot(self, index: int) -> None:
        """Remove robot `index`; later robots are renumbered down by one."""
        pivot, gear = self._joints.pop(index)
        body = self._robots.pop(index)
        control = self._controls.pop(index)
        shape = self._shapes.pop(index)
        self.space.remove(pivot, gear, shape, body, control)
        self._radii = np.delete(self._radii, index)
        self._refresh_order()

    # ---------------------------------------------------------------- contacts

    def _on_robot_contact(self, _arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: dict[Any, Any]) -> None:
        """pymunk `begin` callback: count a robot-robot contact."""
        self.contacts_begun += 1

    def _on_wall_contact(self, _arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: dict[Any, Any]) -> None:
        """pymunk `begin` callback: count a robot-wall or robot-obstacle contact."""
        self.wall_contacts_begun += 1

    # ---------------------------------------------------------------- state exchange

    @property
    def count(self) -> int:
        return len(self._robots)

    @property
    def radii(self) -> np.ndarray:
        return self._radii

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Poses (N, 3) as x, y, heading and velocities (N, 3) as vx, vy, omega, from one batched read."""
        self._buffer.clear()
        batch.get_space_bodies(self.space, _FIELDS, self._buffer)
        # one copy of every record (command() edits the control rows of it and writes it all back), and the
        # robots' rows picked and the headings wrapped to (-pi, pi], in one compiled pass
        count = len(self._robot_rows)
        poses, velocities = np.empty((count, 3)), np.empty((count, 3))
        unpack_state(np.frombuffer(self._buffer.float_buf(), dtype=np.float64), self._state, self._robot_rows,
                     _COLUMNS, poses, velocities)
        return poses, velocities

    def command(self, speed: np.ndarray, turn_rate: np.ndarray, dt: float) -> None:
        """Drive each control body at forward `speed` (m/s) and `turn_rate` (rad/s) for the next step.

        The last `read()` state is the base; the velocity is aimed along the heading predicted one step on,
        which removes a step of lag in turning. Rows of the robot bodies are written back unchanged.
        """
        # one compiled pass: every body's velocities as read (robots' are written back unchanged) with the
        # control bodies' set, into the write array; then pymunk's batched write of it
        velocity_records(self._state, _SET_SOURCE, self._robot_rows, self._control_rows, _ANGLE, _SPIN, _SET_VX,
                         _SET_SPIN, np.ascontiguousarray(speed, dtype=np.float64),
                         np.ascontiguousarray(turn_rate, dtype=np.float64), float(dt), self._write_records)
        batch.set_space_bodies(self.space, _SET_FIELDS, self._write_buffer)

    def step(self, dt: float) -> None:
        self.space.step(dt)

    def teleport(self, index: int, position: Sequence[float] | np.ndarray, heading: float | None = None) -> None:
        """Move a robot (sandbox dragging); its velocity is zeroed."""
        body = self._robots[index]
        body.position = (float(position[0]), float(position[1]))
        if heading is not None:
            body.angle = float(heading)
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(body)


def clearance(positions: np.ndarray, radii: np.ndarray, pairs: np.ndarray) -> float:
    """Smallest centre distance minus the two radii over the candidate `pairs` (m); inf if none."""
    if len(pairs) == 0:
        return math.inf
    return float(smallest_clearance(positions, radii, pairs))  # one compiled pass, no per-pair temporaries
