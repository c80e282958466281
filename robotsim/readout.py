"""What a running simulation shows its user: read-only properties over its state (`sim.poses`, `sim.contacts`).

`Readout` is a base class of robotsim.simulation.Simulation: each property reads the simulation's robot table,
its read-only view (robotsim.state.StateView), its physics, clearance accounting, recorder and metrics; none
of them changes anything. Observers get `sim.view`, which has the same names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .laws import Law
    from .metrics import Clearance, Metrics
    from .physics import Physics
    from .recorder import Recorder
    from .sensing import Sensor
    from .state import RobotState, StateView
    from .vision import Sight

__all__ = ["Readout"]


class Readout:
    """The read-only properties of a running simulation, for users (laws never see these)."""

    law: Law
    robots: RobotState
    view: StateView
    physics: Physics
    clearance: Clearance
    recorder: Recorder | None
    metrics: Metrics
    sensor: Sensor

    @property
    def count(self) -> int:
        return self.robots.count

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) x, y, heading of every robot: read-only, for users and observers, never for laws."""
        return self.view.poses

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) vx, vy, omega of every robot (read-only)."""
        return self.view.velocities

    @property
    def radius(self) -> np.ndarray:
        """(N,) m (read-only; robots change through add_robot and remove_robot)."""
        return self.view.radius

    @property
    def max_speed(self) -> np.ndarray:
        """(N,) m/s (read-only)."""
        return self.view.max_speed

    @property
    def max_turn_rate(self) -> np.ndarray:
        """(N,) rad/s (read-only)."""
        return self.view.max_turn_rate

    @property
    def leader_mask(self) -> np.ndarray:
        return self.view.leader_mask

    @property
    def ids(self) -> np.ndarray:
        """(N,) each robot's id, kept when others are removed (read-only)."""
        return self.view.ids

    @property
    def fov(self) -> np.ndarray:
        """(N,) rad, each robot's camera opening (read-only)."""
        return self.view.fov

    @property
    def camera_range(self) -> np.ndarray:
        """(N,) m, each robot's camera range (read-only)."""
        return self.view.camera_range

    @property
    def sight(self) -> Sight:
        """The edges the cameras measured in the last step, and those a body hid (robotsim.vision.Sight)."""
        return self.sensor.sight

    @property
    def speed_command(self) -> np.ndarray:
        """(N,) m/s, the forward speeds last commanded (read-only)."""
        return self.view.speed_command

    @property
    def turn_command(self) -> np.ndarray:
        """(N,) rad/s, the turn rates last commanded (read-only)."""
        return self.view.turn_command

    @property
    def speeds(self) -> np.ndarray:
        """(N,) forward speed of every robot along its heading (m/s)."""
        compass, velocities = self.robots.compass(), self.robots.velocities
        return velocities[:, 0] * compass.real + velocities[:, 1] * compass.imag

    @property
    def leader(self) -> int:
        """The leader's robot number for laws with a leader (it shifts when robots are removed), else -1."""
        return self.law.leader

    @property
    def contacts(self) -> int:
        return self.physics.contacts_begun

    @property
    def wall_contacts(self) -> int:
        return self.physics.wall_contacts_begun

    @property
    def min_clearance(self) -> float:
        """The smallest gap between two robots so far (m; negative: they overlapped; inf: never close)."""
        return self.clearance.smallest

    @property
    def start_clearance(self) -> float:
        """m, the smallest gap at t = 0, where the world put the robots."""
        return self.clearance.at_start

    @property
    def clearance_after_start(self) -> float:
        """m, the smallest gap the robots reached after the start."""
        return self.clearance.after_start

    @property
    def recorded(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(time, disagreement) of the recorded rows, or None without a recorder."""
        if self.recorder is None:
            return None
        return self.recorder.time[:self.recorder.rows], self.recorder.disagreement[:self.recorder.rows]

    @property
    def converged(self) -> bool:
        return self.metrics.converged

    def disagreement(self) -> float:
        """How far the group is from agreement on what the law drives (its unit: m or rad; RMS over robots)."""
        return self.view.disagreement()

    def driven(self) -> np.ndarray:
        """What the law drives now: (N, 2) points (m) or (N,) values, e.g. the look-ahead points."""
        return self.view.driven()
