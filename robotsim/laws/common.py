"""Pieces shared by the consensus laws: neighbour look-ahead points, edge sums, bounded edge terms."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..actuation import saturate_norm
from ..geometry import rotate

if TYPE_CHECKING:
    from ..sensing import Measurements

__all__ = ["relative_points", "edge_sum", "bounded_edge_terms"]


def relative_points(m: Measurements, lookahead: float) -> np.ndarray:
    """(E, 2) neighbour's look-ahead point minus own, in the receiver's frame (m).

    Both points sit `lookahead` ahead of their centres; the neighbour's direction comes from the measured
    relative heading, so x_j + l h_j - (x_i + l h_i) needs no absolute state. Delayed measurements are in
    the receiver's old frame: they are turned into its current one by its own rotation since (`frame_turn`).
    """
    ahead = (m.relative_heading_unit - 1.0) * lookahead  # l (h_j - h_i), own frame, as x + iy
    z = m.relative_position + ahead.view(np.float64).reshape(-1, 2)
    if m.frame_turn is not None:
        z = rotate(z, -m.frame_turn[m.receiver])
    return z


def edge_sum(m: Measurements, values: np.ndarray) -> np.ndarray:
    """Sum (E, d) edge values into their receivers: (N, d)."""
    if values.ndim == 1:
        return np.bincount(m.receiver, weights=values, minlength=m.count).astype(float)
    out = np.empty((m.count, values.shape[1]))
    for k in range(values.shape[1]):
        out[:, k] = np.bincount(m.receiver, weights=values[:, k], minlength=m.count)
    return out


def bounded_edge_terms(m: Measurements, differences: np.ndarray, gain: float) -> np.ndarray:
    """a_ij * sat(gain * z_ij) per edge, each term capped at c_ij = min(budget_i, budget_j) (m/s).

    budget_i = max_speed_i / d_i, so |sum_j a_ij sat(.)| <= max_speed_i: the speed limit is met without
    clipping the sum, and because the cap is symmetric the edge term is odd (sat(-z) = -sat(z)), so on an
    undirected graph sum_i u_i = 0 still holds and the group meets at the average, as in the linear law.
    In the linear regime (every |gain z_ij| <= c_ij) this is exactly u_i = gain sum_j a_ij z_ij.
    It reads `m.sender_budget`: a law that calls it declares `reports = frozenset({"sender_budget"})`.
    """
    return capped_edge_terms(m, differences, gain)[0]


def capped_edge_terms(m: Measurements, differences: np.ndarray, gain: float) -> tuple[np.ndarray, bool]:
    """bounded_edge_terms, and whether any term was clipped at its cap (the law was not linear this step)."""
    own_budget = np.divide(m.max_speed, m.in_degree, out=np.full(m.count, np.inf), where=m.in_degree > 0)
    cap = np.minimum(own_budget[m.receiver], m.sender_budget)
    wanted = gain * differences
    clipped = bool(np.any(np.hypot(wanted[:, 0], wanted[:, 1]) > cap))
    return m.weight[:, None] * saturate_norm(wanted, cap), clipped
