"""Plots and logs: robotsim run --plot/--log and robotsim plot, written whole or not at all."""

import json

import numpy as np
import pytest

import robotsim
from robotsim import logs
from robotsim.cli import main
from robotsim.plots import figure, robot_color

SHORT = ("duration = 12.0 ", "duration = 2.0 ")


@pytest.fixture
def short_world(worlds_dir, tmp_path):
    path = tmp_path / "short.toml"
    path.write_text((worlds_dir / "future_delay.toml").read_text().replace(*SHORT))
    return path


def test_run_writes_plot_and_log_and_plot_redraws_it(short_world, tmp_path):
    fig, npz, csv, summary = tmp_path / "fig.png", tmp_path / "run.npz", tmp_path / "run.csv", tmp_path / "s.json"
    assert main(["run", str(short_world), "--no-video", "-q", "--summary", str(summary), "--plot", str(fig),
                 "--log", str(npz)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 20_000
    assert fig.stat().st_mode & 0o044 == npz.stat().st_mode & 0o044 == summary.stat().st_mode & 0o044
    run = logs.load(npz)
    a = run.arrays
    rows = 2.0 / 0.01 + 1
    assert a["time"].shape == (rows,) and a["poses"].shape == (rows, 6, 3) and a["commands"].shape == (rows, 6, 2)
    assert a["edges"][0] == 8 and np.isfinite(a["disagreement"]).all()
    assert run.summary == json.loads(summary.read_text())
    assert run.world["sensing"]["delay"] == 0.2 and run.world["name"].startswith("Future work")
    assert main(["run", str(short_world), "--no-video", "-q", "--summary", str(summary), "--log", str(csv)]) == 0
    back = logs.load(csv)
    for key in logs.ARRAYS:
        assert np.allclose(back.arrays[key], a[key], equal_nan=True), key
    assert main(["plot", str(csv), "-o", str(tmp_path / "again.svg"), "-q"]) == 0
    assert (tmp_path / "again.svg").read_text().lstrip().startswith("<?xml")


def test_csv_reads_in_pandas(short_world, tmp_path):
    pandas = pytest.importorskip("pandas")
    csv = tmp_path / "run.csv"
    assert main(["run", str(short_world), "--no-video", "-q", "--summary", str(tmp_path / "s.json"),
                 "--log", str(csv)]) == 0
    frame = pandas.read_csv(csv, comment="#")
    assert list(frame.columns[:4]) == ["time", "edges", "disagreement", "min_clearance"]
    assert {"x_5", "y_5", "heading_5", "v_5", "omega_5"} <= set(frame.columns)
    assert frame["disagreement"].iloc[-1] < frame["disagreement"].iloc[0]


def test_bad_output_paths_fail_before_running(short_world, tmp_path, capsys):
    for option, name in (("--plot", "fig.jpg"), ("--log", "run.txt")):
        assert main(["run", str(short_world), "--no-video", "-q", "--summary", str(tmp_path / "s.json"),
                     option, str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and option in err
    assert not (tmp_path / "s.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.toml"]


def test_plot_rejects_what_is_not_a_run_log(tmp_path, capsys):
    bogus = tmp_path / "bogus.npz"
    np.savez(bogus, something=np.zeros(3))
    assert main(["plot", str(bogus)]) == 2
    assert "not a robotsim run log" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "missing.npz")]) == 2
    assert main(["plot", str(tmp_path / "run.mp4")]) == 2
    assert not (tmp_path / "bogus.png").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bogus.npz"]


def test_figure_has_the_paper_panels_and_video_colours(worlds_dir):
    world = robotsim.load_world(worlds_dir / "paper_fig5_leader_follower.toml")
    world = robotsim.loads_world((worlds_dir / "paper_fig5_leader_follower.toml").read_text()
                                 .replace("duration = 15.0", "duration = 1.0"), source=world.source)
    sim = robotsim.Simulation(world)
    result = sim.run()
    run = logs.RunLog(result.recorder.arrays(), logs.world_dict(world), result.summary)
    fig = figure(run)
    titles = [ax.get_title() for ax in fig.axes]
    for wanted in ("x against time", "y against time", "headings against time", "paths", "disagreement",
                   "graph and clearance"):
        assert any(wanted in t for t in titles), wanted
    x_axis = fig.axes[0]
    assert x_axis.get_xlabel() == "time t (s)" and x_axis.get_ylabel() == "x (m)"
    line = x_axis.get_lines()[3]
    assert tuple(round(c * 255) for c in line.get_color()) == robot_color(3)
    log_axis = next(ax for ax in fig.axes if "disagreement" in ax.get_title())
    assert log_axis.get_yscale() == "log"
    labels = [l.get_label() for l in log_axis.get_lines()]
    assert any(label.startswith("predicted slope") for label in labels)
    heading_axis = next(ax for ax in fig.axes if ax.get_title() == "headings against time")
    assert any("(leader)" in t.get_text() for t in heading_axis.get_legend().get_texts())


def _figure_of(short_world, tmp_path):
    npz = tmp_path / "run.npz"
    assert main(["run", str(short_world), "--no-video", "-q", "--summary", str(tmp_path / "s.json"),
                 "--log", str(npz)]) == 0
    run = logs.load(npz)
    fig = figure(run)
    fig.canvas.draw()
    return run, fig


def test_the_facts_box_covers_no_curve_of_the_graph_and_clearance_panel(short_world, tmp_path):
    """The box of numbers in the graph-and-clearance panel sits above both curves (not over the clearance
    curve's start, which is where it is highest)."""
    _, fig = _figure_of(short_world, tmp_path)
    edges_axes, clearance_axes = fig.axes[5], fig.axes[6]
    (text,) = clearance_axes.texts
    box = text.get_bbox_patch().get_window_extent()
    for line in edges_axes.lines + clearance_axes.lines:
        points = line.get_transform().transform(np.column_stack(line.get_data()).astype(float))
        inside = ((points[:, 0] >= box.x0) & (points[:, 0] <= box.x1) & (points[:, 1] >= box.y0)
                  & (points[:, 1] <= box.y1))
        assert not inside.any(), line.get_color()


def test_the_fitted_and_predicted_slopes_run_over_the_fitted_samples_only(short_world, tmp_path):
    from robotsim.theory import rate_window

    run, fig = _figure_of(short_world, tmp_path)
    t = np.asarray(run.arrays["time"], dtype=float)
    window = t[rate_window(t, np.asarray(run.arrays["disagreement"], dtype=float))]
    disagreement_axes = fig.axes[4]
    slopes = [line for line in disagreement_axes.lines if "slope" in str(line.get_label())]
    assert len(slopes) == 2
    for line in slopes:
        x = np.asarray(line.get_xdata(), dtype=float)
        x = x[np.isfinite(x)]
        assert x.size and x.min() >= window[0] - 1e-9 and x.max() <= window[-1] + 1e-9, line.get_label()
    low, high = disagreement_axes.get_ylim()
    for line in slopes:
        y = np.asarray(line.get_ydata(), dtype=float)
        assert ((y[np.isfinite(y)] >= low) & (y[np.isfinite(y)] <= high)).all()
