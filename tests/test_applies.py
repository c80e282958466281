"""Whether the linear predictions apply to a run (robotsim.applies), and that they are withheld where not."""

import shutil

import numpy as np
import pytest
import robotsim
from robotsim.cli import main
from robotsim.config import load, loads
from robotsim.theory import analyze_world

from conftest import ROOT, world_text

SATURATED_WORLD = """
name = "saturated user law"
seed = 1
[sim]
dt = 0.01
duration = 6.0
[arena]
width = 12.0
height = 3.0
walls = false
[robot]
radius = 0.005
max_speed = 4.0
max_turn_rate = 60.0
[[robots]]
position = [1.0, 1.5]
[[robots]]
position = [2.0, 1.5]
[[robots]]
position = [10.0, 1.5]
[graph]
kind = "complete"
[controller]
kind = "saturated_law:Saturated"
gain = 1.0
lookahead = 0.2
umax = 0.3
[safety]
enabled = false
"""


@pytest.fixture
def saturated(tmp_path):
    shutil.copy(ROOT / "tests" / "data" / "saturated_law.py", tmp_path / "saturated_law.py")
    path = tmp_path / "saturated.toml"
    path.write_text(SATURATED_WORLD)
    return path


def test_a_saturated_user_law_gets_no_linear_prediction_anywhere(saturated, capsys):
    summary = robotsim.Simulation(load(saturated)).run().summary
    for key in ("predicted_rate", "predicted_convergence_time", "delay_bound", "period_bound", "time_constant"):
        assert summary[key] is None, key
    assert "predicted_meeting_point" not in summary
    assert summary["theory_applies"] is False
    assert "declares no gain" in summary["theory_caveats"][0]
    data = analyze_world(load(saturated))
    assert data["predicted_rate"] is None and data["predicted_consensus"] is None and data["delay_bound"] is None
    assert data["theory_applies"] is False
    assert main(["analyze", str(saturated)]) == 0
    out = capsys.readouterr().out
    assert "declares no gain" in out and "predicted consensus" not in out


def test_a_linear_world_in_its_regime_applies(worlds_dir):
    summary = robotsim.Simulation(load(worlds_dir / "future_unbalanced.toml")).run().summary
    assert summary["theory_applies"] is True and summary["theory_caveats"] == []
    assert summary["measured_rate"] == pytest.approx(summary["predicted_rate"], rel=0.05)


def test_fig9_says_why_its_rate_differs(worlds_dir):
    summary = robotsim.Simulation(load(worlds_dir / "paper_fig9_rendezvous.toml")).run().summary
    assert summary["theory_applies"] is False
    caveats = " | ".join(summary["theory_caveats"])
    assert "safety filter active" in caveats and "speed saturated" in caveats
    assert "first at t = 0 s" in caveats  # the speeds saturate from the first step: no clean window to fit


def test_a_clean_stretch_gets_its_own_rate():
    # one robot far off saturates the speed for a while, then the group is linear: the window is the end
    text = world_text(robots="\n[[robots]]\nposition = [1.0, 1.0]\n[[robots]]\nposition = [1.3, 1.2]\n"
                             "[[robots]]\nposition = [2.6, 1.1]\n",
                      robot="radius = 0.005\nmax_speed = 0.5\nmax_turn_rate = 60.0",
                      controller='kind = "rendezvous"\ngain = 1.0\nlookahead = 0.2',
                      graph='kind = "complete"', safety="enabled = false", sim="dt = 0.01\nduration = 8.0")
    summary = robotsim.Simulation(loads(text, source="w.toml")).run().summary
    assert summary["theory_applies"] is False and "speed saturated" in summary["theory_caveats"][0]
    start, end = summary["theory_window"]
    assert start > 0 and end == pytest.approx(8.0)
    assert summary["measured_rate_window"] == pytest.approx(summary["predicted_rate"], rel=0.05)


def test_the_report_marks_predictions_that_do_not_apply_and_shows_the_windowed_rate():
    from robotsim.report import theory_rows

    summary = {"predicted_rate": -1.4, "measured_rate": -0.05, "theory_applies": False,
               "theory_caveats": ["safety filter active (90 % of steps, first at t = 1.2 s): it changed commands"],
               "theory_window": [0.0, 1.2], "measured_rate_window": -1.35,
               "predicted_consensus": [6.0, 4.0], "final_centroid": [9.4, 6.2]}
    rows = {r[0]: r for r in theory_rows(summary)}
    assert "consensus of the centres" not in rows  # a group that is not predicted to meet at a point
    window = rows["rate where the theory applies (t = 0-1.2 s)"]
    assert window[1:4] == ("-1.4 1/s", "-1.35 1/s", "0.05 1/s")
    assert all(r[4].startswith("theory does not apply") for r in rows.values() if r[0] != "why the linear theory "
               "does not apply")
    assert rows["why the linear theory does not apply"][4].startswith("safety filter active")


def test_an_edge_term_at_its_cap_is_saturation_even_when_no_robot_is_at_its_speed_limit():
    # a star: the hub's four pulls cancel, and each leaf's single term is capped at max_speed / 4 (the hub's
    # budget), so no look-ahead point moves at max_speed, yet the law is not linear: the rendezvous law says so
    robots = "".join(f"\n[[robots]]\nposition = [{x}, {y}]\n" for x, y in
                     ((2.0, 2.0), (3.0, 2.0), (1.0, 2.0), (2.0, 3.0), (2.0, 1.0)))
    text = world_text(robots=robots, robot="radius = 0.005\nmax_speed = 0.5\nmax_turn_rate = 60.0",
                      controller='kind = "rendezvous"\ngain = 1.0\nlookahead = 0.2', graph='kind = "star"',
                      safety="enabled = false", sim="dt = 0.01\nduration = 0.5")
    sim = robotsim.Simulation(loads(text, source="w.toml"))
    sim.step()
    assert sim.law.saturated
    assert max(np.hypot(sim.speed_command, 0.2 * sim.turn_command)) < 0.5 * 0.9
    summary = sim.run().summary
    assert summary["theory_applies"] is False and "speed saturated" in " ".join(summary["theory_caveats"])
