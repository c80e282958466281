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


def _reference_order(normals, bounds, box, nominal, tie):
    """The half-planes a QP row takes, in the order the solver must take them: those that can bind, by
    decreasing violation at the box optimum, stably, ties broken by the sort key (kernels._later, in Python)."""
    import functools

    from robotsim.kernels.qp import _later

    x, y = np.clip(nominal, -box, box)
    kept = [c for c in range(len(bounds)) if abs(normals[c, 0]) * box[0] + abs(normals[c, 1]) * box[1] > bounds[c]
            and normals[c] @ normals[c] >= 1e-24]
    violation = {c: normals[c, 0] * x + normals[c, 1] * y - bounds[c] for c in kept}

    def compare(c, d):  # c after d when _later(c's violation, d's)
        return 1 if _later.py_func(tie, violation[c], violation[d]) else (
            -1 if _later.py_func(tie, violation[d], violation[c]) else 0)

    return sorted(kept, key=functools.cmp_to_key(compare))


def test_half_planes_are_taken_in_the_sort_keys_order_even_at_near_ties():
    # Seidel's pass gives the same optimum in any order only in exact arithmetic: the bits depend on the
    # order, so the solver must take the half-planes in the numpy solver's order, near-ties included. The
    # solver leaves them in its scratch rows in the order it took them (when the box optimum violates any).
    from robotsim.kernels import solve_one

    rng = np.random.default_rng(4)
    scratch_a, scratch_b, key = np.empty((64, 2)), np.empty(64), np.empty(64)
    ties = solved = 0
    for trial in range(600):
        k = int(rng.integers(2, 14))
        nominal = rng.normal(0, 1.0, 2)
        box = rng.uniform(0.3, 1.5, 2)
        normals = rng.normal(0, 1.0, (k, 2))
        bounds = rng.uniform(-0.3, 0.6, k)
        x, y = np.clip(nominal, -box, box)
        tie = float(rng.integers(0, 1000))
        if trial % 2:  # near-ties: other half-planes whose violation is within the keys' rounding, or equal
            for c in rng.choice(k, size=k // 2, replace=False):
                d = int(rng.integers(0, k))
                wanted = normals[d] @ (x, y) - bounds[d] + rng.integers(-3, 4) * 1e-17 * (tie + 1.0)
                bounds[c] = normals[c] @ (x, y) - wanted
        order = _reference_order(normals, bounds, box, nominal, tie)
        violations = [normals[c] @ (x, y) - bounds[c] for c in order]
        if not any(v > 1e-12 * (1 + abs(bounds[c])) for v, c in zip(violations, order)):
            continue  # the box optimum is the answer: no order is taken
        solved += 1
        ties += any(0 < w - v < 1e-15 * (tie + 1) for v, w in zip(violations, violations[1:]))
        solve_one(nominal[0], nominal[1], box[0], box[1], normals, bounds, 0, k, tie, scratch_a, scratch_b, key)
        np.testing.assert_array_equal(scratch_b[:len(order)], bounds[order], err_msg=f"trial {trial}")
        np.testing.assert_array_equal(scratch_a[:len(order)], normals[order])
    assert solved > 300 and ties > 50  # the near-ties the keys decide against the violations are there
