"""Imperfect proximity sensing, and how wrong each measurement can be.

The collision channel (the `near_` and `wall_` measurements the safety filter uses: the ring of
`[safety] sensor = "ring"`) has its own faults, stated in `[safety.ring]`; with `[sensing] faults = "all"` it
has the consensus channel's instead (`collision_faults` resolves which):

- noise: every relative position carries isotropic Gaussian noise of standard deviation sigma (m) per axis;
- delay: every relative position is `delay` seconds old (the offset between the two robots' positions then,
  turned into the receiver's current frame by its own gyro);
- dropout: each measurement of robot j by robot i is lost with probability p in every control step; a lost
  measurement is replaced by the last one i received of j, aged (a pair never seen yet is not sensed at all).

Alongside each measurement it reports the bound E (m) on the distance between the measured and the true
relative position that holds by construction, with the stated probability for the noise:

    E = NOISE_SIGMAS sigma + |c_i(t) - c_i(t - age)| + vmax_j age     (walls and obstacles: no vmax_j term)

where age = delay, plus the time since the last measurement received for a lost one, and |c_i(t) - c_i(t - age)|
is how far the receiver itself moved since the instant measured: its own odometry tells it (the same odometry
the consensus estimator and the gyro turn use), so a robot standing still is not charged for its own
max_speed (at most vmax_i age, which `worst_error` keeps). The offset's error is the sender's motion minus the
receiver's, so the triangle inequality bounds it; for walls and obstacles (convex sets) the map from a
position to its offset from the closest surface point is 1-Lipschitz, so the receiver's motion bounds it.
The noise term fails with probability exp(-NOISE_SIGMAS^2 / 2) per measurement (the tail of the 2-D
Gaussian's radius, a Rayleigh distribution: 3.4e-4 at 4 sigma). robotsim.safety tightens every barrier by E
(docs/safety.md).

With `[safety] sensor = "camera"` there is no ring: `CameraProximity` cuts the proximity rows to the robots each
robot's consensus camera sees at that instant (its range, field of view and line of sight, robotsim.vision),
before any fault applies. The error bound above still holds for every row kept, but a robot the camera does
not see is not sensed at all, which no bound covers: the filter's guarantee is gone (docs/safety.md says what
still holds).

Nothing here is used when the collision channel has no faults and is the ring (the default), so such worlds run
exactly as before.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from .geometry import rotate_unit
from .world import RingSpec, World, steps_of

if TYPE_CHECKING:  # the bounds (worst_error) serve `robotsim check`, which must not load sensing's KD-tree
    from .sensing import Measurements, NeighbourSearch, Sensor
    from .state import RobotState

__all__ = ["ProximityFaults", "CameraProximity", "NOISE_SIGMAS", "DROPOUT_CONFIDENCE", "worst_error",
           "faulty_proximity", "collision_faults", "lost_steps_allowed", "delay_steps_of"]

NOISE_SIGMAS = 4.0  # the noise bound in standard deviations: exceeded with probability exp(-8) = 3.4e-4
DROPOUT_CONFIDENCE = 1e-6  # the range allows for this many lost steps in a row: p^k <= 1e-6


def collision_faults(world: World) -> RingSpec:
    """The collision channel's noise (m), delay (s) and dropout: [sensing]'s with `faults = "all"`, else the
    ring's own ([safety.ring]; config refuses a [safety.ring] that contradicts `faults = "all"`)."""
    s = world.sensing
    if s.faults == "all":
        return RingSpec(noise=s.noise, delay=s.delay, dropout=s.dropout)
    return world.safety.ring


def faulty_proximity(world: World) -> bool:
    """True when the collision channel has noise, delay or dropout."""
    f = collision_faults(world)
    return f.noise > 0 or f.delay > 0 or f.dropout > 0


def lost_steps_allowed(dropout: float) -> int:
    """How many control steps in a row a measurement may be lost before it counts as improbable:
    the least k with dropout^k <= DROPOUT_CONFIDENCE (0 without dropout)."""
    if not dropout > 0:
        return 0
    return max(1, math.ceil(math.log(DROPOUT_CONFIDENCE) / math.log(dropout)))


def delay_steps_of(world: World) -> int:
    """The collision channel's delay in whole control steps (nearest; at least 1 when a delay is set): the
    ring's own, or with `faults = "all"` the consensus channel's, the largest robot's when groups have their own
    (`[[robots]] delay`: the history the sensor keeps, robotsim.theory.delay_steps)."""
    if world.sensing.faults == "all":
        steps = world.robot_delay_steps
        return int(steps.max()) if len(steps) else world.delay_steps
    return steps_of(world.safety.ring.delay, world.sim.control_dt)


def worst_error(world: World, delay_steps: int | None = None) -> float:
    """The largest error bound E (m) a measurement of this world can have within the stated probabilities
    (noise within NOISE_SIGMAS sigma, at most lost_steps_allowed losses in a row): what the default safety
    range adds, so that a robot is sensed before its tightened barrier can bind."""
    if not faulty_proximity(world):
        return 0.0
    faults = collision_faults(world)
    speed = float(np.max(world.robots.max_speed)) if world.robots.count else 0.0
    delay_steps = delay_steps_of(world) if delay_steps is None else delay_steps
    age = (delay_steps + lost_steps_allowed(faults.dropout)) * world.sim.control_dt
    return NOISE_SIGMAS * faults.noise + 2 * speed * age


class ProximityFaults:
    """Applies the collision channel's noise, delay and dropout (with memory) to the proximity measurements of
    one simulation (`collision_faults`: the ring's own, or [sensing]'s with `faults = "all"`)."""

    def __init__(self, world: World, delay_steps: int | None = None) -> None:
        faults = collision_faults(world)
        self.noise = faults.noise  # m, per axis
        self.dropout = faults.dropout
        self.delay_steps = delay_steps_of(world) if delay_steps is None else int(delay_steps)
        self.control_dt = world.sim.control_dt  # s
        noise_seed, dropout_seed = np.random.SeedSequence([world.seed, 0xFA17]).spawn(2)
        self.noise_rng = np.random.Generator(np.random.PCG64(noise_seed))
        self.dropout_rng = np.random.Generator(np.random.PCG64(dropout_seed))
        self._history: np.ndarray | None = None  # (delay_steps + 1, N, 2) positions of the last steps
        self._history_step = -1
        self.robots_changed(world.robots.count)
        self.lost = 0  # measurements lost this step (replaced by memory or not sensed)
        self.sender = np.zeros(0, dtype=np.int64)

    def robots_changed(self, count: int) -> None:
        """`count` robots now, renumbered (the robot table's hook, state.PerRobot): the memory is void."""
        # the last measurement each receiver got of each sender: key receiver * N + sender (sorted),
        # world-frame offset (noise included), the control step it was taken at, and the receiver's
        # position at the instant it shows
        self._keys = np.zeros(0, dtype=np.int64)
        self._offsets = np.zeros((0, 2))
        self._taken = np.zeros(0, dtype=np.int64)
        self._anchor = np.zeros((0, 2))
        self._history = None
        self._count = count

    def _delayed_positions(self, step: int, positions: np.ndarray) -> np.ndarray:
        """Positions `delay_steps` control steps ago (the present until there is a past)."""
        if self.delay_steps <= 0:
            return positions
        slots = self.delay_steps + 1
        history = self._history
        if history is None or step < self._history_step:  # the first step (or a reset): the past is now
            history = self._history = np.repeat(positions[None], slots, axis=0)
        if step != self._history_step:
            history[step % slots] = positions
            self._history_step = step
        return history[(step - self.delay_steps) % slots]

    def apply(self, m: Measurements, step: int, positions: np.ndarray, compass: np.ndarray,
              search: NeighbourSearch, sensor: Sensor, camera: CameraProximity | None = None) -> Measurements:
        """`m` with its proximity fields replaced by faulty ones and their error bounds (near_uncertainty,
        wall_uncertainty). `positions` (N, 2) and `compass` (N,) exp(1j heading) are the true state now.
        `camera`: the filter senses through the cameras, so only the pairs they see now are read (a pair
        out of sight is not sensed, and forgotten like one out of range)."""
        n = len(positions)
        if n != self._count:
            raise ValueError(f"positions of {n} robots, faults set up for {self._count} (robots_changed tells it)")
        T = self.control_dt
        sensed = self._delayed_positions(step, positions)
        receiver, sender, offset = search.neighbours(sensor.safety_range)
        if camera is not None:
            seen = camera.sees(receiver, sender, positions, compass, m.radius, search).nonzero()[0]
            receiver, sender, offset = receiver[seen], sender[seen], offset[seen]
        if sensed is not positions:
            offset = sensed.take(sender, axis=0) - sensed.take(receiver, axis=0)
        if self.noise > 0 and len(receiver):
            offset = offset + self.noise_rng.normal(0.0, self.noise, size=offset.shape)
        age = np.full(len(receiver), self.delay_steps * T)
        keys = receiver.astype(np.int64) * n + sender
        taken = np.full(len(receiver), step, dtype=np.int64)
        anchor = sensed.take(receiver, axis=0)  # where the receiver was at the instant measured
        self.lost = 0
        if self.dropout > 0 and len(receiver):
            lost = self.dropout_rng.random(len(receiver)) < self.dropout
            self.lost = int(np.count_nonzero(lost))
            where = np.searchsorted(self._keys, keys)
            where = np.minimum(where, max(len(self._keys) - 1, 0))
            known = (self._keys.take(where) == keys) if len(self._keys) else np.zeros(len(keys), dtype=bool)
            aged = lost & known
            offset = offset.copy()
            offset[aged] = self._offsets[where[aged]]
            taken[aged] = self._taken[where[aged]]
            anchor[aged] = self._anchor[where[aged]]
            age = age + (step - taken) * T
            keep = ~lost | known
            receiver, sender, offset, age, keys, taken, anchor = (
                receiver[keep], sender[keep], offset[keep], age[keep], keys[keep], taken[keep], anchor[keep])
            # pairs out of range are forgotten
            self._keys, self._offsets, self._taken, self._anchor = keys, offset, taken, anchor
        self.sender = sender  # the sensed robot of each row this step (for tests and diagnostics)
        back = compass.conj()
        into = back.take(receiver)
        max_speed = m.max_speed
        moved = positions.take(receiver, axis=0) - anchor  # the receiver's own motion since (odometry)
        uncertainty = NOISE_SIGMAS * self.noise + np.hypot(moved[:, 0], moved[:, 1]) + max_speed.take(sender) * age
        wall_receiver, wall_offset = sensor.walls(sensed)
        if self.noise > 0 and len(wall_receiver):
            wall_offset = wall_offset + self.noise_rng.normal(0.0, self.noise, size=wall_offset.shape)
        own = positions - sensed  # each robot's own motion over the delay (zero without one)
        wall_uncertainty = NOISE_SIGMAS * self.noise + np.hypot(own[:, 0], own[:, 1]).take(wall_receiver)
        # what the sensed robots report, for the rows kept, where a reader declared it (else still not gathered)
        near_radius = m.radius.take(sender) if m.gathered("near_radius") else m.near_radius
        near_max_speed = max_speed.take(sender) if m.gathered("near_max_speed") else m.near_max_speed
        return dataclasses.replace(
            m,
            near_receiver=receiver, near_relative_position=rotate_unit(offset, into),
            near_relative_heading_unit=compass.take(sender) * into,
            wall_receiver=wall_receiver, wall_relative_position=rotate_unit(wall_offset, back.take(wall_receiver)),
            near_uncertainty=uncertainty, wall_uncertainty=wall_uncertainty, near_radius=near_radius,
            near_max_speed=near_max_speed)


class CameraProximity:
    """`[safety] sensor = "camera"`: the filter senses only the robots each robot's camera sees now: within its
    camera range, some of the body in its field of view and, with line of sight, not hidden behind another
    body or an obstacle (robotsim.vision.visible). Walls and obstacles stay sensed all round (the filter's
    map of the static world). Each robot's camera is read from the robot table `robots` (its fov,
    line_of_sight and camera_range rows, so robots added live bring theirs)."""

    def __init__(self, world: World, robots: RobotState) -> None:
        self.robots = robots
        self.obstacles = np.array(world.arena.obstacles, dtype=float).reshape(-1, 3)
        self.sender = np.zeros(0, dtype=np.int64)  # the sensed robot of each row kept this step (diagnostics)

    def sees(self, receiver: np.ndarray, sender: np.ndarray, positions: np.ndarray, compass: np.ndarray,
             radius: np.ndarray, search: NeighbourSearch | None = None) -> np.ndarray:
        """(P,) bool: whether receiver[p]'s camera sees sender[p] now (`positions` (N, 2) m, `compass` (N,)
        exp(1j heading) and `radius` (N,) m of the true state)."""
        from .vision import visible

        if not len(receiver):
            return np.zeros(0, dtype=np.bool_)
        robots = self.robots
        offset = positions.take(sender, axis=0) - positions.take(receiver, axis=0)
        reach = robots.camera_range.take(receiver)
        in_range = offset[:, 0] * offset[:, 0] + offset[:, 1] * offset[:, 1] <= reach * reach
        in_view, blocked = visible(positions, compass, radius, np.ascontiguousarray(receiver, dtype=np.int64),
                                   np.ascontiguousarray(sender, dtype=np.int64), robots.fov / 2,
                                   robots.line_of_sight, obstacles=self.obstacles, search=search)
        return in_range & in_view & ~blocked

    def apply(self, m: Measurements, positions: np.ndarray, compass: np.ndarray, search: NeighbourSearch,
              safety_range: float) -> Measurements:
        """`m` with its proximity rows (exact: no faults on the collision channel) cut to the pairs the
        cameras see now; its rows are the search's pairs within `safety_range`, in order (Sensor.measure)."""
        receiver, sender = search.neighbour_pairs(safety_range)
        if len(receiver) != len(m.near_receiver):
            raise ValueError("the proximity rows are not the search's pairs within the safety range")
        seen = self.sees(receiver, sender, positions, compass, m.radius, search).nonzero()[0]
        self.sender = sender.take(seen)
        changes: dict[str, object] = {
            "near_receiver": m.near_receiver.take(seen),
            "near_relative_position": m.near_relative_position.take(seen, axis=0),
            "near_relative_heading_unit": m.near_relative_heading_unit.take(seen)}
        for name in ("near_radius", "near_max_speed"):
            if m.gathered(name):
                changes[name] = getattr(m, name).take(seen)
        return dataclasses.replace(m, **changes)  # type: ignore[arg-type]
