"""Collision-free rendezvous: the barrier filter, its guarantee and a seeded randomized physics campaign."""

import dataclasses
import math

import numpy as np
import pytest

import robotsim
from robotsim.config import from_dict, loads
from robotsim.geometry import hex_packing_radius, rotate
from robotsim.graph import analyze, static_topology
from robotsim.safety import SafetyFilter, barrier_distance, barrier_reach, safety_range_warning
from robotsim.sensing import NeighbourSearch, Sensor

from conftest import WORLDS, world_text

GRAPHS = ("random", "ring", "path", "star", "complete", "proximity")
STARTS = ("random", "crowded", "ring")


# --------------------------------------------------------------------------- the seeded world generator


def campaign_world(seed: int, max_robots: int = 60, *, safety: bool = True, duration: float = 30.0,
                   control_dt: float | None = None) -> dict:
    """A random rendezvous world (the dict a TOML file parses to), the same for the same seed.

    N in [2, max_robots]; graph kind, start kind (random spread, crowded grid, head-on ring) cycle with the
    seed; random radii (0.06 to 0.14 m), headings and, for random graphs, edge probability (resampled until
    connected).
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xCA4]))
    graph = GRAPHS[seed % len(GRAPHS)]
    if graph in ("path", "ring"):  # lambda_2 ~ 1 / N^2: 60 robots on a path agree only after minutes
        max_robots = min(max_robots, 20)
    n = int(rng.integers(2, max_robots + 1))
    start = STARTS[(seed // len(GRAPHS)) % len(STARTS)]
    radius = rng.uniform(0.06, 0.14, n)
    rmax = float(radius.max())
    if start == "ring":  # everyone on a circle, heading at its centre: head-on through the middle
        ring = max(1.0, 1.3 * n * 2 * rmax / (2 * math.pi))
        angles = 2 * math.pi * np.arange(n) / n + rng.uniform(0, 2 * math.pi)
        size = 2 * ring + 2.0
        positions = size / 2 + ring * np.column_stack((np.cos(angles), np.sin(angles)))
        headings = angles + math.pi + rng.normal(0, 0.05, n)
    else:  # a jittered grid, crowded (gaps of a tenth of a radius) or spread out
        spacing = 2.2 * rmax if start == "crowded" else rng.uniform(3.0, 6.0) * rmax
        cols = math.ceil(math.sqrt(n))
        side = spacing * cols
        size = max(3.0, side + 2.0)
        cells = rng.permutation(cols * cols)[:n]
        grid = np.column_stack((cells % cols, cells // cols)) * spacing
        jitter = rng.uniform(-1, 1, (n, 2)) * max(0.0, (spacing - 2 * rmax) / 2 - 0.005)
        positions = (size - side) / 2 + spacing / 2 + grid + jitter
        headings = rng.uniform(-math.pi, math.pi, n)
    table: dict = {"kind": graph}
    if graph == "proximity":
        table["radius"] = float(1.5 * size)  # connected at the start, and it only gains edges as robots gather
    world = {
        "name": f"campaign {seed}", "seed": seed,
        "sim": {"dt": 0.01, "duration": duration,
                "control_dt": float(control_dt if control_dt is not None else rng.choice([0.01, 0.02, 0.05]))},
        "arena": {"width": float(size), "height": float(size)},
        "robot": {"max_speed": 0.5, "max_turn_rate": 4.0},
        "robots": [{"position": [float(x), float(y)], "heading": float(h), "radius": float(r)}
                   for (x, y), h, r in zip(positions, headings, radius)],
        "graph": table,
        "controller": {"kind": "rendezvous", "gain": 1.0},
        "safety": {"enabled": safety},
    }
    if graph == "random":
        for attempt in range(100):
            world["seed"] = seed + 1000 * attempt  # the graph is drawn from the world's seed
            table["p"] = float(rng.uniform(0.15, 0.5))
            w = from_dict(world, source="campaign")
            if analyze(static_topology(w.graph, w.robots.count, w.seed)).connected:
                break
    # A gain that makes the slowest consensus mode decay within ~3 s (the law's speed, not the filter's;
    # the estimates cap each edge's gain where their Euler step at control_dt would not be stable).
    w = from_dict(world, source="campaign")
    topology = static_topology(w.graph, w.robots.count, w.seed)
    if topology is not None:
        connectivity = analyze(topology).algebraic_connectivity or 1.0
        world["controller"]["gain"] = float(np.clip(0.3 / max(connectivity, 1e-9), 1.0, 10.0))
    return world


def check_rendezvous(sim: robotsim.Simulation, summary: dict) -> None:
    """Zero contacts, positive clearance, a compact cluster around the predicted point (the centroid
    within half a packing radius of it) with a robot in its middle (no hollow ring)."""
    name = summary["world"]
    assert summary["robot_contacts"] == 0, name
    assert summary["min_clearance"] >= 0.0, name
    assert summary["cluster_ratio"] <= 1.5, (name, summary["cluster_ratio"])
    packing = hex_packing_radius(sim.count, float(sim.radius.mean()) + sim.world.safety.margin / 2)
    offset = np.hypot(*(np.array(summary["final_centroid"]) - np.array(summary["predicted_consensus"])))
    assert offset <= 0.5 * packing, (name, offset, packing)
    # no hole in the middle: a jammed hollow ring can pass the spread test, but its centre is empty
    final = np.array(summary["final_positions"])
    hole = np.hypot(*(final - final.mean(axis=0)).T).min()
    contact = 2 * float(sim.radius.max()) + sim.world.safety.margin
    assert hole <= contact, (name, hole, contact)


def run_world(world: dict) -> tuple[robotsim.Simulation, dict]:
    sim = robotsim.Simulation(from_dict(world, source=world["name"]), record=False)
    return sim, sim.run().summary


# --------------------------------------------------------------------------- the campaign


@pytest.mark.parametrize("seed", range(60))
def test_campaign_small_fast(seed):
    """60 seeded worlds, N = 2 to 12, every graph and start kind, control at the paper's 0.05 s."""
    world = campaign_world(seed, 12, duration=20.0, control_dt=0.05)
    sim, summary = run_world(world)
    check_rendezvous(sim, summary)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(100, 160))
def test_campaign_up_to_sixty_robots(seed):
    """60 more seeded worlds, N = 2 to 60, control_dt 0.01 / 0.02 / 0.05 s."""
    world = campaign_world(seed, 60, duration=30.0)
    sim, summary = run_world(world)
    check_rendezvous(sim, summary)


def test_the_generator_is_seeded_and_varied():
    assert campaign_world(7) == campaign_world(7)
    worlds = [from_dict(campaign_world(seed), source="g") for seed in range(18)]
    assert {w.graph.kind for w in worlds} == set(GRAPHS)
    counts = [w.robots.count for w in worlds]
    assert min(counts) < 15 and max(counts) > 40
    assert len({float(r) for w in worlds for r in w.robots.radius}) > 100


def test_safety_off_in_the_same_crowded_world_does_collide():
    """The campaign's assertions can fail: without the filter the same crowded worlds touch."""
    contacts = 0
    for seed in (6, 7, 8):  # crowded starts
        world = campaign_world(seed, 20, safety=False, duration=10.0, control_dt=0.05)
        _, summary = run_world(world)
        contacts += summary["robot_contacts"]
        assert summary["min_clearance"] < 0.0
    assert contacts > 0


def test_same_seed_same_trajectory():
    world = campaign_world(8, 12, duration=4.0, control_dt=0.02)
    a, _ = run_world(world)
    b, _ = run_world(world)
    np.testing.assert_array_equal(a.poses, b.poses)


def test_alike_robots_get_the_half_planes_of_the_per_pair_arithmetic():
    """With one radius and one max_speed the filter works out the barrier distance once, not per pair: its
    half-planes are those of the same measurements with one robot that senses nobody made faster (which no
    pair reads, but which makes the robots unlike, so the filter takes every pair's own numbers)."""
    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "crowd_rendezvous.toml"))
    for _ in range(30):
        sim.step()
    sim.sensor.declare(SafetyFilter.reports, "test")  # the fields the filter reads of unlike robots
    m = sim.measure()
    alone = np.setdiff1d(np.arange(m.count), np.concatenate((m.near_receiver, m.wall_receiver)))
    assert alone.size and len(np.unique(m.max_speed)) == 1 and len(np.unique(m.radius)) == 1
    faster = m.max_speed.copy()
    faster[alone[0]] *= 2
    alike = sim.safety.constraints(m)
    unlike = SafetyFilter(sim.world, sim.lookahead).constraints(dataclasses.replace(m, max_speed=faster))
    assert len(alike[0]) > 20 and np.any(alike[2] < 0.5)  # crowded: many barriers, some close to binding
    for a, b in zip(alike, unlike, strict=True):
        np.testing.assert_array_equal(a, b)


def test_robots_of_two_sizes_keep_each_pairs_own_barrier_distance():
    """Robots of two radii: each robot-robot half-plane's bound is that pair's barrier,
    s gamma (|z|^2 - D^2) / 2 with D = barrier_distance(r_i + r_j) (even shares: one max_speed)."""
    text = world_text(robots="".join(f"\n[[robots]]\nposition = [{1 + 0.5 * k}, 1.0]\nradius = {0.1 + 0.04 * (k // 2)}\n"
                                     for k in range(4)), graph='kind = "complete"')
    sim = robotsim.Simulation(loads(text, source="w"))
    m, f = sim.measure(), sim.safety
    rows, normals, bounds = f.constraints(m)
    checked = set()
    for row, z, b in zip(rows, normals, bounds, strict=True):
        match = np.flatnonzero((m.near_receiver == row) & np.all(m.near_relative_position == z, axis=1))
        if match.size:
            p = int(match[0])
            D = float(barrier_distance(m.radius[row] + m.near_radius[p], f.margin, sim.world, f.limits))
            assert b == pytest.approx(0.5 * f.gamma * (z @ z - D * D) / 2, rel=1e-12)
            checked.add(round(D, 9))
    assert len(checked) >= 2  # pairs of both kinds were met
