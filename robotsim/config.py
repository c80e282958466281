"""World files: TOML in, a validated, immutable `World` out.

Every key is checked. A problem raises `ConfigError` whose text is one line,
``FILE: key.path: what is wrong``, with a "did you mean" for misspelt keys.
This module imports neither pymunk nor pygame.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import tomllib
from collections.abc import Mapping
from typing import Any, Literal, overload

import numpy as np

from .errors import ConfigError
from .geometry import wrap_angle
from .world import (
    COMMON_CONTROLLER_KEYS,
    FAULT_CHANNELS,
    GRAPH_KINDS,
    PLACEMENT_KINDS,
    TRAJECTORY_KINDS,
    ArenaSpec,
    ControllerSpec,
    GraphSpec,
    RecordSpec,
    RenderSpec,
    RobotSpec,
    SafetySpec,
    SensingSpec,
    SimSpec,
    TrajectorySpec,
    World,
    frozen_array,
)

__all__ = [
    "ConfigError",
    "World",
    "SimSpec",
    "ArenaSpec",
    "RobotSpec",
    "GraphSpec",
    "ControllerSpec",
    "TrajectorySpec",
    "SafetySpec",
    "SensingSpec",
    "RenderSpec",
    "RecordSpec",
    "load",
    "loads",
    "apply_overrides",
    "GRAPH_KINDS",
    "COMMON_CONTROLLER_KEYS",
]

RANDOM_GAP = 1e-3  # m, the least gap between randomly placed robots (never in exact contact)

# Limits that protect the machine. `check` and `run` both go through `load`, so a world that passes check
# cannot fail on them later; each message names the limit.
MAX_SEED = 2**64 - 1  # numpy's SeedSequence takes any size; 64 bits is what a user can write down and repeat
MAX_ROBOTS = 200_000  # robots in a world, all groups together
MAX_PHYSICS_STEPS = 10**8  # duration / dt: about a day of wall time even for a handful of robots
MAX_RECORD_BYTES = 2**30  # what the recorder may preallocate (poses and commands of every kept row)
RECORD_BYTES_PER_ROBOT = 5 * 8  # x, y, heading, v, omega as float64, per robot per kept row
RECORD_BYTES_PER_ROW = 4 * 8  # time, edges, disagreement, min_clearance per kept row
MAX_FRAMES = 10**6  # video frames (about nine hours at 30 fps, several hours of encoding)


# --------------------------------------------------------------------------- validation helpers


class _Table:
    """One TOML table being read: tracks which keys were used and words errors with the key path."""

    def __init__(self, source: str, path: str, data: Any, allowed: tuple[str, ...]):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise self.error_at(path, f"must be a table, got {_describe(data)}")
        self.data = data
        for key in data:
            if key not in allowed:
                hint = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
                suggestion = f"; did you mean '{hint[0]}'?" if hint else f"; known keys: {', '.join(allowed)}"
                raise self.error_at(self.key(key), f"unknown key{suggestion}")

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error_at(self, keypath: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: {keypath}: {message}")

    def error(self, name: str, message: str) -> ConfigError:
        return self.error_at(self.key(name), message)

    def has(self, name: str) -> bool:
        return name in self.data

    def table(self, name: str, allowed: tuple[str, ...]) -> _Table:
        return _Table(self.source, self.key(name), self.data.get(name, {}), allowed)

    # The overloads tell the type checker what the code guarantees: with a default or `required=True` the value
    # is never None.
    @overload
    def number(self, name: str, default: float, *, minimum: float | None = ..., maximum: float | None = ...,
               strict_min: bool = ..., strict_max: bool = ..., required: bool = ...) -> float: ...
    @overload
    def number(self, name: str, default: None = ..., *, minimum: float | None = ..., maximum: float | None = ...,
               strict_min: bool = ..., strict_max: bool = ..., required: Literal[True]) -> float: ...
    @overload
    def number(self, name: str, default: float | None = ..., *, minimum: float | None = ...,
               maximum: float | None = ..., strict_min: bool = ..., strict_max: bool = ...,
               required: bool = ...) -> float | None: ...

    def number(self, name: str, default: float | None = None, *, minimum: float | None = None,
               maximum: float | None = None, strict_min: bool = False, strict_max: bool = False,
               required: bool = False) -> float | None:
        if name not in self.data:
            if required:
                raise self.error(name, "is required")
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value) and not (value == math.inf and maximum is None):
            raise self.error(name, f"must be finite, got {value}")
        if minimum is not None:
            if strict_min and not value > minimum:
                raise self.error(name, f"must be > {_fmt(minimum)}, got {_fmt(value)}")
            if not strict_min and not value >= minimum:
                raise self.error(name, f"must be >= {_fmt(minimum)}, got {_fmt(value)}")
        if maximum is not None:
            if strict_max and not value < maximum:
                raise self.error(name, f"must be < {_fmt(maximum)}, got {_fmt(value)}")
            if not strict_max and not value <= maximum:
                raise self.error(name, f"must be <= {_fmt(maximum)}, got {_fmt(value)}")
        return value

    @overload
    def integer(self, name: str, default: int, *, minimum: int | None = ..., maximum: int | None = ...,
                required: bool = ...) -> int: ...
    @overload
    def integer(self, name: str, default: None = ..., *, minimum: int | None = ..., maximum: int | None = ...,
                required: Literal[True]) -> int: ...
    @overload
    def integer(self, name: str, default: int | None = ..., *, minimum: int | None = ..., maximum: int | None = ...,
                required: bool = ...) -> int | None: ...

    def integer(self, name: str, default: int | None = None, *, minimum: int | None = None,
                maximum: int | None = None, required: bool = False) -> int | None:
        if name not in self.data:
            if required:
                raise self.error(name, "is required")
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {_describe(value)}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {_short_int(value)}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be <= {maximum}, got {_short_int(value)}")
        return value

    def boolean(self, name: str, default: bool) -> bool:
        if name not in self.data:
            return default
        value = self.data[name]
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {_describe(value)}")
        return value

    @overload
    def string(self, name: str, default: str, *, choices: tuple[str, ...] | None = ...,
               required: bool = ...) -> str: ...
    @overload
    def string(self, name: str, default: None = ..., *, choices: tuple[str, ...] | None = ...,
               required: Literal[True]) -> str: ...
    @overload
    def string(self, name: str, default: str | None = ..., *, choices: tuple[str, ...] | None = ...,
               required: bool = ...) -> str | None: ...

    def string(self, name: str, default: str | None = None, *, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str | None:
        if name not in self.data:
            if required:
                raise self.error(name, "is required" + (f" (one of {', '.join(choices)})" if choices else ""))
            return default
        value = self.data[name]
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {_describe(value)}")
        if choices is not None and value not in choices:
            hint = difflib.get_close_matches(value, choices, n=1, cutoff=0.6)
            suggestion = f"; did you mean '{hint[0]}'?" if hint else ""
            raise self.error(name, f"unknown value '{value}' (one of {', '.join(choices)}){suggestion}")
        return value

    @overload
    def vector(self, name: str, length: int = ..., *, default: tuple[float, ...],
               required: bool = ...) -> tuple[float, ...]: ...
    @overload
    def vector(self, name: str, length: int, default: tuple[float, ...], *,
               required: bool = ...) -> tuple[float, ...]: ...
    @overload
    def vector(self, name: str, length: int = ..., default: None = ..., *,
               required: Literal[True]) -> tuple[float, ...]: ...
    @overload
    def vector(self, name: str, length: int = ..., default: tuple[float, ...] | None = ..., *,
               required: bool = ...) -> tuple[float, ...] | None: ...

    def vector(self, name: str, length: int = 2, default: tuple[float, ...] | None = None, *,
               required: bool = False) -> tuple[float, ...] | None:
        if name not in self.data:
            if required:
                raise self.error(name, f"is required ({length} numbers)")
            return default
        return _vector(self, self.key(name), self.data[name], length)

    @overload
    def vectors(self, name: str, length: int = ..., *, required: Literal[True],
                minimum_count: int = ...) -> tuple[tuple[float, ...], ...]: ...
    @overload
    def vectors(self, name: str, length: int = ..., *, required: bool = ...,
                minimum_count: int = ...) -> tuple[tuple[float, ...], ...] | None: ...

    def vectors(self, name: str, length: int = 2, *, required: bool = False,
                minimum_count: int = 0) -> tuple[tuple[float, ...], ...] | None:
        if name not in self.data:
            if required:
                raise self.error(name, f"is required (a list of [{', '.join(['x', 'y', 'z'][:length])}])")
            return None
        value = self.data[name]
        if not isinstance(value, list):
            raise self.error(name, f"must be a list of {length}-number lists, got {_describe(value)}")
        if len(value) < minimum_count:
            raise self.error(name, f"needs at least {minimum_count} entries, got {len(value)}")
        return tuple(_vector(self, f"{self.key(name)}[{k}]", item, length) for k, item in enumerate(value))


def _vector(table: _Table, keypath: str, value: Any, length: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != length:
        raise table.error_at(keypath, f"must be a list of {length} numbers, got {_describe(value)}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise table.error_at(keypath, f"must be a list of {length} finite numbers, got {_describe(value)}")
        out.append(float(item))
    return tuple(out)


def _pair(vector: tuple[float, ...]) -> tuple[float, float]:
    """A 2-vector read by `_Table.vector` (length checked there) as the pair type the dataclasses declare."""
    return (vector[0], vector[1])


def _describe(value: Any) -> str:
    kind = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{kind} {text}" if not isinstance(value, dict) else kind


def _fmt(value: float) -> str:
    return f"{value:g}"


def _short_int(value: int) -> str:
    """An integer for a message: in full, or (past 30 digits) its first digits and length."""
    text = str(value)
    return text if len(text) <= 30 else f"{text[:12]}... ({len(text.lstrip('-'))} digits)"


# --------------------------------------------------------------------------- loading

_TOP_KEYS = ("name", "seed", "sim", "arena", "robot", "robots", "obstacles", "graph", "controller", "leader",
             "safety", "sensing", "render", "record")
_ROBOT_DEFAULT_KEYS = ("radius", "max_speed", "max_turn_rate", "mass")
_GROUP_KEYS = ("position", "heading", "count", "placement", "role", "delay") + _ROBOT_DEFAULT_KEYS
_CONTROLLER_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(ControllerSpec)}


def load(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> World:
    """Read and validate a world file; raise ConfigError (one line) on any problem.

    `overrides` maps key paths to values (`{"controller.gain": 2.0, "robots[0].count": 50, "seed": 7}`); they
    replace the file's values before validation, so they are checked exactly like the file (see apply_overrides).
    """
    source = os.fspath(path)
    if not os.path.exists(source):  # a shipped world's name ('paper_fig9_rendezvous'); a path that exists wins
        from .catalog import shipped_world, unknown_world_message

        shipped = shipped_world(source)
        if shipped is None:
            raise ConfigError(unknown_world_message(source))
        source = os.fspath(shipped)
    return loads(read_text_file(source, "a world file"), source=source, overrides=overrides)


def read_text_file(source: str, what: str) -> str:
    """The UTF-8 text of a world or sweep file; ConfigError (one line naming the file) if it cannot be read."""
    try:
        with open(source, "rb") as handle:
            raw = handle.read()
    except FileNotFoundError:
        raise ConfigError(f"{source}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{source}: is a directory, not {what}") from None
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a UTF-8 text file") from None


def loads(text: str, *, source: str = "<string>", overrides: Mapping[str, Any] | None = None) -> World:
    """Validate a world given as TOML text, with optional key-path `overrides` (see load)."""
    if text.startswith("\ufeff"):  # a UTF-8 byte-order mark (some Windows editors write one) is not TOML
        text = text[1:]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    if overrides:
        data = apply_overrides(data, overrides, source=source)
    return from_dict(data, source=source)


_KEY_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[\d+\])*)$")


def _plain_value(value: Any) -> Any:
    """numpy scalars and tuples as the plain values tomllib would give (so validation treats them alike)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain_value(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain_value(v) for k, v in value.items()}
    return value


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], *, source: str = "<dict>") -> dict[str, Any]:
    """A copy of parsed world `data` with each key path set to its value (the file itself is untouched).

    Key paths are dotted names with list indices, as errors print them: `controller.gain`, `sensing.delay`,
    `seed`, `robots[0].count`. Missing tables on the way are created (validation then rejects unknown names
    with a "did you mean"); a table value replaces the whole table (`graph = {kind = "ring"}`). Indices must
    name an existing array element.
    """
    import copy

    data = copy.deepcopy(data)
    for keypath, value in overrides.items():
        parts = keypath.split(".") if isinstance(keypath, str) else []
        matches = [_KEY_PART.match(part) for part in parts]
        if not parts or not all(matches):
            raise ConfigError(f"{source}: {keypath}: not a key path (like controller.gain or robots[0].count)")
        node: Any = data
        walked = ""
        steps: list[tuple[str, str | int]] = []  # (key path so far, key or index)
        for match in matches:
            assert match is not None
            name = match.group(1)
            walked = f"{walked}.{name}" if walked else name
            steps.append((walked, name))
            for index in re.findall(r"\[(\d+)\]", match.group(2)):
                walked = f"{walked}[{index}]"
                steps.append((walked, int(index)))
        for k, (where, key) in enumerate(steps):
            last = k == len(steps) - 1
            if isinstance(key, int):
                if not isinstance(node, list):
                    raise ConfigError(f"{source}: {where}: {where.rsplit('[', 1)[0]} is not an array")
                if key >= len(node):
                    raise ConfigError(f"{source}: {where}: no such element (the file has {len(node)})")
                if last:
                    node[key] = _plain_value(value)
                else:
                    node = node[key]
                continue
            if not isinstance(node, dict):
                raise ConfigError(f"{source}: {where}: {steps[k - 1][0]} is not a table")
            if last:
                node[key] = _plain_value(value)
            else:
                if key not in node:
                    node[key] = [] if isinstance(steps[k + 1][1], int) else {}
                node = node[key]
    return data


def from_dict(data: dict[str, Any], *, source: str = "<dict>") -> World:
    """Validate a world given as the dict a TOML file parses to."""
    top = _Table(source, "", data, _TOP_KEYS)
    name = top.string("name", default=None) or os.path.splitext(os.path.basename(source))[0]
    seed = top.integer("seed", default=0, minimum=0, maximum=MAX_SEED)

    sim = _load_sim(top)
    arena = _load_arena(top)
    safety = _load_safety(top)  # before the robots: random placement keeps the safety margin
    sensing = _load_sensing(top)  # before the robots: a group without its own delay has [sensing] delay
    robots = _load_robots(top, arena, seed, safety, sensing.delay)
    graph = _load_graph(top, robots.count)
    controller, leader_mask = _load_controller(top, robots, sim)
    if leader_mask is not robots.leader_mask:
        robots = dataclasses.replace(robots, leader_mask=leader_mask)
    render = _load_render(top, sim)
    record = _load_record(top, sim, robots.count)
    return World(name=name, seed=seed, source=source, sim=sim, arena=arena, robots=robots, graph=graph,
                 controller=controller, safety=safety, sensing=sensing, render=render, record=record)


def _load_record(top: _Table, sim: SimSpec, count: int) -> RecordSpec:
    """[record]: `every` as given, refused if the rows it keeps would not fit MAX_RECORD_BYTES; without it,
    every control step, or the smallest decimation that fits (`chosen` says so, for a note)."""
    table = top.table("record", ("every",))
    per_row = count * RECORD_BYTES_PER_ROBOT + RECORD_BYTES_PER_ROW

    def size(every: int) -> int:
        return (sim.control_steps // every + 1) * per_row

    if table.has("every"):
        every = table.integer("every", 1, minimum=1)
        if size(every) > MAX_RECORD_BYTES:
            fits = _smallest_every(sim.control_steps, per_row)
            raise table.error("every", f"keeps {sim.control_steps // every + 1} rows of {count} robots "
                                       f"({size(every) / 2**20:.0f} MiB), over the recorder's limit of "
                                       f"{MAX_RECORD_BYTES // 2**20} MiB; set every >= {fits}")
        return RecordSpec(every=every)
    if size(1) <= MAX_RECORD_BYTES:
        return RecordSpec(every=1)
    return RecordSpec(every=_smallest_every(sim.control_steps, per_row), chosen=True)


def _smallest_every(control_steps: int, per_row: int) -> int:
    """The smallest `every` whose rows (control_steps // every + 1) of `per_row` bytes fit MAX_RECORD_BYTES."""
    rows = max(1, MAX_RECORD_BYTES // per_row - 1)
    every = max(1, -(-control_steps // rows))
    while (control_steps // every + 1) * per_row > MAX_RECORD_BYTES:
        every += 1
    return every


def _load_sim(top: _Table) -> SimSpec:
    table = top.table("sim", ("dt", "duration", "control_dt"))
    dt = table.number("dt", 0.01, minimum=0.0, strict_min=True, maximum=1.0)
    duration = table.number("duration", 20.0, minimum=0.0, strict_min=True, maximum=1e7)
    control_dt = table.number("control_dt", dt, minimum=0.0, strict_min=True)
    ratio = control_dt / dt
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise table.error("control_dt", f"must be a whole multiple of sim.dt = {_fmt(dt)}, got {_fmt(control_dt)}")
    if duration < control_dt:
        raise table.error("duration", f"must be at least one control step ({_fmt(control_dt)} s), got {_fmt(duration)}")
    if duration / dt > MAX_PHYSICS_STEPS:
        raise table.error("duration", f"{_fmt(duration)} s at dt = {_fmt(dt)} s is {duration / dt:.3g} physics "
                                      f"steps, over the limit of {MAX_PHYSICS_STEPS:.0e}; shorten it to "
                                      f"<= {_fmt(MAX_PHYSICS_STEPS * dt)} s or raise dt")
    return SimSpec(dt=dt, duration=duration, control_dt=control_dt)


def _load_arena(top: _Table) -> ArenaSpec:
    table = top.table("arena", ("width", "height", "walls"))
    width = table.number("width", 10.0, minimum=0.0, strict_min=True, maximum=1e6)
    height = table.number("height", 10.0, minimum=0.0, strict_min=True, maximum=1e6)
    walls = table.boolean("walls", True)
    obstacles = []
    raw = top.data.get("obstacles", [])
    if not isinstance(raw, list):
        raise top.error("obstacles", "must be an array of tables ([[obstacles]])")
    for k, item in enumerate(raw):
        obstacle = _Table(top.source, f"obstacles[{k}]", item, ("center", "radius"))
        cx, cy = obstacle.vector("center", required=True)
        radius = obstacle.number("radius", minimum=0.0, strict_min=True, required=True)
        if not (0 <= cx <= width and 0 <= cy <= height):
            raise obstacle.error("center", f"({_fmt(cx)}, {_fmt(cy)}) is outside the arena "
                                           f"{_fmt(width)} x {_fmt(height)} m")
        obstacles.append((cx, cy, radius))
    return ArenaSpec(width=width, height=height, walls=walls, obstacles=tuple(obstacles))


def _robot_defaults(table: _Table, inherited: dict[str, float]) -> dict[str, float]:
    return {
        "radius": table.number("radius", inherited["radius"], minimum=0.0, strict_min=True, maximum=1e3),
        "max_speed": table.number("max_speed", inherited["max_speed"], minimum=0.0, maximum=1e3),
        "max_turn_rate": table.number("max_turn_rate", inherited["max_turn_rate"], minimum=0.0, maximum=1e3),
        "mass": table.number("mass", inherited["mass"], minimum=0.0, strict_min=True, maximum=1e6),
    }


def _check_total_count(top: _Table, groups: list) -> None:
    """Refuse a world whose groups add up to more than MAX_ROBOTS before placing any of them (placement is
    the slow part: seconds per hundred thousand robots)."""
    total = 0
    for g, raw in enumerate(groups):
        count = raw.get("count", 1) if isinstance(raw, dict) else 1
        if isinstance(count, int) and not isinstance(count, bool) and count > 0:
            total += count
            if total > MAX_ROBOTS:
                raise top.error_at(f"robots[{g}].count", f"brings the total to {_short_int(total)} robots, over "
                                                         f"the limit of {MAX_ROBOTS} robots per world")


def _load_robots(top: _Table, arena: ArenaSpec, seed: int, safety: SafetySpec | None = None,
                 delay: float = 0.0) -> RobotSpec:
    base = {"radius": 0.1, "max_speed": 0.5, "max_turn_rate": 4.0, "mass": 1.0}
    defaults = _robot_defaults(top.table("robot", _ROBOT_DEFAULT_KEYS), base)
    groups = top.data.get("robots")
    if groups is None:
        raise top.error("robots", "is required: add at least one [[robots]] group")
    if not isinstance(groups, list) or not groups:
        raise top.error("robots", "must be a non-empty array of tables ([[robots]])")
    _check_total_count(top, groups)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))  # placement stream
    positions: list[tuple[float, float]] = []
    headings: list[float] = []
    attrs: dict[str, list[float]] = {key: [] for key in _ROBOT_DEFAULT_KEYS}
    leaders: list[bool] = []
    delays: list[float] = []
    keypaths: list[str] = []
    for g, raw in enumerate(groups):
        group = _Table(top.source, f"robots[{g}]", raw, _GROUP_KEYS)
        params = _robot_defaults(group, defaults)
        group_delay = group.number("delay", delay, minimum=0.0, maximum=1e3)
        role = group.string("role", "follower", choices=("leader", "follower"))
        if group.has("count") or group.has("placement"):
            if group.has("position"):
                raise group.error("position", "give either position (one robot) or count + placement, not both")
            count = group.integer("count", required=True, minimum=1)
            if count > 200_000:
                raise group.error("count", f"must be <= 200000, got {count}")
            points = _place(group, count, params["radius"], arena, rng, positions, attrs["radius"], safety)
        else:
            points = [_pair(group.vector("position", required=True))]
            count = 1
        heading_value = group.data.get("heading", 0.0)
        if heading_value == "random":
            group_headings = list(rng.uniform(-math.pi, math.pi, size=count))
        elif heading_value in ("inward", "outward"):
            # towards (or away from) the group's own centre: a circle's center, else the group's centroid
            pts = np.asarray(points, dtype=float).reshape(-1, 2)
            placement = group.data.get("placement", {})
            centre = (np.asarray(placement["center"], dtype=float)
                      if isinstance(placement, dict) and placement.get("kind") == "circle" else pts.mean(axis=0))
            if count == 1 and np.allclose(pts[0], centre):
                raise group.error("heading", f"'{heading_value}' needs a group of robots around a centre")
            towards = np.arctan2(centre[1] - pts[:, 1], centre[0] - pts[:, 0])
            group_headings = list(np.asarray(towards if heading_value == "inward" else wrap_angle(towards + math.pi)))
        elif isinstance(heading_value, str):
            raise group.error("heading",
                              f"must be a number (rad), 'random', 'inward' or 'outward', got '{heading_value}'")
        else:
            h = group.number("heading", 0.0)
            group_headings = [h] * count
        for k, point in enumerate(points):
            positions.append((float(point[0]), float(point[1])))
            headings.append(float(group_headings[k]))
            for key in _ROBOT_DEFAULT_KEYS:
                attrs[key].append(params[key])
            leaders.append(role == "leader")
            delays.append(group_delay)
            keypaths.append(group.key("position") if count == 1 and group.has("position") else group.key("placement"))
    pos = np.array(positions, dtype=float)
    radius = np.array(attrs["radius"], dtype=float)
    _check_inside(top.source, keypaths, pos, radius, arena)
    _check_no_overlap(top.source, keypaths, pos, radius, arena)
    return RobotSpec(
        positions=frozen_array(pos, float),
        headings=frozen_array(headings, float),
        radius=frozen_array(radius, float),
        max_speed=frozen_array(attrs["max_speed"], float),
        max_turn_rate=frozen_array(attrs["max_turn_rate"], float),
        mass=frozen_array(attrs["mass"], float),
        leader_mask=frozen_array(leaders, bool),
        delay=frozen_array(delays, float),
    )


def _place(group: _Table, count: int, radius: float, arena: ArenaSpec, rng: np.random.Generator,
           existing: list[tuple[float, float]], existing_radii: list[float],
           safety: SafetySpec | None = None) -> list[tuple[float, float]]:
    """Expand a placement table into `count` positions (m)."""
    raw = group.data.get("placement")
    if raw is None:
        raise group.error("placement", "is required with count (kind = random | line | circle | grid)")
    probe = _Table(group.source, group.key("placement"), raw, ("kind", "region", "start", "end", "center",
                                                               "radius", "origin", "spacing", "columns", "gap"))
    kind = probe.string("kind", required=True, choices=PLACEMENT_KINDS)
    allowed = {"random": ("kind", "region", "gap"), "line": ("kind", "start", "end"),
               "circle": ("kind", "center", "radius"), "grid": ("kind", "origin", "spacing", "columns")}[kind]
    table = _Table(group.source, group.key("placement"), raw, allowed)
    if kind == "line":
        start = np.array(table.vector("start", required=True))
        end = np.array(table.vector("end", required=True))
        fractions = np.linspace(0.0, 1.0, count) if count > 1 else np.array([0.5])
        return [tuple(start + f * (end - start)) for f in fractions]
    if kind == "circle":
        center = np.array(table.vector("center", required=True))
        ring = table.number("radius", required=True, minimum=0.0, strict_min=True)
        angles = 2 * math.pi * np.arange(count) / count
        return [tuple(center + ring * np.array([math.cos(a), math.sin(a)])) for a in angles]
    if kind == "grid":
        origin = np.array(table.vector("origin", required=True))
        spacing = table.number("spacing", required=True, minimum=0.0, strict_min=True)
        columns = table.integer("columns", required=True, minimum=1)
        return [tuple(origin + spacing * np.array([k % columns, k // columns])) for k in range(count)]
    region = table.vector("region", length=4, default=(0.0, 0.0, arena.width, arena.height))
    x0, y0, x1, y1 = region
    if not (x1 > x0 and y1 > y0):
        raise table.error("region", f"must be [x0, y0, x1, y1] with x1 > x0 and y1 > y0, got {list(region)}")
    # The gap kept between placed robots: by default the safety margin, so that the filter's promise (centres
    # at least r_i + r_j + margin apart) holds from t = 0; walls and obstacles keep half of it, as the filter does.
    default_gap = safety.margin if safety is not None and safety.enabled else 0.0
    gap = table.number("gap", max(default_gap, RANDOM_GAP), minimum=0.0, maximum=1e3)
    wall_gap = gap / 2 if arena.walls else 0.0
    lo = np.array([max(x0, radius + wall_gap), max(y0, radius + wall_gap)])
    hi = np.array([min(x1, arena.width - radius - wall_gap), min(y1, arena.height - radius - wall_gap)])
    if np.any(hi < lo):
        raise table.error("region", f"leaves no room for a robot of radius {_fmt(radius)} m (and gap "
                                    f"{_fmt(gap)} m) inside the arena")
    return _random_non_overlapping(table, count, radius, lo, hi, rng, existing, existing_radii, gap,
                                   arena.obstacles)


def _random_non_overlapping(table: _Table, count: int, radius: float, lo: np.ndarray, hi: np.ndarray,
                            rng: np.random.Generator, existing: list[tuple[float, float]],
                            existing_radii: list[float], gap: float = RANDOM_GAP,
                            obstacles: tuple[tuple[float, float, float], ...] = ()) -> list[tuple[float, float]]:
    """Seeded random sequential placement of discs at least `gap` (m) from each other and from earlier robots
    (and gap / 2 from obstacles)."""
    area = float(np.prod(hi - lo + 2 * radius))
    if count * math.pi * (radius + gap / 2) ** 2 > 0.5 * area:
        raise table.error("region", f"too small for {count} robots of radius {_fmt(radius)} m with gap "
                                    f"{_fmt(gap)} m (they would cover over half of it)")
    placed = np.empty((count, 2))
    others = np.array(existing, dtype=float).reshape(-1, 2)
    other_radii = np.array(existing_radii, dtype=float)
    blocks = np.array(obstacles, dtype=float).reshape(-1, 3)
    max_other = float(other_radii.max()) if other_radii.size else 0.0
    tree = None
    if len(others):  # (scipy only when there are earlier robots to avoid: validation stays light)
        from scipy.spatial import cKDTree

        tree = cKDTree(others)
    # A uniform grid of cell size 2 * radius for the new robots: a candidate checks the 3 x 3 cells around it.
    cell = 2 * radius + gap
    grid: dict[tuple[int, int], list[int]] = {}
    n = 0
    attempts = 0
    limit = 200 * count + 1000
    while n < count:
        attempts += 1
        if attempts > limit:
            raise table.error("region", f"could not place {count} non-overlapping robots of radius "
                                        f"{_fmt(radius)} m; enlarge the region or use fewer robots")
        batch = rng.uniform(lo, hi, size=(min(256, 2 * (count - n) + 8), 2))
        if len(blocks):  # clear of every obstacle by half the gap, as the filter keeps them
            reach = np.hypot(batch[:, None, 0] - blocks[None, :, 0], batch[:, None, 1] - blocks[None, :, 1])
            batch = batch[np.all(reach >= blocks[None, :, 2] + radius + gap / 2, axis=1)]
        for point in batch:
            if tree is not None:
                hits = tree.query_ball_point(point, radius + max_other + gap)
                if any(np.hypot(*(others[h] - point)) < radius + other_radii[h] + gap for h in hits):
                    continue
            cx, cy = int(point[0] // cell), int(point[1] // cell)
            clash = False
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for idx in grid.get((cx + dx, cy + dy), ()):
                        if np.hypot(*(placed[idx] - point)) < 2 * radius + gap:
                            clash = True
                            break
                    if clash:
                        break
                if clash:
                    break
            if clash:
                continue
            placed[n] = point
            grid.setdefault((cx, cy), []).append(n)
            n += 1
            if n == count:
                break
    return [tuple(p) for p in placed]


def _check_inside(source: str, keypaths: list[str], pos: np.ndarray, radius: np.ndarray, arena: ArenaSpec) -> None:
    outside = ((pos[:, 0] - radius < 0) | (pos[:, 0] + radius > arena.width)
               | (pos[:, 1] - radius < 0) | (pos[:, 1] + radius > arena.height))
    if np.any(outside):
        i = int(np.argmax(outside))
        raise ConfigError(f"{source}: {keypaths[i]}: robot {i} at ({_fmt(pos[i, 0])}, {_fmt(pos[i, 1])}) with radius "
                          f"{_fmt(radius[i])} m is not inside the arena {_fmt(arena.width)} x {_fmt(arena.height)} m")


ALL_PAIRS_UP_TO = 200  # robots: up to this, overlaps are checked over all pairs (no KD-tree, so no scipy import)


def _check_no_overlap(source: str, keypaths: list[str], pos: np.ndarray, radius: np.ndarray, arena: ArenaSpec) -> None:
    if len(pos) > 1:
        if len(pos) <= ALL_PAIRS_UP_TO:
            i, j = np.triu_indices(len(pos), k=1)
            near = np.hypot(*(pos[i] - pos[j]).T) <= 2 * float(radius.max())
            pairs = np.stack((i[near], j[near]), axis=1)
        else:
            from scipy.spatial import cKDTree

            pairs = cKDTree(pos).query_pairs(2 * float(radius.max()), output_type="ndarray")
        if len(pairs):
            a, b = pairs[:, 0], pairs[:, 1]
            gaps = np.linalg.norm(pos[a] - pos[b], axis=1) - radius[a] - radius[b]
            bad = np.flatnonzero(gaps < 0)
            if bad.size:
                one, other = sorted(int(v) for v in pairs[bad[0]])
                raise ConfigError(f"{source}: {keypaths[other]}: robots {one} and {other} overlap "
                                  f"(centres {np.hypot(*(pos[one] - pos[other])):.3g} m apart, radii "
                                  f"{_fmt(radius[one])} + {_fmt(radius[other])} m)")
    for k, (cx, cy, r) in enumerate(arena.obstacles):
        gaps = np.hypot(pos[:, 0] - cx, pos[:, 1] - cy) - radius - r
        if np.any(gaps < 0):
            robot = int(np.argmax(gaps < 0))
            raise ConfigError(f"{source}: {keypaths[robot]}: robot {robot} overlaps obstacles[{k}]")


def _load_graph(top: _Table, count: int) -> GraphSpec:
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
    table = _Table(top.source, "graph", probe.data, allowed)
    directed = table.boolean("directed", kind == "tree")
    edges = weights = None
    radius = p = None
    branching = 2
    if kind == "explicit":
        raw = table.data.get("edges")
        if raw is None:
            raise table.error("edges", "is required for kind = 'explicit' (a list of [i, j] robot numbers)")
        if not isinstance(raw, list):
            raise table.error("edges", f"must be a list of [i, j] pairs, got {_describe(raw)}")
        rows = []
        for k, pair in enumerate(raw):
            if (not isinstance(pair, list) or len(pair) != 2
                    or any(isinstance(v, bool) or not isinstance(v, int) for v in pair)):
                raise table.error_at(f"graph.edges[{k}]",
                                     f"must be a pair of robot numbers [i, j], got {_describe(pair)}")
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
                    raise table.error_at(f"graph.weights[{k}]", f"must be a positive number, got {_describe(value)}")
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


def _load_sensing(top: _Table) -> SensingSpec:
    table = top.table("sensing", ("range", "noise", "delay", "dropout", "faults"))
    return SensingSpec(
        range=table.number("range", math.inf, minimum=0.0, strict_min=True),
        noise=table.number("noise", 0.0, minimum=0.0, maximum=1e3),
        delay=table.number("delay", 0.0, minimum=0.0, maximum=1e3),
        dropout=table.number("dropout", 0.0, minimum=0.0, maximum=1.0, strict_max=True),
        faults=table.string("faults", "graph", choices=FAULT_CHANNELS),
    )


def _load_trajectory(top: _Table, robots: RobotSpec, leader: int, speed: float) -> TrajectorySpec | None:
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
    table = _Table(top.source, "leader.trajectory", probe.data, allowed)
    if kind == "line":
        return TrajectorySpec(kind=kind, heading=table.number("heading", float(robots.headings[leader])),
                              speed=table.number("speed", speed, minimum=0.0))
    if kind == "circle":
        return TrajectorySpec(kind=kind, center=_pair(table.vector("center", required=True)),
                              radius=table.number("radius", required=True, minimum=0.0, strict_min=True),
                              speed=table.number("speed", speed, minimum=0.0))
    if kind == "figure_eight":
        size = table.vector("size", required=True)
        if min(size) <= 0:
            raise table.error("size", f"must be two positive half-extents [ax, ay] in m, got {list(size)}")
        return TrajectorySpec(kind=kind, center=_pair(table.vector("center", required=True)), size=_pair(size),
                              period=table.number("period", required=True, minimum=0.0, strict_min=True))
    points = tuple(_pair(p) for p in table.vectors("points", required=True, minimum_count=1))
    return TrajectorySpec(kind=kind, points=points, speed=table.number("speed", speed, minimum=0.0, strict_min=True),
                          loop=table.boolean("loop", False))


def _load_controller(top: _Table, robots: RobotSpec, sim: SimSpec) -> tuple[ControllerSpec, np.ndarray]:
    """[controller] (and [leader]), and the robots' leader mask: the file's roles, or the law's leader."""
    from .laws.registry import find  # numpy only; a user's MODULE:NAME is imported here

    raw = top.data.get("controller", {})
    probe = _Table(top.source, "controller", raw, tuple(raw) if isinstance(raw, dict) else ())
    kind = probe.string("kind", _CONTROLLER_DEFAULTS["kind"])
    assert kind is not None
    law = find(kind, top.source)
    table = _Table(top.source, "controller", raw, COMMON_CONTROLLER_KEYS + tuple(p.name for p in law.parameters))
    gain = table.number("gain", _CONTROLLER_DEFAULTS["gain"], minimum=0.0, strict_min=True, maximum=1e4)
    lookahead = table.number("lookahead", _CONTROLLER_DEFAULTS["lookahead"], minimum=0.0, strict_min=True)
    period = table.number("period", _CONTROLLER_DEFAULTS["period"], minimum=0.0, strict_min=True)
    if period is not None:
        ratio = period / sim.control_dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
            raise table.error("period", f"must be a whole multiple of sim.control_dt = {_fmt(sim.control_dt)}, "
                                        f"got {_fmt(period)}")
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
        raise top.error_at(f"robots[{_group_of(top, int(np.argmax(mask)))}].role",
                           f"a robot has role = 'leader', but controller.kind is '{kind}'")
    return ControllerSpec(kind=kind, gain=gain, lookahead=lookahead, period=period, params=params, leader=leader,
                          trajectory=trajectory), mask


def _read_parameter(table: _Table, parameter: Any) -> Any:
    """One declared law parameter (robotsim.laws.Parameter) from `[controller]`, checked like every key."""
    p = parameter
    name, kind = p.name, p.kind
    if kind is float:
        value: Any = table.number(name, p.default, minimum=p.minimum, maximum=p.maximum, strict_min=p.strict_min)
    elif kind is int:
        value = table.integer(name, p.default, minimum=None if p.minimum is None else int(p.minimum))
        if value is not None and p.maximum is not None and value > p.maximum:
            raise table.error(name, f"must be <= {_fmt(p.maximum)}, got {value}")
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


def _group_of(top: _Table, robot: int) -> int:
    """The index of the [[robots]] group that created robot number `robot`."""
    total = 0
    for g, group in enumerate(top.data.get("robots", [])):
        total += int(group.get("count", 1)) if isinstance(group, dict) else 1
        if robot < total:
            return g
    return 0


def _load_safety(top: _Table) -> SafetySpec:
    table = top.table("safety", ("enabled", "margin", "gamma", "range", "robust"))
    return SafetySpec(
        enabled=table.boolean("enabled", True),
        margin=table.number("margin", 0.05, minimum=0.0, maximum=1e3),
        gamma=table.number("gamma", 5.0, minimum=0.0, strict_min=True, maximum=1e4),
        range=table.number("range", None, minimum=0.0, strict_min=True),
        robust=table.boolean("robust", True),
    )


def _load_render(top: _Table, sim: SimSpec) -> RenderSpec:
    table = top.table("render", ("width", "height", "fps", "trails", "trail_seconds", "graph", "speedup", "labels"))
    width = table.integer("width", 1280, minimum=64)
    height = table.integer("height", 720, minimum=64)
    if width > 7680:
        raise table.error("width", f"must be <= 7680, got {width}")
    if height > 4320:
        raise table.error("height", f"must be <= 4320, got {height}")
    fps = table.number("fps", 30.0, minimum=1.0, maximum=240.0)
    speedup = table.number("speedup", 1.0, minimum=0.0, strict_min=True, maximum=1e4)
    frames = sim.duration / speedup * fps
    if frames > MAX_FRAMES:
        raise table.error("speedup", f"{_fmt(speedup)} makes {frames:.3g} video frames of {_fmt(sim.duration)} s at "
                                     f"{_fmt(fps)} fps, over the limit of {MAX_FRAMES:.0e}; set speedup >= "
                                     f"{math.ceil(sim.duration * fps / MAX_FRAMES)}")
    return RenderSpec(
        width=width, height=height, fps=fps,
        trails=table.boolean("trails", True),
        trail_seconds=table.number("trail_seconds", 4.0, minimum=0.0, maximum=1e4),
        graph=table.boolean("graph", True),
        speedup=speedup,
        labels=table.boolean("labels", False) if table.has("labels") else None,
    )
