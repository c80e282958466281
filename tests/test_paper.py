"""The paper's numbers, reproduced by the shipped worlds (pymunk bodies, sensing, consensus)."""

import numpy as np
import pytest

import robotsim
from robotsim.geometry import wrap_angle


def run(worlds_dir, name):
    sim = robotsim.Simulation(robotsim.load_world(worlds_dir / name))
    return sim, sim.run().summary


@pytest.mark.parametrize("name, meeting_x, static", [
    ("paper_fig6_robot2_moves.toml", 1.5, 0),   # paper x = 0 (world x shifted by 1.5 m)
    ("paper_fig7_robot1_moves.toml", 6.5, 1),   # paper x = 5
    ("paper_fig8_both_move.toml", 4.0, None),   # paper x = 2.5
])
def test_two_robots_meet_where_the_paper_says(worlds_dir, name, meeting_x, static):
    sim, summary = run(worlds_dir, name)
    final = np.array(summary["final_positions"])
    gap = np.hypot(*(final[0] - final[1]))
    assert gap <= 0.2 + 0.05 + 0.02  # robots have bodies: they meet one safety distance apart
    assert summary["robot_contacts"] == 0
    assert summary["predicted_consensus"][0] == pytest.approx(meeting_x)
    if static is None:
        assert final[:, 0].mean() == pytest.approx(meeting_x, abs=0.05)
    else:
        assert final[static, 0] == pytest.approx(meeting_x, abs=0.05)


def test_followers_align_with_the_leader(worlds_dir):
    sim, summary = run(worlds_dir, "paper_fig5_leader_follower.toml")
    assert summary["heading_error_final"] < 0.05
    assert summary["converged"]
    headings = np.array(summary["final_headings"])
    assert np.all(np.abs(wrap_angle(headings - 0.3)) < 0.05)
    assert summary["robot_contacts"] == 0


def test_six_robots_meet_at_3_5(worlds_dir):
    """Fig. 9: the Fig. 4 graph, starts x = 1..6, bodies and safety on: they meet around x = 3.5."""
    sim, summary = run(worlds_dir, "paper_fig9_rendezvous.toml")
    assert summary["predicted_consensus"][0] == pytest.approx(3.5)
    assert summary["final_centroid"][0] == pytest.approx(3.5, abs=0.05)
    assert summary["final_centroid"][1] == pytest.approx(1.5, abs=0.05)
    assert summary["converged"]
    assert summary["robot_contacts"] == 0 and summary["min_clearance"] >= 0.0
    assert summary["cluster_ratio"] <= 1.5
