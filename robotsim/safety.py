"""Decentralised collision avoidance: each robot filters its own command from its proximity measurements.

For each sensed robot j, with z = p_j - p_i (own frame) and D = r_i + r_j + margin, the barrier
h_ij = |z|^2 - D^2 must satisfy dh/dt >= -gamma h; robot i takes half of that, i.e. z . u_i <= gamma h / 4.
Walls: with w the closest wall point, h = |w|^2 - (r + margin/2)^2 and w . u_i <= gamma h / 2.
The filter moves the nominal command as little as possible to satisfy the half-planes (cyclic projection).
"""

from __future__ import annotations

import math

import numpy as np

from .config import World
from .sensing import Measurements

__all__ = ["SafetyFilter", "default_safety_range"]

DEADLOCK_FRACTION = 0.3  # a robot is stuck when the filter keeps less than this share of its command
DEADLOCK_BIAS = 1.0  # tangential bias added to a stuck robot's command, relative to its size


def default_safety_range(world: World) -> float:
    """Proximity sensing radius (m): the contact distance plus what a robot covers at full speed in 1 / gamma s."""
    robots = world.robots
    if world.safety.range is not None:
        return world.safety.range
    v = float(np.max(robots.max_speed)) if robots.count else 0.0
    r = float(np.max(robots.radius)) if robots.count else 0.0
    return 2 * r + world.safety.margin + 2 * v * (1.0 / world.safety.gamma + world.sim.control_dt) + 0.05


class SafetyFilter:
    """Keeps h_ij >= 0 for every sensed robot and wall by projecting the command onto the safe half-planes."""

    def __init__(self, world: World, passes: int = 8) -> None:
        self.margin = world.safety.margin  # m
        self.gamma = world.safety.gamma  # 1/s
        self.passes = passes
        self.active_fraction = 0.0

    def __call__(self, m: Measurements, u: np.ndarray) -> np.ndarray:
        rows, normals, bounds = self._constraints(m)
        if rows.size == 0:
            self.active_fraction = 0.0
            return u
        out = self._project(u, rows, normals, bounds, m.count)
        # Deadlock: where the filter cancels most of the nominal command, bias it to the right (the same
        # rule for every robot, so two robots blocking each other pass on opposite sides) and filter again.
        nominal = np.hypot(u[:, 0], u[:, 1])
        kept = np.hypot(out[:, 0], out[:, 1])
        stuck = (nominal > 1e-3) & (kept < DEADLOCK_FRACTION * nominal)
        if stuck.any():
            biased = u.copy()
            biased[stuck] += DEADLOCK_BIAS * np.stack((u[stuck, 1], -u[stuck, 0]), axis=1)
            out = self._project(biased, rows, normals, bounds, m.count)
        changed = np.any(np.abs(out - u) > 1e-9, axis=1)
        self.active_fraction = float(changed.mean()) if m.count else 0.0
        return out

    def _project(self, u, rows, normals, bounds, count) -> np.ndarray:
        out = u.copy()
        for _ in range(self.passes):
            excess = np.einsum("ij,ij->i", normals, out[rows]) - bounds
            violated = excess > 1e-12
            if not violated.any():
                break
            norm2 = np.einsum("ij,ij->i", normals, normals)
            step = np.where(violated, excess / np.maximum(norm2, 1e-18), 0.0)
            correction = normals * step[:, None]
            for k in range(2):
                out[:, k] -= np.bincount(rows, weights=correction[:, k], minlength=count)
        return out

    def _constraints(self, m: Measurements) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = m.near_relative_position
        own_r = m.radius[m.near_receiver]
        distance = own_r + m.near_radius + self.margin
        h = np.einsum("ij,ij->i", z, z) - distance**2
        robot_bound = self.gamma * h / 4.0
        w = m.wall_relative_position
        wall_distance = m.radius[m.wall_receiver] + self.margin / 2.0
        hw = np.einsum("ij,ij->i", w, w) - wall_distance**2
        wall_bound = self.gamma * hw / 2.0
        rows = np.concatenate((m.near_receiver, m.wall_receiver)).astype(np.int64)
        normals = np.concatenate((z, w)).reshape(-1, 2)
        bounds = np.concatenate((robot_bound, wall_bound))
        return rows, normals, bounds


def safety_range_warning(world: World, safety_range: float) -> str | None:
    """A plain-words warning when the proximity range is too short to stop in time, else None."""
    v = float(np.max(world.robots.max_speed)) if world.robots.count else 0.0
    r = float(np.max(world.robots.radius)) if world.robots.count else 0.0
    needed = 2 * r + world.safety.margin + 2 * v * world.sim.control_dt + v / max(world.safety.gamma, 1e-9)
    if safety_range < needed and not math.isclose(safety_range, needed):
        return (f"safety.range = {safety_range:g} m is shorter than the {needed:.3g} m robots need to stop in time "
                f"at max_speed {v:g} m/s; collisions are possible")
    return None
