"""Single-integrator commands to unicycle commands, and saturation.

Controllers and the safety filter command the velocity u = (u_x, u_y) of a point at distance l ahead of
each robot's centre, in the robot's own frame. The unicycle realises it exactly:
    v = u_x,   omega = u_y / l
(the point-offset, or near-identity, mapping), then v and omega are clipped to the robot's limits.
"""

from __future__ import annotations

import numpy as np

from ._lazy import kernels as _kernels

__all__ = ["point_to_unicycle", "unicycle_to_point", "saturate_norm"]

_FLOAT = np.dtype(np.float64)  # the kernel's array type, as a dtype object (numpy looks a Python type up per call)


def point_to_unicycle(u: np.ndarray, lookahead: float, max_speed: np.ndarray,
                      max_turn_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) body-frame look-ahead velocities -> forward speed v (m/s) and turn rate omega (rad/s), saturated
    to each robot's (N,) limits: v = clip(u_x, +-max_speed), omega = clip(u_y / lookahead, +-max_turn_rate).

    One compiled pass (robotsim.kernels.unicycle_commands, the bits of np.minimum(np.maximum(...)) in numpy)
    into arrays made here (an array a kernel makes costs more to hand back than np.empty): on the few robots
    of a small world the numpy version's half a dozen calls cost more than the arithmetic."""
    n = len(u)
    speed, turn_rate = np.empty(n), np.empty(n)
    _kernels().unicycle_commands(np.ascontiguousarray(u, _FLOAT), float(lookahead),
                                 np.ascontiguousarray(max_speed, _FLOAT), np.ascontiguousarray(max_turn_rate, _FLOAT),
                                 speed, turn_rate)
    return speed, turn_rate


def unicycle_to_point(speed: np.ndarray, turn_rate: np.ndarray, lookahead: float) -> np.ndarray:
    """The inverse map: (v, omega) -> body-frame look-ahead velocity (N, 2)."""
    return np.stack((np.asarray(speed, dtype=float), np.asarray(turn_rate, dtype=float) * lookahead), axis=1)


def saturate_norm(vectors: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
    """Scale each row down to at most `limit` in Euclidean norm, keeping its direction."""
    norm = np.hypot(vectors[..., 0], vectors[..., 1])
    scale = np.minimum(1.0, np.divide(limit, norm, out=np.ones_like(norm), where=norm > 0))
    return vectors * scale[..., None]
