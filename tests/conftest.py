"""Headless by default: no display, no audio device, for every test."""

import importlib
import sys
from pathlib import Path

import pytest
from robotsim.config import ConfigError, loads
from robotsim.render import headless

headless()  # before any test imports pygame

ROOT = Path(__file__).resolve().parent.parent
WORLDS = ROOT / "worlds"


def bench_module():
    """tools/bench.py as a module (it is a script, not part of the package)."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        return importlib.import_module("bench")
    finally:
        sys.path.remove(str(ROOT / "tools"))


def ring30_steps(steps: int, *, remove: tuple[int, int] | None = None,
                 add: tuple[int, tuple[float, float]] | None = None):
    """showcase_ring30 (no recorder) stepped `steps` times, yielding the simulation after each step; after
    step `remove[0]` robot `remove[1]` leaves, after step `add[0]` a robot joins at `add[1]`."""
    import robotsim

    sim = robotsim.Simulation(robotsim.load_world(WORLDS / "showcase_ring30.toml"), record=False)
    for step in range(steps):
        sim.step()
        if remove is not None and step == remove[0]:
            sim.live.remove_robot(remove[1])
        if add is not None and step == add[0]:
            sim.live.add_robot(add[1])
        yield sim


@pytest.fixture
def worlds_dir() -> Path:
    return WORLDS


def world_text(**overrides: str) -> str:
    """A small valid world as TOML text; keyword overrides replace whole tables (name -> TOML body)."""
    tables = {
        "sim": "dt = 0.01\nduration = 2.0",
        "arena": "width = 6.0\nheight = 4.0",
        "robot": "radius = 0.1\nmax_speed = 0.5\nmax_turn_rate = 4.0",
        "graph": 'kind = "complete"',
        "controller": 'kind = "rendezvous"\ngain = 1.0',
    }
    tables.update(overrides)
    robots = overrides.pop("robots", None) if "robots" in overrides else None
    body = 'name = "test"\nseed = 3\n'
    for name, content in tables.items():
        if name == "robots":
            continue
        body += f"\n[{name}]\n{content}\n"
    body += robots if robots else (
        "\n[[robots]]\nposition = [1.0, 1.0]\n[[robots]]\nposition = [3.0, 2.0]\nheading = 1.0\n"
        "[[robots]]\nposition = [5.0, 3.0]\nheading = -2.0\n")
    return body


# The head-on ring of the robust-safety tests (test_faults, test_safety_sensor): 20 robots on a circle
# driving through its centre, the filter on; `{duration}` and `{robust}` are filled in by each test.
HEAD_ON_RING = """
seed = 7
[sim]
dt = 0.01
duration = {duration}
control_dt = 0.02
[arena]
width = 7.0
height = 7.0
[robot]
radius = 0.12
max_speed = 1.0
max_turn_rate = 4.0
[[robots]]
count = 20
placement = {{ kind = "circle", center = [3.5, 3.5], radius = 2.5 }}
heading = "inward"
[graph]
kind = "ring"
[controller]
kind = "rendezvous"
gain = 4.0
[safety]
enabled = true
margin = 0.02
robust = {robust}
"""


def error_of(text: str) -> str:
    """The one-line error a world file's text `text` (named w.toml) gets: it must fail, on one line, naming
    the file."""
    with pytest.raises(ConfigError) as info:
        loads(text, source="w.toml")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("w.toml: ")
    return message
