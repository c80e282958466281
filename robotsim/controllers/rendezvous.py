"""Rendezvous: u_i = gain * sum_j a_ij (x_j - x_i) (the paper's eq. 2), on look-ahead points, speed-bounded."""

from __future__ import annotations

import numpy as np

from ..config import World
from ..sensing import Measurements
from . import register
from .common import bounded_edge_terms, edge_sum, relative_points


class Rendezvous:
    """Linear consensus on each robot's look-ahead point, computed in its own frame from measurements."""

    hold_in_world_frame = True  # sample and hold keeps the point's world velocity (x[k+1] = x[k] + T u[k])

    def __init__(self, gain: float, lookahead: float) -> None:
        self.gain = gain  # 1/s
        self.lookahead = lookahead  # m

    def __call__(self, m: Measurements, time: float) -> np.ndarray:
        z = relative_points(m, self.lookahead)
        return edge_sum(m, bounded_edge_terms(m, z, self.gain)).reshape(m.count, 2)


@register("rendezvous")
def _factory(world: World, lookahead: float) -> Rendezvous:
    return Rendezvous(world.controller.gain, lookahead)
