"""The run's progress: elapsed, rate and ETA on a terminal; a clean line when interrupted; plain lines in pipes."""

import io

from robotsim.cli import main
from robotsim.progress import Progress, format_duration

from conftest import world_text


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_format_duration():
    assert [format_duration(s) for s in (0, 7.4, 754, 3723)] == ["0:00", "0:07", "12:34", "1:02:03"]
    assert format_duration(float("inf")) == "-" and format_duration(float("nan")) == "-"


def test_terminal_bar_shows_elapsed_rate_and_eta_and_ends_its_line():
    out, clock = Terminal(), Clock()
    bar = Progress("fig9", out, step_seconds=0.01, clock=clock, columns=lambda: 120)
    bar(0, 2000)
    clock.now += 30.0
    bar(500, 2000)  # a quarter in 30 s: 3 more quarters take 90 s
    text = out.getvalue()
    last = text.split("\r")[-1]
    assert "25%" in last and "5.0/20 s" in last and "elapsed 0:30" in last and "ETA 1:30" in last
    assert "0.17x real time" in last
    assert "\n" not in text
    clock.now += 90.0
    bar(2000, 2000)
    assert out.getvalue().endswith("\n") and "100%" in out.getvalue().split("\r")[-1]


def _redraws(out: Terminal) -> list[str]:
    return [part.rstrip("\n") for part in out.getvalue().split("\r")[1:]]


def test_the_bar_fits_the_terminal_at_every_width():
    """Each redraw is one row: shorter than the terminal (a line as wide as it wraps, and then every redraw starts
    a new row), with fields dropped as it narrows and the ETA kept as long as there is room."""
    long_label = "paper_fig9_rendezvous"
    for columns in (200, 120, 80, 60, 40, 24, 12):
        out, clock = Terminal(), Clock()
        bar = Progress(long_label, out, step_seconds=0.01, clock=clock, columns=lambda c=columns: c)
        for k in range(0, 12001, 100):
            bar(k, 12000)
            clock.now += 0.5
        drawn = _redraws(out)
        assert len(drawn) > 100
        assert all(len(line) <= columns - 1 for line in drawn), (columns, max(drawn, key=len))
        middle = drawn[len(drawn) // 2]
        if columns >= 24:
            assert "ETA" in middle and "%" in middle, (columns, middle)
        if columns >= 80:  # at 80 columns: the label, a bar, the sim time, elapsed and ETA
            assert middle.startswith(long_label + " [") and "/120 s" in middle and "elapsed" in middle
        if columns >= 120:
            assert "x real time" in middle
    assert max(len(line) for line in drawn) == 11  # what is left is cut to fit


def test_a_narrower_redraw_blanks_the_old_line_without_wrapping():
    out, clock = Terminal(), Clock()
    width = {"columns": 120}
    bar = Progress("fig9", out, step_seconds=0.01, clock=clock, columns=lambda: width["columns"])
    bar(0, 1000)
    clock.now += 1.0
    bar(100, 1000)
    width["columns"] = 50  # the terminal was made narrower
    clock.now += 1.0
    bar(200, 1000)
    assert all(len(line) <= 49 for line in _redraws(out)[-1:])


def test_the_terminal_width_comes_from_columns_or_the_stream(monkeypatch):
    from robotsim.progress import terminal_columns

    monkeypatch.setenv("COLUMNS", "57")
    assert terminal_columns(Terminal()) == 57
    monkeypatch.delenv("COLUMNS")
    assert terminal_columns(Terminal()) >= 1  # a StringIO has no terminal: shutil's answer (stdout's, or 80)
    import os
    import pty

    leader, follower = pty.openpty()  # a terminal whose size was never set reports 0 columns: unknown
    try:
        with os.fdopen(os.dup(follower), "w") as unsized:
            assert os.get_terminal_size(unsized.fileno()).columns == 0
            assert terminal_columns(unsized) >= 1
    finally:
        os.close(leader)
        os.close(follower)


def test_eta_follows_the_recent_rate_when_a_run_slows():
    """10 s at 100 steps/s, then 10 s at 25 steps/s: 1250 of 4000 steps done, 2750 left at 25/s is 110 s. The
    rate since the start (62.5/s) would promise 44 s."""
    out, clock = Terminal(), Clock()
    bar = Progress("slows", out, clock=clock, interval=0.0, columns=lambda: 200)
    done = 0
    bar(done, 4000)
    for _ in range(100):
        clock.now += 0.1
        done += 10
        bar(done, 4000)
    for _ in range(100):
        clock.now += 0.1
        done += 2.5
        bar(int(done), 4000)
    eta = _redraws(out)[-1].split("ETA ")[1].split()[0]
    minutes, seconds = eta.split(":")
    assert 95 <= 60 * int(minutes) + int(seconds) <= 115, eta
    assert bar.recent_rate is not None and 24 < bar.recent_rate < 30  # the old rate has faded


def test_terminal_bar_redraws_at_most_every_interval():
    out, clock = Terminal(), Clock()
    bar = Progress("x", out, interval=0.5, clock=clock)
    for k in range(100):
        bar(k, 1000)
        clock.now += 0.01
    assert out.getvalue().count("\r") == 2  # at t = 0 and t = 0.5 s


def test_interrupt_leaves_a_clean_line():
    out, clock = Terminal(), Clock()
    bar = Progress("x", out, clock=clock)
    bar(1, 10)
    bar.close()
    out.write("interrupted; no output written\n")
    assert out.getvalue().splitlines()[-1] == "interrupted; no output written"
    bar.close()  # twice is harmless
    assert out.getvalue().count("\n") == 2


def test_pipe_gets_plain_lines_only_for_long_runs():
    out, clock = io.StringIO(), Clock()
    bar = Progress("swarm", out, step_seconds=0.01, clock=clock)
    for k in range(1001):
        bar(k, 1000)
        clock.now += 0.025  # 25 s in all: a line at 10 s and at 20 s
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and len(lines) == 2
    assert lines[0].startswith("swarm:  40%") and "ETA 0:15" in lines[0]
    quick = io.StringIO()
    short = Progress("quick", quick, clock=Clock())
    for k in range(11):
        short(k, 10)
    assert quick.getvalue() == ""


def test_ctrl_c_during_run_prints_its_message_on_its_own_line(tmp_path, monkeypatch):
    from robotsim import simulation

    world = tmp_path / "w.toml"
    world.write_text(world_text(sim="dt = 0.01\nduration = 5.0"))
    calls = {"n": 0}
    step = simulation.Simulation.step

    def interrupted(self):
        calls["n"] += 1
        if calls["n"] == 50:
            raise KeyboardInterrupt
        step(self)

    monkeypatch.setattr(simulation.Simulation, "step", interrupted)
    err = Terminal()
    monkeypatch.setattr("sys.stderr", err)
    code = main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json")])
    assert code == 130
    text = err.getvalue()
    assert "\r" in text  # the bar was drawn
    last = text.split("\n")[-2].replace("\r", "").replace("\x1b[K", "")
    assert "interrupted" in last and "#" not in last  # its own line, not the bar's
    assert not (tmp_path / "s.json").exists()
