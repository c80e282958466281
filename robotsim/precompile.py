"""Compiling the kernels on a second core while a first run compiles them on its own.

On an empty compile cache a run compiles each kernel when it first calls it, one after another on one core:
most of a first run's time. `in_background()` starts one more process (`python -m robotsim.precompile`) that
compiles the kernels listed in robotsim.kernels.signatures, with the argument types listed there, from the end
of the list (the kernels a step calls last) towards its start, writing each into the disk cache, while the run
compiles from the start. Each process takes a kernel before compiling it (Claims): the other process skips a
kernel taken, and the run, reaching a kernel the other process has taken, waits until it is in the cache and
loads it instead of compiling it; the two meet near the middle. Either process compiles the same code from
the same sources with the same settings, so what a run computes does not depend on which process compiled what.

The process starts only when this build's kernels are not on disk yet (robotsim.kernels.compiled) and a
second core is free for it: this process may use two (os.sched_getaffinity) and at least one and a half of the
machine's cores were idle over a tenth of a second (/proc/stat; on a machine busy with other work the second
compiler would share the run's core and only add its overhead). It writes where the run's own compiles would
(numba's choice of cache directory: NUMBA_CACHE_DIR, the package's __pycache__ or numba's user-wide
directory). It prints nothing, ignores the terminal's SIGINT and SIGHUP (its parent decides), exits on its
own between two kernels once its parent is gone, and is killed when the `with` block ends, however it ends: a
kernel it was compiling is then left to the run. A list that is out of date costs time, never correctness: a
kernel called with other types compiles in the run as without this process.

ROBOTSIM_SECOND_COMPILER=off in the environment turns it off; =on starts it whenever two cores are usable,
however busy the machine is.

The command line's `run` and `sandbox` use it; a library user opts in:

    with robotsim.precompile.in_background():
        robotsim.Simulation(world).run()
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numba.core.types

__all__ = ["in_background", "start", "stop", "usable_cores", "idle_cores", "Claims", "waiting_for",
           "compile_listed", "spell", "parse", "main"]


def spell(numba_type: numba.core.types.Type) -> str:
    """A numba argument type as the text `parse` reads back: an array in numba's slice notation
    (float64[:, ::1] is a C-contiguous 2-D array), a read-only or unaligned one written out in full."""
    import numba.core.types

    if isinstance(numba_type, numba.core.types.Array):
        if not numba_type.mutable or not numba_type.aligned:
            return (f"Array({numba_type.dtype}, {numba_type.ndim}, '{numba_type.layout}', "
                    f"readonly={not numba_type.mutable}, aligned={numba_type.aligned})")
        axes = [":"] * numba_type.ndim
        if numba_type.layout == "C":
            axes[-1] = "::1"
        elif numba_type.layout == "F":
            axes[0] = "::1"
        return f"{numba_type.dtype}[{', '.join(axes)}]"
    if isinstance(numba_type, numba.core.types.Boolean):
        return "boolean"
    return str(numba_type)


def parse(text: str) -> numba.core.types.Type:
    """The numba type `spell` wrote as `text`."""
    import numba.core.types

    return eval(text, {"__builtins__": {}}, vars(numba.core.types))


class Claims:
    """Which process compiles which kernel: a directory both processes share, holding a file per kernel that a
    process has taken (created exclusively: one process wins) and a NAME.done file once its code is in the
    cache. The run waits for a kernel the other process took rather than compile it a second time."""

    def __init__(self, directory: str) -> None:
        self.directory = directory

    def take(self, name: str) -> bool:
        """Take `name` for this process: False when another process took it first."""
        try:
            os.close(os.open(os.path.join(self.directory, name), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
        return True

    def finish(self, name: str) -> None:
        """Say that `name`'s code is in the cache (or that its compile failed: the run then compiles it)."""
        with open(os.path.join(self.directory, name + ".done"), "w"):
            pass

    def finished(self, name: str) -> bool:
        return os.path.exists(os.path.join(self.directory, name + ".done"))


def compile_listed(entries: Iterable[tuple[str, tuple[str, ...]]], parent: int | None = None,
                   claims: Claims | None = None) -> int:
    """Compile (or load from the cache) each (kernel name, spelled argument types) of robotsim.kernels, in the
    order given, skipping a kernel another process took (`claims`) and stopping early once `parent` (a process
    id) is no longer this process's parent; the number of entries done. An entry that does not compile (a list
    older than the kernels) is skipped: the run compiles what it calls."""
    from . import kernels

    done = 0
    for name, spelled in entries:
        if parent is not None and os.getppid() != parent:  # the run ended without stopping this process
            break
        kernel = getattr(kernels, name, None)
        if kernel is None or (claims is not None and not claims.take(name)):
            continue
        try:
            kernel.compile(tuple(parse(text) for text in spelled))
            done += 1
        except Exception:  # an out-of-date entry: the run compiles what it really calls
            pass
        finally:
            if claims is not None:
                claims.finish(name)
    return done


SWITCH = "ROBOTSIM_SECOND_COMPILER"  # "off": never; "on": whenever two cores are usable, busy or not; else auto


def usable_cores() -> int:
    """The cores this process may be scheduled on (its affinity on Linux, else all of the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def idle_cores(seconds: float = 0.1) -> float | None:
    """How many of the machine's cores were idle over the next `seconds` (Linux's /proc/stat, counted in
    ticks of 10 ms), or None where that cannot be read."""
    def sample() -> tuple[int, int]:
        with open("/proc/stat") as stat:
            ticks = [int(value) for value in stat.readline().split()[1:9]]  # user .. steal, all cores
        return ticks[3] + ticks[4], sum(ticks)  # idle + iowait, all

    try:
        idle, total = sample()
        time.sleep(seconds)
        idle_after, total_after = sample()
    except (OSError, ValueError, IndexError):
        return None
    if total_after <= total:
        return None
    return (idle_after - idle) / (total_after - total) * (os.cpu_count() or 1)


def start(claims: Claims | None = None) -> subprocess.Popen | None:
    """The background compiling process, started now, or None when this process has a single core to use or
    the machine has no core idle beside this process's own (a second compiler would then take its time from
    the run, compiling on the same core), or when it cannot start one. It compiles whatever the cache lacks and
    `claims` (if given) does not show taken; to start it only before a first run, ask
    robotsim.kernels.compiled() first (in_background does)."""
    choice = os.environ.get(SWITCH, "auto")
    if choice == "off" or usable_cores() < 2:
        return None
    if choice != "on":
        idle = idle_cores()  # 0.1 s, on the first run only
        if idle is not None and idle < 1.5:
            return None
    package_parent = str(Path(__file__).resolve().parent.parent)  # so the child imports this very robotsim
    path = os.environ.get("PYTHONPATH")
    env = {**os.environ, "PYTHONPATH": package_parent if not path else os.pathsep.join([package_parent, path])}
    command = [sys.executable, "-m", "robotsim.precompile", str(os.getpid())]
    if claims is not None:
        command.append(claims.directory)
    try:
        return subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, close_fds=True)
    except OSError:  # no process to spare: the run compiles everything itself
        return None


def stop(process: subprocess.Popen | None) -> None:
    """Kill the background process (if any, and still running) and reap it."""
    if process is None:
        return
    if process.poll() is None:
        process.kill()
    process.wait()


def waiting_for(claims: Claims, process: subprocess.Popen) -> Callable[[str], None]:
    """The run's hook before a kernel compiles: take the kernel, or wait until the process that took it has put
    it in the cache (or has ended), so that the compile that follows loads it."""
    seen: set[str] = set()  # kernels this run took or waited for already: a later signature just compiles

    def before_compile(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        if claims.take(name):
            return
        while not claims.finished(name) and process.poll() is None:
            time.sleep(0.005)

    return before_compile


@contextlib.contextmanager
def in_background() -> Iterator[str | None]:
    """Compile the listed kernels in a second process for the duration of the block when this build's kernels
    are not compiled yet (see the module's text). Yields the line to print before the run in that case
    (robotsim.kernels.compile_message: how long it takes, with or without the second process), else None."""
    from . import _jit
    from .kernels import compile_message, compiled

    if compiled():  # asked before the process starts: its first cache file would answer it
        yield None
        return
    claims = Claims(tempfile.mkdtemp(prefix="robotsim-compiling-"))
    process = None
    previous = _jit.before_compile
    try:
        process = start(claims)
        if process is not None:
            _jit.before_compile = waiting_for(claims, process)
        yield compile_message(two_cores=process is not None)
    finally:
        _jit.before_compile = previous
        stop(process)
        shutil.rmtree(claims.directory, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """The background process (`python -m robotsim.precompile [PARENT_PID [CLAIMS_DIR]]`): compile the list
    from its end, until done or until the parent is gone; the terminal's signals are the parent's to act on.
    Run alone, without arguments, it compiles the whole list (ahead of any run: an image's build, a shared
    cache) and stops on Ctrl-C like any command."""
    args = sys.argv[1:] if argv is None else argv
    if args:  # started by a run: its terminal's Ctrl-C and hang-up are for the run to act on
        for signum in (signal.SIGINT, signal.SIGHUP):
            signal.signal(signum, signal.SIG_IGN)
    from .kernels.signatures import SIGNATURES

    compile_listed(reversed(SIGNATURES), parent=int(args[0]) if args else None,
                   claims=Claims(args[1]) if len(args) > 1 else None)
    return 0


if __name__ == "__main__":
    from .interrupts import guarded

    # run by hand, a signal ends it in one line and a status, as every robotsim command does
    sys.exit(main() if len(sys.argv) > 1 else guarded(main))
