"""Parameter sweeps: one world, many overrides and seeds, run on Dask (a local cluster or any cluster).

A sweep file names a world, the axes to vary and how many seeds per point; `load_sweep` resolves every run
and validates every resolved world before anything starts. `run_sweep` sends each run to a worker as the
world's TOML text plus its overrides (no shared file system), appends each finished run to `runs.csv` as it
ends, and writes `sweep.json` (the resolved sweep, versions, machine, start and end). Run seeds derive from
the sweep's seed with `numpy.random.SeedSequence`, never from worker count or completion order, so the
table is the same on 1 worker or 100.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import platform
import signal
import statistics
import sys
import time
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from .config import ConfigError, _Table, apply_overrides, from_dict, read_text_file
from .progress import format_duration

__all__ = [
    "MODES",
    "Axis",
    "Run",
    "Sweep",
    "SweepInterrupted",
    "SweepOutcome",
    "load_sweep",
    "loads_sweep",
    "read_runs",
    "run_sweep",
    "run_task",
]

MODES = ("grid", "zip", "random")
MAX_RUNS = 1_000_000
SEED_BITS = 31  # run seeds are in [0, 2**31): valid in every world file
FIXED_HEAD = ("run",)  # then each axis key, then "seed"
FIXED_TAIL = ("step_time_median", "step_time_max", "step_cpu_median", "step_cpu_max", "nonfinite", "wall_time",
              "status", "error", "world_hash")
CPU_SKIP = 2  # first control steps left out of the CPU step times (first neighbour lists, lazy loading)
SKIPPED_SUMMARY = ("seed", "wall_time")  # the run's seed is its own column; wall_time is the task's, not the loop's
DEFAULT_METRICS = ("converged", "convergence_time", "measured_rate", "final_spread")
# the summary's points (a rendezvous law's meeting point, say) as `NAME.x` and `NAME.y` columns; per-robot lists
# (final positions, headings) stay out of the table (`--logs` keeps them)
POINT_KEYS = ("initial_centroid", "final_centroid", "final_meeting_point", "predicted_consensus",
              "predicted_meeting_point")


class SweepInterrupted(BaseException):
    """SIGINT or SIGTERM arrived during a sweep; `exit_status` is 130 or 143.

    A BaseException, like KeyboardInterrupt: a run's `except Exception` (a failed run is a row) must not
    swallow it.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.exit_status = 128 + signum


# --------------------------------------------------------------------------- the sweep file


@dataclass(frozen=True)
class Axis:
    """One varied key: `values` for grid and zip modes; `draw` for random mode."""

    key: str
    values: tuple[Any, ...] | None  # grid / zip (and random mode's `values = [...]`, drawn from uniformly)
    spec: dict[str, Any]  # the axis as written (for sweep.json)
    kind: str = "values"  # values | range | logspace
    start: float | None = None
    stop: float | None = None
    integer: bool = False

    def draw(self, rng: np.random.Generator) -> Any:
        """One random-mode value: uniform from the list, uniform in [start, stop], or log-uniform."""
        if self.kind == "values":
            assert self.values is not None
            return self.values[int(rng.integers(len(self.values)))]
        assert self.start is not None and self.stop is not None
        if self.kind == "range" and self.integer:
            return int(rng.integers(int(self.start), int(self.stop) + 1))
        if self.kind == "range":
            return _tidy(float(rng.uniform(self.start, self.stop)))
        return _tidy(float(math.exp(rng.uniform(math.log(self.start), math.log(self.stop)))))


@dataclass(frozen=True)
class Run:
    """One resolved run: its axis values, seed and the overrides that make its world."""

    index: int
    point: int  # which grid point / zip row / random sample
    replicate: int
    values: dict[str, Any]  # axis key -> value
    seed: int
    overrides: dict[str, Any]  # fixed `[set]` keys, then axis values, then seed
    world_hash: str  # sha256 (16 hex) of the resolved world data: the resume key

    def describe(self) -> str:
        parts = [f"{key} = {_cell(value)}" for key, value in self.values.items()]
        return ", ".join(parts + [f"seed = {self.seed}"])


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the world text, the axes and every resolved run."""

    source: str  # the sweep file
    world_path: str  # the world file (as opened: relative to the sweep file's folder)
    world_text: str
    seed: int
    seeds: int
    mode: str
    samples: int | None
    axes: tuple[Axis, ...]
    fixed: dict[str, Any]
    metrics: tuple[str, ...]
    runs: tuple[Run, ...]

    @property
    def axis_keys(self) -> list[str]:
        return [axis.key for axis in self.axes]

    @property
    def stem(self) -> str:
        return Path(self.source).stem or "sweep"

    def describe(self) -> dict[str, Any]:
        """The resolved sweep as JSON-able data (for sweep.json)."""
        return {
            "file": self.source, "world": self.world_path, "seed": self.seed, "seeds": self.seeds,
            "mode": self.mode, "samples": self.samples, "set": self.fixed, "metrics": list(self.metrics),
            "axes": [axis.spec for axis in self.axes], "total_runs": len(self.runs),
            "runs": [{"run": r.index, "point": r.point, "replicate": r.replicate, "values": r.values,
                      "seed": r.seed, "world_hash": r.world_hash} for r in self.runs],
        }


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read a sweep file and resolve and validate every run; ConfigError (one line naming the file) on a problem."""
    source = os.fspath(path)
    return loads_sweep(read_text_file(source, "a sweep file"), source=source)


_SWEEP_KEYS = ("world", "seed", "seeds", "mode", "samples", "metrics", "set", "axes")


def loads_sweep(text: str, *, source: str = "<string>", world_text: str | None = None) -> Sweep:
    """Validate a sweep given as TOML text; `world` is read relative to `source`'s folder unless `world_text`."""
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark, as world files allow
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    top = _Table(source, "", data, _SWEEP_KEYS)
    world_rel = top.string("world", required=True)
    assert world_rel is not None
    world_path = os.path.normpath(os.path.join(os.path.dirname(source), world_rel))
    if world_text is None:
        try:
            world_text = Path(world_path).read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            reason = "file not found" if isinstance(exc, FileNotFoundError) else \
                getattr(exc, "strerror", None) or "not a UTF-8 text file"
            raise top.error("world", f"{world_path}: {reason}") from None
    try:
        world_data = tomllib.loads(world_text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise top.error("world", f"{world_path}: invalid TOML: {exc}") from None
    seed = top.integer("seed", 0, minimum=0)
    seeds = top.integer("seeds", 1, minimum=1)
    mode = top.string("mode", "grid", choices=MODES)
    assert seed is not None and seeds is not None and mode is not None
    samples = None
    if mode == "random":
        samples = top.integer("samples", required=True, minimum=1)
    elif top.has("samples"):
        raise top.error("samples", f"is only used with mode = 'random' (this sweep is '{mode}')")
    metrics = tuple(_string_list(top, "metrics", DEFAULT_METRICS))
    fixed = _flatten(top, "set", top.data.get("set", {}))
    for key in fixed:
        if key == "seed":
            raise top.error_at("set.seed", "the sweep sets each run's seed: use seed = S (the sweep's) and seeds = K")
    axes = _load_axes(top, mode)
    runs = _resolve(top, world_data, world_path, seed, seeds, mode, samples, axes, fixed)
    return Sweep(source=source, world_path=world_path, world_text=world_text, seed=seed, seeds=seeds, mode=mode,
                 samples=samples, axes=axes, fixed=fixed, metrics=metrics, runs=runs)


def _string_list(top: _Table, name: str, default: Sequence[str]) -> list[str]:
    if not top.has(name):
        return list(default)
    value = top.data[name]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise top.error(name, "must be a list of summary names, e.g. [\"converged\", \"convergence_time\"]")
    return list(value)


def _flatten(top: _Table, name: str, value: Any, prefix: str = "") -> dict[str, Any]:
    """`[set]` as key paths: nested tables merge (`sim.duration = 5` sets one key, it does not replace [sim])."""
    if not isinstance(value, dict):
        raise top.error(name, "must be a table of key paths and values, e.g. \"sim.duration\" = 5")
    out: dict[str, Any] = {}
    for key, item in value.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(item, dict):
            out.update(_flatten(top, name, item, path))
        else:
            out[path] = item
    return out


def _tidy(value: float) -> float:
    """12 significant digits: linspace's 0.30000000000000004 becomes the 0.3 a user wrote."""
    return float(f"{value:.12g}")


def _load_axes(top: _Table, mode: str) -> tuple[Axis, ...]:
    raw = top.data.get("axes")
    if raw is None:
        raise top.error("axes", "is required: add at least one [[axes]] table with key and values | range | logspace")
    if not isinstance(raw, list) or not raw:
        raise top.error("axes", "must be a non-empty array of tables ([[axes]])")
    axes = []
    seen: set[str] = set()
    for k, item in enumerate(raw):
        table = _Table(top.source, f"axes[{k}]", item, ("key", "values", "range", "logspace"))
        key = table.string("key", required=True)
        assert key is not None
        if key == "seed":
            raise table.error("key", "the sweep sets each run's seed: use seed = S (the sweep's) and seeds = K")
        if key in seen:
            raise table.error("key", f"'{key}' is already an axis")
        seen.add(key)
        given = [name for name in ("values", "range", "logspace") if table.has(name)]
        if len(given) != 1:
            raise table.error_at(table.path, "needs exactly one of values, range, logspace"
                                 + (f" (got {', '.join(given)})" if given else ""))
        kind = given[0]
        spec = {"key": key, kind: table.data[kind]}
        if kind == "values":
            values = table.data["values"]
            if not isinstance(values, list) or not values:
                raise table.error("values", "must be a non-empty list")
            axes.append(Axis(key=key, values=tuple(values), spec=spec))
            continue
        allowed = ("start", "stop", "num", "step") if kind == "range" else ("start", "stop", "num")
        sub = table.table(kind, allowed)
        start = sub.number("start", required=True)
        stop = sub.number("stop", required=True)
        assert start is not None and stop is not None
        integer = kind == "range" and all(isinstance(sub.data.get(n), int) and not isinstance(sub.data.get(n), bool)
                                          for n in ("start", "stop") + (("step",) if sub.has("step") else ()))
        if kind == "logspace" and not (start > 0 and stop > 0):
            raise sub.error("start" if not start > 0 else "stop", "must be > 0 (logspace start and stop are the "
                                                                  "values themselves, not exponents)")
        if mode == "random":
            for name in ("num", "step"):
                if sub.has(name):
                    raise sub.error(name, "is for grid and zip modes; random mode draws uniformly in [start, stop]")
            if not stop >= start:
                raise sub.error("stop", f"must be >= start ({start:g}), got {stop:g}")
            axes.append(Axis(key=key, values=None, spec=spec, kind=kind, start=start, stop=stop, integer=integer))
            continue
        if sub.has("num") == sub.has("step"):
            raise sub.error_at(sub.path, "needs num (evenly spaced, both ends included)" +
                               (" or step" if kind == "range" else ""))
        if sub.has("num"):
            num = sub.integer("num", minimum=1)
            assert num is not None
            if num > MAX_RUNS:
                raise sub.error("num", f"must be <= {MAX_RUNS}, got {num}")
            if kind == "range":
                points = np.linspace(start, stop, num)
            else:
                points = np.geomspace(start, stop, num)
            if integer and np.allclose(points, np.round(points), rtol=0, atol=1e-9):
                values = tuple(round(v) for v in points)
            else:
                values = tuple(_tidy(float(v)) for v in points)
        else:
            step = sub.number("step", minimum=0.0, strict_min=True)
            assert step is not None
            count = math.floor((stop - start) / step + 1e-9) + 1
            if count < 1:
                raise sub.error("stop", f"must be >= start ({start:g}) with a positive step, got {stop:g}")
            if count > MAX_RUNS:
                raise sub.error("step", f"gives {count} values; at most {MAX_RUNS}")
            values = tuple(round(start + i * step) if integer else _tidy(start + i * step)
                           for i in range(count))
        axes.append(Axis(key=key, values=values, spec=spec, kind=kind, start=start, stop=stop, integer=integer))
    if mode == "zip":
        lengths = {len(axis.values or ()) for axis in axes}
        if len(lengths) > 1:
            first = len(axes[0].values or ())
            bad = next(k for k, axis in enumerate(axes) if len(axis.values or ()) != first)
            raise top.error_at(f"axes[{bad}]", f"has {len(axes[bad].values or ())} values, but axes[0] has {first}: "
                                               f"mode = 'zip' pairs the axes' values one to one")
    return tuple(axes)


def _seed_of(sequence: np.random.SeedSequence) -> int:
    return int(sequence.generate_state(1, np.uint64)[0] >> np.uint64(64 - SEED_BITS))


def _world_hash(data: dict[str, Any]) -> str:
    """A stable digest of a resolved world's data (key order and float spelling do not matter)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _resolve(top: _Table, world_data: dict[str, Any], world_path: str, seed: int, seeds: int, mode: str,
             samples: int | None, axes: tuple[Axis, ...], fixed: dict[str, Any]) -> tuple[Run, ...]:
    """Every run in order (point-major, replicate-minor), each world validated: seeds from SeedSequence(seed).

    grid and zip: replicate r has the same seed at every point (common random numbers: two points differ by
    their parameters, not by their draws); random: every run is a new world with a seed of its own.
    """
    sample_sequence, seed_sequence = np.random.SeedSequence(seed).spawn(2)
    if mode == "grid":
        total_points = math.prod(len(axis.values or ()) for axis in axes)
        if total_points * seeds > MAX_RUNS:
            raise top.error("axes", f"the grid has {total_points * seeds} runs; at most {MAX_RUNS}")
        points: Iterable[tuple[Any, ...]] = itertools.product(*(axis.values or () for axis in axes))
    elif mode == "zip":
        points = zip(*(axis.values or () for axis in axes), strict=False)
    else:
        assert samples is not None
        if samples * seeds > MAX_RUNS:
            raise top.error("samples", f"samples x seeds = {samples * seeds} runs; at most {MAX_RUNS}")
        rng = np.random.Generator(np.random.PCG64(sample_sequence))
        points = [tuple(axis.draw(rng) for axis in axes) for _ in range(samples)]
    points = list(points)
    if mode == "random":
        run_seeds = [_seed_of(s) for s in seed_sequence.spawn(len(points) * seeds)]
    else:
        replicate_seeds = [_seed_of(s) for s in seed_sequence.spawn(seeds)]
        run_seeds = replicate_seeds * len(points)
    runs = []
    for p, point in enumerate(points):
        values = {axis.key: value for axis, value in zip(axes, point, strict=False)}
        for r in range(seeds):
            index = p * seeds + r
            overrides = {**fixed, **values, "seed": run_seeds[index]}
            run_label = Run(index, p, r, values, run_seeds[index], overrides, "").describe()
            try:
                data = apply_overrides(world_data, overrides, source=world_path)
                from_dict(data, source=world_path)
            except ConfigError as exc:
                raise ConfigError(f"{top.source}: run {index} ({run_label}): {exc}") from None
            runs.append(Run(index=index, point=p, replicate=r, values=values, seed=run_seeds[index],
                            overrides=overrides, world_hash=_world_hash(data)))
    return tuple(runs)


# --------------------------------------------------------------------------- one run (on a worker)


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

    `task` is plain data (it travels to a worker): `index`, `world_text`, `source`, `overrides`, `logs`. The row
    has the summary's scalars, per-step wall times, per-step CPU times of the thread that runs the task (after
    its first CPU_SKIP steps: on a shared machine, or beside a worker's event loop, wall time also measures
    the neighbours), a non-finite flag, the task's wall time, status and error; with `logs` also the
    recorder's arrays and the world as data.
    """
    started = time.perf_counter()
    from .config import loads
    from .simulation import Simulation

    row: dict[str, Any] = {"index": task["index"], "summary": {}, "status": "ok", "error": "", "nonfinite": False}
    step_times: list[float] = []
    cpu_times: list[float] = []
    try:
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
            from .logs import world_dict

            row["arrays"] = result.recorder.arrays()
            row["world"] = world_dict(world)
            row["full_summary"] = summary
    except _NonFinite as exc:
        row.update(nonfinite=True, status="failed", error=str(exc))
    except Exception as exc:
        stop = _signal_behind(exc)
        if stop is not None:  # a signal that a library wrapped in its own error: the sweep stops, no failed row
            raise stop from None
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        row.update(status="failed", error=f"{type(exc).__name__}: {message}" if message else type(exc).__name__)
    row["step_time_median"] = round(statistics.median(step_times), 9) if step_times else None
    row["step_time_max"] = round(max(step_times), 9) if step_times else None
    cpu_times = cpu_times[CPU_SKIP:] if len(cpu_times) > 2 * CPU_SKIP else cpu_times
    row["step_cpu_median"] = round(statistics.median(cpu_times), 9) if cpu_times else None
    row["step_cpu_max"] = round(max(cpu_times), 9) if cpu_times else None
    row["wall_time"] = round(time.perf_counter() - started, 6)
    return row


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
             overrides: Mapping[str, Any] | None = None) -> str:
    """Run once in each worker before the first task: import the simulator, load its compiled kernels by
    stepping the sweep's own world a few times and a crowded built-in one (the safety filter's pass), and
    report robotsim's version.

    Without it the first run on every worker would carry the imports and the kernels' loading (0.1 s from
    numba's cache, seconds when it compiles) in its wall time and in its slowest step, which the safety
    campaign reads as a stall. A problem here is left for the real run to report as a failed row.
    """
    from . import __version__
    from .config import loads
    from .simulation import Simulation

    texts: list[tuple[str, str, Mapping[str, Any] | None]] = [(CROWDED_WARM_UP, "<warm-up: crowded>", None)]
    if world_text is not None:
        texts.insert(0, (world_text, source, overrides))
    for text, name, changes in texts:
        try:
            world = loads(text, source=name, overrides=changes)
            Simulation(world).run(WARM_UP_STEPS * world.sim.control_dt)  # steps, recorder and summary
        except Exception:
            pass
    return __version__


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


# --------------------------------------------------------------------------- the results table


def _cell(value: Any) -> str:
    """A CSV cell: empty for None, repr-exact floats, JSON for tables and lists."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, separators=(", ", ": "))
    return str(value)


class RunTable:
    """runs.csv: rows appended (and flushed) as runs end; rewritten sorted by run index when the sweep stops.

    A run whose summary has a name the header lacks rewrites the file with the wider header (atomically), so the
    file on disk is always a valid table; a sweep killed hard loses only a half-written last line.
    """

    def __init__(self, path: Path, axis_keys: Sequence[str], rows: Mapping[int, dict[str, str]] | None = None) -> None:
        self.path = path
        self.axis_keys = list(axis_keys)
        self.rows: dict[int, dict[str, str]] = dict(rows or {})
        self.summary_keys: list[str] = []
        for index in sorted(self.rows):
            self._learn(self.rows[index])
        self._handle: TextIO | None = None
        self._rewrite(sorted_rows=True)

    def _head(self) -> list[str]:
        return [*FIXED_HEAD, *self.axis_keys, "seed"]

    @property
    def columns(self) -> list[str]:
        return [*self._head(), *self.summary_keys, *FIXED_TAIL]

    def _learn(self, row: Mapping[str, str]) -> bool:
        known = set(self._head()) | set(FIXED_TAIL) | set(self.summary_keys)
        new = [key for key in row if key not in known]
        self.summary_keys.extend(new)
        return bool(new)

    def _line(self, row: Mapping[str, str]) -> str:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow([row.get(column, "") for column in self.columns])
        return buffer.getvalue()

    def _rewrite(self, *, sorted_rows: bool) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None
        order = sorted(self.rows) if sorted_rows else list(self.rows)
        if sorted_rows:  # canonical column order: first appearance in run order (the same for any worker count)
            self.summary_keys = []
            for index in order:
                self._learn(self.rows[index])
        text = self._line({c: c for c in self.columns}) + "".join(self._line(self.rows[i]) for i in order)
        _write_text_atomic(self.path, text)
        self._handle = open(self.path, "a", encoding="utf-8", newline="")

    def append(self, index: int, row: dict[str, str]) -> None:
        """Add a finished run: one line written and flushed (or the whole file, if its header must widen)."""
        self.rows[index] = row
        if self._learn(row):
            self._rewrite(sorted_rows=False)
            return
        assert self._handle is not None
        self._handle.write(self._line(row))
        self._handle.flush()

    def close(self) -> None:
        """Rewrite the table sorted by run index and close it."""
        self._rewrite(sorted_rows=True)
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def _write_text_atomic(path: Path, text: str) -> None:
    """Write to a temporary file beside `path`, then rename: never half a file under the real name."""
    from .fileio import write_atomic

    write_atomic(path, lambda out: out.write(text.encode("utf-8")))


def read_runs(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a runs.csv (strings; a half-written last line from a killed sweep is skipped)."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            return []
        return [dict(zip(header, cells, strict=False)) for cells in reader if len(cells) == len(header)]


# --------------------------------------------------------------------------- progress


class SweepProgress:
    """Runs done / total, failures, elapsed and ETA: a redrawn bar on a terminal, a plain line now and then
    (every 10 % or 30 s) in pipes and CI."""

    def __init__(self, total: int, already: int = 0, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled = enabled
        self.total = total
        self.already = already  # resumed runs: not counted in the rate
        self.started = time.monotonic()
        self._last_line = -math.inf
        self._last_decile = -1
        self._last_done = -1
        self.ready = self.started  # when the engine could take runs: the ETA's rate counts from here

    def mark_ready(self) -> None:
        self.ready = time.monotonic()

    def update(self, done: int, failed: int, *, final: bool = False) -> None:
        if not self.enabled or self.total <= 0:
            return
        now = time.monotonic()
        elapsed = now - self.started
        fresh = done - self.already
        remaining = self.total - done
        eta = (now - self.ready) / fresh * remaining if fresh > 0 else None
        text = (f"{done}/{self.total} runs, {failed} failed, {format_duration(elapsed)} elapsed"
                + (f", ETA {format_duration(eta)}" if eta is not None and remaining else ""))
        if self.tty:
            width = 30
            filled = width * done // self.total
            self.stream.write(f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {text}\033[K")
            if final:
                self.stream.write("\n")
            self.stream.flush()
            return
        decile = 10 * done // self.total
        if final and done == self._last_done:
            return
        if final or decile != self._last_decile or now - self._last_line >= 30:
            self._last_decile = decile
            self._last_done = done
            self._last_line = now
            print(f"sweep: {text}", file=self.stream, flush=True)


# --------------------------------------------------------------------------- the engine


@dataclass
class SweepOutcome:
    """What a sweep did: counts, the files, the engine it ran on and how it ended."""

    total: int
    ok: int = 0
    failed: int = 0
    resumed: int = 0
    status: str = "running"  # complete | interrupted
    exit_status: int = 0
    runs_csv: Path | None = None
    sweep_json: Path | None = None
    engine: dict[str, Any] = field(default_factory=dict)
    startup_seconds: float = 0.0  # starting or connecting to the cluster and warming up its workers
    run_seconds: float = 0.0  # from the engine being ready to the last result
    task_seconds: float = 0.0  # the sum of the runs' own wall times (measured in the tasks)


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in ("robotsim", "numpy", "scipy", "pymunk", "networkx", "dask", "distributed"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _machine() -> dict[str, Any]:
    return {"host": platform.node(), "platform": platform.platform(), "processor": platform.processor(),
            "cores": os.cpu_count()}


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _row_cells(run: Run, result: Mapping[str, Any]) -> dict[str, str]:
    cells = {"run": str(run.index), **{key: _cell(value) for key, value in run.values.items()}, "seed": str(run.seed)}
    for key, value in result.get("summary", {}).items():
        # an axis column keeps the value as swept (a whole `robots` table, say); a summary name that is also
        # an axis key (the summary's own `robots`, a count) goes under `summary.NAME` instead of replacing it
        cells[f"summary.{key}" if key in run.values else key] = _cell(value)
    for key in FIXED_TAIL:
        if key == "world_hash":
            cells[key] = run.world_hash
        elif key in result:
            cells[key] = _cell(result[key])
    return cells


def default_workers() -> int:
    """Worker processes for a local cluster: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _free_port(port: int) -> bool:
    import socket

    with socket.socket() as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


# What a LocalCluster of ours changes in Dask's defaults. A worker runs one long, CPU-bound task at a time,
# and on a small machine its cores are the sweep's: the worker's statistical profiler (a thread sampling
# every stack every 10 ms), its system monitor (psutil every 0.5 s), the event loops' 20 ms ticks, the
# nannies' memory checks every 0.1 s and the scheduler's work stealing (moot when each worker holds one
# task) took 6 % of each worker's task CPU and about 4 % of a core in this process (measured: the
# workers' other threads' CPU against the task thread's, docs/sweep.md). Only keys still at Dask's own
# default are changed: a value a user set (Dask's config files, DASK_* variables, dask.config.set) wins.
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
}


def quiet_cluster_config() -> dict[str, Any]:
    """The QUIET_CLUSTER settings whose key the user's Dask configuration leaves alone."""
    import dask
    import distributed  # noqa: F401  (its defaults join dask.config.defaults on import)

    defaults = dask.config.merge(*dask.config.defaults)
    users = dask.config.collect()  # the config files and DASK_* variables alone, without the defaults
    missing = object()

    def chosen(key: str) -> bool:  # set by the user: in their files or variables, or changed at run time
        return (dask.config.get(key, missing, config=users) is not missing
                or dask.config.get(key, missing) != dask.config.get(key, missing, config=defaults))

    return {key: value for key, value in QUIET_CLUSTER.items() if not chosen(key)}


class _Engine:
    """Where runs execute: `serial` (this process), a LocalCluster we own, or an existing scheduler."""

    def __init__(self, *, serial: bool, workers: int | None, scheduler: str | None, retries: int,
                 dashboard: bool, info: Callable[[str], None], warm_up: tuple[Any, ...] = ()) -> None:
        self.serial = serial
        self.client: Any = None
        self.cluster: Any = None
        self.describe: dict[str, Any] = {"engine": "serial"} if serial else {}
        if serial:
            _warm_up(*warm_up)
            return
        import logging

        import dask
        from distributed import Client, LocalCluster

        # a lost worker's task is retried on another worker this many times, then reported KilledWorker
        # Each worker holds only the task it runs (saturation 1.0; the default 1.1 queues a second one on a
        # one-thread worker), so a worker that dies takes the blame only for the run that killed it.
        dask.config.set({"distributed.scheduler.allowed-failures": retries,
                         "distributed.scheduler.worker-saturation": 1.0})
        from .errors import UsageError

        if scheduler:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise UsageError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__}: "
                                 f"{str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None
            self.describe = {"engine": "dask", "scheduler": scheduler}
        else:
            count = workers or default_workers()
            has_bokeh = _has_bokeh()
            show = dashboard and has_bokeh
            # the scheduler's HTTP server (health, metrics; the dashboard when shown) always listens: on
            # 127.0.0.1, at 8787 for a shown dashboard when that is free, else on any free port
            address = "127.0.0.1:8787" if show and _free_port(8787) else "127.0.0.1:0"
            # Ctrl-C on a terminal reaches the whole process group: the workers must leave it to us (we cancel
            # and close them in order). A child started while SIGINT is ignored keeps ignoring it; the
            # plugin does the same for workers the nanny restarts later.
            main_thread = __import__("threading").current_thread() is __import__("threading").main_thread()
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
            try:
                # the nannies keep the config they start with (a restarted worker gets it too)
                with dask.config.set(quiet_cluster_config()):
                    self.cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                                host="127.0.0.1", dashboard_address=address,
                                                scheduler_kwargs={"dashboard": show}, silence_logs=logging.ERROR)
            finally:
                if main_thread:
                    signal.signal(signal.SIGINT, previous)
            self.client = Client(self.cluster)
            from .sweep_worker import IgnoreInterrupts

            self.client.register_plugin(IgnoreInterrupts(), name="robotsim-ignore-interrupts")
            self.describe = {"engine": "dask LocalCluster", "scheduler": self.cluster.scheduler_address,
                             "workers": count}
            if dashboard and not has_bokeh:
                info("dashboard: not available (the Dask dashboard needs bokeh: pip install \"bokeh>=3.1\")")
                dashboard = False
        if dashboard:
            try:
                link = self.client.dashboard_link
            except Exception:
                link = None
            if link:
                self.describe["dashboard"] = link
                info(f"dashboard: {link}")
        versions = self.client.run(_warm_up, *warm_up)
        from . import __version__

        wrong = {worker: v for worker, v in versions.items() if v != __version__}
        if wrong:
            worker, version = next(iter(wrong.items()))
            self.close()
            raise UsageError(f"worker {worker} runs robotsim {version}, this machine {__version__}: "
                             f"install the same version on every worker")
        self.describe.setdefault("workers", len(versions))

    def close(self) -> None:
        if self.client is not None:
            try:
                self.client.close(timeout=10)
            except Exception:
                pass
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=20)
            except Exception:
                pass
        self.client = self.cluster = None


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def _resumable_rows(path: Path, sweep: Sweep) -> dict[int, dict[str, str]]:
    """Rows of an earlier runs.csv that this sweep can keep: status ok, matched by world hash."""
    from .errors import UsageError

    by_hash: dict[str, list[Run]] = {}
    for run in sweep.runs:
        by_hash.setdefault(run.world_hash, []).append(run)
    try:
        rows = read_runs(path)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(f"{path}: cannot read it to resume: {exc}") from None
    foreign = [row for row in rows if row.get("world_hash") not in by_hash]
    if foreign:
        raise UsageError(f"{path}: {len(foreign)} rows are runs of another sweep (was the sweep file or its world "
                         f"changed?); resume needs the same sweep, or use another -o")
    kept: dict[int, dict[str, str]] = {}
    for row in rows:
        if row.get("status") != "ok":
            continue  # failed runs are tried again
        for run in by_hash[row["world_hash"]]:
            if run.index not in kept:
                cells = dict(row)
                cells.update({"run": str(run.index), "seed": str(run.seed),
                              **{key: _cell(value) for key, value in run.values.items()}})
                kept[run.index] = cells
    return kept


_SIGNALS: dict[str, Any] = {"defer": False, "pending": None}


def _install_signal_handlers() -> dict[int, Any]:
    """SIGINT and SIGTERM raise SweepInterrupted in the main thread, or wait until a deferred section ends."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum: int, _frame: Any) -> None:
        if _SIGNALS["defer"]:
            _SIGNALS["pending"] = signum
            return
        raise SweepInterrupted(signum)

    _SIGNALS.update(defer=False, pending=None)
    previous: dict[int, Any] = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        previous[signum] = signal.signal(signum, handler)
    return previous


class _Deferred:
    """Hold SIGINT / SIGTERM while a cluster starts or a row is written; raise once the section ends."""

    def __enter__(self) -> None:
        _SIGNALS["defer"] = True

    def __exit__(self, *exc: object) -> None:
        _SIGNALS["defer"] = False
        signum = _SIGNALS["pending"]
        if signum is not None and exc[0] is None:
            _SIGNALS["pending"] = None
            raise SweepInterrupted(signum)


def _restore_signals(previous: Mapping[int, Any], *, ignore: bool = False) -> None:
    for signum, old in previous.items():
        signal.signal(signum, signal.SIG_IGN if ignore else old)


def run_sweep(sweep: Sweep, out_dir: str | os.PathLike, *, workers: int | None = None, scheduler: str | None = None,
              serial: bool = False, resume: bool = False, force: bool = False, logs: bool = False,
              retries: int = 2, dashboard: bool = True, progress: bool = True,
              runner: Callable[[Mapping[str, Any]], dict[str, Any]] = run_task,
              info: Callable[[str], None] | None = None) -> SweepOutcome:
    """Run every run of `sweep` not already done in `out_dir`; write runs.csv and sweep.json there.

    `scheduler` (or DASK_SCHEDULER_ADDRESS) uses an existing Dask cluster; otherwise a LocalCluster of
    `workers` processes (default: the cores) is started and closed; `serial` runs in this process.
    SIGINT / SIGTERM cancel what is in flight, leave both files consistent and raise SweepInterrupted.
    """
    from .errors import UsageError

    say = info or (lambda message: print(message, file=sys.stderr))
    out = Path(out_dir)
    runs_path, json_path = out / "runs.csv", out / "sweep.json"
    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {out}: is a file, not a directory")
    if runs_path.exists() and not (resume or force):
        raise UsageError(f"-o {out}: {runs_path.name} exists; --resume continues that sweep, --force starts over")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        raise UsageError(f"-o {out}: directory {probe} is not writable")
    kept = _resumable_rows(runs_path, sweep) if resume and runs_path.exists() else {}
    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    outcome = SweepOutcome(total=len(sweep.runs), resumed=len(kept), ok=len(kept), runs_csv=runs_path,
                           sweep_json=json_path)
    pending = [run for run in sweep.runs if run.index not in kept]
    meta: dict[str, Any] = {"sweep": sweep.describe(), "versions": _versions(), "machine": _machine(),
                            "start": _now(), "end": None, "status": "running", "resumed": len(kept)}
    previous = _install_signal_handlers()
    engine: _Engine | None = None
    table: RunTable | None = None
    bar = SweepProgress(len(sweep.runs), already=len(kept), enabled=progress)
    try:
        if pending:  # before any file: a cluster that cannot start or be reached leaves nothing behind
            clock = time.perf_counter()
            with _Deferred():  # a half-started cluster could leave worker processes behind
                engine = _Engine(serial=serial, workers=workers, scheduler=scheduler, retries=retries,
                                 dashboard=dashboard, info=say,
                                 warm_up=(sweep.world_text, sweep.world_path, pending[0].overrides))
            meta["engine"] = outcome.engine = engine.describe
        out.mkdir(parents=True, exist_ok=True)
        table = RunTable(runs_path, sweep.axis_keys, kept)
        _write_json(json_path, meta)
        if logs:
            (out / "logs").mkdir(exist_ok=True)
        bar.update(outcome.ok + outcome.failed, outcome.failed)
        if engine is not None:
            bar.mark_ready()
            ready = time.perf_counter()
            outcome.startup_seconds = ready - clock
            for run, result in _execute(engine, sweep, pending, runner, logs):
                with _Deferred():  # a row is written whole, with its log
                    if logs and "arrays" in result:
                        _save_log(out / "logs" / f"run-{run.index:05d}.npz", result)
                    table.append(run.index, _row_cells(run, result))
                outcome.run_seconds = time.perf_counter() - ready
                outcome.task_seconds += result.get("wall_time") or 0.0
                if result.get("status") == "ok":
                    outcome.ok += 1
                else:
                    outcome.failed += 1
                bar.update(outcome.ok + outcome.failed, outcome.failed)
        outcome.status = "complete"
        bar.update(outcome.ok + outcome.failed, outcome.failed, final=True)
    except SweepInterrupted as stop:
        outcome.status = "interrupted"
        outcome.exit_status = stop.exit_status
        if bar.tty and progress:
            bar.stream.write("\n")
    except BaseException:
        outcome.status = "aborted"  # sweep.json says so; the runs recorded so far stay in runs.csv
        raise
    finally:
        _restore_signals(previous, ignore=True)  # a second Ctrl-C must not leave the files half-closed
        try:
            if engine is not None:
                engine.close()
            if table is not None:
                table.close()
                meta.update(end=_now(), status=outcome.status, ok=outcome.ok, failed=outcome.failed,
                            total=outcome.total)
                _write_json(json_path, meta)
        finally:
            _restore_signals(previous)
    return outcome


def _execute(engine: _Engine, sweep: Sweep, pending: Sequence[Run], runner: Callable[[Mapping[str, Any]], dict],
             logs: bool) -> Iterable[tuple[Run, dict[str, Any]]]:
    """Yield (run, result row) as runs finish, in completion order."""
    def task(run: Run) -> dict[str, Any]:
        return {"index": run.index, "world_text": sweep.world_text, "source": sweep.world_path,
                "overrides": run.overrides, "logs": logs}

    if engine.serial:
        for run in pending:
            yield run, runner(task(run))
        return
    from distributed import as_completed

    client = engine.client
    futures = {}
    try:
        for run in pending:
            future = client.submit(runner, task(run), key=f"robotsim-run-{run.index}-{run.world_hash}", pure=False)
            futures[future.key] = (future, run)
        for future in as_completed([f for f, _ in futures.values()]):
            _, run = futures.pop(future.key)
            try:  # waits again if the result was lost with its worker and is being recomputed
                result = future.result()
            except Exception as exc:
                result = _lost(exc)
            future.release()
            yield run, result
    finally:
        if futures:  # interrupted: stop what is queued or in flight
            try:
                client.cancel([f for f, _ in futures.values()], force=True)
            except Exception:
                pass


def _lost(exc: BaseException) -> dict[str, Any]:
    """The row of a task Dask gave up on: its worker died more often than allowed-failures, or it raised."""
    name = type(exc).__name__
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if name == "KilledWorker":
        text = "its worker died each time it was tried (a crash or out of memory)"
    return {"summary": {}, "status": "failed", "error": f"{name}: {text}" if text else name, "nonfinite": False,
            "step_time_median": None, "step_time_max": None, "step_cpu_median": None, "step_cpu_max": None,
            "wall_time": None}


def _save_log(path: Path, result: Mapping[str, Any]) -> None:
    from . import logs

    logs.save(path, result["arrays"], result["world"], result["full_summary"])


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    text = json.dumps(data, indent=2, default=str) + "\n"
    _write_text_atomic(path, text)
