"""`robotsim sweep`: sweep files, the runs table, Dask execution, resume, failures, interrupts, plots.

The cluster tests use a real distributed.LocalCluster of two worker processes on 127.0.0.1 (one per module);
the interrupt test starts the command in a subprocess with its own cluster and sends it SIGINT.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robotsim.cli import main
from robotsim.config import ConfigError
from robotsim.sweep import (
    FIXED_TAIL,
    RunTable,
    SweepProgress,
    load_sweep,
    loads_sweep,
    read_runs,
    run_sweep,
    run_task,
)

ROOT = Path(__file__).resolve().parent.parent
FIG9 = ROOT / "worlds" / "paper_fig9_rendezvous.toml"
TIMINGS = ("wall_time", "step_time_median", "step_time_max", "step_cpu_median", "step_cpu_max")

TINY = f"""
world = "{FIG9.as_posix()}"
seed = 5
seeds = 2
[set]
"sim.duration" = 1.5
"sensing.noise" = 0.01      # the seed matters: replicates differ
[[axes]]
key = "controller.gain"
values = [0.5, 1.0]
[[axes]]
key = "sensing.delay"
range = {{ start = 0.0, stop = 0.05, num = 2 }}
"""


def write_sweep(folder: Path, text: str = TINY, name: str = "tiny.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def table(path: Path) -> list[dict[str, str]]:
    """runs.csv without the timing columns (they differ between any two runs)."""
    return [{k: v for k, v in row.items() if k not in TIMINGS} for row in read_runs(path)]


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 1, "distributed.scheduler.worker-saturation": 1.0}):
        local = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                         dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
                                         silence_logs=logging.ERROR)
    yield local
    local.close()


# --------------------------------------------------------------------------- sweep files


def test_grid_resolves_point_major_with_common_seeds_per_replicate(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path))
    assert len(sweep.runs) == 8
    assert [r.values for r in sweep.runs[::2]] == [
        {"controller.gain": 0.5, "sensing.delay": 0.0}, {"controller.gain": 0.5, "sensing.delay": 0.05},
        {"controller.gain": 1.0, "sensing.delay": 0.0}, {"controller.gain": 1.0, "sensing.delay": 0.05}]
    seeds = [r.seed for r in sweep.runs]
    assert seeds[0] != seeds[1] and seeds[0::2] == [seeds[0]] * 4 and seeds[1::2] == [seeds[1]] * 4
    assert all(0 <= s < 2**31 for s in seeds)
    assert len({r.world_hash for r in sweep.runs}) == 8
    again = load_sweep(write_sweep(tmp_path))
    assert [(r.seed, r.world_hash) for r in again.runs] == [(r.seed, r.world_hash) for r in sweep.runs]
    other = loads_sweep(TINY.replace("seed = 5", "seed = 6"), source=str(tmp_path / "x.toml"))
    assert [r.seed for r in other.runs] != seeds


def test_ranges_logspace_integers_and_zip(tmp_path):
    text = f"""
world = "{FIG9.as_posix()}"
mode = "zip"
[[axes]]
key = "controller.gain"
logspace = {{ start = 0.1, stop = 10, num = 3 }}
[[axes]]
key = "render.width"
range = {{ start = 640, stop = 1280, step = 320 }}
[[axes]]
key = "sensing.delay"
range = {{ start = 0.0, stop = 0.3, num = 3 }}
"""
    sweep = loads_sweep(text, source=str(tmp_path / "z.toml"))
    assert [r.values["controller.gain"] for r in sweep.runs] == [0.1, 1.0, 10.0]
    widths = [r.values["render.width"] for r in sweep.runs]
    assert widths == [640, 960, 1280] and all(isinstance(w, int) for w in widths)
    assert [r.values["sensing.delay"] for r in sweep.runs] == [0.0, 0.15, 0.3]


def test_set_table_merges_nested_keys_and_axis_tables_replace(tmp_path):
    text = f"""
world = "{FIG9.as_posix()}"
[set.sim]
duration = 3.0
[set]
"controller.gain" = 2.0
[[axes]]
key = "graph"
values = [{{ kind = "ring" }}, {{ kind = "star" }}]
"""
    sweep = loads_sweep(text, source=str(tmp_path / "s.toml"))
    assert sweep.fixed == {"sim.duration": 3.0, "controller.gain": 2.0}
    from robotsim.config import loads

    world = loads(sweep.world_text, source=sweep.world_path, overrides=sweep.runs[1].overrides)
    assert world.sim.duration == 3.0 and world.sim.dt == 0.01  # [sim] merged, its other keys kept
    assert world.graph.kind == "star" and world.graph.edges is None  # the explicit edges replaced


def test_random_mode_draws_in_range_reproducibly_with_a_seed_per_run(tmp_path):
    text = f"""
world = "{(ROOT / 'worlds' / 'crowd_rendezvous.toml').as_posix()}"
mode = "random"
samples = 12
seed = 3
[set]
"sim.duration" = 0.1
[[axes]]
key = "robots[0].count"
range = {{ start = 5, stop = 9 }}
[[axes]]
key = "safety.gamma"
logspace = {{ start = 1.0, stop = 10.0 }}
[[axes]]
key = "graph"
values = [{{ kind = "complete" }}, {{ kind = "proximity", radius = 2.0 }}]
"""
    sweep = loads_sweep(text, source=str(tmp_path / "r.toml"))
    counts = [r.values["robots[0].count"] for r in sweep.runs]
    gammas = [r.values["safety.gamma"] for r in sweep.runs]
    assert all(isinstance(c, int) and 5 <= c <= 9 for c in counts) and len(set(counts)) > 1
    assert all(1.0 <= g <= 10.0 for g in gammas)
    assert {r.values["graph"]["kind"] for r in sweep.runs} == {"complete", "proximity"}
    assert len({r.seed for r in sweep.runs}) == 12  # every random world its own seed
    again = loads_sweep(text, source=str(tmp_path / "r.toml"))
    assert [r.values for r in again.runs] == [r.values for r in sweep.runs]


BAD_SWEEPS = [
    ("sedes = 2", "sedes: unknown key; did you mean 'seeds'?"),
    ("mode = 'grd'", "mode: unknown value 'grd'"),
    ("[[axes]]\nkey = 'controller.gian'\nvalues = [1.0]", "controller.gian: unknown key; did you mean 'gain'?"),
    ("[[axes]]\nkey = 'sensing.delay'\nvalues = [0.1, -1.0]", "run 1 (sensing.delay = -1.0, seed = "),
    ("[[axes]]\nkey = 'robots[4].count'\nvalues = [3]", "robots[4].count"),
    ("[[axes]]\nkey = 'seed'\nvalues = [1, 2]", "axes[0].key: the sweep sets each run's seed"),
    ("[[axes]]\nkey = 'controller.gain'\nrange = { start = 1, stop = 2 }", "axes[0].range: needs num"),
    ("[[axes]]\nkey = 'controller.gain'\nvalues = []", "axes[0].values: must be a non-empty list"),
    ("[[axes]]\nkey = 'controller.gain'\nlogspace = { start = 0, stop = 2, num = 3 }", "axes[0].logspace.start"),
    ("[[axes]]\nkey = 'controller.gain'\nvalues = [1.0]\nrange = { start = 1, stop = 2, num = 2 }",
     "axes[0]: needs exactly one of values, range, logspace"),
    ("[set]\n'sensing.noise' = 'loud'", "sensing.noise: must be a number"),
]


@pytest.mark.parametrize("extra, message", BAD_SWEEPS)
def test_bad_sweep_exits_2_naming_the_sweep_file_and_key_with_nothing_written(tmp_path, capsys, extra, message):
    axes = "" if "[[axes]]" in extra else "[[axes]]\nkey = 'controller.gain'\nvalues = [1.0, 2.0]\n"
    text = f'world = "{FIG9.as_posix()}"\n' + extra + "\n" + axes
    path = write_sweep(tmp_path, text, "bad.toml")
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--serial"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{path}: ") and message in err and "\n" not in err, err
    assert not out.exists()


def test_zip_lengths_random_num_and_missing_world(tmp_path):
    def error(text: str) -> str:
        with pytest.raises(ConfigError) as info:
            loads_sweep(text, source=str(tmp_path / "s.toml"))
        return str(info.value)

    world = f'world = "{FIG9.as_posix()}"\n'
    assert "axes[1]: has 3 values, but axes[0] has 2" in error(
        world + "mode = 'zip'\n[[axes]]\nkey = 'controller.gain'\nvalues = [1, 2]\n"
                "[[axes]]\nkey = 'sensing.delay'\nvalues = [0.0, 0.1, 0.2]\n")
    assert "axes[0].range.num: is for grid and zip modes" in error(
        world + "mode = 'random'\nsamples = 3\n[[axes]]\nkey = 'controller.gain'\n"
                "range = { start = 1, stop = 2, num = 3 }\n")
    assert "samples: is required" in error(world + "mode = 'random'\n[[axes]]\nkey = 'controller.gain'\nvalues = [1]\n")
    assert "world: " in error('world = "nowhere.toml"\n[[axes]]\nkey = "controller.gain"\nvalues = [1]\n')
    assert "file not found" in error('world = "nowhere.toml"\n[[axes]]\nkey = "controller.gain"\nvalues = [1]\n')


def test_dry_run_lists_the_runs_and_writes_nothing(tmp_path, capsys):
    path = write_sweep(tmp_path)
    assert main(["sweep", str(path), "-o", str(tmp_path / "out"), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("8 runs of " + str(FIG9) + " (grid, 2 seeds per point), every world valid, "
                             "metrics converged, convergence_time, measured_rate, final_spread")
    assert lines[3].startswith("  run 2: controller.gain = 0.5, sensing.delay = 0.05, seed = ")
    assert len(lines) == 9 and not (tmp_path / "out").exists()


def test_metric_names_are_checked_before_any_run_naming_where_they_came_from(tmp_path, capsys):
    """A misspelt metric in the sweep file or in --metrics: one line naming its origin, exit 2, by --dry-run too,
    before any run and before any file, not at --plot after the whole sweep."""
    out = tmp_path / "out"
    bad_file = write_sweep(tmp_path, TINY.replace("seeds = 2", 'seeds = 2\nmetrics = ["final_sprad"]'), "bad.toml")
    for extra in (["--dry-run"], ["--serial"]):
        assert main(["sweep", str(bad_file), "-o", str(out), *extra]) == 2
        assert capsys.readouterr().err == (f"{bad_file}: metrics: 'final_sprad' is not a runs.csv column of this "
                                           f"sweep; did you mean 'final_spread'?\n")
    good = write_sweep(tmp_path)
    assert main(["sweep", str(good), "-o", str(out), "--serial", "--plot", "--metrics", "converged,wall_tim"]) == 2
    assert capsys.readouterr().err == ("--metrics: 'wall_tim' is not a runs.csv column of this sweep; did you mean "
                                       "'wall_time'?\n")
    assert main(["sweep", str(good), "--dry-run", "--metrics", "sensing.delay,graph.connected,"
                 "predicted_meeting_point.x,min_clearance"]) == 0  # axes, tables, points, the summary's own
    assert not out.exists()


def test_a_world_that_cannot_be_built_leaves_its_metric_names_to_the_runs(tmp_path, monkeypatch, capsys):
    """Checking the names builds one run's world; if that raises, the dry run still lists the runs (the runs
    themselves will fail and say why) rather than ending in a traceback."""
    from robotsim.simulation import Simulation

    def broken(self, *args, **kwargs):
        raise RuntimeError("a law that cannot start")

    monkeypatch.setattr(Simulation, "__init__", broken)
    assert main(["sweep", str(write_sweep(tmp_path)), "--dry-run", "--metrics", "anything"]) == 0
    assert "every world valid" in capsys.readouterr().out


def test_a_sweep_whose_runs_failed_exits_1_and_q_still_says_so(tmp_path, capsys, monkeypatch):
    """Every run failing is not a success: the counts are always the last line (-q too), and any failed run makes
    the status 1 (documented in --help)."""
    from robotsim.simulation import Simulation

    def step(self):
        raise FloatingPointError("solver diverged")

    path = write_sweep(tmp_path)
    monkeypatch.setattr(Simulation, "step", step)
    assert main(["sweep", str(path), "-o", str(tmp_path / "out"), "--serial", "-q"]) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == [f"tiny: 0 ok, 8 failed of 8 runs -> {tmp_path / 'out' / 'runs.csv'}, "
                                f"{tmp_path / 'out' / 'sweep.json'}"]
    from robotsim.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["sweep", "--help"])
    assert "1 the sweep ran to its end but at least one run failed" in " ".join(capsys.readouterr().out.split())


def test_engine_options_that_contradict_each_other_exit_2(tmp_path, capsys, monkeypatch):
    path = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]) == 2
    assert "--workers 2: only for the local cluster" in capsys.readouterr().err
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:1")
    assert main(["sweep", str(path), "-o", str(out), "--serial"]) == 2
    assert "--serial: runs in this process" in capsys.readouterr().err
    assert main(["sweep", str(path), "-o", str(out), "--workers", "0"]) == 2
    assert not out.exists()


def test_shipped_sweeps_resolve_and_validate():
    files = sorted((ROOT / "sweeps").glob("*.toml"))
    assert files
    for path in files:
        sweep = load_sweep(path)
        assert sweep.runs and sweep.metrics


# --------------------------------------------------------------------------- one run, the table


def test_run_task_returns_scalars_timings_and_no_arrays():
    row = run_task({"index": 0, "world_text": FIG9.read_text(), "source": str(FIG9),
                    "overrides": {"sim.duration": 0.2}, "logs": False})
    assert row["status"] == "ok" and row["error"] == "" and row["nonfinite"] is False
    summary = row["summary"]
    assert summary["steps"] == 20 and "final_spread" in summary and "graph.connected" in summary
    assert "final_positions" not in summary and "arrays" not in row and "seed" not in summary
    assert 0 < row["step_time_median"] <= row["step_time_max"] < row["wall_time"]
    assert 0 < row["step_cpu_median"] <= row["step_cpu_max"] < row["wall_time"]


def test_run_task_keeps_the_summary_s_points_as_x_and_y_columns():
    row = run_task({"index": 0, "world_text": FIG9.read_text(), "source": str(FIG9),
                    "overrides": {"sim.duration": 0.2}, "logs": False})
    summary = row["summary"]
    assert summary["predicted_meeting_point.x"] == pytest.approx(3.55)
    assert summary["predicted_meeting_point.y"] == pytest.approx(1.5)
    assert {"final_meeting_point.x", "final_meeting_point.y", "final_centroid.x"} <= set(summary)
    assert "predicted_meeting_point" not in summary and "final_headings.x" not in summary


def test_an_axis_named_like_a_summary_value_keeps_its_column(tmp_path):
    """Sweeping whole `robots` tables: the axis column holds the tables as swept; the summary's own `robots` (a
    count) goes under summary.robots instead of overwriting it."""
    (tmp_path / "w.toml").write_text('name = "w"\n[sim]\nduration = 0.2\n[[robots]]\ncount = 4\n'
                                     'placement = { kind = "random" }\n[graph]\nkind = "complete"\n')
    text = ('world = "w.toml"\nseed = 1\n[[axes]]\nkey = "robots"\nvalues = [[{ count = 3, placement = { kind = '
            '"random" } }], [{ count = 2, placement = { kind = "random" } }]]\n')
    outcome = run_sweep(loads_sweep(text, source=str(tmp_path / "s.toml")), tmp_path / "out", serial=True,
                        progress=False)
    assert outcome.ok == 2
    rows = read_runs(tmp_path / "out" / "runs.csv")
    assert [json.loads(r["robots"])[0]["count"] for r in rows] == [3, 2]
    assert [r["summary.robots"] for r in rows] == ["3", "2"]


def test_a_worker_s_warm_up_reaches_the_safety_filter_s_compiled_pass():
    """The warm-up steps a crowded built-in world as well as the sweep's own: with numba's cache empty (the first
    sweep after an install) the filter's pass would otherwise compile inside the first task that needs it."""
    code = ("from robotsim.sweep import _warm_up; _warm_up(); import robotsim.kernels as k; "
            "print(len(k.filter_commands.signatures))")  # the filter's pass as a step calls it
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout.strip()) >= 1


def test_our_local_cluster_runs_quiet_but_keeps_what_the_user_set():
    """The LocalCluster a sweep starts turns off the workers' profiler, slows their monitors and ticks and the
    scheduler's work stealing (CPU the runs need on a small machine); a key the user set keeps their value."""
    pytest.importorskip("distributed")
    import dask

    from robotsim.sweep import QUIET_CLUSTER, _Engine

    keys = sorted(QUIET_CLUSTER)

    def worker_config(keys=keys):
        import dask

        return [dask.config.get(key) for key in keys]

    with dask.config.set({"distributed.admin.tick.interval": "40ms"}):  # the user's own choice
        engine = _Engine(serial=False, workers=1, scheduler=None, retries=0, dashboard=False, info=lambda _: None)
    try:
        (seen,) = engine.client.run(worker_config).values()
        expected = dict(QUIET_CLUSTER, **{"distributed.admin.tick.interval": "40ms"})
        assert seen == [expected[key] for key in keys]
        assert "stealing" not in engine.cluster.scheduler.extensions
    finally:
        engine.close()


def test_our_local_cluster_s_workers_keep_the_step_s_freed_arrays(monkeypatch):
    """Dask's nannies start workers with MALLOC_TRIM_THRESHOLD_=65536 (and put it in this process's environment):
    robotsim.heap then took it for the user's choice and left the heap alone, so every step of a large world
    faulted its arrays in anew inside a sweep. Our cluster drops it; a variable the user exported still wins."""
    pytest.importorskip("distributed")
    import os

    from robotsim.sweep import _Engine

    def heap_of_worker():
        import os

        from robotsim import heap

        return os.environ.get("MALLOC_TRIM_THRESHOLD_"), heap.keep_freed_arrays()

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    for users, expected in ((None, (None, True)), ("1048576", ("1048576", False))):
        if users is not None:
            monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", users)
        engine = _Engine(serial=False, workers=1, scheduler=None, retries=0, dashboard=False, info=lambda _: None)
        try:
            (seen,) = engine.client.run(heap_of_worker).values()
            assert seen == expected
            assert os.environ.get("MALLOC_TRIM_THRESHOLD_") == users  # the sweep's own process: not written into
        finally:
            engine.close()


def test_run_table_widens_its_header_and_ends_sorted(tmp_path):
    path = tmp_path / "runs.csv"
    runs = RunTable(path, ["a"])
    runs.append(2, {"run": "2", "a": "x", "seed": "1", "m": "1.5", "status": "ok"})
    runs.append(0, {"run": "0", "a": "y", "seed": "1", "m": "2.5", "n": "7", "status": "ok"})
    assert [r["run"] for r in read_runs(path)] == ["2", "0"] and read_runs(path)[0]["n"] == ""
    runs.append(1, {"run": "1", "a": "z", "seed": "1", "m": "0.5", "status": "failed", "error": "boom"})
    runs.close()
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["run", "a", "seed", "m", "n", *FIXED_TAIL]
    assert [r["run"] for r in read_runs(path)] == ["0", "1", "2"]
    with open(path, "a") as handle:  # a sweep killed hard mid-line
        handle.write("3,w,1,0.")
    assert [r["run"] for r in read_runs(path)] == ["0", "1", "2"]


def test_progress_is_a_bar_on_a_terminal_and_lines_in_pipes():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    pipe, terminal = io.StringIO(), Terminal()
    for stream in (pipe, terminal):
        bar = SweepProgress(20, stream=stream)
        for done in range(1, 21):
            bar.update(done, failed=done // 10)
        bar.update(20, 2, final=True)
    lines = pipe.getvalue().splitlines()
    assert 5 <= len(lines) <= 11 and lines[-1].startswith("sweep: 20/20 runs, 2 failed")
    assert all("\r" not in line for line in lines) and "ETA" in lines[0]
    assert terminal.getvalue().count("\r") == 21 and "[" in terminal.getvalue() and "elapsed" in terminal.getvalue()


def test_the_sweep_bar_fits_the_terminal(monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for columns in (120, 80, 50, 30):
        monkeypatch.setenv("COLUMNS", str(columns))
        terminal = Terminal()
        bar = SweepProgress(3000, stream=terminal)
        for done in (1, 1500, 2999):
            bar.update(done, failed=done // 10)
        drawn = [part.replace("\033[K", "") for part in terminal.getvalue().split("\r")[1:]]
        assert all(len(line) <= columns - 1 for line in drawn), (columns, drawn)
        assert ("[" in drawn[-1]) == (columns >= 80) and "1500/3000" in drawn[1]


# --------------------------------------------------------------------------- running


def test_an_existing_cluster_whose_workers_trim_their_heap_is_told(cluster):
    """A cluster started with Dask's defaults (as `dask worker` does) runs large worlds slower: the sweep says so
    in one line, with where to read how to change it."""
    from robotsim.sweep import _Engine

    said: list[str] = []
    engine = _Engine(serial=False, workers=None, scheduler=cluster.scheduler_address, retries=0, dashboard=False,
                     info=said.append)
    engine.close()
    (line,) = [message for message in said if "MALLOC_TRIM_THRESHOLD_" in message]
    assert "=65536" in line and "A cluster by hand" in line


def test_cluster_gives_the_serial_table(tmp_path, cluster):
    path = write_sweep(tmp_path)
    sweep = load_sweep(path)
    serial = run_sweep(sweep, tmp_path / "serial", serial=True, progress=False)
    dask = run_sweep(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert serial.ok == dask.ok == 8 and dask.engine["engine"] == "dask"
    rows = table(tmp_path / "dask" / "runs.csv")
    assert rows == table(tmp_path / "serial" / "runs.csv")
    assert [r["run"] for r in rows] == [str(i) for i in range(8)] and {r["status"] for r in rows} == {"ok"}
    assert rows[0]["final_spread"] != rows[1]["final_spread"]  # replicates differ (noise seeded per run)
    for row in read_runs(tmp_path / "dask" / "runs.csv"):
        assert float(row["wall_time"]) > 0 and float(row["step_time_max"]) >= float(row["step_time_median"]) > 0
    import json

    meta = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert meta["status"] == "complete" and meta["ok"] == 8 and meta["sweep"]["total_runs"] == 8
    assert meta["versions"]["distributed"] and meta["machine"]["cores"] and meta["start"] <= meta["end"]


def test_failing_runs_are_recorded_and_the_sweep_goes_on(tmp_path, cluster):
    sweep = load_sweep(write_sweep(tmp_path))

    def runner(task):  # pickled by value: runs on the workers
        if task["index"] == 3:
            raise RuntimeError("boom in run 3")
        return run_task(task)

    outcome = run_sweep(sweep, tmp_path / "out", scheduler=cluster.scheduler_address, runner=runner,
                        progress=False)
    assert (outcome.ok, outcome.failed, outcome.status) == (7, 1, "complete")
    rows = read_runs(tmp_path / "out" / "runs.csv")
    assert [r["status"] for r in rows] == ["ok"] * 3 + ["failed"] + ["ok"] * 4
    assert rows[3]["error"] == "RuntimeError: boom in run 3"


@pytest.mark.slow
def test_a_run_that_kills_its_worker_is_retried_then_failed(tmp_path, cluster):
    sweep = load_sweep(write_sweep(tmp_path))

    def runner(task):
        if task["index"] == 5:
            os._exit(1)  # the worker process dies every time it tries this run
        return run_task(task)

    outcome = run_sweep(sweep, tmp_path / "out", scheduler=cluster.scheduler_address, runner=runner,
                        progress=False)
    assert (outcome.ok, outcome.failed, outcome.status) == (7, 1, "complete")
    rows = read_runs(tmp_path / "out" / "runs.csv")
    assert [r["status"] for r in rows] == ["ok"] * 5 + ["failed"] + ["ok"] * 2
    assert rows[5]["error"].startswith("KilledWorker: its worker died each time")


SHORT = f"""
world = "{FIG9.as_posix()}"
seed = 3
seeds = 10
[set]
"sim.duration" = 0.2
[[axes]]
key = "controller.gain"
values = [0.5, 1.0, 1.5]
"""


def test_short_runs_travel_in_chunks_and_give_the_serial_table(tmp_path, cluster):
    """30 runs of a few hundredths of a second: far fewer Dask tasks than runs (each task costs milliseconds of
    CPU in the scheduler and the worker), the same table as a serial run, and a raising run inside a chunk is
    its own failed row."""
    sweep = load_sweep(write_sweep(tmp_path, SHORT, "short.toml"))

    def runner(task):
        if task["index"] == 17:
            raise RuntimeError("boom in run 17")
        return run_task(task)

    serial = run_sweep(sweep, tmp_path / "serial", serial=True, progress=False, runner=runner)
    dask = run_sweep(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, runner=runner)
    assert serial.ok == dask.ok == 29 and serial.failed == dask.failed == 1
    assert serial.tasks == 0 and 4 < dask.tasks < 20
    assert table(tmp_path / "dask" / "runs.csv") == table(tmp_path / "serial" / "runs.csv")
    assert read_runs(tmp_path / "dask" / "runs.csv")[17]["error"] == "RuntimeError: boom in run 17"
    assert json.loads((tmp_path / "dask" / "sweep.json").read_text())["tasks"] == dask.tasks


def test_runs_of_a_few_tenths_of_a_second_share_tasks_too(tmp_path, cluster):
    """Runs of 0.3 s (as their rows report: the chunks are sized from the finished runs' wall times) still go
    several to a task: a task's own cost and the worker's wait for the next one would otherwise take a tenth
    of a core from the runs (docs/sweep.md, section The engine)."""
    sweep = load_sweep(write_sweep(tmp_path, SHORT.replace("seeds = 10", "seeds = 8"), "tenths.toml"))

    def runner(task):
        row = run_task(task)
        row["wall_time"] = 0.3
        return row

    outcome = run_sweep(sweep, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False, runner=runner)
    assert outcome.ok == 24
    assert outcome.tasks <= 16  # one run a task would be 24


@pytest.mark.slow
def test_a_run_that_kills_its_worker_inside_a_chunk_is_alone_to_blame(tmp_path):
    """On a cluster the sweep starts, a dead worker's task comes back at once and the sweep retries it itself: the
    chunk is split into single runs, the innocent ones finish, and the run that kills workers is retried
    `retries` times, then recorded failed."""
    pytest.importorskip("distributed")
    sweep = load_sweep(write_sweep(tmp_path, SHORT, "short.toml"))
    killer = 21

    def runner(task):
        if task["index"] == killer:
            os._exit(1)
        return run_task(task)

    outcome = run_sweep(sweep, tmp_path / "out", workers=2, retries=1, dashboard=False, progress=False,
                        runner=runner)
    rows = read_runs(tmp_path / "out" / "runs.csv")
    assert (outcome.ok, outcome.failed, outcome.status) == (29, 1, "complete")
    assert [r["status"] for r in rows] == ["ok"] * killer + ["failed"] + ["ok"] * (29 - killer)
    assert rows[killer]["error"].startswith("KilledWorker: its worker died each time")
    assert outcome.tasks < 30  # chunks were used


def test_a_raising_or_nonfinite_run_is_a_failed_row(tmp_path, monkeypatch):
    from robotsim.simulation import Simulation
    from robotsim.state import StateView

    real_step = Simulation.step
    real_poses = StateView.poses  # what the task's observer reads

    def step(self):
        if self.world.controller.gain == 0.5 and self.world.sensing.delay > 0 and self.steps == 3:
            raise FloatingPointError("solver diverged")
        real_step(self)

    def poses(self):
        value = real_poses.fget(self)
        if self.world.controller.gain == 1.0 and self.world.sensing.delay == 0 and self.steps >= 7:
            value = value.copy()
            value[0, 0] = np.nan
        return value

    monkeypatch.setattr(Simulation, "step", step)
    monkeypatch.setattr(StateView, "poses", property(poses))
    outcome = run_sweep(load_sweep(write_sweep(tmp_path)), tmp_path / "out", serial=True, progress=False)
    assert (outcome.ok, outcome.failed) == (4, 4)
    rows = read_runs(tmp_path / "out" / "runs.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed", "failed", "failed", "ok", "ok"]
    assert rows[2]["error"] == "FloatingPointError: solver diverged" and rows[2]["nonfinite"] == "false"
    assert rows[4]["nonfinite"] == "true" and "non-finite robot pose at t = 0.07 s" in rows[4]["error"]


def test_existing_results_need_resume_or_force_and_resume_skips_done_runs(tmp_path, capsys):
    path = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--serial", "-q"]) == 0
    first = table(out / "runs.csv")
    assert main(["sweep", str(path), "-o", str(out), "--serial", "-q"]) == 2
    assert "runs.csv exists; --resume" in capsys.readouterr().err
    rows = read_runs(out / "runs.csv")  # keep runs 0-4, and make run 2 a failure: resume retries it
    rows[2]["status"] = "failed"
    with open(out / "runs.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows[:5])
    assert main(["sweep", str(path), "-o", str(out), "--serial", "--resume"]) == 0
    assert "8 ok, 0 failed of 8 runs (4 from before)" in capsys.readouterr().err
    assert table(out / "runs.csv") == first
    changed = write_sweep(tmp_path, TINY.replace("0.5, 1.0", "0.5, 2.0"), "changed.toml")
    assert main(["sweep", str(changed), "-o", str(out), "--serial", "--resume"]) == 2
    assert "runs of another sweep" in capsys.readouterr().err
    assert main(["sweep", str(changed), "-o", str(out), "--serial", "--force", "-q"]) == 0


def test_logs_and_plot(tmp_path):
    path = write_sweep(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--serial", "-q", "--logs", "--plot",
                 "--metrics", "final_spread,measured_rate,converged"]) == 0
    logs = sorted((out / "logs").glob("run-*.npz"))
    assert [p.name for p in logs] == [f"run-{i:05d}.npz" for i in range(8)]
    from robotsim import logs as run_logs

    run = run_logs.load(logs[3])
    assert run.arrays["time"][-1] == pytest.approx(1.5)
    png = out / "sweep.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["sweep", str(path), "-o", str(out), "--serial", "-q", "--resume", "--plot",
                 "--metrics", "final_sprad"]) == 2


def test_sweep_figure_draws_bands_theory_and_bounds(tmp_path):
    from robotsim.sweep.plots import sweep_figure

    rows = []
    for run, (delay, seed) in enumerate([(d, s) for d in (0.0, 0.1, 0.2) for s in (1, 2)]):
        rows.append({"run": str(run), "sensing.delay": str(delay), "graph": '{"kind": "ring"}', "seed": str(seed),
                     "measured_rate": str(-1.0 + delay + 0.01 * seed), "predicted_rate": str(-1.0 + delay),
                     "delay_bound": "0.296", "status": "ok"})
    fig = sweep_figure(rows, ["sensing.delay", "graph"], ["measured_rate"], title="t")
    ax = fig.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert any(label.startswith("theory") for label in labels) and any("tau*" in label for label in labels)
    assert len(ax.collections) == 1  # the 5-95 % band
    assert [t.get_text() for t in fig.axes[1].get_xticklabels()] == ["kind=ring"]


def test_a_bound_that_depends_on_another_axis_is_drawn_per_line():
    from robotsim.sweep.plots import sweep_figure

    rows = [{"run": str(k), "sensing.delay": str(delay), "controller.gain": str(gain), "seed": "1",
             "measured_rate": str(-gain + delay), "delay_bound": str(0.296 / gain), "status": "ok"}
            for k, (gain, delay) in enumerate((g, d) for g in (0.5, 1.0) for d in (0.0, 0.1))]
    ax = sweep_figure(rows, ["sensing.delay", "controller.gain"], ["measured_rate"]).axes[0]
    bounds = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
    assert sorted(round(line.get_xdata()[0], 3) for line in bounds) == [0.296, 0.592]
    assert len({line.get_color() for line in bounds}) == 2  # each in its own line's colour


# --------------------------------------------------------------------------- interrupts


def _children(pid: int) -> list[int]:
    psutil = pytest.importorskip("psutil")
    try:
        return [p.pid for p in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _interrupt_mid_sweep(tmp_path: Path, signum: int, engine: tuple[str, ...] = ("--workers", "2"),
                         duration: float = 2.0) -> tuple[subprocess.CompletedProcess, Path, Path, list[int]]:
    text = TINY.replace("seeds = 2", "seeds = 3").replace('"sim.duration" = 1.5', f'"sim.duration" = {duration}')
    path = write_sweep(tmp_path, text, "long.toml")
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen([sys.executable, "-m", "robotsim", "sweep", str(path), "-o", str(out), *engine,
                                "--no-dashboard"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    children: list[int] = []
    while time.monotonic() < deadline:
        children = _children(process.pid) or children
        if (out / "runs.csv").exists() and len(read_runs(out / "runs.csv")) >= 2:
            break
        if process.poll() is not None:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    children = _children(process.pid) or children
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=60)
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr), path, out, children


def _check_interrupted(result, path: Path, out: Path, children: list[int], status: int) -> None:
    assert result.returncode == status, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert "interrupted" in last and "--resume" in last and "Traceback" not in result.stderr
    rows = read_runs(out / "runs.csv")
    assert 2 <= len(rows) < 12 and [int(r["run"]) for r in rows] == sorted(int(r["run"]) for r in rows)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left
    import json

    assert json.loads((out / "sweep.json").read_text())["status"] == "interrupted"
    assert not [r for r in rows if "Interrupt" in r["error"]]  # the signal is not a failed run
    if not children:
        return  # --serial
    time.sleep(0.5)
    psutil = pytest.importorskip("psutil")
    alive = [pid for pid in children if psutil.pid_exists(pid) and psutil.Process(pid).status() != "zombie"]
    assert not alive, f"worker processes left running: {alive}"


def test_sigint_mid_sweep_then_resume_gives_the_full_table(tmp_path):
    result, path, out, children = _interrupt_mid_sweep(tmp_path, signal.SIGINT)
    assert children, "the sweep had no worker processes"
    _check_interrupted(result, path, out, children, 130)
    done = {r["run"]: r for r in table(out / "runs.csv")}
    assert main(["sweep", str(path), "-o", str(out), "--serial", "--resume", "-q"]) == 0
    resumed = table(out / "runs.csv")
    assert len(resumed) == 12 and all(resumed[int(run)] == row for run, row in done.items())
    full = tmp_path / "full"
    assert main(["sweep", str(path), "-o", str(full), "--serial", "-q"]) == 0
    assert table(full / "runs.csv") == resumed


def test_sigint_in_a_serial_sweep_stops_it_between_rows(tmp_path):
    result, path, out, _ = _interrupt_mid_sweep(tmp_path, signal.SIGINT, ("--serial",), duration=4.0)
    _check_interrupted(result, path, out, [], 130)


def test_sighup_in_a_serial_sweep_exits_129_between_rows(tmp_path):
    """A closed terminal stops a sweep as SIGTERM does: tables consistent, the resume command named."""
    result, path, out, _ = _interrupt_mid_sweep(tmp_path, signal.SIGHUP, ("--serial",), duration=4.0)
    _check_interrupted(result, path, out, [], 129)


def test_a_closed_pipe_stops_a_sweep_with_141_and_resume_continues(tmp_path):
    """`robotsim sweep S 2>&1 | head -1`: the sweep stops at its next line with status 141 (documented), runs.csv
    keeps what ran, sweep.json says `interrupted`, and --resume continues."""
    path = write_sweep(tmp_path)
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "robotsim", "sweep", str(path), "-o", str(out), "--serial"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert process.stderr is not None
    assert process.stderr.readline().startswith("sweep: 0/8 runs")
    process.stderr.close()
    assert process.wait(timeout=120) == 141
    assert json.loads((out / "sweep.json").read_text())["status"] == "interrupted"
    assert len(read_runs(out / "runs.csv")) < 8
    assert main(["sweep", str(path), "-o", str(out), "--serial", "--resume", "-q"]) == 0
    assert len(read_runs(out / "runs.csv")) == 8


def test_a_signal_lost_in_a_callback_still_stops_a_serial_sweep(tmp_path, capsys):
    """A Ctrl-C whose exception is raised where Python can only print it (a finalizer, a C callback: numba's
    first compile runs llvmlite's) and the library error that follows it: the sweep stops there, and the run it
    broke is not recorded as failed (a resume runs it)."""
    sweep = load_sweep(write_sweep(tmp_path))

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)

    def runner(task):
        if task["index"] == 2:
            Finalized()
            raise RuntimeError("no compiled object yet for <Library 'pairs_within_radius'>")
        return run_task(task)

    outcome = run_sweep(sweep, tmp_path / "out", serial=True, progress=False, runner=runner)
    assert (outcome.status, outcome.exit_status, outcome.ok, outcome.failed) == ("interrupted", 130, 2, 0)
    assert [row["run"] for row in read_runs(tmp_path / "out" / "runs.csv")] == ["0", "1"]
    assert "Exception ignored" not in capsys.readouterr().err


@pytest.mark.slow
def test_sigterm_mid_sweep_exits_143_and_leaves_no_worker(tmp_path):
    result, path, out, children = _interrupt_mid_sweep(tmp_path, signal.SIGTERM)
    assert children, "the sweep had no worker processes"
    _check_interrupted(result, path, out, children, 143)


@pytest.mark.slow
def test_without_bokeh_the_sweep_says_how_to_get_the_dashboard_only_when_asked(tmp_path, monkeypatch):
    """Without bokeh: silence by default, one line with --dashboard; the workers that ran are in sweep.json; and
    no scratch folder is left in the temporary directory (Dask would leave its dask-scratch-space there)."""
    import tempfile

    import robotsim.sweep.engine as sweep_module

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.setenv("TMPDIR", str(scratch))
    monkeypatch.setattr(sweep_module, "_has_bokeh", lambda: False)
    text = TINY.replace("seeds = 2", "seeds = 1").replace("values = [0.5, 1.0]", "values = [1.0]")
    sweep = load_sweep(write_sweep(tmp_path, text))
    for asked, out in ((None, "auto"), (True, "asked")):
        messages: list[str] = []
        outcome = run_sweep(sweep, tmp_path / out, workers=2, progress=False, info=messages.append,
                            dashboard=asked)
        assert outcome.ok == 2 and "dashboard" not in outcome.engine
        assert any("needs bokeh on this machine: pip install" in m for m in messages) == bool(asked), messages
        ran = json.loads((tmp_path / out / "sweep.json").read_text())["workers_ran"]
        assert sum(ran.values()) == 2 and all(address.startswith("tcp://127.0.0.1:") for address in ran)
        assert ran == outcome.workers_ran
        assert os.listdir(scratch) == []


def test_sweep_file_with_byte_order_mark_and_directory(tmp_path):
    """A sweep file saved with a UTF-8 byte-order mark reads like a world file does; a folder is one line."""
    from conftest import world_text

    from robotsim.config import ConfigError
    from robotsim.sweep import load_sweep

    world = tmp_path / "w.toml"
    world.write_bytes(b"\xef\xbb\xbf" + world_text().encode())
    sweep = tmp_path / "s.toml"
    sweep.write_bytes(b"\xef\xbb\xbf" + b'world = "w.toml"\n[[axes]]\nkey = "controller.gain"\nvalues = [1.0, 2.0]\n')
    assert len(load_sweep(sweep).runs) == 2
    with pytest.raises(ConfigError, match=r"is a directory, not a sweep file$"):
        load_sweep(tmp_path)


# --------------------------------------------------------------------------- a cluster started by hand


@pytest.fixture
def hand_started_cluster(tmp_path):
    """`dask scheduler` and one `dask worker`, as a user starts them, the worker in a folder of its own (as on
    another machine: the sweep's files are not where it looks)."""
    pytest.importorskip("distributed")
    dask_cli = Path(sys.executable).parent / "dask"
    if not dask_cli.is_file():
        pytest.skip("the dask command line is not installed in this environment")
    elsewhere = tmp_path / "worker-home"
    elsewhere.mkdir()
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                  "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(scheduler_file)],
                                 cwd=elsewhere, env=env, **quiet)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        worker = subprocess.Popen([str(dask_cli), "worker", "--scheduler-file", str(scheduler_file), "--nthreads",
                                   "1", "--nworkers", "1", "--no-dashboard", "--local-directory", str(elsewhere)],
                                  cwd=elsewhere, env=env, **quiet)
        from distributed import Client

        with Client(scheduler_file=str(scheduler_file), timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
            address = client.scheduler.address
        yield address
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()


def test_a_module_law_runs_on_a_cluster_started_by_hand(tmp_path, hand_started_cluster, monkeypatch):
    """`kind = "finite_time:FiniteTime"` beside the world: the module travels with the tasks, so a worker whose
    working directory holds none of the sweep's files runs it (before, every run failed "no module")."""
    lab = tmp_path / "lab"
    lab.mkdir()
    for name in ("finite_time.toml", "finite_time.py"):
        (lab / name).write_text((ROOT / "examples" / name).read_text())
    (lab / "alpha.toml").write_text('world = "finite_time.toml"\n[set]\n"sim.duration" = 0.6\n'
                                    '[[axes]]\nkey = "controller.alpha"\nvalues = [0.5, 0.7]\n')
    monkeypatch.chdir(tmp_path)  # the sweep's paths are relative, as a user types them
    sweep = load_sweep("lab/alpha.toml")
    assert [module.name for module in sweep.modules] == ["finite_time"]
    said: list[str] = []
    outcome = run_sweep(sweep, tmp_path / "out", scheduler=hand_started_cluster, progress=False, info=said.append)
    import importlib.util

    # its address is printed only where the scheduler can serve the dashboard (the same environment's bokeh)
    assert any(m.startswith("dashboard: http") for m in said) == (importlib.util.find_spec("bokeh") is not None)
    assert not [m for m in said if "not available" in m]
    rows = read_runs(tmp_path / "out" / "runs.csv")
    assert [(row["status"], row["error"]) for row in rows] == [("ok", "")] * 2
    assert outcome.ok == 2 and {row["law"] for row in rows} == {"finite_time"}
    assert list(outcome.workers_ran.values()) == [2]  # the one worker there is
    recorded = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert recorded["sweep"]["law_modules"][0]["module"] == "finite_time"
