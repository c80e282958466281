"""Preallocated arrays of what happened: time, poses, commands, edges, disagreement, clearance.

Rows are kept every `record.every` control steps (row 0 is the initial state), so memory is fixed up front
and long runs do not grow per step.
"""

from __future__ import annotations

import math

import numpy as np

from .state import StateView
from .world import World

__all__ = ["Recorder"]


class Recorder:
    """Fixed-size history of one run (robots fixed at `count`)."""

    def __init__(self, world: World, count: int) -> None:
        self.every = world.record.every
        rows = world.sim.control_steps // self.every + 1
        self.count = count
        self.time = np.full(rows, np.nan)  # s
        self.poses = np.full((rows, count, 3), np.nan)  # x, y, heading
        self.commands = np.full((rows, count, 2), np.nan)  # v (m/s), omega (rad/s)
        self.edges = np.zeros(rows, dtype=np.int64)
        self.disagreement = np.full(rows, np.nan)
        self.min_clearance = np.full(rows, np.nan)  # m, smallest so far
        self.rows = 0

    def record(self, sim: StateView) -> None:
        """Keep the current state if this step is due and there is room (robots added/removed: stop)."""
        if sim.steps % self.every or self.rows >= len(self.time) or sim.count != self.count:
            return
        k = self.rows
        self.time[k] = sim.time
        self.poses[k] = sim.poses
        self.commands[k, :, 0] = sim.speed_command
        self.commands[k, :, 1] = sim.turn_command
        self.edges[k] = sim.topology.edge_count
        self.disagreement[k] = sim.disagreement()
        self.min_clearance[k] = sim.min_clearance if math.isfinite(sim.min_clearance) else np.nan
        self.rows += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded rows only."""
        n = self.rows
        return {"time": self.time[:n], "poses": self.poses[:n], "commands": self.commands[:n],
                "edges": self.edges[:n], "disagreement": self.disagreement[:n],
                "min_clearance": self.min_clearance[:n]}
