"""Signals and closed pipes, as a user meets them: real subprocesses, real SIGINT/SIGTERM, real closed pipes.

Each interrupt is sent at a known moment: a `sitecustomize` placed first on the child's PYTHONPATH stalls the child
(in an interruptible sleep) when it opens a chosen temporary for writing or imports numpy, after writing a marker
file. The test waits for the marker, sends the signal, and then checks the exit status, that stderr is one line
without a traceback, the directory listing (no file under any name, hidden temporaries included) and that no ffmpeg
is left running.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, world_text

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir() or os.name != "posix", reason="POSIX signals and /proc")

CONSOLE_SCRIPT = Path(sys.executable).parent / "robotsim"
LONG_WORLD = world_text(sim="dt = 0.01\nduration = 600.0\ncontrol_dt = 0.02",
                        render="width = 320\nheight = 240\nfps = 10")
SHORT_WORLD = world_text(sim="dt = 0.01\nduration = 0.5\ncontrol_dt = 0.02",
                         render="width = 320\nheight = 240\nfps = 10")

HOOK = '''
import builtins, importlib.abc, os, sys, time
_marker = os.environ["ROBOTSIM_TEST_MARKER"]
_stall_suffix = os.environ.get("ROBOTSIM_TEST_STALL_OPEN")
_stall_import = os.environ.get("ROBOTSIM_TEST_STALL_IMPORT")

def _stall():
    with builtins.open(_marker + ".tmp", "w") as out:
        out.write(str(os.getpid()))
    os.replace(_marker + ".tmp", _marker)
    time.sleep(float(os.environ.get("ROBOTSIM_TEST_STALL_SECONDS", "60")))

if _stall_suffix:
    _open = builtins.open
    def open(file, mode="r", *args, **kwargs):
        handle = _open(file, mode, *args, **kwargs)
        name = os.path.basename(os.fspath(file)) if isinstance(file, (str, os.PathLike)) else ""
        if "w" in mode and name.startswith(".") and name.endswith(".partial" + _stall_suffix):
            _stall()
        return handle
    builtins.open = open

if _stall_import:
    class _Stall(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path=None, target=None):
            if fullname == _stall_import:
                sys.meta_path.remove(self)
                _stall()
            return None
    sys.meta_path.insert(0, _Stall())
'''


def command(entry: str) -> list[str]:
    """How the user starts robotsim: the installed console script or `python -m robotsim`."""
    if entry == "script":
        if not CONSOLE_SCRIPT.is_file():
            pytest.skip("robotsim console script not installed in this environment")
        return [str(CONSOLE_SCRIPT)]
    return [sys.executable, "-m", "robotsim"]


def launch(tmp_path: Path, args: list[str], entry: str = "module", *, nohup: bool = False,
           **stall: str) -> tuple[subprocess.Popen, Path]:
    """Start robotsim with the stall hook; returns the process and the marker path it writes when stalled.
    `nohup`: the child starts with SIGHUP ignored, as `nohup` starts it."""
    hook = tmp_path / "hook"
    hook.mkdir(exist_ok=True)
    (hook / "sitecustomize.py").write_text(HOOK)
    marker = tmp_path / "stalled"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), str(ROOT)]), "ROBOTSIM_TEST_MARKER": str(marker),
           "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    env.pop("PYTHONSTARTUP", None)
    for key, value in stall.items():
        env[f"ROBOTSIM_TEST_{key.upper()}"] = value
    proc = subprocess.Popen(command(entry) + args, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=(lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN)) if nohup else None)
    return proc, marker


def wait_for(condition, proc: subprocess.Popen, what: str, timeout: float = 60.0) -> None:
    """Poll until `condition()` holds; fail with the child's stderr if it exits first."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"robotsim exited ({proc.returncode}) before {what}: {proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


def ffmpeg_processes_writing_to(folder: Path) -> list[int]:
    """Running ffmpeg processes whose command line names a file in `folder`."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if "ffmpeg" in cmdline and str(folder) in cmdline:
            found.append(int(entry.name))
    return found


def assert_one_line(err: str, expected: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and expected in lines[0], err


def write_world(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "w.toml"
    path.write_text(text)
    return path


STATUS = {signal.SIGINT: (130, "interrupted (SIGINT)"), signal.SIGTERM: (143, "terminated (SIGTERM)"),
          signal.SIGHUP: (129, "hung up (SIGHUP)")}


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signal_mid_video_leaves_nothing_and_no_ffmpeg(tmp_path: Path, signum: int) -> None:
    world = write_world(tmp_path, LONG_WORLD)
    out = tmp_path / "out"
    proc, _ = launch(tmp_path, ["run", str(world), "-o", str(out / "v.mp4"), "--summary", str(out / "s.json"),
                                "--log", str(out / "l.npz"), "--plot", str(out / "p.png"), "-q"])

    def encoding() -> bool:  # ffmpeg is running and has written into the hidden temporary
        return out.is_dir() and any(p.name.endswith(".partial.mp4") and p.stat().st_size > 0 for p in out.iterdir())

    wait_for(encoding, proc, "the video temporary")
    assert ffmpeg_processes_writing_to(out), "the test should see ffmpeg while the video is written"
    proc.send_signal(signum)
    code, stdout, err = finish(proc)
    assert code == STATUS[signum][0], err
    assert_one_line(err, STATUS[signum][1])
    assert "no output written" in err
    assert not out.exists()  # not even the directory the run made for its outputs
    assert ffmpeg_processes_writing_to(out) == []


@pytest.mark.parametrize(("suffix", "signum"), [(".npz", signal.SIGTERM), (".png", signal.SIGINT),
                                                (".json", signal.SIGHUP), (".csv", signal.SIGINT)])
def test_signal_while_writing_an_output_leaves_none_of_them(tmp_path: Path, suffix: str, signum: int) -> None:
    """The video, summary, log and figure of a run are all kept or, after an interrupt, none of them."""
    world = write_world(tmp_path, SHORT_WORLD)
    out = tmp_path / "out"
    out.mkdir()
    (out / "s.json").write_text("previous summary\n")  # an earlier run's output is left as it was
    log = "l.csv" if suffix == ".csv" else "l.npz"
    proc, marker = launch(tmp_path, ["run", str(world), "-o", str(out / "v.mp4"), "--summary", str(out / "s.json"),
                                     "--log", str(out / log), "--plot", str(out / "p.png"), "-q"],
                          stall_open=suffix)
    wait_for(marker.exists, proc, f"the {suffix} temporary")
    assert any(p.name.endswith(".partial" + suffix) for p in out.iterdir())
    proc.send_signal(signum)
    code, _, err = finish(proc)
    assert code == STATUS[signum][0]
    assert_one_line(err, STATUS[signum][1])
    assert sorted(os.listdir(out)) == ["s.json"]
    assert (out / "s.json").read_text() == "previous summary\n"
    assert ffmpeg_processes_writing_to(out) == []


def test_sighup_under_nohup_is_ignored(tmp_path: Path) -> None:
    """`nohup robotsim run ...` outlives its terminal: a SIGHUP ignored at the start stays ignored."""
    world = write_world(tmp_path, SHORT_WORLD)
    out = tmp_path / "out"
    proc, marker = launch(tmp_path, ["run", str(world), "--no-video", "--summary", str(out / "s.json"), "-q"],
                          nohup=True, stall_open=".json", stall_seconds="1")
    wait_for(marker.exists, proc, "the summary temporary")
    proc.send_signal(signal.SIGHUP)
    code, _, err = finish(proc)
    assert code == 0, err
    assert (out / "s.json").is_file()


@pytest.mark.parametrize("entry", ["script", "module"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signal_during_imports_is_one_line(tmp_path: Path, entry: str, signum: int) -> None:
    """Ctrl-C in the first second, while numpy is being imported, is one line, not a KeyboardInterrupt traceback."""
    world = write_world(tmp_path, SHORT_WORLD)
    proc, marker = launch(tmp_path, ["check", str(world)], entry=entry, stall_import="numpy")
    wait_for(marker.exists, proc, "the numpy import")
    proc.send_signal(signum)
    code, stdout, err = finish(proc)
    assert code == STATUS[signum][0]
    assert_one_line(err, STATUS[signum][1])
    assert stdout == ""


def test_signal_in_the_sandbox(tmp_path: Path) -> None:
    """SIGTERM while the sandbox runs its frame loop: one line, 143, no screenshot, no temporary."""
    world = write_world(tmp_path, LONG_WORLD)
    shots = tmp_path / "shot"
    shots.mkdir()
    proc, marker = launch(tmp_path, ["sandbox", str(world), "--frames", "100000000", "--screenshot",
                                     str(shots / "s.png")], stall_import="robotsim.sandbox", stall_seconds="0")
    wait_for(marker.exists, proc, "the sandbox import")
    time.sleep(1.5)  # into the frame loop (10^8 frames: it is still running)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    code, _, err = finish(proc)
    assert code == 143, err
    assert_one_line(err, "terminated (SIGTERM)")
    assert os.listdir(shots) == []


@pytest.mark.parametrize("args", [["analyze", "--json"], ["check"]])
def test_closed_stdout_ends_quietly(tmp_path: Path, args: list[str]) -> None:
    """`robotsim analyze --json W | head -1`: the reader is gone before robotsim writes; no traceback."""
    world = write_world(tmp_path, SHORT_WORLD)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "robotsim", *args, str(world)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader exits at once
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert err == ""
    assert proc.returncode == 141


def test_pipe_into_head_has_no_traceback(tmp_path: Path) -> None:
    world = write_world(tmp_path, SHORT_WORLD)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    shell = f"{sys.executable} -m robotsim check {' '.join([world.name] * 2000)} | head -1"  # > 64 KiB of output
    done = subprocess.run(["bash", "-c", shell], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.stderr == ""
    assert done.stdout.count("\n") == 1 and "ok" in done.stdout


def test_on_a_terminal_the_line_replaces_the_progress_bar(tmp_path: Path) -> None:
    """With stderr on a terminal the progress bar is drawn; the interrupt line clears it rather than trailing it."""
    import pty

    world = write_world(tmp_path, LONG_WORLD)
    leader, follower = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy"}
    proc = subprocess.Popen([sys.executable, "-m", "robotsim", "run", str(world), "--no-video", "--summary",
                             str(tmp_path / "s.json")], cwd=tmp_path, env=env, stderr=follower,
                            stdout=subprocess.DEVNULL)
    os.close(follower)
    seen = b""
    deadline = time.monotonic() + 60
    while b"%" not in seen and time.monotonic() < deadline:  # the bar is on screen
        seen += os.read(leader, 4096)
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=60)
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not chunk:
            break
        seen += chunk
    os.close(leader)
    text = seen.decode()
    assert code == 130, text[-3000:]
    assert "%" in text and "Traceback" not in text
    assert "\r\x1b[Krobotsim: interrupted (SIGINT); no output written" in text
    assert os.listdir(tmp_path) == ["w.toml"]


def test_interrupt_in_the_middle_of_a_stderr_write_still_prints_its_line(capfd) -> None:
    """A signal that lands inside a buffered write to stderr leaves the stream refusing writes; the line gets out."""
    from robotsim import interrupts

    class Reentrant:
        def isatty(self) -> bool:
            return False

        def write(self, _text: str) -> int:
            raise RuntimeError("reentrant call inside <_io.BufferedWriter name='<stderr>'>")

        def flush(self) -> None:
            raise RuntimeError("reentrant call")

        def fileno(self) -> int:
            return 2

    def interrupted() -> int:
        raise KeyboardInterrupt

    real = sys.stderr
    sys.stderr = Reentrant()
    try:
        assert interrupts.guarded(interrupted) == 130
    finally:
        sys.stderr = real
    assert capfd.readouterr().err == "robotsim: interrupted (SIGINT); no output written\n"


def test_an_interrupt_a_library_wrapped_is_still_an_interrupt(capsys) -> None:
    """numba, loading cached code, turns an interrupt into its own error ('... direct cause of ...')."""
    from robotsim import interrupts

    def wrapped() -> int:
        try:
            raise interrupts.Interrupted(signal.SIGTERM)
        except KeyboardInterrupt as exc:
            raise RuntimeError("unpickling failed") from exc

    def unrelated() -> int:
        raise RuntimeError("a real bug")

    assert interrupts.guarded(wrapped) == 143
    assert capsys.readouterr().err == "robotsim: terminated (SIGTERM); no output written\n"
    with pytest.raises(RuntimeError, match="a real bug"):
        interrupts.guarded(unrelated)


def test_a_swallowed_interrupt_still_stops_the_outputs(tmp_path: Path, capsys) -> None:
    """A library that catches the interrupt and carries on cannot make robotsim write its outputs anyway."""
    from robotsim import fileio, interrupts

    def swallowing() -> int:
        try:
            interrupts._on_signal(signal.SIGINT, None)
        except KeyboardInterrupt:
            pass  # what a careless library does
        fileio.write_json_atomic(tmp_path / "s.json", {"done": True})
        return 0

    assert interrupts.guarded(swallowing) == 130
    assert capsys.readouterr().err == "robotsim: interrupted (SIGINT); no output written\n"
    assert os.listdir(tmp_path) == []
    assert fileio.stop_requested is None


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_lost_in_a_callback_still_ends_in_one_line_with_its_own_status(capsys, signum: int) -> None:
    """A signal that lands in a finalizer or a C callback (numba's first compile runs llvmlite's) raises where
    Python can only print it; the library then fails with an error of its own that names no interrupt. The
    command still ends as interrupted by that signal: one line, 128 + its number, no traceback."""
    from robotsim import interrupts

    class Finalized:
        def __del__(self) -> None:
            os.kill(os.getpid(), signum)  # the handler raises in here: an "exception ignored"

    def compiling() -> int:
        Finalized()  # dropped at once
        raise RuntimeError("no compiled object yet for <Library 'pairs_within_radius'>")

    assert interrupts.guarded(compiling) == 128 + signum
    assert capsys.readouterr().err == f"robotsim: {STATUS[signum][1]}; no output written\n"


def test_a_swallowed_sigterm_that_stops_an_output_is_reported_as_sigterm(tmp_path: Path, capsys) -> None:
    """The stop an output's commit raises after a swallowed SIGTERM is a plain KeyboardInterrupt: still 143."""
    from robotsim import fileio, interrupts

    def swallowing() -> int:
        try:
            interrupts._on_signal(signal.SIGTERM, None)
        except KeyboardInterrupt:
            pass
        fileio.write_json_atomic(tmp_path / "s.json", {"done": True})
        return 0

    assert interrupts.guarded(swallowing) == 143
    assert capsys.readouterr().err == "robotsim: terminated (SIGTERM); no output written\n"
    assert os.listdir(tmp_path) == []
