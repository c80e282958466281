"""The second compiling process of a first run (robotsim.precompile): what it compiles is what runs call, a run
loads what it compiled, it starts only where it helps, and it never outlives the run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numba.core.types as nt
import pytest
from robotsim.kernels.signatures import SIGNATURES
from robotsim.precompile import parse, spell

from conftest import WORLDS

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("numba_type", [
    nt.float64[:, ::1], nt.float64[::1], nt.float64[:, :], nt.int32[::1], nt.float64[::1, :],
    nt.Array(nt.float64, 2, "C", readonly=True), nt.Array(nt.bool_, 1, "A", readonly=True),
    nt.Array(nt.float64, 1, "C", aligned=False), nt.boolean, nt.float64, nt.int64, nt.complex128,
], ids=str)
def test_a_spelled_type_parses_back_to_itself(numba_type):
    assert parse(spell(numba_type)) == numba_type


def test_every_listed_entry_names_a_kernel_and_types_numba_reads():
    import robotsim.kernels

    assert len(SIGNATURES) >= 15  # the step's kernels, not an empty table
    assert len({name for name, _ in SIGNATURES}) == len(SIGNATURES)  # one set of types per kernel
    for name, spelled in SIGNATURES:
        assert hasattr(getattr(robotsim.kernels, name), "compile"), name
        assert all(isinstance(parse(text), nt.Type) for text in spelled), name


def test_a_kernel_is_taken_by_one_process_and_the_other_waits_for_it_in_the_cache(tmp_path):
    """The run reaching a kernel the other process took waits until that one says it is in the cache; a kernel
    nobody took, the run takes (and the other process then skips); a later signature does not wait again."""
    import threading

    from robotsim.precompile import Claims, waiting_for

    class Running:  # the other process, still at work
        def poll(self):
            return None

    claims = Claims(str(tmp_path))
    hook = waiting_for(claims, Running())
    assert claims.take("filter_commands")  # the other process is compiling it
    waiter = threading.Thread(target=hook, args=("filter_commands",))
    waiter.start()
    waiter.join(0.3)
    assert waiter.is_alive()  # waits rather than compile it a second time
    claims.finish("filter_commands")
    waiter.join(5)
    assert not waiter.is_alive()
    hook("rendezvous_step")  # nobody's yet: the run takes it at once
    assert not claims.take("rendezvous_step")  # and the other process finds it taken
    hook("rendezvous_step")  # a second signature of it: no wait


def test_the_run_stops_waiting_when_the_other_process_ends(tmp_path):
    from robotsim.precompile import Claims, waiting_for

    class Ended:
        def poll(self):
            return -9

    claims = Claims(str(tmp_path))
    assert claims.take("filter_commands")  # taken, never finished: the process was killed
    waiting_for(claims, Ended())("filter_commands")  # returns: the run compiles it itself


# In a fresh process on the cache given by NUMBA_CACHE_DIR: compile one listed kernel as the background process
# does, or call it as a run does, and say whether the call loaded it from the cache.
ONE_KERNEL = """
import json, sys
import numpy as np
import robotsim.kernels
from robotsim.kernels.signatures import SIGNATURES
from robotsim.precompile import compile_listed

entry = next(entry for entry in SIGNATURES if entry[0] == "largest_move_squared")
if sys.argv[1] == "compile":
    print(json.dumps({"done": compile_listed([entry])}))
else:  # what the neighbour list asks of it: current positions (a view of the state) against its anchor
    positions = np.zeros((4, 3))[:, :2]
    robotsim.kernels.largest_move_squared(positions, np.ones((4, 2)))
    print(json.dumps({"hits": sum(robotsim.kernels.largest_move_squared.stats.cache_hits.values())}))
"""


def _one_kernel(mode: str, cache: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", ONE_KERNEL, mode], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}, check=True)
    return json.loads(done.stdout)


def test_a_kernel_compiled_from_the_table_is_what_a_later_call_loads(tmp_path):
    """The listed types are those a real call has: a kernel compiled from the table in one process is loaded,
    not compiled again, when another process calls it as the step does."""
    cache = tmp_path / "cache"
    assert _one_kernel("call", tmp_path / "empty")["hits"] == 0  # a fresh cache loads nothing
    assert _one_kernel("compile", cache)["done"] == 1
    assert _one_kernel("call", cache)["hits"] == 1


# In a fresh process on an empty cache: what in_background yields, whether it started a process and how many
# idle cores it saw, on the cores given (os.sched_setaffinity), then the process's fate when the block ends.
BLOCK = """
import json, os, sys
import robotsim.precompile as precompile
os.sched_setaffinity(0, {int(core) for core in sys.argv[1].split(",")})
started, idle = [], []
start, idle_cores = precompile.start, precompile.idle_cores
precompile.start = lambda *args: started.append(start(*args)) or started[-1]
precompile.idle_cores = lambda: idle.append(idle_cores()) or idle[-1]
with precompile.in_background() as notice:
    pid = started[0].pid if started and started[0] is not None else None
print(json.dumps({"notice": notice, "pid": pid, "after": None if pid is None else started[0].poll(),
                  "idle": idle[0] if idle else None}))
"""


def _block(cores: str, cache: Path, switch: str | None = None) -> dict:
    env = {key: value for key, value in os.environ.items() if key != "ROBOTSIM_SECOND_COMPILER"}
    env["NUMBA_CACHE_DIR"] = str(cache)
    if switch is not None:
        env["ROBOTSIM_SECOND_COMPILER"] = switch
    done = subprocess.run([sys.executable, "-c", BLOCK, cores], capture_output=True, text=True, timeout=300,
                          env=env, check=True)
    return json.loads(done.stdout)


TWO_CORES = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")


@TWO_CORES
def test_two_idle_cores_start_the_second_compiler_and_the_block_stops_it(tmp_path):
    result = _block("0,1", tmp_path / "empty")
    if result["idle"] is not None and result["idle"] < 1.5:
        pytest.skip(f"the machine was busy ({result['idle']:.1f} cores idle): no second compiler, rightly")
    assert result["pid"] is not None
    assert "on two cores" in result["notice"]
    assert result["after"] is not None  # killed and reaped when the block ended
    assert not Path(f"/proc/{result['pid']}").exists()


@TWO_CORES
def test_the_second_compiler_can_be_switched_off_or_on_whatever_the_machine_does(tmp_path):
    off = _block("0,1", tmp_path / "empty", "off")
    assert off["pid"] is None and off["idle"] is None  # not even the 0.1 s look at the machine
    assert "two cores" not in off["notice"]
    on = _block("0,1", tmp_path / "empty", "on")
    assert on["pid"] is not None and on["idle"] is None
    assert "on two cores" in on["notice"]
    assert _block("0", tmp_path / "empty", "on")["pid"] is None  # one usable core: nothing to run it on


def test_one_core_compiles_in_the_run_alone_and_says_how_long_that_takes(tmp_path):
    result = _block("0", tmp_path / "empty")
    assert result["pid"] is None
    assert result["notice"].startswith("robotsim: compiling") and "two cores" not in result["notice"]


@TWO_CORES
def test_a_machine_busy_with_other_work_gets_no_second_compiler(tmp_path):
    """Every core busy with another process: the second compiler would only share the run's core."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 1)]
    try:
        time.sleep(0.3)  # running, not starting
        result = _block("0,1", tmp_path / "empty")
    finally:
        for process in busy:
            process.kill()
            process.wait()
    assert result["idle"] is not None and result["idle"] < 1.5
    assert result["pid"] is None
    assert "two cores" not in result["notice"]


def _background_compilers(cache: Path) -> list[int]:
    """The robotsim.precompile processes running on `cache` (read from /proc)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            cmdline = (proc / "cmdline").read_bytes()
            environ = (proc / "environ").read_bytes()
        except OSError:
            continue
        if b"robotsim.precompile" in cmdline and f"NUMBA_CACHE_DIR={cache}".encode() in environ:
            found.append(int(proc.name))
    return found


@TWO_CORES
def test_a_run_stopped_while_compiling_leaves_no_compiler_behind(tmp_path):
    """SIGTERM to a first run while both processes compile: the run ends with its one line and status 143, and
    the second compiler is gone with it."""
    cache = tmp_path / "empty"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "ROBOTSIM_SECOND_COMPILER": "on"}  # busy machine or not
    proc = subprocess.Popen([sys.executable, "-m", "robotsim", "run", "paper_fig9_rendezvous", "--no-video"],
                            cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline().startswith("robotsim: compiling")
        deadline = time.monotonic() + 120
        while not _background_compilers(cache) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _background_compilers(cache)
        proc.send_signal(signal.SIGTERM)
        _, rest = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 143, rest
    assert rest.strip().splitlines()[-1].startswith("robotsim: terminated"), rest
    assert _background_compilers(cache) == []


ORPHAN = """
import os, pathlib, signal, sys, time
import robotsim.precompile as precompile
process = precompile.start()
print(process.pid, flush=True)
cache = pathlib.Path(os.environ["NUMBA_CACHE_DIR"])
deadline = time.monotonic() + 120
while not list(cache.rglob("*.nbi")) and time.monotonic() < deadline:
    time.sleep(0.05)
os.kill(os.getpid(), signal.SIGKILL)  # the run dies with its compiler at work: no clean-up runs
"""


@pytest.mark.slow  # waits for the compiler to finish a kernel: a few seconds of compiling
@TWO_CORES
def test_the_second_compiler_stops_between_kernels_once_its_run_is_gone(tmp_path):
    """A run killed outright (SIGKILL: no clean-up) leaves its compiler, which stops after the kernel it is at."""
    cache = tmp_path / "empty"
    done = subprocess.run([sys.executable, "-c", ORPHAN], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(cache), "ROBOTSIM_SECOND_COMPILER": "on"})
    assert done.returncode == -signal.SIGKILL
    pid = int(done.stdout)
    deadline = time.monotonic() + 120
    while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not Path(f"/proc/{pid}").exists()
    compiled = [path for path in cache.rglob("*.nbi") if ".callee." not in path.name]  # called from Python
    assert 0 < len(compiled) < len(SIGNATURES)  # it stopped early, not at the end of the table


COLD_RUN = """
import json, sys
import robotsim.cli, robotsim.kernels
status = robotsim.cli.main(["run", sys.argv[1], "--no-video", "-q", "--summary", sys.argv[2]])
loaded = sorted(name for name, value in vars(robotsim.kernels).items()
                if hasattr(value, "stats") and sum(value.stats.cache_hits.values()))
print(json.dumps({"status": status, "loaded": loaded}))
"""


@pytest.mark.slow  # a whole first run's compile on an empty cache
@TWO_CORES
def test_a_first_run_loads_what_the_second_compiler_made_and_computes_the_same(tmp_path):
    """On an empty cache Fig. 9's run loads some kernels the second process compiled (nothing else could have
    put them in an empty cache), and its summary is the one a run on the warm cache gives."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty"), "ROBOTSIM_SECOND_COMPILER": "on"}
    world = str(WORLDS / "paper_fig9_rendezvous.toml")

    def run(out: str) -> dict:
        done = subprocess.run([sys.executable, "-c", COLD_RUN, world, str(tmp_path / out)], capture_output=True,
                              text=True, timeout=900, env=env, check=True)
        return json.loads(done.stdout)

    cold = run("cold.json")
    assert cold["status"] == 0
    assert cold["loaded"]
    warm = run("warm.json")
    assert len(warm["loaded"]) > len(cold["loaded"])
    summaries = [json.loads((tmp_path / name).read_text()) for name in ("cold.json", "warm.json")]
    for summary in summaries:
        summary.pop("wall_time")
    assert summaries[0] == summaries[1]


@pytest.mark.slow  # runs every shipped world for a few seconds, each in a process of its own
def test_the_table_lists_what_the_shipped_worlds_call():
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "signatures.py"), "--check"], capture_output=True,
                          text=True, timeout=1800)
    assert done.returncode == 0, done.stderr


def test_run_by_hand_it_stops_on_ctrl_c_in_one_line(tmp_path):
    """`python -m robotsim.precompile` alone (compiling the whole list ahead of any run) stops on SIGINT like
    every robotsim command: one line, status 130, no traceback."""
    cache = tmp_path / "empty"
    proc = subprocess.Popen([sys.executable, "-m", "robotsim.precompile"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "NUMBA_CACHE_DIR": str(cache)})
    try:
        deadline = time.monotonic() + 120
        while not list(cache.rglob("*.nbi")) and time.monotonic() < deadline:  # compiling, past its imports
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["robotsim: interrupted (SIGINT); no output written"], err
