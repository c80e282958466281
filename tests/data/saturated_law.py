"""A user's law for tests: u = sat(k sum_j a_ij z_ij, umax), the linear law clipped to a speed (no gain declared)."""

import numpy as np

from robotsim.laws import POINTS, Law, Parameter, edge_sum, relative_points


class Saturated(Law):
    """Linear consensus clipped to umax: u_i = sat(k sum_j a_ij z_ij, umax)."""

    name = "saturated"
    parameters = (Parameter("umax", float, 0.1, "m/s", "largest commanded speed", minimum=0.0, strict_min=True),)
    quantity = POINTS

    def step(self, m, time):
        z = relative_points(m, self.lookahead)
        u = self.gain * edge_sum(m, m.weight[:, None] * z).reshape(m.count, 2)
        norm = np.hypot(u[:, 0], u[:, 1])
        scale = np.minimum(1.0, self.context.params["umax"] / np.maximum(norm, 1e-12))
        return u * scale[:, None]
