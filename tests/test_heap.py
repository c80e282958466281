"""robotsim.heap: a step's freed arrays stay in the process's heap (glibc), unless the user set malloc up."""

import os
import platform
import subprocess
import sys

import pytest

from conftest import ROOT

# A 16 MB array made and freed, then the resident set read: with glibc's defaults the block is a mapping of its
# own and goes back to the system when freed; with robotsim.heap's thresholds it stays in the heap for reuse.
PROBE = """
import sys, numpy as np
from robotsim.heap import keep_freed_arrays
kept = keep_freed_arrays() if sys.argv[1] == "keep" else False
def resident():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096
a = np.ones(2_000_000)
before_free = resident()
del a
print(int(kept), before_free - resident())
"""

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                                reason="glibc's malloc only")


def probe(mode: str, **env: str) -> tuple[bool, int]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True,
                         env={**clean, "PYTHONPATH": str(ROOT), **env}).stdout.split()
    return bool(int(out[0])), int(out[1])


def test_freed_arrays_stay_in_the_heap():
    kept, returned = probe("keep")
    assert kept and returned < 1 << 20  # the 16 MB stayed with the process
    kept, returned = probe("default")
    assert not kept and returned > 12 << 20  # glibc's default hands it back at once


def test_a_users_own_malloc_settings_are_left_alone():
    kept, returned = probe("keep", MALLOC_MMAP_THRESHOLD_="131072")
    assert not kept and returned > 12 << 20


# What a process hands back to the system of a freed 16 MB array after `setup` ran (robotsim.heap's thresholds
# keep it; glibc's defaults return it).
AFTER = """
import sys, numpy as np
import robotsim
world = "worlds/paper_fig9_rendezvous.toml"
{setup}
def resident():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096
a = np.ones(2_000_000)
before_free = resident()
del a
print(before_free - resident())
"""


def returned_after(setup: str) -> int:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", AFTER.format(setup=setup)], capture_output=True, text=True,
                         check=True, cwd=ROOT, env={**clean, "PYTHONPATH": str(ROOT)}).stdout
    return int(out.split()[-1])


def test_building_and_running_a_simulation_leaves_malloc_as_it_was():
    returned = returned_after("robotsim.Simulation(robotsim.load_world(world)).run(0.05)")
    assert returned > 12 << 20  # glibc's default: the freed block went back to the system


def test_the_command_line_keeps_freed_arrays():
    returned = returned_after("from robotsim.cli import main\nmain(['check', world])")
    assert returned < 1 << 20  # the command line set the thresholds: the 16 MB stayed with the process


def test_a_sweep_task_keeps_freed_arrays():
    returned = returned_after("from robotsim.sweep.task import run_task\n"
                              "run_task({'index': 0, 'world_text': open(world).read(), 'source': world, "
                              "'overrides': {'sim': {'duration': 0.05}}, 'logs': False})")
    assert returned < 1 << 20
