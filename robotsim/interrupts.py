"""Signals and closed pipes for the command line: one line, a conventional exit status, nothing half-written.

SIGINT (Ctrl-C), SIGTERM (`kill`, `timeout`, a batch system's time limit) and SIGHUP (the terminal closed, an ssh
connection dropped) all become `Interrupted`, a KeyboardInterrupt raised in the main thread, so every `finally`
and `except BaseException` on the way out runs: the video writer kills ffmpeg and every
`robotsim.fileio.PendingFile` removes its temporary. After the first signal further ones are ignored until the
cleanup is done (a second Ctrl-C must not cut it short). The command then prints
one line and exits 130 (SIGINT), 143 (SIGTERM) or 129 (SIGHUP), 128 + the signal number as shells report it.
(After a SIGHUP the terminal is usually gone: the line goes nowhere, the status and the clean-up still count.)

A closed stdout or stderr (`robotsim analyze --json W | head -1`) ends quietly with status 141 (128 + SIGPIPE, what
a C tool killed by SIGPIPE reports), without Python's "Exception ignored ... BrokenPipeError" at exit.

Only the standard library is imported here: `robotsim.__main__` uses it before numpy and friends load.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any, TypeVar

from . import fileio

__all__ = ["Interrupted", "guarded", "quiet_unraisable", "EXIT_BROKEN_PIPE"]

EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE  # 141
HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_NAMES: dict[int, str] = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)",
                          signal.SIGHUP: "hung up (SIGHUP)"}
_depth = 0  # guarded() calls in progress on the main thread; only the outermost installs and reports

T = TypeVar("T")


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived; `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _on_signal(signum: int, _frame: FrameType | None) -> None:
    """Signal handler: ignore further SIGINT/SIGTERM/SIGHUP while unwinding, then raise in the main thread."""
    for other in HANDLED:
        signal.signal(other, signal.SIG_IGN)
    fileio.stop_requested = signum  # in case some library swallows the exception: nothing is committed after it
    raise Interrupted(signum)


def _say(line: str) -> None:
    """Print one line on stderr (over a progress bar on a terminal), unless stderr is gone too.

    The signal may have arrived in the middle of a write to stderr (a progress bar's redraw): Python's buffered
    stream then refuses another write ("reentrant call"), so the line goes to the file descriptor directly.
    """
    try:
        if sys.stderr.isatty():
            line = "\r\x1b[K" + line  # back to the line's start and clear it: a progress bar may be half drawn
        print(line, file=sys.stderr, flush=True)
    except RuntimeError:
        try:
            os.write(sys.stderr.fileno(), (line + "\n").encode("utf-8", "replace"))
        except (OSError, ValueError, AttributeError):
            pass
    except (BrokenPipeError, OSError, ValueError):
        pass


def _silence_output() -> None:
    """Point stdout and stderr at /dev/null so the interpreter's final flush cannot fail on a closed pipe."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (OSError, ValueError, AttributeError):
            pass  # not a real file (a test's capture): nothing to flush at exit
    os.close(devnull)


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt (or Interrupted) that is `exc` or that caused it, else None.

    Some libraries catch an interrupt and raise their own error from it (numba does while it loads compiled code
    from its cache); the interrupt is still what happened.
    """
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def quiet_unraisable(hook: Callable[[Any], object],
                     kinds: tuple[type[BaseException], ...] = (Interrupted,)) -> Callable[[Any], None]:
    """Python's hook for exceptions it cannot raise (in a finalizer, a ctypes callback), without the traceback of
    our own signal's exception (`kinds`): that signal is recorded and reported in one line (guarded(), a sweep)."""
    def quiet(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, kinds):
            return
        hook(unraisable)

    return quiet


def guarded(command: Callable[..., int], *args: object) -> int:
    """Run `command(*args)` (an exit status) with SIGINT/SIGTERM/SIGHUP and closed pipes turned into one line and
    a status.

    A SIGHUP that is ignored when the command starts (`nohup robotsim ...`) stays ignored. Nested calls (the
    console script calls the CLI's `main`, which guards itself too) leave the handling to the outermost one. Off
    the main thread signal handlers cannot be installed; the command then runs as it is.
    """
    global _depth
    if threading.current_thread() is not threading.main_thread():
        return command(*args)
    outermost = _depth == 0
    previous = {signum: signal.getsignal(signum) for signum in HANDLED} if outermost else {}
    unraisable = sys.unraisablehook
    if outermost:
        for signum in HANDLED:
            if not (signum == signal.SIGHUP and previous[signum] == signal.SIG_IGN):
                signal.signal(signum, _on_signal)
        sys.unraisablehook = quiet_unraisable(unraisable)
    _depth += 1
    already = len(fileio.committed())
    try:
        status = command(*args)
        if outermost and fileio.stop_requested is not None:  # a library swallowed the interrupt: it still counts
            raise Interrupted(fileio.stop_requested)
        if outermost:
            sys.stdout.flush()  # a closed pipe shows here, inside the handling, not at interpreter exit
        return status
    except BrokenPipeError:
        if not outermost:
            raise
        fileio.discard_pending()
        _silence_output()
        return EXIT_BROKEN_PIPE
    except BaseException as exc:
        interrupt = _interrupt_behind(exc)
        # A signal whose exception was lost (raised in a finalizer or a C callback, where Python can only
        # print it: numba's first compile runs such callbacks) still stopped the command: whatever error the
        # library raises next is its consequence. The signal's own number says which it was.
        signalled = fileio.stop_requested
        if (interrupt is None and signalled is None) or not outermost:
            raise
        if signalled is not None:
            number = signalled
        else:
            number = interrupt.signum if isinstance(interrupt, Interrupted) else int(signal.SIGINT)
        for other in HANDLED:  # hold further signals off until the line is out
            signal.signal(other, signal.SIG_IGN)
        fileio.discard_pending()
        _say(f"robotsim: {_NAMES[number]}; {fileio.kept_since(already)}")
        return 128 + number
    finally:
        _depth -= 1
        if outermost:
            sys.unraisablehook = unraisable
            fileio.stop_requested = None
            for signum, handler in previous.items():
                signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
