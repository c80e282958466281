"""The clearance at the start and the clearance the robots reached after it, reported apart (summary and
the video's text band): a start inside the safety margin is where the world put the robots."""

from __future__ import annotations

from robotsim.config import loads
from robotsim.scene import scene_of
from robotsim.simulation import Simulation

from conftest import world_text

CLOSE = ("\n[[robots]]\nposition = [2.0, 2.0]\n[[robots]]\nposition = [2.21, 2.0]\nheading = 3.14159\n"
         "[[robots]]\nposition = [4.0, 3.0]\n")


def test_start_inside_the_margin_is_reported_apart_from_what_followed():
    world = loads(world_text(robots=CLOSE, sim="dt = 0.01\nduration = 3.0"), source="w.toml")
    sim = Simulation(world)
    for _ in range(world.sim.control_steps):
        sim.step()
    summary = sim.summary()
    assert abs(summary["start_clearance"] - 0.01) < 1e-9
    assert summary["min_clearance"] == min(summary["start_clearance"], summary["min_clearance_after_start"])
    # the barrier keeps h >= h(0) exp(-gamma t) > -(contact): the robots never touch, and the gap they reach
    # after the start is reported on its own
    assert summary["robot_contacts"] == 0 and summary["min_clearance_after_start"] > 0
    slots = {slot.label: slot.value for slot in scene_of(sim).metrics}
    assert slots["min clearance"] == f"{summary['min_clearance_after_start'] * 100:.3g} cm"
    assert slots["at start"] == "1 cm"  # the start's 1 cm gap, inside the 5 cm margin, shown on its own


def test_random_start_keeps_the_margin_so_the_band_shows_no_breach():
    robots = '\n[[robots]]\ncount = 40\nplacement = { kind = "random" }\nheading = "random"\n'
    world = loads(world_text(robots=robots, sim="dt = 0.01\nduration = 1.0"), source="w.toml")
    sim = Simulation(world)
    assert sim.clearance.at_start >= world.safety.margin
    for _ in range(world.sim.control_steps):
        sim.step()
    summary = sim.summary()
    assert summary["start_clearance"] >= world.safety.margin
    assert summary["min_clearance_after_start"] >= world.safety.margin
    assert "at start" not in {slot.label for slot in scene_of(sim).metrics}  # no start inside the margin
