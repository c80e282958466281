"""Stability boundaries measured on the sweeps' worlds (sweeps/margin_*.toml) lie within 1 % of the reported margin.

Each case runs the world just below and just above its margin (both within 1 % of it) and reads the slowest
mode's growth, `measured_rate_late`: it decays below the margin and grows above it. Slow: 40 s runs at 1 ms.
"""

import pytest
import robotsim
from robotsim.config import load

from conftest import ROOT

SWEEP_WORLDS = ROOT / "sweeps" / "worlds"
PER_ROBOT = (0.10, 0.20, 0.05, 0.10, 0.30, 0.10)  # s, margin_per_robot.toml's delays at scale 1


def _late_rate(name: str, overrides: dict) -> tuple[float, dict]:
    summary = robotsim.Simulation(load(SWEEP_WORLDS / name, overrides=overrides)).run().summary
    return summary["measured_rate_late"], summary


@pytest.mark.slow
@pytest.mark.parametrize("name, key, below, above", [
    ("margin_undirected.toml", "delay_bound", 0.292, 0.296),
    ("margin_directed.toml", "delay_bound", 0.530, 0.536),
    ("margin_sampled.toml", "delay_bound", 0.270, 0.274),
])
def test_delay_boundary_is_within_one_percent_of_the_margin(name, key, below, above):
    rate_below, summary = _late_rate(name, {"sensing.delay": below})
    rate_above, _ = _late_rate(name, {"sensing.delay": above})
    margin = summary[key]
    assert below < margin <= above
    assert (margin - below) / margin < 0.01 and (above - margin) / margin < 0.01
    assert rate_below < 0 < rate_above


@pytest.mark.slow
def test_per_robot_delay_boundary_is_within_one_percent_of_the_scale_margin():
    rates = []
    for kappa in (1.89, 1.91):  # 0.994 and 1.007 of the margin, the delays rounded to 2 ms steps
        overrides = {f"robots[{i}].delay": round(kappa * d, 4) for i, d in enumerate(PER_ROBOT)}
        rate, summary = _late_rate("margin_per_robot.toml", overrides)
        # delay_scale_bound is the factor left on the delays as given: its inverse is where they sit in the margin
        rates.append((1.0 / summary["delay_scale_bound"], rate))
    (low, rate_low), (high, rate_high) = rates
    assert 0.99 < low < 1.0 < high < 1.01
    assert rate_low < 0 < rate_high
