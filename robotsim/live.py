"""Live edits of a running simulation: add, remove, teleport, gain and safety toggles (what the sandbox changes).

Every edit keeps the simulation consistent: per-robot arrays and the law's declared state are resized
(robotsim.laws.Law.robot_added / robot_removed, without knowing their names), the neighbour list and graph
are rebuilt, the recorder stops (its arrays have a fixed robot count), and the consensus prediction and the
convergence timer start again from the new state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .graph import analyze, with_robot, without_robot
from .safety import SafetyFilter

if TYPE_CHECKING:
    from .simulation import Simulation

__all__ = ["Live", "NEW_ROBOT"]

NEW_ROBOT = (0.1, 0.5, 4.0, 1.0)  # radius m, max_speed m/s, max_turn_rate rad/s, mass kg: the first robot added
_ROBOT_ARRAYS = ("radius", "max_speed", "max_turn_rate", "mass", "leader_mask", "ids", "speed_command",
                 "turn_command")


class Live:
    """The live edits of one simulation."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim

    def set_gain_scale(self, value: float) -> None:
        """Scale the world's consensus gain by `value` (> 0); predictions follow the live gain."""
        if not value > 0:
            raise ValueError(f"gain_scale must be > 0, got {value}")
        sim = self.sim
        sim._gain_scale = float(value)
        sim.law.gain = sim._base_gain * sim._gain_scale
        sim.theory = sim.predictions()

    def set_safety(self, enabled: bool) -> None:
        """Switch the safety filter on or off (built on first use if the world had it off); the law may
        switch its own mode with it (the rendezvous estimator does)."""
        sim = self.sim
        if enabled and sim.safety is None:
            sim.safety = SafetyFilter(sim.world, sim.lookahead)
        changed = bool(enabled) != sim.safety_enabled
        sim.safety_enabled = bool(enabled)
        if changed:
            sim.law.safety_changed(sim.safety_enabled)

    def teleport(self, index: int, position: Any, heading: float | None = None) -> None:
        """Move robot `index` to `position` (m), e.g. dragged with the mouse; the others react from here."""
        self.sim.physics.teleport(index, position, heading)
        self._refresh(population_changed=False)

    def add_robot(self, position: Any, heading: float = 0.0) -> int:
        """Add a robot like its nearest follower at `position` (m); returns its number (the last one).

        It joins proximity graphs by their rule; on a fixed graph it senses (and, if undirected, is sensed
        by) its nearest robot. The law gives it its state rows (a formation slot where it was put).
        """
        sim = self.sim
        position = np.asarray(position, dtype=float).reshape(2)
        nearest = template = None
        if sim.count:
            distance = np.hypot(*(sim._poses[:, :2] - position).T)
            nearest = int(np.argmin(distance))
            followers = np.flatnonzero(~sim.leader_mask)
            template = int(followers[np.argmin(distance[followers])]) if followers.size else nearest
        radius, max_speed, max_turn_rate, mass = NEW_ROBOT if template is None else (
            sim.radius[template], sim.max_speed[template], sim.max_turn_rate[template], sim.mass[template])
        new = {"radius": radius, "max_speed": max_speed, "max_turn_rate": max_turn_rate, "mass": mass,
               "leader_mask": False, "ids": sim._next_id, "speed_command": 0.0, "turn_command": 0.0}
        for name in _ROBOT_ARRAYS:
            setattr(sim, name, np.append(getattr(sim, name), new[name]))
        sim._next_id += 1
        poses_before = sim._poses.copy()
        index = sim.physics.add_robot(position, float(heading), float(radius), float(mass))
        if sim.static_topology is not None:
            sim.static_topology = with_robot(sim.static_topology, nearest)
        sim.law.robot_added(position, poses_before)
        self._refresh(population_changed=True)
        return index

    def remove_robot(self, index: int) -> None:
        """Remove robot `index`; later robots are renumbered down by one (their ids stay)."""
        sim = self.sim
        if not 0 <= index < sim.count:
            raise IndexError(f"no robot {index} (there are {sim.count})")
        for name in _ROBOT_ARRAYS:
            setattr(sim, name, np.delete(getattr(sim, name), index))
        sim.physics.remove_robot(index)
        if sim.static_topology is not None:
            sim.static_topology = without_robot(sim.static_topology, index)
        sim.law.robot_removed(index)
        sim.overrides = {k - (k > index): v for k, v in sim.overrides.items() if k != index}
        self._refresh(population_changed=True)

    def _refresh(self, *, population_changed: bool) -> None:
        """Re-read the state after a live change; estimates, the prediction and convergence restart here."""
        sim = self.sim
        sim._poses, sim._velocities = sim.physics.read()
        if population_changed:  # new radii and speeds may reach farther; rows are renumbered
            sim._neighbours = sim.neighbour_list()
        sim._search = sim._neighbours.search(sim._poses[:, :2])
        sim.topology = sim.sensor.topology(sim._search, sim.static_topology)
        if population_changed:
            sim._recording = False  # the recorder's arrays have a fixed robot count
        sim.initial_poses = sim._poses.copy()
        sim._keep_odometry_poses()
        sim.metrics.restart()
        sim.law.restart(sim.count)  # consensus estimates start again from here, like the prediction
        if population_changed:  # a move keeps a fixed graph (and its spectrum); adding or removing does not
            sim.initial_report = analyze(sim.topology)
        sim.theory = sim.predictions()
