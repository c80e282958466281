"""A `MODULE:NAME` law's module travels with a sweep's tasks, so any worker can run it.

A world file's `[controller] kind = "MODULE:NAME"` is found as MODULE.py beside the world file (robotsim.laws). A
worker of a cluster started by hand runs in its own working directory, often on another machine, where that path
does not exist: every run would fail with "no module". So the sweep reads each such module's source where it is
loaded (the machine that validated every run), and each task carries it; a worker executes it once under the
module's own name, with `__file__` the path the law registry looks for beside the world (as that worker resolves
it), and the registry takes it from there. Tracebacks name the user's own file and lines.

Only the law's own module travels: a module it imports in turn must be importable on the workers (installed, or
on their PYTHONPATH). A MODULE that is not beside the world file is found on sys.path, and so must be installed
on the workers too.
"""

from __future__ import annotations

import hashlib
import linecache
import os
import sys
import types
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["LawModule", "install_law_modules", "law_modules"]


@dataclass(frozen=True)
class LawModule:
    """The source of a law's module found beside the world file: `name` (MODULE, maybe dotted), `relative` (its
    path from the world file's folder), `path` (where it was read) and `text`."""

    name: str
    relative: str
    path: str
    text: str

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    def as_task(self) -> dict[str, str]:
        """Plain data for a task (it travels to a worker)."""
        return {"name": self.name, "relative": self.relative, "path": self.path, "text": self.text}


def _kinds(value: Any, key: str) -> Iterable[str]:
    """Law kinds an override sets: `controller.kind = "m:N"` or a whole `controller = {kind = "m:N"}` table."""
    if key == "controller.kind" and isinstance(value, str):
        yield value
    elif key == "controller" and isinstance(value, Mapping) and isinstance(value.get("kind"), str):
        yield value["kind"]


def law_modules(world_path: str, world_data: Mapping[str, Any],
                overrides: Sequence[Mapping[str, Any]]) -> tuple[LawModule, ...]:
    """The `MODULE:NAME` laws' modules beside `world_path` that the world or any run's overrides name."""
    kinds: set[str] = set()
    controller = world_data.get("controller")
    if isinstance(controller, Mapping) and isinstance(controller.get("kind"), str):
        kinds.add(controller["kind"])
    for changes in overrides:
        for key, value in changes.items():
            kinds.update(_kinds(value, key))
    folder = os.path.dirname(os.path.abspath(world_path))
    found: dict[str, LawModule] = {}
    for kind in sorted(kinds):
        module, sep, _ = kind.partition(":")
        if not sep or not module or module in found:
            continue
        relative = os.path.join(*module.split(".")) + ".py"
        path = os.path.join(folder, relative)
        try:
            with open(path, encoding="utf-8") as handle:
                text = handle.read()
        except (OSError, UnicodeDecodeError):
            continue  # on sys.path, or missing: validation has already said which
        found[module] = LawModule(name=module, relative=relative, path=path, text=text)
    return tuple(found.values())


_INSTALLED: dict[str, str] = {}  # module name -> digest of the source this process executed under it


def install_law_modules(modules: Sequence[Mapping[str, str]], source: str) -> None:
    """On a worker: execute each travelling law module under its name unless this process has it already.

    The module's `__file__` is the path beside `source` (the world file, as this process resolves it) that the
    law registry looks for, so the registry takes this module instead of searching the disk. A module whose file
    is there (a LocalCluster's workers share the sweep's folder) is left to the registry to import as usual.
    """
    folder = os.path.dirname(os.path.abspath(source))
    for entry in modules:
        name = entry["name"]
        beside = os.path.join(folder, entry["relative"])
        if os.path.isfile(beside):
            continue
        digest = hashlib.sha256(entry["text"].encode()).hexdigest()[:16]
        if _INSTALLED.get(name) == digest and name in sys.modules:
            continue
        module = types.ModuleType(name)
        module.__file__ = beside
        lines = entry["text"].splitlines(keepends=True)
        # tracebacks show the user's lines, under the path the sweep read them from
        linecache.cache[entry["path"]] = (len(entry["text"]), None, lines, entry["path"])
        code = compile(entry["text"], entry["path"], "exec")
        sys.modules[name] = module
        try:
            exec(code, module.__dict__)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        _INSTALLED[name] = digest
