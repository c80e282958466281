"""One run of a sweep, as a worker runs it: the world from its text, run, summarised into a small row."""

from __future__ import annotations

import math
import signal
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .modules import install_law_modules

__all__ = ["SweepInterrupted", "failed_row", "run_chunk", "run_task"]

CPU_SKIP = 2  # first control steps left out of the CPU step times (first neighbour lists, lazy loading)
SKIPPED_SUMMARY = ("seed", "wall_time")  # the run's seed is its own column; wall_time is the task's, not the loop's
# the summary's points (a rendezvous law's meeting point, say) as `NAME.x` and `NAME.y` columns; per-robot lists
# (final positions, headings) stay out of the table (`--logs` keeps them)
POINT_KEYS = ("initial_centroid", "final_centroid", "final_meeting_point", "predicted_consensus",
              "predicted_meeting_point")


class SweepInterrupted(BaseException):
    """SIGINT, SIGTERM or SIGHUP arrived during a sweep; `exit_status` is 130, 143 or 129.

    A BaseException, like KeyboardInterrupt: a run's `except Exception` (a failed run is a row) must not
    swallow it.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.exit_status = 128 + signum


class _NonFinite(Exception):
    pass


def _scalars(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary's scalars under their names; one level of nested tables as `table.key` (graph.connected)."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if key in SKIPPED_SUMMARY:
            continue
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, Mapping):
            for inner, item in value.items():
                item = item.item() if isinstance(item, np.generic) else item
                if item is None or isinstance(item, (bool, int, float, str)):
                    out[f"{key}.{inner}"] = item
        elif value is None or isinstance(value, (bool, int, float, str)):
            out[key] = value
        elif key in POINT_KEYS and _is_point(value):
            out.update({f"{key}.{axis}": float(item) for axis, item in zip("xyz", value, strict=False)})
    return out


def _is_point(value: Any) -> bool:
    return (isinstance(value, (list, tuple)) and len(value) in (2, 3)
            and all(isinstance(item, (int, float)) and not isinstance(item, bool) for item in value))


def run_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep task on this process and return its small result row (never raises for a failed run).

    `task` is plain data (it travels to a worker): `index`, `world_text`, `source`, `overrides`, `logs`, and
    `modules`, the sources of `MODULE:NAME` laws' modules (robotsim.sweep.modules). The row
    has the summary's scalars, per-step wall times, per-step CPU times of the thread that runs the task (after
    its first CPU_SKIP steps: on a shared machine, or beside a worker's event loop, wall time also measures
    the neighbours), a non-finite flag, the task's wall time, status and error; with `logs` also the
    recorder's arrays and the world as data.
    """
    started = time.perf_counter()
    from ..config import loads
    from ..heap import keep_freed_arrays
    from ..simulation import Simulation

    keep_freed_arrays()  # a worker runs simulations: each step's fresh arrays reuse the last step's memory
    row: dict[str, Any] = {"index": task["index"], "summary": {}, "status": "ok", "error": "", "nonfinite": False}
    step_times: list[float] = []
    cpu_times: list[float] = []
    try:
        install_law_modules(task.get("modules", ()), task["source"])
        world = loads(task["world_text"], source=task["source"], overrides=task["overrides"])
        sim = Simulation(world)
        clock = {"last": time.perf_counter(), "cpu": time.thread_time()}

        def observe(s: Any) -> None:
            now, cpu = time.perf_counter(), time.thread_time()
            if s.steps:
                step_times.append(now - clock["last"])
                cpu_times.append(cpu - clock["cpu"])
            clock["last"], clock["cpu"] = now, cpu
            poses = s.poses
            if not np.isfinite(poses).all():
                raise _NonFinite(f"non-finite robot pose at t = {s.time:g} s (control step {s.steps})")

        result = sim.run(observers=[observe])
        summary: dict[str, Any] = (result.summary.to_dict() if hasattr(result.summary, "to_dict")
                                   else dict(result.summary))
        scalars = _scalars(summary)
        bad = [key for key, value in scalars.items() if isinstance(value, float) and not math.isfinite(value)]
        if bad:
            row.update(nonfinite=True, status="failed", error=f"non-finite summary value: {', '.join(bad)}")
        row["summary"] = scalars
        if task.get("logs") and result.recorder is not None:
            from ..logs import world_dict

            row["arrays"] = result.recorder.arrays()
            row["world"] = world_dict(world)
            row["full_summary"] = summary
    except _NonFinite as exc:
        row.update(nonfinite=True, status="failed", error=str(exc))
    except Exception as exc:
        stop = _signal_behind(exc)
        if stop is not None:  # a signal that a library wrapped in its own error: the sweep stops, no failed row
            raise stop from None
        row.update(status="failed", error=error_line(exc))
    row["step_time_median"] = round(statistics.median(step_times), 9) if step_times else None
    row["step_time_max"] = round(max(step_times), 9) if step_times else None
    cpu_times = cpu_times[CPU_SKIP:] if len(cpu_times) > 2 * CPU_SKIP else cpu_times
    row["step_cpu_median"] = round(statistics.median(cpu_times), 9) if cpu_times else None
    row["step_cpu_max"] = round(max(cpu_times), 9) if cpu_times else None
    row["wall_time"] = round(time.perf_counter() - started, 6)
    return row


def failed_row(error: str) -> dict[str, Any]:
    """The row of a run that produced nothing: its status failed, its error the one line given."""
    return {"summary": {}, "status": "failed", "error": error, "nonfinite": False, "step_time_median": None,
            "step_time_max": None, "step_cpu_median": None, "step_cpu_max": None, "wall_time": None}


def run_chunk(runner: Callable[[Mapping[str, Any]], dict[str, Any]],
              tasks: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Several runs as one Dask task, one after the other: a row each, in order. A runner that raises (a
    user's own; run_task never does) gives that run a failed row and the chunk goes on."""
    rows = []
    worker = _worker_address()
    for task in tasks:
        try:
            row = runner(task)
        except Exception as exc:
            row = failed_row(error_line(exc))
        if worker is not None:
            row["worker"] = worker  # sweep.json counts the runs each worker ran
        rows.append(row)
    return rows


def _worker_address() -> str | None:
    """The address of the Dask worker running this task, or None outside one (a serial sweep)."""
    try:
        from distributed import get_worker
    except ImportError:
        return None
    try:
        return str(get_worker().address)
    except ValueError:  # not in a worker
        return None


def error_line(exc: BaseException) -> str:
    """A failed run's error column: the exception's type and the first line of its message."""
    message = str(exc).strip()
    return f"{type(exc).__name__}: {message.splitlines()[0]}" if message else type(exc).__name__


def _signal_behind(exc: BaseException) -> BaseException | None:
    """The SweepInterrupted or KeyboardInterrupt that caused `exc`, else None. A signal's exception raised while
    numba boxes a kernel's result (its Python-level unpickling of the result's type) comes out of the call as
    "SystemError: ... returned a result with an exception set", the interrupt its cause: still a stop."""
    seen: set[int] = set()
    current = exc.__cause__ or exc.__context__
    while current is not None and id(current) not in seen:
        if isinstance(current, (SweepInterrupted, KeyboardInterrupt)):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


WARM_UP_STEPS = 3  # control steps of the sweep's first world each worker runs before its first task


def _warm_up(world_text: str | None = None, source: str = "<warm-up>",
             overrides: Mapping[str, Any] | None = None, modules: Sequence[Mapping[str, str]] = ()) -> str:
    """Run once in each worker before the first task: import the simulator, load its compiled kernels by
    stepping the sweep's own world a few times and a crowded built-in one (the safety filter's pass), and
    report robotsim's version.

    Without it the first run on every worker would carry the imports and the kernels' loading (0.1 s from
    numba's cache, seconds when it compiles) in its wall time and in its slowest step, which the safety
    campaign reads as a stall. A problem here is left for the real run to report as a failed row.
    """
    from .. import __version__
    from ..config import loads
    from ..simulation import Simulation

    texts: list[tuple[str, str, Mapping[str, Any] | None]] = [(CROWDED_WARM_UP, "<warm-up: crowded>", None)]
    if world_text is not None:
        texts.insert(0, (world_text, source, overrides))
    for text, name, changes in texts:
        try:
            if text is world_text:
                install_law_modules(modules, name)
            world = loads(text, source=name, overrides=changes)
            Simulation(world).run(WARM_UP_STEPS * world.sim.control_dt)  # steps, recorder and summary
        except Exception:
            pass
    return __version__


def heap_trim() -> str | None:
    """This process's MALLOC_TRIM_THRESHOLD_ when it keeps robotsim.heap from keeping a step's freed arrays
    (Dask's nannies start workers with 65536), else None: asked of an existing cluster's workers."""
    import os

    from ..heap import keep_freed_arrays

    return None if keep_freed_arrays() else os.environ.get("MALLOC_TRIM_THRESHOLD_")


# Three robots closer than their safety range from the start: a sweep's own world may reach the safety filter's
# compiled QP pass only after its first steps (robots start apart), and with numba's cache empty (the first
# sweep after an install) that pass would compile inside a task, one control step of seconds.
CROWDED_WARM_UP = """
name = "warm-up"
[sim]
dt = 0.01
duration = 0.1
[arena]
width = 3.0
height = 2.0
[[robots]]
position = [1.0, 1.0]
heading = 0.0
[[robots]]
position = [1.3, 1.0]
heading = 3.14159
[[robots]]
position = [1.15, 1.3]
heading = -1.5708
[graph]
kind = "complete"
[safety]
enabled = true
[record]
every = 1
"""
