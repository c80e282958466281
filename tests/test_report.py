"""The run report page: its content, atomic writing, and a real headless Chromium that loads and plays it."""

import json
import re
import shutil
from pathlib import Path

import pytest
from conftest import world_text

from robotsim.cli import main
from robotsim.report import render_report, theory_rows, versions

SMALL = world_text(sim="dt = 0.01\nduration = 2.0\ncontrol_dt = 0.02", render="width = 320\nheight = 240\nfps = 10")
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)


@pytest.fixture
def report(tmp_path):
    world = tmp_path / "small.toml"
    world.write_text(SMALL)
    out = tmp_path / "out"
    code = main(["run", str(world), "-o", str(out / "small.mp4"), "--summary", str(out / "small.json"),
                 "--report", str(out / "small.html"), "-q"])
    assert code == 0
    return out / "small.html"


def test_theory_rows_compare_prediction_and_measurement():
    summary = {"predicted_meeting_point": [3.55, 1.5], "final_meeting_point": [3.55, 1.53],
               "predicted_rate": -1.4, "measured_rate": -1.3, "predicted_convergence_time": 3.3,
               "convergence_time": 4.0, "delay_bound": 0.296, "delay_effective": 0.2}
    rows = {r[0]: r for r in theory_rows(summary)}
    point = rows["meeting point of the look-ahead points"]
    assert point[1] == "(3.55, 1.5) m" and point[2] == "(3.55, 1.53) m" and point[3] == "0.03 m"
    assert rows["convergence rate of the disagreement"][3] == "0.1 1/s"
    assert rows["time to converge"][3] == "0.7 s"
    assert rows["delay bound tau*"][3] == "0.096 s"
    assert theory_rows({}) == []
    noisy = {r[0]: r for r in theory_rows({"predicted_noise_disagreement": 0.01, "disagreement_final": 0.012,
                                           "quantity_unit": "m"})}
    assert noisy["steady disagreement under measurement noise"][1:4] == ("0.01 m", "0.012 m", "0.002 m")


def test_page_has_every_part_and_nothing_from_the_network(report):
    page = report.read_text()
    for part in ("<video", 'src="small.mp4"', "Theory against measurement", "data:image/png;base64,",
                 "World file", "[controller]", "Versions", "pymunk", "robotsim run"):
        assert part in page, part
    summary = json.loads((report.parent / "small.json").read_text())
    assert ("how it met" if summary["converged"] else "why not met") in page
    # self-contained: no address of any server in a src, href or url()
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page)
    assert "url(" not in page and "@import" not in page
    assert not [p.name for p in report.parent.iterdir() if p.name.startswith(".")]  # no temporary left
    assert json.loads((report.parent / "small.json").read_text())["robots"] == 3
    assert versions()["numpy"][0].isdigit()


def test_the_reproduce_command_carries_the_overrides(tmp_path):
    world = tmp_path / "w.toml"
    world.write_text(SMALL)
    page_path = tmp_path / "r.html"
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "--set",
                 "controller.gain=2", "--report", str(page_path), "-q"]) == 0
    page = page_path.read_text()
    assert "--set=controller.gain=2" in page and "--no-video" in page


def test_bad_report_path_is_one_line_exit_2(tmp_path, capsys):
    world = tmp_path / "w.toml"
    world.write_text(SMALL)
    assert main(["run", str(world), "--no-video", "--report", str(tmp_path / "r.pdf")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--report" in err and ".html" in err
    assert not (tmp_path / "out").exists()


def test_interrupted_report_leaves_no_file(tmp_path, monkeypatch):
    import robotsim.report as report_module

    def boom(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report_module, "render_report", boom)
    world = tmp_path / "w.toml"
    world.write_text(SMALL)
    code = main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"),
                 "--report", str(tmp_path / "r.html"), "-q"])
    assert code == 130
    assert not list(tmp_path.glob("*.htm*")) and not list(tmp_path.glob(".r.html*"))


def test_render_report_without_video_or_record():
    from types import SimpleNamespace

    world = SimpleNamespace(name="w <1>", source="x.toml", render=SimpleNamespace(width=320))
    page = render_report(world, SimpleNamespace(summary={"robots": 2}, recorder=None))
    assert "w &lt;1&gt;" in page and "No video" in page and "No plots" in page


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)")
def test_page_in_a_real_headless_browser(report, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
    problems: list[str] = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--autoplay-policy=no-user-gesture-required"])
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 1400})
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda exc: problems.append(f"page error: {exc}"))
            page.on("requestfailed", lambda r: problems.append(f"failed: {r.url}"))
            page.on("request", lambda r: problems.append(f"network: {r.url}")
                    if not r.url.startswith(("file:", "data:")) else None)
            page.goto(report.as_uri(), wait_until="load")
            images = page.evaluate("[...document.images].map(i => [i.complete, i.naturalWidth])")
            assert images and all(done and width > 100 for done, width in images)
            page.wait_for_function("document.querySelector('video').readyState >= 2", timeout=20000)
            assert page.evaluate("document.querySelector('video').videoWidth") == 320
            page.evaluate("document.querySelector('video').play()")
            page.wait_for_function("document.querySelector('video').currentTime > 0.5", timeout=20000)
            assert page.evaluate("document.querySelector('video').error") is None
            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot), full_page=True)
            assert shot.stat().st_size > 20000
        finally:
            browser.close()
    assert problems == []


def test_the_page_reads_at_900_px_and_says_what_wall_time_counts(report, tmp_path):
    """At 900 px nothing is clipped (the "how it met" sentence wraps instead of a cell with a scrollbar), and
    the wall time says what it counts."""
    page_text = report.read_text()
    assert "the control steps alone" in page_text
    if CHROMIUM is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page(viewport={"width": 900, "height": 900})
            page.goto(report.as_uri(), wait_until="load")
            assert page.evaluate("document.documentElement.scrollWidth") <= 900
            clipped = page.evaluate("[...document.querySelectorAll('td, th')]"
                                    ".filter(c => c.scrollWidth > c.clientWidth + 1).map(c => c.textContent)")
            assert clipped == []
            met = page.evaluate("(() => { const row = [...document.querySelectorAll('table.facts tr')]"
                                ".find(r => /how it met|why not met/.test(r.cells[0].textContent));"
                                " return [row.cells[1].getBoundingClientRect().height,"
                                " row.cells[0].getBoundingClientRect().height]; })()")
            assert met[0] > 0
            page.screenshot(path=str(tmp_path / "report-900.png"))
        finally:
            browser.close()
