"""World overrides: `load_world(path, overrides=...)` and `robotsim run --set`, checked like the file."""

from __future__ import annotations

from pathlib import Path

import pytest

import robotsim
from robotsim.cli import main
from robotsim.config import ConfigError

WORLDS = Path(__file__).resolve().parent.parent / "worlds"
FIG9 = WORLDS / "paper_fig9_rendezvous.toml"
CROWD = WORLDS / "crowd_rendezvous.toml"


def test_overrides_replace_values_before_validation():
    world = robotsim.load_world(FIG9, overrides={"controller.gain": 2.0, "sensing.delay": 0.1, "seed": 7})
    assert (world.controller.gain, world.sensing.delay, world.seed) == (2.0, 0.1, 7)
    plain = robotsim.load_world(FIG9)
    assert plain.controller.gain == 1.0 and plain.sensing.delay == 0.0  # the file itself is untouched


def test_group_by_index_and_table_replaces_table():
    world = robotsim.load_world(CROWD, overrides={"robots[0].count": 10,
                                                   "graph": {"kind": "proximity", "radius": 2.0}})
    assert world.robots.count == 10
    assert world.graph.kind == "proximity" and world.graph.radius == 2.0 and world.graph.p is None


def test_missing_table_is_created():
    world = robotsim.load_world(CROWD, overrides={"sensing.delay": 0.05})  # the file has no [sensing]
    assert world.sensing.delay == 0.05


def test_numpy_scalars_are_plain_values():
    np = pytest.importorskip("numpy")
    world = robotsim.load_world(CROWD, overrides={"robots[0].count": np.int64(12), "controller.gain": np.float64(0.5)})
    assert world.robots.count == 12 and world.controller.gain == 0.5


@pytest.mark.parametrize("overrides, message", [
    ({"controller.gian": 2}, "controller.gian: unknown key; did you mean 'gain'?"),
    ({"sensng.delay": 0.1}, "sensng: unknown key; did you mean 'sensing'?"),
    ({"robots[3].count": 5}, "robots[3]: no such element (the file has 1)"),
    ({"seed.x": 1}, "seed.x: seed is not a table"),
    ({"robots.count": 1}, "robots.count: robots is not a table"),
    ({"a..b": 1}, "a..b: not a key path"),
    ({"controller.gain": "2"}, "controller.gain: must be a number, got a string '2'"),
    ({"robots[0].count": 10.5}, "robots[0].count: must be an integer"),
    ({"sensing.delay": -1.0}, "sensing.delay: must be >= 0"),
])
def test_bad_overrides_are_one_line_errors_naming_file_and_key(overrides, message):
    with pytest.raises(ConfigError) as info:
        robotsim.load_world(CROWD, overrides=overrides)
    text = str(info.value)
    assert text.startswith(f"{CROWD}: ") and message in text and "\n" not in text


def test_run_set_applies_toml_values(tmp_path):
    summary = tmp_path / "s.json"
    code = main(["run", str(FIG9), "--no-video", "-q", "--summary", str(summary),
                 "--set", "sim.duration=0.5", "--set", "controller.gain=2", "--set", "seed=3",
                 "--set", 'graph={kind = "ring"}'])
    assert code == 0
    import json

    data = json.loads(summary.read_text())
    assert data["sim_time"] == 0.5 and data["seed"] == 3 and data["graph"]["edges"] == 6


def test_run_set_bare_word_is_a_string(tmp_path):
    code = main(["run", str(FIG9), "--no-video", "-q", "--summary", str(tmp_path / "s.json"),
                 "--set", "sim.duration=0.2", "--set", "graph.kind=complete", "--set", "graph.edges=[]"])
    # graph.kind = complete accepts no edges: the override is validated like the file
    assert code == 2 and not (tmp_path / "s.json").exists()


@pytest.mark.parametrize("setting, message", [
    ("controller.gain", "--set controller.gain: expected KEY=VALUE"),
    ("controller.gian=2", "controller.gian: unknown key; did you mean 'gain'?"),
    ("robots[9].count=5", "robots[9]: no such element"),
])
def test_run_bad_set_exits_2_with_one_line(tmp_path, capsys, setting, message):
    summary = tmp_path / "s.json"
    assert main(["run", str(FIG9), "--no-video", "--summary", str(summary), "--set", setting]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not summary.exists()


@pytest.mark.parametrize("setting, expected", [
    ("controller.gian=2", "--set controller.gian: unknown key; did you mean 'gain'?"),
    ("sensing.delay=-1", "--set sensing.delay: must be >= 0, got -1"),
    ('graph={kind = "rign"}', "--set graph.kind: unknown value 'rign'"),
    ("robots[9].count=5", "--set robots[9]: no such element (the file has 1)"),
])
def test_run_set_errors_are_blamed_on_set_not_on_the_file(tmp_path, capsys, setting, expected):
    assert main(["run", str(CROWD), "--no-video", "--summary", str(tmp_path / "s.json"), "--set", setting]) == 2
    err = capsys.readouterr().err
    assert err.startswith(expected) and err.count("\n") == 1


def test_a_file_error_that_an_override_caused_names_the_override(tmp_path, capsys):
    assert main(["run", str(CROWD), "--no-video", "--set", "robots[0].count=5000"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{CROWD}: robots[0].placement.region: too small for 5000 robots")
    assert err.endswith("(with --set robots[0].count)")
