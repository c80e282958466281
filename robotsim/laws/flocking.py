"""Leaderless flocking (the paper's first open question): constant speed, heading consensus, no leader.

Every robot cruises at the same speed V and turns by heading consensus over whoever it senses,
    theta_i' = gain * sum_j a_ij wrap(theta_j - theta_i),
usually on a proximity graph that switches as the group moves (a Vicsek-style alignment rule in continuous
time; Jadbabaie, Lin and Morse 2003). The safety filter keeps the bodies apart. On an undirected (balanced)
graph the sum of headings is conserved while no difference wraps, so the group's heading meets the average
of the initial headings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..actuation import unicycle_to_point
from .base import Law, LawContext, Parameter
from .common import edge_sum
from .quantity import HEADINGS

if TYPE_CHECKING:
    from ..sensing import Measurements

__all__ = ["Flocking"]


class Flocking(Law):
    """Leaderless flocking: constant speed, heading consensus theta_i' = gain sum_j a_ij wrap(theta_j - theta_i)."""

    name = "flocking"
    parameters = (Parameter("speed", float, 0.2, "m/s", "cruise speed of every robot", minimum=0.0),)
    quantity = HEADINGS
    hold_in_world_frame = False  # sample and hold keeps (v, omega), the heading law's own output

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        self.speed = float(context.params["speed"])  # m/s

    def consensus_gain(self) -> float | None:
        """It runs x' = -gain L x on what it drives (speed bounds aside)."""
        return self.gain

    def step(self, m: Measurements, time: float) -> np.ndarray:  # noqa: ARG002 - Law.step's signature
        turn = self.gain * edge_sum(m, m.weight * m.relative_heading)
        return unicycle_to_point(np.full(m.count, self.speed), turn, self.lookahead)

