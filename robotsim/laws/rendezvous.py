"""Rendezvous: u_i = gain * sum_j a_ij (x_j - x_i) (the paper's eq. 2), on look-ahead points, speed-bounded.

With safety off the law runs on the robots' look-ahead points themselves. Robots with bodies cannot all
reach one point, and a group whose bodies block each other stalls wherever the graph stops pulling (a ring
graph jams as a ring of touching robots, a path graph as a line): the law's equilibrium with bodies is not
a cluster. So with safety on each robot runs the same law on its own consensus estimate x_i (a point it
carries, started at its own centre) and drives its centre towards it:

    dx_i/dt = gain sum_j a_ij (x_j - x_i)      (the paper's law, linear; x_j is reported by neighbour j)
    u_i     = dx_i/dt + gain (x_i - c_i)       (track the estimate; u is the look-ahead point's velocity)

Estimates are virtual: no speed cap, so no bounded-edge jam (a star's hub would cap every leaf at
max_speed / degree). They step by Euler at the control period T with each edge's gain capped at
1 / (2 T max(d_i, d_j)) (symmetric, so the average is kept, and stable for any degree; it is the plain law
when gain <= that cap). Nobody blocks an estimate, so every x_i reaches the paper's consensus point exactly (the
average on an undirected graph, sum p_i x_i(0) in general); every robot is then pulled towards the same point and the
group packs around it. While nothing blocks anyone, x_i = c_i and the robots follow the paper's law.
The estimate is held in the robot's own frame, as the offset e_i = x_i - c_i, and moved with the robot's
own odometry (Measurements.odometry): no absolute state.

A camera with a narrow field of view can leave a robot with no measurement at all (its neighbours are behind
it). With `search_turn_rate` > 0 such a robot turns in place, counter-clockwise at that rate (capped by its
turn-rate and speed limits), to bring someone into view; as soon as it measures a neighbour it runs the law
above again. Robots that measure someone get exactly the commands they would without it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .._lazy import kernels as _kernels
from ..geometry import rotate
from .base import Law, LawContext, Parameter
from .common import capped_edge_terms, edge_sum, relative_points
from .quantity import POINTS

if TYPE_CHECKING:
    from ..sensing import Measurements

__all__ = ["Rendezvous"]

_NO_TURN = np.zeros(0, dtype=np.complex128)  # no delayed measurements, or no odometry: nothing to turn
_NO_ODOMETRY = np.zeros((0, 3))


class Rendezvous(Law):
    """Linear consensus on look-ahead points, u_i = gain sum_j a_ij (x_j - x_i) (paper eq. 2), speed-bounded."""

    name = "rendezvous"
    quantity = POINTS
    state = ("offset", "rate")
    hold_in_world_frame = True  # sample and hold keeps the point's world velocity (x[k+1] = x[k] + T u[k])
    reports = frozenset({"sender_budget"})  # capped_edge_terms caps each edge term by both ends' budgets
    parameters = (
        Parameter("search_turn_rate", float, 0.0, "rad/s",
                  "a robot that measures no neighbour turns in place at this rate to look for one (0: it waits)",
                  minimum=0.0),
    )

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        world = context.world
        self.period = world.sim.control_dt  # s, the control period the estimates step at
        self.estimator = world.safety.enabled  # with bodies kept apart, consensus runs on carried estimates
        self.offset: np.ndarray | None = None  # (N, 2) m, own estimate minus own centre, own body frame
        self.rate: np.ndarray | None = None  # (N, 2) m/s, the estimate's velocity last step, own body frame
        self.time: float | None = None  # s, when the estimates were last moved
        self.targets: np.ndarray | None = None  # (N, 2) m, where each robot wants its centre (body frame)

    def consensus_gain(self) -> float | None:
        """It runs x' = -gain L x on what it drives (speed bounds aside)."""
        return self.gain

    def restart(self, count: int) -> None:
        """Start every estimate again at its robot's centre (after robots were added, removed or moved)."""
        self.offset = np.zeros((count, 2))
        self.rate = np.zeros((count, 2))
        self.time = None

    def safety_changed(self, enabled: bool) -> None:
        """The estimator runs exactly when the safety filter does (see the module docstring)."""
        if enabled != self.estimator:
            self.estimator = enabled
            self.restart(len(self.offset) if self.offset is not None else 0)
            self.targets = None

    def step(self, m: Measurements, time: float) -> np.ndarray:
        command = self._consensus(m, time)
        rate = float(self.context.params.get("search_turn_rate") or 0.0)
        if rate > 0.0:
            alone = np.bincount(m.receiver, minlength=m.count) == 0
            if alone.any():
                command = search(command, alone, rate, self.lookahead, m.max_turn_rate, m.max_speed)
        return command

    def _consensus(self, m: Measurements, time: float) -> np.ndarray:
        """The rendezvous command of every robot (the module docstring), before the search turn."""
        if not self.estimator:
            z = relative_points(m, self.lookahead)
            terms, self.saturated = capped_edge_terms(m, z, self.gain)
            return edge_sum(m, terms).reshape(m.count, 2)
        self.saturated = False  # the estimates are virtual: no cap on them (the filter's changes are its own)
        n = m.count
        move = False
        elapsed = 0.0  # s since the estimates were last moved
        if self.offset is None or self.rate is None or len(self.offset) != n:
            self.restart(n)
        elif self.time is not None and time > self.time:
            move, elapsed = True, time - self.time
        if self.offset is None or self.rate is None:  # restart() above always sets them
            raise RuntimeError("rendezvous estimator: no estimate after restart")
        odometry, odometry_turn = _NO_ODOMETRY, _NO_TURN  # each estimate is carried with its robot's motion
        if move and m.odometry is not None and len(m.odometry) == n:
            if m.odometry_turn is not None:  # turned back by the odometry's turn: one complex product
                odometry, odometry_turn = m.odometry, m.odometry_turn
            else:  # only the angle: turned back by it here (a hand-made Measurements)
                self.offset = rotate(self.offset + self.rate * elapsed - m.odometry[:, :2], -m.odometry[:, 2])
                move = False
        self.time = time
        # in one compiled pass: the estimates moved on and carried, each edge's gain capped at
        # 1 / (2 T max(d_i, d_j)) (the smaller of the two robots' caps), e_j turned into the receiver's
        # frame, p_ij + e_j - e_i per edge summed into receivers, and u = rate + gain e speed-bounded
        turn = _NO_TURN if m.frame_turn is None else np.exp(-1j * m.frame_turn)
        self.offset, self.rate, self.targets, command = _kernels().rendezvous_step(
            np.ascontiguousarray(self.offset, dtype=float), np.ascontiguousarray(self.rate, dtype=float),
            float(elapsed), move, odometry, odometry_turn, m.receiver, m.sender, m.relative_heading_unit,
            m.relative_position, turn, m.weight, m.in_degree, float(self.gain), float(self.period),
            m.max_speed)
        return command


def search(command: np.ndarray, alone: np.ndarray, rate: float, lookahead: float, max_turn_rate: np.ndarray,
           max_speed: np.ndarray) -> np.ndarray:
    """`command` (N, 2) with each robot where `alone` (N,) bool turning in place counter-clockwise at `rate`
    rad/s, capped by its own max_turn_rate (rad/s) and by max_speed / lookahead (its look-ahead point's speed
    limit): the look-ahead point's velocity (0, omega l), which the unicycle realises as v = 0, omega."""
    omega = np.minimum(np.minimum(rate, max_turn_rate[alone]), max_speed[alone] / lookahead)
    out = np.array(command, dtype=float, copy=True)
    out[alone, 0] = 0.0
    out[alone, 1] = omega * lookahead
    return out
