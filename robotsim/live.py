"""What a robot added live is like: the sandbox's new robots copy their nearest follower (its limits and camera).

The edits themselves are public methods of `robotsim.simulation.Simulation` (`add_robot`, `remove_robot`,
`teleport`, `set_gain_scale`, `set_safety`). Every edit keeps the simulation consistent: the robot table and
every stage's per-robot memory are resized in one place (robotsim.state.RobotState.add / remove), the law's
declared state through its hooks (robotsim.laws.Law.robot_added / robot_removed), the neighbour list and
graph are rebuilt, the recorder stops (its arrays have a fixed robot count), and the consensus prediction
and the convergence timer start again from the new state.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .state import RobotState

__all__ = ["NEW_ROBOT", "new_robot_row", "template_robot"]

NEW_ROBOT = (0.1, 0.5, 4.0, 1.0)  # radius m, max_speed m/s, max_turn_rate rad/s, mass kg: the first robot added


def template_robot(robots: RobotState, position: np.ndarray) -> int | None:
    """The robot whose limits and camera a robot added at `position` (m) copies: the nearest follower (the
    nearest robot if all lead; None without robots)."""
    return _nearest(robots, position)[1] if robots.count else None


def _nearest(robots: RobotState, position: np.ndarray) -> tuple[int, int]:
    """The nearest robot to `position` and the nearest follower (the nearest robot if all lead)."""
    distance = np.hypot(*(robots.poses[:, :2] - position).T)
    nearest = int(np.argmin(distance))
    followers = np.flatnonzero(~robots.leader_mask)
    return nearest, int(followers[np.argmin(distance[followers])]) if followers.size else nearest


def new_robot_row(robots: RobotState, position: np.ndarray) -> tuple[dict[str, Any], int | None]:
    """The table row of a robot added at `position` (m): the limits of its nearest follower (the nearest
    robot if all lead; NEW_ROBOT if there are none), and the nearest robot's number (None without robots)."""
    if not robots.count:
        radius, max_speed, max_turn_rate, mass = NEW_ROBOT
        return {"radius": radius, "max_speed": max_speed, "max_turn_rate": max_turn_rate, "mass": mass}, None
    nearest, template = _nearest(robots, position)
    return {"radius": robots.radius[template], "max_speed": robots.max_speed[template],
            "max_turn_rate": robots.max_turn_rate[template], "mass": robots.mass[template],
            "fov": robots.fov[template], "line_of_sight": robots.line_of_sight[template],
            "camera_range": robots.camera_range[template]}, nearest
