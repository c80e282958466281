"""Tests for robotsim.fileio: the one write-to-a-temporary-then-rename every output goes through."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from robotsim import fileio
from robotsim.fileio import PendingFile, discard_pending, replacing, write_atomic, write_json_atomic


def test_json_lands_complete_with_ordinary_permissions(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        target = write_json_atomic(tmp_path / "deep" / "run.json", {"a": 1.5})
    finally:
        os.umask(old)
    assert json.loads(target.read_text()) == {"a": 1.5}
    assert target.read_text().endswith("}\n")
    assert stat.S_IMODE(target.stat().st_mode) == 0o644  # not mkstemp's 0600
    assert os.listdir(target.parent) == ["run.json"]


def test_umask_decides_permissions(tmp_path: Path) -> None:
    old = os.umask(0o077)
    try:
        target = write_json_atomic(tmp_path / "private.json", [])
    finally:
        os.umask(old)
    assert stat.S_IMODE(target.stat().st_mode) == 0o600


def test_temporary_is_hidden_beside_target_and_keeps_suffix(tmp_path: Path) -> None:
    pending = PendingFile(tmp_path / "movie.mp4")
    assert pending.path.parent == tmp_path
    assert pending.path.name.startswith(".movie.") and pending.path.name.endswith(".partial.mp4")
    assert pending.path.exists() and not (tmp_path / "movie.mp4").exists()
    pending.discard()
    assert os.listdir(tmp_path) == []


def test_failure_leaves_previous_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "run.npz"
    target.write_bytes(b"previous")

    def explode(out) -> None:
        out.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(target, explode)
    assert target.read_bytes() == b"previous"
    assert os.listdir(tmp_path) == ["run.npz"]


def test_keyboard_interrupt_removes_temporary(tmp_path: Path) -> None:
    with pytest.raises(KeyboardInterrupt):
        with replacing(tmp_path / "fig.png") as temporary:
            temporary.write_bytes(b"x")
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_unserialisable_json_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(TypeError):
        write_json_atomic(tmp_path / "x.json", {"a": object()})
    assert os.listdir(tmp_path) == []


def test_fsync_and_commit_record(tmp_path: Path) -> None:
    with PendingFile(tmp_path / "a.csv", fsync=True) as pending:
        with pending.open("w") as out:
            out.write("t\n1\n")
    assert (tmp_path / "a.csv").read_text() == "t\n1\n"
    assert fileio.committed()[-1] == tmp_path / "a.csv"
    with pytest.raises(ValueError):
        pending.commit()


def test_discard_pending_removes_leftovers(tmp_path: Path) -> None:
    first, second = PendingFile(tmp_path / "a.json"), PendingFile(tmp_path / "b.json")
    removed = discard_pending()
    assert first.path in removed and second.path in removed
    assert os.listdir(tmp_path) == []
    assert discard_pending() == []


def test_two_writers_to_one_target_do_not_share_a_temporary(tmp_path: Path) -> None:
    first, second = PendingFile(tmp_path / "a.json"), PendingFile(tmp_path / "a.json")
    assert first.path != second.path
    first.discard()
    second.discard()


def test_discard_removes_directories_it_made_when_empty(tmp_path: Path) -> None:
    pending = PendingFile(tmp_path / "a" / "b" / "x.json")
    pending.discard()
    assert os.listdir(tmp_path) == []
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "keep.txt").write_text("mine")
    pending = PendingFile(tmp_path / "a" / "b" / "x.json")
    pending.discard()
    assert os.listdir(tmp_path / "a") == ["keep.txt"]


def test_a_temporary_that_cannot_be_made_is_reported_with_the_users_path(tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("a file, not a folder")
    target = tmp_path / "plain" / "x.mp4"
    with pytest.raises(OSError) as info:
        PendingFile(target)
    assert info.value.filename == str(target)
    pending = PendingFile(tmp_path / "movie.mp4")
    assert fileio.shown_path(pending.path) == str(tmp_path / "movie.mp4")
    pending.discard()
    assert fileio.shown_path(pending.path) == str(tmp_path / "movie.mp4")  # still, for the error after discard
    assert fileio.shown_path("/elsewhere/x") == "/elsewhere/x"


@pytest.mark.parametrize("option", ["-o", "--summary"])
def test_an_output_under_a_regular_file_says_so(tmp_path: Path, capsys, option: str) -> None:
    from robotsim.cli import main

    (tmp_path / "plain").write_text("a file, not a folder")
    target = tmp_path / "plain" / ("x.mp4" if option == "-o" else "x.json")
    assert main(["run", "head_on_ring", "--no-video" if option != "-o" else "-q", option, str(target)]) == 2
    err = capsys.readouterr().err
    assert err == f"{option} {target}: {tmp_path / 'plain'} is a file, not a directory\n"


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
def test_an_output_in_proc_is_refused_at_once_naming_the_users_path(tmp_path: Path, capsys) -> None:
    from robotsim.cli import main

    assert main(["run", "head_on_ring", "-o", "/proc/x.mp4"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("-o /proc/x.mp4: cannot be written: ") and "partial" not in err
    assert err.count("\n") == 1
