"""Benchmark: the safety filter's cost per control step beside the physics step, at N robots.

    python tools/bench_safety.py            # N = 100 and 1000
    python tools/bench_safety.py 100 300    # any N

`bench_filter(n)` is the reusable part (tools/bench.py can import it): it builds a crowded rendezvous world
of n robots (random starts at a quarter of the area covered, complete graph off: a proximity graph), runs
it until the crowd has closed in, then times the filter (the exact batched QPs and the deadlock rule) and one
physics step over the same control steps.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from robotsim.config import loads  # noqa: E402
from robotsim.simulation import Simulation  # noqa: E402


def crowd_world(n: int, seed: int = 1) -> str:
    """TOML for n robots of radius 0.1 m, random starts covering a quarter of a square arena, safety on."""
    side = math.sqrt(n * math.pi * 0.1**2 / 0.25)
    size = side + 2.0
    return f"""
name = "bench crowd {n}"
seed = {seed}
[sim]
dt = 0.01
control_dt = 0.05
duration = 60.0
[arena]
width = {size:.3f}
height = {size:.3f}
[robot]
radius = 0.1
max_speed = 0.5
max_turn_rate = 4.0
[[robots]]
count = {n}
placement = {{ kind = "random", region = [1.0, 1.0, {side + 1.0:.3f}, {side + 1.0:.3f}] }}
heading = "random"
[graph]
kind = "proximity"
radius = 1.0
[controller]
kind = "rendezvous"
[safety]
enabled = true
"""


def bench_filter(n: int, *, settle: float = 3.0, steps: int = 20, seed: int = 1) -> dict:
    """Mean cost (ms) of the filter per control step and of one physics step, after `settle` s of motion."""
    sim = Simulation(loads(crowd_world(n, seed), source=f"bench-{n}"), record=False)
    sim.run(settle)
    filter_times, physics_times, control_times = [], [], []
    filt = sim.safety
    original = filt.__call__
    for _ in range(steps):
        m = sim.measure()
        u = sim.law.step(m, sim.time)
        targets = sim.law.targets
        t0 = time.perf_counter()
        original(m, u, targets)
        filter_times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sim.step()
        control_times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sim.physics.step(sim.world.sim.dt)  # one extra physics step on the same state, for scale
        physics_times.append(time.perf_counter() - t0)
        sim.physics.read()
    return {
        "robots": n,
        "filter_ms": 1e3 * float(np.median(filter_times)),
        "physics_step_ms": 1e3 * float(np.median(physics_times)),
        "control_step_ms": 1e3 * float(np.median(control_times)),
        "substeps": sim.world.sim.substeps,
        "blocked_fraction": filt.blocked_fraction,
        "active_fraction": filt.active_fraction,
        "contacts": sim.contacts,
        "min_clearance": sim.min_clearance,
    }


def main(argv: list[str]) -> int:
    sizes = [int(a) for a in argv] or [100, 1000]
    print(f"{'N':>6} {'filter ms':>10} {'physics step ms':>16} {'control step ms':>16} {'active':>7} {'contacts':>8}")
    for n in sizes:
        r = bench_filter(n)
        print(f"{r['robots']:>6} {r['filter_ms']:>10.2f} {r['physics_step_ms']:>16.2f} {r['control_step_ms']:>16.2f} "
              f"{r['active_fraction']:>7.2f} {r['contacts']:>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
