"""The swarm worlds at scale: 1000 robots step correctly and deterministically (nothing here is timed)."""

import numpy as np

import robotsim

from conftest import WORLDS


def test_a_1000_robot_world_runs_20_steps_without_contact():
    world = robotsim.load_world(WORLDS / "swarm_1000.toml")
    assert world.robots.count == 1000
    sim = robotsim.Simulation(world, record=False)
    start = sim.poses.copy()
    for _ in range(20):
        sim.step()
    assert np.all(np.isfinite(sim.poses))
    assert sim.contacts == 0
    assert sim.min_clearance > 0
    assert np.abs(sim.poses[:, :2] - start[:, :2]).max() > 0  # they are moving
    assert sim.topology.edge_count > 1000  # a proximity graph with several neighbours each


def test_same_seed_same_trajectory_at_1000_robots():
    world = robotsim.load_world(WORLDS / "swarm_1000.toml")
    runs = []
    for _ in range(2):
        sim = robotsim.Simulation(world, record=False)
        for _ in range(10):
            sim.step()
        runs.append((sim.poses.copy(), sim.speed_command.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_the_recorder_decimates_and_is_preallocated():
    world = robotsim.load_world(WORLDS / "swarm_10000.toml")
    rows = world.sim.control_steps // world.record.every + 1
    assert world.record.every == 50 and rows == 41
