"""Notebook display without Jupyter: the HTML IPython would show for a clip and a result."""

import base64
import re

from conftest import world_text

import robotsim
from robotsim.notebook import summary_html

SMALL = world_text(sim="dt = 0.01\nduration = 1.0\ncontrol_dt = 0.02", render="fps = 10")


def test_show_embeds_the_clip_and_key_numbers(tmp_path, monkeypatch):
    world_file = tmp_path / "w.toml"
    world_file.write_text(SMALL)
    monkeypatch.chdir(tmp_path)
    clip = robotsim.show(str(world_file))
    page = clip._repr_html_()
    match = re.search(r'src="data:video/mp4;base64,([A-Za-z0-9+/=]+)"', page)
    assert match, "no embedded video"
    mp4 = base64.b64decode(match.group(1))
    assert mp4[4:8] == b"ftyp" and mp4 == clip.video
    assert "robots" in page and "simulated" in page and "1 s" in page
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.toml"]  # nothing written by hand or by show

    from robotsim.video import probe

    saved = clip.save(tmp_path / "clip.mp4")
    frames, _ = probe(saved)
    assert frames == 11


def test_show_accepts_a_shipped_name_and_a_short_duration():
    clip = robotsim.show("paper_fig6_robot2_moves", duration=0.5, width=320, height=240)
    assert clip.result.summary["sim_time"] == 0.5 and len(clip.video) > 1000


def test_summary_html_has_units_and_skips_missing():
    page = summary_html({"robots": 6, "final_spread": 0.3752, "convergence_time": None, "converged": False,
                         "predicted_meeting_point": [3.55, 1.5]}, title="a <b>")
    assert "0.3752 m" in page and "(3.55, 1.5) m" in page and "no" in page
    assert "converged at" not in page and "a &lt;b&gt;" in page
    angle = summary_html({"disagreement_final": 0.02, "quantity_unit": "rad"})
    assert "0.02 rad" in angle  # the law's own unit


def test_a_result_shows_its_key_numbers_in_a_notebook(tmp_path):
    world_file = tmp_path / "w.toml"
    world_file.write_text(SMALL)
    result = robotsim.run(str(world_file))
    page = result._repr_html_()
    assert "<table" in page and "robots" in page and "final spread" in page and " m<" in page
    assert "test" in page  # the world's name as the title


def test_run_runs_to_its_end_time_or_for_a_duration_as_asked():
    """`run()` runs TO the world's duration (as the README says), `run(until=T)` to T, `run(duration=D)` for D
    more seconds: after 100 steps of a 1 s world, run() ends at 1 s, not 2 s."""
    import pytest

    from robotsim.config import loads
    from robotsim.simulation import Simulation

    sim = Simulation(loads(SMALL, source="w.toml"))  # control_dt 0.02 s, duration 1 s
    for _ in range(10):
        sim.step()
    assert sim.run().summary["sim_time"] == pytest.approx(1.0)
    assert sim.run().summary["sim_time"] == pytest.approx(1.0)  # already there: no step
    assert sim.run(duration=0.5).summary["sim_time"] == pytest.approx(1.5)
    assert sim.run(until=2.0).summary["sim_time"] == pytest.approx(2.0)
    assert sim.run(1.0).summary["sim_time"] == pytest.approx(2.0)  # `until` is the first argument
    with pytest.raises(ValueError, match="not both"):
        sim.run(until=3.0, duration=1.0)


def test_the_table_names_the_law_and_says_met_at_only_when_it_met():
    met = summary_html({"law": "rendezvous", "converged": True, "convergence_time": 9.3,
                        "final_meeting_point": [3.55, 1.5]})
    assert "rendezvous" in met and "met at" in met and "not met" not in met
    missed = summary_html({"law": "rendezvous", "converged": False, "final_meeting_point": [3.5, 1.6]})
    assert "met at" not in missed and "centroid at the end (not met)" in missed and "rendezvous" in missed


def test_a_summary_has_a_short_repr(tmp_path):
    world_file = tmp_path / "w.toml"
    world_file.write_text(SMALL)
    summary = robotsim.run(str(world_file)).summary
    text = repr(summary)
    assert len(text) < 300 and "\n" not in text, text
    assert text.startswith("<Summary 'test', rendezvous law, 3 robots, t = 1 s: ") and "converged" in text
