"""Soak run: one long simulation, watching resident memory and speed for leaks and slow-downs.

    python tools/soak.py                       # one simulated hour, N = 1000, [record] every = 100
    python tools/soak.py --duration 120 --robots 50 --every 10    # a short look

It builds a swarm world (proximity graph, safety on, random start at the benchmark's density), runs it for
`--duration` simulated seconds, and every `--window` simulated seconds prints the resident set size (RSS, from
/proc/self/status) and the control steps per second in that window, twice: per second of this process's CPU
time (time.process_time) and per second of wall time. The run passes when, after the first window (imports,
allocation, the first neighbour lists), RSS grows by at most `--max-growth` bytes and no window is more than
`--max-slowdown` times slower than the median window in CPU time. Speed is judged on CPU time because on a
shared machine wall time measures the neighbours (a window in which the scheduler gave this process half a
core looks twice as slow, with nothing in the simulation slower); the wall figures are shown beside it, so a
quiet machine's run can still be read in wall time. The exit status is 0 on a pass, 1 on a fail; `--json
FILE` keeps every window's figures.

The recorder's arrays are allocated (and filled with NaN, so touched) before the first step, which is why a
flat RSS is the expected result: anything that grows per step is a leak. This tool is never run by the test
suite except as a tiny smoke run (tests/test_soak.py).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from robotsim.config import loads  # noqa: E402
from robotsim.simulation import Simulation  # noqa: E402

WORLD = """
name = "soak: {robots} robots for {duration:g} s"
seed = {seed}
[sim]
dt = 0.01
control_dt = 0.01
duration = {duration!r}
[arena]
width = {side!r}
height = {side!r}
[robot]
radius = 0.1
max_speed = 0.5
max_turn_rate = 4.0
[[robots]]
count = {robots}
placement = {{ kind = "random", region = [0.5, 0.5, {inner!r}, {inner!r}] }}
heading = "random"
[graph]
kind = "proximity"
radius = 2.0
[safety]
enabled = true
[record]
every = {every}
"""


def resident_bytes() -> int:
    """This process's resident set size now (bytes): VmRSS on Linux, else the peak (ru_maxrss)."""
    try:
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def soak_world(robots: int, duration: float, every: int, seed: int = 1000):
    """The soak's world: `robots` robots at one robot per 1.6 m^2 (the benchmark's density)."""
    side = max(4.0, round(math.sqrt(1.6 * robots), 1))
    return loads(WORLD.format(robots=robots, duration=float(duration), every=every, seed=seed, side=side,
                              inner=side - 0.5), source="<soak>")


def soak(robots: int, duration: float, every: int, window: float, out=sys.stdout,
         collect: list[dict] | None = None) -> list[dict]:
    """Run the soak; one dict per window: t (s, simulated), rss (bytes), steps_per_cpu_second (control steps
    per second of this process's CPU time) and steps_per_second (per second of wall time), appended to
    `collect` as they come, if given, so an interrupted soak keeps its windows."""
    sim = Simulation(soak_world(robots, duration, every))
    steps_per_window = max(1, int(round(window / sim.world.sim.control_dt)))
    total = sim.world.sim.control_steps
    rows = [] if collect is None else collect
    print(f"{'t (s)':>8} {'RSS (MB)':>10} {'steps/s CPU':>12} {'steps/s wall':>13}", file=out, flush=True)
    while sim.steps < total:
        todo = min(steps_per_window, total - sim.steps)
        started, started_cpu = time.perf_counter(), time.process_time()
        for _ in range(todo):
            sim.step()
        elapsed, cpu = time.perf_counter() - started, time.process_time() - started_cpu
        row = {"t": round(sim.time, 6), "rss": resident_bytes(), "steps_per_cpu_second": todo / max(cpu, 1e-9),
               "steps_per_second": todo / max(elapsed, 1e-9)}
        rows.append(row)
        print(f"{row['t']:8.0f} {row['rss'] / 1e6:10.2f} {row['steps_per_cpu_second']:12.1f} "
              f"{row['steps_per_second']:13.1f}", file=out, flush=True)
    summary = sim.summary()
    print(f"robot contacts {summary['robot_contacts']}, wall contacts {summary['wall_contacts']}, "
          f"recorded rows {sim.recorder.rows}", file=out, flush=True)
    return rows


def verdict(rows: list[dict], max_growth: float, max_slowdown: float) -> tuple[bool, str]:
    """(passed, one line): RSS growth after the first window, and the slowest window against the median in
    steps per CPU second (judged), with the same in wall time (shown only: it measures the machine's load)."""
    if len(rows) < 2:
        return True, "too short to judge (one window)"
    growth = max(r["rss"] for r in rows[1:]) - rows[0]["rss"]
    rates = [r["steps_per_cpu_second"] for r in rows[1:]]
    median = statistics.median(rates)
    slowest = min(rates)
    wall = [r["steps_per_second"] for r in rows[1:]]
    ok = growth <= max_growth and slowest * max_slowdown >= median
    return ok, (f"RSS growth after the first window {growth / 1e6:+.3f} MB (limit {max_growth / 1e6:g} MB); "
                f"steps per CPU second median {median:.1f}, slowest {slowest:.1f}, fastest {max(rates):.1f} "
                f"(limit {max_slowdown:g}x); wall steps/s median {statistics.median(wall):.1f}, "
                f"slowest {min(wall):.1f}, fastest {max(wall):.1f} (not judged)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds (default one hour)")
    parser.add_argument("--every", type=int, default=100, help="[record] every (control steps per kept row)")
    parser.add_argument("--window", type=float, default=60.0, help="simulated seconds per report line")
    parser.add_argument("--max-growth", type=float, default=1e6, help="bytes of RSS growth allowed")
    parser.add_argument("--max-slowdown", type=float, default=1.5,
                        help="slowest window vs the median, in steps per CPU second")
    parser.add_argument("--json", help="write every window's figures here")
    args = parser.parse_args(argv)
    rows: list[dict] = []
    try:
        rows = soak(args.robots, args.duration, args.every, args.window, collect=rows)
    except KeyboardInterrupt:  # Ctrl-C: judge the windows so far (a soak is long; its first hour tells)
        print(f"interrupted after {len(rows)} windows; the verdict on those:", flush=True)
    ok, line = verdict(rows, args.max_growth, args.max_slowdown)
    print(("pass: " if ok else "FAIL: ") + line, flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump({"rows": rows, "passed": ok, "verdict": line, "args": vars(args)}, handle, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
