"""Parameter sweeps: one world, many overrides and seeds, run on Dask (a local cluster or any cluster).

A sweep file names a world, the axes to vary and how many seeds per point; `load_sweep` resolves every run
and validates every resolved world before anything starts. `run_sweep` sends each run to a worker as the
world's TOML text plus its overrides (no shared file system; short runs in chunks of about two seconds,
one Dask task each), appends each finished run to `runs.csv` as it (or its chunk) ends, and writes
`sweep.json` (the resolved sweep, versions, machine, start and end). Run seeds derive from the sweep's seed
with `numpy.random.SeedSequence`, never from worker count or completion order, so the table is the same on
1 worker or 100.

The parts: `spec` (the sweep file resolved into runs), `task` (one run, or a chunk of runs, on a worker),
`table` (runs.csv), `engine` (where runs execute: this process, a LocalCluster, an existing cluster), `run`
(`run_sweep`), `worker` (what a sweep installs on the workers of a cluster it starts) and `plots` (`--plot`).
"""

from .engine import QUIET_CLUSTER, _Engine, default_workers, quiet_cluster_config
from .run import SweepOutcome, SweepProgress, run_sweep
from .spec import DEFAULT_METRICS, MODES, Axis, Run, Sweep, load_sweep, loads_sweep
from .table import FIXED_HEAD, FIXED_TAIL, RunTable, read_runs
from .task import CPU_SKIP, SweepInterrupted, _warm_up, run_task

__all__ = [
    "CPU_SKIP",
    "DEFAULT_METRICS",
    "FIXED_HEAD",
    "FIXED_TAIL",
    "MODES",
    "QUIET_CLUSTER",
    "Axis",
    "Run",
    "RunTable",
    "Sweep",
    "SweepInterrupted",
    "SweepOutcome",
    "SweepProgress",
    "_Engine",
    "_warm_up",
    "default_workers",
    "load_sweep",
    "loads_sweep",
    "quiet_cluster_config",
    "read_runs",
    "run_sweep",
    "run_task",
]
