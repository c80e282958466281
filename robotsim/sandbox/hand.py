"""The mouse's grip on a robot: which robot is under a pixel, and holding one while it is dragged."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..render import Renderer
    from ..simulation import Simulation
    from ..world import ArenaSpec

__all__ = ["Hand", "PICK_SLACK"]

PICK_SLACK = 6  # px beyond a robot's rim that still picks it with the mouse


class Hand:
    """Picks robots by pixel and holds one (`row`) where the mouse is: held still, moved by hand."""

    def __init__(self, sim: Simulation, renderer: Renderer, arena: ArenaSpec) -> None:
        self.sim = sim
        self.renderer = renderer
        self.arena = arena
        self.row: int | None = None  # the robot in the hand
        self._offset = np.zeros(2)  # m, from the mouse to the held robot's centre

    def world_at(self, pixel: tuple[float, float]) -> np.ndarray:
        """World point (m) under a window pixel."""
        return self.renderer.pixel_to_world(np.asarray(pixel, dtype=float))

    def inside(self, point: np.ndarray, radius: float) -> np.ndarray:
        """`point` moved inside the arena by at least `radius` from its edges (when it has walls)."""
        arena = self.arena
        if not arena.walls:
            return point
        return np.clip(point, radius * 1.05, [arena.width - radius * 1.05, arena.height - radius * 1.05])

    def robot_at(self, pixel: tuple[float, float]) -> int | None:
        """The row of the robot drawn under a window pixel (with a few px of slack), nearest first, or None."""
        sim = self.sim
        if sim.count == 0:
            return None
        centres = self.renderer.world_to_pixel(sim.poses[:, :2])
        distance = np.hypot(*(centres - np.asarray(pixel, dtype=float)).T)
        reach = sim.radius * self.renderer.scale + PICK_SLACK
        k = int(np.argmin(distance - reach))
        return k if distance[k] <= reach[k] else None

    def grab(self, pixel: tuple[float, float]) -> int | None:
        """Take hold of the robot under `pixel`; its row, or None when there is none."""
        k = self.robot_at(pixel)
        if k is not None:
            self.row = k
            self._offset = self.sim.poses[k, :2] - self.world_at(pixel)
        return k

    def follow(self, pixel: tuple[float, float]) -> None:
        """Move the held robot to where the mouse is (inside the arena), holding it still."""
        k = self.row
        if k is None:
            return
        if k >= self.sim.count:
            self.row = None
            return
        target = self.inside(self.world_at(pixel) + self._offset, float(self.sim.radius[k]))
        self.sim.overrides[k] = (0.0, 0.0)  # held in the hand, not driving away
        self.sim.teleport(k, target)

    def let_go(self, pixel: tuple[float, float]) -> int | None:
        """Put the held robot down at `pixel`; the row it had, or None when nothing was held."""
        k = self.row
        if k is None:
            return None
        self.follow(pixel)
        self.row = None
        return k
