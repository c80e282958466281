"""The sensing layer: controllers see only neighbours' relative measurements, in their own frames."""

import math

import numpy as np

from robotsim.config import loads
from robotsim.laws import make_law
from robotsim.geometry import rotate
from robotsim.graph import static_topology
from robotsim.sensing import NeighbourSearch, Sensor

from conftest import world_text

ROBOTS = "".join(f"\n[[robots]]\nposition = [{x}, {y}]\nheading = {h}\n"
                 for x, y, h in [(2, 2, 0.3), (3, 2.5, -1), (2.5, 3.5, 2), (6, 5, 1), (4, 4.5, -2.5)])


def world(graph='kind = "explicit"\nedges = [[0, 1], [1, 2], [2, 0], [3, 4]]', controller='kind = "rendezvous"'):
    text = world_text(robots=ROBOTS, graph=graph, controller=controller,
                      arena="width = 20\nheight = 20\nwalls = false")
    return loads(text, source="w")


def commands(w, poses, *, controller=None):
    sensor = Sensor(sensing_range=math.inf, noise=0.0, safety_range=0.5, graph_radius=w.graph.radius,
                    arena_size=None, obstacles=(), rng=np.random.default_rng(0))
    search = NeighbourSearch(poses[:, :2])
    topology = sensor.topology(search, static_topology(w.graph, w.robots.count, w.seed))
    m = sensor.measure(poses, np.zeros(len(poses)), topology, search, radius=w.robots.radius,
                       max_speed=w.robots.max_speed, max_turn_rate=w.robots.max_turn_rate)
    step = controller or make_law(w, 0.05).step
    return step(m, 0.0)


def poses_of(w):
    return np.column_stack((w.robots.positions, w.robots.headings))


def test_moving_a_non_neighbour_changes_nothing():
    w = world()
    poses = poses_of(w)
    base = commands(w, poses)
    moved = poses.copy()
    moved[3] += [3.0, -2.0, 1.0]  # robot 3 neighbours only robot 4
    after = commands(w, moved)
    np.testing.assert_allclose(after[:3], base[:3])
    assert not np.allclose(after[4], base[4])


def test_translating_and_rotating_the_world_changes_no_command():
    for controller in ('kind = "rendezvous"', 'kind = "leader_follower"\nmode = "heading"\nspeed = 0.2'):
        w = world(controller=controller)
        poses = poses_of(w)
        base = commands(w, poses)
        angle, shift = 0.9, np.array([4.0, -1.5])
        moved = poses.copy()
        moved[:, :2] = rotate(poses[:, :2], angle) + shift
        moved[:, 2] = poses[:, 2] + angle
        after = commands(w, moved)
        # the leader tracks a world-fixed reference with its own pose (the stated exception): skip it there
        followers = slice(1, None) if "leader" in controller else slice(None)
        np.testing.assert_allclose(after[followers], base[followers], atol=1e-12)


def test_controllers_are_handed_measurements_only():
    seen = []

    def spy(m, t):
        seen.append(m)
        return np.zeros((m.count, 2))

    w = world()
    commands(w, poses_of(w), controller=spy)
    m = seen[0]
    fields = set(vars(m))
    assert not any(name in fields for name in ("positions", "poses", "world", "space"))
    assert m.leader_pose is None  # only a leader with a reference gets its own pose


def test_range_limits_measurements_and_noise_is_seeded():
    w = world(graph='kind = "complete"')
    poses = poses_of(w)
    sensor = Sensor(sensing_range=1.5, noise=0.01, safety_range=0.5, graph_radius=None, arena_size=None,
                    obstacles=(), rng=np.random.default_rng(5))
    search = NeighbourSearch(poses[:, :2])
    top = static_topology(w.graph, 5, 0)
    m = sensor.measure(poses, np.zeros(5), top, search, radius=w.robots.radius, max_speed=w.robots.max_speed,
                       max_turn_rate=w.robots.max_turn_rate)
    true = np.hypot(*(poses[m.sender, :2] - poses[m.receiver, :2]).T)
    assert np.all(true <= 1.5) and 0 < m.edge_count < 20
    measured = np.hypot(m.relative_position[:, 0], m.relative_position[:, 1])
    assert 0 < np.max(np.abs(measured - true)) < 0.05
    sensor2 = Sensor(sensing_range=1.5, noise=0.01, safety_range=0.5, graph_radius=None, arena_size=None,
                     obstacles=(), rng=np.random.default_rng(5))
    m2 = sensor2.measure(poses, np.zeros(5), top, search, radius=w.robots.radius, max_speed=w.robots.max_speed,
                         max_turn_rate=w.robots.max_turn_rate)
    np.testing.assert_array_equal(m.relative_position, m2.relative_position)


def test_proximity_graph_switches_with_positions():
    w = world(graph='kind = "proximity"\nradius = 1.5')
    sensor = Sensor(sensing_range=math.inf, noise=0.0, safety_range=0.5, graph_radius=1.5, arena_size=None,
                    obstacles=(), rng=np.random.default_rng(0))
    poses = poses_of(w)
    top = sensor.topology(NeighbourSearch(poses[:, :2]), None)
    poses[3, :2] = poses[4, :2] + [1.0, 0.0]
    top2 = sensor.topology(NeighbourSearch(poses[:, :2]), None)
    assert top2.edge_count == top.edge_count + 1


def test_measurements_are_each_pair_in_the_receivers_frame():
    """Every graph, proximity and wall measurement against a direct computation from the true poses:
    offsets turned by minus the receiver's heading, headings wrapped differences (both derived on first use
    from unit complex numbers)."""
    w = world()
    poses = poses_of(w)
    sensor = Sensor(sensing_range=math.inf, noise=0.0, safety_range=1.6, graph_radius=None, arena_size=(6.5, 5.0),
                    obstacles=((4.0, 2.0, 0.5),), rng=np.random.default_rng(0))
    search = NeighbourSearch(poses[:, :2])
    topology = sensor.topology(search, static_topology(w.graph, w.robots.count, w.seed))
    m = sensor.measure(poses, np.zeros(len(poses)), topology, search, radius=w.robots.radius,
                       max_speed=w.robots.max_speed, max_turn_rate=w.robots.max_turn_rate)
    h = poses[:, 2]

    def expect(receiver, world_offset):
        return np.stack([rotate(o, -h[i]) for i, o in zip(receiver, world_offset)]).reshape(-1, 2)

    i, j = m.receiver, m.sender
    assert len(i) == 8
    np.testing.assert_allclose(m.relative_position, expect(i, poses[j, :2] - poses[i, :2]), atol=1e-12)
    wrapped = (h[j] - h[i] + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(m.relative_heading, wrapped, atol=1e-12)
    np.testing.assert_allclose(m.relative_heading_cs, (np.cos(wrapped), np.sin(wrapped)), atol=1e-12)
    i, j = m.near_receiver, search.neighbours(1.6)[1]
    assert len(i) == 6  # robots 0, 1, 2 see each other within 1.6 m
    np.testing.assert_allclose(m.near_relative_position, expect(i, poses[j, :2] - poses[i, :2]), atol=1e-12)
    np.testing.assert_allclose(m.near_relative_heading, (h[j] - h[i] + math.pi) % (2 * math.pi) - math.pi,
                               atol=1e-12)
    # walls at x = 0, y = 0, x = 6.5, y = 5 and the obstacle's surface, within 1.6 m of each robot
    walls = sorted((int(k), *np.round(rotate(o, h[k]), 9)) for k, o in zip(m.wall_receiver, m.wall_relative_position))
    expected = []
    for k, (x, y) in enumerate(poses[:, :2]):
        for gap, offset in ((x, (-x, 0.0)), (6.5 - x, (6.5 - x, 0.0)), (y, (0.0, -y)), (5.0 - y, (0.0, 5.0 - y))):
            if gap < 1.6:
                expected.append((k, *np.round(offset, 9)))
        centre = np.array([4.0, 2.0]) - (x, y)
        dist = np.hypot(*centre)
        if dist - 0.5 < 1.6:
            expected.append((k, *np.round(centre * (dist - 0.5) / dist, 9)))
    assert walls == sorted(expected) and len(walls) >= 5
