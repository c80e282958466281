"""Run logs as `robotsim plot` meets them: its own files read back, anything else refused in one line, exit 2."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from robotsim import logs
from robotsim.cli import main

from conftest import world_text

SHORT = world_text(sim="dt = 0.01\nduration = 0.3\ncontrol_dt = 0.02")


@pytest.fixture
def good_log(tmp_path: Path) -> Path:
    world = tmp_path / "w.toml"
    world.write_text(SHORT)
    log = tmp_path / "run.npz"
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "--log", str(log),
                 "-q"]) == 0
    return log


def refused(path: Path, capsys, *needles: str) -> str:
    """`robotsim plot path` exits 2 with one line naming the file, and writes no figure."""
    before = sorted(os.listdir(path.parent))
    assert main(["plot", str(path), "-q"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}: "), err
    assert "Traceback" not in err and "allow_pickle" not in err
    for needle in needles:
        assert needle in lines[0], err
    assert sorted(os.listdir(path.parent)) == before
    return lines[0]


def test_own_log_round_trips(good_log: Path) -> None:
    run = logs.load(good_log)
    assert run.arrays["poses"].shape[1:] == (3, 3) and run.summary["world"] == "test"


@pytest.mark.parametrize("keep", [0.5, 0.9, 0.99])
def test_truncated_npz(good_log: Path, capsys, keep: float) -> None:
    data = good_log.read_bytes()
    cut = good_log.with_name("cut.npz")
    cut.write_bytes(data[: int(len(data) * keep)])
    refused(cut, capsys, "not", "run log")


def test_corrupt_member_of_an_intact_archive(good_log: Path, capsys) -> None:
    """The zip directory is intact but a compressed member is damaged: refused, not a zlib traceback."""
    data = bytearray(good_log.read_bytes())
    middle = len(data) // 3
    data[middle: middle + 64] = bytes(64)
    bad = good_log.with_name("bad.npz")
    bad.write_bytes(bytes(data))
    refused(bad, capsys, "not a readable robotsim run log")


def test_empty_and_random_files(tmp_path: Path, capsys) -> None:
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    refused(empty, capsys, "not an .npz archive")
    noise = tmp_path / "noise.npz"
    noise.write_bytes(np.random.default_rng(1).bytes(4096))
    refused(noise, capsys, "not an .npz archive")


def test_pickle_is_never_loaded(tmp_path: Path, capsys) -> None:
    marker = tmp_path / "pwned"

    class Payload:  # unpickling this would create the marker file
        def __reduce__(self):
            return (open, (str(marker), "w"))

    raw = tmp_path / "raw.npz"
    raw.write_bytes(pickle.dumps(Payload()))
    refused(raw, capsys)
    objects = tmp_path / "objects.npz"
    arrays = {k: np.zeros(2) for k in logs.ARRAYS}
    np.savez(objects, **{**arrays, "poses": np.array([Payload()], dtype=object)}, world=np.array("{}"),
             summary=np.array("{}"))
    refused(objects, capsys, "Python objects")
    assert not marker.exists()


def test_foreign_npz(tmp_path: Path, capsys) -> None:
    other = tmp_path / "other.npz"
    np.savez(other, x=np.arange(3), y=np.ones((2, 2)))
    refused(other, capsys, "missing", "poses")
    npy = tmp_path / "array.npz"  # a plain .npy under an .npz name
    with open(npy, "wb") as out:
        np.save(out, np.arange(10))
    refused(npy, capsys, "not an .npz archive")


def test_right_keys_wrong_contents(good_log: Path, capsys) -> None:
    run = logs.load(good_log)
    world, summary = json.dumps(run.world), json.dumps(run.summary)
    cases = {
        "flat.npz": {**run.arrays, "poses": run.arrays["poses"].reshape(len(run.arrays["time"]), -1)},
        "short.npz": {**run.arrays, "time": run.arrays["time"][:-1]},
        "text.npz": {**run.arrays, "edges": np.array(["a"] * len(run.arrays["time"]))},
    }
    for name, arrays in cases.items():
        path = good_log.with_name(name)
        np.savez(path, **arrays, world=np.array(world), summary=np.array(summary))
        refused(path, capsys, "not a robotsim run log")
    path = good_log.with_name("meta.npz")
    np.savez(path, **run.arrays, world=np.array(3.0), summary=np.array(summary))
    refused(path, capsys, "world is not JSON text")
    path = good_log.with_name("list.npz")
    np.savez(path, **run.arrays, world=np.array("[1, 2]"), summary=np.array(summary))
    refused(path, capsys, "JSON objects")


def test_truncated_and_foreign_csv(tmp_path: Path, capsys) -> None:
    world = tmp_path / "w.toml"
    world.write_text(SHORT)
    log = tmp_path / "run.csv"
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "--log", str(log),
                 "-q"]) == 0
    text = log.read_text()
    cut = tmp_path / "cut.csv"
    cut.write_text(text[: int(len(text) * 0.7)])
    refused(cut, capsys, "not a readable robotsim run log")
    rows = text.splitlines(keepends=True)
    whole_rows = tmp_path / "rows.csv"  # cut at a line boundary: parses, but the run's last rows are gone
    whole_rows.write_text("".join(rows[: len(rows) // 2]))
    refused(whole_rows, capsys, "truncated: rows end at t =")
    foreign = tmp_path / "foreign.csv"
    foreign.write_text("a,b\n1,2\n")
    refused(foreign, capsys, "not a robotsim run log")
