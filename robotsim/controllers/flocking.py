"""Leaderless flocking (the paper's first open question): constant speed, heading consensus, no leader.

Every robot cruises at the same speed V and turns by heading consensus over whoever it senses,
    theta_i' = gain * sum_j a_ij wrap(theta_j - theta_i),
usually on a proximity graph that switches as the group moves (a Vicsek-style alignment rule in continuous
time; Jadbabaie, Lin and Morse 2003). The safety filter keeps the bodies apart. On an undirected (balanced)
graph the sum of headings is conserved while no difference wraps, so the group's heading meets the average
of the initial headings.
"""

from __future__ import annotations

import numpy as np

from ..actuation import unicycle_to_point
from ..config import World
from ..sensing import Measurements
from . import register
from .common import edge_sum

__all__ = ["Flocking"]


class Flocking:
    """Constant-speed heading consensus with no leader."""

    hold_in_world_frame = False  # sample and hold keeps (v, omega), the heading law's own output

    def __init__(self, gain: float, speed: float, lookahead: float) -> None:
        self.gain = gain  # 1/s
        self.speed = speed  # m/s
        self.lookahead = lookahead  # m

    def __call__(self, m: Measurements, time: float) -> np.ndarray:
        turn = self.gain * edge_sum(m, m.weight * m.relative_heading)
        return unicycle_to_point(np.full(m.count, self.speed), turn, self.lookahead)


@register("flocking")
def _factory(world: World, lookahead: float) -> Flocking:
    c = world.controller
    return Flocking(c.gain, c.speed, lookahead)
