"""The paper's future work (Sec. 6.1), each a world in worlds/: simulated bodies against consensus theory.

The future_* worlds keep the law linear (tiny bodies, fast motors, no safety filter, so no edge term
saturates) except future_flocking, where the safety filter is on. Tolerances are stated beside each check and
in docs/science.md.
"""

import math

import numpy as np
import pytest
import robotsim
from robotsim.config import load, loads
from robotsim.geometry import wrap_angle
from robotsim.theory import analyze_world, measured_rate, predicted_rate

from conftest import ROOT

FIG4_EIGENVALUES = [0.0, 1.381966, 1.697224, 3.618034, 4.0, 5.302776]  # eq. (16)


def world(worlds_dir, name, *replacements):
    """A shipped world, optionally with text replaced (so every variant goes through validation)."""
    text = (worlds_dir / name).read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    return loads(text, source=name)


def run(w):
    sim = robotsim.Simulation(w)
    result = sim.run()
    return result.summary, result.recorder.arrays()


# ----------------------------------------------------------------------------------------------- 1. delay


def test_fig4_delay_bound_is_0296_s(worlds_dir):
    report = analyze_world(world(worlds_dir, "future_delay.toml"))
    assert report["lambda_max"] == pytest.approx(5.302776, abs=1e-5)
    assert report["delay_bound_continuous"] == pytest.approx(math.pi / (2 * 5.302776), abs=1e-5)  # 0.296 s
    assert report["delay_bound_continuous"] == pytest.approx(0.296, abs=5e-4)
    # as the world runs (h = 10 ms, one physics step of latency): a delay of d steps grows from d = 28.12 on
    assert report["delay_bound"] == pytest.approx(0.2812, abs=1e-4)
    assert report["warnings"] == []


def test_delay_below_the_bound_converges(worlds_dir):
    summary, rec = run(world(worlds_dir, "future_delay.toml"))  # tau = 0.2 s
    d = rec["disagreement"]
    assert d[-1] < 1e-4 * d[0]
    assert summary["measured_rate"] < -0.5
    # the model counts the bodies' one physics step of latency: -1.053 1/s predicted, -1.039 measured
    assert summary["measured_rate"] == pytest.approx(summary["predicted_rate"], rel=0.05)  # latency counted


def test_a_tiny_final_disagreement_is_kept_not_rounded_to_zero(worlds_dir):
    """At tau = 0.15 s the Fig. 4 group meets to a few 1e-11 m in 20 s: the summary (and a sweep's runs.csv,
    plotted on a log axis) keeps it to nine significant digits instead of rounding it to the nanometre."""
    sim = robotsim.Simulation(world(worlds_dir, "future_delay.toml", ("delay = 0.2", "delay = 0.15")), record=False)
    summary = sim.run().summary
    exact = sim.law.quantity.disagreement(sim.metrics.group())
    assert 0 < exact < 5e-10
    assert summary["disagreement_final"] == pytest.approx(exact, rel=1e-8)


@pytest.mark.parametrize("delay", [0.1, 0.15])
def test_delay_speeds_up_the_slow_modes_as_predicted(worlds_dir, delay):
    """Well inside the bound a delay makes the law more aggressive: -1.64 and -1.84 1/s against -1.39 without."""
    summary, _ = run(world(worlds_dir, "future_delay.toml", ("delay = 0.2 ", f"delay = {delay} ")))
    no_delay = predicted_rate(np.array(FIG4_EIGENVALUES), 1.0, 0.01)
    assert summary["predicted_rate"] < 1.15 * no_delay
    assert summary["measured_rate"] == pytest.approx(summary["predicted_rate"], rel=0.05)


def test_delay_above_the_bound_does_not_converge(worlds_dir):
    w = world(worlds_dir, "future_delay.toml", ("delay = 0.2 ", "delay = 0.4 "))
    assert any("delay" in text for text in analyze_world(w)["warnings"])
    summary, rec = run(w)
    d, t = rec["disagreement"], rec["time"]
    assert summary["predicted_rate"] > 0  # the linear law grows ...
    assert d[t > 8].min() > 0.2 * d[0]  # ... until the speed limits bound it: it never settles


def test_delay_prediction_matches_the_ideal_discrete_law():
    """predicted_rate against x[k+1] = x[k] - h L x[k - d] stepped in numpy (no bodies): within 3 %."""
    L = np.array([[2, -1, -1, 0, 0, 0], [-1, 4, -1, -1, 0, -1], [-1, -1, 3, 0, -1, 0],
                  [0, -1, 0, 2, 0, -1], [0, 0, -1, 0, 2, -1], [0, -1, 0, -1, -1, 3]], float)
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(6, 2))
    h = 0.01
    for d in (0, 10, 20, 35):
        history = [x0.copy()] * (d + 1)
        x = x0.copy()
        values = []
        for _ in range(1500):
            values.append(np.sqrt(np.mean(np.sum((x - x.mean(0)) ** 2, axis=1))))
            x = x - h * L @ history[-(d + 1)]
            history.append(x.copy())
        t = np.arange(len(values)) * h
        predicted = predicted_rate(np.array(FIG4_EIGENVALUES), 1.0, h, delay_steps=d)
        if predicted < 0:
            assert measured_rate(t, np.array(values)) == pytest.approx(predicted, rel=0.03), d
        else:  # 0.35 s > tau*: the unstable mode takes over; its growth over the last 5 s
            late = t > 10
            growth = np.polyfit(t[late], np.log(np.array(values)[late]), 1)[0]
            assert growth == pytest.approx(predicted, rel=0.10)  # an oscillating mode: a rougher fit


# ----------------------------------------------------------------------------------------------- 2. unbalanced


def test_unbalanced_directed_graph_meets_at_the_p_weighted_value(worlds_dir):
    w = world(worlds_dir, "future_unbalanced.toml")
    report = analyze_world(w)
    p = np.array(report["consensus_weights"])
    assert not report["balanced"] and report["strongly_connected"]
    assert p == pytest.approx(np.array([5, 1, 1, 1, 1]) / 9, abs=1e-9)  # p_i ~ 1 / in-weight on a cycle
    summary, rec = run(w)
    predicted = np.array(summary["predicted_meeting_point"])
    final = np.array(summary["final_meeting_point"])
    average = np.array(report["average"])
    assert np.hypot(*(predicted - average)) > 0.6  # m: far from the plain average ...
    assert np.hypot(*(final - predicted)) < 0.02  # m: ... and the group meets at p^T x(0)
    assert summary["disagreement_final"] < 1e-3
    assert summary["measured_rate"] == pytest.approx(summary["predicted_rate"], rel=0.05)
    # predicted_consensus (robot centres) uses the same p
    centres = np.array(summary["initial_positions"])
    assert summary["predicted_consensus"] == pytest.approx((p @ centres).tolist(), abs=1e-9)


# ----------------------------------------------------------------------------------------------- 3. period


def test_period_bound_is_0377_s(worlds_dir):
    report = analyze_world(world(worlds_dir, "future_period.toml"))
    assert report["period_bound_continuous"] == pytest.approx(2 / 5.302776, abs=1e-5)
    # as it runs, one physics step (10 ms) of latency: x[n+1] = x[n] - a (T - dt) x[n] - a dt x[n-1], whose root
    # reaches -1 at a (T - 2 dt) = 2
    assert report["period_bound"] == pytest.approx(2 / 5.302776 + 2 * 0.01, abs=1e-5)


def test_period_below_the_bound_converges_at_the_discrete_rate(worlds_dir):
    summary, rec = run(world(worlds_dir, "future_period.toml"))  # T = 0.3 s
    assert rec["disagreement"][-1] < 1e-6 * rec["disagreement"][0]
    dt = 0.01  # the loop's latency, one physics step: x[n+1] = x[n] - a (T - dt) x[n] - a dt x[n-1] per mode
    radius = max(np.abs(np.roots([1.0, -(1.0 - a * (0.3 - dt)), a * dt])).max() for a in FIG4_EIGENVALUES[1:])
    assert summary["predicted_rate"] == pytest.approx(math.log(radius) / 0.3, rel=1e-4)
    assert summary["measured_rate"] == pytest.approx(summary["predicted_rate"], rel=0.10)


def test_period_above_the_bound_does_not_converge(worlds_dir):
    w = world(worlds_dir, "future_period.toml", ("period = 0.3 ", "period = 0.45 "))
    assert any("period" in text for text in analyze_world(w)["warnings"])
    summary, rec = run(w)
    d, t = rec["disagreement"], rec["time"]
    assert summary["predicted_rate"] > 0
    assert d[t > 8].max() > 0.1 * d[0]


# ----------------------------------------------------------------------------------------------- 4. flocking


def test_leaderless_flock_heads_for_the_balanced_average(worlds_dir):
    w = world(worlds_dir, "future_flocking.toml")
    initial = w.robots.headings
    average = float(np.mean(initial))
    summary, rec = run(w)
    final = np.array(summary["final_headings"])
    assert summary["predicted_heading"] == pytest.approx(average, abs=1e-9)
    assert np.abs(wrap_angle(final - average)).max() < 0.005  # rad
    assert summary["disagreement_final"] < 0.005
    assert summary["converged"]
    assert summary["robot_contacts"] == 0
    assert rec["edges"].min() < rec["edges"].max()  # the proximity graph did switch
    # constant speed: everyone still moves at the cruise speed
    assert np.abs(rec["commands"][-1, :, 0] - 0.3).max() < 1e-6


# ----------------------------------------------------------------------------------------------- 5. dropout


def test_link_loss_still_meets_at_about_half_the_rate(worlds_dir):
    lossy, lossy_rec = run(world(worlds_dir, "future_dropout.toml"))  # p = 0.5
    clean, _ = run(world(worlds_dir, "future_dropout.toml", ("dropout = 0.5 ", "dropout = 0.0 ")))
    assert lossy_rec["disagreement"][-1] < 1e-6 * lossy_rec["disagreement"][0]
    ratio = lossy["measured_rate"] / clean["measured_rate"]
    assert 0.3 < ratio < 0.7  # the expected Laplacian is (1 - p) L


def test_link_loss_without_a_connected_union_graph_does_not_meet(worlds_dir):
    split = ('placement = { kind = "random", region = [1.0, 1.0, 3.0, 3.0] }',
             'placement = { kind = "random", region = [0.2, 0.2, 1.0, 1.0] }\n'
             '[[robots]]\ncount = 5\nplacement = { kind = "random", region = [3.0, 3.0, 3.8, 3.8] }')
    w = world(worlds_dir, "future_dropout.toml", ("count = 10", "count = 5"), split)
    assert not analyze_world(w)["connected"]
    summary, rec = run(w)
    assert rec["disagreement"][-1] > 0.5 * rec["disagreement"][0]


def test_dropout_is_seeded(worlds_dir):
    w = world(worlds_dir, "future_dropout.toml", ("duration = 15.0 ", "duration = 1.0 "))
    a, b = run(w)[0], run(w)[0]
    assert a["final_positions"] == b["final_positions"]


# ----------------------------------------------------------------------------------------------- 6. noise


def test_steady_state_disagreement_grows_with_noise(worlds_dir):
    floors = []
    for sigma in (0.0, 0.01, 0.02, 0.04):
        w = world(worlds_dir, "future_noise.toml", ("noise = 0.02 ", f"noise = {sigma} "))
        report = analyze_world(w)
        summary, rec = run(w)
        t, d = rec["time"], rec["disagreement"]
        steady = float(np.sqrt(np.mean(d[t > 5] ** 2)))  # RMS after the transient
        floors.append(steady)
        if sigma > 0:
            # the discrete Lyapunov prediction, within 15 % (5 s of samples of a random process)
            assert steady == pytest.approx(report["predicted_noise_disagreement"], rel=0.15)
            assert summary["disagreement_final"] > 0.2 * report["predicted_noise_disagreement"]
    assert floors[0] < 0.2 * floors[1] < floors[1] < floors[2] < floors[3]
    assert floors[3] / floors[1] == pytest.approx(4.0, rel=0.25)  # linear in sigma


# ----------------------------------------------------------------------------------------------- campaigns (CI)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_link_loss_meets_for_other_placements_and_loss_sequences(worlds_dir, seed):
    w = world(worlds_dir, "future_dropout.toml", ("seed = 7", f"seed = {seed}"))
    assert analyze_world(w)["connected"]
    summary, rec = run(w)
    # some placements end with the 5 mm bodies pressed together around the meeting point: a few mm of floor
    assert rec["disagreement"][-1] < 0.01 * rec["disagreement"][0]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_flock_meets_the_average_of_random_headings(worlds_dir, seed):
    rng = np.random.default_rng(seed)
    w = world(worlds_dir, "future_flocking.toml")
    text = (worlds_dir / "future_flocking.toml").read_text()
    headings = rng.uniform(-1.0, 1.0, size=w.robots.count)
    lines = iter(f"heading = {h:.6f}" for h in headings)
    out = [next(lines) if line.startswith("heading = ") else line for line in text.splitlines()]
    w = loads("\n".join(out) + "\n", source="random_headings.toml")
    summary, _ = run(w)
    final = np.array(summary["final_headings"])
    assert np.abs(wrap_angle(final - headings.mean())).max() < 0.02


# ----------------------------------------------------------------------------------------------- the mechanisms


def _sensor(**kw):
    from robotsim.sensing import Sensor

    return Sensor(sensing_range=math.inf, noise=0.0, safety_range=0.5, graph_radius=None, arena_size=None,
                  obstacles=(), rng=np.random.Generator(np.random.PCG64(np.random.SeedSequence(5))), **kw)


def _measure(sensor, step, poses, topology):
    from robotsim.sensing import NeighbourSearch

    n = len(poses)
    sensor.remember(step, poses, np.zeros(n), np.zeros(n))
    return sensor.measure(poses, np.zeros(n), topology, NeighbourSearch(poses[:, :2]), radius=np.full(n, 0.1),
                          max_speed=np.ones(n), max_turn_rate=np.ones(n), turn_rates=np.zeros(n))


def test_delayed_measurements_are_the_poses_of_d_steps_ago_seen_from_then():
    from robotsim.graph import _from_pairs

    topology = _from_pairs(2, np.array([[0, 1]]), None, False)
    sensor = _sensor(delay_steps=3)
    trajectory = [np.array([[0.0, 0.0, 0.1 * k], [1.0 + 0.1 * k, 0.5, -0.2 * k]]) for k in range(8)]
    for k, poses in enumerate(trajectory):
        m = _measure(sensor, k, poses, topology)
        old = trajectory[max(0, k - 3)]
        # robot 0 measures robot 1: the old offset in robot 0's old frame, and robot 0's turn since then
        e = int(np.flatnonzero(m.receiver == 0)[0])
        offset = old[1, :2] - old[0, :2]
        c, s = math.cos(old[0, 2]), math.sin(old[0, 2])
        assert m.relative_position[e] == pytest.approx([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]])
        assert m.relative_heading[e] == pytest.approx(wrap_angle(old[1, 2] - old[0, 2]))
        assert m.frame_turn[0] == pytest.approx(wrap_angle(poses[0, 2] - old[0, 2]))
    # robots added (the sandbox): the robot table tells the sensor, and the past restarts at the present instead of
    # mixing robots up
    three = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    sensor.robots_changed(3)
    m = _measure(sensor, 8, three, _from_pairs(3, np.array([[0, 1], [1, 2]]), None, False))
    assert m.frame_turn == pytest.approx(np.zeros(3))


def test_each_receiver_measures_with_its_own_delay():
    """`[[robots]] delay`: receiver i's edges are both ends d_i steps old, in i's frame of then."""
    from robotsim.graph import _from_pairs

    topology = _from_pairs(3, np.array([[0, 1], [1, 2], [0, 2]]), None, False)
    delays = np.array([1, 4, 2])
    sensor = _sensor(delay_steps=0, robot_delay_steps=delays)
    assert sensor.delay_steps == 4  # the history it keeps: the largest
    trajectory = [np.array([[0.0, 0.1 * k, 0.1 * k], [1.0 + 0.1 * k, 0.5, -0.2 * k], [0.3, 2.0 - 0.05 * k, 0.05 * k]])
                  for k in range(9)]
    for k, poses in enumerate(trajectory):
        m = _measure(sensor, k, poses, topology)
        for e in range(len(m.receiver)):
            i, j = int(m.receiver[e]), int(m.sender[e])
            old = trajectory[max(0, k - delays[i])]
            offset = old[j, :2] - old[i, :2]
            c, s = math.cos(old[i, 2]), math.sin(old[i, 2])
            assert m.relative_position[e] == pytest.approx([c * offset[0] + s * offset[1],
                                                            -s * offset[0] + c * offset[1]]), (k, i, j)
            assert m.relative_heading[e] == pytest.approx(wrap_angle(old[j, 2] - old[i, 2]))
        assert m.in_degree == pytest.approx([2, 2, 2])
        expected_turn = [wrap_angle(poses[i, 2] - trajectory[max(0, k - delays[i])][i, 2]) for i in range(3)]
        assert m.frame_turn == pytest.approx(expected_turn)


def test_per_robot_delays_have_a_scale_margin_and_the_world_runs_them():
    from robotsim.margins import delay_scale_margin

    w = load(ROOT / "sweeps" / "worlds" / "margin_per_robot.toml")
    data = analyze_world(w)
    lap = np.array(data["laplacian"])
    delays = w.robot_delay_steps * w.sim.control_dt
    assert data["delay_scale_bound_continuous"] == pytest.approx(delay_scale_margin(lap, 1.0, delays).value, rel=1e-6)
    assert data["delay_scale_bound_continuous"] == pytest.approx(1.912, abs=0.01)
    # as it runs: every delay longer by the latency and half a control step, kappa tau_i + 2 ms stays stable
    kappa = data["delay_scale_bound"]
    assert kappa == pytest.approx(1.899, abs=0.002)
    assert delay_scale_margin(lap, 1.0, kappa * delays + 0.002).value == pytest.approx(1.0, abs=1e-6)
    assert data["delay_bound"] is None and data["predicted_rate"] is None  # the uniform-delay numbers do not apply
    assert "own delay" in data["delay_model"]


def test_dropout_loses_about_p_of_the_measurements_each_step():
    from robotsim.graph import _from_pairs

    i, j = np.triu_indices(20, k=1)
    topology = _from_pairs(20, np.stack((i, j), axis=1), None, False)
    poses = np.column_stack((np.arange(20.0), np.zeros(20), np.zeros(20)))
    sensor = _sensor(dropout=0.3)
    kept = [_measure(sensor, k, poses, topology).edge_count for k in range(20)]
    assert np.mean(kept) / topology.sender.size == pytest.approx(0.7, abs=0.02)
    assert len(set(kept)) > 1  # a fresh draw every control step


def test_predictions_follow_live_changes(worlds_dir):
    sim = robotsim.Simulation(world(worlds_dir, "future_delay.toml", ("delay = 0.2 ", "delay = 0.0 ")))
    assert sim.summary()["delay_bound_continuous"] == pytest.approx(0.2962, abs=1e-4)
    sim.live.set_gain_scale(2.0)  # the sandbox's + key
    summary = sim.summary()
    assert summary["delay_bound_continuous"] == pytest.approx(0.2962 / 2, abs=1e-4)
    assert summary["predicted_rate"] == pytest.approx(predicted_rate(np.array(FIG4_EIGENVALUES), 2.0, 0.01,
                                                                     latency=0.01))
    sim.live.add_robot((3.0, 1.5))  # joins its nearest robot: a new graph and a new meeting point
    summary = sim.summary()
    assert summary["robots"] == 7
    assert len(summary["predicted_meeting_point"]) == 2
    assert summary["predicted_meeting_point"] != pytest.approx([1.95, 1.5], abs=1e-3)


def test_no_spanning_tree_means_no_predicted_rate_or_convergence_time():
    # robots 0-1 and 2 never hear of each other: there is no one consensus, so theory predicts no rate
    from conftest import world_text

    text = world_text(graph='kind = "explicit"\nedges = [[0, 1]]')
    sim = robotsim.Simulation(loads(text, source="split.toml"), record=False)
    summary = sim.summary()
    assert summary["predicted_rate"] is None and summary["predicted_convergence_time"] is None
    assert analyze_world(loads(text, source="split.toml"))["predicted_rate"] is None
    joined = robotsim.Simulation(loads(world_text(graph='kind = "path"'), source="path.toml"), record=False)
    assert joined.summary()["predicted_rate"] < 0  # and a connected one has its rate
