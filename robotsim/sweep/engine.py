"""Where a sweep's runs execute: this process, a LocalCluster the sweep starts, or an existing Dask cluster."""

from __future__ import annotations

import math
import signal
import statistics
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from .spec import Run, Sweep
from .task import _warm_up, error_line, failed_row, heap_trim, run_chunk

__all__ = ["QUIET_CLUSTER", "default_workers", "quiet_cluster_config"]


def default_workers() -> int:
    """Worker processes for a local cluster: the cores this process may use."""
    from ..precompile import usable_cores

    return usable_cores()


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
# Dask's nannies also start every worker with MALLOC_TRIM_THRESHOLD_=65536 (its pre-spawn environment, so
# that workers holding data hand freed memory back at once), and set it in this process's os.environ too.
# For a simulation that is the churn robotsim.heap exists to stop (and, being in the environment, it reads
# as the user's own choice, so the heap is left alone): a step's freed arrays go back to the system and are
# faulted in anew at the next step. swarm_1000 for 10 s: 680,000 page faults against 29,000, a third more
# wall time. None drops it (Dask's way to unset a pre-spawn variable); a user's own variable still reaches
# the workers, whose environment is this process's.
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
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
                 dashboard: bool | None, info: Callable[[str], None], warm_up: tuple[Any, ...] = ()) -> None:
        """`dashboard`: None shows Dask's dashboard when bokeh is installed and says nothing otherwise; True asks
        for it (a missing bokeh is then one line saying how to get it); False never starts it."""
        self.serial = serial
        self.retries = retries
        self.client: Any = None
        self.cluster: Any = None
        self.scratch: str | None = None  # the local cluster's scratch folder, removed at close
        self.describe: dict[str, Any] = {"engine": "serial"} if serial else {}
        if serial:
            _warm_up(*warm_up)
            return
        import dask

        # A cluster we start reports a task whose worker died at once (allowed-failures 0) and the sweep retries
        # it itself (`retries` times, a chunk split into single runs first: _execute); an existing cluster's
        # scheduler retries by its own allowed-failures. Each worker holds only the task it runs (saturation
        # 1.0; the default 1.1 queues a second one on a one-thread worker), so a worker that dies takes the
        # blame only for the task it was running.
        self.retries = 0 if scheduler else retries
        dask.config.set({"distributed.scheduler.worker-saturation": 1.0,
                         **({} if scheduler else {"distributed.scheduler.allowed-failures": 0})})
        if scheduler:
            has_bokeh = self._connect(scheduler)
        else:
            has_bokeh = _has_bokeh()
            self._start_local(workers or default_workers(), dashboard is not False and has_bokeh)
        self._show_dashboard(dashboard, has_bokeh, scheduler, info)
        self._check_workers(warm_up, scheduler, info)

    def _connect(self, scheduler: str) -> bool:
        """Connect to an existing scheduler (a UsageError naming it when it does not answer); whether it has bokeh."""
        from distributed import Client

        from ..errors import UsageError

        try:
            self.client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsageError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None
        self.describe = {"engine": "dask", "scheduler": scheduler}
        return _scheduler_has_bokeh(self.client)

    def _start_local(self, count: int, show: bool) -> None:
        """Start a LocalCluster of `count` one-thread worker processes on 127.0.0.1 and connect to it.

        The workers ignore SIGINT (this process cancels and closes them in order on Ctrl-C), and their scratch
        folders go in a folder of the sweep's own unless the user chose Dask's temporary-directory.
        """
        import logging

        import dask
        from distributed import Client, LocalCluster

        # the scheduler's HTTP server (health, metrics; the dashboard when shown) always listens: on
        # 127.0.0.1, at 8787 for a shown dashboard when that is free, else on any free port
        address = "127.0.0.1:8787" if show and _free_port(8787) else "127.0.0.1:0"
        # Ctrl-C on a terminal reaches the whole process group: the workers must leave it to us (we cancel
        # and close them in order). A child started while SIGINT is ignored keeps ignoring it; the
        # plugin does the same for workers the nanny restarts later.
        main_thread = __import__("threading").current_thread() is __import__("threading").main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
        scratch: dict[str, str] = {}
        if not dask.config.get("temporary-directory", None):
            # the scheduler's, nannies' and workers' scratch folders go in a folder of the sweep's own,
            # removed when the cluster closes (Dask would leave dask-scratch-space in the temporary directory)
            import tempfile

            self.scratch = tempfile.mkdtemp(prefix="robotsim-sweep-")
            scratch = {"local_directory": self.scratch}
        try:
            # the nannies keep the config they start with (a restarted worker gets it too)
            with dask.config.set(quiet_cluster_config()):
                self.cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address=address,
                                            scheduler_kwargs={"dashboard": show, **scratch},
                                            silence_logs=logging.ERROR, **scratch)
        except BaseException:
            self.close()  # the scratch folder too
            raise
        finally:
            if main_thread:
                signal.signal(signal.SIGINT, previous)
        self.client = Client(self.cluster)
        from .worker import IgnoreInterrupts

        self.client.register_plugin(IgnoreInterrupts(), name="robotsim-ignore-interrupts")
        self.describe = {"engine": "dask LocalCluster", "scheduler": self.cluster.scheduler_address,
                         "workers": count}

    def _show_dashboard(self, dashboard: bool | None, has_bokeh: bool, scheduler: str | None,
                        info: Callable[[str], None]) -> None:
        """Say where the dashboard is (and record it in `describe`), or, when asked for without bokeh, why not."""
        if dashboard and not has_bokeh:
            where = "the scheduler at " + scheduler if scheduler else "this machine"
            info(f"dashboard: not available (the Dask dashboard needs bokeh on {where}: pip install \"bokeh>=3.1\")")
        if not has_bokeh or dashboard is False:
            return  # without bokeh its address would serve no dashboard
        try:
            link = self.client.dashboard_link
        except Exception:
            link = None
        if link:
            self.describe["dashboard"] = link
            info(f"dashboard: {link}")

    def _check_workers(self, warm_up: tuple[Any, ...], scheduler: str | None, info: Callable[[str], None]) -> None:
        """Warm every worker up and refuse workers of another robotsim version (their rows would not compare).

        On an existing cluster, also say when the workers trim the heap at each free (Dask's setting), which
        slows large worlds.
        """
        from .. import __version__
        from ..errors import UsageError

        versions = self.client.run(_warm_up, *warm_up)
        wrong = {worker: v for worker, v in versions.items() if v != __version__}
        if wrong:
            worker, version = next(iter(wrong.items()))
            self.close()
            raise UsageError(f"worker {worker} runs robotsim {version}, this machine {__version__}: "
                             f"install the same version on every worker")
        self.describe.setdefault("workers", len(versions))
        if scheduler:
            trims = {value for value in self.client.run(heap_trim).values() if value is not None}
            if trims:
                info(f"workers: MALLOC_TRIM_THRESHOLD_={', '.join(sorted(trims))} (Dask sets 65536): each step's "
                     f"freed arrays go back to the system, so large worlds run up to a third slower (docs/sweep.md, "
                     f"\"A cluster by hand\")")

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
        if self.scratch is not None:
            import shutil

            shutil.rmtree(self.scratch, ignore_errors=True)
            self.scratch = None


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def _scheduler_has_bokeh(client: Any) -> bool:
    """Whether an existing cluster's scheduler can serve the dashboard (True when it cannot be asked: a
    scheduler without robotsim installed; its address is then printed as before)."""
    try:
        return bool(client.run_on_scheduler(_has_bokeh))
    except Exception:
        return True


# A Dask task costs this machine about 4-6 ms of CPU in the sweep's process (scheduler, client) and as much in its
# worker (messages, transitions, the result's transfer) whatever it runs (measured with tasks that sleep), and a
# one-thread worker waits for the scheduler's next task between two (8-9 ms): a tenth of a 0.1 s run, taken from
# the cores the runs need. So short runs travel in chunks of about CHUNK_SECONDS of work, one Dask task each, as
# Dask's best practices advise for small tasks; runs of a second or more go one or two per task. (Two workers on
# 2 cores, 200 runs of about 0.37 s: the CPU beside the runs 8.5 % of all with 0.5 s chunks, 5.5 % with 1 s,
# 3.5 % with 2 s; the runs got 1.76, 1.83 and 1.90 of the two cores.) Chunks shrink as the queue empties (guided
# scheduling: no worker waits long on another's last chunk), and a chunk whose worker dies is split into single
# runs, so only the run that kills workers is blamed.
CHUNK_SECONDS = 2.0
MAX_CHUNK = 64
IN_FLIGHT_PER_WORKER = 2  # tasks submitted ahead per worker (each worker holds only the one it runs)


def _execute(engine: _Engine, sweep: Sweep, pending: Sequence[Run], runner: Callable[[Mapping[str, Any]], dict],
             logs: bool, *, tasks_sent: list[int] | None = None) -> Iterable[tuple[Run, dict[str, Any]]]:
    """Yield (run, result row) as runs finish, in completion order (on a cluster, as each run's chunk ends).

    `tasks_sent`, if given, gets the number of Dask tasks submitted appended (the runs went in that many)."""
    modules = [module.as_task() for module in sweep.modules]

    def task(run: Run) -> dict[str, Any]:
        return {"index": run.index, "world_text": sweep.world_text, "source": sweep.world_path,
                "overrides": run.overrides, "logs": logs, "modules": modules}

    if engine.serial:
        for run in pending:
            yield run, run_chunk(runner, [task(run)])[0]
        return
    chunks = _Chunks(engine.client, engine.retries, pending, runner, task)
    try:
        chunks.top_up()
        for future in chunks.completed:
            yield from chunks.finished(future)
            chunks.top_up()
    finally:
        if tasks_sent is not None:
            tasks_sent.append(chunks.tasks)
        chunks.cancel()  # interrupted: stop what is queued or in flight


class _Chunks:
    """The runs on a cluster: submitted in chunks (see CHUNK_SECONDS), a few per worker ahead, retried on a death.

    `again` holds (runs, attempt) to submit before the queue: a chunk whose worker died, split into single runs,
    or a single run on its next attempt.
    """

    def __init__(self, client: Any, retries: int, pending: Sequence[Run],
                 runner: Callable[[Mapping[str, Any]], dict], task: Callable[[Run], dict[str, Any]]) -> None:
        from distributed import as_completed

        self.client = client
        self.retries = retries
        self.runner = runner
        self.task = task
        self.queue = deque(pending)  # not yet submitted, in run order
        self.again: deque[tuple[list[Run], int]] = deque()
        self.in_flight: dict[str, tuple[Any, list[Run], int]] = {}
        self.walls: list[float] = []  # finished runs' wall times: the chunk size
        self.counted_workers = 1
        self.counted_at = -math.inf
        self.tasks = 0  # Dask tasks submitted
        self.completed = as_completed()

    def workers(self) -> int:
        """The cluster's worker threads, asked of the scheduler at most every 2 s (a cluster may grow or shrink)."""
        if time.monotonic() - self.counted_at > 2.0:
            try:
                self.counted_workers = max(1, len(self.client.nthreads()))
            except Exception:
                pass
            self.counted_at = time.monotonic()
        return self.counted_workers

    def chunk_size(self) -> int:
        """Runs in the next chunk: about CHUNK_SECONDS of work by the recent runs' median wall time, fewer as the
        queue empties (guided scheduling), at most MAX_CHUNK; one until a run has ended."""
        if not self.walls:
            return 1  # no run has ended yet: no estimate
        estimate = statistics.median(self.walls[-64:])
        by_time = int(CHUNK_SECONDS / estimate) if estimate > 0 else MAX_CHUNK
        guided = math.ceil(len(self.queue) / (IN_FLIGHT_PER_WORKER * self.workers()))
        return max(1, min(by_time, guided, MAX_CHUNK))

    def submit(self, runs: list[Run], attempt: int) -> None:
        """One Dask task for `runs`, keyed by its runs and world (and attempt) so the dashboard names it."""
        first, last = runs[0], runs[-1]
        key = (f"robotsim-run-{first.index}-{first.world_hash}" if len(runs) == 1
               else f"robotsim-runs-{first.index}-{last.index}-{first.world_hash}")
        if attempt:
            key += f"-retry{attempt}"
        future = self.client.submit(run_chunk, self.runner, [self.task(run) for run in runs], key=key, pure=False)
        self.in_flight[future.key] = (future, runs, attempt)
        self.completed.add(future)
        self.tasks += 1

    def top_up(self) -> None:
        """Submit retries first, then new chunks, until IN_FLIGHT_PER_WORKER tasks per worker are out."""
        while (self.again or self.queue) and len(self.in_flight) < IN_FLIGHT_PER_WORKER * self.workers():
            if self.again:
                self.submit(*self.again.popleft())
            else:
                size = self.chunk_size()
                self.submit([self.queue.popleft() for _ in range(min(size, len(self.queue)))], 0)

    def finished(self, future: Any) -> list[tuple[Run, dict[str, Any]]]:
        """The (run, row) pairs of a finished task; none when its runs go to `again` after their worker died.

        A chunk that killed its worker is split into single runs (only the run that kills workers is blamed); a
        single run is retried up to `retries` times, then gets a failed row, as does a task that raised.
        """
        _, runs, attempt = self.in_flight.pop(future.key)
        rows: list[dict[str, Any]] = []
        try:  # waits again if the result was lost with its worker and is being recomputed
            rows = future.result()
        except Exception as exc:
            if type(exc).__name__ != "KilledWorker":
                rows = [_lost(exc)] * len(runs)
            elif len(runs) > 1:  # one of them killed the worker: each alone, with its own retries
                self.again.extend(([run], 0) for run in runs)
            elif attempt < self.retries:
                self.again.append((runs, attempt + 1))
            else:
                rows = [_lost(exc)]
        future.release()
        for row in rows:
            if row.get("wall_time"):
                self.walls.append(float(row["wall_time"]))
        return list(zip(runs, rows, strict=False))

    def cancel(self) -> None:
        """Cancel the tasks still queued or running (nothing when all have finished)."""
        if self.in_flight:
            try:
                self.client.cancel([f for f, _, _ in self.in_flight.values()], force=True)
            except Exception:
                pass


def _lost(exc: BaseException) -> dict[str, Any]:
    """The row of a run Dask gave up on: its worker died each time it was tried, or its task raised."""
    if type(exc).__name__ == "KilledWorker":
        return failed_row("KilledWorker: its worker died each time it was tried (a crash or out of memory)")
    return failed_row(error_line(exc))
