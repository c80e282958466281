"""The safety filter's own sensor (`[safety] sensor`): the collision ring with its own faults
(`[safety.ring]`, the robust bound of robotsim.faults), and the camera-only filter with its warning.

The ring worlds are the head-on ring of tests/test_faults.py (20 robots through the middle at 1 m/s, margin
2 cm), with the faults stated for the ring alone: the consensus channel stays exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from robotsim.config import ConfigError, loads
from robotsim.faults import NOISE_SIGMAS, collision_faults, faulty_proximity, worst_error
from robotsim.geometry import rotate_unit
from robotsim.safety import barrier_distance, listen_steps
from robotsim.simulation import Simulation

from conftest import HEAD_ON_RING

RING = HEAD_ON_RING


def ring_world(ring: str = "", sensing: str = "", robust: bool = True, duration: float = 8.0):
    """The head-on ring with `ring` as the body of [safety.ring] and `sensing` as that of [sensing]."""
    text = RING.format(duration=duration, robust=str(robust).lower())
    if ring:
        text += "[safety.ring]\n" + ring + "\n"
    if sensing:
        text += "[sensing]\n" + sensing + "\n"
    return loads(text, source="ring.toml")


def run(world) -> dict:
    sim = Simulation(world, record=False)
    for _ in range(world.sim.control_steps):
        sim.step()
    return sim.summary()


TWO = """
[[robots]]
count = 2
placement = { kind = "line", start = [1, 1], end = [2, 1] }
"""


@pytest.mark.parametrize(("extra", "message"), [
    ("[safety]\nsensor = 'sonar'", r"^w\.toml: safety\.sensor: unknown value 'sonar' \(one of ring, camera\)"),
    ("[safety]\nsensor = 1", r"^w\.toml: safety\.sensor: must be a string"),
    ("[safety]\nring = 0.1", r"^w\.toml: safety\.ring: must be a table"),
    ("[safety.ring]\nnoize = 0.1", r"^w\.toml: safety\.ring\.noize: unknown key; did you mean 'noise'\?"),
    ("[safety.ring]\nnoise = -0.1", r"^w\.toml: safety\.ring\.noise: must be >= 0"),
    ("[safety.ring]\ndelay = 'long'", r"^w\.toml: safety\.ring\.delay: must be a number"),
    ("[safety.ring]\ndropout = 1.0", r"^w\.toml: safety\.ring\.dropout: must be < 1"),
    ("[safety]\nsensor = 'camera'\n[safety.ring]\nnoise = 0.01",
     r"^w\.toml: safety\.ring\.noise: states the ring's faults, but safety\.sensor = 'camera' gives the filter "
     r"no ring"),
    ("[sensing]\nfaults = 'all'\ndelay = 0.1\n[safety.ring]\ndelay = 0.05",
     r"^w\.toml: safety\.ring\.delay: is 0\.05, but \[sensing\] faults = 'all' gives the ring the \[sensing\] "
     r"delay = 0\.1"),
])
def test_bad_sensor_and_ring_keys_name_the_key(extra, message):
    with pytest.raises(ConfigError, match=message) as info:
        loads(TWO + extra, source="w.toml")
    assert "\n" not in str(info.value)


def test_bad_ring_key_is_one_line_and_exit_2_from_the_command_line(tmp_path, capsys):
    from robotsim.cli import main

    path = tmp_path / "bad.toml"
    path.write_text(TWO + "[safety.ring]\ndropout = -0.5\n", encoding="utf-8")
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("bad.toml: safety.ring.dropout: must be >= 0, got -0.5") and "\n" not in err
    assert "Traceback" not in err


def test_ring_faults_the_world_may_state_twice_only_when_they_agree():
    """faults = "all" copies [sensing]'s faults onto the ring; a [safety.ring] that repeats them is consistent."""
    world = loads(TWO + "[sensing]\nfaults = 'all'\nnoise = 0.01\n[safety.ring]\nnoise = 0.01\n", source="w.toml")
    assert collision_faults(world).noise == 0.01
    default = loads(TWO, source="w.toml")
    assert default.safety.sensor == "ring" and not faulty_proximity(default)


def test_ring_faults_reach_the_collision_channel_only():
    """[safety.ring] noise: the proximity rows carry the ring's noise and its bound 4 sigma (nobody has moved
    yet); the consensus rows stay exact, and the filter's proximity rows are those faults = "all" gives
    with the same numbers (the ring's faults have their own random stream)."""
    own = Simulation(ring_world("noise = 0.02"), record=False)
    copied = Simulation(ring_world(sensing="faults = 'all'\nnoise = 0.02"), record=False)
    exact = Simulation(ring_world(), record=False)
    m, c, e = own.measure(), copied.measure(), exact.measure()
    assert m.near_uncertainty is not None and np.allclose(m.near_uncertainty, NOISE_SIGMAS * 0.02)
    assert np.array_equal(m.near_relative_position, c.near_relative_position)
    assert not np.allclose(m.near_relative_position, e.near_relative_position)
    assert np.array_equal(m.relative_position, e.relative_position)  # the consensus channel: exact
    assert not np.array_equal(c.relative_position, e.relative_position)  # faults = "all": noisy too
    assert exact.measure().near_uncertainty is None


def test_ring_faults_widen_the_range_and_tighten_every_barrier_by_the_bound():
    """The range grows by 2 E_max and each robot barrier's bound is s gamma ((|z| - E)^2 - D^2) / 2, with
    E the measurement's error bound (docs/safety.md, *Imperfect sensing*)."""
    exact = Simulation(ring_world(), record=False)
    noisy = Simulation(ring_world("noise = 0.02"), record=False)
    assert noisy.safety_range == pytest.approx(exact.safety_range + 2 * NOISE_SIGMAS * 0.02)
    world = ring_world("noise = 0.02\ndelay = 0.1\ndropout = 0.5")
    age = (5 + 20) * 0.02  # the delay in control steps and p^k <= 1e-6 losses in a row (k = 20 at p = 0.5)
    assert worst_error(world) == pytest.approx(NOISE_SIGMAS * 0.02 + 2 * 1.0 * age)
    # the barrier bounds themselves: the filter's rows against the formula from the measurements
    sim = Simulation(ring_world("noise = 0.02", duration=2.0), record=False)
    for _ in range(40):  # the robots are close enough to sense each other by now
        sim.step()
    m = sim.measure()
    assert sim.safety is not None and len(m.near_receiver) > 0
    rows, normals, bounds = sim.safety.constraints(m)
    z = m.near_relative_position
    E = m.near_uncertainty
    D = barrier_distance(0.24, 0.02, sim.world)  # two radii of 0.12 m and the margin
    share = 0.5  # alike robots share each barrier evenly
    expected = share * sim.world.safety.gamma * (np.maximum(np.hypot(z[:, 0], z[:, 1]) - E, 0.0) ** 2 - D ** 2) / 2
    # each centre barrier is two half-planes (z_x +- E, z_y) with the tightened bound
    for p in range(len(m.near_receiver)):
        hits = (rows == m.near_receiver[p]) & (normals[:, 1] == z[p, 1]) \
            & ((normals[:, 0] == z[p, 0] + E[p]) | (normals[:, 0] == z[p, 0] - E[p]))
        assert np.count_nonzero(hits) == 2, p
        assert np.allclose(bounds[hits], expected[p])
    # the exact filter on the same geometry keeps the looser bound s gamma (|z|^2 - D^2) / 2
    assert np.all(expected < share * sim.world.safety.gamma * (np.hypot(z[:, 0], z[:, 1]) ** 2 - D ** 2) / 2)


def test_ring_error_bound_holds_for_every_measurement():
    """The ring's own delay and dropout (no noise): |measured - true| <= E for every proximity row, as with
    faults = "all" (tests/test_faults.py), while the consensus channel is exact."""
    sim = Simulation(ring_world("delay = 0.1\ndropout = 0.5", duration=4.0), record=False)
    assert sim.proximity_faults is not None and sim.proximity_faults.delay_steps == 5
    total, worst = 0, -np.inf
    for _ in range(150):
        m = sim.measure()
        receiver, sender = m.near_receiver, sim.proximity_faults.sender
        compass = np.exp(1j * sim.poses[:, 2])
        truth = rotate_unit(sim.poses[sender, :2] - sim.poses[receiver, :2], compass.conj()[receiver])
        error = np.hypot(*(truth - m.near_relative_position).T)
        worst = max(worst, float((error - m.near_uncertainty).max(initial=-np.inf)))
        total += len(error)
        assert m.frame_turn is None  # no consensus delay
        sim.step()
    assert total > 1000 and worst <= 1e-9, worst


def test_ring_dropout_makes_the_robots_listen_before_they_move():
    assert listen_steps(ring_world("dropout = 0.5")) == 20
    assert listen_steps(ring_world("noise = 0.02")) == 0
    assert listen_steps(ring_world(sensing="dropout = 0.5")) == 0  # consensus loss only: the ring is exact


def test_per_robot_delays_on_the_collision_channel_count_the_largest():
    """faults = "all" with a group's own delay: the collision channel is as old as the oldest robot's
    readings (the sensor's history), and the range and bound allow for that age."""
    world = loads(TWO.replace("count = 2", "count = 2\ndelay = 0.2") + "[sensing]\nfaults = 'all'\ndelay = 0.05\n",
                  source="w.toml")
    sim = Simulation(world, record=False)
    assert sim.proximity_faults is not None and sim.proximity_faults.delay_steps == 20
    assert worst_error(world) == pytest.approx(2 * 0.5 * 0.2)  # [robot] max_speed 0.5 m/s by default, 0.2 s


@pytest.mark.parametrize("case", ["noise 2 cm", "delay 0.1 s", "all three"])
def test_robust_filter_keeps_its_margin_under_the_ring_s_own_faults(case):
    """The head-on ring with the faults on the ring alone: the robust filter keeps the 2 cm margin, the
    unmodified one on the same readings does not (docs/safety.md has the table)."""
    ring = {"noise 2 cm": "noise = 0.02", "delay 0.1 s": "delay = 0.1",
            "all three": "noise = 0.02\ndelay = 0.1\ndropout = 0.5"}[case]
    robust = run(ring_world(ring))
    plain = run(ring_world(ring, robust=False))
    assert robust["robot_contacts"] == 0 and robust["wall_contacts"] == 0
    assert robust["min_clearance"] >= 0.02, robust["min_clearance"]
    assert plain["robot_contacts"] > 0 or plain["min_clearance"] < 0.02, plain["min_clearance"]


def camera_text(fov=120.0, los=True, sensor="camera", extra=""):
    """TWO with every robot's camera `fov` degrees wide (line of sight `los`) and the filter on `sensor`."""
    return (TWO + f"[robot.camera]\nfov = {fov}\nline_of_sight = {str(los).lower()}\n"
            f"[safety]\nsensor = \"{sensor}\"\n" + extra)


def camera_world(fov=120.0, los=True, sensor="camera", extra=""):
    return loads(camera_text(fov, los, sensor, extra), source="w.toml")


def test_camera_sensor_warning_names_what_is_no_longer_guaranteed():
    from robotsim.advice import world_warnings

    expected = ("warning: safety.sensor = camera: robots outside a robot's 120-degree cone or hidden behind others "
                "are invisible to its safety filter; no collision guarantee (docs/safety.md)")
    assert world_warnings(camera_world()).count(expected) == 1
    assert ("warning: safety.sensor = camera: robots outside a robot's 90-degree cone are invisible to its safety "
            "filter; no collision guarantee (docs/safety.md)") in world_warnings(camera_world(90.0, los=False))
    short = world_warnings(camera_world(360.0, los=False, extra="[sensing]\nrange = 0.3\n"))
    assert any("robots beyond its camera's 0.3 m range (the filter needs" in w for w in short)
    # the ring, whatever the camera: no such warning
    assert not [w for w in world_warnings(camera_world(sensor="ring")) if "safety.sensor" in w]
    # a camera that sees all round, through bodies, as far as the filter needs, hides nothing from it
    assert not [w for w in world_warnings(camera_world(360.0, los=False)) if "safety.sensor" in w]
    # nothing to guard with the filter off
    disabled = loads(camera_text().replace("[safety]\n", "[safety]\nenabled = false\n"), source="w.toml")
    assert not [w for w in world_warnings(disabled) if "safety.sensor" in w]


def test_check_prints_the_camera_warning_once_on_stderr(tmp_path, capsys):
    from robotsim.cli import main

    path = tmp_path / "camera.toml"
    path.write_text(camera_text(), encoding="utf-8")
    assert main(["check", str(path)]) == 0
    captured = capsys.readouterr()
    assert captured.err.count("safety.sensor = camera") == 1 and "safety.sensor" not in captured.out
    path.write_text(camera_text(sensor="ring"), encoding="utf-8")
    assert main(["check", str(path)]) == 0
    assert "safety.sensor" not in capsys.readouterr().err


PAIR = """
seed = 3
[sim]
dt = 0.01
control_dt = 0.02
duration = 2.0
[arena]
width = 6.0
height = 4.0
[robot]
radius = 0.1
max_speed = 0.5
[robot.camera]
fov = 120.0
line_of_sight = {los}
[[robots]]
position = [3.0, 2.0]
heading = 0.0
[[robots]]
position = [{bx}, 2.0]
heading = {bh}
[safety]
sensor = "{sensor}"
"""


def driven_pair(sensor: str, a: float, b: float, bx: float, bh: float, los: bool = True) -> dict:
    """Robot 0 at (3, 2) facing +x and robot 1 at (bx, 2) facing bh, driven (the sandbox's keyboard driving,
    filtered like any command) at forward speeds a and b (m/s) for 2 s: the summary."""
    world = loads(PAIR.format(sensor=sensor, bx=bx, bh=bh, los=str(los).lower()), source="pair.toml")
    sim = Simulation(world, record=False)
    sim.overrides[0] = (a, 0.0)
    sim.overrides[1] = (b, 0.0)
    for _ in range(world.sim.control_steps):
        sim.step()
    return sim.summary()


@pytest.mark.parametrize("los", [False, True])
def test_camera_only_filter_lets_a_robot_back_into_one_behind_it_the_ring_does_not(los):
    """Robot 0 reverses at full speed towards robot 1, 0.3 m behind it, outside its 120-degree cone: with
    the camera its filter never sees robot 1 and backs into it; with the ring it stops short, the margin
    kept."""
    camera = driven_pair("camera", -0.5, 0.0, bx=2.5, bh=0.0, los=los)
    ring = driven_pair("ring", -0.5, 0.0, bx=2.5, bh=0.0, los=los)
    assert camera["robot_contacts"] > 0 and camera["min_clearance_after_start"] < 0.0
    assert ring["robot_contacts"] == 0 and ring["min_clearance_after_start"] >= 0.05


@pytest.mark.parametrize(("b", "bx", "bh"), [(0.0, 3.5, 0.0), (0.5, 3.5, math.pi)],
                         ids=["into a robot ahead", "head-on, both in each other's cone"])
def test_camera_only_filter_still_filters_what_the_camera_sees(b, bx, bh):
    """What still holds with the camera (docs/safety.md): a robot driving at a robot in its cone that does not
    close the gap itself, and a head-on pair inside each other's cones, keep the margin as with the ring."""
    summary = driven_pair("camera", 0.5, b, bx=bx, bh=bh)
    assert summary["robot_contacts"] == 0 and summary["min_clearance_after_start"] >= 0.05


def _campaign():
    import importlib.util
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "tools", "campaign.py")
    spec = importlib.util.spec_from_file_location("campaign", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_camera_trust_campaign_world_has_the_cameras_and_the_ring():
    campaign = _campaign()
    data = campaign.with_camera(campaign.generate(6), 90.0)
    world, _ = campaign.finish(data)
    assert np.allclose(world.robots.fov, math.radians(90.0)) and world.robots.line_of_sight.all()
    assert world.safety.sensor == "ring" and world.has_camera
    row = campaign.run_world(6, duration=1.0, fov=90.0)
    assert row["passed"] and row["robot_contacts"] == 0 and row["fov"] == 90.0 and row["steps"] == 50, row
    assert row["cluster"].startswith("n/a")


@pytest.mark.slow
@pytest.mark.parametrize("fov", [90.0, 120.0, 180.0])
def test_camera_trust_campaign_keeps_every_robot_apart(fov):
    """The first 60 campaign worlds, 15 s each, every robot's consensus sensor a camera of `fov` degrees with
    line of sight, the filter on its ring (with [sensing]'s faults, faults = "all"): no contact, no
    non-finite value, no exception, no slow step (docs/safety.md has the numbers)."""
    campaign = _campaign()
    rows = [campaign.run_world(k, duration=15.0, fov=fov) for k in range(60)]
    failed = [(r["world"], r["why"]) for r in rows if not r["passed"]]
    assert not failed, failed
    assert sum(r["robot_contacts"] for r in rows) == 0 and sum(r["wall_contacts"] for r in rows) == 0
    assert min(r["min_clearance_after_start"] for r in rows) >= 0.05 - 1e-9  # the default margin


@pytest.mark.parametrize("sensor", ["camera", "ring"])
def test_run_prints_the_camera_warning_once_exactly_with_the_camera(tmp_path, capsys, sensor):
    import json

    from robotsim.cli import main

    path = tmp_path / "pair.toml"
    path.write_text(PAIR.format(sensor=sensor, bx=2.5, bh=0.0, los="true").replace("duration = 2.0", "duration = 0.2"),
                    encoding="utf-8")
    summary = tmp_path / "pair.json"
    assert main(["run", str(path), "--no-video", "-q", "--summary", str(summary)]) == 0
    err = capsys.readouterr().err
    assert err.count("safety.sensor = camera") == (1 if sensor == "camera" else 0), err
    if sensor == "camera":
        line = next(line for line in err.splitlines() if "safety.sensor" in line)
        assert line == (f"{path}: warning: safety.sensor = camera: robots outside a robot's 120-degree cone or "
                        "hidden behind others are invisible to its safety filter; no collision guarantee "
                        "(docs/safety.md)")
    assert json.loads(summary.read_text(encoding="utf-8"))["robot_contacts"] == 0


@pytest.mark.parametrize("faults", ["", "[sensing]\nfaults = 'all'\nnoise = 0.01\n"], ids=["exact", "faults all"])
def test_camera_only_filter_senses_exactly_the_robots_in_view(faults):
    """Robot 0 faces away from robot 1 behind it, robot 1 faces robot 0: only robot 1 senses robot 0 (with
    faults = "all" too, whose rows then carry their bound); with the ring both sense each other."""
    text = PAIR.format(sensor="camera", bx=2.5, bh=0.0, los="true") + faults
    sim = Simulation(loads(text, source="pair.toml"), record=False)
    m = sim.measure()
    assert m.near_receiver.tolist() == [1]
    assert m.near_relative_position[0, 0] == pytest.approx(0.5, abs=0.05)  # robot 0, 0.5 m ahead of robot 1
    assert (m.near_uncertainty is not None) == bool(faults)
    ring = Simulation(loads(text.replace('sensor = "camera"', 'sensor = "ring"'), source="pair.toml"), record=False)
    assert sorted(ring.measure().near_receiver.tolist()) == [0, 1]


def test_camera_only_filter_reads_the_cameras_of_robots_added_live():
    sim = Simulation(loads(PAIR.format(sensor="camera", bx=2.5, bh=0.0, los="true"), source="pair.toml"),
                     record=False)
    sim.add_robot((3.4, 2.0))  # ahead of robot 0, inside its cone; it copies robot 0's camera
    for _ in range(5):
        sim.step()
    m = sim.measure()
    assert sim.count == 3 and 0 in m.near_receiver.tolist()
