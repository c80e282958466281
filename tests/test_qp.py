"""The safety filter's QP (robotsim.kernels.solve_one) against brute force: min |u - n|^2 over a box and a few
half-planes, one robot at a time."""

import itertools

import numpy as np

from robotsim.kernels import solve_one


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


def solve_rows(nominal, box, rows, normals, bounds):
    """solve_one for every robot i of `nominal` (N, 2) over its box (N, 2) and the half-planes c with
    rows[c] == i: (solution (N, 2), infeasible (N,))."""
    order = np.argsort(rows, kind="stable")
    normals, bounds = np.ascontiguousarray(normals[order]), np.ascontiguousarray(bounds[order])
    start = np.searchsorted(rows[order], np.arange(len(nominal) + 1))
    scratch_a, scratch_b, key = np.empty((2 * len(rows), 2)), np.empty(2 * len(rows)), np.empty(2 * len(rows))
    solution, infeasible = np.empty_like(nominal), np.zeros(len(nominal), dtype=bool)
    for i in range(len(nominal)):
        x, y, bad = solve_one(nominal[i, 0], nominal[i, 1], box[i, 0], box[i, 1], normals, bounds, start[i],
                              start[i + 1], scratch_a, scratch_b, key)
        solution[i], infeasible[i] = (x, y), bad
    return solution, infeasible


def test_matches_brute_force_on_random_problems():
    rng = np.random.default_rng(11)
    n = 400
    nominal = rng.normal(0, 1.0, size=(n, 2))
    box = rng.uniform(0.2, 1.5, size=(n, 2))
    per_row = rng.integers(0, 9, size=n)  # up to 8 half-planes: the solver's early-exit slots 2, 4, 8 all run
    rows = np.repeat(np.arange(n), per_row)
    normals = rng.normal(0, 1.0, size=(len(rows), 2))
    bounds = rng.uniform(-0.3, 1.0, size=len(rows))
    solution, infeasible = solve_rows(nominal, box, rows, normals, bounds)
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
    solution, infeasible = solve_rows(nominal, box, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_array_equal(solution, [[1.0, -0.5], [0.1, 0.2]])
    assert not infeasible.any()


def test_half_planes_are_taken_by_decreasing_violation_stably():
    # Seidel's pass gives the same optimum in any order only in exact arithmetic: the bits depend on the order,
    # so the solver takes the half-planes that can bind by decreasing violation at the box optimum, equal
    # violations in input order. It leaves them in its scratch rows in the order it took them (when
    # the box optimum violates any).
    rng = np.random.default_rng(4)
    scratch_a, scratch_b, key = np.empty((64, 2)), np.empty(64), np.empty(64)
    solved = equal = 0
    for trial in range(600):
        k = int(rng.integers(2, 14))
        nominal = rng.normal(0, 1.0, 2)
        box = rng.uniform(0.3, 1.5, 2)
        normals = rng.normal(0, 1.0, (k, 2))
        bounds = rng.uniform(-0.3, 0.6, k)
        x, y = np.clip(nominal, -box, box)
        if trial % 2:  # exact ties: half-planes with the very violation of another
            for c in rng.choice(k, size=k // 2, replace=False):
                d = int(rng.integers(0, k))
                normals[c], bounds[c] = normals[d], bounds[d]
        if trial % 5 == 0:
            normals[int(rng.integers(0, k))] = np.nan
        can_bind = np.abs(normals) @ box > bounds  # false for a nan normal: it is never taken
        kept = [c for c in range(k) if can_bind[c] and not normals[c] @ normals[c] < 1e-24]
        violation = {c: normals[c] @ (x, y) - bounds[c] for c in kept}
        order = sorted(kept, key=lambda c: -violation[c])
        if not any(violation[c] > 1e-12 * (1 + abs(bounds[c])) for c in kept):
            continue  # the box optimum is the answer: no order is taken
        solved += 1
        equal += len({violation[c] for c in kept}) < len(kept)
        solve_one(nominal[0], nominal[1], box[0], box[1], normals, bounds, 0, k, scratch_a, scratch_b, key)
        np.testing.assert_array_equal(scratch_b[:len(order)], bounds[order], err_msg=f"trial {trial}")
        np.testing.assert_array_equal(scratch_a[:len(order)], normals[order])
    assert solved > 300 and equal > 50  # the ties the stable order decides are there


def test_a_nan_half_plane_leaves_the_others_solved():
    """A half-plane with a nan normal (a nan measurement) is never taken as binding: the rest are solved."""
    normals = np.array([[1.0, 0.0], [np.nan, 0.0]])
    bounds = np.array([0.2, 0.0])
    solution, infeasible = solve_rows(np.array([[1.0, 0.5]]), np.array([[1.0, 1.0]]), np.zeros(2, np.int64),
                                      normals, bounds)
    np.testing.assert_allclose(solution, [[0.2, 0.5]])
    assert not infeasible.any()
