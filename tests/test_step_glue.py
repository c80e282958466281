"""The fifth round's merged calls at small N (issue 13): each new kernel gives what the sequence of calls it
replaced gave, bit for bit (docs/performance.md, "Fifth round: small")."""

import numpy as np
import pytest
import robotsim
from robotsim.kernels import barrier_constraints, filter_commands
from robotsim.physics import clearance
from robotsim.sensing import NeighbourList

from conftest import WORLDS, ring30_steps


def test_the_nearest_gap_within_the_cutoff_is_the_clearance_over_the_cutoffs_pairs():
    """Clearance's fallback (no pair within contact reach): the smallest gap at the current positions over
    the pairs within the list's cutoff at the search's positions, as clearance() over pairs(cutoff) gave it,
    with radii that differ (so the nearest centres are not the smallest gap) and robots that have moved."""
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
        fresh = neighbours.search(positions)  # no query asked of it yet
        got = fresh.smallest_gap_within_cutoff(now, radii)
        assert (got is None) == (expected is None)
        if expected is not None:
            assert got == expected  # the same bits
            found += 1
        checked += 1
    assert found > 10 and checked - found > 3  # both outcomes were met


def test_a_run_without_close_pairs_reports_the_clearance_the_query_gave(monkeypatch):
    """A sparse world's whole-run clearance (every step takes the fallback) is what the query path gives."""
    from robotsim import sensing

    world = robotsim.load_world(WORLDS / "paper_fig9_rendezvous.toml")

    def through_query(self, positions, radii):  # the code the kernel replaced
        if self._candidates is None or not self.cutoff > 0:
            return None
        near = self.pairs(self.cutoff)
        return clearance(positions, radii, near) if len(near) else None

    fast = robotsim.Simulation(world, record=False)
    for _ in range(150):
        fast.step()
    monkeypatch.setattr(sensing.NeighbourSearch, "smallest_gap_within_cutoff", through_query)
    slow = robotsim.Simulation(world, record=False)
    for _ in range(150):
        slow.step()
    assert (fast.clearance.smallest, fast.clearance.at_start, fast.clearance.after_start) == \
        (slow.clearance.smallest, slow.clearance.at_start, slow.clearance.after_start)


def _filter_in_two_calls(f, m, u, targets, side, until, step):
    """The filter as two kernel calls (barrier_constraints, then filter_commands), on copies of its memory."""
    near_receiver, near_z, wall_receiver, wall_z, D, shares, wall_distance = f._barrier_inputs(m)
    rows, normals, bounds, dist, touching = barrier_constraints(
        near_receiver, near_z, wall_receiver, wall_z, D, shares, wall_distance, float(f.gamma), 2 * f.lookahead,
        m.count)
    out = np.empty((m.count, 2))
    counts = filter_commands(u, targets, True, np.ascontiguousarray(m.max_speed, dtype=float),
                             f.lookahead * m.max_turn_rate, rows, normals, bounds, near_receiver, near_z, D, dist,
                             touching, f.side, side, until, step, f.escape_steps, out)
    return out, counts


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "head_on_ring", "showcase_proximity100",
                                  "crowd_rendezvous"])
def test_the_fused_filter_is_the_two_calls_it_replaced(name):
    """SafetyFilter's one call (kernels.barrier_filter) gives the commands, counts and deadlock memory of
    barrier_constraints then filter_commands, every step of worlds with jams and escapes."""
    path = WORLDS / f"{name}.toml"
    if not path.exists():
        pytest.skip(f"{name} is not shipped")
    sim = robotsim.Simulation(robotsim.load_world(path), record=False)
    f = sim.safety
    assert f is not None
    active = 0
    for _ in range(200):
        m = sim.measure()
        u = np.ascontiguousarray(sim._control(m), dtype=float)
        targets = np.ascontiguousarray(sim.law.targets if sim.law.targets is not None else u, dtype=float)
        side, until = f._side.copy(), f._until.copy()
        if len(side) == m.count:
            expected, counts = _filter_in_two_calls(f, m, u, targets, side, until, f._step + 1)
        got = f(m, u, targets)
        if len(side) == m.count:
            assert np.array_equal(got, expected)
            assert (counts[0] / m.count, counts[1] / m.count, counts[2]) == \
                (f.active_fraction, f.blocked_fraction, f.relaxed)
            assert np.array_equal(side, f._side) and np.array_equal(until, f._until)
            active += counts[0]
        sim.step()  # on with the simulation's own step (its filter call again: the memory moves on as a run's)
    assert active > 0


def _three_kernels(graph_positions, back_sensed, compass_sensed, receiver, sender, weight, max_speed, near_positions,
                   back, compass, near_receiver, near_sender, positions, arena, walls, reach, obstacles):
    """The sensor's kernels as three calls (what kernels.sensed_measurements replaced)."""
    from robotsim import kernels

    return (*kernels.graph_measurements(graph_positions, back_sensed, compass_sensed, receiver, sender, weight,
                                        max_speed, len(back)),
            *kernels.into_receiver_frames(near_positions, back, compass, near_receiver, near_sender),
            *kernels.wall_measurements(positions, arena, walls, reach, obstacles, back))


def _same_arrays(got, expected):
    assert len(got) == len(expected) == 8
    for a, b in zip(got, expected, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "future_delay", "future_noise", "showcase_ring30",
                                  "crowd_rendezvous"])
def test_the_sensors_one_call_is_the_kernels_it_replaced(name, monkeypatch):
    """kernels.sensed_measurements gives graph_measurements', into_receiver_frames' and
    wall_measurements' arrays, and kernels.sensed_with_own_motion own_motion's and then those, bit for bit,
    on every step's real arguments (delayed frames, noise, walls and obstacles among the worlds)."""
    from robotsim import kernels, sensing

    fused, with_motion = kernels.sensed_measurements, kernels.sensed_with_own_motion
    calls = []

    def checked(*args):
        got = fused(*args)
        _same_arrays(got, _three_kernels(*args))
        calls.append(len(args[3]))
        return got

    def checked_with_motion(before, poses, compass_before, velocities, moved, odometry, turn, speed, graph_positions,
                            back, compass, receiver, sender, weight, max_speed, near_positions, *rest):
        speed_alone, odometry_alone, turn_alone = speed.copy(), odometry.copy(), turn.copy()
        kernels.own_motion(before, poses, compass_before, compass, velocities, moved, odometry_alone, turn_alone,
                           speed_alone)
        got = with_motion(before, poses, compass_before, velocities, moved, odometry, turn, speed, graph_positions,
                          back, compass, receiver, sender, weight, max_speed, near_positions, *rest)
        assert speed.tobytes() == speed_alone.tobytes() and odometry.tobytes() == odometry_alone.tobytes()
        assert turn.tobytes() == turn_alone.tobytes()
        _same_arrays(got, _three_kernels(graph_positions, back, compass, receiver, sender, weight, max_speed,
                                         near_positions, back, compass, *rest))
        calls.append(len(receiver))
        return got

    monkeypatch.setattr(sensing, "sensed_measurements", checked)
    monkeypatch.setattr(sensing, "sensed_with_own_motion", checked_with_motion)
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{name}.toml"), record=False)
    for _ in range(120):
        sim.step()
    assert len(calls) == 120 and any(calls)


def test_command_point_is_the_unicycle_mapping_then_the_command():
    """Physics.command_point(u, ...) returns point_to_unicycle's speeds and turn rates and writes what
    command() of them writes, bit for bit, before and after the population changes (one write array per
    population, pointed at by pymunk's Buffer)."""
    from robotsim.actuation import point_to_unicycle

    rng = np.random.default_rng(3)
    for sim in ring30_steps(40, remove=(10, 4), add=(20, (1.0, 1.0))):
        physics = sim.physics
        n = sim.count
        u = rng.normal(scale=0.6, size=(n, 2))
        u[::5] = -0.0
        speed, turn = point_to_unicycle(u, sim.lookahead, sim.max_speed, sim.max_turn_rate)
        physics.command(speed, turn, 0.01)
        expected = physics._write.copy()
        got_speed, got_turn = physics.command_point(u, sim.lookahead, sim.max_speed, sim.max_turn_rate, 0.01)
        assert got_speed.tobytes() == speed.tobytes() and got_turn.tobytes() == turn.tobytes()
        assert physics._write.tobytes() == expected.tobytes()
        assert bytes(physics._write_buffer.float_buf()) == expected.tobytes()  # what pymunk reads


def test_the_bounded_queries_are_radius_queries_with_the_row_starts_written_out():
    """kernels.radius_queries_bounded returns radius_queries' three row arrays and writes its two row-start
    arrays into the given one (starts, then pair starts), on random candidates and query sets."""
    from robotsim.kernels import radius_queries, radius_queries_bounded

    rng = np.random.default_rng(21)
    for _trial in range(30):
        n = int(rng.integers(2, 60))
        positions = rng.uniform(0.0, 6.0, size=(n, 2))
        search = NeighbourList(2.5, 0.4).search(positions)
        receiver, sender = search._candidates
        queries = int(rng.integers(1, 4))
        limits = rng.uniform(0.0, 2.5, size=queries) ** 2
        once = rng.random(queries) < 0.5
        start, near_receiver, near_sender, pair_start, pairs = radius_queries(positions, receiver, sender, limits,
                                                                              once)
        bounds = np.full(2 * queries + 2, -7, dtype=np.int64)
        got = radius_queries_bounded(positions, receiver, sender, limits, once, bounds)
        for a, b in zip(got, (near_receiver, near_sender, pairs), strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        assert np.array_equal(bounds, np.concatenate((start, pair_start)))


def test_a_searchs_answers_are_the_same_whichever_is_asked_first(monkeypatch):
    """The step's planned queries run once, whichever of them is asked first, and give the same rows as a
    query of each radius alone (the contact reach's directed rows, cut only when asked, included)."""
    from robotsim import kernels, sensing

    calls = []

    def counted(*args):
        calls.append(len(args[3]))
        return kernels.radius_queries_bounded(*args)

    monkeypatch.setattr(sensing, "radius_queries_bounded", counted)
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
        calls.clear()
        got = {r: search.neighbours(r) for r in (2.0, 1.5, 0.6)}
        got_pairs = search.pairs(0.6)
        assert calls == [] if first != "graph" else calls == [3]  # the three radii in one call, once
        for r in (2.0, 1.5, 0.6):
            for a, b in zip(got[r], lone[r].neighbours(r), strict=True):
                assert np.array_equal(a, b)
        assert np.array_equal(got_pairs, lone[0.6].pairs(0.6))


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "future_noise", "paper_fig5_leader_follower",
                                  "future_flocking"])
def test_the_observers_condition_is_the_judges_condition_of_the_group(name):
    """Metrics' convergence test is one call, the law's judge on the group: the same Condition every step."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{name}.toml"), record=False)
    for _ in range(60):
        sim.step()
        assert sim.metrics.last == sim.law.quantity.condition(sim.metrics.group())


def test_a_law_with_its_own_judge_is_judged_by_it():
    """A law that declares another Quantity (here: the centres, not the look-ahead points) is judged by it."""
    from robotsim.laws import Condition, Quantity, register
    from robotsim.laws.rendezvous import Rendezvous

    class Centres(Quantity):
        def driven(self, group):
            return np.array(group.poses[:, :2])

        def condition(self, group):
            return Condition(False, f"mine: {self.disagreement(group):.6f}")

    class OwnJudge(Rendezvous):
        name = "own_judge_for_the_glue_test"
        quantity = Centres("centre", "m", points=True)

    register(OwnJudge)
    text = (WORLDS / "paper_fig9_rendezvous.toml").read_text().replace('kind = "rendezvous"',
                                                                         f'kind = "{OwnJudge.name}"', 1)
    sim = robotsim.Simulation(robotsim.loads_world(text, source="own.toml"), record=False)
    for _ in range(5):
        sim.step()
    centres = sim.poses[:, :2] - sim.poses[:, :2].mean(axis=0)
    assert sim.metrics.last.how == f"mine: {np.sqrt(np.mean(np.sum(centres ** 2, axis=1))):.6f}"


def test_the_physics_read_copies_every_record_into_the_kept_state():
    """Physics.read's one compiled pass (kernels.unpack_state) leaves the state the records' copy (what
    command() edits and writes back) and the poses and velocities unpack_robots makes of it, across
    population changes; records that do not fit the rows are refused."""
    from robotsim.kernels import unpack_robots, unpack_state
    from robotsim.physics import _COLUMNS

    for sim in ring30_steps(30, remove=(8, 2), add=(16, (0.5, 0.5))):
        physics = sim.physics
        poses, velocities = physics.read()
        records = np.frombuffer(physics._buffer.float_buf(), dtype=np.float64)
        assert physics._state.tobytes() == records.tobytes()
        expected_poses, expected_velocities = np.empty((3, sim.count)).T, np.empty((3, sim.count)).T
        unpack_robots(records.reshape(-1, 6).copy(), physics._robot_rows, _COLUMNS, expected_poses,
                      expected_velocities)
        assert poses.tobytes() == expected_poses.tobytes() and velocities.tobytes() == expected_velocities.tobytes()
    with pytest.raises(ValueError, match="do not fit"):
        unpack_state(np.zeros(5), np.zeros((2, 6)), np.zeros(1, dtype=np.int64), _COLUMNS, np.empty((1, 3)),
                     np.empty((1, 3)))
