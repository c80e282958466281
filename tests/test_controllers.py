"""Controllers: the leader's reference trajectories, formation tracking, the rendezvous law's bounds."""

import copy
import math

import numpy as np
import pytest

import robotsim
from robotsim.config import TrajectorySpec, loads
from robotsim.laws.leader_follower import Reference

from conftest import WORLDS


def test_reference_trajectories():
    line = Reference(TrajectorySpec(kind="line", heading=math.pi / 2, speed=0.5), np.array([1.0, 1.0]), 0.0, 0.5)
    np.testing.assert_allclose(line(2.0)[0], [1.0, 2.0], atol=1e-12)
    circle = Reference(TrajectorySpec(kind="circle", center=(0.0, 0.0), radius=2.0, speed=1.0),
                       np.array([2.0, 0.0]), 0.0, 0.5)
    pos, vel = circle(math.pi)  # a quarter turn at 0.5 rad/s
    np.testing.assert_allclose(pos, [0.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(np.hypot(*vel), 1.0)
    eight = Reference(TrajectorySpec(kind="figure_eight", center=(5.0, 5.0), size=(2.0, 1.0), period=20.0),
                      np.array([5.0, 5.0]), 0.0, 0.5)
    np.testing.assert_allclose(eight(5.0)[0], [7.0, 5.0], atol=1e-12)
    np.testing.assert_allclose(eight(20.0)[0], [5.0, 5.0], atol=1e-9)
    way = Reference(TrajectorySpec(kind="waypoints", points=((1.0, 0.0), (1.0, 1.0)), speed=0.5, loop=True),
                    np.array([0.0, 0.0]), 0.0, 0.5)
    np.testing.assert_allclose(way(1.0)[0], [0.5, 0.0])
    np.testing.assert_allclose(way(3.0)[0], [1.0, 0.5])
    np.testing.assert_allclose(way(4.0)[0], [1.0, 1.0])
    np.testing.assert_allclose(way(6.0)[0], [1.0, 0.0])  # looped back to the first waypoint
    np.testing.assert_allclose(way(7.0)[0], [1.0, 0.5])


def test_leader_tracks_a_circle():
    text = (WORLDS / "showcase_figure_eight.toml").read_text().replace(
        '{ kind = "figure_eight", center = [6.0, 4.0], size = [4.0, 2.2], period = 50.0 }',
        '{ kind = "circle", center = [6.0, 4.0], radius = 2.5, speed = 0.35 }')
    sim = robotsim.Simulation(loads(text, source="circle.toml"))
    for _ in range(1500):
        sim.step()
    radius = np.hypot(*(sim.poses[0, :2] - [6.0, 4.0]))
    assert radius == pytest.approx(2.5, abs=0.08)
    errors = sim.law.quantity.driven(sim.metrics.group())
    assert errors.max() < 0.06  # m: every follower in its slot while the formation turns


def test_figure_eight_formation_is_tracked(worlds_dir):
    sim = robotsim.Simulation(robotsim.load_world(worlds_dir / "showcase_figure_eight.toml"))
    worst = []
    for _ in range(2500):
        sim.step()
        if sim.time > 30:
            worst.append(sim.law.quantity.driven(sim.metrics.group()).max())
    assert np.percentile(worst, 90) < 0.15  # m (measured 0.10: the formation frame lags one hop per step)
    assert sim.contacts == 0


def test_rendezvous_command_is_bounded_and_linear_when_small():
    text = """
name = "bounds"
[sim]
duration = 1.0
[arena]
width = 20
height = 20
walls = false
[robot]
max_speed = 0.5
[[robots]]
position = [1.0, 10.0]
[[robots]]
position = [19.0, 10.0]
[[robots]]
position = [10.0, 10.05]
[graph]
kind = "complete"
[safety]
enabled = false
"""
    sim = robotsim.Simulation(loads(text, source="b.toml"))
    u = sim.law.step(sim.measure(), 0.0)
    assert np.all(np.hypot(u[:, 0], u[:, 1]) <= 0.5 + 1e-12)
    # robots 0 and 1 pull robot 2 equally hard in opposite directions: odd edge terms cancel exactly
    assert abs(u[2, 0]) < 1e-12
    assert sum(u[:, 0]) == pytest.approx(0.0, abs=1e-12)


def test_estimates_follow_the_odometry_turn_as_complex_or_as_an_angle():
    """The consensus estimates are moved with the robot's own odometry: the sensor's exp(1j dtheta) and the
    plain angle dtheta must move them alike (the former saves the law a cosine and a sine per robot)."""
    import dataclasses

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"))
    for _ in range(40):
        sim.step()
    m = sim.measure()
    assert m.odometry_turn is not None
    np.testing.assert_allclose(np.angle(m.odometry_turn), m.odometry[:, 2], atol=1e-12)
    assert np.abs(m.odometry[:, 2]).max() > 1e-4  # the robots did turn
    a, b = (copy.deepcopy(sim.law) for _ in range(2))
    u_complex = a.step(m, sim.time + 0.01)
    u_angle = b.step(dataclasses.replace(m, odometry_turn=None), sim.time + 0.01)
    np.testing.assert_allclose(u_complex, u_angle, atol=1e-12)
    np.testing.assert_allclose(a.offset, b.offset, atol=1e-12)
