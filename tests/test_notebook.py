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
