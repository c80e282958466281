"""Every shipped world's summary agrees with the golden one (tests/golden/summaries.json) within the science
tolerances of tools/golden.py: whether and when the group met, where, the clearance and the contacts.

`python tools/golden.py` regenerates the file from the current code; a change that moves a number beyond its
tolerance either is a regression or says in its commit message, world by world, why the number moved."""

import sys

import pytest

from conftest import ROOT, WORLDS

sys.path.insert(0, str(ROOT / "tools"))
import golden

GOLDEN = golden.load()["worlds"]
LONG = {"swarm_1000", "swarm_10000", "showcase_proximity100", "showcase_ring30", "crowd_rendezvous", "head_on_ring"}


def test_every_shipped_world_has_a_golden_summary():
    assert sorted(GOLDEN) == sorted(path.stem for path in WORLDS.glob("*.toml"))


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in LONG else n for n in sorted(GOLDEN)])
def test_summary_agrees_with_the_golden_one(name):
    assert golden.compare(golden.summarise(WORLDS / f"{name}.toml"), GOLDEN[name]) == []


def test_compare_names_each_number_that_moved_beyond_its_tolerance():
    base = GOLDEN["paper_fig9_rendezvous"]
    assert golden.compare(dict(base), base) == []
    moved = dict(base, final_meeting_point=[base["final_meeting_point"][0] + 0.06, base["final_meeting_point"][1]],
                 robot_contacts=1, converged=not base["converged"])
    problems = golden.compare(moved, base)
    assert [p.split()[0] for p in problems] == ["converged", "final_meeting_point", "robot_contacts"]
    nudged = dict(base, final_meeting_point=[base["final_meeting_point"][0] + 0.04, base["final_meeting_point"][1]])
    assert golden.compare(nudged, base) == []
