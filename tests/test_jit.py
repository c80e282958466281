"""robotsim._jit: the compile cache is keyed on every source file of a kernel's package."""

import json
import os
import subprocess
import sys
import textwrap

CALLER = """
from robotsim._jit import njit

from .callee import value


@njit
def doubled(x):
    return 2.0 * value(x)
"""

CALLEE = """
from robotsim._jit import njit


@njit
def value(x):
    return x + {constant}
"""

RUN = """
import json, sys
sys.path.insert(0, sys.argv[1])
from pkg.caller import doubled
answer = doubled(1.0)
print(json.dumps({"answer": answer, "hits": sum(doubled.stats.cache_hits.values()),
                  "misses": sum(doubled.stats.cache_misses.values())}))
"""


def _write_package(root, constant):
    package = root / "pkg"
    package.mkdir(exist_ok=True)
    (package / "__init__.py").write_text("")
    (package / "caller.py").write_text(textwrap.dedent(CALLER))
    (package / "callee.py").write_text(textwrap.dedent(CALLEE).format(constant=constant))
    return package


def _run(root, cache):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", RUN, str(root)], env=env, capture_output=True, text=True,
                          timeout=300, check=True)
    return json.loads(done.stdout)


def test_editing_a_callee_in_another_file_recompiles_its_caller(tmp_path):
    """A kernel calling a kernel of another file of its package: after the callee's file changes, the caller
    compiles again and gives the new answer (numba's own cache=True keeps the stale callee compiled into the
    caller); unchanged, a second process loads the caller from the cache; the old files are removed."""
    cache = tmp_path / "cache"
    _write_package(tmp_path, 1.0)
    first = _run(tmp_path, cache)
    assert first == {"answer": 4.0, "hits": 0, "misses": 1}
    again = _run(tmp_path, cache)
    assert again == {"answer": 4.0, "hits": 1, "misses": 0}  # loaded, not compiled
    files_before = sorted(p.name for p in cache.rglob("caller.doubled-*"))
    _write_package(tmp_path, 10.0)  # the callee's file only; caller.py is the same bytes
    edited = _run(tmp_path, cache)
    assert edited == {"answer": 22.0, "hits": 0, "misses": 1}
    files_after = sorted(p.name for p in cache.rglob("caller.doubled-*"))
    assert len(files_after) == len(files_before) == 2  # one index, one data file: the old key's are gone
    assert not set(files_before) & set(files_after)
    assert _run(tmp_path, cache) == {"answer": 22.0, "hits": 1, "misses": 0}


def test_the_cache_key_covers_every_kernel_file_and_the_jit_settings(tmp_path):
    """sources_key changes when any *.py file of the package changes, or a file is added."""
    from robotsim._jit import sources_key

    package = _write_package(tmp_path, 1.0)
    key = sources_key.__wrapped__(str(package))
    assert len(key) == 16 and key == sources_key.__wrapped__(str(package))
    (package / "callee.py").write_text((package / "callee.py").read_text() + "\n")
    edited = sources_key.__wrapped__(str(package))
    assert edited != key
    (package / "extra.py").write_text("")
    assert sources_key.__wrapped__(str(package)) not in (key, edited)


def test_robotsims_kernels_are_cached_under_their_packages_key_and_import_sets_no_environment(tmp_path):
    """A kernel of robotsim.kernels writes its cache files under the hash of robotsim/kernels/*.py; importing
    the kernels changes no environment variable."""
    code = textwrap.dedent("""
        import json, os
        before = dict(os.environ)
        import numpy as np
        import robotsim.kernels
        from robotsim._jit import sources_key
        same = dict(os.environ) == before
        robotsim.kernels.group_by(np.array([1, 0, 1]), 2)
        print(json.dumps({"key": sources_key(os.path.dirname(robotsim.kernels.__file__)), "same_env": same}))
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                          check=True)
    report = json.loads(done.stdout)
    assert report["same_env"]
    names = [p.name for p in tmp_path.rglob("common.group_by-*")]
    assert sorted(name.endswith(".nbi") for name in names) == [False, True]
    assert all(f".{report['key']}." in name for name in names)


LITERALS = """
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from robotsim._jit import njit, signatures


@njit
def scaled(x, flag, k):
    return x * k if flag else x


@njit
def caller(values):
    flag = False
    count = 0
    for v in values:  # both start as constants: numba's first typing pass sees Literal[bool], Literal[int]
        flag |= v > 1.0
        count += 1
    return scaled(1.0, flag, count) + scaled(2.0, True, 3) + scaled(3.0, False, 4)


print(json.dumps({"answer": caller(np.arange(4.0)), "signatures": len(signatures(scaled))}))
"""


def test_a_kernel_called_with_constants_compiles_once_for_their_types(tmp_path):
    """Called from another kernel with constants, or with loop variables that start as constants, a kernel
    compiles one specialisation for (float64, bool, int64), not one per literal value."""
    script = tmp_path / "literals.py"
    script.write_text(LITERALS)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, str(script), str(tmp_path)], env=env, capture_output=True, text=True,
                          timeout=300, check=True)
    assert json.loads(done.stdout) == {"answer": 4.0 + 6.0 + 3.0, "signatures": 1}
