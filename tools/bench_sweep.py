"""Sweep throughput: a plain serial loop in one process against `robotsim sweep` on 1 and 2 Dask workers.

The scenario is the issue's: 200 runs of a 20-robot, 5 s world (random starts, a random graph, the safety
filter on), 10 gains x 20 seeds. For each engine it prints runs/s over the runs themselves (the cluster's
start-up apart, since a real sweep pays it once), the start-up, and the overhead per run beyond the run
itself: (run time x workers - the tasks' own wall time) / runs, i.e. what scheduling, transfer and the
results table cost per run. Targets: >= 1.7x the serial loop's runs/s with 2 workers, <= 20 ms overhead.

    python tools/bench_sweep.py                 # the full benchmark (a few minutes on 2 cores)
    python tools/bench_sweep.py --runs 20       # a quick look
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from robotsim.config import loads
from robotsim.simulation import Simulation
from robotsim.sweep import loads_sweep, run_sweep

WORLD = """
name = "bench_sweep: 20 robots, 5 s"
seed = 1
[sim]
dt = 0.01
duration = {duration}
[arena]
width = 6.0
height = 4.0
[[robots]]
count = {robots}
placement = {{ kind = "random", region = [0.3, 0.3, 5.7, 3.7] }}
heading = "random"
[graph]
kind = "random"
p = 0.3
[controller]
kind = "rendezvous"
gain = 1.0
[safety]
enabled = true
"""


def sweep_text(world_path: Path, runs: int) -> str:
    seeds = max(1, runs // 10)
    points = max(1, runs // seeds)
    return (f'world = "{world_path.as_posix()}"\nseed = 1\nseeds = {seeds}\n'
            f"[[axes]]\nkey = \"controller.gain\"\nrange = {{ start = 0.5, stop = 2.0, num = {points} }}\n")


def serial_loop(sweep) -> float:
    """The baseline: load and run every world in a plain loop in this process; seconds."""
    started = time.perf_counter()
    for run in sweep.runs:
        Simulation(loads(sweep.world_text, source=sweep.world_path, overrides=run.overrides)).run()
    return time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--robots", type=int, default=20)
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument("--workers", default="1,2", help="worker counts to try (comma-separated)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        world_path = Path(folder) / "world.toml"
        world_path.write_text(WORLD.format(robots=args.robots, duration=args.duration))
        sweep = loads_sweep(sweep_text(world_path, args.runs), source=str(Path(folder) / "bench.toml"))
        runs = len(sweep.runs)
        print(f"{runs} runs of a {args.robots}-robot, {args.duration:g} s world; {os.cpu_count()} cores\n")
        print("| engine | runs/s | vs serial | start-up s | run s | task s per run | overhead ms per run |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        serial = serial_loop(sweep)
        serial_rate = runs / serial
        print(f"| serial loop, one process | {serial_rate:.2f} | 1.00 | - | {serial:.1f} | {serial / runs:.3f} | - |",
              flush=True)
        for workers in (int(w) for w in args.workers.split(",")):
            out = Path(folder) / f"w{workers}"
            outcome = run_sweep(sweep, out, workers=workers, dashboard=False, progress=False)
            assert outcome.ok == runs, f"{outcome.failed} runs failed"
            rate = runs / outcome.run_seconds
            overhead = (outcome.run_seconds * workers - outcome.task_seconds) / runs
            print(f"| dask, {workers} worker{'s' if workers > 1 else ''} | {rate:.2f} | {rate / serial_rate:.2f} | "
                  f"{outcome.startup_seconds:.1f} | {outcome.run_seconds:.1f} | {outcome.task_seconds / runs:.3f} | "
                  f"{overhead * 1e3:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
