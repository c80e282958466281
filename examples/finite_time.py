"""Finite-time consensus, written against robotsim's public law API only (a worked example of your own law).

    u_i = k sum_j a_ij sign(z_ij) |z_ij|^alpha,   z_ij = x_j - x_i,   0 < alpha < 1

per coordinate, on each robot's look-ahead point x_i. Near agreement |z|^alpha is much larger than |z|, so
the pull does not fade the way the linear law's does: on a connected undirected graph the points meet in
finite time, T <= V(0)^((1 - alpha) / 2) / (c (1 - alpha)) for a constant c of the graph (Wang and Xiao 2010),
instead of approaching each other exponentially forever. As with any odd edge term on an undirected graph,
sum_i u_i = 0, so they meet at the average of their initial look-ahead points, the same point the linear
law predicts. In discrete time (step h) the points end in a tiny chatter of size about (k h)^(1 / (1 - alpha)).

Use it from a world file beside this one: `[controller] kind = "finite_time:FiniteTime"`, then `alpha = 0.5`.
"""

from __future__ import annotations

import numpy as np

from robotsim.laws import POINTS, Law, Parameter, edge_sum, relative_points


def _below_one(alpha: float) -> str | None:
    return None if alpha < 1.0 else f"must be < 1 for finite-time convergence, got {alpha:g} (1 is the linear law)"


class FiniteTime(Law):
    """Finite-time consensus u_i = k sum_j a_ij sign(z_ij) |z_ij|^alpha on look-ahead points (0 < alpha < 1)."""

    name = "finite_time"
    parameters = (
        Parameter("alpha", float, 0.5, "", "exponent of the edge term; 1 would be the linear law",
                  minimum=0.0, strict_min=True, check=_below_one),
    )
    quantity = POINTS  # it drives look-ahead points: disagreement, convergence and prediction follow from that

    def step(self, m, time):
        alpha = self.context.params["alpha"]
        z = relative_points(m, self.lookahead)  # (E, 2) neighbour's look-ahead point minus own, own frame (m)
        terms = m.weight[:, None] * np.sign(z) * np.abs(z) ** alpha
        u = self.gain * edge_sum(m, terms).reshape(m.count, 2)  # m/s (gain in m^(1 - alpha)/s)
        # stay within each robot's speed limit, keeping the direction
        norm = np.hypot(u[:, 0], u[:, 1])
        scale = np.minimum(1.0, m.max_speed / np.maximum(norm, 1e-12))
        return u * scale[:, None]
