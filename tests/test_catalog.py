"""Shipped worlds travel with the package: listed, run by name from any folder, copied for editing."""

import os
import subprocess
import sys

import pytest
from conftest import WORLDS, world_text

from robotsim.catalog import copy_worlds, describe, shipped_dir, shipped_world, shipped_worlds
from robotsim.cli import main
from robotsim.config import ConfigError, load


def test_every_file_in_worlds_is_shipped_and_described():
    shipped = shipped_worlds()
    assert set(shipped) == {p.stem for p in WORLDS.glob("*.toml")}
    assert all(describe(path) for path in shipped.values())
    assert describe(shipped["paper_fig9_rendezvous"]) == "Paper Fig. 9: six-robot rendezvous"
    assert shipped_dir() is not None


def test_worlds_lists_one_line_each(capsys):
    assert main(["worlds"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(shipped_worlds())
    line = next(s for s in out if s.startswith("paper_fig9_rendezvous "))
    assert "six-robot rendezvous" in line


def test_a_shipped_name_works_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no worlds/ here
    world = load("paper_fig9_rendezvous")
    assert world.robots.count == 6 and world.stem == "paper_fig9_rendezvous"
    assert load("paper_fig9_rendezvous.toml").name == world.name
    assert main(["check", "-q", "head_on_ring"]) == 0


def test_a_path_that_exists_wins_over_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper_fig9_rendezvous.toml").write_text(world_text())
    assert load("paper_fig9_rendezvous.toml").name == "test"  # the local file, 3 robots, not the shipped 6
    assert shipped_world("sub/paper_fig9_rendezvous") is None  # a path is never taken for a name


def test_unknown_name_is_one_line_with_a_did_you_mean(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"^paper_fig9_rendezvos: file not found, nor a shipped world; "
                                          r"did you mean 'paper_fig9_rendezvous'\?$"):
        load("paper_fig9_rendezvos")
    assert main(["run", "paper_fig9_rendezvos", "--no-video"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'paper_fig9_rendezvous'" in err
    assert not (tmp_path / "out").exists()


def test_copy_worlds_for_editing_never_overwrites(tmp_path, capsys):
    target = tmp_path / "mine"
    assert main(["worlds", "--copy", str(target), "-q"]) == 0
    copied = sorted(p.name for p in target.iterdir())
    assert copied == sorted(f"{n}.toml" for n in shipped_worlds())
    assert load(target / "swarm_1000.toml").robots.count == 1000
    (target / "head_on_ring.toml").write_text("# edited\n")
    (target / "swarm_1000.toml").unlink()
    capsys.readouterr()
    assert main(["worlds", "--copy", str(target)]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"1 world -> {target}/") and err.count("\n") == 1
    assert f"kept the {len(copied) - 1} already there (" in err and f"and {len(copied) - 5} more)" in err
    assert (target / "head_on_ring.toml").read_text() == "# edited\n"  # never overwritten
    assert load(target / "swarm_1000.toml").robots.count == 1000  # the missing one is copied
    assert copy_worlds(target) == ([], sorted(target / name for name in copied))
    assert not [p for p in target.iterdir() if p.name.startswith(".")]  # no temporary left behind


def test_sandbox_default_world_outside_the_repository(tmp_path):
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    shot = tmp_path / "shot.png"
    proc = subprocess.run([sys.executable, "-m", "robotsim", "sandbox", "--frames", "2", "--screenshot", str(shot)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert shot.stat().st_size > 1000
