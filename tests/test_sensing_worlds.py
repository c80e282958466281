"""The sensing worlds (worlds/sensing_*.toml) show what their comments claim, in numbers, and the rendezvous
law's search turn (`search_turn_rate`) copes with a robot that measures no one."""

import numpy as np
import pytest
from robotsim.config import load, loads
from robotsim.laws import check_law, find
from robotsim.simulation import Simulation

from conftest import WORLDS, world_text

# Robots 0 and 1 within sensing range of each other, robot 2 beyond it: robot 2 measures no one.
ISOLATED = dict(
    robot="radius = 0.05\nmax_speed = 0.5\nmax_turn_rate = 4.0",
    sim="dt = 0.01\nduration = 2.0",
    sensing="range = 1.5",
    robots="\n[[robots]]\nposition = [1.0, 1.0]\n[[robots]]\nposition = [2.0, 1.5]\nheading = 1.0\n"
           "[[robots]]\nposition = [5.0, 3.0]\nheading = -2.0\n",
)


def isolated_run(search: float, safety: bool, seconds: float = 1.0) -> np.ndarray:
    """Poses (N, 3) after `seconds` of the ISOLATED world with `search_turn_rate = search` rad/s."""
    controller = f'kind = "rendezvous"\ngain = 1.0\nsearch_turn_rate = {search}'
    world = loads(world_text(controller=controller, safety=f"enabled = {str(safety).lower()}", **ISOLATED))
    sim = Simulation(world, record=False)
    sim.run(duration=seconds)
    return np.array(sim.poses)


@pytest.mark.parametrize("safety", [False, True])
def test_a_robot_that_measures_no_one_turns_in_place_at_the_declared_rate(safety):
    still = isolated_run(0.0, safety)
    turning = isolated_run(1.5, safety)
    assert still[2] == pytest.approx([5.0, 3.0, -2.0], abs=1e-9)  # without the search it waits
    assert turning[2, :2] == pytest.approx([5.0, 3.0], abs=2e-3)  # in place
    turned = np.angle(np.exp(1j * (turning[2, 2] - (-2.0))))
    assert turned == pytest.approx(1.5 * 1.0, abs=0.05)  # 1.5 rad/s for 1 s, counter-clockwise
    # robots that measure a neighbour run rendezvous exactly as without the search
    np.testing.assert_array_equal(turning[:2], still[:2])
    assert np.hypot(*(turning[0, :2] - [1.0, 1.0])) > 0.05  # and they did move


def test_the_search_turn_is_capped_by_the_robots_turn_rate():
    turning = isolated_run(10.0, False, seconds=0.5)  # max_turn_rate = 4 rad/s
    turned = np.angle(np.exp(1j * (turning[2, 2] - (-2.0))))
    assert turned == pytest.approx(4.0 * 0.5, abs=0.05)


def test_the_search_turn_is_a_validated_parameter_with_a_unit():
    law = find("rendezvous")
    (parameter,) = [p for p in law.parameters if p.name == "search_turn_rate"]
    assert (parameter.unit, parameter.default) == ("rad/s", 0.0)
    with pytest.raises(Exception, match="controller.search_turn_rate"):
        loads(world_text(controller='kind = "rendezvous"\nsearch_turn_rate = -1.0'))


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "crowd_rendezvous"])  # safety off, on
def test_the_search_law_keeps_the_law_contract(name):
    text = (WORLDS / f"{name}.toml").read_text()
    world = loads(text.replace('kind = "rendezvous"', 'kind = "rendezvous"\nsearch_turn_rate = 2.0', 1))
    assert world.controller.params["search_turn_rate"] == 2.0
    assert check_law(find(world.controller.kind, world.source), world) == []


def summary_of(name: str, **overrides) -> dict:
    """The run summary (a dict) of the shipped world NAME with key-path `overrides` (as `--set` gives them)."""
    return Simulation(load(WORLDS / f"{name}.toml", overrides=overrides)).run().summary.to_dict()


def test_per_robot_latency_under_its_margin_meets_and_past_it_oscillates():
    world = load(WORLDS / "sensing_latency_margin.toml")
    delays = np.asarray(world.robots.delay)
    assert len(set(np.round(delays, 6))) == world.robots.count  # each robot its own latency
    assert delays.min() >= 0.05 and delays.max() <= 0.35
    under = summary_of("sensing_latency_margin")
    kappa = under["delay_scale_bound"]
    assert 1.2 < kappa < 2.0  # under the margin, not far under it
    assert under["converged"] and under["measured_rate_late"] < -0.5  # 1/s: ln(disagreement) falls
    scale = 1.1 * kappa  # every latency 10 % past the margin (both bounds scaled: each draw scales with them)
    over = summary_of("sensing_latency_margin", **{"robots[0].delay": [0.05 * scale, 0.35 * scale]})
    assert over["delay_scale_bound"] == pytest.approx(1 / 1.1, abs=0.03)
    assert not over["converged"]
    assert over["measured_rate_late"] > 0.0  # the disagreement grows


def test_check_warns_of_per_robot_latencies_past_their_margin_and_not_under_it():
    from robotsim.theory import parameter_warnings

    assert parameter_warnings(load(WORLDS / "sensing_latency_margin.toml")) == []  # no uniform-delay bound misread
    (warning,) = parameter_warnings(load(WORLDS / "sensing_latency_margin.toml",
                                         overrides={"robots[0].delay": [0.1, 0.7]}))
    assert "the robots' delays (up to" in warning and "stable while scaled by less than 0.7" in warning
