"""Start-up: validating a world file loads no simulation machinery (nothing here is timed)."""

import os
import subprocess
import sys

from conftest import ROOT

HEAVY = ("scipy", "networkx", "pymunk", "pygame", "imageio", "imageio_ffmpeg", "numba", "matplotlib")


def modules_after(*arguments: str) -> tuple[int, list[str]]:
    """Exit status of `robotsim ARGUMENTS` in a fresh interpreter, and the heavy packages it imported."""
    code = ("import sys\nfrom robotsim.cli import main\nstatus = main(sys.argv[1:])\n"
            f"print(status, sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    env = dict(os.environ, PYTHONPATH=str(ROOT), SDL_VIDEODRIVER="dummy")
    done = subprocess.run([sys.executable, "-c", code, *arguments], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    status, heavy = done.stdout.strip().splitlines()[-1].split(" ", 1)
    return int(status), eval(heavy)


def test_check_imports_no_scipy_networkx_pymunk_pygame_imageio_or_numba():
    status, heavy = modules_after("check", "worlds/paper_fig9_rendezvous.toml", "worlds/head_on_ring.toml",
                                  "worlds/future_delay.toml")
    assert status == 0 and heavy == []


def test_checking_proximity_graphs_and_random_placement_up_to_200_robots_loads_no_scipy():
    # the graph at t = 0 for the stability warnings and the overlap check take all pairs with numpy up to 200
    # robots (showcase_proximity100: 100 robots placed at random on a proximity graph)
    status, heavy = modules_after("check", "worlds/future_dropout.toml", "worlds/future_flocking.toml",
                                  "worlds/showcase_proximity100.toml")
    assert status == 0 and heavy == []


def test_checking_a_random_graph_loads_networkx_only_to_draw_it():
    # check's stability warnings need the graph at t = 0; an Erdos-Renyi graph is drawn by networkx's seeded
    # generator (the one the simulation uses), its spectrum by numpy
    status, heavy = modules_after("check", "worlds/crowd_rendezvous.toml")
    assert status == 0 and heavy == ["networkx"]


def test_checking_a_randomly_placed_swarm_needs_only_scipys_kd_tree():
    # random placement of 1000 robots and its overlap check use a KD-tree; nothing else heavy is loaded
    status, heavy = modules_after("check", "worlds/swarm_1000.toml")
    assert status == 0 and heavy == ["scipy"]


def test_import_robotsim_is_light_and_the_simulation_loads_on_first_use():
    code = ("import sys, robotsim\nlight = 'pymunk' not in sys.modules and 'numba' not in sys.modules\n"
            "from robotsim import Simulation\nprint(light, Simulation.__module__, 'pymunk' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["True", "robotsim.simulation", "True"]


def test_a_run_still_imports_what_it_uses(tmp_path):
    status, heavy = modules_after("run", "worlds/paper_fig6_robot2_moves.toml", "--no-video", "-q", "--summary",
                                  str(tmp_path / "summary.json"))
    assert status == 0 and {"scipy", "pymunk", "numba"} <= set(heavy) and "pygame" not in heavy


def test_the_command_line_runs_blas_on_one_thread_unless_told_otherwise():
    # OpenBLAS starts a thread per core as numpy loads (tens of ms of every command); no step uses BLAS
    code = ("import os, sys\nfrom robotsim.__main__ import main\n"
            "assert main(['check', '-q', 'worlds/paper_fig9_rendezvous.toml']) == 0\n"
            "print(os.environ.get('OPENBLAS_NUM_THREADS'))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    for given, expected in ((None, "1"), ("3", "3")):
        run_env = dict(env, PYTHONPATH=str(ROOT), **({} if given is None else {"OPENBLAS_NUM_THREADS": given}))
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                              env=run_env)
        assert done.returncode == 0, done.stderr
        assert done.stdout.split()[-1] == expected


def test_check_imports_neither_numpy_ma_nor_the_error_wording_modules():
    # numpy.ma is a tenth of numpy's import time (np.unique of complex values imports it); traceback and
    # sysconfig serve only the wording of a law's error
    code = ("import sys\nfrom robotsim.cli import main\nstatus = main(sys.argv[1:])\n"
            "print(status, sorted({'numpy.ma', 'traceback', 'sysconfig'} & set(sys.modules)))")
    env = dict(os.environ, PYTHONPATH=str(ROOT), SDL_VIDEODRIVER="dummy")
    done = subprocess.run([sys.executable, "-c", code, "check", "worlds/paper_fig9_rendezvous.toml",
                           "worlds/future_delay.toml"], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "0 []"
