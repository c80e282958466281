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


def fresh(code: str) -> str:
    """stdout of `code` run in a fresh interpreter on this source tree."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), SDL_VIDEODRIVER="dummy"))
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1]


def test_a_small_graphs_analysis_and_predictions_load_no_scipy():
    # the start-up analysis of a run (connectivity, spectrum, consensus weights, the summary's predictions) of
    # a small fixed graph is numpy alone; scipy.sparse with csgraph and linalg would cost ~0.2 s of CPU to load
    code = ("import sys\nfrom robotsim.config import load\nfrom robotsim.graph import analyze, components, "
            "static_topology\nfrom robotsim.laws import make_law\nfrom robotsim.theory import bounds, is_symmetric,"
            " predicted_rate\nfor name in ('paper_fig9_rendezvous', 'future_unbalanced', 'paper_fig6_robot2_moves',"
            " 'showcase_ring30'):\n    world = load(f'worlds/{name}.toml')\n"
            "    topology = static_topology(world.graph, world.robots.count, world.seed)\n"
            "    report = analyze(topology)\n    assert report.consensus_weights is not None, name\n"
            "    components(topology, 'strong')\n"
            "    b = bounds(report, make_law(world).consensus_gain(), is_symmetric(topology))\n"
            "    predicted_rate(report.spectrum, 1.0, world.sim.control_dt)\n"
            "print(sorted({m for m in sys.modules if m.split('.')[0] in ('scipy', 'networkx')}))")
    assert fresh(code) == "[]"


def test_a_run_of_a_small_world_loads_no_sparse_graph_routines_pygame_or_imageio(tmp_path):
    # scipy.sparse itself may come with sensing's KD-tree; its graph and linear-algebra parts must not
    status, heavy = modules_after("run", "worlds/paper_fig9_rendezvous.toml", "--no-video", "-q", "--summary",
                                  str(tmp_path / "summary.json"))
    assert status == 0 and not {"pygame", "imageio", "imageio_ffmpeg", "matplotlib", "networkx"} & set(heavy)
    code = ("import sys\nfrom robotsim.cli import main\nassert main(['run', 'worlds/paper_fig9_rendezvous.toml', "
            f"'--no-video', '-q', '--summary', {str(tmp_path / 'again.json')!r}]) == 0\n"
            "print(sorted(m for m in ('scipy.sparse.csgraph', 'scipy.sparse.linalg') if m in sys.modules))")
    assert fresh(code) == "[]"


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


def test_loading_the_kernels_skips_numbas_blas_probe_and_leaves_numbas_linear_algebra_working():
    # numba's target set-up probes for BLAS by importing scipy.linalg (~0.13 s of CPU); robotsim._jit answers
    # that one probe "no BLAS" (its kernels call none), and numba's np.dot still works in other code after
    code = ("import sys\nimport numpy as np\nfrom robotsim import kernels\n"
            "offsets, order = kernels.group_by(np.array([1, 0, 1]), 2)\nassert offsets.tolist() == [0, 1, 3]\n"
            "skipped = 'scipy.linalg' not in sys.modules\nimport numba\nimport scipy.linalg\n"
            "from robotsim._jit import _BLAS_HOOK\n"
            "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
            "print(skipped, _BLAS_HOOK in sys.meta_path, dot(np.ones(3), np.arange(3.0)))")
    assert fresh(code) == "True False 3.0"


def test_the_blas_probe_hook_lets_any_other_import_of_scipy_linalg_through():
    code = ("import sys\nimport robotsim.kernels\nfrom robotsim._jit import _BLAS_HOOK\nhooked = _BLAS_HOOK in sys.meta_path\n"
            "import scipy.linalg\nprint(hooked, _BLAS_HOOK in sys.meta_path, scipy.linalg.solve([[2.0]], [4.0])[0])")
    assert fresh(code) == "True False 2.0"
