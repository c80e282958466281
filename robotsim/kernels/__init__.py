"""robotsim's compiled kernels (numba), by domain; the stages call them, one call per step for all robots.

| module | kernels |
|---|---|
| `qp` | the exact box-and-half-plane QP (Seidel's method), one robot at a time |
| `safety` | the barrier half-planes and the safety filter (slide, deadlock rule, unicycle projection) |
| `neighbours` | the Verlet list's build (every pair or a cell grid), radius queries over it, clearances |
| `frames` | measurements: neighbours, walls and own motion in each robot's own frame |
| `physics` | the exchange with pymunk's batched reads and writes, unicycle commands |
| `graphs` | the measured graph's counts and its directed spanning tree |
| `laws` | the rendezvous estimator's step, the convergence test's numbers |
| `vision` | cameras: the field-of-view cone and line of sight over edges |
| `common` | grouping by value, angle wrapping, complex turns |

Every kernel compiles on its first call and is cached on disk (robotsim._jit). The names below are the
package's interface; callers import them from here.
"""

import os

from .._jit import is_compiled
from .common import group_by
from .frames import (
    graph_measurements,
    into_receiver_frames,
    odometry,
    own_motion,
    sensed_measurements,
    wall_measurements,
    wall_offsets,
)
from .graphs import graph_counts
from .laws import point_condition, rendezvous_rates, rendezvous_step, rms_disagreement, spread_and_speed
from .neighbours import (
    SCAN_LIMIT,
    largest_move_squared,
    nearest_centre_gap,
    pairs_by_grid,
    pairs_by_scan,
    pairs_within_radius,
    radius_queries,
    radius_queries_bounded,
    smallest_clearance,
    smallest_clearance_within,
)
from .physics import command_saturation, unicycle_commands, unpack_robots, unpack_state, velocity_records
from .qp import PARALLEL, TOLERANCE, solve_one
from .safety import (
    AHEAD_SLOPE,
    DEADLOCK_FLOOR,
    DEADLOCK_KEPT,
    GOAL_TAKEN,
    POCKET_STEP,
    barrier_constraints,
    filter_commands,
)
from .vision import camera_view

__all__ = [
    "AHEAD_SLOPE", "DEADLOCK_FLOOR", "DEADLOCK_KEPT", "GOAL_TAKEN", "PARALLEL", "POCKET_STEP", "TOLERANCE",
    "barrier_constraints", "camera_view", "command_saturation", "filter_commands", "graph_counts",
    "graph_measurements", "group_by", "into_receiver_frames", "largest_move_squared", "nearest_centre_gap",
    "odometry", "own_motion", "SCAN_LIMIT", "pairs_by_grid", "pairs_by_scan", "pairs_within_radius",
    "point_condition", "radius_queries", "radius_queries_bounded", "rendezvous_rates", "rendezvous_step",
    "rms_disagreement", "sensed_measurements", "smallest_clearance", "smallest_clearance_within", "solve_one",
    "spread_and_speed", "unicycle_commands", "unpack_robots", "unpack_state", "velocity_records",
    "wall_measurements", "wall_offsets", "COMPILE_SECONDS", "COMPILE_SECONDS_TWO_CORES", "compile_message",
    "compiled",
]


COMPILE_SECONDS = 15  # s, about what a first run takes to compile its kernels on one core of a quiet machine
COMPILE_SECONDS_TWO_CORES = 9  # s, the same with robotsim.precompile's second process compiling beside it


def compiled() -> bool:
    """Whether this build's kernels are on disk already (a run loads them instead of compiling them)."""
    return is_compiled(os.path.dirname(__file__))


def compile_message(two_cores: bool = False) -> str:
    """The line a run prints before it compiles the kernels (once per install: compiling prints nothing itself
    and takes a while). `two_cores`: a second process compiles beside the run (robotsim.precompile)."""
    seconds = COMPILE_SECONDS_TWO_CORES if two_cores else COMPILE_SECONDS
    return (f"robotsim: compiling the simulator's kernels, once per install (about {seconds} s"
            f"{' on two cores' if two_cores else ''}); later runs start at once")
