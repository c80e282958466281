"""One control step as a user can check it from outside: what the robots sense is the geometry of their poses,
the filter's commands keep its half-planes, the clearance is the smallest gap the robots reached, the
convergence test reads the law's quantity, and a run meets no new kernel argument types after its start."""

import dataclasses
import math

import numpy as np
import pytest
import robotsim
from robotsim.actuation import point_to_unicycle
from robotsim.config import loads
from robotsim.geometry import rotate, unit_complex, wrap_angle
from robotsim.laws import lookahead_points
from robotsim.physics import clearance
from robotsim.sensing import REPORTS, Measurements, NeighbourList

from conftest import WORLDS, ring30_steps


def rms(values: np.ndarray) -> float:
    """sqrt(mean |v - mean v|^2) over rows: the disagreement of (N, k) or (N,) values."""
    values = np.asarray(values, dtype=float).reshape(len(values), -1)
    centred = values - values.mean(axis=0)
    return math.sqrt(float((centred * centred).sum(axis=1).mean()))


def all_pairs_gap(positions: np.ndarray, radius: np.ndarray) -> float:
    """The smallest gap between two discs (m), over every pair."""
    i, j = np.triu_indices(len(positions), k=1)
    return float((np.hypot(*(positions[i] - positions[j]).T) - radius[i] - radius[j]).min())


# ---------------------------------------------------------------- sensing


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "showcase_ring30", "crowd_rendezvous"])
def test_measurements_are_the_world_offsets_in_each_receivers_frame(name):
    """Without noise or delay, every graph edge's relative position is the sender's offset turned into the
    receiver's frame, its relative heading the difference of headings, and what the sender reports its own
    speed and budget; every proximity row is a robot within the safety range, likewise turned."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{name}.toml"), record=False)
    sim.sensor.declare(frozenset(REPORTS), "test")  # every report field gathered, as if a law declared them all
    checked = 0
    for _ in range(40):
        sim.step()
        m = sim.measure()
        poses, speeds = np.array(sim.poses), sim.speeds
        r, s = m.receiver, m.sender
        offset = poses[s, :2] - poses[r, :2]
        np.testing.assert_allclose(m.relative_position, rotate(offset, -poses[r, 2]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.angle(m.relative_heading_unit), wrap_angle(poses[s, 2] - poses[r, 2]),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(m.sender_speed, speeds[s], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(m.in_degree, np.bincount(r, weights=m.weight, minlength=m.count))
        np.testing.assert_allclose(m.sender_budget, sim.max_speed[s] / m.in_degree[s], rtol=1e-12)
        np.testing.assert_allclose(m.speed, speeds, rtol=0, atol=1e-12)
        near = np.hypot(*m.near_relative_position.T)
        assert np.all(near <= sim.safety_range + 1e-12)
        assert len(m.near_receiver) == sum(int(np.sum(np.hypot(*(poses[:, :2] - p[:2]).T) <= sim.safety_range)) - 1
                                           for p in poses)
        checked += len(r)
    assert checked > 0


def test_odometry_is_each_robots_own_motion_since_the_last_step_in_its_earlier_frame():
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "showcase_figure_eight.toml"), record=False)
    moved = 0.0
    for _ in range(30):
        before = np.array(sim.poses)
        sim.step()
        m = sim.measure()
        now = np.array(sim.poses)
        np.testing.assert_allclose(m.odometry[:, :2], rotate(now[:, :2] - before[:, :2], -before[:, 2]), rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(m.odometry[:, 2], wrap_angle(now[:, 2] - before[:, 2]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(m.odometry_turn, unit_complex(m.odometry[:, 2]), rtol=0, atol=1e-12)
        moved = max(moved, float(np.abs(m.odometry[:, :2]).max()))
    assert moved > 0


def test_after_robots_come_and_go_odometry_counts_from_the_edit():
    for sim in ring30_steps(24, remove=(10, 4), add=(20, (1.0, 1.0))):
        if sim.steps in (11, 21):  # the step right after each edit: nothing moved since it
            m = sim.measure()
            assert m.count == sim.count == len(m.odometry)
        m = sim.measure()
        assert m.count == sim.count and len(m.speed) == sim.count


def test_wall_measurements_are_the_closest_surface_points_in_the_robots_frame():
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"), record=False)
    for _ in range(10):
        sim.step()
    m = sim.measure()
    poses = np.array(sim.poses)
    robot, offset = sim.sensor.walls(poses[:, :2])
    np.testing.assert_array_equal(m.wall_receiver, robot)
    np.testing.assert_allclose(m.wall_relative_position, rotate(offset, -poses[robot, 2]), rtol=0, atol=1e-12)
    assert np.all(np.hypot(*offset.T) <= sim.safety_range + 1e-12)


def test_the_sensors_record_is_the_dataclass_with_every_field():
    """Measurements.of fills every field and nothing else: the record reads, compares, replaces and derives as
    one made by the dataclass's own __init__, and is frozen."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"), record=False)
    for _ in range(5):
        sim.step()
    m = sim.measure()
    names = [f.name for f in dataclasses.fields(Measurements)]
    assert sorted(vars(m)) == sorted(names)
    again = Measurements(**{name: getattr(m, name) for name in names})
    assert all(getattr(again, name) is getattr(m, name) for name in names)
    assert np.array_equal(m.relative_heading, again.relative_heading)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.count = 3  # type: ignore[misc]
    assert dataclasses.replace(m, count=m.count).receiver is m.receiver


def test_a_searchs_answers_are_the_same_whichever_is_asked_first():
    """The step's planned queries give, whichever of them is asked first, the rows of each radius asked alone."""
    rng = np.random.default_rng(5)
    positions = rng.uniform(0.0, 5.0, size=(40, 2))
    radii, pair_radii = (2.0, 1.5), (0.6,)
    lone = {r: NeighbourList(2.5, 0.4).search(positions) for r in (2.0, 1.5, 0.6)}
    for first in ("graph", "pairs", "contact rows"):
        search = NeighbourList(2.5, 0.4, radii=radii, pair_radii=pair_radii).search(positions)
        if first == "pairs":
            search.pairs(0.6)
        elif first == "contact rows":
            search.neighbours(0.6)
        got = {r: search.neighbours(r) for r in (2.0, 1.5, 0.6)}
        for r in (2.0, 1.5, 0.6):
            for a, b in zip(got[r], lone[r].neighbours(r), strict=True):
                assert np.array_equal(a, b)
        assert np.array_equal(search.pairs(0.6), lone[0.6].pairs(0.6))


# ---------------------------------------------------------------- safety and actuation


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "head_on_ring", "crowd_rendezvous"])
def test_filtered_commands_keep_every_centre_barrier(name):
    """The forward speed commanded from the filter's output keeps each of the step's centre half-planes
    z_x v <= b (up to round-off) whenever no robot's problem was infeasible; and the filter has work to do in
    these worlds."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{name}.toml"), record=False)
    f = sim.safety
    assert f is not None
    active = 0.0
    for _ in range(200):
        m = sim.measure()
        rows, normals, bounds = f.constraints(m)
        sim.step()
        active += f.active_fraction
        if f.relaxed == 0:
            speed = sim.speed_command
            assert np.all(normals[:, 0] * speed[rows] <= bounds + 1e-9 * (1 + np.abs(bounds)))
    assert active > 0


def test_unicycle_commands_clip_as_numpy_clips_nans_included():
    rng = np.random.default_rng(8)
    n = 500
    u = rng.normal(size=(n, 2))
    u[::7] = 0.0
    u[1::7] = -0.0
    u[2::11, 0] = np.nan
    max_speed = rng.uniform(0.0, 1.0, n)
    max_speed[::3] = 0.0  # a robot that cannot move: the clip's ends are -0.0 and 0.0
    max_turn_rate = rng.uniform(0.0, 4.0, n)
    max_turn_rate[::5] = 0.0
    max_speed[3::13] = np.abs(u[3::13, 0])  # ties at the limits
    for lookahead in (0.1, 0.05):
        speed, turn_rate = point_to_unicycle(u, lookahead, max_speed, max_turn_rate)
        expected_speed = np.minimum(np.maximum(u[:, 0], -max_speed), max_speed)
        expected_turn = np.minimum(np.maximum(u[:, 1] / lookahead, -max_turn_rate), max_turn_rate)
        for got, expected in ((speed, expected_speed), (turn_rate, expected_turn)):
            np.testing.assert_array_equal(got, expected)  # nans where numpy has them (a zero's sign may differ)


def test_the_theorys_saturation_check_is_numpys_on_the_last_commands():
    """StateView.command_saturation: some look-ahead speed sqrt(v^2 + (l omega)^2) at the fraction of its
    limit, some |omega| at the fraction of its limit, and the largest |omega|, as numpy finds them."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"), record=False)
    assert sim.view.command_saturation(0.5) == (False, False, 0.0)  # no command yet: zeros
    seen = set()
    for _ in range(60):
        sim.step()
        v, omega = np.array(sim.speed_command), np.array(sim.turn_command)
        for fraction in (0.3, 0.9, 1.0 - 1e-6):
            got = sim.view.command_saturation(fraction)
            want = (bool(np.any(np.hypot(v, sim.lookahead * omega) >= fraction * sim.max_speed)),
                    bool(np.any(np.abs(omega) >= fraction * sim.max_turn_rate)), float(np.abs(omega).max()))
            assert got == want
            seen.add(got[:2])
    assert len(seen) > 1  # the check said yes and no


def test_the_views_observers_read_follow_every_step_and_edit():
    """The read-only views are made once per state (StepCache) and never outlive it: after a step they
    show its poses and commands, after an edit the new robot's rows; none can be written through."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"), record=False)
    view = sim.view
    for _ in range(3):
        sim.step()
        assert view.speed_command is view.speed_command  # one view per state
        np.testing.assert_array_equal(view.speed_command, sim.robots.speed_command)
        np.testing.assert_array_equal(view.turn_command, sim.robots.turn_command)
        np.testing.assert_array_equal(view.poses, sim.robots.poses)
        np.testing.assert_array_equal(view.velocities, sim.robots.velocities)
    count = sim.count
    sim.add_robot((0.0, 0.0))
    for name in ("radius", "max_speed", "max_turn_rate", "leader_mask", "ids", "poses"):
        assert len(getattr(view, name)) == count + 1, name
    sim.remove_robot(0)
    assert len(view.ids) == count and view.ids[0] == 1
    for name in ("poses", "radius", "speed_command", "ids"):
        with pytest.raises(ValueError):
            getattr(view, name)[0] = 0


def test_the_physics_read_is_each_robots_body_across_population_changes():
    """After robots leave and join (pymunk's rows move), poses[k] is robot k's body: a robot teleported
    reads back where it was put, with its heading wrapped to (-pi, pi]."""
    for sim in ring30_steps(24, remove=(8, 2), add=(16, (0.5, 0.5))):
        k = sim.steps % sim.count
        target = np.array([1.0 + 0.01 * sim.steps, 2.0])
        sim.teleport(k, target, 3 * math.pi / 2)
        assert np.array_equal(sim.poses[k, :2], target)
        assert sim.poses[k, 2] == pytest.approx(-math.pi / 2, abs=1e-12)
        assert np.all(np.abs(sim.poses[:, 2]) <= math.pi)


# ---------------------------------------------------------------- clearance


def test_the_nearest_gap_within_the_cutoff_is_the_clearance_over_the_cutoffs_pairs():
    """The nearest gap at the current positions over the pairs within the list's cutoff at the search's
    positions is clearance() over pairs(cutoff), with radii that differ (so the nearest centres are not the
    smallest gap) and robots that have moved."""
    rng = np.random.default_rng(13)
    checked = found = 0
    for trial in range(60):
        n = int(rng.integers(2, 40))
        side = float(rng.uniform(1.0, 12.0))
        positions = rng.uniform(0.0, side, size=(n, 2))
        if trial % 5 == 0:  # lattice-rounded, coincident robots among them
            positions = np.round(positions * 2) / 2
        radii = rng.uniform(0.05, 0.3, size=n)
        cutoff = float(rng.uniform(0.05, 2.5) if trial % 3 else rng.uniform(0.01, 0.1))
        neighbours = NeighbourList(cutoff, 0.4)
        search = neighbours.search(positions)
        now = positions + rng.normal(0.0, 0.05, size=(n, 2))
        pairs = search.pairs(cutoff)
        expected = clearance(now, radii, pairs) if len(pairs) else None
        got = neighbours.search(positions).smallest_gap_within_cutoff(now, radii)
        assert (got is None) == (expected is None)
        if expected is not None:
            assert got == expected
            found += 1
        checked += 1
    assert found > 10 and checked - found > 3  # both outcomes were met


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "head_on_ring"])
def test_the_run_clearance_is_the_smallest_gap_over_every_step(name):
    """With one physics step per control step, the whole run's clearance is the smallest all-pairs gap over
    the states an observer sees (the start, then after each step)."""
    path = WORLDS / f"{name}.toml"
    world = loads(path.read_text(), source=str(path), overrides={"sim.control_dt": 0.01, "sim.dt": 0.01})
    assert world.sim.substeps == 1
    sim = robotsim.Simulation(world, record=False)
    gaps = [all_pairs_gap(np.array(sim.poses[:, :2]), np.array(sim.radius))]
    for _ in range(300):
        sim.step()
        gaps.append(all_pairs_gap(np.array(sim.poses[:, :2]), np.array(sim.radius)))
    assert sim.start_clearance == pytest.approx(gaps[0], abs=1e-12)
    # steps with no pair within contact reach may skip the exact search once the gap is below the slack
    assert sim.min_clearance == pytest.approx(min(gaps), abs=1e-12)


# ---------------------------------------------------------------- convergence


@pytest.mark.parametrize("world", ["paper_fig9_rendezvous", "future_noise", "showcase_proximity100",
                                   "paper_fig5_leader_follower", "future_flocking"])
def test_the_convergence_test_reads_the_laws_quantity_every_step(world):
    """Every step's condition holds the RMS disagreement of what the law drives (the look-ahead points for
    point laws), and the simulation's disagreement is the law's of the group."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{world}.toml"), record=True)
    law = sim.law
    for _ in range(300):
        sim.step()
        numbers = sim.metrics.last.numbers
        if law.quantity.points:
            assert numbers["disagreement"] == pytest.approx(
                rms(lookahead_points(np.array(sim.poses), sim.lookahead)), rel=1e-12, abs=1e-15)
        assert sim.disagreement() == law.quantity.disagreement(sim.view.group())


def test_lookahead_points_from_the_compass_are_the_points_from_the_headings():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-10, 10, size=(257, 3))
    poses[:, 2] = rng.uniform(-np.pi, np.pi, size=257)
    compass = unit_complex(poses[:, 2])
    for lookahead in (0.05, 0.1, 0.3):
        np.testing.assert_allclose(lookahead_points(poses, lookahead, compass), lookahead_points(poses, lookahead),
                                   rtol=0, atol=1e-14)


def test_a_law_with_its_own_condition_or_driven_quantity_is_judged_by_them():
    from robotsim.laws import Condition, Quantity, register
    from robotsim.laws.rendezvous import Rendezvous

    class Centres(Quantity):  # a judge of the centres instead of the look-ahead points
        def driven(self, group):
            return group.poses[:, :2].copy()

    class OwnCondition(Centres):
        def condition(self, group):  # noqa: ARG002 - the method's signature
            return Condition(False, "mine")

    class OwnDriven(Rendezvous):
        name = "own_driven_for_the_step_test"
        quantity = Centres("centre", "m", points=True)

    class OwnJudge(Rendezvous):
        name = "own_condition_for_the_step_test"
        quantity = OwnCondition("centre", "m", points=True)

    for cls in (OwnJudge, OwnDriven):
        register(cls)
        text = (WORLDS / "paper_fig9_rendezvous.toml").read_text().replace('kind = "rendezvous"',
                                                                             f'kind = "{cls.name}"', 1)
        sim = robotsim.Simulation(robotsim.loads_world(text, source=f"{cls.name}.toml"), record=False)
        for _ in range(5):
            sim.step()
        assert isinstance(sim.law, cls)
        if cls is OwnJudge:
            assert sim.metrics.last.how == "mine"
        else:
            assert sim.metrics.last.numbers["disagreement"] == pytest.approx(rms(np.array(sim.poses[:, :2])),
                                                                             rel=1e-12)


# ---------------------------------------------------------------- compiled code and signals


@pytest.mark.parametrize("world", ["crowd_rendezvous", "paper_fig5_leader_follower", "future_delay"])
def test_no_kernel_meets_a_new_argument_type_after_the_first_step(world):
    """A kernel that meets new argument types mid-run compiles (or loads from the cache) then: a step of
    seconds that the campaign's slow-step criterion rightly flags. After the first step every kernel has
    what it needs."""
    from numba.core.registry import CPUDispatcher

    from robotsim import kernels

    def signatures():
        return {name: len(f.signatures) for name, f in vars(kernels).items() if isinstance(f, CPUDispatcher)}

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{world}.toml"), record=True)
    sim.step()
    before = signatures()
    for _ in range(60):
        sim.step()
    after = signatures()
    assert after == before, {name: after[name] - before.get(name, 0) for name in after if after[name] != before.get(name)}


def test_a_sweep_stops_on_a_signal_that_numba_wrapped_in_its_own_error(monkeypatch):
    """A signal's exception raised while numba boxes a kernel's result leaves the kernel call as a SystemError
    with the interrupt as its cause: the sweep stops (no row recorded as a failed run), as for a bare one."""
    from robotsim.simulation import Simulation
    from robotsim.sweep import SweepInterrupted, run_task

    def interrupted_step(self):
        try:
            raise SweepInterrupted(2)
        except SweepInterrupted as stop:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from stop

    world = (WORLDS / "paper_fig9_rendezvous.toml")
    task = {"index": 0, "world_text": world.read_text(), "source": str(world), "overrides": {"sim.duration": 0.2},
            "logs": False}
    monkeypatch.setattr(Simulation, "step", interrupted_step)
    with pytest.raises(SweepInterrupted):
        run_task(task)

    def failing_step(self):
        raise SystemError("a library's own error")  # not a signal: a failed run

    monkeypatch.setattr(Simulation, "step", failing_step)
    row = run_task(task)
    assert row["status"] == "failed" and row["error"].startswith("SystemError")
