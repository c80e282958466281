"""The batched QP solver against brute force: min |u - n|^2 over a box and a few half-planes, per robot."""

import itertools

import numpy as np

from robotsim.qp import solve_box_halfplanes


def brute_force(nominal, box, normals, bounds):
    """Exact 2D optimum by enumeration: the optimum is the nominal, a projection onto one constraint line
    or a vertex of two; keep the feasible candidates, take the closest. None if nothing is feasible."""
    lines = [(np.array([1.0, 0.0]), box[0]), (np.array([-1.0, 0.0]), box[0]),
             (np.array([0.0, 1.0]), box[1]), (np.array([0.0, -1.0]), box[1])]
    lines += [(np.asarray(a, float), float(b)) for a, b in zip(normals, bounds)]
    candidates = [nominal]
    for a, b in lines:
        candidates.append(nominal - a * ((a @ nominal - b) / (a @ a)))
    for (a1, b1), (a2, b2) in itertools.combinations(lines, 2):
        matrix = np.array([a1, a2])
        if abs(np.linalg.det(matrix)) > 1e-12:
            candidates.append(np.linalg.solve(matrix, [b1, b2]))
    feasible = [c for c in candidates if all(a @ c <= b + 1e-9 for a, b in lines)]
    if not feasible:
        return None
    return min(feasible, key=lambda c: float(np.sum((c - nominal) ** 2)))


def test_matches_brute_force_on_random_problems():
    rng = np.random.default_rng(11)
    n = 400
    nominal = rng.normal(0, 1.0, size=(n, 2))
    box = rng.uniform(0.2, 1.5, size=(n, 2))
    per_row = rng.integers(0, 9, size=n)  # up to 8 half-planes: the solver's early-exit slots 2, 4, 8 all run
    rows = np.repeat(np.arange(n), per_row)
    normals = rng.normal(0, 1.0, size=(len(rows), 2))
    bounds = rng.uniform(-0.3, 1.0, size=len(rows))
    solution, infeasible = solve_box_halfplanes(nominal, box, rows, normals, bounds)
    checked = 0
    for i in range(n):
        mine = rows == i
        expected = brute_force(nominal[i], box[i], normals[mine], bounds[mine])
        if expected is None:
            assert infeasible[i]
            continue
        assert not infeasible[i]
        np.testing.assert_allclose(solution[i], expected, atol=1e-7)
        checked += 1
    assert checked > n // 2  # most problems are feasible, so the comparison is not vacuous
    assert np.any(np.abs(solution - np.clip(nominal, -box, box)).max(axis=1) > 1e-3)  # and constraints bind


def test_rows_without_constraints_are_clipped_to_the_box():
    nominal = np.array([[3.0, -3.0], [0.1, 0.2]])
    box = np.array([[1.0, 0.5], [1.0, 1.0]])
    solution, infeasible = solve_box_halfplanes(nominal, box, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_array_equal(solution, [[1.0, -0.5], [0.1, 0.2]])
    assert not infeasible.any()
