"""Same world, same seed, same installed build -> identical bits: in one process, across processes, and with one
or two sweep workers. Across refactors, behaviour is held to the golden summaries (tests/test_golden.py)."""

import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest
import robotsim

from conftest import ROOT, WORLDS


def packed_world(seed: int) -> str:
    """1000 robots dropped at random at 0.3 m^2 each: from the first step most brake and some are blocked."""
    side = (1000 * 0.3) ** 0.5
    return f"""
name = "packed 1000"
seed = {seed}
[sim]
dt = 0.01
control_dt = 0.01
duration = 1.0
[arena]
width = {side}
height = {side}
[robot]
radius = 0.1
max_speed = 0.5
max_turn_rate = 4.0
[[robots]]
count = 1000
placement = {{ kind = "random" }}
heading = "random"
[graph]
kind = "proximity"
radius = 2.0
[controller]
kind = "rendezvous"
[safety]
enabled = true
"""


def test_same_seed_same_bits_in_a_packed_1000_robot_swarm():
    world = robotsim.loads_world(packed_world(3), source="packed.toml")
    runs = []
    for _ in range(2):
        sim = robotsim.Simulation(world, record=False)
        active = blocked = 0.0
        for _ in range(25):
            sim.step()
            active = max(active, sim.safety.active_fraction)
            blocked = max(blocked, sim.safety.blocked_fraction)
        runs.append((sim.poses.copy(), sim.speed_command.copy(), sim.turn_command.copy()))
        assert active > 0.5 and blocked > 0  # the filter and its deadlock rule are doing the work here
    for first, second in zip(*runs, strict=True):
        np.testing.assert_array_equal(first, second)


# A world of each kind of step: noisy, delayed and lossy sensing on a switching graph with the safety filter on,
# and a sampled law; its fingerprint is the bits of every pose and command after `STEPS` control steps.
FINGERPRINTED = ("future_dropout", "future_delay", "future_period", "crowd_rendezvous")
STEPS = 120
FINGERPRINT = f"""
import hashlib, sys
import robotsim
sim = robotsim.Simulation(robotsim.load_world(sys.argv[1]), record=False)
digest = hashlib.sha256()
for _ in range({STEPS}):
    sim.step()
    for array in (sim.poses, sim.speed_command, sim.turn_command):
        digest.update(array.tobytes())
print(digest.hexdigest())
"""


def fingerprint_here(path) -> str:
    sim = robotsim.Simulation(robotsim.load_world(path), record=False)
    digest = hashlib.sha256()
    for _ in range(STEPS):
        sim.step()
        for array in (sim.poses, sim.speed_command, sim.turn_command):
            digest.update(array.tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("name", FINGERPRINTED)
def test_same_bits_in_this_process_and_in_two_fresh_processes(name):
    path = WORLDS / f"{name}.toml"
    env = {**os.environ, "PYTHONHASHSEED": "random"}
    fresh = [subprocess.run([sys.executable, "-c", FINGERPRINT, str(path)], capture_output=True, text=True,
                            check=True, env=env, cwd=ROOT).stdout.strip() for _ in range(2)]
    assert fresh[0] == fresh[1] == fingerprint_here(path) == fingerprint_here(path)


@pytest.mark.slow
def test_one_and_two_sweep_workers_give_the_serial_table_bit_for_bit(tmp_path):
    """A sweep's numbers do not depend on how many workers ran it (runs.csv holds floats at full precision)."""
    from robotsim.sweep import load_sweep, read_runs, run_sweep

    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(f"""
world = "{(WORLDS / 'future_dropout.toml').as_posix()}"
seed = 11
seeds = 2
[set]
"sim.duration" = 2.0
[[axes]]
key = "controller.gain"
values = [0.5, 1.0]
""")
    timings = ("wall_time", "step_time_median", "step_time_max", "step_cpu_median", "step_cpu_max")
    tables = []
    for name, engine in (("serial", {"serial": True}), ("one", {"workers": 1}), ("two", {"workers": 2})):
        run_sweep(load_sweep(sweep_file), tmp_path / name, progress=False, dashboard=False, **engine)
        rows = read_runs(tmp_path / name / "runs.csv")
        tables.append([{k: v for k, v in row.items() if k not in timings} for row in rows])
    assert len(tables[0]) == 4 and all(row["status"] == "ok" for row in tables[0])
    assert tables[1] == tables[0] and tables[2] == tables[0]
