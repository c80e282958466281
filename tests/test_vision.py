"""Cameras (robotsim.vision): field of view with bodies, line of sight past bodies and obstacles, in the sensor."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robotsim.config import loads
from robotsim.simulation import Simulation
from robotsim.vision import Sight, visible

DEG = math.pi / 180


def world(robots: list[tuple[float, float, float, float]], camera: str = "", extra: str = "", seed: int = 3,
          robot_camera: str = "") -> str:
    """A world of one-robot groups (x, y, heading in degrees, radius), a complete graph, all sharing the
    `[robot.camera]` body `camera`; `robot_camera` is the first group's own camera table."""
    text = (f"seed = {seed}\n[sim]\ndt = 0.01\nduration = 1.0\n[arena]\nwidth = 10.0\nheight = 10.0\n"
            f"[graph]\nkind = \"complete\"\n[controller]\nkind = \"rendezvous\"\n{extra}\n"
            f"[robot]\nradius = 0.1\n[robot.camera]\n{camera}\n")
    for k, (x, y, heading, radius) in enumerate(robots):
        text += f"[[robots]]\nposition = [{x}, {y}]\nheading = {heading * DEG}\nradius = {radius}\n"
        if k == 0 and robot_camera:
            text += f"[robots.camera]\n{robot_camera}\n"
    return text


def measured(text: str) -> set[tuple[int, int]]:
    """The (receiver, sender) edges measured in the world's first control step."""
    m = Simulation(loads(text, source="w.toml"), record=False).measure()
    return set(zip(m.receiver.tolist(), m.sender.tolist(), strict=True))


def at(bearing_deg: float, distance: float, origin: tuple[float, float] = (5.0, 5.0)) -> tuple[float, float]:
    return (origin[0] + distance * math.cos(bearing_deg * DEG), origin[1] + distance * math.sin(bearing_deg * DEG))


def test_a_neighbour_behind_the_cone_is_not_measured_and_one_just_inside_is():
    # robot 0 looks along +x with a 90-degree camera; a neighbour of radius 0.1 at 3 m subtends asin(0.1 / 3)
    edge = 45.0 + math.degrees(math.asin(0.1 / 3.0))  # the bearing where its body leaves the cone
    inside, outside, behind = at(edge - 0.2, 3.0), at(edge + 0.2, 3.0, (5.0, 4.0)), at(180.0, 2.0)
    robots = [(5.0, 5.0, 0.0, 0.1), (*inside, 180.0, 0.1), (*outside, 0.0, 0.1), (*behind, 0.0, 0.1)]
    seen = measured(world(robots, robot_camera="fov = 90.0"))
    assert (0, 1) in seen
    assert (0, 3) not in seen  # behind
    # robot 2 is 1 m lower, so from robot 0 it is at a smaller bearing: check it from its own geometry
    bearing2 = math.degrees(math.atan2(outside[1] - 5.0, outside[0] - 5.0))
    distance2 = math.hypot(outside[0] - 5.0, outside[1] - 5.0)
    assert ((0, 2) in seen) == (bearing2 <= 45.0 + math.degrees(math.asin(0.1 / distance2)))
    # the other robots have all-round cameras: they measure everyone
    assert {(1, 0), (1, 2), (1, 3), (2, 0), (3, 0)} <= seen


@pytest.mark.parametrize("offset, expected", [(-0.2, True), (0.2, False)])
def test_the_cone_boundary_is_where_the_body_leaves_it(offset, expected):
    edge = 45.0 + math.degrees(math.asin(0.1 / 3.0))
    robots = [(5.0, 5.0, 0.0, 0.1), (*at(edge + offset, 3.0), 0.0, 0.1)]
    assert ((0, 1) in measured(world(robots, robot_camera="fov = 90.0"))) is expected


def test_a_close_big_robot_with_its_centre_outside_the_cone_but_body_inside_is_seen():
    # bearing 60 degrees, outside a 90-degree cone (half 45); radius 0.3 at 0.7 m subtends 25 degrees
    robots = [(5.0, 5.0, 0.0, 0.1), (*at(60.0, 0.7), 0.0, 0.3), (*at(60.0, 3.0), 0.0, 0.1)]
    seen = measured(world(robots, robot_camera="fov = 90.0"))
    assert (0, 1) in seen  # a centre-only cone test drops it
    assert (0, 2) not in seen  # the same bearing far away: its body is outside


def test_a_neighbour_behind_another_body_is_not_measured_and_one_just_beside_it_is():
    # receiver at (1, 2), blocker of radius 0.1 at (2, 2); a target at (3, 2 + h) is hidden while the centre
    # line passes within 0.1 m of the blocker's centre: h / 2 / sqrt(1 + h^2 / 4) < 0.1, h < 0.2010
    def hidden(h: float) -> bool:
        robots = [(1.0, 2.0, 0.0, 0.1), (2.0, 2.0, 90.0, 0.1), (3.0, 2.0 + h, 180.0, 0.1)]
        sim = Simulation(loads(world(robots, camera="line_of_sight = true"), source="w.toml"), record=False)
        m = sim.measure()
        sight = sim.view.sight
        edges = set(zip(m.receiver.tolist(), m.sender.tolist(), strict=True))
        occluded = set(zip(sight.occluded_receiver.tolist(), sight.occluded_sender.tolist(), strict=True))
        assert set(zip(sight.receiver.tolist(), sight.sender.tolist(), strict=True)) == edges
        assert ((0, 2) in occluded) == ((0, 2) not in edges)
        assert ((0, 2) in edges) == ((2, 0) in edges)  # the line is the same both ways
        assert {(0, 1), (1, 0), (1, 2), (2, 1)} <= edges  # nothing between neighbours
        return (0, 2) not in edges

    assert hidden(0.0)
    assert hidden(0.19)
    assert not hidden(0.205)
    assert not hidden(0.5)


def test_without_line_of_sight_bodies_do_not_block():
    robots = [(1.0, 2.0, 0.0, 0.1), (2.0, 2.0, 90.0, 0.1), (3.0, 2.0, 180.0, 0.1)]
    assert (0, 2) in measured(world(robots, camera="fov = 90.0"))


def test_an_obstacle_blocks_the_line_of_sight():
    robots = [(1.0, 2.0, 0.0, 0.1), (3.0, 2.0, 180.0, 0.1), (1.0, 3.5, 0.0, 0.1)]
    obstacle = "[[obstacles]]\ncenter = [2.0, 2.0]\nradius = 0.3\n"
    seen = measured(world(robots, camera="line_of_sight = true", extra=obstacle))
    assert (0, 1) not in seen and (1, 0) not in seen
    assert {(0, 2), (2, 0), (1, 2), (2, 1)} <= seen
    assert (0, 1) in measured(world(robots, extra=obstacle))  # no line of sight: the obstacle does not hide


def test_a_camera_range_cuts_each_receivers_edges():
    robots = [(1.0, 2.0, 0.0, 0.1), (3.5, 2.0, 180.0, 0.1)]
    seen = measured(world(robots, robot_camera="range = 2.0"))
    assert seen == {(1, 0)}  # robot 0's camera reaches 2 m, robot 1's is unlimited


def test_a_robot_that_sees_no_one_has_no_rows_and_nothing_absolute():
    robots = [(5.0, 5.0, 180.0, 0.1), (7.0, 5.0, 0.0, 0.1), (7.0, 6.0, 90.0, 0.1)]
    sim = Simulation(loads(world(robots, camera="fov = 60.0"), source="w.toml"), record=False)
    m = sim.measure()
    assert 0 not in m.receiver.tolist()  # it looks away from both
    assert m.in_degree[0] == 0
    assert m.leader_pose is None
    assert (m.relative_position.shape[0] == m.receiver.size and m.relative_heading_unit.shape == m.receiver.shape)
    u = sim.law.step(m, 0.0)  # the law runs on the rows it has
    np.testing.assert_array_equal(u[0], [0.0, 0.0])  # rendezvous with no neighbour stays
    # what the others measure is relative: sender minus receiver in the receiver's frame
    poses = sim.poses
    for e in range(m.edge_count):
        i, j = m.receiver[e], m.sender[e]
        c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        dx, dy = poses[j, :2] - poses[i, :2]
        np.testing.assert_allclose(m.relative_position[e], [c * dx + s * dy, -s * dx + c * dy], atol=1e-12)


def crowd(seed: int, delay: str = "") -> str:
    return (f"seed = {seed}\n[sim]\ndt = 0.01\nduration = 1.0\n[arena]\nwidth = 6.0\nheight = 6.0\n"
            f"[sensing]\nnoise = 0.02\ndropout = 0.1\n{delay}\n[graph]\nkind = \"proximity\"\nradius = 2.0\n"
            f"[controller]\nkind = \"rendezvous\"\n[robot.camera]\nfov = 120.0\nline_of_sight = true\n"
            f"[[robots]]\ncount = 30\nplacement = {{ kind = \"random\" }}\nheading = \"random\"\n")


def run_sight(text: str, steps: int = 30) -> tuple[np.ndarray, list[tuple[bytes, bytes, bytes]]]:
    sim = Simulation(loads(text, source="w.toml"), record=False)
    sights = []
    for _ in range(steps):
        sim.step()
        s = sim.view.sight
        sights.append((s.receiver.tobytes(), s.sender.tobytes(), s.occluded_sender.tobytes()))
    return sim.poses.copy(), sights


def test_cameras_are_deterministic_with_the_seed():
    poses_a, sights_a = run_sight(crowd(7))
    poses_b, sights_b = run_sight(crowd(7))
    assert poses_a.tobytes() == poses_b.tobytes() and sights_a == sights_b
    poses_c, _ = run_sight(crowd(8))
    assert poses_c.tobytes() != poses_a.tobytes()
    # a crowd of 30 with 120-degree cameras: some edges are out of the cone and some are hidden
    sim = Simulation(loads(crowd(7), source="w.toml"), record=False)
    sim.step()
    s = sim.view.sight
    graph = sim.topology.receiver.size
    assert 0 < s.edge_count < graph and s.occluded_count > 0


def test_with_a_delay_the_cameras_see_the_delayed_poses():
    text = crowd(7, delay="delay = 0.05")
    sim = Simulation(loads(text, source="w.toml"), record=False)
    for _ in range(10):
        sim.step()
    m = sim.measure()
    assert m.edge_count > 0
    assert sim.view.sight.edge_count == m.edge_count


def reference(positions, headings, radius, receiver, sender, half, los, obstacles):
    """The model by trigonometry, with every robot a possible blocker."""
    in_view, blocked = [], []
    for i, j in zip(receiver, sender, strict=True):
        v = positions[j] - positions[i]
        d = math.hypot(*v)
        bearing = abs(math.remainder(math.atan2(v[1], v[0]) - headings[i], 2 * math.pi))
        widen = math.asin(min(1.0, radius[j] / d))
        inside = half[i] >= math.pi or bearing <= half[i] + widen
        hidden = False
        if inside and los[i]:
            discs = [(positions[k], radius[k]) for k in range(len(positions)) if k not in (i, j)]
            discs += [(o[:2], o[2]) for o in obstacles]
            for centre, r in discs:
                w = centre - positions[i]
                s = min(max(float(w @ v) / (d * d), 0.0), 1.0)
                hidden |= math.hypot(*(w - s * v)) < r
        in_view.append(inside)
        blocked.append(hidden)
    return np.array(in_view, dtype=bool), np.array(blocked, dtype=bool)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(2, 25), st.floats(10.0, 360.0))
def test_visible_matches_the_model_on_random_scenes(seed, n, fov):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(0.0, 4.0, (n, 2))
    headings = rng.uniform(-math.pi, math.pi, n)
    radius = rng.uniform(0.02, 0.3, n)
    receiver, sender = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    keep = (receiver != sender) & (np.hypot(*(positions[sender] - positions[receiver]).T) > radius[sender])
    receiver, sender = receiver[keep], sender[keep]
    half = np.full(n, 0.5 * fov * DEG)
    los = rng.random(n) < 0.7
    obstacles = np.array([[2.0, 2.0, 0.3], [1.0, 3.0, 0.2]])
    in_view, blocked = visible(positions, np.exp(1j * headings), radius, receiver, sender, half, los,
                               obstacles=obstacles)
    want_view, want_blocked = reference(positions, headings, radius, receiver, sender, half, los, obstacles)
    # away from the boundaries (a float's width), the compiled test without trigonometry is the model
    clear = _cone_margin(positions, headings, radius, receiver, sender, half) > 1e-9
    np.testing.assert_array_equal(in_view[clear], want_view[clear])
    both = clear & want_view
    np.testing.assert_array_equal(blocked[both], want_blocked[both])
    assert not blocked[~in_view].any()


def _cone_margin(positions, headings, radius, receiver, sender, half):
    """(E,) how far each edge's bearing is from its cone's edge widened by the sender's body, in rad: near 0
    float rounding may decide either way."""
    v = positions[sender] - positions[receiver]
    d = np.hypot(*v.T)
    return np.abs(np.abs(np.angle(np.exp(1j * (np.arctan2(v[:, 1], v[:, 0]) - headings[receiver]))))
                  - half[receiver] - np.arcsin(np.minimum(1.0, radius[sender] / d)))


def _tangency(positions, radius, receiver, sender, obstacles):
    """(E,) the least |distance from the edge's centre line to a disc - that disc's radius| over every other
    robot and obstacle: how far each edge is from a tangent, where float rounding may decide either way."""
    centres = np.vstack((positions, obstacles[:, :2]))
    radii = np.concatenate((radius, obstacles[:, 2]))
    p = positions[receiver][:, None, :]
    v = (positions[sender] - positions[receiver])[:, None, :]
    w = centres[None, :, :] - p
    s = np.clip(np.sum(w * v, axis=2) / np.sum(v * v, axis=2), 0.0, 1.0)
    gap = np.abs(np.hypot(*np.moveaxis(w - s[..., None] * v, 2, 0)) - radii[None, :])
    own = np.arange(len(centres))[None, :]
    gap[(own == receiver[:, None]) | (own == sender[:, None])] = np.inf
    return gap.min(axis=1, initial=np.inf)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.integers(20, 70), st.floats(0.15, 0.5), st.booleans())
def test_visible_matches_the_model_in_dense_crowds_whatever_the_edge_order(seed, n, spacing, shuffled):
    # a packed crowd (centres `spacing` m apart on average, radii up to 0.15 m: bodies overlap and most lines
    # of sight cross several of them), its proximity edges by receiver as a graph gives them or shuffled
    rng = np.random.default_rng(seed)
    side = spacing * math.sqrt(n)
    positions = rng.uniform(0.0, side, (n, 2))
    headings = rng.uniform(-math.pi, math.pi, n)
    radius = rng.uniform(0.03, 0.15, n)
    receiver, sender = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    distance = np.hypot(*(positions[sender] - positions[receiver]).T)
    keep = (receiver != sender) & (distance > radius[sender]) & (distance < 0.6 * side)
    receiver, sender = receiver[keep], sender[keep]
    if shuffled:
        order = rng.permutation(len(receiver))
        receiver, sender = receiver[order], sender[order]
    half = np.full(n, 0.5 * rng.uniform(60.0, 360.0) * DEG)
    los = rng.random(n) < 0.9
    obstacles = np.array([[0.5 * side, 0.5 * side, 0.2]])
    in_view, blocked = visible(positions, np.exp(1j * headings), radius, receiver, sender, half, los,
                               obstacles=obstacles)
    want_view, want_blocked = reference(positions, headings, radius, receiver, sender, half, los, obstacles)
    clear = (_cone_margin(positions, headings, radius, receiver, sender, half) > 1e-9) \
        & (_tangency(positions, radius, receiver, sender, obstacles) > 1e-9)
    np.testing.assert_array_equal(in_view[clear], want_view[clear])
    both = clear & want_view
    np.testing.assert_array_equal(blocked[both], want_blocked[both])
    assert not blocked[~in_view].any()
    if spacing < 0.3 and len(receiver) > 200 and los.any():
        assert blocked[los[receiver]].mean() > 0.2  # the scene is dense: many edges are hidden


def test_visible_takes_its_blockers_from_a_neighbour_search_that_reaches_far_enough():
    sim = Simulation(loads(crowd(7), source="w.toml"), record=False)
    positions, compass = sim.poses[:, :2], sim.view.compass
    receiver, sender = sim.search.neighbour_pairs(2.0)  # pairs of a radius query, as the collision channel's
    n = sim.count
    half, los = np.full(n, 60 * DEG), np.ones(n, dtype=bool)
    reach = math.hypot(2.0, 0.1)
    with_search = visible(positions, compass, sim.radius, receiver, sender, half, los, search=sim.search,
                          reach=reach)
    grid = visible(positions, compass, sim.radius, receiver, sender, half, los)
    assert sim.search.candidates_within(reach) is not None
    for a, b in zip(with_search, grid, strict=True):
        np.testing.assert_array_equal(a, b)
    assert with_search[1].any()


def test_sight_of_a_world_without_cameras_is_every_measured_edge_and_nothing_hidden():
    robots = [(1.0, 2.0, 0.0, 0.1), (2.0, 2.0, 90.0, 0.1), (3.0, 2.0, 180.0, 0.1)]
    text = world(robots)
    w = loads(text, source="w.toml")
    assert not w.has_camera and not w.per_robot_camera
    sim = Simulation(w, record=False)
    m = sim.measure()
    assert isinstance(sim.view.sight, Sight)
    assert sim.view.sight.edge_count == m.edge_count == 6 and sim.view.sight.occluded_count == 0


def test_a_robot_added_live_has_the_camera_of_its_nearest_follower():
    robots = [(1.0, 2.0, 0.0, 0.1), (5.0, 2.0, 180.0, 0.1)]
    sim = Simulation(loads(world(robots, camera="fov = 60.0"), source="w.toml"), record=False)
    index = sim.add_robot((2.9, 2.0), heading=math.pi / 2)  # looking up, away from both
    assert sim.robots.fov[index] == pytest.approx(60 * DEG)
    sim.step()
    # on a fixed graph it is linked with its nearest robot both ways: robot 0 sees it, it does not see robot 0
    seen = set(zip(sim.view.sight.receiver.tolist(), sim.view.sight.sender.tolist(), strict=True))
    assert (0, index) in seen and (index, 0) not in seen


def test_the_bench_row_times_cameras_against_the_same_world_without():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "tools" / "bench.py"
    spec = importlib.util.spec_from_file_location("bench_for_cameras", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    row = bench.bench_cameras(40, steps=4, warmup=2, rounds=2)
    assert row["steps"] == 4 and len(row["round_ratios"]) == 2 and row["ratio"] > 0
    assert 0 < row["seen_edges"] < row["graph_edges"]  # the cameras see fewer edges than the graph has
    results = {"machine": bench.machine(), "robots": [], "video": [], "cameras": [dict(row, robots=1000)]}
    assert any("field of view and line of sight" in name for name, _, _ in bench.check_targets(results))
    assert "with cameras" in bench.markdown(results)
