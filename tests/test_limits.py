"""Limits that protect the machine, checked by `load` (so by `check` and `run` alike), and small input
fixes (a byte-order mark, a 64-bit seed); a handful through real subprocesses."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import robotsim.config as config
import robotsim.config.limits as limits
import robotsim.placement as placement
from robotsim.config import loads
from robotsim.simulation import Simulation

from conftest import error_of, world_text

TWO = "\n[[robots]]\nposition = [1.0, 1.0]\n[[robots]]\nposition = [3.0, 2.0]\n"



def test_huge_duration_is_refused_with_the_limit():
    message = error_of(world_text(sim="dt = 0.01\nduration = 1e7"))
    assert "sim.duration" in message and "1e+08" in message


def test_total_robot_count_is_refused_before_any_placement(monkeypatch):
    def no_placement(*args, **kwargs):
        raise AssertionError("placed robots before refusing the total")

    monkeypatch.setattr(placement, "random_non_overlapping", no_placement)
    groups = '\n[[robots]]\ncount = 200000\nplacement = { kind = "random" }\n' * 50
    message = error_of(world_text(arena="width = 1e5\nheight = 1e5", robots=groups))
    assert "robots[1].count" in message and "200000" in message


def test_video_frames_limit_names_speedup():
    message = error_of(world_text(sim="dt = 0.1\nduration = 1e6"))
    assert "render.speedup" in message and "1e+06" in message
    loads(world_text(sim="dt = 0.1\nduration = 1e6", render="speedup = 100.0"), source="w.toml")


def test_recorder_is_decimated_to_fit_when_every_is_not_given(monkeypatch):
    monkeypatch.setattr(limits, "MAX_RECORD_BYTES", 200_000)
    world = loads(world_text(sim="dt = 0.01\nduration = 20.0"), source="w.toml")
    assert world.record.chosen and world.record.every > 1
    sim = Simulation(world)
    held = sim.recorder.poses.nbytes + sim.recorder.commands.nbytes
    assert held <= 200_000
    for _ in range(world.sim.control_steps):
        sim.step()
    assert sim.recorder.rows == len(sim.recorder.time)  # every allocated row is used: none wasted


def test_recorder_every_too_small_is_refused_with_the_every_that_fits(monkeypatch):
    monkeypatch.setattr(limits, "MAX_RECORD_BYTES", 200_000)
    message = error_of(world_text(sim="dt = 0.01\nduration = 20.0", record="every = 1"))
    assert "record.every" in message and "set every >=" in message
    fits = int(message.rsplit(">= ", 1)[1])
    world = loads(world_text(sim="dt = 0.01\nduration = 20.0", record=f"every = {fits}"), source="w.toml")
    assert world.record.every == fits
    error_of(world_text(sim="dt = 0.01\nduration = 20.0", record=f"every = {fits - 1}"))


def test_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes("\ufeff".encode("utf-8") + world_text().encode("utf-8"))
    assert config.load(path).robots.count == 3


def test_seed_range():
    assert loads(world_text().replace("seed = 3", f"seed = {2**64 - 1}"), source="w.toml").seed == 2**64 - 1
    assert "seed" in error_of(world_text().replace("seed = 3", f"seed = {2**64}"))
    assert "seed" in error_of(world_text().replace("seed = 3", "seed = 1" + "0" * 400))


def test_random_placement_keeps_the_safety_margin():
    robots = '\n[[robots]]\ncount = 60\nplacement = { kind = "random" }\n'
    for margin in (0.05, 0.2):
        world = loads(world_text(safety=f"margin = {margin}", robots=robots), source="w.toml")
        p, r = world.robots.positions, world.robots.radius
        gaps = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1)) - r[:, None] - r[None]
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= margin
        walls = np.minimum.reduce([p[:, 0] - r, 6.0 - p[:, 0] - r, p[:, 1] - r, 4.0 - p[:, 1] - r])
        assert walls.min() >= margin / 2
    # an explicit gap overrides it; without safety the default gap is 1 mm
    world = loads(world_text(safety="enabled = false", robots=robots), source="w.toml")
    assert world.robots.count == 60
    loose = loads(world_text(robots=robots.replace('"random"', '"random", gap = 0.0')), source="w.toml")
    assert loose.robots.count == 60


def test_random_placement_avoids_obstacles():
    robots = '\n[[robots]]\ncount = 30\nplacement = { kind = "random" }\n'
    text = world_text(robots=robots) + "\n[[obstacles]]\ncenter = [3.0, 2.0]\nradius = 1.0\n"
    world = loads(text, source="w.toml")
    d = np.hypot(*(world.robots.positions - [3.0, 2.0]).T) - world.robots.radius - 1.0
    assert d.min() >= 0.025


def _cli(tmp_path, *args, text=None):
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    return subprocess.run([sys.executable, "-m", "robotsim", *args], cwd=tmp_path, capture_output=True, text=True,
                          env=env, timeout=120)  # a hang guard, not a timing assertion


@pytest.mark.parametrize("name, body, key", [
    ("duration", world_text(sim="dt = 0.01\nduration = 1e7"), "sim.duration"),
    ("total", world_text(arena="width = 1e5\nheight = 1e5",
                         robots='\n[[robots]]\ncount = 200000\nplacement = { kind = "random" }\n' * 50), "robots[1].count"),
    ("seed", world_text().replace("seed = 3", f"seed = {2**64}"), "seed"),
    ("edge", world_text(graph='kind = "explicit"\nedges = [[0, 5]]'), "graph.edges[0]"),
])
def test_subprocess_refusals_are_one_line_exit_2_nothing_written(tmp_path, name, body, key):
    (tmp_path / "w.toml").write_text(body, encoding="utf-8")
    for command in (["check", "w.toml"], ["run", "w.toml"]):
        before = sorted(os.listdir(tmp_path))
        result = _cli(tmp_path, *command)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"w.toml: {key}"), lines
        assert sorted(os.listdir(tmp_path)) == before


def test_subprocess_bom_world_checks_ok(tmp_path):
    (tmp_path / "w.toml").write_bytes(b"\xef\xbb\xbf" + world_text().encode())
    result = _cli(tmp_path, "check", "w.toml")
    assert result.returncode == 0 and "ok" in result.stdout
