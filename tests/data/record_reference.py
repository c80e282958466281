"""Record the reference trajectories tests/test_determinism.py compares with: python record_reference.py OUT.npz

For every shipped world (worlds/*.toml), its poses (x, y, heading) at four instants of its first simulated
second (0.25, 0.5, 0.75, 1 s, rounded to control steps), for every robot of worlds up to 500 robots and an
even subset of ~500 robots of larger ones. reference_numpy.npz was made with the numpy implementation of the
safety filter, QP and sensing (commit f7da270, before the compiled kernels), run from a checkout of it:
    PYTHONPATH=OLD_CHECKOUT python tests/data/record_reference.py tests/data/reference_numpy.npz
The four random-placement worlds (crowd_rendezvous, showcase_proximity100, swarm_1000, swarm_10000) were
re-recorded the same way from commit 931a476 (f7da270's numpy filter, plus random placement keeping the
safety margin, which moved their starts), run from outside the repository so the old checkout is imported.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402

import robotsim  # noqa: E402

WORLDS = Path(__file__).resolve().parents[2] / "worlds"
INSTANTS = (0.25, 0.5, 0.75, 1.0)  # s
SUBSET = 500  # robots kept per world at most


def kept_robots(count: int) -> np.ndarray:
    """The robots whose poses are kept: all of them, or every k-th for large worlds."""
    return np.arange(0, count, max(1, -(-count // SUBSET)))


def record(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(instants, 3) steps and poses of one world over its first second: steps (K,), poses (K, R, 3)."""
    world = robotsim.load_world(path)
    sim = robotsim.Simulation(world, record=False)
    steps = sorted({max(1, round(t / world.sim.control_dt)) for t in INSTANTS})
    keep = kept_robots(world.robots.count)
    poses = []
    for step in range(1, steps[-1] + 1):
        sim.step()
        if step in steps:
            poses.append(sim.poses[keep].copy())
    return np.array(steps), np.array(poses)


def main(out: str) -> None:
    data = {}
    for path in sorted(WORLDS.glob("*.toml")):
        steps, poses = record(path)
        data[f"{path.stem}/steps"] = steps
        data[f"{path.stem}/poses"] = poses
        print(path.stem, len(steps), poses.shape, flush=True)
    np.savez_compressed(out, **data)


if __name__ == "__main__":
    main(sys.argv[1])
