"""Extreme parameters: no non-finite value, no contact, no hang; a one-line warning where an assumption
breaks (the discrete-time bound T*, gamma control_dt > 1, a safety range too short to brake)."""

from __future__ import annotations

import numpy as np
import pytest

from robotsim import cli
from robotsim.advice import world_warnings
from robotsim.config import loads
from robotsim.simulation import Simulation

from conftest import world_text

RING = '\n[[robots]]\ncount = 8\nplacement = { kind = "circle", center = [3.0, 2.0], radius = 1.5 }\nheading = "random"\n'
CORNERS = "".join(f"\n[[robots]]\nposition = [{x}, {y}]\n" for x, y in
                  [(0.16, 0.16), (5.84, 0.16), (0.16, 3.84), (5.84, 3.84)])
RADII = ("\n[[robots]]\nposition = [1.0, 2.0]\nradius = 0.5\n[[robots]]\nposition = [3.0, 2.0]\nradius = 0.05\n"
         "[[robots]]\nposition = [4.0, 1.0]\nradius = 0.05\n[[robots]]\nposition = [5.0, 3.0]\nradius = 0.3\n")

CASES = {
    "gain 1e3": (world_text(controller='kind = "rendezvous"\ngain = 1000.0', robots=RING), "T*"),
    "gain 1e3, leader-follower": (world_text(controller='kind = "leader_follower"\ngain = 1000.0', robots=RING), "T*"),
    "dt 0.1": (world_text(sim="dt = 0.1\nduration = 10.0", robots=RING), None),
    "control_dt 1.0": (world_text(sim="dt = 0.01\ncontrol_dt = 1.0\nduration = 10.0", robots=RING), "T*"),
    "max_turn_rate 0.01": (world_text(robot="radius = 0.1\nmax_speed = 0.5\nmax_turn_rate = 0.01", robots=RING), None),
    "one robot": (world_text(robots="\n[[robots]]\nposition = [1.0, 1.0]\n"), None),
    "200 robots in a 3 m box": (world_text(
        arena="width = 3.0\nheight = 3.0", robot="radius = 0.05\nmax_speed = 0.5\nmax_turn_rate = 4.0",
        sim="dt = 0.01\nduration = 2.0", graph='kind = "proximity"\nradius = 0.5',
        robots='\n[[robots]]\ncount = 200\nplacement = { kind = "random" }\nheading = "random"\n'), None),
    "robots at the corners": (world_text(robots=CORNERS), None),
    "radii differing 10x": (world_text(robots=RADII, sim="dt = 0.01\nduration = 6.0"), None),
    "short safety range": (world_text(robots=RING, safety="range = 0.2"), "must start to brake"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_extreme_parameters_stay_finite_and_contact_free(case):
    text, warning = CASES[case]
    world = loads(text, source="x.toml")
    sim = Simulation(world)
    for _ in range(world.sim.control_steps):
        sim.step()
        assert np.all(np.isfinite(sim.poses))
        assert np.all(np.isfinite(sim.speed_command)) and np.all(np.isfinite(sim.turn_command))
    summary = sim.summary()
    assert summary["robot_contacts"] == 0 and summary["wall_contacts"] == 0
    assert summary["min_clearance"] is None or summary["min_clearance"] >= 0
    warnings = world_warnings(world)
    if warning is None:
        assert warnings == []
    else:
        assert any(warning in w for w in warnings), warnings
        assert all("\n" not in w for w in warnings)


def test_gamma_beyond_the_sampling_assumption_warns():
    world = loads(world_text(sim="dt = 0.01\ncontrol_dt = 0.5\nduration = 2.0", robots=RING), source="x.toml")
    assert any("gamma control_dt <= 1" in w for w in world_warnings(world))


def test_check_and_run_print_the_warning_and_go_on(tmp_path, capsys):
    path = tmp_path / "w.toml"
    path.write_text(CASES["control_dt 1.0"][0], encoding="utf-8")
    assert cli.main(["check", str(path)]) == 0
    err = capsys.readouterr().err
    assert f"{path}: warning: sim.control_dt = 1 s is at or above the discrete-time bound T*" in err
    assert cli.main(["run", str(path), "--no-video", "--summary", str(tmp_path / "s.json"), "--quiet"]) == 0
    assert "T* = 2 / (gain lambda_max)" in capsys.readouterr().err
