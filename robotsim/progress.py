"""Progress of a long run: a bar with elapsed time, rate and ETA on a terminal, plain lines in pipes.

On a terminal the bar redraws in place at most every `interval` seconds; `close()` (also on Ctrl-C) ends its
line so whatever is printed next starts on a clean line, never on the bar's. In a pipe or a CI log a carriage
return would garble the log, so a plain line is written every `plain_every` seconds of wall time instead (a short
run writes none).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """'0:07', '12:34', '1:02:03' (h:mm:ss), or '-' when unknown."""
    if not seconds >= 0 or seconds == float("inf"):
        return "-"
    whole = int(round(seconds))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    """Callable `progress(done, total)` for `Simulation.run`: counts control steps of `step_seconds` sim seconds."""

    def __init__(self, label: str, stream: TextIO | None = None, *, step_seconds: float | None = None,
                 interval: float = 0.1, plain_every: float = 10.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty()) if callable(isatty) else False
        self.label = label
        self.step_seconds = step_seconds
        self.interval = interval
        self.plain_every = plain_every
        self._clock = clock
        self._start: float | None = None
        self._last_draw = -float("inf")
        self._open = False  # a bar is on the terminal's current line
        self._width = 0  # characters of the last bar, to blank a shorter redraw

    @property
    def enabled(self) -> bool:
        """Kept for callers that asked whether a bar is shown (on a terminal only)."""
        return self.terminal

    def status(self, done: int, total: int, now: float) -> str:
        """The words after the bar: percentage, sim time, elapsed, rate and ETA."""
        elapsed = max(now - (self._start if self._start is not None else now), 0.0)
        fraction = done / total if total > 0 else 1.0
        rate = done / elapsed if elapsed > 0 else 0.0  # steps per wall second
        eta = (total - done) / rate if rate > 0 else float("inf")
        parts = [f"{100 * fraction:3.0f}%"]
        if self.step_seconds:
            parts.append(f"{done * self.step_seconds:.1f}/{total * self.step_seconds:g} s")
            if elapsed > 0 and done:
                parts.append(f"{done * self.step_seconds / elapsed:.2g}x real time")
        elif elapsed > 0 and done:
            parts.append(f"{rate:.0f} steps/s")
        parts.append(f"elapsed {format_duration(elapsed)}")
        parts.append(f"ETA {format_duration(eta) if done < total else '0:00'}")
        return "  ".join(parts)

    def __call__(self, done: int, total: int) -> None:
        now = self._clock()
        if self._start is None:
            self._start = now
        if total <= 0:
            return
        finished = done >= total
        if self.terminal:
            if not finished and now - self._last_draw < self.interval:
                return
            self._last_draw = now
            width = 24
            filled = width * min(done, total) // total
            line = f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.status(done, total, now)}"
            pad = " " * max(0, self._width - len(line))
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
