"""Progress of a long run: a bar with elapsed time, rate and ETA on a terminal, plain lines in pipes.

On a terminal the bar redraws in place at most every `interval` seconds, always one row: it is fitted to the
terminal's width at each redraw (fields are dropped, least useful first, as the terminal narrows), since a line as
wide as the terminal wraps and every redraw would start a new row. `close()` (also on Ctrl-C) ends its line so
whatever is printed next starts on a clean line, never on the bar's. In a pipe or a CI log a carriage return would
garble the log, so a plain line is written every `plain_every` seconds of wall time instead (a short run writes
none).

The ETA divides the steps left by the recent rate, an exponentially weighted average over about `rate_window`
seconds, not by the rate since the start: a run that slows down (robots meeting, contacts, the safety filter at
work) would otherwise be promised an end that keeps moving away.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress", "format_duration", "terminal_columns"]

BAR_WIDTHS = (24, 12)  # characters of the bar, widest first; narrower terminals get no bar
SAMPLE_EVERY = 0.2  # s of wall time between two samples of the rate


def format_duration(seconds: float) -> str:
    """'0:07', '12:34', '1:02:03' (h:mm:ss), or '-' when unknown."""
    if not seconds >= 0 or seconds == float("inf"):
        return "-"
    whole = int(round(seconds))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def terminal_columns(stream: TextIO) -> int:
    """The width of the terminal `stream` writes to: $COLUMNS if set, else the stream's own terminal, else
    shutil's answer (stdout's terminal, or 80). A terminal that reports 0 columns (a pty whose size was never
    set) counts as unknown."""
    if "COLUMNS" not in os.environ:
        try:
            columns = os.get_terminal_size(stream.fileno()).columns
        except (AttributeError, OSError, ValueError):
            columns = 0
        if columns > 0:
            return columns
    return shutil.get_terminal_size().columns or 80


class Progress:
    """Callable `progress(done, total)` for `Simulation.run`: counts control steps of `step_seconds` sim seconds.

    `columns` gives the terminal's width (a function, asked at each redraw: a terminal can be resized); by
    default `terminal_columns(stream)`.
    """

    def __init__(self, label: str, stream: TextIO | None = None, *, step_seconds: float | None = None,
                 interval: float = 0.1, plain_every: float = 10.0, rate_window: float = 3.0,
                 clock: Callable[[], float] = time.monotonic, columns: Callable[[], int] | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty()) if callable(isatty) else False
        self.label = label
        self.step_seconds = step_seconds
        self.interval = interval
        self.plain_every = plain_every
        self.rate_window = rate_window
        self._clock = clock
        self._columns = columns if columns is not None else (lambda: terminal_columns(self.stream))
        self._start: float | None = None
        self._last_draw = -float("inf")
        self._open = False  # a bar is on the terminal's current line
        self._width = 0  # characters of the last bar, to blank a shorter redraw
        self._sample: tuple[float, int] | None = None  # (time, done) of the last rate sample
        self._rate: float | None = None  # recent steps per wall second (exponentially weighted)

    @property
    def enabled(self) -> bool:
        """Kept for callers that asked whether a bar is shown (on a terminal only)."""
        return self.terminal

    @property
    def recent_rate(self) -> float | None:
        """Steps per wall second over about the last `rate_window` seconds (None before two samples)."""
        return self._rate

    def _observe(self, done: int, now: float) -> None:
        """Fold the rate since the last sample into the weighted average (samples at most every SAMPLE_EVERY s)."""
        if self._sample is None:
            self._sample = (now, done)
            return
        then, done_then = self._sample
        span = now - then
        if span < SAMPLE_EVERY and self._rate is not None:
            return
        if span <= 0:
            return
        instant = (done - done_then) / span
        if self._rate is None:
            self._rate = instant
        else:  # an exponential average with time constant rate_window, whatever the samples' spacing
            weight = 1.0 - math.exp(-span / self.rate_window) if self.rate_window > 0 else 1.0
            self._rate += weight * (instant - self._rate)
        self._sample = (now, done)

    def fields(self, done: int, total: int, now: float) -> dict[str, str]:
        """The words after the bar, by name: percent, sim (time), rate, elapsed and eta."""
        elapsed = max(now - (self._start if self._start is not None else now), 0.0)
        fraction = done / total if total > 0 else 1.0
        rate = self._rate if self._rate is not None else (done / elapsed if elapsed > 0 else 0.0)
        eta = (total - done) / rate if rate > 0 else float("inf")
        out = {"percent": f"{100 * fraction:3.0f}%"}
        if self.step_seconds:
            out["sim"] = f"{done * self.step_seconds:.1f}/{total * self.step_seconds:g} s"
            if elapsed > 0 and done:
                out["rate"] = f"{done * self.step_seconds / elapsed:.2g}x real time"
        elif elapsed > 0 and done:
            out["rate"] = f"{done / elapsed:.0f} steps/s"
        out["elapsed"] = f"elapsed {format_duration(elapsed)}"
        out["eta"] = f"ETA {format_duration(eta) if done < total else '0:00'}"
        return out

    def status(self, done: int, total: int, now: float) -> str:
        """The words after the bar: percentage, sim time, elapsed, rate and ETA."""
        return "  ".join(self.fields(done, total, now).values())

    def line(self, done: int, total: int, now: float, columns: int) -> str:
        """The bar's line in at most `columns - 1` characters (the last column is left free: writing into it
        makes some terminals wrap). As the terminal narrows: a shorter bar, then no rate, no sim time, no bar,
        no elapsed time, no label; what is left is cut to fit."""
        fields = self.fields(done, total, now)
        limit = max(columns - 1, 1)

        def bar(width: int) -> str:
            filled = width * min(done, total) // total
            return f"[{'#' * filled}{'.' * (width - filled)}]"

        def join(*names: str, bar_width: int = 0, label: bool = True) -> str:
            words = ([self.label] if label else []) + ([bar(bar_width)] if bar_width else [])
            status = "  ".join(fields[name] for name in names if name in fields)
            return " ".join(words + [status])

        everything = ("percent", "sim", "rate", "elapsed", "eta")
        layouts = [join(*everything, bar_width=BAR_WIDTHS[0]),
                   join(*everything, bar_width=BAR_WIDTHS[1]),
                   join("percent", "sim", "elapsed", "eta", bar_width=BAR_WIDTHS[1]),
                   join("percent", "sim", "elapsed", "eta"),
                   join("percent", "elapsed", "eta"),
                   join("percent", "eta"),
                   join("percent", "eta", label=False)]
        for text in layouts:
            if len(text) <= limit:
                return text
        return layouts[-1][:limit]

    def __call__(self, done: int, total: int) -> None:
        now = self._clock()
        if self._start is None:
            self._start = now
        self._observe(done, now)
        if total <= 0:
            return
        finished = done >= total
        if self.terminal:
            if not finished and now - self._last_draw < self.interval:
                return
            self._last_draw = now
            columns = self._columns()
            line = self.line(done, total, now, columns)
            pad = " " * max(0, min(self._width, columns - 1) - len(line))
            self.stream.write(f"\r{line}{pad}")
            self._width = len(line)
            self._open = True
            if finished:
                self.close()
            else:
                self.stream.flush()
        else:
            if finished or now - max(self._last_draw, self._start) < self.plain_every:
                return
            self._last_draw = now
            self.stream.write(f"{self.label}: {self.status(done, total, now)}\n")
            self.stream.flush()

    def waiting(self, words: str) -> None:
        """Show the bar at 0 % with `words` (what the run waits for before its first step, e.g. compiling) on a
        terminal; the first step's redraw replaces it. Nothing in a pipe: the caller prints its own line."""
        if not self.terminal:
            return
        line = f"{self.label} [{'.' * 24}] {words}"
        self.stream.write(f"\r{line}")
        self.stream.flush()
        self._width = len(line)
        self._open = True

    def close(self) -> None:
        """End the bar's line (after the last step, or when interrupted) so the next message starts clean."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
