"""Safety under imperfect proximity sensing (robotsim.faults + the robust barriers in robotsim.safety).

The worlds are the head-on ring (20 robots through the middle) at 1 m/s with a 2 cm margin, with the collision
channel noisy (2 cm), delayed (0.1 s) and lossy (50 %). The robust filter keeps its margin in each; the
unmodified filter, fed the same measurements, loses most of it (docs/safety.md has the table).
"""

from __future__ import annotations

import numpy as np
import pytest
from robotsim.config import loads
from robotsim.faults import NOISE_SIGMAS
from robotsim.geometry import rotate_unit
from robotsim.simulation import Simulation

from conftest import HEAD_ON_RING

RING = HEAD_ON_RING + """\
[sensing]
noise = {noise}
delay = {delay}
dropout = {dropout}
faults = "{faults}"
"""

FAULTS = {"noise 2 cm": (0.02, 0.0, 0.0), "delay 0.1 s": (0.0, 0.1, 0.0), "dropout 50 %": (0.0, 0.0, 0.5),
          "all three": (0.02, 0.1, 0.5)}


def ring(noise=0.0, delay=0.0, dropout=0.0, robust=True, faults="all", duration=8.0):
    return loads(RING.format(noise=noise, delay=delay, dropout=dropout, robust=str(robust).lower(), faults=faults,
                             duration=duration), source="ring.toml")


def run(world) -> dict:
    sim = Simulation(world, record=False)
    for _ in range(world.sim.control_steps):
        sim.step()
    return sim.summary()


@pytest.mark.parametrize("case", list(FAULTS))
def test_robust_filter_keeps_its_margin_where_the_unmodified_one_does_not(case):
    noise, delay, dropout = FAULTS[case]
    robust = run(ring(noise, delay, dropout, robust=True))
    plain = run(ring(noise, delay, dropout, robust=False))
    margin = 0.02
    assert robust["robot_contacts"] == 0 and robust["wall_contacts"] == 0
    assert robust["min_clearance"] >= margin, robust["min_clearance"]
    # the unmodified filter, fed the same faulty measurements, collides or eats into its margin
    assert plain["robot_contacts"] > 0 or plain["min_clearance"] < robust["min_clearance"]
    if noise or delay:
        assert plain["robot_contacts"] > 0 or plain["min_clearance"] < margin


def test_error_bound_holds_for_every_measurement():
    """Without noise, |measured - true| <= E for every proximity measurement (delay and dropout are exact
    bounds); with noise the excess beyond the delay part stays within NOISE_SIGMAS sigma almost always."""
    for noise in (0.0, 0.02):
        world = ring(noise=noise, delay=0.1, dropout=0.5, duration=4.0)
        sim = Simulation(world, record=False)
        worst, total, beyond = 0.0, 0, 0
        for _ in range(150):
            m = sim.measure()
            assert m.near_uncertainty is not None and len(m.near_uncertainty) == len(m.near_receiver)
            # the true offset of each measured pair now, in the receiver's frame
            receiver, sender = m.near_receiver, sim.proximity_faults.sender
            compass = np.exp(1j * sim.poses[:, 2])
            truth = rotate_unit(sim.poses[sender, :2] - sim.poses[receiver, :2], compass.conj()[receiver])
            error = np.hypot(*(truth - m.near_relative_position).T)
            excess = error - m.near_uncertainty
            worst = max(worst, float(excess.max(initial=-np.inf)))
            total += len(error)
            beyond += int(np.count_nonzero(excess > 0))
            sim.step()
        assert total > 1000
        if noise == 0.0:
            assert worst <= 1e-9, worst
        else:
            assert beyond <= 0.01 * total, (beyond, total)


def test_faults_graph_leaves_the_collision_channel_exact():
    sim = Simulation(ring(noise=0.02, delay=0.1, dropout=0.5, faults="graph"), record=False)
    m = sim.measure()
    assert m.near_uncertainty is None and sim.proximity_faults is None


def test_faulty_runs_are_deterministic():
    a = Simulation(ring(0.02, 0.1, 0.5, duration=2.0), record=False)
    b = Simulation(ring(0.02, 0.1, 0.5, duration=2.0), record=False)
    for _ in range(60):
        a.step()
        b.step()
    assert np.array_equal(a.poses, b.poses)


def test_range_grows_with_the_error_bound():
    exact = Simulation(ring(), record=False).safety_range
    noisy = Simulation(ring(noise=0.02), record=False).safety_range
    assert noisy == pytest.approx(exact + 2 * NOISE_SIGMAS * 0.02)


def test_robots_listen_before_they_move_under_dropout():
    """With dropout on the collision channel a robot has no memory of a pair it has never received: every
    robot holds still for listen_steps control steps (the least k with p^k <= 1e-6), then moves; the
    unmodified filter (robust = false) does not wait."""
    from robotsim.faults import lost_steps_allowed
    from robotsim.safety import listen_steps

    world = ring(dropout=0.5, duration=2.0)
    hold = listen_steps(world)
    assert hold == lost_steps_allowed(0.5) == 20
    assert listen_steps(ring(noise=0.02, delay=0.1)) == 0  # nothing is lost: nothing to wait for
    assert listen_steps(ring(dropout=0.5, faults="graph")) == 0  # the collision channel is exact
    sim = Simulation(world, record=False)
    start = sim.poses.copy()
    for _ in range(hold):
        sim.step()
        assert not sim.speed_command.any() and not sim.turn_command.any()
    assert np.allclose(sim.poses, start)
    sim.step()
    assert np.abs(sim.speed_command).max() > 0.1  # and then the group sets off
    plain = Simulation(ring(dropout=0.5, duration=2.0, robust=False), record=False)
    plain.step()
    assert np.abs(plain.speed_command).max() > 0.1


def test_wall_error_bound_holds_and_charges_only_the_robot_s_own_motion():
    """Walls and obstacles stand still: a delayed wall reading is off by at most the robot's own motion over
    the delay (the offset to a convex set's closest point is 1-Lipschitz in the position), so without noise
    every wall row is within its E of the wall now, and a robot that has not moved is charged nothing."""
    world = ring(delay=0.1, duration=4.0)
    sim = Simulation(world, record=False)
    m = sim.measure()
    assert len(m.wall_receiver) and np.all(m.wall_uncertainty == 0.0)  # nobody has moved yet
    worst, charged = -np.inf, 0.0
    for _ in range(150):
        sim.step()
        m = sim.measure()
        charged = max(charged, float(m.wall_uncertainty.max(initial=0.0)))
        now_receiver, now_offset = sim.sensor.walls(sim.poses[:, :2])
        compass = np.exp(1j * sim.poses[:, 2])
        measured = rotate_unit(m.wall_relative_position, compass[m.wall_receiver])  # back into the world frame
        for row, robot in enumerate(m.wall_receiver):
            candidates = now_offset[now_receiver == robot]  # the same wall's row is among them
            if len(candidates):
                error = np.hypot(*(candidates - measured[row]).T).min()
                worst = max(worst, error - m.wall_uncertainty[row])
    assert worst <= 1e-9, worst
    assert charged > 0.05  # the robots did move: their own motion is charged


def test_a_robot_still_inside_its_wall_bound_is_not_frozen():
    """Campaign world 180 (delay 0.2 s, max_speed 0.94 m/s): robot 15 starts 0.29 m from two walls of a
    corner. Charged its own max_speed over the delay (0.19 m) while standing still, its robust wall barriers
    were violated from the start and it could move neither forward nor back nor turn for the whole run (the
    cluster failed at 1.57 packing radii). Charged its own motion instead, it leaves the corner."""
    import importlib.util
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "tools", "campaign.py")
    spec = importlib.util.spec_from_file_location("campaign", path)
    campaign = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(campaign)
    data = campaign.generate(180)
    data["sim"] = dict(data["sim"], duration=3.0)
    world, _ = campaign.finish(data)
    sim = Simulation(world, record=False)
    start = sim.poses[15, :2].copy()
    for _ in range(world.sim.control_steps):
        sim.step()
    assert np.hypot(*(sim.poses[15, :2] - start)) > 0.5
