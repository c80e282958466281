"""Benchmark: cost per control step by stage, against the physics floor, at N robots; and the video pipeline.

    python tools/bench.py                                  # N = 10, 100, 1000, 5000, 10000 and video
    python tools/bench.py --robots 10,100,1000 --steps 200 --json out.json
    python tools/bench.py --markdown                       # print the results as Markdown tables
    python tools/bench.py --update-docs                    # rerun, rewrite the tables in docs/performance.md
    python tools/bench.py --from-json out.json --update-docs   # rewrite the tables from saved results
    python tools/bench.py --from-json a.json,b.json --markdown  # several saved runs: the quickest per N
    python tools/bench.py --compare base-1.json,base-2.json new-1.json,new-2.json   # two builds, pair by pair

Scenario: rendezvous on a proximity graph (range 2 m), safety on, control every physics step
(control_dt = dt = 0.01 s), robots of radius 0.1 m placed at random (seeded) at one per 1.6 m^2 in a walled
square arena, so density and neighbour count do not change with N. Each N runs in its own process, so its
peak memory is its own.

Per control step it reports the median and spread (25th-75th percentile) of each stage (sense, control,
safety, actuate, physics, record, as Simulation.stage_seconds splits them), the total, steps/s, microseconds
per robot-step and peak memory per robot beyond the recorder. The physics floor is the same pymunk space
(same bodies, joints, positions and contacts) stepped afterwards with the last commands held, nothing else
but the batched state read: total / floor says how far the pipeline is from the engine's limit.

Video: frames/s of drawing (pygame), frame conversion (surface -> RGB array), encoding (ffmpeg alone, fed
ready frames) and end to end (draw, convert, encode overlapped, ffmpeg in its own process) at 1280 x 720.

No test times anything: tests/test_bench.py only runs this on tiny N so it cannot rot. Targets are checked
here and printed as met / not met.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from robotsim.config import loads  # noqa: E402
from robotsim.heap import keep_freed_arrays  # noqa: E402
from robotsim.simulation import STAGES, Simulation  # noqa: E402

DEFAULT_ROBOTS = (10, 100, 1000, 5000, 10000)
AREA_PER_ROBOT = 1.6  # m^2
RADIUS = 0.1  # m
GRAPH_RANGE = 2.0  # m
DT = 0.01  # s, physics step and control step
VIDEO_ROBOTS = (50, 500)
VIDEO_SIZE = (1280, 720)  # px
PRESET = "veryfast"  # libx264 preset the video writer uses (robotsim.video.VideoWriter default)

# targets on the reference 2-core machine (docs/performance.md): median ms per control step, ratios, bytes, seconds
TARGET_MS = {10: 0.1, 100: 0.2, 1000: 1.0, 10000: 12.0}
TARGET_RATIO = {1000: 2.5}
TARGET_PACKED = {1000: (2.0, 5.0)}  # after packed_after s: (ms per control step, total / physics floor)
TARGET_OURS_BYTES_PER_ROBOT = {1000: 4096}  # beyond pymunk's objects and the recorder
TARGET_VIDEO_FPS = {50: 60.0}
TARGET_CAMERA_RATIO = {1000: 1.5}  # step with field of view and line of sight / the same world without
CAMERA = "fov = 120.0\nline_of_sight = true"  # the cameras of the side-by-side row (bench_cameras)
TARGET_STARTUP_S = {"check": 0.3, "run": 1.5}  # wall seconds of a fresh process (STARTUP_WORLD)
STARTUP_WORLD = "worlds/paper_fig9_rendezvous.toml"
WHOLE_WORLDS = ("swarm_1000", "swarm_10000")  # timed as whole `robotsim run --no-video` processes
MALLOC_GROWTH_LIMIT = 64.0  # bytes per control step: malloc's count still moves with the state (edges), ~10-20 B a step

BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"
DOCS_TABLE = Path("docs") / "performance.md"  # relative to ROOT: the one file --update-docs rewrites


def world_text(n: int, seed: int = 5, duration: float = 1.0, every: int = 10, camera: str = "") -> str:
    """TOML for the benchmark scenario with n robots (constant density, proximity graph, safety on); `camera`:
    the body of a [robot.camera] table for every robot (none: the all-round sensor)."""
    side = math.sqrt(AREA_PER_ROBOT * max(n, 1))
    return f"""
name = "bench {n}"
seed = {seed}
[sim]
dt = {DT}
control_dt = {DT}
duration = {duration}
[arena]
width = {side:.6f}
height = {side:.6f}
[robot]
radius = {RADIUS}
max_speed = 0.5
max_turn_rate = 4.0
{"[robot.camera]" if camera else ""}
{camera}
[[robots]]
count = {n}
placement = {{ kind = "random" }}
heading = "random"
[graph]
kind = "proximity"
radius = {GRAPH_RANGE}
[controller]
kind = "rendezvous"
[safety]
enabled = true
[record]
every = {every}
"""


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def malloc_bytes() -> int | None:
    """Bytes malloc has handed out and not had back (glibc's mallinfo2: heap plus mmapped blocks), None
    elsewhere. Unlike the resident set it does not move with the allocator's free holes, so it shows a leak
    of a few dozen bytes a step, in C (pymunk, numpy) or in numpy's own buffers."""
    mallinfo2 = _mallinfo2()
    if mallinfo2 is None:
        return None
    info = mallinfo2()
    return int(info.uordblks + info.hblkhd)


@functools.cache
def _mallinfo2():
    """glibc's mallinfo2, bound once (a ctypes binding made per call keeps kilobytes of its own), or None."""
    import ctypes

    class MallInfo2(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in
                    "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost".split()]

    try:
        function = ctypes.CDLL("libc.so.6").mallinfo2
    except (OSError, AttributeError):
        return None
    function.restype = MallInfo2
    return function


def _peak_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports KiB


def _stats(seconds: np.ndarray) -> dict:
    ms = 1e3 * np.asarray(seconds, dtype=float)
    return {"median_ms": float(np.median(ms)), "p25_ms": float(np.percentile(ms, 25)),
            "p75_ms": float(np.percentile(ms, 75))}


def warm_up(seed: int = 5) -> None:
    """Load, before the memory baseline, the code a large run loads once, so that what is counted beyond
    the baseline is what grows with the robots: a tiny run (lazy imports, the compiled kernels, caches),
    and the graph analysis of a sparse ring just above the dense limit, which takes the path every
    N > DENSE_LIMIT run takes (scipy's sparse eigensolver, ARPACK and SuperLU: about 1.2 MB of their
    machine code paged in on first use, the same at N = 1000 and 5000) at a few kilobytes of its own
    data. (A warm-up run of that many robots would load it too, but leave its freed heap behind for the
    measured run to reuse, so it would hide real per-robot memory.)"""
    from robotsim.config import GraphSpec
    from robotsim.graph import DENSE_LIMIT, analyze, static_topology

    tiny = Simulation(loads(world_text(12, seed, duration=0.1), source="bench-warm.toml"), record=True)
    for _ in range(5):
        tiny.step()
    del tiny
    ring = static_topology(GraphSpec(kind="ring"), DENSE_LIMIT + 1, seed)
    if ring is not None:
        analyze(ring)
    del ring
    release_free_heap()


def release_free_heap() -> None:
    """Hand the heap's free pages back to the system (glibc's malloc_trim), so that a measurement that
    follows pays resident memory for every page it touches, rather than reusing, unseen, pages that the
    warm-up freed; nothing where there is no glibc."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def reset_peak() -> bool:
    """Start the process's peak resident set again from what it holds now (Linux: clear_refs "5", which
    getrusage's ru_maxrss follows), so that a peak read later is what came after; False where it cannot."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return False
    return True


@functools.cache
def _malloc_trim():
    import ctypes

    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


def bench_robots(n: int, *, steps: int = 100, warmup: int = 20, seed: int = 5, extra: int = 0) -> dict:
    """Time `steps` control steps of the scenario with n robots after `warmup`, then the physics floor."""
    world = loads(world_text(n, seed, duration=(warmup + steps + extra) * DT), source=f"bench-{n}.toml")
    warm_up()
    baseline = _rss_bytes()
    peak_reset = reset_peak()  # the warm-up's own peak (a first process compiling the kernels) is not the run's
    sim = Simulation(world, record=True)
    recorder_bytes = 0 if sim.recorder is None else sum(
        getattr(sim.recorder, k).nbytes for k in ("time", "poses", "commands", "edges", "disagreement",
                                                  "min_clearance"))
    for _ in range(warmup):
        sim.step()
    settled = _rss_bytes()
    settled_malloc = malloc_bytes()
    stage = np.zeros((steps, len(STAGES)))
    total = np.zeros(steps)
    clock = time.perf_counter
    for k in range(steps):
        t0 = clock()
        sim.step()
        total[k] = clock() - t0
        stage[k] = sim.stage_seconds
    contacts = int(sim.contacts)
    clearance = float(sim.min_clearance) if math.isfinite(sim.min_clearance) else None
    active = float(sim.safety.active_fraction) if sim.safety is not None else None
    peak = _peak_bytes()
    # malloc's count is judged over the second half of the extra steps (or the timed steps, without extra):
    # for the first thousand steps or so after packing it still rises with the state (tens of KB at N = 1000)
    half = extra // 2
    malloc_from, malloc_steps = (settled_malloc, steps) if extra == 0 else (None, extra - half)
    for k in range(extra):  # untimed steps on, so that growth is judged over a long stretch
        if k == half:
            malloc_from = malloc_bytes()
        sim.step()
    growth = _rss_bytes() - settled  # resident growth over the timed (and extra) steps: long runs must not grow
    now_malloc = malloc_bytes()
    malloc_growth = None if malloc_from is None or now_malloc is None else now_malloc - malloc_from
    # The physics floor: the same space (bodies, joints, positions, contacts) stepped on with the last
    # commands held, pymunk's step and the batched state read only. (The robots drift on unfiltered, so a few
    # may touch: that only makes the floor slower, the ratio kinder.)
    floor = np.zeros(steps)
    physics = sim.physics
    for k in range(steps):
        t0 = clock()
        physics.step(DT)
        physics.read()
        floor[k] = clock() - t0
    median = float(np.median(total))
    floor_median = float(np.median(floor))
    return {
        "robots": n,
        "steps": steps,
        "warmup": warmup,
        "seed": seed,
        "edges": int(sim.topology.edge_count),
        "stages": {name: _stats(stage[:, k]) for k, name in enumerate(STAGES)},
        "total": _stats(total),
        "physics_floor": _stats(floor),
        "ratio": median / floor_median if floor_median > 0 else None,
        "steps_per_second": 1.0 / median if median > 0 else None,
        "us_per_robot_step": 1e6 * median / max(n, 1),
        "peak_bytes": peak - baseline,
        "peak_reset": peak_reset,
        "recorder_bytes": recorder_bytes,
        "growth_bytes_per_step": growth / (steps + extra),
        "growth_steps": steps + extra,
        "malloc_growth_bytes_per_step": None if malloc_growth is None else malloc_growth / malloc_steps,
        "malloc_growth_steps": malloc_steps,
        "bytes_per_robot": (peak - baseline - recorder_bytes) / max(n, 1),
        "robot_contacts": contacts,
        "floor_contacts": int(sim.contacts) - contacts,
        "min_clearance": clearance,
        "safety_active_fraction": active,
    }


def _camera_pair(n: int, seed: int, duration: float, after: float) -> tuple[Simulation, Simulation]:
    """The bench world without and with cameras (CAMERA), both starting from one state: the random start, or,
    when `after` > 0 s, where the world without cameras has brought the crowd by then (robots at rest there,
    packed close together: the most bodies between a robot and its neighbours)."""
    plain_world = loads(world_text(n, seed, duration=duration), source=f"bench-{n}.toml")
    camera_world = loads(world_text(n, seed, duration=duration, camera=CAMERA), source=f"bench-{n}-cameras.toml")
    if after > 0:
        crowd = Simulation(loads(world_text(n, seed, duration=after + 1.0), source=f"bench-{n}.toml"), record=False)
        for _ in range(int(round(after / DT))):
            crowd.step()
        poses = crowd.poses
        plain_world, camera_world = (
            dataclasses.replace(w, robots=dataclasses.replace(w.robots, positions=poses[:, :2].copy(),
                                                              headings=poses[:, 2].copy()))
            for w in (plain_world, camera_world))
    return Simulation(plain_world, record=True), Simulation(camera_world, record=True)


def bench_cameras(n: int, *, steps: int = 100, warmup: int = 20, seed: int = 5, rounds: int = 8,
                  after: float = 0.0) -> dict:
    """The step with cameras (CAMERA: a 120-degree field of view and line of sight past bodies) against the
    same world without, side by side in this one process, from one state (the spread start, or the packed
    crowd `after` s in: _camera_pair): after `warmup` steps each, `rounds` rounds of steps / rounds steps of
    one then the other (which goes first alternates), so that the machine's load falls on both alike. The
    ratio is of the medians of all steps; each round's ratio of medians shows the spread."""
    duration = (warmup + steps + rounds) * DT
    plain, cameras = _camera_pair(n, seed, duration, after)
    warm_up()
    for _ in range(warmup):
        plain.step()
        cameras.step()
    clock = time.perf_counter
    per_round = max(1, steps // rounds)
    times: dict[str, list[list[float]]] = {"plain": [], "cameras": []}
    sense: dict[str, list[float]] = {"plain": [], "cameras": []}
    for k in range(rounds):
        order = (("plain", plain), ("cameras", cameras)) if k % 2 == 0 else (("cameras", cameras), ("plain", plain))
        for name, sim in order:
            row = []
            for _ in range(per_round):
                t0 = clock()
                sim.step()
                row.append(clock() - t0)
                sense[name].append(sim.stage_seconds[0])
            times[name].append(row)
    every = {name: np.concatenate(rows) for name, rows in times.items()}
    ratios = [float(np.median(c) / np.median(p)) for p, c in zip(times["plain"], times["cameras"], strict=True)]
    sight = cameras.view.sight
    return {
        "robots": n, "after_s": after, "steps": per_round * rounds, "rounds": rounds, "camera": CAMERA,
        "plain": _stats(every["plain"]), "cameras": _stats(every["cameras"]),
        "plain_sense": _stats(np.array(sense["plain"])), "cameras_sense": _stats(np.array(sense["cameras"])),
        "ratio": float(np.median(every["cameras"]) / np.median(every["plain"])),
        "round_ratios": ratios,
        "graph_edges": int(cameras.topology.receiver.size), "seen_edges": sight.edge_count,
        "occluded_edges": sight.occluded_count,
    }


def _camera_state(r: dict) -> str:
    """Which state a cameras row started from: the spread start or the packed crowd."""
    after = r.get("after_s", 0.0)
    return f"packed after {after:g} s" if after > 0 else "spread start"


def physics_bytes(n: int, seed: int = 5) -> int:
    """Resident bytes of the pymunk world alone (bodies, shapes, joints of n robots), in a fresh process."""
    from robotsim.physics import Physics

    world = loads(world_text(n, seed), source=f"bench-{n}.toml")
    r = world.robots
    small = loads(world_text(12, seed), source="bench-warm.toml").robots  # pymunk's one-off costs first
    warm = Physics(world.arena, small.positions, small.headings, small.radius, small.mass)
    warm.step(DT)
    warm.read()
    release_free_heap()  # as bench_robots' warm-up does
    baseline = _rss_bytes()
    physics = Physics(world.arena, r.positions, r.headings, r.radius, r.mass)
    for _ in range(3):
        physics.step(DT)
        physics.read()
    # pymunk's objects stay resident (no transients here): what it holds now; page accounting can make a
    # tiny world read as a page below zero
    return max(0, _rss_bytes() - baseline)


def least_pymunk_bytes(n: int, seed: int = 5) -> int:
    """Resident bytes of the leanest robots pymunk can hold: one dynamic body and one circle shape each, no
    control body, no joints, the same positions (what any robot of a pymunk simulation costs at least), in a
    fresh process."""
    import pymunk

    def space_of(positions: np.ndarray) -> pymunk.Space:
        space = pymunk.Space()
        for x, y in positions:
            body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, RADIUS))
            body.position = (float(x), float(y))
            space.add(body, pymunk.Circle(body, RADIUS))
        for _ in range(3):
            space.step(DT)
        return space

    warm = space_of(loads(world_text(12, seed), source="bench-warm.toml").robots.positions)  # one-off costs
    # placed before the baseline: placing many robots loads scipy's KD-tree, which is not pymunk's
    positions = loads(world_text(n, seed), source=f"bench-{n}.toml").robots.positions
    release_free_heap()  # as bench_robots' warm-up does
    baseline = _rss_bytes()
    space = space_of(positions)
    held = max(0, _rss_bytes() - baseline)
    del space, warm
    return held


def bench_video(n: int, *, frames: int = 120, seed: int = 5, preset: str = PRESET) -> dict:
    """Frames/s of draw, convert, encode and end to end for n robots at 1280 x 720."""
    from robotsim.scene import make_renderer
    from robotsim.render import Scene, headless, surface_to_array

    headless()
    from robotsim.video import VideoWriter

    world = loads(world_text(n, seed, duration=1.0), source=f"video-{n}.toml")
    sim = Simulation(world, record=False)
    states = []  # a few seconds of real motion, drawn in a loop (the simulation is not timed here)
    for _ in range(30):
        for _ in range(2):
            sim.step()
        states.append((sim.poses.copy(), sim.topology.undirected_pairs(), sim.time))
    width, height = VIDEO_SIZE
    renderer = make_renderer(world, width, height)

    def draw(k: int):
        poses, edges, t = states[k % len(states)]
        return renderer.draw(Scene(poses, sim.radius, time=t + k * 0.02, edges=edges, lines=(f"N = {n}",)))

    clock = time.perf_counter
    draw(0)
    t0 = clock()
    for k in range(frames):
        surface = draw(k)
    draw_s = clock() - t0
    t0 = clock()
    images = [surface_to_array(surface) for _ in range(frames)]
    convert_s = clock() - t0
    images = [surface_to_array(draw(k)) for k in range(len(states))]
    for image in images:
        image.setflags(write=False)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = clock()
        with VideoWriter(Path(tmp) / "encode.mp4", width, height, 30, preset=preset) as writer:
            for k in range(frames):
                writer.write(images[k % len(images)])
        encode_s = clock() - t0
        t0 = clock()
        with VideoWriter(Path(tmp) / "end_to_end.mp4", width, height, 30, preset=preset) as writer:
            for k in range(frames):
                writer.write(surface_to_array(draw(k)))
        end_s = clock() - t0
    return {"robots": n, "frames": frames, "size": list(VIDEO_SIZE), "preset": preset,
            "draw_fps": frames / draw_s, "convert_fps": frames / convert_s, "encode_fps": frames / encode_s,
            "end_to_end_fps": frames / end_s}


def _wall(command: list[str], env: dict | None = None) -> float:
    """Wall seconds of one fresh process running `command` (it must succeed)."""
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=ROOT, check=False)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr}")
    return wall


def _cli(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "robotsim", *arguments]


def bench_startup(repeat: int = 5) -> dict:
    """Wall seconds of fresh `robotsim check` and `robotsim run --no-video` processes on STARTUP_WORLD (the
    kernels' cache warm, as after the first run on a machine): best and all of `repeat` runs each.

    Python's bytecode cache is warm too, as for an installed package (pip byte-compiles it; an editable
    install writes it on first import): a shell with PYTHONDONTWRITEBYTECODE set would otherwise compile all
    of robotsim's source again in every process, 0.1-0.2 s of a `robotsim run` that no user pays."""
    env = _env()
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        commands = {"check": ("check", STARTUP_WORLD),
                    "run": ("run", STARTUP_WORLD, "--no-video", "-q", "--summary", str(Path(tmp) / "summary.json"))}
        _wall(_cli(*commands["run"]), env)  # compiles the kernels if this machine has no cache yet
        for kind, arguments in commands.items():
            walls = [_wall(_cli(*arguments), env) for _ in range(max(1, repeat))]
            shown = " ".join(a for a in arguments if not a.startswith(tmp))
            shown = shown.replace(" --summary", "")
            results[kind] = {"command": f"robotsim {shown}", "best_s": min(walls), "walls_s": walls}
    return results


def bench_jit() -> dict:
    """Compile time of the kernels: two fresh processes on one empty numba cache directory each build a small
    simulation and time its first control step (which compiles, or loads from the cache, every kernel a
    step calls) and the next one; then two fresh `robotsim run --no-video` processes on another empty cache."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = _env(NUMBA_CACHE_DIR=str(Path(tmp) / "steps"))
        for name in ("cold", "cached"):
            done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--one-jit", "12"],
                                  capture_output=True, text=True, env=env, check=False)
            if done.returncode != 0:
                raise RuntimeError(f"JIT bench failed:\n{done.stderr}")
            step = json.loads(done.stdout.strip().splitlines()[-1])
            out[f"{name}_first_step_s"] = step["first_step_s"]
            out[f"{name}_next_step_s"] = step["next_step_s"]
        env = _env(NUMBA_CACHE_DIR=str(Path(tmp) / "runs"))
        summary = str(Path(tmp) / "summary.json")
        for name in ("cold", "cached"):
            out[f"{name}_run_s"] = _wall(_cli("run", STARTUP_WORLD, "--no-video", "-q", "--summary", summary), env)
    out["compile_s"] = out["cold_first_step_s"] - out["cold_next_step_s"]
    return out


def jit_steps(n: int) -> dict:
    """In this fresh process: seconds of the first control step of a small simulation (which compiles, or
    loads from the cache, every kernel a step calls) and of the next one. (Imports are bench_startup's.)"""
    sim = Simulation(loads(world_text(n, duration=0.1), source="jit.toml"), record=True)
    t0 = time.perf_counter()
    sim.step()
    t1 = time.perf_counter()
    sim.step()
    t2 = time.perf_counter()
    return {"first_step_s": t1 - t0, "next_step_s": t2 - t1}


def bench_whole(name: str) -> dict:
    """Wall seconds of a whole `robotsim run worlds/NAME.toml --no-video` (fresh process, recorder on, as a
    user runs it), and per simulated second."""
    world = ROOT / "worlds" / f"{name}.toml"
    duration = loads(world.read_text(), source=str(world)).sim.duration
    with tempfile.TemporaryDirectory() as tmp:
        wall = _wall(_cli("run", str(world.relative_to(ROOT)), "--no-video", "-q", "--summary",
                          str(Path(tmp) / "summary.json")), _env())
    return {"world": name, "simulated_s": duration, "wall_s": wall, "wall_per_simulated_s": wall / duration}


def _env(**extra: str) -> dict:
    env = dict(os.environ, SDL_VIDEODRIVER=os.environ.get("SDL_VIDEODRIVER", "dummy"), **extra)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                memory = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    import pymunk
    import scipy

    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": memory, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "pymunk": pymunk.version,
            "system": f"{platform.system()} {platform.release()}"}


def check_targets(results: dict) -> list[tuple[str, bool, str]]:
    """(target, met, measured) for every target the results cover."""
    rows = []
    by_n = {r["robots"]: r for r in results.get("robots", [])}
    for n, limit in TARGET_MS.items():
        if n in by_n:
            ms = by_n[n]["total"]["median_ms"]
            rows.append((f"N = {n}: <= {limit:g} ms per control step", ms <= limit, f"{ms:.3g} ms"))
    for n, limit in TARGET_RATIO.items():
        if n in by_n and by_n[n]["ratio"] is not None:
            ratio = by_n[n]["ratio"]
            rows.append((f"N = {n}: total / physics floor <= {limit:g}", ratio <= limit, f"{ratio:.3g}"))
    for n, limit in TARGET_OURS_BYTES_PER_ROBOT.items():
        own = by_n[n].get("pipeline_bytes_per_robot") if n in by_n else None
        if own is not None:
            rows.append((f"N = {n}: <= {limit / 1024:g} KB per robot of ours (beyond pymunk and the recorder)",
                         own <= limit, f"{own / 1024:.2f} KB"))
    for r in results.get("packed", []):
        limits = TARGET_PACKED.get(r["robots"])
        if limits is not None and "total" in r:
            ms, ratio = r["total"]["median_ms"], r["ratio"]
            rows.append((f"N = {r['robots']} packed (after {r['after_s']:g} s): <= {limits[0]:g} ms per control step",
                         ms <= limits[0], f"{ms:.3g} ms"))
            if ratio is not None:
                rows.append((f"N = {r['robots']} packed: total / physics floor <= {limits[1]:g}", ratio <= limits[1],
                             f"{ratio:.3g}"))
    for r in results.get("cameras", []):
        limit = TARGET_CAMERA_RATIO.get(r["robots"])
        if limit is not None:
            rows.append((f"N = {r['robots']}, {_camera_state(r)}: step with field of view and line of sight / "
                         f"without <= {limit:g} (side by side)", r["ratio"] <= limit, f"{r['ratio']:.3g}"))
    startup = results.get("startup") or {}
    for kind, limit in TARGET_STARTUP_S.items():
        if kind in startup:
            wall = startup[kind]["best_s"]
            rows.append((f"start-up: `{startup[kind]['command']}` <= {limit:g} s wall (fresh process)", wall <= limit,
                         f"{wall:.2f} s"))
    jit = results.get("jit")
    if jit:
        rows.append(("JIT: a second process pays no compile (its first step, loading the cached kernels, within "
                     "0.1 s of its next)", jit["cached_first_step_s"] - jit["cached_next_step_s"] < 0.1,
                     f"{jit['cached_first_step_s'] * 1e3:.1f} ms"))
    # Per-step growth is judged late in the run: early on the graph densifies as robots close in (more edges,
    # larger arrays), which is growth with the state, not with the step count.
    # Resident memory is judged per robot-step (the allocator's free holes make it move by a megabyte or so);
    # malloc's own count, where there is one, per step: a leak of a few dozen bytes a step, whatever N, shows.
    for r in results.get("packed", []):
        per = r["growth_bytes_per_step"] / max(r["robots"], 1)
        steps = r.get("growth_steps", r["steps"])
        malloc = r.get("malloc_growth_bytes_per_step")
        if malloc is None:
            rows.append((f"N = {r['robots']}, after {r['after_s']:g} s: no per-step growth (resident growth < 1 "
                         f"byte per robot-step over {steps} steps)", per < 1.0, f"{per:.3f} B"))
        else:
            late = r.get("malloc_growth_steps", steps)
            rows.append((f"N = {r['robots']}, after {r['after_s']:g} s: no per-step growth (resident < 1 byte per "
                         f"robot-step over {steps} steps, malloc'd < {MALLOC_GROWTH_LIMIT:g} bytes per step over the "
                         f"last {late})",
                         per < 1.0 and malloc < MALLOC_GROWTH_LIMIT, f"{per:.3f} B, {malloc:.1f} B"))
    for v in results.get("video", []):
        limit = TARGET_VIDEO_FPS.get(v["robots"])
        if limit is not None:
            rows.append((f"video, {v['robots']} robots: >= {limit:g} frames/s end to end",
                         v["end_to_end_fps"] >= limit, f"{v['end_to_end_fps']:.3g} fps"))
    return rows


def markdown(results: dict) -> str:
    """The results as Markdown: machine, per-N table, stage medians, video, targets."""
    m = results["machine"]
    lines = [f"Measured on {m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB, {m['system']}; Python "
             f"{m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, pymunk {m['pymunk']} "
             f"({_how(results)}, {results['robots'][0]['steps'] if results['robots'] else 0} "
             f"timed steps per N, medians, best of {results['robots'][0].get('repeats', 1) if results['robots'] else 1} runs per N).", ""]
    if results["robots"]:
        lines += ["| N | edges | total ms | steps/s | us/robot-step | physics floor ms | total / floor | "
                  "safety ms | KB/robot: total | pymunk | ours | recorder | contacts |",
                  "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in results["robots"] + results.get("packed", []):
            lines.append(
                f"| {_label(r)} | {r['edges']} | {r['total']['median_ms']:.3g} | {r['steps_per_second']:.0f} | "
                f"{r['us_per_robot_step']:.3g} | {r['physics_floor']['median_ms']:.3g} | {r['ratio']:.3g} | "
                f"{r['stages']['safety']['median_ms']:.3g} | {_memory(r)} | {r['robot_contacts']} |")
        lines += ["", "Memory is the peak resident set of the N's own process beyond what it held before building "
                  "the simulation, per robot: total = pymunk + ours + recorder; pymunk is its bodies, shapes and "
                  "joints measured alone in a fresh process; ours is the rest (arrays, neighbour list, graph "
                  "analysis at start-up); the recorder's preallocated arrays are listed apart (`[record] every`). "
                  f"Below {MEMORY_FROM} robots resident memory per robot is page-size noise (a 4 KB page is "
                  "400 B per robot at N = 10, and the figure can even come out below zero): not shown."]
        slopes = ours_slopes(results["robots"])
        if slopes:
            lines[-1] += (" Ours as a slope between two N, what each further robot adds whatever is paid once "
                          "per process: " + ", ".join(f"{a} to {b}: {v / 1024:.2f} KB" for a, b, v in slopes) + ".")
        least = [r for r in results["robots"] if r.get("pymunk_least_bytes_per_robot") is not None]
        if least:
            r = max(least, key=lambda r: r["robots"])
            lines[-1] += (f" For scale, the leanest robots pymunk can hold (one dynamic body and one circle each, no "
                          f"control body or joints) take {r['pymunk_least_bytes_per_robot'] / 1024:.2f} KB per robot "
                          f"at N = {r['robots']} by themselves.")
        lines += ["", "Median ms per stage (25th-75th percentile):", "",
                  "| N | " + " | ".join(STAGES) + " |", "|---:|" + "---:|" * len(STAGES)]
        for r in results["robots"] + results.get("packed", []):
            cells = [f"{s['median_ms']:.3g} ({s['p25_ms']:.2g}-{s['p75_ms']:.2g})"
                     for s in (r["stages"][name] for name in STAGES)]
            lines.append(f"| {_label(r)} | " + " | ".join(cells) + " |")
    if results.get("packed"):
        lines += ["", "Late in the run, once the robots have packed into clusters (the safety filter is then active "
                  "for most robots and every robot has a dozen neighbours within its safety range):", "",
                  "| N | after | edges | total ms | " + " | ".join(STAGES) + " | safety active | contacts | "
                  "ours KB/robot |",
                  "|---:|---:|---:|---:|" + "---:|" * len(STAGES) + "---:|---:|---:|"]
        for r in results["packed"]:
            ours = r.get("pipeline_bytes_per_robot")
            lines.append(f"| {r['robots']} | {r['after_s']:g} s | {r['edges']} | {r['total']['median_ms']:.3g} | "
                         + " | ".join(f"{r['stages'][name]['median_ms']:.3g}" for name in STAGES)
                         + f" | {r['safety_active_fraction']:.0%} | {r['robot_contacts']} | "
                         + ("-" if ours is None or r["robots"] < MEMORY_FROM else f"{ours / 1024:.2f}") + " |")
        lines += ["", "(ours KB/robot there: the peak resident set of that process beyond pymunk and the recorder, "
                  "as in the main table, but over the whole run up to the packed state, where every robot has "
                  "four times the spread start's edges.)"]
    if results.get("whole"):
        lines += ["", "Whole runs of the shipped swarm worlds, as a user runs them (`robotsim run WORLD --no-video`, "
                  "a fresh process: start-up, the whole simulated time, packed clusters included, the recorder and "
                  "the summary):", "", "| world | simulated s | wall s | wall s per simulated s |",
                  "|---|---:|---:|---:|"]
        for w in results["whole"]:
            lines.append(f"| {w['world']} | {w['simulated_s']:g} | {w['wall_s']:.1f} | {w['wall_per_simulated_s']:.2f} |")
    if results.get("cameras"):
        lines += ["", "Cameras (a 120-degree field of view and line of sight past bodies, robotsim.vision) against the "
                  "same world without, side by side in one process (ms per control step, medians):", "",
                  "| N | state | without | with cameras | ratio | ratio per repeat | edges seen / graph (hidden) |",
                  "|---:|---|---:|---:|---:|---|---|"]
        for r in results["cameras"]:
            repeats = ", ".join(f"{x:.2f}" for x in r.get("repeat_ratios", [r["ratio"]]))
            lines.append(f"| {r['robots']} | {_camera_state(r)} | {r['plain']['median_ms']:.3f} | "
                         f"{r['cameras']['median_ms']:.3f} | "
                         f"{r['ratio']:.2f} | {repeats} | {r['seen_edges']} / {r['graph_edges']} "
                         f"({r['occluded_edges']}) |")
    if results.get("startup") or results.get("jit"):
        lines += ["", "Start-up and compiled kernels (fresh processes, wall seconds):", ""]
        for kind, r in (results.get("startup") or {}).items():
            lines.append(f"- `{r['command']}`: {r['best_s']:.2f} s (best of {len(r['walls_s'])}; the kernels' "
                         f"cache warm)")
        jit = results.get("jit")
        if jit:
            lines.append(f"- JIT: the first control step of the first process on a machine compiles the kernels "
                         f"({jit['compile_s']:.1f} s); the next process loads them from numba's cache (its first step "
                         f"{jit['cached_first_step_s'] * 1e3:.0f} ms against {jit['cached_next_step_s'] * 1e3:.1f} ms "
                         f"for the next). `robotsim run {STARTUP_WORLD} --no-video` on an empty cache: "
                         f"{jit['cold_run_s']:.2f} s, then {jit['cached_run_s']:.2f} s in a second process.")
    if results.get("video"):
        v0 = results["video"][0]
        lines += ["", f"Video at {v0['size'][0]} x {v0['size'][1]}, libx264 preset `{v0['preset']}` (frames/s):", "",
                  "| robots | draw | convert | encode | end to end |", "|---:|---:|---:|---:|---:|"]
        for v in results["video"]:
            lines.append(f"| {v['robots']} | {v['draw_fps']:.0f} | {v['convert_fps']:.0f} | {v['encode_fps']:.0f} | "
                         f"{v['end_to_end_fps']:.0f} |")
    targets = check_targets(results)
    if targets:
        lines += ["", "| target | measured | met |", "|---|---:|:---:|"]
        for name, met, measured in targets:
            lines.append(f"| {name} | {measured} | {'yes' if met else 'no'} |")
    return "\n".join(lines) + "\n"


def _how(results: dict) -> str:
    runs = results.get("runs", 1)
    if runs > 1:
        return f"{runs} runs of `python tools/bench.py` taken apart, merged with `--from-json`"
    return "`python tools/bench.py --update-docs`"


def _label(r: dict) -> str:
    """The N cell of a table row: the robot count, and for the packed timing when it was taken."""
    return f"{r['robots']} packed ({r['after_s']:g} s)" if "after_s" in r else str(r["robots"])


MEMORY_FROM = 100  # fewer robots: a page (4 KB) is 400 B per robot at N = 10, so per-robot memory is noise


def ours_slopes(rows: list[dict]) -> list[tuple[int, int, float]]:
    """(N1, N2, bytes per robot) of ours between consecutive robot counts from MEMORY_FROM on: the rise of
    ours from N1 to N2 robots over N2 - N1. Whatever a process pays once (code paged in, library state)
    cancels out, which the per-robot figure of one N divides among its robots instead."""
    held = sorted((r["robots"], r["pipeline_bytes_per_robot"] * r["robots"]) for r in rows
                  if r["robots"] >= MEMORY_FROM and r.get("pipeline_bytes_per_robot") is not None
                  and "after_s" not in r)
    return [(a, b, (held_b - held_a) / (b - a)) for (a, held_a), (b, held_b) in zip(held, held[1:]) if b > a]


def _memory(r: dict) -> str:
    """Cells total | pymunk | ours | recorder, in KB per robot ("-" below MEMORY_FROM robots)."""
    n = max(r["robots"], 1)
    if "after_s" in r:  # the packed timing: its peak is the run's, the memory columns belong to the spread rows
        return " | ".join(("-",) * 4)
    if n < MEMORY_FROM:
        return " | ".join(("-", "-", "-", f"{r['recorder_bytes'] / n / 1024:.2f}"))
    total = r["peak_bytes"] / n
    pymunk = r.get("pymunk_bytes_per_robot")
    ours = r.get("pipeline_bytes_per_robot")
    cell = (lambda v: "-" if v is None else f"{v / 1024:.2f}")
    return " | ".join((cell(total), cell(pymunk), cell(ours), cell(r["recorder_bytes"] / n)))


def update_block(path: Path, table: str) -> bool:
    """Replace the text between the bench markers in `path`; False if the file has no markers."""
    if not path.is_file():
        return False
    text = path.read_text()
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        return False
    path.write_text(pattern.sub(lambda _: f"{BEGIN}\n{table}{END}", text))
    return True


def _child(kind: str, n: int, args: argparse.Namespace, *more: str) -> dict:
    """Run one measurement in a fresh process (clean peak memory), return its JSON; `more`: further arguments."""
    command = [sys.executable, str(Path(__file__).resolve()), f"--one-{kind}", str(n), "--steps", str(args.steps),
               "--warmup", str(args.warmup), "--seed", str(args.seed), "--frames", str(args.frames),
               "--extra", str(getattr(args, "extra", 0)), *more]
    env = dict(os.environ, SDL_VIDEODRIVER=os.environ.get("SDL_VIDEODRIVER", "dummy"))
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"bench of {kind} N = {n} failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _fastest(n: int, args: argparse.Namespace) -> tuple[dict, list[dict]]:
    """The same seeded run in `args.repeat` fresh processes; the quickest (lowest median) and all of them.
    As timeit does: other load on the machine only ever adds time."""
    runs = [_child("robots", n, args) for _ in range(max(1, args.repeat))]
    return min(runs, key=lambda run: run["total"]["median_ms"]), runs


def merge(runs: list[dict]) -> dict:
    """Several saved benchmark results as one: per N the run with the lowest median (its floor the lowest of
    all, its repeats counted together), per packed N the quickest, per video size the fastest end to end.
    A shared machine's load only ever adds time, so more runs only bring the figures nearer its speed."""
    if len(runs) == 1:
        return runs[0]
    merged = {"machine": runs[0]["machine"], "robots": [], "packed": [], "video": [],
              "runs": sum(run.get("runs", 1) for run in runs)}
    for n in sorted({r["robots"] for run in runs for r in run.get("robots", [])}):
        same = [r for run in runs for r in run.get("robots", []) if r["robots"] == n]
        best = dict(min(same, key=lambda r: r["total"]["median_ms"]))
        best["physics_floor"] = min((r["physics_floor"] for r in same), key=lambda f: f["median_ms"])
        floor = best["physics_floor"]["median_ms"]
        best["ratio"] = best["total"]["median_ms"] / floor if floor > 0 else None
        best["repeats"] = sum(r.get("repeats", 1) for r in same)
        best["repeat_medians_ms"] = [m for r in same for m in r.get("repeat_medians_ms", [r["total"]["median_ms"]])]
        merged["robots"].append(best)
    for n in sorted({r["robots"] for run in runs for r in run.get("packed", [])}):
        same = [r for run in runs for r in run.get("packed", []) if r["robots"] == n]
        merged["packed"].append(min(same, key=lambda r: r["total"]["median_ms"]))
    for key in sorted({(r["robots"], r.get("after_s", 0.0)) for run in runs for r in run.get("cameras", [])}):
        same = [r for run in runs for r in run.get("cameras", []) if (r["robots"], r.get("after_s", 0.0)) == key]
        best = dict(min(same, key=lambda r: r["cameras"]["median_ms"]))
        best["repeat_ratios"] = [x for r in same for x in r.get("repeat_ratios", [r["ratio"]])]
        merged.setdefault("cameras", []).append(best)
    for name in sorted({w["world"] for run in runs for w in run.get("whole", [])}):
        merged.setdefault("whole", []).append(min((w for run in runs for w in run.get("whole", []) if w["world"] == name),
                                                  key=lambda w: w["wall_s"]))
    for run in runs:
        for kind, r in (run.get("startup") or {}).items():
            best = merged.setdefault("startup", {}).get(kind)
            if best is None or r["best_s"] < best["best_s"]:
                merged["startup"][kind] = r
        if run.get("jit") and ("jit" not in merged or run["jit"]["cached_run_s"] < merged["jit"]["cached_run_s"]):
            merged["jit"] = run["jit"]
    for n in sorted({v["robots"] for run in runs for v in run.get("video", [])}):
        same = [v for run in runs for v in run.get("video", []) if v["robots"] == n]
        merged["video"].append(max(same, key=lambda v: v["end_to_end_fps"]))
    return merged


def _compared(run: dict) -> dict[str, float]:
    """The figures of one saved run that a comparison of two builds reads, by name: per row (N, packed N) the
    total, total / floor and each stage's median; whole runs; start-up; a first run on an empty cache."""
    out: dict[str, float] = {}
    for r in run.get("robots", []) + run.get("packed", []):
        label = f"N = {_label(r)}"
        out[f"{label}: total ms"] = r["total"]["median_ms"]
        if r.get("ratio") is not None:
            out[f"{label}: total / floor"] = r["ratio"]
        for name in STAGES:
            out[f"{label}: {name} ms"] = r["stages"][name]["median_ms"]
    for w in run.get("whole", []):
        out[f"{w['world']}: wall s"] = w["wall_s"]
    for kind, r in (run.get("startup") or {}).items():
        out[f"start-up, {kind}: wall s"] = r["best_s"]
    if run.get("jit"):
        out["first run, empty compile cache: wall s"] = run["jit"]["cold_run_s"]
    return out


def compare(bases: list[dict], news: list[dict]) -> str:
    """Two builds side by side as Markdown: for every figure both measured, the medians over the runs of each
    and the median of the pairs' new / base ratios with their range. Pair k is bases[k] against news[k],
    measured in turn on one machine, so the machine's drift cancels within a pair rather than across them."""
    if not bases or len(bases) != len(news):
        raise ValueError(f"--compare needs as many base runs as new ones (got {len(bases)} and {len(news)})")
    base, new = [_compared(run) for run in bases], [_compared(run) for run in news]
    names = [name for name in base[0] if all(name in run for run in base + new)]
    lines = [f"{len(bases)} pairs of runs, base and new in turn; medians over the runs, and the median of the "
             "pairs' new / base with its range:", "", "| figure | base | new | new / base |", "|---|---:|---:|---:|"]
    for name in names:
        ratios = sorted(n[name] / b[name] for b, n in zip(base, new, strict=True) if b[name] > 0)
        spread = f" ({ratios[0]:.3g}-{ratios[-1]:.3g})" if len(ratios) > 1 else ""
        ratio = f"{float(np.median(ratios)):.3g}{spread}" if ratios else "-"
        lines.append(f"| {name} | {float(np.median([b[name] for b in base])):.3g} | "
                     f"{float(np.median([n[name] for n in new])):.3g} | {ratio} |")
    return "\n".join(lines) + "\n"


def _stage_text(r: dict) -> str:
    return ", ".join(f"{k} {v['median_ms']:.3f}" for k, v in r["stages"].items())


def _sizes(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def main(argv: list[str] | None = None) -> int:
    keep_freed_arrays()  # as the command line does: the bench times what `robotsim run` runs
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", type=_sizes, default=list(DEFAULT_ROBOTS), help="comma-separated N")
    p.add_argument("--steps", type=int, default=200, help="timed control steps per N")
    p.add_argument("--warmup", type=int, default=20, help="untimed control steps first")
    p.add_argument("--repeat", type=int, default=3,
                   help="fresh processes per N; the one with the lowest median is kept (shared machines are noisy)")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--packed", type=_sizes, default=[1000],
                   help="N also timed late in the run, once clusters have packed ('' for none)")
    p.add_argument("--packed-after", type=float, default=20.0, help="s of simulated time before the packed timing")
    p.add_argument("--growth-steps", type=int, default=2000,
                   help="untimed steps after the packed timing, over which resident growth per step is judged")
    p.add_argument("--cameras", type=_sizes, default=None,
                   help="N timed with cameras (field of view, line of sight) against without, side by side "
                        "(default: those of --robots with a target; '' for none)")
    p.add_argument("--video", type=_sizes, default=list(VIDEO_ROBOTS), help="robots for the video bench ('' for none)")
    p.add_argument("--frames", type=int, default=180, help="frames per video measurement")
    p.add_argument("--whole", type=lambda t: [w for w in t.split(",") if w], default=list(WHOLE_WORLDS),
                   help="shipped worlds timed as whole `robotsim run --no-video` processes ('' for none)")
    p.add_argument("--no-startup", action="store_true", help="skip the start-up and JIT measurements")
    p.add_argument("--json", help="write the results here")
    p.add_argument("--from-json", help="load results instead of measuring; several files (comma-separated) are "
                                        "merged, the quickest run per N kept, as --repeat does within one run")
    p.add_argument("--markdown", action="store_true", help="print Markdown tables")
    p.add_argument("--compare", nargs=2, metavar=("BASE", "NEW"),
                   help="compare two builds from saved runs (each comma-separated, pair k = BASE's k-th against "
                        "NEW's k-th, measured in turn): medians and the pairs' new / base ratios")
    p.add_argument("--update-docs", action="store_true",
                   help=f"rewrite the tables between the bench markers in {DOCS_TABLE}")
    p.add_argument("--one-robots", type=int, help=argparse.SUPPRESS)
    p.add_argument("--extra", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--one-cameras", type=int, help=argparse.SUPPRESS)
    p.add_argument("--after", type=float, default=0.0, help=argparse.SUPPRESS)  # --one-cameras' starting state
    p.add_argument("--one-video", type=int, help=argparse.SUPPRESS)
    p.add_argument("--one-physics", type=int, help=argparse.SUPPRESS)
    p.add_argument("--one-least", type=int, help=argparse.SUPPRESS)
    p.add_argument("--one-jit", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one_robots is not None:
        print(json.dumps(bench_robots(args.one_robots, steps=args.steps, warmup=args.warmup, seed=args.seed,
                                      extra=args.extra)))
        return 0
    if args.one_cameras is not None:
        print(json.dumps(bench_cameras(args.one_cameras, steps=args.steps, warmup=args.warmup, seed=args.seed,
                                       after=args.after)))
        return 0
    if args.one_physics is not None:
        print(json.dumps({"physics_bytes": physics_bytes(args.one_physics, seed=args.seed)}))
        return 0
    if args.one_least is not None:
        print(json.dumps({"least_bytes": least_pymunk_bytes(args.one_least, seed=args.seed)}))
        return 0
    if args.one_jit is not None:
        print(json.dumps(jit_steps(args.one_jit)))
        return 0
    if args.one_video is not None:
        print(json.dumps(bench_video(args.one_video, frames=args.frames, seed=args.seed)))
        return 0
    if args.compare:
        runs = [[json.loads(Path(path).read_text()) for path in paths.split(",") if path] for paths in args.compare]
        try:
            print(compare(*runs), end="")
        except ValueError as error:
            print(f"bench: {error}", file=sys.stderr)
            return 2
        return 0
    if args.from_json:
        results = merge([json.loads(Path(path).read_text()) for path in args.from_json.split(",") if path])
    else:
        results = {"machine": machine(), "robots": [], "video": []}

        @functools.cache
        def pymunk_bytes(n: int) -> int:  # pymunk's objects alone at n robots, in a fresh process (once per n)
            return _child("physics", n, args)["physics_bytes"]

        def split_memory(r: dict, n: int) -> None:  # ours = the run's per-robot peak beyond pymunk's share
            r["pymunk_bytes_per_robot"] = pymunk_bytes(n) / max(n, 1)
            r["pipeline_bytes_per_robot"] = r["bytes_per_robot"] - r["pymunk_bytes_per_robot"]

        for n in args.robots:
            r, runs = _fastest(n, args)
            r["physics_floor"] = min((run["physics_floor"] for run in runs), key=lambda f: f["median_ms"])
            floor = r["physics_floor"]["median_ms"]
            r["ratio"] = r["total"]["median_ms"] / floor if floor > 0 else None
            r["repeats"] = len(runs)
            r["repeat_medians_ms"] = [run["total"]["median_ms"] for run in runs]
            split_memory(r, n)
            if n >= MEMORY_FROM:  # what any pymunk robot costs at least: the floor under the memory target
                r["pymunk_least_bytes_per_robot"] = _child("least", n, args)["least_bytes"] / n
            results["robots"].append(r)
            print(f"N = {n:>6}: {r['total']['median_ms']:8.3f} ms/step ({r['steps_per_second']:7.0f} steps/s, "
                  f"{r['us_per_robot_step']:.2f} us/robot-step), physics floor {r['physics_floor']['median_ms']:.3f} ms, "
                  f"ratio {r['ratio']:.2f}, " + _stage_text(r) + f", {r['bytes_per_robot'] / 1024:.2f} KB/robot, contacts {r['robot_contacts']}",
                  file=sys.stderr, flush=True)
        results["packed"] = []
        for n in args.packed:
            late = argparse.Namespace(**vars(args))
            late.warmup = int(round(args.packed_after / DT))
            late.extra = args.growth_steps
            r, _ = _fastest(n, late)
            r["after_s"] = args.packed_after
            split_memory(r, n)
            results["packed"].append(r)
            print(f"N = {n:>6} after {args.packed_after:g} s: {r['total']['median_ms']:8.3f} ms/step, "
                  + _stage_text(r) + f", safety active {r['safety_active_fraction']:.2f}, contacts {r['robot_contacts']}",
                  file=sys.stderr, flush=True)
        results["cameras"] = []
        cameras = args.cameras if args.cameras is not None else [n for n in args.robots if n in TARGET_CAMERA_RATIO]
        for n in cameras:
            for after in (0.0, args.packed_after):  # the spread start, and the packed crowd where most bodies block
                runs = [_child("cameras", n, args, "--after", str(after)) for _ in range(max(1, args.repeat))]
                r = dict(min(runs, key=lambda run: run["cameras"]["median_ms"]))
                r["repeat_ratios"] = [run["ratio"] for run in runs]
                results["cameras"].append(r)
                print(f"N = {n:>6} cameras, {_camera_state(r)}: {r['cameras']['median_ms']:.3f} ms/step against "
                      f"{r['plain']['median_ms']:.3f} without, ratio {r['ratio']:.2f} (repeats "
                      f"{', '.join(f'{x:.2f}' for x in r['repeat_ratios'])}); {r['seen_edges']} of "
                      f"{r['graph_edges']} edges seen, {r['occluded_edges']} hidden", file=sys.stderr, flush=True)
        results["whole"] = []
        for name in args.whole:
            w = bench_whole(name)
            results["whole"].append(w)
            print(f"{name}: {w['wall_s']:.1f} s wall for {w['simulated_s']:g} s simulated "
                  f"({w['wall_per_simulated_s']:.2f} s per simulated s)", file=sys.stderr, flush=True)
        if not args.no_startup:
            results["startup"] = bench_startup(repeat=max(1, args.repeat) + 2)
            results["jit"] = bench_jit()
            print("start-up: " + ", ".join(f"{k} {v['best_s']:.2f} s" for k, v in results["startup"].items())
                  + f"; JIT compile {results['jit']['compile_s']:.1f} s, cached first step "
                  f"{results['jit']['cached_first_step_s'] * 1e3:.1f} ms", file=sys.stderr, flush=True)
        for n in args.video:
            v = max((_child("video", n, args) for _ in range(max(1, args.repeat))),
                    key=lambda run: run["end_to_end_fps"])
            results["video"].append(v)
            print(f"video {n} robots: draw {v['draw_fps']:.0f} fps, convert {v['convert_fps']:.0f}, encode "
                  f"{v['encode_fps']:.0f}, end to end {v['end_to_end_fps']:.0f}", file=sys.stderr, flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    table = markdown(results)
    if args.markdown:
        print(table, end="")
    else:
        for name, met, measured in check_targets(results):
            print(f"{'met    ' if met else 'NOT MET'}  {name}: {measured}")
        for a, b, slope in ours_slopes(results.get("robots", [])):
            print(f"ours as a slope, N = {a} to {b}: {slope / 1024:.2f} KB per further robot")
    if args.update_docs:
        if not update_block(ROOT / DOCS_TABLE, table):
            print(f"bench: {DOCS_TABLE}: no {BEGIN} ... {END} block to rewrite", file=sys.stderr)
            return 1
        print(f"updated {DOCS_TABLE}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
