"""Sweep throughput: a plain serial loop in one process against `robotsim sweep` on 1 and 2 Dask workers.

The scenario (docs/sweep.md, Throughput): 200 runs of a 20-robot, 5 s world (random starts, a random graph,
the safety filter on), 10 gains x 20 seeds. Every engine runs the same task function as a sweep's worker
(`robotsim.sweep.run_task`: the world parsed from its text, run, summarised). Engines:

- the serial loop: every run in this process, one after the other;
- two plain processes (the machine's own ceiling for two of anything): the runs split over two fresh
  processes with no Dask at all, so its ratio to the serial loop says what two cores give this workload;
- `run_sweep` on a LocalCluster of 1 and of 2 worker processes.

On a machine whose speed drifts minute to minute the engines run in rounds (`--rounds`), two plain
processes then the sweeps, with the serial loop run before every round and once more after the last: each
engine's ratio is taken against the serial loops just before and just after it (their geometric mean), and
the median over rounds is quoted. runs/s count from the moment the engine is ready (a cluster's start-up is listed apart: a real sweep
pays it once); the overhead per run is (run time x workers - the tasks' own wall time) / runs, i.e. what
scheduling, transfer and the results table cost per run. Targets: >= 1.7x the serial loop's runs/s with 2
workers, <= 20 ms overhead per run.

    python tools/bench_sweep.py                 # the full benchmark (about ten minutes on 2 cores)
    python tools/bench_sweep.py --runs 20 --rounds 1     # a quick look
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from robotsim.sweep import loads_sweep, run_sweep, run_task  # noqa: E402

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


def tasks_of(sweep) -> list[dict]:
    """The sweep's runs as the plain-data tasks its workers receive."""
    return [{"index": run.index, "world_text": sweep.world_text, "source": sweep.world_path,
             "overrides": run.overrides, "logs": False} for run in sweep.runs]


def run_tasks(tasks: list[dict]) -> float:
    """Run tasks one after the other in this process; the seconds they took."""
    started = time.perf_counter()
    for task in tasks:
        row = run_task(task)
        assert row["status"] == "ok", row["error"]
    return time.perf_counter() - started


def two_processes(tasks: list[dict]) -> tuple[float, float]:
    """The runs split over two fresh processes (started and warmed up first): (run seconds, task seconds)."""
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        for warm in [pool.submit(run_task, tasks[0]) for _ in range(2)]:  # imports and kernels, as a worker's
            warm.result()                                                    # warm-up before its first task
        started = time.perf_counter()
        parts = [pool.submit(run_tasks, tasks[k::2]) for k in range(2)]
        seconds = [part.result() for part in parts]
        return time.perf_counter() - started, sum(seconds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--robots", type=int, default=20)
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument("--workers", default="1,2", help="worker counts to try (comma-separated)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of every engine, in turn")
    args = parser.parse_args(argv)
    worker_counts = [int(w) for w in args.workers.split(",") if w]
    with tempfile.TemporaryDirectory() as folder:
        world_path = Path(folder) / "world.toml"
        world_path.write_text(WORLD.format(robots=args.robots, duration=args.duration))
        sweep = loads_sweep(sweep_text(world_path, args.runs), source=str(Path(folder) / "bench.toml"))
        tasks = tasks_of(sweep)
        runs = len(tasks)
        run_task(tasks[0])  # this process's own warm-up (imports, kernels), as the others get theirs
        print(f"{runs} runs of a {args.robots}-robot, {args.duration:g} s world; {os.cpu_count()} cores; "
              f"{args.rounds} round(s)\n")
        print("| round | engine | runs/s | vs serial | start-up s | run s | task s per run | overhead ms per run |")
        print("|---:|---|---:|---:|---:|---:|---:|---:|")
        ratios: dict[str, list[float]] = {}
        overheads: dict[str, list[float]] = {}
        # A round's engines are compared with the serial loop run just before them and the one run just after
        # (the next round's, or a last one): the geometric mean of the two brackets the machine's drift.
        serial = run_tasks(tasks)
        for round_ in range(1, args.rounds + 1):
            print(f"| {round_} | serial loop, one process | {runs / serial:.2f} | 1.00 | - | {serial:.1f} | "
                  f"{serial / runs:.3f} | - |", flush=True)
            rows: list[tuple[str, float, str, float, float, str]] = []
            seconds, task_seconds = two_processes(tasks)
            rows.append(("two plain processes", runs / seconds, "-", seconds, task_seconds / runs, "-"))
            for workers in worker_counts:
                name = f"dask, {workers} worker{'s' if workers > 1 else ''}"
                out = Path(folder) / f"r{round_}w{workers}"
                outcome = run_sweep(sweep, out, workers=workers, dashboard=False, progress=False)
                assert outcome.ok == runs, f"{outcome.failed} runs failed"
                overhead = (outcome.run_seconds * workers - outcome.task_seconds) / runs
                overheads.setdefault(name, []).append(overhead)
                rows.append((name, runs / outcome.run_seconds, f"{outcome.startup_seconds:.1f}", outcome.run_seconds,
                             outcome.task_seconds / runs, f"{overhead * 1e3:.1f}"))
            after = run_tasks(tasks)
            serial_rate = runs / math.sqrt(serial * after)
            for name, rate, startup, seconds, per_run, overhead_ms in rows:
                ratios.setdefault(name, []).append(rate / serial_rate)
                label = "two plain processes, no Dask" if name == "two plain processes" else name
                print(f"| {round_} | {label} | {rate:.2f} | {rate / serial_rate:.2f} | {startup} | {seconds:.1f} | "
                      f"{per_run:.3f} | {overhead_ms} |", flush=True)
            serial = after
        print(f"| end | serial loop, one process | {runs / serial:.2f} | 1.00 | - | {serial:.1f} | "
              f"{serial / runs:.3f} | - |", flush=True)
        print("\nMedian over rounds, each ratio taken within its round:\n")
        print("| engine | runs/s vs serial | vs two plain processes | overhead ms per run |")
        print("|---|---:|---:|---:|")
        ceiling = ratios["two plain processes"]
        for name, values in ratios.items():
            against = [v / c for v, c in zip(values, ceiling, strict=True)]
            overhead = f"{statistics.median(overheads[name]) * 1e3:.1f}" if name in overheads else "-"
            print(f"| {name} | {statistics.median(values):.2f} | {statistics.median(against):.2f} | {overhead} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
