"""Exact, batched 2D quadratic programs: min |u_i - n_i|^2 subject to a box and a few half-planes per robot.

For every robot i (rows of `nominal`) the problem is

    minimise |u - n_i|^2   subject to   |u_x| <= box_i,x,  |u_y| <= box_i,y,   a_k . u <= b_k  (k in K_i)

with a handful of half-planes K_i. It is solved exactly by the incremental (Seidel) method, one robot at a
time in compiled code (numba, robotsim.kernels): start from the optimum over the box (a clip); take the
half-planes one at a time; if the current optimum violates half-plane k, move to the best point on the line
a_k . u = b_k that the box and half-planes 0..k-1 allow (a clipped 1D problem). Because the objective is
strictly convex, the optimum of a problem with one more constraint is either the old optimum or lies on the
new constraint's line, so after the last half-plane the robot holds the exact optimum.

Half-planes are taken in order of decreasing violation at the box optimum, so the first ones usually settle
the answer and the later ones are only tested. Half-planes that contain the whole box are dropped first.

(An earlier version ran the same method batched over robots with numpy, one Python pass per constraint
slot; in packed clusters, a dozen half-planes per robot, that cost about 3 ms a step at N = 1000, almost all
of it numpy call overhead. The compiled loop does the same arithmetic in the same order.)
"""

from __future__ import annotations

import numpy as np

from .kernels import TOLERANCE, solve_all

__all__ = ["solve_box_halfplanes", "TOLERANCE"]


def solve_box_halfplanes(nominal: np.ndarray, box: np.ndarray, rows: np.ndarray, normals: np.ndarray,
                         bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-row projections of `nominal` (N, 2) onto box (N, 2) half-widths intersected with half-planes.

    rows (C,) says which robot constraint c belongs to (any order); normals (C, 2) and bounds (C,) are a_c
    and b_c. Returns (solution (N, 2), infeasible (N,) bool). An infeasible row keeps its optimum over the
    box and the half-planes taken before the one that emptied it.
    """
    nominal = np.ascontiguousarray(nominal, dtype=np.float64).reshape(-1, 2)
    box = np.ascontiguousarray(box, dtype=np.float64).reshape(-1, 2)
    rows = np.ascontiguousarray(rows, dtype=np.int64).reshape(-1)
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 2)
    bounds = np.ascontiguousarray(bounds, dtype=np.float64).reshape(-1)
    if len(box) != len(nominal) or len(normals) != len(rows) or len(bounds) != len(rows):
        raise ValueError(f"shapes do not match: nominal {nominal.shape}, box {box.shape}, rows {rows.shape}, "
                         f"normals {normals.shape}, bounds {bounds.shape}")
    if len(rows) and (rows.min() < 0 or rows.max() >= len(nominal)):
        raise ValueError(f"rows must index the {len(nominal)} rows of nominal")
    solution = np.empty_like(nominal)
    infeasible = np.zeros(len(nominal), dtype=np.bool_)
    solve_all(nominal, box, rows, normals, bounds, solution, infeasible)
    return solution, infeasible


