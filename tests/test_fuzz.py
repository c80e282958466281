"""Property-based fuzzing of world files (hypothesis).

Valid worlds, generated from every section's keys, load and run 20 control steps with finite poses and
commands. Invalid ones (one fault each: a wrong type, an out-of-range or non-finite number, a missing or an
unknown key, an impossible placement, an edge to a robot that does not exist, a huge count or duration, a
seed beyond 64 bits) go through `robotsim check` and `robotsim run` in-process and must give exactly one line
on stderr, naming the file and the key, exit status 2, and write nothing. A few hundred examples run by
default; `-m slow` runs thousands.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robotsim import cli
from robotsim.config import MAX_ROBOTS, ConfigError, loads
from robotsim.simulation import Simulation

FAST = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
FAST_INVALID = settings(FAST, max_examples=300)
SLOW = settings(max_examples=2000, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# --------------------------------------------------------------------------- a small TOML writer


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(type(value))


def to_toml(data: dict) -> str:
    """TOML text for a world dict: scalars first, then [tables], then [[arrays of tables]]."""
    lines = [f"{k} = {_value(v)}" for k, v in data.items() if not isinstance(v, (dict, list))
             or (isinstance(v, list) and not (v and all(isinstance(x, dict) for x in v)))]
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"\n[{key}]")
            lines += [f"{k} = {_value(v)}" for k, v in value.items()]
    for key, value in data.items():
        if isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for item in value:
                lines.append(f"\n[[{key}]]")
                lines += [f"{k} = {_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- valid worlds


@st.composite
def valid_worlds(draw) -> dict:
    """A world dict that must load and run: every section, random but consistent values."""
    width = draw(st.floats(3.0, 12.0))
    height = draw(st.floats(3.0, 12.0))
    radius = draw(st.floats(0.03, 0.2))
    count = draw(st.integers(1, 12))
    control_steps = draw(st.integers(1, 4))
    dt = draw(st.sampled_from([0.005, 0.01, 0.02]))
    world: dict = {
        "name": "fuzz", "seed": draw(st.integers(0, 2**64 - 1)),
        "sim": {"dt": dt, "control_dt": dt * control_steps, "duration": 5.0},
        "arena": {"width": width, "height": height, "walls": draw(st.booleans())},
        "robot": {"radius": radius, "max_speed": draw(st.floats(0.0, 2.0)),
                  "max_turn_rate": draw(st.floats(0.0, 10.0))},
    }
    placement = draw(st.sampled_from(["random", "explicit"]))
    if placement == "random" or count > 6:
        world["robots"] = [{"count": count, "placement": {"kind": "random"},
                            "heading": draw(st.sampled_from(["random", 0.0, 1.0]))}]
    else:  # one robot per cell of a grid: never overlapping, always inside
        cell = max(3 * radius, 0.5)
        columns = max(1, int((width - 2 * radius) // cell))
        world["robots"] = [{"position": [radius + cell * (k % columns) + 0.01, radius + cell * (k // columns) + 0.01],
                            "heading": draw(st.floats(-3.0, 3.0))} for k in range(count)]
        if (count - 1) // columns * cell + 2 * radius + 0.02 > height:
            world["robots"] = [{"count": count, "placement": {"kind": "random"}}]
    kind = draw(st.sampled_from(["complete", "ring", "path", "star", "tree", "random", "proximity"]))
    graph: dict = {"kind": kind}
    if kind == "random":
        graph["p"] = draw(st.floats(0.0, 1.0))
    if kind == "proximity":
        graph["radius"] = draw(st.floats(0.1, 5.0))
    world["graph"] = graph
    law = draw(st.sampled_from(["rendezvous", "flocking", "leader_follower"]))
    controller: dict = {"kind": law, "gain": draw(st.floats(0.01, 100.0))}
    if law != "rendezvous":
        controller["speed"] = min(0.2, float(world["robot"]["max_speed"]))
    world["controller"] = controller
    world["safety"] = {"enabled": draw(st.booleans()), "margin": draw(st.floats(0.0, 0.1)),
                       "gamma": draw(st.floats(0.5, 20.0))}
    world["sensing"] = {"noise": draw(st.floats(0.0, 0.05)), "delay": draw(st.floats(0.0, 0.2)),
                        "dropout": draw(st.floats(0.0, 0.9)), "faults": draw(st.sampled_from(["graph", "all"]))}
    world["record"] = {"every": draw(st.integers(1, 5))}
    return world


def _run_20_steps(text: str) -> None:
    world = loads(text, source="fuzz.toml")
    sim = Simulation(world)
    for _ in range(20):
        sim.step()
        assert np.all(np.isfinite(sim.poses)), "non-finite pose"
        assert np.all(np.isfinite(sim.speed_command)) and np.all(np.isfinite(sim.turn_command))
    summary = sim.summary()
    assert summary["steps"] == 20


def _valid_case(world: dict) -> None:
    text = to_toml(world)
    try:
        _run_20_steps(text)
    except ConfigError as exc:
        # random placement may legitimately refuse a crowded draw; anything else is a generator bug
        assert "placement" in str(exc) or "speed" in str(exc), str(exc)


@FAST
@given(valid_worlds())
def test_valid_worlds_run_20_steps_finite(world):
    _valid_case(world)


@pytest.mark.slow
@SLOW
@given(valid_worlds())
def test_valid_worlds_run_20_steps_finite_thousands(world):
    _valid_case(world)


# --------------------------------------------------------------------------- invalid worlds: one fault each

BASE = {
    "name": "fuzz", "seed": 1,
    "sim": {"dt": 0.01, "duration": 2.0},
    "arena": {"width": 6.0, "height": 4.0},
    "robot": {"radius": 0.1, "max_speed": 0.5, "max_turn_rate": 4.0},
    "graph": {"kind": "explicit", "edges": [[0, 1], [1, 2]]},
    "controller": {"kind": "rendezvous", "gain": 1.0},
    "safety": {"enabled": True, "margin": 0.05},
    "sensing": {"noise": 0.0},
    "render": {"fps": 30.0},
    "robots": [{"position": [1.0, 1.0]}, {"position": [3.0, 2.0]}, {"position": [5.0, 3.0]}],
}

# (table, key) of numbers with a range, and a value outside it
NUMBERS = [("sim", "dt", [0.0, -0.01, 2.0]), ("sim", "duration", [0.0, -1.0, 1e9, 1e300]),
           ("arena", "width", [0.0, -5.0, 1e7]), ("arena", "height", [0.0, -1.0]),
           ("robot", "radius", [0.0, -0.1, 1e4]), ("robot", "max_speed", [-1.0, 1e4]),
           ("robot", "max_turn_rate", [-0.5]), ("controller", "gain", [0.0, -1.0, 1e5]),
           ("safety", "margin", [-0.01, 1e4]), ("safety", "gamma", [0.0, -2.0]),
           ("sensing", "noise", [-0.01, 1e4]), ("sensing", "dropout", [1.0, -0.1, 2.0]),
           ("sensing", "delay", [-1.0]), ("render", "fps", [0.0, 1e4])]
WRONG_TYPES = ["fast", True, [1, 2], {"a": 1}]
NON_FINITE = [math.nan, math.inf, -math.inf]


def _copy(data):
    if isinstance(data, dict):
        return {k: _copy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_copy(v) for v in data]
    return data


@st.composite
def invalid_worlds(draw) -> tuple[dict, str]:
    """(world dict with exactly one fault, the key path the error must name)."""
    world = _copy(BASE)
    fault = draw(st.sampled_from(["range", "type", "nonfinite", "missing", "unknown", "outside", "overlap",
                                  "edge", "count", "total", "region", "seed", "bad_value"]))
    if fault in ("range", "type", "nonfinite"):
        table, key, bad = draw(st.sampled_from(NUMBERS))
        value = {"range": lambda: draw(st.sampled_from(bad)), "type": lambda: draw(st.sampled_from(WRONG_TYPES)),
                 "nonfinite": lambda: draw(st.sampled_from(NON_FINITE))}[fault]()
        if fault == "nonfinite" and table == "sensing" and key == "noise" and value == math.inf:
            value = -math.inf  # (noise has a maximum, so inf is refused as out of range either way)
        world[table][key] = value
        return world, f"{table}.{key}"
    if fault == "missing":
        which = draw(st.sampled_from(["robots", "position", "edges", "p", "radius"]))
        if which == "robots":
            del world["robots"]
            return world, "robots"
        if which == "position":
            k = draw(st.integers(0, 2))
            del world["robots"][k]["position"]
            world["robots"][k]["heading"] = 0.5
            return world, f"robots[{k}].position"
        if which == "edges":
            del world["graph"]["edges"]
            return world, "graph.edges"
        if which == "p":
            world["graph"] = {"kind": "random"}
            return world, "graph.p"
        world["graph"] = {"kind": "proximity"}
        return world, "graph.radius"
    if fault == "unknown":
        table = draw(st.sampled_from(["sim", "arena", "robot", "controller", "safety", "sensing", "render", ""]))
        key = "x" + draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10))
        if table:
            world[table][key] = 1
            return world, f"{table}.{key}"
        world[key] = 1
        return world, key
    if fault == "outside":
        k = draw(st.integers(0, 2))
        world["robots"][k]["position"] = [draw(st.sampled_from([-1.0, 0.05, 5.95, 100.0])), 2.0]
        return world, f"robots[{k}].position"
    if fault == "overlap":
        world["robots"][1]["position"] = [1.0 + draw(st.floats(0.0, 0.19)), 1.0]
        return world, "robots[1].position"
    if fault == "edge":
        k = draw(st.integers(0, 1))
        world["graph"]["edges"][k] = [draw(st.sampled_from([0, 1])), draw(st.sampled_from([3, 7, 100, -1]))]
        return world, f"graph.edges[{k}]"
    if fault == "count":
        world["graph"] = {"kind": "complete"}
        world["robots"].append({"count": draw(st.sampled_from([200_001, 10**6, 10**12])),
                                "placement": {"kind": "random"}})
        return world, "robots[3].count"
    if fault == "total":
        world["graph"] = {"kind": "complete"}
        groups = draw(st.integers(2, 50))
        world["arena"] = {"width": 1e5, "height": 1e5}
        world["robots"] = [{"count": MAX_ROBOTS // 2 + 1, "placement": {"kind": "random"}}] * groups
        return world, "robots[1].count"
    if fault == "region":
        world["graph"] = {"kind": "complete"}
        world["robots"] = [{"count": draw(st.sampled_from([500, 5000, 100_000])),
                            "placement": {"kind": "random", "region": [0.0, 0.0, 1.0, 1.0]}}]
        return world, "robots[0].placement.region"
    if fault == "seed":
        world["seed"] = draw(st.sampled_from([-1, 2**64, 2**70, 10**30]))
        return world, "seed"
    # an unknown choice
    table, key = draw(st.sampled_from([("graph", "kind"), ("controller", "kind"), ("sensing", "faults")]))
    world[table][key] = draw(st.sampled_from(["rign", "nope", "ALL"]))
    return world, f"{table}.{key}"


def _invalid_case(case, tmp_path: Path, capsys) -> None:
    world, key = case
    text = to_toml(world)
    for command in ("check", "run"):
        folder = tmp_path / command
        folder.mkdir(exist_ok=True)
        path = folder / "bad.toml"
        path.write_text(text, encoding="utf-8")
        before = sorted(os.listdir(folder))
        argv = [command, str(path)] if command == "check" else \
            ["run", str(path), "-o", str(folder / "v.mp4"), "--summary", str(folder / "s.json"), "--quiet"]
        status = cli.main(argv)
        out, err = capsys.readouterr()
        assert status == 2, (key, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, lines
        assert lines[0].startswith(f"{path}: "), lines[0]
        assert f": {key}" in lines[0], (key, lines[0])
        assert sorted(os.listdir(folder)) == before  # nothing written, under any name
        path.unlink()


@FAST_INVALID
@given(case=invalid_worlds())
def test_invalid_worlds_give_one_line_naming_file_and_key(case, tmp_path, capsys):
    _invalid_case(case, tmp_path, capsys)


@pytest.mark.slow
@SLOW
@given(case=invalid_worlds())
def test_invalid_worlds_give_one_line_naming_file_and_key_thousands(case, tmp_path, capsys):
    _invalid_case(case, tmp_path, capsys)
