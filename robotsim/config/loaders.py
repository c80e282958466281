"""`from_dict`: a parsed world (the dict TOML gives) to a validated `World`, one table at a time.

The robots (with their placement) and the controller (with the law's own parameters and the leader's
trajectory) have their own modules; the smaller tables are read here.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..world import (
    FAULT_CHANNELS,
    GRAPH_KINDS,
    SAFETY_SENSORS,
    ArenaSpec,
    GraphSpec,
    RecordSpec,
    RenderSpec,
    RingSpec,
    SafetySpec,
    SensingSpec,
    SimSpec,
    World,
)
from . import limits
from .controller import load_controller
from .reader import Table, describe, fmt
from .robots import load_robots

__all__ = ["from_dict", "TOP_KEYS"]

TOP_KEYS = ("name", "seed", "sim", "arena", "robot", "robots", "obstacles", "graph", "controller", "leader",
            "safety", "sensing", "render", "record")


def from_dict(data: dict[str, Any], *, source: str = "<dict>") -> World:
    """Validate a world given as the dict a TOML file parses to."""
    if isinstance(data, dict) and "world" in data and "robots" not in data:
        raise ConfigError.at(source, "world", f"unknown key; this looks like a sweep file (it names a world "
                                              f"to vary): run it with robotsim sweep {source}")
    top = Table(source, "", data, TOP_KEYS)
    name = top.string("name", default=None) or os.path.splitext(os.path.basename(source))[0]
    seed = top.integer("seed", default=0, minimum=0, maximum=limits.MAX_SEED)

    sim = _load_sim(top)
    arena = _load_arena(top)
    safety = _load_safety(top)  # before the robots: random placement keeps the safety margin
    sensing = _load_sensing(top)  # before the robots: a group without its own delay has [sensing] delay
    _check_ring_faults(top, safety, sensing)
    robots = load_robots(top, arena, seed, safety, sensing.delay, sensing)
    graph = _load_graph(top, robots.count)
    controller, leader_mask = load_controller(top, robots, sim)
    if leader_mask is not robots.leader_mask:
        robots = dataclasses.replace(robots, leader_mask=leader_mask)
    render = _load_render(top, sim)
    record = _load_record(top, sim, robots.count)
    return World(name=name, seed=seed, source=source, sim=sim, arena=arena, robots=robots, graph=graph,
                 controller=controller, safety=safety, sensing=sensing, render=render, record=record)


def _load_record(top: Table, sim: SimSpec, count: int) -> RecordSpec:
    """[record]: `every` as given, refused if the rows it keeps would not fit limits.MAX_RECORD_BYTES; without it,
    every control step, or the smallest decimation that fits (`chosen` says so, for a note)."""
    table = top.table("record", ("every",))
    per_row = count * limits.RECORD_BYTES_PER_ROBOT + limits.RECORD_BYTES_PER_ROW

    def size(every: int) -> int:
        return (sim.control_steps // every + 1) * per_row

    if table.has("every"):
        every = table.integer("every", 1, minimum=1)
        if size(every) > limits.MAX_RECORD_BYTES:
            fits = _smallest_every(sim.control_steps, per_row)
            raise table.error("every", f"keeps {sim.control_steps // every + 1} rows of {count} robots "
                                       f"({size(every) / 2**20:.0f} MiB), over the recorder's limit of "
                                       f"{limits.MAX_RECORD_BYTES // 2**20} MiB; set every >= {fits}")
        return RecordSpec(every=every)
    if size(1) <= limits.MAX_RECORD_BYTES:
        return RecordSpec(every=1)
    return RecordSpec(every=_smallest_every(sim.control_steps, per_row), chosen=True)


def _smallest_every(control_steps: int, per_row: int) -> int:
    """The smallest `every` whose rows (control_steps // every + 1) of `per_row` bytes fit limits.MAX_RECORD_BYTES."""
    rows = max(1, limits.MAX_RECORD_BYTES // per_row - 1)
    every = max(1, -(-control_steps // rows))
    while (control_steps // every + 1) * per_row > limits.MAX_RECORD_BYTES:
        every += 1
    return every


def _load_sim(top: Table) -> SimSpec:
    table = top.table("sim", ("dt", "duration", "control_dt"))
    dt = table.number("dt", 0.01, minimum=0.0, strict_min=True, maximum=1.0)
    duration = table.number("duration", 20.0, minimum=0.0, strict_min=True, maximum=1e7)
    control_dt = table.number("control_dt", dt, minimum=0.0, strict_min=True)
    ratio = control_dt / dt
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise table.error("control_dt", f"must be a whole multiple of sim.dt = {fmt(dt)}, got {fmt(control_dt)}")
    if duration < control_dt:
        raise table.error("duration", f"must be at least one control step ({fmt(control_dt)} s), got {fmt(duration)}")
    if duration / dt > limits.MAX_PHYSICS_STEPS:
        raise table.error("duration", f"{fmt(duration)} s at dt = {fmt(dt)} s is {duration / dt:.3g} physics "
                                      f"steps, over the limit of {limits.MAX_PHYSICS_STEPS:.0e}; shorten it to "
                                      f"<= {fmt(limits.MAX_PHYSICS_STEPS * dt)} s or raise dt")
    return SimSpec(dt=dt, duration=duration, control_dt=control_dt)


def _load_arena(top: Table) -> ArenaSpec:
    table = top.table("arena", ("width", "height", "walls"))
    width = table.number("width", 10.0, minimum=0.0, strict_min=True, maximum=1e6)
    height = table.number("height", 10.0, minimum=0.0, strict_min=True, maximum=1e6)
    walls = table.boolean("walls", True)
    obstacles = []
    raw = top.data.get("obstacles", [])
    if not isinstance(raw, list):
        raise top.error("obstacles", "must be an array of tables ([[obstacles]])")
    for k, item in enumerate(raw):
        obstacle = Table(top.source, f"obstacles[{k}]", item, ("center", "radius"))
        cx, cy = obstacle.vector("center", required=True)
        radius = obstacle.number("radius", minimum=0.0, strict_min=True, required=True)
        if not (0 <= cx <= width and 0 <= cy <= height):
            raise obstacle.error("center", f"({fmt(cx)}, {fmt(cy)}) is outside the arena "
                                           f"{fmt(width)} x {fmt(height)} m")
        obstacles.append((cx, cy, radius))
    return ArenaSpec(width=width, height=height, walls=walls, obstacles=tuple(obstacles))


def _load_graph(top: Table, count: int) -> GraphSpec:
    probe = top.table("graph", ("kind", "edges", "directed", "weights", "radius", "p", "branching"))
    kind = probe.string("kind", "complete", choices=GRAPH_KINDS)
    allowed = {
        "explicit": ("kind", "edges", "directed", "weights"),
        "complete": ("kind", "directed"),
        "ring": ("kind", "directed"),
        "path": ("kind", "directed"),
        "star": ("kind", "directed"),
        "tree": ("kind", "branching"),
        "random": ("kind", "p", "directed"),
        "proximity": ("kind", "radius"),
    }[kind]
    table = Table(top.source, "graph", probe.data, allowed)
    directed = table.boolean("directed", kind == "tree")
    edges = weights = None
    radius = p = None
    branching = 2
    if kind == "explicit":
        raw = table.data.get("edges")
        if raw is None:
            raise table.error("edges", "is required for kind = 'explicit' (a list of [i, j] robot numbers)")
        if not isinstance(raw, list):
            raise table.error("edges", f"must be a list of [i, j] pairs, got {describe(raw)}")
        rows = []
        for k, pair in enumerate(raw):
            if (not isinstance(pair, list) or len(pair) != 2
                    or any(isinstance(v, bool) or not isinstance(v, int) for v in pair)):
                raise table.error_at(f"graph.edges[{k}]",
                                     f"must be a pair of robot numbers [i, j], got {describe(pair)}")
            i, j = pair
            for v in (i, j):
                if not 0 <= v < count:
                    raise table.error_at(f"graph.edges[{k}]",
                                         f"names robot {v}, but robots are numbered 0..{count - 1}")
            if i == j:
                raise table.error_at(f"graph.edges[{k}]", f"is a self-loop [{i}, {j}]")
            rows.append((i, j))
        keys = [tuple(r) if directed else tuple(sorted(r)) for r in rows]
        if len(set(keys)) != len(keys):
            dup = next(k for k, key in enumerate(keys) if keys.index(key) != k)
            raise table.error_at(f"graph.edges[{dup}]", f"repeats the edge {list(rows[dup])}")
        edges = np.array(rows, dtype=np.int64).reshape(-1, 2)
        if table.has("weights"):
            w = table.data["weights"]
            if not isinstance(w, list) or len(w) != len(rows):
                raise table.error("weights", f"must be a list of {len(rows)} positive numbers (one per edge)")
            for k, value in enumerate(w):
                if (isinstance(value, bool) or not isinstance(value, (int, float)) or not (value > 0)
                        or not math.isfinite(value)):
                    raise table.error_at(f"graph.weights[{k}]", f"must be a positive number, got {describe(value)}")
            weights = np.array(w, dtype=float)
        else:
            weights = np.ones(len(rows))
        edges.setflags(write=False)
        weights.setflags(write=False)
    elif kind == "proximity":
        radius = table.number("radius", required=True, minimum=0.0, strict_min=True)
    elif kind == "random":
        p = table.number("p", required=True, minimum=0.0, maximum=1.0)
    elif kind == "tree":
        branching = table.integer("branching", 2, minimum=1)
    return GraphSpec(kind=kind, edges=edges, directed=directed, weights=weights, radius=radius, p=p,
                     branching=branching)


def _load_sensing(top: Table) -> SensingSpec:
    table = top.table("sensing", ("range", "noise", "delay", "dropout", "faults"))
    return SensingSpec(
        range=table.number("range", math.inf, minimum=0.0, strict_min=True),
        noise=table.number("noise", 0.0, minimum=0.0, maximum=1e3),
        delay=table.number("delay", 0.0, minimum=0.0, maximum=1e3),
        dropout=table.number("dropout", 0.0, minimum=0.0, maximum=1.0, strict_max=True),
        faults=table.string("faults", "graph", choices=FAULT_CHANNELS),
    )


RING_FAULTS = ("noise", "delay", "dropout")  # the [safety.ring] keys, named as in [sensing]


def _load_safety(top: Table) -> SafetySpec:
    table = top.table("safety", ("enabled", "margin", "gamma", "range", "robust", "sensor", "ring"))
    ring = table.table("ring", RING_FAULTS)
    return SafetySpec(
        enabled=table.boolean("enabled", True),
        margin=table.number("margin", 0.05, minimum=0.0, maximum=1e3),
        gamma=table.number("gamma", 5.0, minimum=0.0, strict_min=True, maximum=1e4),
        range=table.number("range", None, minimum=0.0, strict_min=True),
        robust=table.boolean("robust", True),
        sensor=table.string("sensor", "ring", choices=SAFETY_SENSORS),
        ring=RingSpec(
            noise=ring.number("noise", 0.0, minimum=0.0, maximum=1e3),
            delay=ring.number("delay", 0.0, minimum=0.0, maximum=1e3),
            dropout=ring.number("dropout", 0.0, minimum=0.0, maximum=1.0, strict_max=True),
        ),
    )


def _check_ring_faults(top: Table, safety: SafetySpec, sensing: SensingSpec) -> None:
    """[safety.ring] states the ring's own faults. With `sensor = "camera"` there is no ring to state them
    for; with `[sensing] faults = "all"` the ring has [sensing]'s faults already, so a [safety.ring] key may
    only repeat its [sensing] value (two different values for one channel would leave one of them ignored)."""
    ring = top.data.get("safety", {}).get("ring", {})  # both tables, as _load_safety checked
    given = [key for key in RING_FAULTS if key in ring]
    if not given:
        return
    where = Table(top.source, "safety.ring", ring, RING_FAULTS)
    if safety.sensor == "camera":
        raise where.error(given[0], "states the ring's faults, but safety.sensor = 'camera' gives the filter no "
                                    "ring (set sensor = 'ring', or remove [safety.ring])")
    if sensing.faults == "all":
        for key in given:
            stated, copied = getattr(safety.ring, key), getattr(sensing, key)
            if stated != copied:
                raise where.error(key, f"is {fmt(stated)}, but [sensing] faults = 'all' gives the ring the "
                                       f"[sensing] {key} = {fmt(copied)}: state the ring's faults once (faults = "
                                       f"'graph' and [safety.ring], or faults = 'all' alone)")


def _load_render(top: Table, sim: SimSpec) -> RenderSpec:
    table = top.table("render", ("width", "height", "fps", "trails", "trail_seconds", "graph", "speedup", "labels",
                                 "cones", "occluded"))
    width = table.integer("width", 1280, minimum=64)
    height = table.integer("height", 720, minimum=64)
    if width > 7680:
        raise table.error("width", f"must be <= 7680, got {width}")
    if height > 4320:
        raise table.error("height", f"must be <= 4320, got {height}")
    fps = table.number("fps", 30.0, minimum=1.0, maximum=240.0)
    speedup = table.number("speedup", 1.0, minimum=0.0, strict_min=True, maximum=1e4)
    frames = sim.duration / speedup * fps
    if frames > limits.MAX_FRAMES:
        raise table.error("speedup", f"{fmt(speedup)} makes {frames:.3g} video frames of {fmt(sim.duration)} s at "
                                     f"{fmt(fps)} fps, over the limit of {limits.MAX_FRAMES:.0e}; set speedup >= "
                                     f"{math.ceil(sim.duration * fps / limits.MAX_FRAMES)}")
    return RenderSpec(
        width=width, height=height, fps=fps,
        trails=table.boolean("trails", True),
        trail_seconds=table.number("trail_seconds", 4.0, minimum=0.0, maximum=1e4),
        graph=table.boolean("graph", True),
        speedup=speedup,
        labels=table.boolean("labels", False) if table.has("labels") else None,
        cones=table.boolean("cones", False) if table.has("cones") else None,
        occluded=table.boolean("occluded", False),
    )
