"""The command line as a user meets it: outputs, one-line errors with exit 2, nothing half-written."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from robotsim.cli import main

from conftest import ROOT, WORLDS, world_text

SMALL = world_text(sim="dt = 0.01\nduration = 1.0\ncontrol_dt = 0.02", render="width = 320\nheight = 240\nfps = 10")


@pytest.fixture
def small_world(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def test_run_writes_mp4_and_summary(small_world, tmp_path):
    from robotsim.video import probe, read_frame

    video, summary = tmp_path / "clip.mp4", tmp_path / "run.json"
    assert main(["run", str(small_world), "-o", str(video), "--summary", str(summary), "-q"]) == 0
    frames, seconds = probe(video)
    assert frames == 11  # t = 0, 0.1, ..., 1.0 s at 10 fps
    frame = read_frame(video, 5)
    assert frame.shape == (240, 320, 3)
    assert frame.std() > 5  # not a blank frame
    data = json.loads(summary.read_text())
    for key in ("world", "seed", "steps", "sim_time", "wall_time", "initial_positions", "final_positions",
                "final_headings", "initial_centroid", "final_centroid", "predicted_consensus", "final_spread",
                "robot_contacts", "min_clearance", "converged", "convergence_time", "heading_error_final", "graph"):
        assert key in data
    assert data["steps"] == 50 and data["sim_time"] == pytest.approx(1.0)
    assert set(data["graph"]) >= {"laplacian_eigenvalues", "algebraic_connectivity", "connected", "balanced"}
    assert not list(tmp_path.glob(".*partial*"))


def test_default_outputs_go_to_out(small_world, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(small_world), "--no-video", "-q"]) == 0
    assert (tmp_path / "out" / "small.json").exists()
    assert not (tmp_path / "out" / "small.mp4").exists()


def test_summary_numbers_are_deterministic(small_world, tmp_path):
    outputs = []
    for name in ("a.json", "b.json"):
        assert main(["run", str(small_world), "--no-video", "--summary", str(tmp_path / name), "-q"]) == 0
        data = json.loads((tmp_path / name).read_text())
        data.pop("wall_time")
        outputs.append(data)
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize("table, body, message", [
    ("robot", "radius = -0.1", "robot.radius: must be > 0, got -0.1"),
    ("graph", 'kind = "hypercube"', "graph.kind: unknown value 'hypercube'"),
    ("sim", "steps = 10", "sim.steps: unknown key"),
])
def test_bad_world_one_line_exit_2_nothing_written(tmp_path, capsys, table, body, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(world_text(**{table: body}))
    video, summary = tmp_path / "v.mp4", tmp_path / "s.json"
    summary.write_text("previous")
    code = main(["run", str(bad), "-o", str(video), "--summary", str(summary)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith(str(bad)) and message in err
    assert not video.exists() and summary.read_text() == "previous"


def test_missing_file_and_check_stops_on_first_bad(tmp_path, capsys):
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert capsys.readouterr().err.strip() == f"{tmp_path / 'missing.toml'}: file not found"
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    assert main(["check", str(WORLDS / "paper_fig9_rendezvous.toml"), str(bad)]) == 2
    captured = capsys.readouterr()
    assert "paper_fig9_rendezvous.toml: ok" in captured.out
    assert captured.err.strip() == f"{bad}: name: must be a string, got an integer 3"


def test_check_all_shipped_worlds():
    assert main(["check", "-q", *map(str, sorted(WORLDS.glob("*.toml")))]) == 0


def test_bad_output_path(small_world, tmp_path, capsys):
    assert main(["run", str(small_world), "-o", str(tmp_path / "clip.avi")]) == 2
    assert "must end in .mp4" in capsys.readouterr().err


def test_python_dash_m_and_usage_errors_have_no_traceback(small_world, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    ok = subprocess.run([sys.executable, "-m", "robotsim", "check", str(small_world)], capture_output=True,
                        text=True, env=env)
    assert ok.returncode == 0 and "ok" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "robotsim", "run"], capture_output=True, text=True, env=env)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_a_video_that_cannot_be_finished_is_one_line_exit_1_nothing_kept(small_world, tmp_path, monkeypatch,
                                                                          capsys):
    """The output folder removed mid-run (as a full disk or a killed encoder would also end it): one line naming
    the file, exit status 1, no traceback, and no summary or partial file left under any name."""
    import shutil

    import robotsim.scene as scene

    out = tmp_path / "out"
    out.mkdir()
    observer = scene.video_observer

    def removing_the_folder(writer, renderer, world):
        draw = observer(writer, renderer, world)

        def observe(s):
            draw(s)
            if s.steps == 20:
                shutil.rmtree(out)

        return observe

    monkeypatch.setattr(scene, "video_observer", removing_the_folder)
    video, summary = out / "clip.mp4", tmp_path / "run.json"
    assert main(["run", str(small_world), "-o", str(video), "--summary", str(summary), "-q"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("robotsim: ") and str(video) in err and err.endswith("no output written")
    assert not out.exists() and not summary.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]


def test_an_output_that_fails_because_a_signal_came_is_the_signals_line(small_world, monkeypatch, capsys):
    """A SIGTERM that reaches ffmpeg too ends the encoder as it ends robotsim: the failed output it leaves is the
    signal's consequence, so the command says it was terminated (143), not that an output failed (1)."""
    import signal

    import robotsim.cli as cli
    from robotsim import fileio
    from robotsim.errors import OutputError

    def terminated_while_encoding(args):
        fileio.stop_requested = int(signal.SIGTERM)  # what robotsim.interrupts' handler records
        raise OutputError("ffmpeg exited with status 255 while writing clip.mp4")

    monkeypatch.setattr(cli, "cmd_run", terminated_while_encoding)
    assert main(["run", str(small_world), "-q"]) == 143
    err = capsys.readouterr().err.strip()
    assert err == "robotsim: terminated (SIGTERM); no output written"
    assert fileio.stop_requested is None


def test_interrupted_run_leaves_no_video(small_world, tmp_path, monkeypatch):
    import robotsim.simulation as simulation

    calls = {"n": 0}
    original = simulation.Simulation.step

    def interrupt(self):
        calls["n"] += 1
        if calls["n"] == 20:
            raise KeyboardInterrupt
        original(self)

    monkeypatch.setattr(simulation.Simulation, "step", interrupt)
    video = tmp_path / "clip.mp4"
    assert main(["run", str(small_world), "-o", str(video), "--summary", str(tmp_path / "s.json")]) == 130
    assert not video.exists() and not (tmp_path / "s.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_short_safety_range_warns_on_run_and_check(tmp_path, capsys):
    """A proximity range too short to brake in time is a hazard: one line on stderr, the run still goes."""
    world = tmp_path / "short.toml"
    world.write_text(world_text(safety="enabled = true\nrange = 0.3"))
    assert main(["check", str(world)]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{world}: warning: safety.range = 0.3 m" in err
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "-q"]) == 0
    assert "collisions are possible" in capsys.readouterr().err
    world.write_text(world_text(safety="enabled = true"))  # the default range reaches far enough: silent
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "-q"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_the_run_line_says_when_the_group_met(tmp_path, capsys):
    world = tmp_path / "meet.toml"
    world.write_text(world_text(sim="dt = 0.01\nduration = 12.0", controller='kind = "rendezvous"\ngain = 2.0'))
    summary = tmp_path / "meet.json"
    assert main(["run", str(world), "--no-video", "--summary", str(summary)]) == 0
    data = json.loads(summary.read_text())
    assert data["converged"] and data["convergence_time"] < 12.0
    captured = capsys.readouterr()
    line = captured.err + captured.out
    assert f"converged at t = {data['convergence_time']:g} s (ran 12 s)" in line


def test_bare_robotsim_prints_usage_and_a_hint():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    bare = subprocess.run([sys.executable, "-m", "robotsim"], capture_output=True, text=True, env=env)
    assert bare.returncode == 2 and bare.stdout == "" and "Traceback" not in bare.stderr
    usage, hint = bare.stderr.splitlines()
    assert usage.startswith("usage: robotsim") and "robotsim run paper_fig9_rendezvous" in hint
    assert "robotsim --help" in hint


def test_every_quiet_option_says_what_it_silences_and_check_takes_names(capsys):
    import re

    import pytest

    for name in ("run", "check", "laws", "plot", "worlds", "sweep"):
        with pytest.raises(SystemExit):
            main([name, "--help"])
        text = capsys.readouterr().out
        assert re.search(r"-q, --quiet +\S", text), f"robotsim {name} -q has no help text:\n{text}"
        if name == "check":
            assert "shipped world" in text


def test_check_takes_a_shipped_world_s_name(capsys):
    assert main(["check", "paper_fig9_rendezvous"]) == 0
    assert "paper_fig9_rendezvous: ok (6 robots" in capsys.readouterr().out


def test_analyze_json_leaves_out_a_fiedler_vector_that_says_nothing(tmp_path, capsys):
    """A graph in pieces has lambda_2 = 0 and no meaningful Fiedler vector (swarm_1000 printed 1000 entries of
    it): none, and a note that says why; a connected graph keeps its own."""
    world = tmp_path / "apart.toml"
    world.write_text(world_text(graph='kind = "explicit"\nedges = [[0, 1]]'))
    assert main(["analyze", str(world), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["connected"] is False and data["fiedler_vector"] is None
    assert any("no Fiedler vector: the graph is not connected (2 components" in note for note in data["notes"])
    connected = tmp_path / "together.toml"
    connected.write_text(world_text())
    assert main(["analyze", str(connected), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["fiedler_vector"]) == 3
