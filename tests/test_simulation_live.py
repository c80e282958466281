"""Live changes to a running Simulation (what the sandbox does): add, remove, move, reset, gain scale."""

import numpy as np
import pytest

import robotsim
from robotsim.config import load, loads
from robotsim.graph import static_topology, with_robot, without_robot

from conftest import WORLDS, world_text


def sim_of(**tables):
    return robotsim.Simulation(loads(world_text(**tables), source="live.toml"))


def edges(topology):
    return sorted(zip(topology.sender.tolist(), topology.receiver.tolist(), strict=True))


def test_with_and_without_robot_keep_fixed_graphs_consistent():
    from robotsim.config import GraphSpec

    path = static_topology(GraphSpec(kind="path"), 4, 0)  # 0-1-2-3
    grown = with_robot(path, 2)
    assert grown.count == 5 and grown.edge_count == 4
    assert (2, 4) in edges(grown) and (4, 2) in edges(grown)
    shrunk = without_robot(grown, 1)  # 0 | 1-2(-3 new) after renumbering
    assert shrunk.count == 4
    assert edges(shrunk) == [(1, 2), (1, 3), (2, 1), (3, 1)]
    tree = static_topology(GraphSpec(kind="tree", branching=2), 3, 0)  # directed 0 -> 1, 0 -> 2
    joined = with_robot(tree, 2)
    assert edges(joined) == [(0, 1), (0, 2), (2, 3)]  # the new robot senses its neighbour, one way


def test_add_robot_extends_every_per_robot_array_and_keeps_ids_stable():
    sim = sim_of()
    sim.step()
    index = sim.live.add_robot([2.0, 3.0], 0.5)
    assert index == 3 and sim.count == 4
    for name in ("radius", "max_speed", "max_turn_rate", "mass", "leader_mask", "ids", "speed_command"):
        assert len(getattr(sim.robots, name)) == 4, name
    assert sim.ids.tolist() == [0, 1, 2, 3]
    np.testing.assert_allclose(sim.poses[3], [2.0, 3.0, 0.5])
    assert sim.topology.count == 4 and sim.topology.edge_count == 4
    sim.live.remove_robot(0)
    assert sim.ids.tolist() == [1, 2, 3]
    assert sim.live.add_robot([4.0, 1.0]) == 3 and sim.ids.tolist() == [1, 2, 3, 4]  # ids never reused
    for _ in range(20):
        sim.step()
    assert np.all(np.isfinite(sim.poses)) and len(sim.summary()["final_positions"]) == 4


def test_recorder_stops_when_n_changes():
    sim = sim_of()
    sim.step()
    rows = sim.recorder.rows
    sim.live.add_robot([2.0, 3.0])
    sim.live.remove_robot(3)  # same N again, other robots: still stopped
    sim.step()
    assert sim.recorder.rows == rows


def test_removing_robots_below_the_leader_renumbers_it_and_formation_state():
    sim = robotsim.Simulation(load(WORLDS / "showcase_figure_eight.toml"))
    world = sim.world
    leader = sim.leader
    assert leader == world.controller.leader and sim.leader_mask[leader]
    for _ in range(5):
        sim.step()
    if leader == 0:  # make a robot below the leader first
        sim.live.remove_robot(1)
        sim.live.add_robot(sim.poses[0, :2] + [0.5, 0.5])
        follower = sim.count - 1
    else:
        follower = 0
    offsets = sim.law.offsets.copy()
    sim.live.remove_robot(follower)
    expected = leader - 1 if follower < leader else leader
    assert sim.leader == expected and sim.law.leader == expected
    assert sim.leader_mask[sim.leader]
    np.testing.assert_array_equal(sim.law.offsets, np.delete(offsets, follower, axis=0))
    assert len(sim.law.frame) == sim.count
    for _ in range(10):
        sim.step()
    assert np.all(np.isfinite(sim.poses))


def test_added_follower_holds_the_slot_where_it_was_put():
    sim = robotsim.Simulation(load(WORLDS / "showcase_figure_eight.toml"))
    if getattr(sim.law, "offsets", None) is None:
        pytest.skip("not a formation world")
    leader = sim.poses[sim.leader]
    spot = leader[:2] + [-0.8, -0.8]
    index = sim.live.add_robot(spot, leader[2])
    assert sim.law.quantity.driven(sim.metrics.group())[index] == pytest.approx(0.0, abs=1e-9)


def test_removing_the_leader_leaves_a_leaderless_group_that_still_runs():
    sim = robotsim.Simulation(load(WORLDS / "paper_fig5_leader_follower.toml"))
    sim.live.remove_robot(sim.leader)
    assert sim.leader == -1
    for _ in range(10):
        sim.step()
    assert np.all(np.isfinite(sim.poses)) and not sim.converged
    summary = sim.summary()
    assert summary["robots"] == 6 and summary["heading_error_final"] is None


def test_teleport_moves_a_robot_and_the_prediction_restarts_there():
    sim = sim_of()
    sim.live.teleport(1, [3.0, 3.5])
    np.testing.assert_allclose(sim.poses[1, :2], [3.0, 3.5])
    np.testing.assert_allclose(sim.initial_poses[1, :2], [3.0, 3.5])
    assert sim.velocities[1, :2] == pytest.approx([0.0, 0.0])


def test_reset_gives_the_same_state_as_a_fresh_simulation():
    sim = sim_of()
    fresh = sim_of()
    for _ in range(30):
        sim.step()
    sim.live.add_robot([2.0, 3.0])
    sim.live.set_gain_scale(2.0)
    sim.reset()
    assert sim.count == 3 and sim.steps == 0 and sim.gain_scale == 1.0
    for _ in range(30):
        sim.step()
        fresh.step()
    np.testing.assert_array_equal(sim.poses, fresh.poses)


def test_gain_scale_changes_the_controllers_gain_live():
    close = "\n[[robots]]\nposition = [1.0, 2.0]\n[[robots]]\nposition = [1.4, 2.0]\n"  # linear regime
    slow, fast = sim_of(robots=close, safety="enabled = false"), sim_of(robots=close, safety="enabled = false")
    fast.live.set_gain_scale(0.5)
    assert fast.gain == pytest.approx(0.5) and fast.law.gain == pytest.approx(0.5)
    slow.live.set_gain_scale(0.25)
    slow.step()
    fast.step()
    np.testing.assert_allclose(fast.speed_command, 2 * slow.speed_command, rtol=1e-9)
    assert abs(fast.speed_command[0]) > 0.01
    with pytest.raises(ValueError):
        fast.live.set_gain_scale(0.0)


def test_safety_can_be_switched_on_in_a_world_without_it():
    sim = sim_of(safety="enabled = false")
    assert sim.safety is None and not sim.safety_enabled
    sim.live.set_safety(True)
    sim.step()
    assert sim.safety is not None and sim.safety_enabled


def test_every_stages_per_robot_memory_follows_robots_added_and_removed():
    """A delayed, lossy world with faulty proximity sensing and a robust filter (a delay history, a filter's
    escape memory and a proximity memory, all per robot) keeps stepping through additions and removals, and
    every record has the robots of the step it was made in."""
    sim = sim_of(sensing="noise = 0.005\ndelay = 0.03\ndropout = 0.1\nfaults = \"all\"",
                 safety="enabled = true\nrobust = true")
    counts = []
    for step in range(40):
        if step == 10:
            sim.add_robot([1.0, 1.0])
        if step == 20:
            sim.remove_robot(0)
        if step == 30:
            sim.add_robot([4.0, 3.0], 1.0)
        m = sim.measure()
        assert m.count == sim.count == len(m.speed) == len(m.odometry) == len(m.frame_turn)
        sim.step()
        counts.append(sim.count)
        assert np.isfinite(sim.poses).all()
    assert counts[9] == 3 and counts[10] == 4 and counts[20] == 3 and counts[39] == 4


def test_observers_read_a_view_that_cannot_write_the_state():
    sim = sim_of()
    seen = []

    def observer(view):
        seen.append((view.steps, view.time, view.count))
        with pytest.raises(ValueError, match="read-only"):
            view.poses[0, 0] = 99.0
        with pytest.raises(ValueError, match="read-only"):
            view.radius[0] = 1.0
        with pytest.raises(AttributeError):
            view.time = 3.0

    sim.run(0.05, observers=[observer])
    assert [s[0] for s in seen] == list(range(6)) and seen[-1][1] == pytest.approx(0.05)
    assert isinstance(sim.view, robotsim.state.StateView) and not hasattr(sim.view, "step")


def test_what_is_derived_from_the_poses_follows_a_live_move():
    """The compass, the poses handed out and the disagreement are derived once per state and derived again
    after a robot is moved (the cache is told, not keyed on which array holds the poses)."""
    sim = sim_of()
    sim.step()
    before = (sim.disagreement(), sim.poses.copy(), sim.view.compass.copy())
    sim.teleport(0, [5.0, 3.5], 1.0)
    assert sim.poses[0, 2] == pytest.approx(1.0) and not np.array_equal(sim.poses, before[1])
    assert sim.view.compass[0] == pytest.approx(np.exp(1j))
    points = sim.driven()
    centred = points - points.mean(axis=0)
    assert sim.disagreement() == pytest.approx(np.sqrt((centred ** 2).sum(axis=1).mean()), rel=1e-12)
    assert sim.disagreement() != before[0]
