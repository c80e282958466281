"""`run_sweep`: a sweep's runs sent to its engine, each finished run written as it ends, signals handled."""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import signal
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from ..interrupts import quiet_unraisable
from ..progress import format_duration, terminal_columns
from .engine import _Engine, _execute
from .spec import Run, Sweep
from .table import FIXED_TAIL, RunTable, _cell, _write_text_atomic, read_runs
from .task import SweepInterrupted, run_task

__all__ = ["SweepOutcome", "SweepProgress", "run_sweep"]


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
        if self.tty:  # one row at any width: the bar shortens, then goes; the words are cut last
            room = terminal_columns(self.stream) - 1 - len("sweep  ") - len(text) - 2
            width = min(30, room)
            filled = width * done // self.total if width >= 10 else 0
            bar = f"[{'#' * filled}{'.' * (width - filled)}] " if width >= 10 else ""
            line = f"sweep {bar}{text}"[:max(terminal_columns(self.stream) - 1, 1)]
            self.stream.write(f"\r{line}\033[K")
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
    tasks: int = 0  # the Dask tasks the runs went in (short runs travel in chunks; 0 when serial)
    workers_ran: dict[str, int] = field(default_factory=dict)  # Dask worker address -> runs it ran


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


def _resumable_rows(path: Path, sweep: Sweep) -> dict[int, dict[str, str]]:
    """Rows of an earlier runs.csv that this sweep can keep: status ok, matched by world hash."""
    from ..errors import UsageError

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


# `seen`: the signal that arrived, kept in case its exception was lost (raised in a finalizer or a C callback,
# where Python can only print it: numba's first compile runs such callbacks); no row is written after it
_SIGNALS: dict[str, Any] = {"defer": False, "pending": None, "seen": None}


def _install_signal_handlers() -> dict[int, Any]:
    """SIGINT, SIGTERM and SIGHUP raise SweepInterrupted in the main thread, or wait until a deferred section ends
    (a SIGHUP ignored when the sweep starts, under `nohup`, stays ignored)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum: int, _frame: Any) -> None:
        _SIGNALS["seen"] = signum
        if _SIGNALS["defer"]:
            _SIGNALS["pending"] = signum
            return
        raise SweepInterrupted(signum)

    _SIGNALS.update(defer=False, pending=None, seen=None, hook=sys.unraisablehook)
    sys.unraisablehook = quiet_unraisable(sys.unraisablehook, (SweepInterrupted,))
    previous: dict[int, Any] = {}
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if signum == signal.SIGHUP and signal.getsignal(signum) == signal.SIG_IGN:
            continue
        previous[signum] = signal.signal(signum, handler)
    return previous


class _Deferred:
    """Hold SIGINT / SIGTERM / SIGHUP while a cluster starts or a row is written; raise once the section ends."""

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
    if previous and not ignore and _SIGNALS.get("hook") is not None:
        sys.unraisablehook = _SIGNALS.pop("hook")


def run_sweep(sweep: Sweep, out_dir: str | os.PathLike, *, workers: int | None = None, scheduler: str | None = None,
              serial: bool = False, resume: bool = False, force: bool = False, logs: bool = False,
              retries: int = 2, dashboard: bool | None = None, progress: bool = True,
              runner: Callable[[Mapping[str, Any]], dict[str, Any]] = run_task,
              info: Callable[[str], None] | None = None) -> SweepOutcome:
    """Run every run of `sweep` not already done in `out_dir`; write runs.csv and sweep.json there.

    `scheduler` (or DASK_SCHEDULER_ADDRESS) uses an existing Dask cluster; otherwise a LocalCluster of
    `workers` processes (default: the cores) is started and closed; `serial` runs in this process.
    `dashboard`: None shows Dask's dashboard when bokeh is installed, True asks for it (saying so when bokeh is
    missing), False never starts it.
    SIGINT / SIGTERM / SIGHUP cancel what is in flight, leave both files consistent and raise SweepInterrupted.
    """
    say = info or (lambda message: print(message, file=sys.stderr))
    out = Path(out_dir)
    runs_path, json_path = out / "runs.csv", out / "sweep.json"
    _check_output(out, runs_path, resume=resume, force=force)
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
    ran: dict[str, int] = {}  # worker address -> runs it ran
    try:
        if pending:  # before any file: a cluster that cannot start or be reached leaves nothing behind
            clock = time.perf_counter()
            with _Deferred():  # a half-started cluster could leave worker processes behind
                engine = _Engine(serial=serial, workers=workers, scheduler=scheduler, retries=retries,
                                 dashboard=dashboard, info=say,
                                 warm_up=(sweep.world_text, sweep.world_path, pending[0].overrides,
                                          [module.as_task() for module in sweep.modules]))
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
            sent: list[int] = []
            finished = _execute(engine, sweep, pending, runner, logs, tasks_sent=sent)
            _record_runs(finished, out / "logs" if logs else None, table, outcome, bar, ran, ready)
            outcome.tasks = sum(sent)
        outcome.status = "complete"
        bar.update(outcome.ok + outcome.failed, outcome.failed, final=True)
    except SweepInterrupted as stop:
        outcome.status = "interrupted"
        outcome.exit_status = stop.exit_status
        if bar.tty and progress:
            bar.stream.write("\n")
    except BrokenPipeError:  # stderr (the progress, the last line) was closed: stopped from outside, resumable
        outcome.status = "interrupted"
        raise
    except BaseException:
        outcome.status = "aborted"  # sweep.json says so; the runs recorded so far stay in runs.csv
        raise
    finally:
        _restore_signals(previous, ignore=True)  # a second Ctrl-C must not leave the files half-closed
        try:
            _close(engine, table, json_path, meta, outcome, ran)
        finally:
            _restore_signals(previous)
    return outcome


def _check_output(out: Path, runs_path: Path, *, resume: bool, force: bool) -> None:
    """Refuse, before anything runs or is written, an output that is a file, a finished sweep's folder without
    --resume or --force, or a folder that cannot be written (one UsageError line naming it)."""
    from ..errors import UsageError

    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {out}: is a file, not a directory")
    if runs_path.exists() and not (resume or force):
        raise UsageError(f"-o {out}: {runs_path.name} exists; --resume continues that sweep, --force starts over")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        raise UsageError(f"-o {out}: directory {probe} is not writable")


def _record_runs(finished: Iterable[tuple[Run, dict[str, Any]]], log_dir: Path | None, table: RunTable,
                 outcome: SweepOutcome, bar: SweepProgress, ran: dict[str, int], ready: float) -> None:
    """Write each finished run's row (and, with `log_dir`, its log) as it ends, counting it in `outcome`, the
    progress bar and `ran` (worker address -> runs). A signal seen on the way stops it with SweepInterrupted."""
    for run, result in finished:
        if _SIGNALS["seen"] is not None:  # its exception was lost on the way: this row may be its casualty
            raise SweepInterrupted(_SIGNALS["seen"])
        with _Deferred():  # a row is written whole, with its log
            if log_dir is not None and "arrays" in result:
                _save_log(log_dir / f"run-{run.index:05d}.npz", result)
            table.append(run.index, _row_cells(run, result))
        outcome.run_seconds = time.perf_counter() - ready
        outcome.task_seconds += result.get("wall_time") or 0.0
        if result.get("worker"):
            ran[result["worker"]] = ran.get(result["worker"], 0) + 1
        if result.get("status") == "ok":
            outcome.ok += 1
        else:
            outcome.failed += 1
        bar.update(outcome.ok + outcome.failed, outcome.failed)


def _close(engine: _Engine | None, table: RunTable | None, json_path: Path, meta: dict[str, Any],
           outcome: SweepOutcome, ran: dict[str, int]) -> None:
    """Close the engine and runs.csv, then write sweep.json's end, status and counts (only once runs.csv was
    opened: a sweep stopped before that leaves no files)."""
    if engine is not None:
        engine.close()
    if table is None:
        return
    table.close()
    meta.update(end=_now(), status=outcome.status, ok=outcome.ok, failed=outcome.failed,
                total=outcome.total, tasks=outcome.tasks)
    if engine is not None and not engine.serial:
        # the workers that ran this sweep's runs (a cluster may grow, shrink or lose workers
        # mid-sweep): address -> runs; `engine.workers` is how many there were at the start
        outcome.workers_ran = dict(sorted(ran.items()))
        meta["workers_ran"] = outcome.workers_ran
    _write_json(json_path, meta)


def _save_log(path: Path, result: Mapping[str, Any]) -> None:
    from .. import logs

    logs.save(path, result["arrays"], result["world"], result["full_summary"])


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    text = json.dumps(data, indent=2, default=str) + "\n"
    _write_text_atomic(path, text)
