"""Stability margins (robotsim.margins) against direct computation: roots, and the ideal linear system stepped."""

import math

import numpy as np
import pytest
from robotsim import margins as M

FIG4 = np.array([[2, -1, -1, 0, 0, 0], [-1, 4, -1, -1, 0, -1], [-1, -1, 3, 0, -1, 0],
                 [0, -1, 0, 2, 0, -1], [0, 0, -1, 0, 2, -1], [0, -1, 0, -1, -1, 3]], float)
CYCLE5 = np.eye(5) - np.roll(np.eye(5), 1, axis=1)  # directed five-cycle: complex eigenvalues


def _dde_growth(lap: np.ndarray, gain: float, delays: np.ndarray, duration: float, step: float = 1e-3) -> float:
    """Slope of ln(disagreement) over the second half of x_i' = -g (L x(t - tau_i))_i stepped by Euler."""
    rng = np.random.default_rng(3)
    n = len(lap)
    lags = np.maximum(1, np.round(delays / step).astype(int))
    history = np.zeros((int(duration / step) + lags.max() + 1, n))
    history[: lags.max() + 1] = rng.normal(size=n)
    values = []
    for k in range(lags.max(), len(history) - 1):
        delayed = np.array([lap[i] @ history[k - lags[i]] for i in range(n)])
        history[k + 1] = history[k] - step * gain * delayed
        values.append(np.linalg.norm(history[k + 1] - history[k + 1].mean()))
    t = np.arange(len(values)) * step
    late = t > duration / 2
    return float(np.polyfit(t[late], np.log(np.array(values)[late]), 1)[0])


def test_continuous_delay_margin_of_a_directed_cycle_is_where_the_ideal_law_turns():
    eig = np.linalg.eigvals(CYCLE5)
    margin = M.continuous_delay_margin(eig, 1.0)
    lam = margin.eigenvalue
    assert margin.value == pytest.approx((math.pi / 2 - abs(np.angle(lam))) / abs(lam))
    assert margin.value < math.pi / (2 * np.abs(eig).max())  # the complex mode, not lambda_max, sets it
    delays = np.full(5, margin.value)
    assert _dde_growth(CYCLE5, 1.0, 0.98 * delays, 60.0) < 0 < _dde_growth(CYCLE5, 1.0, 1.02 * delays, 60.0)


def test_sampled_delay_margin_splits_the_whole_steps_by_their_roots():
    eig = np.linalg.eigvals(FIG4)
    for h, latency in ((0.01, 0.0), (0.01, 0.01), (0.002, 0.001)):
        margin = M.sampled_delay_margin(eig, 1.0, h, latency)
        d = margin.value / h
        below, above = math.floor(d), math.ceil(d)
        radius = [max(M.sampled_radius(lam, h, latency, n, 1) for lam in M.nonzero_modes(eig)) for n in (below, above)]
        assert radius[0] < 1.0 < radius[1], (h, latency, d)
    # no latency, h -> 0: the continuous tau*
    assert M.sampled_delay_margin(eig, 1.0, 1e-4, 0.0).value == pytest.approx(math.pi / (2 * 5.302776), rel=1e-3)


def _stepped_rate(a: complex, h: float, substeps: int, d: int, p: int, steps: int) -> float:
    """The world's loop for one mode, physics step by physics step: the command of control step k (sampled
    every p steps from x d steps old) moves x from the physics step after the one it is set in."""
    dt = h / substeps
    x = [1.0 + 0j]  # x at each control step
    state, command, previous = 1.0 + 0j, 0j, 0j
    values = []
    for k in range(steps):
        if k % p == 0:
            command = -a * x[max(0, k - d)]
        for j in range(substeps):
            state += dt * (previous if j == 0 else command)
        previous = command
        x.append(state)
        values.append(abs(state))
    t = np.arange(steps) * h
    late = t > t[-1] / 2
    return float(np.polyfit(t[late], np.log(np.array(values)[late]), 1)[0])


@pytest.mark.parametrize("d, p", [(0, 1), (12, 1), (0, 8), (6, 4), (10, 3)])
def test_sampled_rate_is_the_stepped_loop_with_one_physics_step_of_latency(d, p):
    lam = complex(np.linalg.eigvals(CYCLE5)[np.argmax(np.linalg.eigvals(CYCLE5).imag)])
    h, substeps = 0.02, 4
    predicted = M.sampled_rate(np.array([0, lam, lam.conjugate()]), 1.0, h, h / substeps, d, p)
    assert _stepped_rate(lam, h, substeps, d, p, 4000) == pytest.approx(predicted, rel=0.02, abs=2e-3)


def test_period_margin_without_latency_is_the_formula_and_with_it_is_the_roots():
    eig = np.linalg.eigvals(CYCLE5)
    assert M.sampled_period_margin(eig, 1.0, 0.01, 0.0).value == pytest.approx(1.0, rel=1e-6)
    margin = M.sampled_period_margin(eig, 1.0, 0.01, 0.01)
    a = margin.eigenvalue
    for T, expect_stable in ((margin.value * 0.999, True), (margin.value * 1.001, False)):
        radius = np.abs(np.roots([1.0, -(1.0 - a * (T - 0.01)), a * 0.01])).max()
        assert (radius < 1.0) == expect_stable


def test_delay_scale_margin_equal_delays_is_tau_star_over_tau():
    margin = M.delay_scale_margin(FIG4, 1.0, np.full(6, 0.1))
    assert margin.value == pytest.approx(math.pi / (2 * 5.302776) / 0.1, rel=1e-6)
    assert margin.eigenvalue.imag == pytest.approx(5.302776, rel=1e-6)  # the crossing frequency g lambda_max


def test_delay_scale_margin_of_mixed_delays_is_where_the_ideal_law_turns():
    delays = np.array([0.1, 0.2, 0.05, 0.1, 0.3, 0.1])
    kappa = M.delay_scale_margin(FIG4, 1.0, delays).value
    assert _dde_growth(FIG4, 1.0, 0.97 * kappa * delays, 40.0) < 0 < _dde_growth(FIG4, 1.0, 1.03 * kappa * delays,
                                                                                     40.0)
