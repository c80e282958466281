"""`[controller]` (the common keys and the law's declared parameters) and `[leader]` (the leader's trajectory)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..world import (
    COMMON_CONTROLLER_KEYS,
    TRAJECTORY_KINDS,
    ControllerSpec,
    RobotSpec,
    SimSpec,
    TrajectorySpec,
    frozen_array,
)
from .reader import Table, fmt, pair
from .robots import group_of

__all__ = ["load_controller"]

_CONTROLLER_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(ControllerSpec)}


def _load_trajectory(top: Table, robots: RobotSpec, leader: int, speed: float) -> TrajectorySpec | None:
    if not top.has("leader"):
        return None
    outer = top.table("leader", ("trajectory",))
    if not outer.has("trajectory"):
        raise outer.error("trajectory",
                          "is required in [leader] (a table with kind = line | circle | figure_eight | waypoints)")
    probe = outer.table("trajectory",
                        ("kind", "heading", "speed", "center", "radius", "size", "period", "points", "loop"))
    kind = probe.string("kind", required=True, choices=TRAJECTORY_KINDS)
    allowed = {"line": ("kind", "heading", "speed"), "circle": ("kind", "center", "radius", "speed"),
               "figure_eight": ("kind", "center", "size", "period"),
               "waypoints": ("kind", "points", "speed", "loop")}[kind]
    table = Table(top.source, "leader.trajectory", probe.data, allowed)
    if kind == "line":
        return TrajectorySpec(kind=kind, heading=table.number("heading", float(robots.headings[leader])),
                              speed=table.number("speed", speed, minimum=0.0))
    if kind == "circle":
        return TrajectorySpec(kind=kind, center=pair(table.vector("center", required=True)),
                              radius=table.number("radius", required=True, minimum=0.0, strict_min=True),
                              speed=table.number("speed", speed, minimum=0.0))
    if kind == "figure_eight":
        size = table.vector("size", required=True)
        if min(size) <= 0:
            raise table.error("size", f"must be two positive half-extents [ax, ay] in m, got {list(size)}")
        return TrajectorySpec(kind=kind, center=pair(table.vector("center", required=True)), size=pair(size),
                              period=table.number("period", required=True, minimum=0.0, strict_min=True))
    points = tuple(pair(p) for p in table.vectors("points", required=True, minimum_count=1))
    return TrajectorySpec(kind=kind, points=points, speed=table.number("speed", speed, minimum=0.0, strict_min=True),
                          loop=table.boolean("loop", False))


def load_controller(top: Table, robots: RobotSpec, sim: SimSpec) -> tuple[ControllerSpec, np.ndarray]:
    """[controller] (and [leader]), and the robots' leader mask: the file's roles, or the law's leader."""
    from ..laws.registry import find  # numpy only; a user's MODULE:NAME is imported here

    raw = top.data.get("controller", {})
    probe = Table(top.source, "controller", raw, tuple(raw) if isinstance(raw, dict) else ())
    kind = probe.string("kind", _CONTROLLER_DEFAULTS["kind"])
    assert kind is not None
    law = find(kind, top.source)
    table = Table(top.source, "controller", raw, COMMON_CONTROLLER_KEYS + tuple(p.name for p in law.parameters))
    gain = table.number("gain", _CONTROLLER_DEFAULTS["gain"], minimum=0.0, strict_min=True, maximum=1e4)
    lookahead = table.number("lookahead", _CONTROLLER_DEFAULTS["lookahead"], minimum=0.0, strict_min=True)
    period = table.number("period", _CONTROLLER_DEFAULTS["period"], minimum=0.0, strict_min=True)
    if period is not None:
        ratio = period / sim.control_dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
            raise table.error("period", f"must be a whole multiple of sim.control_dt = {fmt(sim.control_dt)}, "
                                        f"got {fmt(period)}")
    params = {p.name: _read_parameter(table, p) for p in law.parameters}
    params = law.configure(params, table, robots)
    mask = robots.leader_mask
    leader = -1
    trajectory = None
    if law.has_leader:
        leader = int(params["leader"])
        trajectory = _load_trajectory(top, robots, leader, float(params.get("speed", 0.2)))
        if not mask.any():
            chosen = np.zeros(robots.count, dtype=bool)
            chosen[leader] = True
            mask = frozen_array(chosen, bool)
    elif top.has("leader"):
        raise top.error("leader", f"is only used with controller.kind = 'leader_follower' or another law with a "
                                  f"leader (this world is '{kind}')")
    elif mask.any():
        raise top.error_at(f"robots[{group_of(top, int(np.argmax(mask)))}].role",
                           f"a robot has role = 'leader', but controller.kind is '{kind}'")
    return ControllerSpec(kind=kind, gain=gain, lookahead=lookahead, period=period, params=params, leader=leader,
                          trajectory=trajectory), mask


def _read_parameter(table: Table, parameter: Any) -> Any:
    """One declared law parameter (robotsim.laws.Parameter) from `[controller]`, checked like every key."""
    p = parameter
    name, kind = p.name, p.kind
    if kind is float:
        value: Any = table.number(name, p.default, minimum=p.minimum, maximum=p.maximum, strict_min=p.strict_min)
    elif kind is int:
        value = table.integer(name, p.default, minimum=None if p.minimum is None else int(p.minimum))
        if value is not None and p.maximum is not None and value > p.maximum:
            raise table.error(name, f"must be <= {fmt(p.maximum)}, got {value}")
    elif kind is bool:
        value = table.boolean(name, p.default)
    elif kind is str:
        value = table.string(name, p.default, choices=p.choices)
    elif kind == "vectors":
        value = table.vectors(name)
    else:
        raise TypeError(f"law parameter {name}: unknown kind {kind!r} (float, int, bool, str or 'vectors')")
    if p.check is not None and table.has(name):
        message = p.check(value)
        if message:
            raise table.error(name, message)
    return value
