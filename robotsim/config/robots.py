"""`[robot]` defaults and `[[robots]]` groups to a `RobotSpec`: each group's placement table is read here and
expanded by robotsim.placement; headings, roles, limits, sensing delays and cameras (config.camera) are per
robot, in file order."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import placement
from ..channel import latencies
from ..geometry import wrap_angle
from ..world import PLACEMENT_KINDS, ArenaSpec, RobotSpec, SafetySpec, SensingSpec, frozen_array
from . import limits
from .camera import camera_arrays, camera_defaults, read_camera
from .reader import Table, pair, short_int

__all__ = ["load_robots", "group_of", "ROBOT_DEFAULT_KEYS", "GROUP_KEYS"]

ROBOT_DEFAULT_KEYS = ("radius", "max_speed", "max_turn_rate", "mass")
GROUP_KEYS = ("position", "heading", "count", "placement", "role", "delay", "camera") + ROBOT_DEFAULT_KEYS
_BASE = {"radius": 0.1, "max_speed": 0.5, "max_turn_rate": 4.0, "mass": 1.0}  # m, m/s, rad/s, kg
_PLACEMENT_KEYS = {"random": ("kind", "region", "gap"), "line": ("kind", "start", "end"),
                   "circle": ("kind", "center", "radius"), "grid": ("kind", "origin", "spacing", "columns")}


def _robot_defaults(table: Table, inherited: dict[str, float]) -> dict[str, float]:
    return {
        "radius": table.number("radius", inherited["radius"], minimum=0.0, strict_min=True, maximum=1e3),
        "max_speed": table.number("max_speed", inherited["max_speed"], minimum=0.0, maximum=1e3),
        "max_turn_rate": table.number("max_turn_rate", inherited["max_turn_rate"], minimum=0.0, maximum=1e3),
        "mass": table.number("mass", inherited["mass"], minimum=0.0, strict_min=True, maximum=1e6),
    }


def _check_total_count(top: Table, groups: list) -> None:
    """Refuse a world whose groups add up to more than MAX_ROBOTS before placing any of them (placement is
    the slow part: seconds per hundred thousand robots)."""
    total = 0
    for g, raw in enumerate(groups):
        count = raw.get("count", 1) if isinstance(raw, dict) else 1
        if isinstance(count, int) and not isinstance(count, bool) and count > 0:
            total += count
            if total > limits.MAX_ROBOTS:
                raise top.error_at(f"robots[{g}].count", f"brings the total to {short_int(total)} robots, over "
                                                         f"the limit of {limits.MAX_ROBOTS} robots per world")


def load_robots(top: Table, arena: ArenaSpec, seed: int, safety: SafetySpec | None = None,
                delay: float = 0.0, sensing: SensingSpec | None = None) -> RobotSpec:
    """Every robot of every group; `delay` (s) is the sensing delay of robots whose group sets none, and
    `sensing` gives the camera keys no camera table sets (config.camera)."""
    robot_table = top.table("robot", (*ROBOT_DEFAULT_KEYS, "camera"))
    defaults = _robot_defaults(robot_table, _BASE)
    default_camera = read_camera(robot_table, camera_defaults(sensing))
    groups = top.data.get("robots")
    if groups is None:
        raise top.error("robots", "is required: add at least one [[robots]] group")
    if not isinstance(groups, list) or not groups:
        raise top.error("robots", "must be a non-empty array of tables ([[robots]])")
    _check_total_count(top, groups)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))  # placement stream
    positions: list[tuple[float, float]] = []
    headings: list[float] = []
    attrs: dict[str, list[float]] = {key: [] for key in (*ROBOT_DEFAULT_KEYS, "delay", "delay_max")}
    leaders: list[bool] = []
    keypaths: list[str] = []
    cameras: list[dict[str, Any]] = []
    for g, raw in enumerate(groups):
        group = Table(top.source, f"robots[{g}]", raw, GROUP_KEYS)
        params = _robot_defaults(group, defaults)
        camera = read_camera(group, default_camera, defaults=robot_table)
        params["delay"], params["delay_max"] = _latency(group, delay)
        role = group.string("role", "follower", choices=("leader", "follower"))
        if group.has("count") or group.has("placement"):
            if group.has("position"):
                raise group.error("position", "give either position (one robot) or count + placement, not both")
            count = group.integer("count", required=True, minimum=1)
            if count > 200_000:
                raise group.error("count", f"must be <= 200000, got {count}")
            points = _place(group, count, params["radius"], arena, rng, positions, attrs["radius"], safety)
            where = group.key("placement")
        else:
            points = [pair(group.vector("position", required=True))]
            count = 1
            where = group.key("position")
        group_headings = _headings(group, points, rng)
        for k, point in enumerate(points):
            positions.append((float(point[0]), float(point[1])))
            headings.append(float(group_headings[k]))
            for key, values in attrs.items():
                values.append(params[key])
            leaders.append(role == "leader")
            keypaths.append(where)
            cameras.append(camera)
    pos = np.array(positions, dtype=float)
    radius = np.array(attrs["radius"], dtype=float)
    try:
        placement.check_inside(keypaths, pos, radius, arena)
        placement.check_no_overlap(keypaths, pos, radius, arena)
    except placement.PlacementError as exc:
        raise top.error_at(exc.key, str(exc)) from None
    return RobotSpec(
        positions=frozen_array(pos, float),
        headings=frozen_array(headings, float),
        radius=frozen_array(radius, float),
        max_speed=frozen_array(attrs["max_speed"], float),
        max_turn_rate=frozen_array(attrs["max_turn_rate"], float),
        mass=frozen_array(attrs["mass"], float),
        leader_mask=frozen_array(leaders, bool),
        delay=frozen_array(latencies(np.array(attrs["delay"]), np.array(attrs["delay_max"]), seed), float),
        **camera_arrays(cameras),
    )


def _latency(group: Table, default: float) -> tuple[float, float]:
    """A group's latency range (s): `delay = tau` is [tau, tau]; `delay = [min, max]` draws each robot's own
    uniformly from its latency stream (robotsim.channel.latencies), leaving the placement stream as it was."""
    if not isinstance(group.data.get("delay"), list):
        value = group.number("delay", default, minimum=0.0, maximum=1e3)
        return value, value
    low, high = group.vector("delay", 2, required=True)
    if not 0.0 <= low <= high <= 1e3:
        raise group.error("delay", f"[min, max] must have 0 <= min <= max <= 1000 (s), got [{low:g}, {high:g}]")
    return low, high


def _headings(group: Table, points: list[tuple[float, float]], rng: np.random.Generator) -> list[float]:
    """A group's headings (rad): a number for all, "random" (from the placement stream), or "inward" /
    "outward": towards or away from the group's centre (a circle's center, else the group's centroid)."""
    count = len(points)
    value = group.data.get("heading", 0.0)
    if value == "random":
        return list(rng.uniform(-math.pi, math.pi, size=count))
    if value in ("inward", "outward"):
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        table = group.data.get("placement", {})
        centre = (np.asarray(table["center"], dtype=float)
                  if isinstance(table, dict) and table.get("kind") == "circle" else pts.mean(axis=0))
        if count == 1 and np.allclose(pts[0], centre):
            raise group.error("heading", f"'{value}' needs a group of robots around a centre")
        towards = np.arctan2(centre[1] - pts[:, 1], centre[0] - pts[:, 0])
        return list(np.asarray(towards if value == "inward" else wrap_angle(towards + math.pi)))
    if isinstance(value, str):
        raise group.error("heading", f"must be a number (rad), 'random', 'inward' or 'outward', got '{value}'")
    return [group.number("heading", 0.0)] * count


def _place(group: Table, count: int, radius: float, arena: ArenaSpec, rng: np.random.Generator,
           existing: list[tuple[float, float]], existing_radii: list[float],
           safety: SafetySpec | None = None) -> list[tuple[float, float]]:
    """Read a group's placement table and expand it into `count` positions (m) with robotsim.placement."""
    raw = group.data.get("placement")
    if raw is None:
        raise group.error("placement", "is required with count (kind = random | line | circle | grid)")
    every_key = tuple(dict.fromkeys(key for keys in _PLACEMENT_KEYS.values() for key in keys))
    probe = Table(group.source, group.key("placement"), raw, every_key)
    kind = probe.string("kind", required=True, choices=PLACEMENT_KINDS)
    table = Table(group.source, group.key("placement"), raw, _PLACEMENT_KEYS[kind])
    if kind == "line":
        return placement.line_positions(count, table.vector("start", required=True),
                                        table.vector("end", required=True))
    if kind == "circle":
        return placement.circle_positions(count, table.vector("center", required=True),
                                          table.number("radius", required=True, minimum=0.0, strict_min=True))
    if kind == "grid":
        return placement.grid_positions(count, table.vector("origin", required=True),
                                        table.number("spacing", required=True, minimum=0.0, strict_min=True),
                                        table.integer("columns", required=True, minimum=1))
    region = table.vector("region", length=4, default=(0.0, 0.0, arena.width, arena.height))
    # The gap kept between placed robots: by default the safety margin, so that the filter's promise (centres
    # at least r_i + r_j + margin apart) holds from t = 0; walls and obstacles keep half of it, as the filter does.
    default_gap = safety.margin if safety is not None and safety.enabled else 0.0
    gap = table.number("gap", max(default_gap, placement.RANDOM_GAP), minimum=0.0, maximum=1e3)
    try:
        return placement.random_positions(count, radius, region, gap, arena, rng, existing, existing_radii)
    except placement.PlacementError as exc:
        raise table.error(exc.key, str(exc)) from None


def group_of(top: Table, robot: int) -> int:
    """The index of the [[robots]] group that created robot number `robot`."""
    total = 0
    groups: Any = top.data.get("robots", [])
    for g, group in enumerate(groups):
        total += int(group.get("count", 1)) if isinstance(group, dict) else 1
        if robot < total:
            return g
    return 0
