"""Where laws come from: the shipped ones, `register()`ed ones, `MODULE:NAME` in a world file, entry points.

`find(kind, source)` resolves a world file's `[controller] kind`:
- a registered or shipped name (`rendezvous`, `leader_follower`, `flocking`, or one passed to `register`);
- `MODULE:NAME`: the class (or registered name) NAME in MODULE.py, looked for beside the world file first,
  then on sys.path (a dotted MODULE is imported as a package module);
- a name an installed package offers through the entry-point group `robotsim.laws`.
Every failure is a `LawError` (a ConfigError: one line, exit status 2) that names the world file and the law,
and, where the user's code raised, its file, line and function (`user_frame`); the exception it came from is
its cause, so the Python API shows the whole traceback.
Importing this module imports numpy only; the shipped laws are imported when first asked for.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from functools import cache
from typing import TypeVar, overload

from ..errors import ConfigError
from .base import Law

__all__ = ["register", "find", "available", "unavailable", "user_frame", "LawError", "ENTRY_POINT_GROUP",
           "SHIPPED"]

ENTRY_POINT_GROUP = "robotsim.laws"
SHIPPED = {  # name -> module:class, imported on first use
    "rendezvous": "robotsim.laws.rendezvous:Rendezvous",
    "leader_follower": "robotsim.laws.leader_follower:LeaderFollower",
    "flocking": "robotsim.laws.flocking:Flocking",
}
_REGISTERED: dict[str, type[Law]] = {}

L = TypeVar("L", bound=type[Law])


class LawError(ConfigError):
    """A law that cannot be found, imported, configured or run, worded for the user (one line)."""


_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # robotsim/


@cache
def _libraries() -> tuple[str, ...]:
    """The standard library's and installed libraries' folders (asked when an error is worded, so that
    validating a world does not import sysconfig)."""
    import sysconfig

    return tuple({os.path.abspath(path) + os.sep for key in ("stdlib", "platstdlib", "purelib", "platlib")
                  if (path := sysconfig.get_paths().get(key))})


def user_frame(exc: BaseException, law: type | None = None) -> str:
    """`FILE:LINE in FUNCTION` of the deepest frame of `exc`'s traceback in the user's code (not robotsim's,
    the standard library's or an installed library's, except the file `law` is defined in); "" if none."""
    import traceback  # only when an error is worded (validating a world does not need it)

    own = None
    if law is not None:
        module = sys.modules.get(law.__module__)
        own = os.path.abspath(getattr(module, "__file__", "") or "") or None
    skipped = (_PACKAGE + os.sep, *_libraries())  # robotsim's own frames and libraries' are not the user's
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if frame.filename.startswith("<"):  # the import system's and generated code (a dataclass's __setattr__)
            continue
        path = os.path.abspath(frame.filename)
        if path != own and path.startswith(skipped):
            continue
        shown = os.path.relpath(path) if not os.path.relpath(path).startswith("..") else path
        return f"{shown}:{frame.lineno} in {frame.name}"
    return ""


def _failed(exc: BaseException) -> str:
    """`Type: message (FILE:LINE in FUNCTION)` of an exception raised by a user's module."""
    at = user_frame(exc)
    return f"{type(exc).__name__}: {exc}{f' ({at})' if at else ''}"


@overload
def register(law: L, *, name: str | None = None) -> L: ...
@overload
def register(law: None = None, *, name: str | None = None) -> Callable[[L], L]: ...


def register(law: L | None = None, *, name: str | None = None) -> L | Callable[[L], L]:
    """Make a Law subclass available under `name` (default: its `name` attribute) to world files.

    Use it directly, `register(MyLaw)`, or as a decorator, `@register` or `@register(name="mine")`.
    """

    def add(cls: L) -> L:
        if not (isinstance(cls, type) and issubclass(cls, Law)):
            raise TypeError(f"register() takes a subclass of robotsim.laws.Law, got {cls!r}")
        key = name or cls.name
        if not key:
            raise ValueError(f"law {cls.__name__} has no name: set its `name` attribute or pass name=")
        if not cls.name:
            cls.name = key
        _REGISTERED[key] = cls
        return cls

    return add if law is None else add(law)


def _shipped(name: str) -> type[Law]:
    module, _, attribute = SHIPPED[name].partition(":")
    law: type[Law] = getattr(importlib.import_module(module), attribute)
    return law


def _entry_points() -> dict[str, object]:
    from importlib.metadata import entry_points

    return {point.name: point for point in entry_points(group=ENTRY_POINT_GROUP)}


def _load_entry_point(name: str, point: object) -> type[Law] | str:
    """The Law class entry point `name` offers, or why it cannot be loaded (one line)."""
    try:
        law = point.load()  # type: ignore[attr-defined]
    except Exception as exc:
        return f"loading failed: {_failed(exc)}"
    if not (isinstance(law, type) and issubclass(law, Law)):
        return f"{getattr(point, 'value', '?')} is not a subclass of robotsim.laws.Law"
    if not law.name:
        law.name = name  # the summary, report and sweep tables name it as world files do
    return law


def available() -> dict[str, type[Law]]:
    """Every law this installation knows (shipped, registered, installed), by name; entry points that cannot
    be loaded are left out (`unavailable` says why)."""
    out = {name: _shipped(name) for name in SHIPPED}
    for name, point in _entry_points().items():
        law = _load_entry_point(name, point)
        if not isinstance(law, str):
            out.setdefault(name, law)
    out.update(_REGISTERED)
    return out


def unavailable() -> dict[str, str]:
    """Entry points of the group robotsim.laws that cannot be loaded, by name: why, in one line."""
    out = {}
    for name, point in _entry_points().items():
        law = _load_entry_point(name, point)
        if isinstance(law, str):
            out[name] = f"entry point {getattr(point, 'value', '?')}: {law}"
    return out


def _import_beside(module: str, source: str) -> object:
    """Import MODULE from beside the world file (or in the folder `source`) if MODULE.py is there, else from
    sys.path."""
    folder = None
    if source and not source.startswith("<"):
        folder = source if os.path.isdir(source) else os.path.dirname(os.path.abspath(source))
    candidate = os.path.join(folder, *module.split(".")) + ".py" if folder else None
    if candidate and os.path.isfile(candidate):
        known = sys.modules.get(module)
        if known is not None and os.path.abspath(getattr(known, "__file__", "") or "") == candidate:
            return known
        spec = importlib.util.spec_from_file_location(module, candidate)
        assert spec is not None and spec.loader is not None
        loaded = importlib.util.module_from_spec(spec)
        sys.modules[module] = loaded
        try:
            spec.loader.exec_module(loaded)
        except BaseException:
            sys.modules.pop(module, None)
            raise
        return loaded
    return importlib.import_module(module)


def find(kind: str, source: str = "<string>", *, where: str | None = None) -> type[Law]:
    """The Law class a world file's `[controller] kind` names (see the module docstring). `source` is the world
    file (or a folder) MODULE.py is looked for beside; errors start with `where` (default
    `SOURCE: controller.kind`)."""
    where = f"{source}: controller.kind" if where is None else where
    if ":" in kind:
        module, _, attribute = kind.partition(":")
        if not module or not attribute:
            raise LawError(f"{where}: '{kind}' is not MODULE:NAME")
        try:
            loaded = _import_beside(module, source)
        except ModuleNotFoundError as exc:
            if exc.name and module.startswith(exc.name.split(".")[0]) and exc.name in module:
                raise LawError(f"{where}: law '{kind}': no module '{module}' (looked for {module}.py beside the "
                               f"world file, then on sys.path)") from None
            raise LawError(f"{where}: law '{kind}': importing {module} failed: {exc}") from exc
        except Exception as exc:
            raise LawError(f"{where}: law '{kind}': importing {module} failed: {_failed(exc)}") from exc
        law = getattr(loaded, attribute, None)
        if law is None and attribute in _REGISTERED:
            law = _REGISTERED[attribute]
        if law is None:
            names = [n for n, v in vars(loaded).items() if isinstance(v, type) and issubclass(v, Law) and v is not Law]
            hint = difflib.get_close_matches(attribute, names, n=1, cutoff=0.6)
            more = f"; did you mean '{module}:{hint[0]}'?" if hint else (
                f" (it has {', '.join(names)})" if names else " (it defines no Law subclass)")
            raise LawError(f"{where}: law '{kind}': module {module} has no '{attribute}'{more}")
        if not (isinstance(law, type) and issubclass(law, Law)):
            raise LawError(f"{where}: law '{kind}': {attribute} is not a subclass of robotsim.laws.Law")
        if not law.name:
            law.name = kind
        return law
    if kind in _REGISTERED:
        return _REGISTERED[kind]
    if kind in SHIPPED:
        return _shipped(kind)
    points = _entry_points()
    if kind in points:
        found = _load_entry_point(kind, points[kind])
        if isinstance(found, str):
            raise LawError(f"{where}: law '{kind}' (entry point {ENTRY_POINT_GROUP}): {found}")
        return found
    names = sorted({*SHIPPED, *_REGISTERED, *points})
    hint = difflib.get_close_matches(kind, names, n=1, cutoff=0.6)
    suggestion = f"; did you mean '{hint[0]}'?" if hint else ""
    raise LawError(f"{where}: unknown value '{kind}' (one of {', '.join(names)}, or MODULE:NAME for a law in "
                   f"MODULE.py){suggestion}")
