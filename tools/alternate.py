"""Two builds stepped in turn: the new / base ratio of each stage, for changes of a few percent.

    python tools/alternate.py ../base                                  # N = 10 and 100, this venv for both
    python tools/alternate.py ../base --base-python ../venv-base/bin/python --robots 10,100,1000 --packed 1000

One process per build, each running its own checkout's tools/bench.py scenario (the checkout's robotsim first
on sys.path, as bench.py puts it): each builds the world once per block (or, packed, runs to the packed state
once), and the two then time blocks of control steps in turn, base, new, new, base, ..., one process idle
while the other steps. Each block gives the median per step of the total and of each stage
(Simulation.stage_seconds); the table shows each build's median over the blocks and the median of the
blocks' new / base ratios with their 25th-75th percentile and range. The machine's drift falls on both
builds alike, which whole runs one after the other (bench.py --compare) do not give on a loaded machine.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
WARMUP = 20  # untimed control steps of each fresh world before a block


def serve(bench_path: str, n: int, steps: int, packed_after: float) -> None:
    """The worker: on each line of stdin, time `steps` control steps and print their medians as JSON."""
    spec = importlib.util.spec_from_file_location("bench", bench_path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{bench_path}: not a bench script")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)  # puts its checkout first on sys.path and imports its robotsim
    keep = getattr(bench, "keep_freed_arrays", None)
    if keep is not None:  # as a run has the heap (older builds tune it in Simulation)
        keep()
    packed_steps = int(round(packed_after / bench.DT))
    duration = (WARMUP + steps + packed_steps) * bench.DT  # the recorder stops when full; the steps go on
    world = bench.loads(bench.world_text(n, 5, duration=duration), source=f"bench-{n}.toml")
    bench.warm_up()
    sim = None
    if packed_steps:
        sim = bench.Simulation(world, record=True)
        for _ in range(packed_steps):
            sim.step()
    print("ready", flush=True)
    clock = time.perf_counter
    for _ in sys.stdin:
        if not packed_steps:
            sim = bench.Simulation(world, record=True)
            for _ in range(WARMUP):
                sim.step()
        assert sim is not None
        total, stage = np.zeros(steps), np.zeros((steps, len(bench.STAGES)))
        for k in range(steps):
            t0 = clock()
            sim.step()
            total[k] = clock() - t0
            stage[k] = sim.stage_seconds
        medians = {"total": float(np.median(total))}
        medians.update({name: float(np.median(stage[:, j])) for j, name in enumerate(bench.STAGES)})
        print(json.dumps(medians), flush=True)


def _worker(python: str, checkout: Path, n: int, steps: int, packed_after: float) -> subprocess.Popen:
    command = [python, str(Path(__file__).resolve()), "--serve", str(checkout / "tools" / "bench.py"), str(n),
               str(steps), str(packed_after)]
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    worker = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                              cwd=checkout)
    assert worker.stdout is not None
    for line in worker.stdout:
        if line.strip() == "ready":
            return worker
    raise SystemExit(f"{checkout}: the bench worker for N = {n} ended before it was ready")


def alternate(base: tuple[str, Path], new: tuple[str, Path], n: int, blocks: int, steps: int,
              packed_after: float = 0.0) -> dict[str, dict[str, list[float]]]:
    """{"base": {figure: [per block]}, "new": ...} of N robots, the two builds' blocks in ABBA order."""
    workers = {"base": _worker(*base, n, steps, packed_after), "new": _worker(*new, n, steps, packed_after)}
    results: dict[str, dict[str, list[float]]] = {"base": {}, "new": {}}
    try:
        for k in range(blocks):
            for name in ("base", "new") if k % 2 == 0 else ("new", "base"):
                worker = workers[name]
                assert worker.stdin is not None and worker.stdout is not None
                worker.stdin.write("go\n")
                worker.stdin.flush()
                for figure, value in json.loads(worker.stdout.readline()).items():
                    results[name].setdefault(figure, []).append(value)
    finally:
        for worker in workers.values():
            if worker.stdin is not None:
                worker.stdin.close()
            worker.wait()
    return results


def table(label: str, results: dict[str, dict[str, list[float]]]) -> str:
    """Markdown rows: each figure's medians (ms) and the blocks' new / base ratio with its spread."""
    rows = []
    for figure, base_values in results["base"].items():
        b, w = np.array(base_values), np.array(results["new"][figure])
        ratio = w / b
        rows.append(f"| {label} | {figure} | {1e3 * np.median(b):.4g} | {1e3 * np.median(w):.4g} | "
                    f"{np.median(ratio):.3f} | {np.percentile(ratio, 25):.3f}-{np.percentile(ratio, 75):.3f} | "
                    f"{ratio.min():.3f}-{ratio.max():.3f} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--serve"]:
        serve(argv[1], int(argv[2]), int(argv[3]), float(argv[4]))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("base", type=Path, help="the checkout to compare against (its tools/bench.py is run)")
    p.add_argument("--base-python", default=sys.executable, help="the base build's interpreter (default: this one)")
    p.add_argument("--robots", default="10,100", help="comma-separated N, each from a fresh world per block")
    p.add_argument("--packed", default="", help="comma-separated N timed once packed ('' for none)")
    p.add_argument("--packed-after", type=float, default=20.0, help="s of simulated time before the packed blocks")
    p.add_argument("--blocks", type=int, default=30, help="timed blocks of each build per N")
    p.add_argument("--block-steps", type=int, default=100, help="control steps per block")
    args = p.parse_args(argv)
    base, new = (args.base_python, args.base.resolve()), (sys.executable, HERE.parent)
    cases = [(int(n), 0.0) for n in args.robots.split(",") if n] + \
            [(int(n), args.packed_after) for n in args.packed.split(",") if n]
    print(f"{args.blocks} blocks of {args.block_steps} control steps per build and N, in turn (base, new, new, "
          f"base, ...); base {base[1]}, new {new[1]}\n")
    print("| N | figure | base ms | new ms | new / base | 25-75 % | range |\n|---|---|---:|---:|---:|---:|---:|")
    for n, packed_after in cases:
        label = f"{n} packed ({packed_after:g} s)" if packed_after else str(n)
        print(table(label, alternate(base, new, n, args.blocks, args.block_steps, packed_after)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
