"""Every shipped world validates and runs a few steps (so no world can rot), deterministically."""

import numpy as np
import pytest
import robotsim

from conftest import WORLDS

WORLD_FILES = sorted(WORLDS.glob("*.toml"))


def test_there_are_worlds():
    names = {p.name for p in WORLD_FILES}
    for required in ("paper_fig5_leader_follower.toml", "paper_fig6_robot2_moves.toml",
                     "paper_fig7_robot1_moves.toml", "paper_fig8_both_move.toml", "paper_fig9_rendezvous.toml"):
        assert required in names
    assert len([n for n in names if n.startswith("showcase_")]) >= 3


@pytest.mark.parametrize("path", WORLD_FILES, ids=lambda p: p.stem)
def test_world_loads_and_steps(path):
    world = robotsim.load_world(path)
    sim = robotsim.Simulation(world, record=False)
    for _ in range(3):
        sim.step()
    assert np.all(np.isfinite(sim.poses))
    assert sim.time == pytest.approx(3 * world.sim.control_dt)


def test_same_seed_same_trajectory():
    path = WORLDS / "showcase_ring30.toml"
    runs = []
    for _ in range(2):
        sim = robotsim.Simulation(robotsim.load_world(path))
        for _ in range(60):
            sim.step()
        runs.append(sim.poses.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_different_seed_changes_random_worlds():
    text = (WORLDS / "showcase_ring30.toml").read_text()
    a = robotsim.loads_world(text, source="a.toml")
    b = robotsim.loads_world(text.replace("seed = 30", "seed = 31"), source="b.toml")
    assert not np.allclose(a.robots.positions, b.robots.positions)


def test_the_readme_lists_every_world_and_its_links_resolve():
    import re

    from conftest import ROOT

    readme = (ROOT / "README.md").read_text()
    for path in WORLD_FILES:
        assert f"`{path.name}`" in readme, f"README's worlds table does not mention {path.name}"
    for target in re.findall(r"\]\(((?:docs|worlds)/[^)#]+)\)", readme):
        assert (ROOT / target).exists(), target
    table = readme[readme.index("## Worlds shipped"):readme.index("## World files")]
    for named in re.findall(r"`([a-z0-9_]+\.toml)`", table):  # and every world the table names is shipped
        assert (WORLDS / named).exists(), named


@pytest.mark.parametrize("stem", ["paper_fig6_robot2_moves", "paper_fig7_robot1_moves", "paper_fig8_both_move"])
def test_paper_titles_use_the_numbers_the_frame_shows(stem):
    """Robots are numbered from 0 and places are world x in metres, as on the video (not the paper's 1-based
    robots on its shifted axis)."""
    import re

    world = robotsim.load_world(WORLDS / f"{stem}.toml")
    robots = [int(n) for n in re.findall(r"\brobot (\d+)", world.name)]
    assert all(0 <= n < world.robots.count for n in robots)
    places = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?) m\b", world.name)]
    assert places, world.name
    starts = set(world.robots.positions[:, 0].round(6).tolist())
    sim = robotsim.Simulation(world, record=False)
    meeting = sim.theory.get("predicted_meeting_point")
    for x in places:  # each a start of a robot, or where they are predicted to meet
        assert x in starts or (meeting is not None and abs(x - meeting[0]) < 0.05), (x, starts, meeting)
