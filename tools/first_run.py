"""Where the first run's time goes: `robotsim run WORLD --no-video` on an empty compile cache, part by part.

Each repeat is a fresh process on a fresh, empty NUMBA_CACHE_DIR that imports numba, then robotsim's command
line, then runs the world as `robotsim run WORLD --no-video -q` does, with every kernel compile timed. For each
part it reports wall seconds and CPU seconds (user + sys of the process: on a shared machine the CPU time is
near what a quiet machine's wall time would be, since a compile runs on one core; a busy machine inflates
CPU seconds too, by 10-30 %, so compare builds in turn, not across hours):

- python: the interpreter's start, up to the script's first line
- numba import, robotsim import (the command line and what `run` imports before the simulation)
- the kernels' compiles, and of them the time inside LLVM (C++: optimising, generating machine code); each
  kernel's compile alone (exclusive: the kernels it calls are counted under their own names) with its number
  of signatures, whether Python or only other kernels call it; the heaviest numba passes and LLVM calls
- cache writes (numba's save_overload: pickling the compiled code, writing the index and data files), and
  on a warm cache the loads
- the run: everything else of `robotsim run` (building the world, stepping it, writing the summary)

A second process on the same, now warm, cache gives the warm run to compare. The robotsim measured is the
one the running python imports (install the build to measure into it, non-editable for a user's view).

    python tools/first_run.py [--world paper_fig9_rendezvous] [--repeat 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_WORLD = "paper_fig9_rendezvous"


def _clock() -> tuple[float, float]:
    """(wall, CPU) seconds now: perf_counter and the process's user + sys time."""
    return time.perf_counter(), time.process_time()


def _since(wall: float, cpu: float) -> tuple[float, float]:
    """(wall, CPU) seconds since the _clock() reading (wall, cpu)."""
    now_wall, now_cpu = _clock()
    return now_wall - wall, now_cpu - cpu


def child(world: str, out: str, started: float) -> dict:
    """In this fresh process: the parts' (wall, CPU) seconds and each kernel's compiles, as a dict."""
    parts: dict[str, list[float]] = {}
    wall0, cpu0 = time.perf_counter(), time.process_time()
    # the interpreter's start: wall from the parent's clock (time.time, shared), CPU what this process used so far
    parts["python"] = [time.time() - started, cpu0]

    def since(name: str, wall: float, cpu: float) -> tuple[float, float]:
        parts[name] = list(_since(wall, cpu))
        return _clock()

    import numba  # noqa: F401  (timed: it is the first thing robotsim's kernels import)

    wall, cpu = since("numba import", wall0, cpu0)
    import robotsim.cli
    import robotsim.kernels  # what `run` imports before the kernels are called
    import robotsim.simulation

    wall, cpu = since("robotsim import", wall, cpu)
    kernels, saves, loads = _timed_compiles()
    llvm = _timed_llvm()
    passes = _timed_passes()
    code = robotsim.cli.main(["run", world, "--no-video", "-q", "--summary", str(Path(out) / "summary.json")])
    wall, cpu = since("run (all)", wall, cpu)
    compiled_wall = sum(k["wall_s"] for k in kernels.values())
    compiled_cpu = sum(k["cpu_s"] for k in kernels.values())
    parts["kernel compiles"] = [compiled_wall, compiled_cpu]
    parts["  of which LLVM (C++)"] = [sum(v[0] for v in llvm.values()), sum(v[1] for v in llvm.values())]
    parts["cache writes"] = [saves[0], saves[1]]
    parts["cache loads"] = [loads[0], loads[1]]
    total_run = parts.pop("run (all)")
    parts["run (rest)"] = [total_run[0] - compiled_wall - saves[0] - loads[0],
                           total_run[1] - compiled_cpu - saves[1] - loads[1]]
    parts["total"] = [time.time() - started, time.process_time()]
    return {"exit": code, "parts": parts, "kernels": kernels, "llvm": llvm, "passes": passes}


def _timed_passes() -> dict[str, list[float]]:
    """Time numba's compiler passes by name, exclusive of the passes of nested compiles: [wall, CPU] seconds."""
    from numba.core import event

    passes: dict[str, list[float]] = {}
    stack: list[list[float]] = []  # per open pass: [start wall, start CPU, nested wall, nested CPU]

    class Passes(event.Listener):
        def on_start(self, ev: event.Event) -> None:  # noqa: ARG002  (numba's listener signature)
            stack.append([*_clock(), 0.0, 0.0])

        def on_end(self, ev: event.Event) -> None:
            wall, cpu, nested_wall, nested_cpu = stack.pop()
            now_wall, now_cpu = _clock()
            took_wall, took_cpu = now_wall - wall, now_cpu - cpu
            if stack:
                stack[-1][2] += took_wall
                stack[-1][3] += took_cpu
            name = ev.data["name"].split(" [")[0]
            total = passes.setdefault(name, [0.0, 0.0])
            total[0] += took_wall - nested_wall
            total[1] += took_cpu - nested_cpu

    event.register("numba:run_pass", Passes())
    return passes


def _timed_llvm() -> dict[str, list[float]]:
    """Time every call into LLVM's C++ (llvmlite's foreign functions), by function: [wall, CPU] seconds."""
    from llvmlite.binding import ffi

    calls: dict[str, list[float]] = {}
    wrapper = ffi._lib_fn_wrapper  # noqa: SLF001  (llvmlite's one gate to LLVM: the only place to time it)
    original = wrapper.__call__

    def call(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        wall, cpu = _clock()
        try:
            return original(self, *args, **kwargs)
        finally:
            took = calls.setdefault(getattr(self._cfn, "__name__", "?"), [0.0, 0.0])
            now_wall, now_cpu = _clock()
            took[0] += now_wall - wall
            took[1] += now_cpu - cpu

    wrapper.__call__ = call
    return calls


def _timed_compiles() -> tuple[dict[str, dict], list[float], list[float]]:
    """Wrap numba's Dispatcher.compile to time each kernel's compiles, exclusive of the kernels it calls (a
    stack of open compiles), its cache writes and its cache loads; returns what the wrappers fill."""
    import numba.core.caching
    import numba.core.dispatcher

    kernels: dict[str, dict] = {}
    saves = [0.0, 0.0]
    loads = [0.0, 0.0]
    stack: list[list[float]] = []  # per open compile: [wall, cpu] spent in nested compiles
    original = numba.core.dispatcher.Dispatcher.compile
    original_save = numba.core.caching.Cache.save_overload

    def compile(self, sig):  # type: ignore[no-untyped-def]
        args, _ = numba.core.sigutils.normalize_signature(sig)
        if tuple(args) in self.overloads:
            return original(self, sig)
        hits = sum(self.stats.cache_hits.values())
        entry = not stack  # called from Python, not compiled for a call from another kernel
        wall, cpu = _clock()
        stack.append([0.0, 0.0])
        try:
            return original(self, sig)
        finally:
            nested = stack.pop()
            took_wall, took_cpu = _since(wall, cpu)
            if stack:
                stack[-1][0] += took_wall
                stack[-1][1] += took_cpu
            if sum(self.stats.cache_hits.values()) > hits:  # loaded from the cache, not compiled
                loads[0] += took_wall - nested[0]
                loads[1] += took_cpu - nested[1]
            else:
                name = f"{self.py_func.__module__.rpartition('.')[2]}.{self.py_func.__qualname__}"
                kernel = kernels.setdefault(name, {"wall_s": 0.0, "cpu_s": 0.0, "signatures": [], "entry": False})
                kernel["wall_s"] += took_wall - nested[0]
                kernel["cpu_s"] += took_cpu - nested[1]
                kernel["entry"] |= entry
                kernel["signatures"].append(", ".join(str(a) for a in args))

    def save_overload(self, sig, data):  # type: ignore[no-untyped-def]
        wall, cpu = _clock()
        try:
            return original_save(self, sig, data)
        finally:
            took_wall, took_cpu = _since(wall, cpu)
            saves[0] += took_wall
            saves[1] += took_cpu
            if stack:  # a save inside an open compile is not that kernel's compile
                stack[-1][0] += took_wall
                stack[-1][1] += took_cpu

    numba.core.dispatcher.Dispatcher.compile = compile
    numba.core.caching.Cache.save_overload = save_overload
    return kernels, saves, loads


def measure(world: str, cache: str) -> dict:
    """One fresh process measuring itself on `cache`; adds the process's own rusage as the parent sees it."""
    with tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "SDL_VIDEODRIVER": "dummy"}
        env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package's bytecode is compiled: as a user has it
        before = os.times()
        started = time.time()
        done = subprocess.run([sys.executable, __file__, "--child", world, "--out", out, "--started", repr(started)],
                              capture_output=True, text=True, env=env, check=False)
        wall = time.time() - started
        after = os.times()
    if done.returncode != 0:
        raise RuntimeError(f"the measured run failed:\n{done.stderr}")
    report = json.loads(done.stdout.strip().splitlines()[-1])
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    report["process"] = {"wall_s": wall, "cpu_s": cpu}
    return report


def table(cold: list[dict], warm: list[dict]) -> str:
    """The parts (medians over the repeats) and the kernels of the first repeat, as text."""
    def median(values: list[float]) -> float:
        ordered = sorted(values)
        return ordered[len(ordered) // 2]

    names = list(cold[0]["parts"])
    lines = [f"{'part':<28} {'cold wall s':>12} {'cold CPU s':>11} {'warm wall s':>12} {'warm CPU s':>11}"]
    for name in names:
        cw, cc = (median([r["parts"][name][k] for r in cold]) for k in (0, 1))
        ww, wc = (median([r["parts"][name][k] for r in warm]) for k in (0, 1))
        lines.append(f"{name:<28} {cw:12.2f} {cc:11.2f} {ww:12.2f} {wc:11.2f}")
    cw, cc = (median([r["process"][k] for r in cold]) for k in ("wall_s", "cpu_s"))
    ww, wc = (median([r["process"][k] for r in warm]) for k in ("wall_s", "cpu_s"))
    lines.append(f"{'process (as the parent saw)':<28} {cw:12.2f} {cc:11.2f} {ww:12.2f} {wc:11.2f}")
    lines.append("")
    lines.append(f"{'kernel (first cold repeat)':<40} {'wall s':>7} {'CPU s':>7}  signatures  called from")
    kernels = sorted(cold[0]["kernels"].items(), key=lambda item: -item[1]["cpu_s"])
    for name, k in kernels:
        signatures = len(k["signatures"])
        lines.append(f"{name:<40} {k['wall_s']:7.2f} {k['cpu_s']:7.2f}  {signatures:10}  "
                     f"{'Python' if k['entry'] else 'kernels'}")
    count = sum(len(k["signatures"]) for _, k in kernels)
    lines.append("")
    heaviest = sorted(cold[0]["passes"].items(), key=lambda item: -item[1][1])[:8]
    lines.append("numba passes (first cold repeat, CPU s, LLVM included): "
                 + ", ".join(f"{name} {t[1]:.2f}" for name, t in heaviest))
    heaviest = sorted(cold[0]["llvm"].items(), key=lambda item: -item[1][1])[:6]
    lines.append("LLVM calls (first cold repeat, CPU s): " + ", ".join(f"{name.removeprefix('LLVMPY_')} {t[1]:.2f}"
                                                                    for name, t in heaviest))
    lines.append(f"{len(kernels)} kernels, {count} specialisations; repeats: cold CPU "
                 + " ".join(f"{r['process']['cpu_s']:.1f}" for r in cold) + " s, wall "
                 + " ".join(f"{r['process']['wall_s']:.1f}" for r in cold) + " s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--world", default=DEFAULT_WORLD, help="a shipped world's name or a world file")
    p.add_argument("--repeat", type=int, default=3, help="cold processes (each on its own empty cache)")
    p.add_argument("--json", help="write every repeat's numbers here")
    p.add_argument("--signatures", action="store_true", help="list each kernel's signatures")
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    p.add_argument("--started", type=float, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child, args.out, args.started)))
        return 0
    cold, warm = [], []
    for _ in range(max(1, args.repeat)):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(measure(args.world, cache))
            warm.append(measure(args.world, cache))
    print(table(cold, warm))
    if args.signatures:
        for name, k in sorted(cold[0]["kernels"].items()):
            for signature in k["signatures"]:
                print(f"{name}({signature})")
    if args.json:
        Path(args.json).write_text(json.dumps({"cold": cold, "warm": warm}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
