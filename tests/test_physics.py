"""Unicycle bodies in pymunk: commanded motion, no sideways slip, saturation, contacts."""

import math

import numpy as np
import pytest

import robotsim
from robotsim.config import ArenaSpec, loads
from robotsim.physics import Physics

from conftest import bench_module, world_text


def drive(physics, speed, turn, steps, dt=0.01):
    sideways = 0.0
    for _ in range(steps):
        poses, vel = physics.read()
        physics.command(speed, turn, dt)
        physics.step(dt)
        h = poses[:, 2]
        sideways = max(sideways, float(np.max(np.abs(-vel[:, 0] * np.sin(h) + vel[:, 1] * np.cos(h)))))
    return physics.read()[0], sideways


def test_arc_tracks_the_unicycle_without_sideways_slip():
    physics = Physics(ArenaSpec(width=20, height=20), np.array([[10.0, 10.0]]), np.array([0.0]),
                      np.array([0.1]), np.array([1.0]))
    poses, sideways = drive(physics, np.array([0.5]), np.array([0.5]), 1000)
    radius, angle = 1.0, 5.0  # v / omega, omega * t
    expected = [10 + radius * math.sin(angle), 10 + radius * (1 - math.cos(angle))]
    np.testing.assert_allclose(poses[0, :2], expected, atol=0.02)
    assert abs(poses[0, 2] - (angle - 2 * math.pi)) < 0.02
    assert sideways < 0.01  # m/s


def test_contacts_push_and_are_counted():
    physics = Physics(ArenaSpec(width=20, height=20), np.array([[5.0, 5.0], [6.0, 5.0]]), np.array([0.0, math.pi]),
                      np.array([0.1, 0.1]), np.array([1.0, 1.0]))
    poses, _ = drive(physics, np.array([0.5, 0.5]), np.array([0.0, 0.0]), 300)
    assert physics.contacts_begun == 1
    assert np.hypot(*(poses[0, :2] - poses[1, :2])) > 0.19  # bodies do not pass through each other


def test_commands_saturate_at_the_robot_limits():
    text = world_text(robot="radius = 0.1\nmax_speed = 0.3\nmax_turn_rate = 1.0", graph='kind = "complete"',
                      safety="enabled = false")
    sim = robotsim.Simulation(loads(text, source="w"))
    for _ in range(50):
        sim.step()
        assert np.all(np.abs(sim.speed_command) <= 0.3 + 1e-12)
        assert np.all(np.abs(sim.turn_command) <= 1.0 + 1e-12)
    speeds = np.hypot(sim.velocities[:, 0], sim.velocities[:, 1])
    assert np.all(speeds <= 0.3 * 1.02)


def test_walls_keep_robots_in():
    text = world_text(robots="\n[[robots]]\nposition = [5.5, 2.0]\n", graph='kind = "complete"',
                      safety="enabled = false")
    sim = robotsim.Simulation(loads(text, source="w"))
    sim.overrides[0] = (0.5, 0.0)  # drive straight at the wall at x = 6
    for _ in range(200):
        sim.step()
    assert sim.poses[0, 0] <= 6.0 - 0.1 + 0.01
    assert sim.physics.wall_contacts_begun >= 1


def _square(n=9):
    positions = np.array([[2.0 + 1.5 * (k % 3), 2.0 + 1.5 * (k // 3)] for k in range(n)])
    headings = np.linspace(-3.0, 3.0, n)
    return Physics(ArenaSpec(width=20, height=20), positions, headings, np.full(n, 0.1), np.full(n, 1.0))


def test_removing_a_robot_keeps_every_robot_driven_by_its_own_command():
    """After a removal pymunk moves its last body into the gap, the rows are no longer evenly spaced and the
    gathered path takes over: each remaining robot must still follow its own (v, omega)."""
    physics = _square()
    physics.remove_robot(2)
    assert len(set(np.diff(physics._robot_rows).tolist())) > 1  # noqa: SLF001 - the precondition: uneven rows
    start, _ = physics.read()
    speed = np.linspace(0.1, 0.5, 8)
    poses, sideways = drive(physics, speed, np.zeros(8), 100)  # 1 s straight ahead
    moved = poses[:, :2] - start[:, :2]
    along = moved[:, 0] * np.cos(start[:, 2]) + moved[:, 1] * np.sin(start[:, 2])
    np.testing.assert_allclose(along, speed * 1.0, atol=0.02)
    assert sideways < 0.01


def _c_heap_in_use() -> int | None:
    """malloc's count of bytes in use (the benchmark's measure), or None where there is none."""
    return bench_module().malloc_bytes()


def test_the_batched_state_exchange_keeps_no_memory_per_step():
    # pymunk never frees a batch Buffer's C arrays: a Buffer made per step leaked 160 bytes a step (57 MB an
    # hour of simulated time at dt = 0.01 s), which no Python-side measurement sees
    if _c_heap_in_use() is None:
        pytest.skip("needs glibc's mallinfo2 to see C allocations")
    physics = _square()
    speed, turn = np.full(9, 0.2), np.full(9, 0.5)  # the robots circle in place
    for _ in range(200):  # settle whatever is made once
        physics.command(speed, turn, 0.01)
        physics.step(0.01)
        physics.read()
    before = _c_heap_in_use()
    for _ in range(20000):
        physics.command(speed, turn, 0.01)
        physics.step(0.01)
        physics.read()
    # (what malloc holds moves by some 100 KB on its own; 160 bytes a step would be 3.2 MB)
    assert _c_heap_in_use() - before < 20000 * 50
