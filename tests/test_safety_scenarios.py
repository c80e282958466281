"""The safety filter in the hard cases the guarantee is about, and its locality (measurements only)."""

import math

import numpy as np
import pytest

import robotsim
from robotsim.config import loads
from robotsim.safety import SafetyFilter
from robotsim.simulation import Simulation

from conftest import world_text


def robots_toml(rows) -> str:
    """[[robots]] tables from (x, y, heading[, extra TOML]) rows."""
    out = ""
    for row in rows:
        x, y, h = row[:3]
        out += f"\n[[robots]]\nposition = [{x}, {y}]\nheading = {h}\n"
        if len(row) > 3:
            out += row[3] + "\n"
    return out


def run(text: str, duration: float | None = None):
    world = loads(text, source="scenario")
    sim = Simulation(world, record=False)
    summary = sim.run(duration).summary if duration else sim.run().summary
    return sim, summary


def safe(summary) -> None:
    assert summary["robot_contacts"] == 0
    assert summary["wall_contacts"] == 0
    assert summary["min_clearance"] >= 0.0


def safe_rendezvous(rows, *, duration: float, arena: str, gain: float, extra: str = ""):
    """Run a rendezvous of `rows` with the filter on (margin 5 cm) and check that nothing touched."""
    text = world_text(
        sim=f"dt = 0.01\nduration = {duration}",
        arena=arena,
        controller=f'kind = "rendezvous"\ngain = {gain}',
        safety="enabled = true\nmargin = 0.05",
        robots=robots_toml(rows)) + extra
    sim, summary = run(text)
    safe(summary)
    return sim, summary


def head_on_text(safety: str, duration: float) -> str:
    """Two robots of radius 0.15 m aimed at each other down one line, 6 m apart, saturated at 1 m/s."""
    return world_text(
        sim=f"dt = 0.01\nduration = {duration}",
        arena="width = 8.0\nheight = 3.0",
        robot="radius = 0.15\nmax_speed = 1.0\nmax_turn_rate = 4.0",
        controller='kind = "rendezvous"\ngain = 20.0',
        safety=safety,
        robots=robots_toml([(1.0, 1.5, 0.0), (7.0, 1.5, math.pi)]))


def test_two_robots_head_on_at_full_speed_never_touch():
    """Two robots aimed at each other down one line, the law saturated at max_speed (1 m/s) from the start."""
    sim, summary = run(head_on_text("enabled = true\nmargin = 0.05", duration=12.0))
    safe(summary)
    assert summary["converged"]
    gap = np.hypot(*np.subtract(*summary["final_positions"]))
    assert 0.30 <= gap <= 0.30 + 0.05 + 0.1  # they meet, one contact distance plus the margin apart
    assert summary["final_centroid"][0] == pytest.approx(4.0, abs=0.1)


def test_safety_off_head_on_does_touch():
    """The same two robots with the filter off drive into each other (the previous test can fail)."""
    _, summary = run(head_on_text("enabled = false", duration=8.0))
    assert summary["robot_contacts"] >= 1
    assert summary["min_clearance"] < 0.0


def test_robots_started_within_contact_range():
    """A 4 x 4 block whose gaps (5 mm) are a tenth of the margin: already inside every barrier."""
    rows = [(1.0 + 0.205 * c, 1.0 + 0.205 * r, 0.3 * (r * 4 + c)) for r in range(4) for c in range(4)]
    _, summary = safe_rendezvous(rows, duration=6.0, arena="width = 4.0\nheight = 4.0", gain=2.0)
    assert summary["min_clearance"] >= 0.004  # no gap closed further than it started


def test_walls_close_by():
    """Robots in the corners, nose to the wall, meeting in a narrow corridor: no wall or robot contact."""
    rows = [(0.13, 0.13, -2.4), (3.87, 0.13, -0.8), (0.13, 0.57, 2.4), (3.87, 0.57, 0.8), (2.0, 0.35, -math.pi / 2)]
    _, summary = safe_rendezvous(rows, duration=15.0, arena="width = 4.0\nheight = 0.7\nwalls = true", gain=3.0)
    assert summary["final_spread"] < 1.0  # they still gathered in the corridor


def test_obstacle_in_the_way():
    """A static disc obstacle on the line between two robots: they meet without touching it."""
    safe_rendezvous([(1.0, 1.5, 0.0), (5.0, 1.52, math.pi)], duration=15.0, arena="width = 6.0\nheight = 3.0",
                    gain=3.0, extra="\n[[obstacles]]\ncenter = [2.0, 1.5]\nradius = 0.3\n")


def test_a_robot_that_cannot_move_is_avoided():
    """Robot 2 (max_speed 0) sits on the straight line between robots 0 and 1, which meet through it."""
    rows = [(1.0, 1.5, 0.0), (5.0, 1.5, math.pi), (3.0, 1.5, math.pi / 2, "max_speed = 0.0")]
    sim, summary = safe_rendezvous(rows, duration=20.0, arena="width = 6.0\nheight = 3.0", gain=3.0)
    final = np.array(summary["final_positions"])
    assert np.allclose(final[2], (3.0, 1.5), atol=1e-3)  # it was never pushed
    assert np.hypot(*(final[0] - final[2])) < 0.6 and np.hypot(*(final[1] - final[2])) < 0.6  # the others came


# --------------------------------------------------------------------------- locality


def crowd_sim(transform=None) -> Simulation:
    """Twelve robots crowded in a ring (proximity constraints active), optionally moved by a rigid motion."""
    rng = np.random.default_rng(5)
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    points = np.column_stack((np.cos(angles), np.sin(angles))) * 0.45 + rng.normal(0, 0.005, (12, 2))
    headings = rng.uniform(-np.pi, np.pi, 12)
    if transform is not None:
        angle, shift = transform
        c, s = math.cos(angle), math.sin(angle)
        points = points @ np.array([[c, s], [-s, c]]) + shift
        headings = headings + angle
    else:
        points = points + (5.0, 5.0)
    rows = [(float(x), float(y), float(h)) for (x, y), h in zip(points, headings)]
    text = world_text(
        arena="width = 20.0\nheight = 20.0\nwalls = false",
        controller='kind = "rendezvous"\ngain = 2.0',
        safety="enabled = true\nmargin = 0.05",
        robots=robots_toml(rows))
    return Simulation(loads(text, source="locality"), record=False)


def filtered(sim: Simulation) -> np.ndarray:
    m = sim.measure()
    nominal = np.asarray(sim.law.step(m, sim.time), dtype=float)
    return SafetyFilter(sim.world, sim.lookahead)(m, nominal, sim.law.targets), nominal


def test_filter_sees_only_relative_measurements():
    """The filtered commands are body-frame: a rigid motion of the whole world changes none of them."""
    base, nominal = filtered(crowd_sim())
    assert np.any(np.abs(base - nominal) > 1e-6)  # the filter is active here, so the check means something
    for transform in ((0.0, (9.0, 12.0)), (1.1, (10.0, 3.0)), (-2.5, (14.0, 14.0))):
        moved, _ = filtered(crowd_sim(transform))
        np.testing.assert_allclose(moved, base, atol=1e-9)


def test_filter_is_handed_no_absolute_state():
    """The filter's only inputs are Measurements (relative, body frame) and commands; it holds no Simulation."""
    sim = crowd_sim()
    m = sim.measure()
    absolute = [name for name, value in vars(m).items()
                if isinstance(value, np.ndarray) and value.ndim == 2 and value.shape == (sim.count, 3)
                and np.allclose(value, sim.poses)]
    assert not absolute
    f = SafetyFilter(sim.world, sim.lookahead)
    assert not any(isinstance(v, Simulation) for v in vars(f).values())


@pytest.mark.parametrize("name", ["head_on_ring.toml", "crowd_rendezvous.toml"])
def test_shipped_safety_worlds_pack_without_touching(worlds_dir, name):
    """The two safety showcases: everyone through the middle at once, and a random crowd of 60."""
    sim = robotsim.Simulation(robotsim.load_world(worlds_dir / name), record=False)
    summary = sim.run().summary
    safe(summary)
    assert summary["converged"], summary["final_spread"]
    assert summary["cluster_ratio"] <= 1.5
    final = np.array(summary["final_positions"])
    hole = np.hypot(*(final - final.mean(axis=0)).T).min()
    assert hole <= 2 * float(sim.radius.max()) + sim.world.safety.margin  # packed, not a jammed hollow ring


def test_min_clearance_is_the_smallest_gap_over_the_run():
    """The summary's min_clearance against a brute-force gap after every physics step (control_dt = dt)."""
    from scipy.spatial.distance import pdist

    rows = [(1.0, 1.0, 0.0), (5.0, 1.2, math.pi), (3.0, 2.6, -1.5), (0.6, 2.5, -0.5), (5.4, 2.7, 3.5)]
    text = world_text(
        sim="dt = 0.01\nduration = 10.0",
        arena="width = 6.0\nheight = 3.0",
        controller='kind = "rendezvous"\ngain = 3.0',
        safety="enabled = true\nmargin = 0.05",
        robots=robots_toml(rows))
    sim = Simulation(loads(text, source="gaps"), record=False)
    smallest = math.inf
    for _ in range(1000):
        sim.step()
        smallest = min(smallest, float(np.min(pdist(sim.poses[:, :2]) - 0.2)))  # radius 0.1 each
    assert smallest < 0.1  # they came close (so the check is not about far-apart robots)
    assert sim.min_clearance == pytest.approx(smallest, abs=1e-9)
