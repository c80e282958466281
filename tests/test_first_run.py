"""The first run after an install: it says at once that it compiles, the cache it fills serves every later
process (sweep workers included), and it lives in numba's user-wide directory when the package's is read-only."""

import json
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from conftest import WORLDS

NOTICE = "robotsim: compiling the simulator's kernels, once per install"


def _robotsim(*args: str) -> list[str]:
    return [sys.executable, "-m", "robotsim", *args]


def _cache_files(directories) -> dict[str, int]:
    """Every cache file (index .nbi and data .nbc) under `directories`, with its modification time (ns)."""
    files = {}
    for directory in directories:
        for path in Path(directory).glob("*.nb[ic]"):
            files[str(path)] = path.stat().st_mtime_ns
    return files


def _kernel_cache_dirs() -> set[str]:
    import robotsim.kernels
    from robotsim._jit import cache_dirs

    return cache_dirs(os.path.dirname(robotsim.kernels.__file__))


def _warm(world: Path, seconds: float = 0.1) -> None:
    """Compile (or load) what a run of `world` needs, in this process, into the cache later processes read."""
    import robotsim

    robotsim.Simulation(robotsim.load_world(world), record=False).run(seconds)


def _until_compiling(proc: subprocess.Popen, cache: Path) -> None:
    """Wait until `proc` wrote its first compiled kernel into `cache` (the compile is under way), or ended."""
    deadline = time.monotonic() + 600
    while not list(cache.rglob("*.nbi")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)


@pytest.mark.parametrize("quiet", [False, True])
def test_a_run_on_an_empty_cache_says_before_compiling_that_it_compiles(tmp_path, quiet):
    """On an empty compile cache the first line on stderr, written before the first kernel is compiled, says
    what is happening and that it happens once; -q says nothing. The run is stopped once compiling is under
    way (the whole compile is not waited for)."""
    cache = tmp_path / "empty"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    args = _robotsim("run", "paper_fig9_rendezvous", "--no-video", *(["-q"] if quiet else []))
    proc = subprocess.Popen(args, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        if not quiet:
            first = proc.stderr.readline()
            assert not list(cache.rglob("*.nbi"))  # said before anything was compiled
            assert first.startswith(NOTICE) and re.search(r"\(about \d+ s( on two cores)?\)", first), first
        _until_compiling(proc, cache)
        assert proc.poll() is None  # still compiling: the notice was not a summary's afterthought
    finally:
        proc.terminate()
        _, rest = proc.communicate(timeout=120)
    assert "compiling" not in rest


def test_a_run_on_a_warm_cache_says_nothing_of_compiling(tmp_path):
    _warm(WORLDS / "paper_fig9_rendezvous.toml")
    done = subprocess.run(_robotsim("run", "paper_fig9_rendezvous", "--no-video", "--set", "sim.duration=0.2"),
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "compiling" not in done.stderr, done.stderr


def test_sweep_workers_load_the_kernels_a_run_compiled(tmp_path):
    """After a run compiled the kernels, a sweep's two worker processes load them: no cache file is written."""
    sweep = tmp_path / "period.toml"
    sweep.write_text(textwrap.dedent(f"""
        world = "{WORLDS / 'future_period.toml'}"
        seed = 1
        seeds = 1
        mode = "grid"
        [set]
        "sim.duration" = 0.3
        [[axes]]
        key = "controller.period"
        values = [0.02, 0.04]
    """))

    def sweep_into(out: str) -> None:
        done = subprocess.run(_robotsim("sweep", str(sweep), "--workers", "2", "-o", str(tmp_path / out), "-q"),
                              cwd=tmp_path, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr

    sweep_into("first")  # compiles whatever the workers' warm-up and runs need that is not cached yet
    before = _cache_files(_kernel_cache_dirs())
    assert before
    sweep_into("again")
    assert _cache_files(_kernel_cache_dirs()) == before
    assert json.loads((tmp_path / "again" / "sweep.json").read_text())


CALLER = """
from robotsim._jit import njit


@njit
def twice(x):
    return 2.0 * x
"""

RUN = """
import json, os, sys
sys.path.insert(0, sys.argv[1])
import pkg.caller as caller
from robotsim._jit import cache_dirs, is_compiled
package = os.path.dirname(caller.__file__)
before = is_compiled(package)
answer = caller.twice(3.0)
print(json.dumps({"answer": answer, "hits": sum(caller.twice.stats.cache_hits.values()), "before": before,
                  "dirs": sorted(cache_dirs(package))}))
"""


def test_a_read_only_package_caches_in_numbas_user_wide_directory(tmp_path):
    """Where the package's __pycache__ cannot be written (site-packages owned by another user: here a file in
    its place, which stops root too), the kernels cache under XDG_CACHE_HOME/numba, and the next process
    loads them from there."""
    package = tmp_path / "site" / "pkg"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "caller.py").write_text(CALLER)
    (package / "__pycache__").write_text("not a directory")
    env = {key: value for key, value in os.environ.items() if key != "NUMBA_CACHE_DIR"}
    env.update(XDG_CACHE_HOME=str(tmp_path / "user-cache"), PYTHONDONTWRITEBYTECODE="1")

    def run():
        done = subprocess.run([sys.executable, "-c", RUN, str(package.parent)], env=env, capture_output=True,
                              text=True, timeout=300, check=True)
        return json.loads(done.stdout)

    first, second = run(), run()
    assert first["answer"] == second["answer"] == 6.0
    assert (first["before"], first["hits"]) == (False, 0)
    assert (second["before"], second["hits"]) == (True, 1)
    assert first["dirs"] == second["dirs"] and len(first["dirs"]) == 1
    assert Path(first["dirs"][0]).is_relative_to(tmp_path / "user-cache" / "numba")
    assert list(Path(first["dirs"][0]).glob("caller.twice-*.nbi"))


def test_the_notice_is_not_given_once_a_world_ran():
    """compiled() answers from the cache on disk, which decides the notice: True once a run compiled the
    kernels, so robotsim.precompile.in_background yields no notice."""
    from robotsim.kernels import compiled
    from robotsim.precompile import in_background

    _warm(WORLDS / "paper_fig9_rendezvous.toml")
    assert compiled()
    with in_background() as notice:
        assert notice is None


SIGNATURES = """
import json, sys, types
import robotsim
import robotsim.kernels
from robotsim._jit import signatures

robotsim.Simulation(robotsim.load_world(sys.argv[1])).run(0.2)
counts = {}
for module in list(sys.modules.values()):
    if isinstance(module, types.ModuleType) and module.__name__.startswith("robotsim.kernels."):
        for name, value in vars(module).items():
            if signatures(value):
                counts[f"{module.__name__}.{name}"] = len(signatures(value))
print(json.dumps(counts))
"""


@pytest.mark.slow  # a whole compile on an empty cache: half a minute on a quiet 2-core machine
def test_a_run_compiles_each_kernel_for_one_signature(tmp_path):
    """On an empty cache (so that the kernels called only from other kernels are compiled too, not only loaded
    as part of their callers), every kernel a run of Fig. 9 calls is compiled for one set of argument types: no
    kernel compiles twice, e.g. once more for a read-only or strided view of the same arrays, or once for calls
    from Python and once for calls from other kernels."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}
    done = subprocess.run([sys.executable, "-c", SIGNATURES, str(WORLDS / "paper_fig9_rendezvous.toml")],
                          capture_output=True, text=True, timeout=900, check=True, env=env)
    counts = json.loads(done.stdout)
    assert len(counts) > 20  # the step's kernels and their callees, not an empty listing
    assert {name: count for name, count in counts.items() if count != 1} == {}
