"""The swarm worlds at scale: 1000 robots step correctly and deterministically (nothing here is timed)."""

import numpy as np

import robotsim
from robotsim.recorder import Recorder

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
    recorder = Recorder(world, world.robots.count)  # the whole run's arrays, allocated up front
    assert recorder.poses.shape == (41, 10000, 3) and recorder.commands.shape == (41, 10000, 2)

    # and in a run, only every k-th control step is kept, into those fixed arrays
    from conftest import world_text

    small = robotsim.loads_world(world_text(sim="dt = 0.01\nduration = 0.5", record="every = 10"), source="k.toml")
    sim = robotsim.Simulation(small)
    before = sim.recorder.poses
    sim.run()
    kept = sim.recorder.arrays()
    np.testing.assert_allclose(kept["time"], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert sim.recorder.poses is before and len(before) == 6
