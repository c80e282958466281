"""The fixed per-step cost at small N (issue 13): what was moved into compiled helpers, or done less often,
gives the numbers numpy's formulas give (to rounding: the kernels sum in their own order), and a run reports
what it reported."""

import math

import numpy as np
import pytest
import robotsim
from robotsim.geometry import unit_complex
from robotsim.kernels import rms_disagreement, spread_and_speed
from robotsim.laws import lookahead_points

from conftest import WORLDS, ring30_steps


def numpy_rms(values: np.ndarray) -> float:
    """The disagreement as Law.disagreement computed it with numpy (the reference)."""
    count = len(values)
    centred = values - np.add.reduce(values, axis=0) / count
    squares = centred * centred
    return math.sqrt(float(np.add.reduce(np.add.reduce(squares.reshape(count, -1), axis=1)) / count))


def numpy_spread_and_speed(poses: np.ndarray, velocities: np.ndarray, max_speed: np.ndarray):
    """The centres' spread, mean speed and largest max_speed as Law.condition and Group.at_rest took them."""
    centres = poses[:, :2]
    offsets = centres - np.add.reduce(centres, axis=0) / len(poses)
    spread = float(np.hypot(offsets[:, 0], offsets[:, 1]).max())
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    return spread, float(np.add.reduce(speed) / len(poses)), float(max_speed.max())


SIZES = [1, 2, 3, 7, 8, 9, 15, 16, 17, 127, 128, 129, 130, 255, 256, 257, 1000, 1023, 4099]


def layouts(array: np.ndarray) -> list[np.ndarray]:
    """`array` laid out by rows (C), by columns (F, as the physics' batched read leaves poses) and as a
    column slice of a wider array."""
    wider = np.concatenate((array, array[:, :1]), axis=1)
    return [np.ascontiguousarray(array), np.asfortranarray(array), wider[:, :array.shape[1]]]


def rms(values: np.ndarray) -> float:
    """The kernel as Law.disagreement calls it."""
    return rms_disagreement(np.ascontiguousarray(values).reshape(len(values), -1))


def spread(poses: np.ndarray, velocities: np.ndarray, max_speed: np.ndarray):
    """The kernel as Group._spread_and_speed calls it."""
    return spread_and_speed(np.ascontiguousarray(poses), np.ascontiguousarray(velocities), max_speed)


def near(got, want) -> bool:
    """Equal to rounding: a relative 1e-9 (sums of thousands of terms of very different sizes), or 1e-12 near 0."""
    return bool(np.allclose(got, want, rtol=1e-9, atol=1e-12, equal_nan=True))


@pytest.mark.parametrize("n", SIZES)
def test_agreement_kernels_agree_with_numpy(n):
    rng = np.random.default_rng(n)
    for _ in range(12):
        scale = 10.0 ** rng.integers(-6, 4, size=(n, 1))  # magnitudes apart, so summation order shows
        poses = rng.normal(size=(n, 3)) * scale + rng.normal() * 50
        velocities = rng.normal(size=(n, 3)) * scale
        max_speed = rng.uniform(0.1, 2.0, size=n)
        for values in layouts(rng.normal(size=(n, 2)) * scale + 3.0):
            assert near(rms(values), numpy_rms(values))
            assert near(rms(values[:, 0]), numpy_rms(values[:, 0]))  # (N,) values
        for wide in layouts(rng.normal(size=(n, 7))):  # the widest rows the kernel takes
            assert near(rms(wide), numpy_rms(wide))
        for laid_out in layouts(poses):
            assert near(spread(laid_out, velocities, max_speed), numpy_spread_and_speed(laid_out, velocities,
                                                                                        max_speed))
    poses[n // 2, 0] = np.nan  # a nan anywhere makes the spread nan, as ndarray.max does
    assert math.isnan(spread(poses, velocities, max_speed)[0])


def test_lookahead_points_from_the_compass_are_the_same_bits():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-10, 10, size=(257, 3))
    poses[:, 2] = rng.uniform(-np.pi, np.pi, size=257)
    compass = unit_complex(poses[:, 2])
    for lookahead in (0.05, 0.1, 0.3):
        assert np.array_equal(lookahead_points(poses, lookahead, compass), lookahead_points(poses, lookahead))


@pytest.mark.parametrize("world", ["paper_fig9_rendezvous", "future_noise", "showcase_proximity100",
                                   "paper_fig5_leader_follower", "future_flocking"])
def test_the_convergence_test_reads_what_numpy_read_every_step(world):
    """Every step's condition (the summary's convergence time and sentence come from it) holds the numbers
    the numpy formulas give on the same state."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / f"{world}.toml"), record=True)
    law = sim.law
    for _ in range(300):
        sim.step()
        numbers = sim.metrics.last.numbers
        group = sim.metrics.group()
        if law.quantity.points:
            assert near(numbers["disagreement"], numpy_rms(lookahead_points(np.array(sim.poses), sim.lookahead)))
            if "spread" in numbers:
                assert near(numbers["spread"], numpy_spread_and_speed(group.poses, group.velocities,
                                                                      group.max_speed)[0])
        assert sim.disagreement() == law.disagreement(group)


def numpy_rendezvous(offset, rate, elapsed, odometry, odometry_turn, m_receiver, m_sender, heading_unit, relative,
                     frame_turn, weight, in_degree, gain, period, max_speed):
    """The rendezvous estimator's step as the numpy code took it (rendezvous_rates for the edge sums)."""
    from robotsim.actuation import saturate_norm
    from robotsim.geometry import rotate_unit
    from robotsim.kernels import rendezvous_rates

    moved = offset + rate * elapsed
    if odometry is not None:
        moved = rotate_unit(moved - odometry[:, :2], odometry_turn.conj())
    cap = np.minimum(gain, 0.5 / (period * np.maximum(in_degree, 1e-12)))
    turn = np.zeros(0, dtype=np.complex128) if frame_turn is None else np.exp(-1j * frame_turn)
    new_rate = rendezvous_rates(np.ascontiguousarray(moved), m_receiver, m_sender, heading_unit, relative, turn,
                                weight, cap)
    return moved, new_rate, saturate_norm(new_rate + gain * moved, max_speed)


@pytest.mark.parametrize("delayed", [False, True])
def test_the_rendezvous_step_kernel_agrees_with_numpy(delayed):
    from robotsim.kernels import rendezvous_step

    rng = np.random.default_rng(11 + delayed)
    for n in (1, 2, 10, 100, 700):
        e = 6 * n
        receiver, sender = np.sort(rng.integers(0, n, e)), rng.integers(0, n, e)
        heading_unit = unit_complex(rng.uniform(-np.pi, np.pi, e))
        relative = rng.normal(size=(e, 2))
        weight = rng.uniform(0.5, 2.0, e)
        in_degree = np.bincount(receiver, weights=weight, minlength=n)
        in_degree[:: 3] = 0.0  # robots that measure nobody
        offset, rate = rng.normal(size=(n, 2)) * 0.1, rng.normal(size=(n, 2))
        odometry = rng.normal(size=(n, 3)) * 0.01
        odometry_turn = unit_complex(odometry[:, 2])
        frame_turn = rng.uniform(-0.1, 0.1, n) if delayed else None
        turn = np.zeros(0, dtype=np.complex128) if frame_turn is None else np.exp(-1j * frame_turn)
        max_speed = rng.uniform(0.05, 0.5, n)
        for gain, period in ((0.5, 0.01), (80.0, 0.01), (3.0, 0.1)):  # linear, capped, saturated commands
            own, new_rate, targets, command = rendezvous_step(
                offset, rate, 0.01, True, odometry, odometry_turn, receiver, sender, heading_unit, relative,
                turn, weight, in_degree, gain, period, max_speed)
            expected = numpy_rendezvous(offset, rate, 0.01, odometry, odometry_turn, receiver, sender,
                                        heading_unit, relative, frame_turn, weight, in_degree, gain, period,
                                        max_speed)
            assert near(own, expected[0]) and np.array_equal(targets, own) and targets is not own
            assert near(new_rate, expected[1]) and near(command, expected[2])
        # no move: the estimates stay as they were (the first step, or a restart)
        own, _, _, _ = rendezvous_step(offset, rate, 0.01, False, np.zeros((0, 3)), np.zeros(0, np.complex128),
                                       receiver, sender, heading_unit, relative, turn, weight, in_degree, 0.5,
                                       0.01, max_speed)
        assert np.array_equal(own, offset)


def test_the_sensors_record_is_the_dataclass_with_every_field():
    """Measurements.of fills the record's dict at once: every field set or gathered on first read, nothing
    else, and a record made so reads, compares, replaces and derives as one made by the dataclass's own
    __init__."""
    import dataclasses

    from robotsim.sensing import Measurements

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"), record=False)
    for _ in range(5):
        sim.step()
    m = sim.measure()
    names = [f.name for f in dataclasses.fields(Measurements)]
    gathered, filled = set(vars(m)["_gathered"]), set(vars(m)) - {"_gathered"}
    assert gathered == {"sender_speed", "sender_turn_rate", "sender_budget", "near_radius", "near_max_speed"}
    assert sorted(filled | gathered) == sorted(names) and not gathered & filled
    again = Measurements(**{name: getattr(m, name) for name in names})
    assert all(getattr(again, name) is getattr(m, name) for name in names)
    assert np.array_equal(m.relative_heading, again.relative_heading)  # derived on first use, as before
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.count = 3  # type: ignore[misc]
    assert dataclasses.replace(m, count=m.count).receiver is m.receiver


def test_wall_measurements_are_the_offsets_turned_as_numpy_turns_them():
    from robotsim.geometry import rotate_unit
    from robotsim.kernels import wall_measurements, wall_offsets

    rng = np.random.default_rng(4)
    positions = rng.uniform(0, 6, size=(400, 3))[:, :2]
    obstacles = np.array([[2.0, 2.0, 0.5], [4.0, 5.0, 0.3]])
    back = unit_complex(rng.uniform(-np.pi, np.pi, 400)).conj()
    for walls in (True, False):
        robot, offset = wall_offsets(positions, np.array([6.0, 6.0]), walls, 0.8, obstacles)
        turned_robot, turned = wall_measurements(positions, np.array([6.0, 6.0]), walls, 0.8, obstacles, back)
        assert len(robot) > 50 and np.array_equal(turned_robot, robot)
        assert near(turned, rotate_unit(offset, back.take(robot)))


def test_own_motion_gives_the_speeds_and_odometry_of_the_numpy_and_kernel_paths():
    from robotsim import kernels

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "showcase_figure_eight.toml"), record=False)
    for _ in range(30):
        sim.step()
        compass = sim._compass(sim._poses)
        speeds, odometry, turn = sim._own_motion(compass)
        assert np.array_equal(speeds, sim.speeds)  # the property: numpy's products and sum
        before = sim._odometry_poses
        expected, expected_turn = np.empty((sim.count, 3)), np.empty(sim.count, dtype=np.complex128)
        kernels.odometry(before, sim._poses, unit_complex(before[:, 2]), compass, expected, expected_turn)
        assert np.array_equal(odometry, expected) and np.array_equal(turn, expected_turn)
        assert np.abs(speeds).max() > 0
    sim._odometry_poses = sim._poses[:-1].copy()  # robots came or went: no motion, the speeds still
    speeds, odometry, turn = sim._own_motion(sim._compass(sim._poses))
    assert np.array_equal(speeds, sim.speeds) and not odometry.any() and (turn == 1).all()


def test_unicycle_commands_clip_as_numpy_clips_nans_included():
    from robotsim.actuation import point_to_unicycle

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


def test_the_physics_read_gives_the_column_picks_and_wrapped_headings_of_numpy():
    from robotsim.geometry import wrap_angle
    from robotsim.physics import _COLUMNS

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "showcase_ring30.toml"), record=False)
    physics = sim.physics
    for step in range(60):
        sim.step()
        if step == 20:
            sim.live.remove_robot(3)  # pymunk's rows are no longer evenly spaced
        poses, velocities = physics.read()
        robots = physics._state.take(physics._robot_rows, axis=0)
        expected = robots[:, _COLUMNS[:3]]
        expected[:, 2] = wrap_angle(expected[:, 2])
        assert poses.tobytes() == expected.tobytes() and poses.strides == expected.strides
        assert velocities.tobytes() == robots[:, _COLUMNS[3:]].tobytes()
        assert np.abs(poses[:, 2]).max() <= np.pi


def test_the_physics_command_writes_what_the_numpy_write_wrote():
    from robotsim.physics import _ANGLE, _SET_SOURCE, _SET_SPIN, _SET_VX, _SPIN

    for sim in ring30_steps(40, remove=(10, 5)):
        physics = sim.physics
        state = physics._state
        speed, turn_rate = sim.speed_command, sim.turn_command
        physics.command(speed, turn_rate, 0.01)
        robot = state.take(physics._robot_rows, axis=0)
        aim = robot[:, _ANGLE] + robot[:, _SPIN] * 0.01
        expected = state[:, _SET_SOURCE]
        expected[physics._control_rows, _SET_VX] = speed * np.cos(aim)
        expected[physics._control_rows, _SET_VX + 1] = speed * np.sin(aim)
        expected[physics._control_rows, _SET_SPIN] = turn_rate
        assert physics._write.tobytes() == expected.reshape(-1).tobytes()


def test_the_fused_point_test_matches_the_laws_own_methods_and_yields_to_overrides():
    from robotsim.laws import Group
    from robotsim.laws.base import Law

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "showcase_proximity100.toml"), record=False)
    law = sim.law
    rng = np.random.default_rng(9)
    for _ in range(40):
        sim.step()
        group = sim.metrics.group()
        fused = law._point_numbers(group)
        assert fused is not None
        assert fused[0] == law.disagreement(group) and fused[1:] == group._spread_and_speed()
    for layout in (np.ascontiguousarray, np.asfortranarray):  # C poses too (a group built by hand)
        poses = layout(rng.normal(size=(50, 3)))
        group = Group(poses=poses, velocities=layout(rng.normal(size=(50, 3))) * 0.01, radius=np.full(50, 0.1),
                      max_speed=np.full(50, 0.5), lookahead=0.1, cluster_radius=3.0,
                      compass=unit_complex(poses[:, 2]))
        assert law._point_numbers(group) == (law.disagreement(group), *group._spread_and_speed())

    class Centres(type(law)):  # a plugin that drives the centres instead: its own methods decide
        def driven(self, group):
            return np.array(group.poses[:, :2])

    centres = Centres.__new__(Centres)
    centres.__dict__.update(law.__dict__)
    assert centres._point_numbers(group) is None
    assert near(centres.condition(group).numbers["disagreement"], numpy_rms(np.array(group.poses[:, :2])))
    assert Law.driven is not Centres.driven


@pytest.mark.parametrize("world", ["crowd_rendezvous", "paper_fig5_leader_follower", "future_delay"])
def test_no_kernel_meets_a_new_argument_type_after_the_first_steps(world):
    """A kernel that meets new argument types mid-run compiles (or loads from the cache) then: a step of
    seconds (or milliseconds, 50 medians at small N) that the campaign's slow-step criterion rightly flags.
    After the first step every kernel has what it needs."""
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
    with the interrupt as its cause (seen once in eight SIGINTs of a serial sweep, now that a step spends
    more of its time in kernel calls): the sweep stops (no row recorded as a failed run), as for a bare one."""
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
        raise SystemError("a library's own error")  # not a signal: a failed run, as before

    monkeypatch.setattr(Simulation, "step", failing_step)
    row = run_task(task)
    assert row["status"] == "failed" and row["error"].startswith("SystemError")
