"""The compiled kernels keep every shipped world's trajectory, and a packed swarm is deterministic.

tests/data/reference_numpy.npz holds every world's poses over its first second as the numpy implementation
of sensing, the QP and the safety filter computed them (tests/data/record_reference.py says how it was made).
The compiled path does the same arithmetic in the same order (numpy's fused multiply-adds included), so on
this machine's kind of CPU the poses are the same bits; the test allows 1e-12 (m, rad).
"""

import sys

import numpy as np
import pytest

import robotsim

from conftest import ROOT, WORLDS

sys.path.insert(0, str(ROOT / "tests" / "data"))
from record_reference import record  # noqa: E402

REFERENCE = np.load(ROOT / "tests" / "data" / "reference_numpy.npz")
NAMES = sorted({key.split("/")[0] for key in REFERENCE.files})


def test_every_shipped_world_has_a_reference():
    assert NAMES == sorted(path.stem for path in WORLDS.glob("*.toml"))


@pytest.mark.parametrize("name", NAMES)
def test_compiled_path_matches_the_numpy_recording(name):
    steps, poses = record(WORLDS / f"{name}.toml")
    np.testing.assert_array_equal(steps, REFERENCE[f"{name}/steps"])
    np.testing.assert_allclose(poses, REFERENCE[f"{name}/poses"], rtol=0, atol=1e-12)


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
    for first, second in zip(*runs):
        np.testing.assert_array_equal(first, second)
