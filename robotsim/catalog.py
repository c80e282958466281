"""The worlds shipped with robotsim: find them wherever robotsim is installed, list, resolve by name, copy.

They install as the package data `robotsim.worlds` (mapped from the repository's top-level worlds/ folder), so
`robotsim run paper_fig9_rendezvous` works from any folder, in a wheel as in a source checkout. A path that
exists always wins over a shipped name.
"""

from __future__ import annotations

import difflib
import os
import shutil
import tomllib
from pathlib import Path

from .fileio import replacing

__all__ = ["shipped_dir", "shipped_worlds", "shipped_world", "describe", "unknown_world_message", "copy_worlds"]

SUFFIX = ".toml"


def shipped_dir() -> Path | None:
    """The folder holding the shipped world files (installed package data, else the source tree's worlds/)."""
    try:
        from importlib.resources import files

        root = files("robotsim.worlds")
        for candidate in getattr(root, "_paths", [root]):  # a MultiplexedPath for a namespace package
            path = Path(str(candidate))
            if path.is_dir() and any(path.glob(f"*{SUFFIX}")):
                return path
    except (ModuleNotFoundError, TypeError, ValueError, OSError):
        pass
    source_tree = Path(__file__).resolve().parent.parent / "worlds"
    return source_tree if source_tree.is_dir() else None


def shipped_worlds() -> dict[str, Path]:
    """Shipped world name (file stem) -> file, sorted by name."""
    folder = shipped_dir()
    if folder is None:
        return {}
    return {p.stem: p for p in sorted(folder.glob(f"*{SUFFIX}"))}


def shipped_world(name: str | os.PathLike[str]) -> Path | None:
    """The shipped file for `name` ('paper_fig9_rendezvous', with or without .toml), or None."""
    text = os.fspath(name)
    if os.sep in text or (os.altsep and os.altsep in text):
        return None  # a path, not a name
    stem = text[: -len(SUFFIX)] if text.endswith(SUFFIX) else text
    return shipped_worlds().get(stem)


def unknown_world_message(name: str) -> str:
    """One line for a world that is neither a file nor a shipped name, with the nearest shipped names."""
    if os.sep in name or (os.altsep and os.altsep in name):
        return f"{name}: file not found"
    stem = Path(name).stem
    close = difflib.get_close_matches(stem, list(shipped_worlds()), n=1, cutoff=0.5)
    hint = f"; did you mean '{close[0]}'?" if close else " (robotsim worlds lists them)"
    return f"{name}: file not found, nor a shipped world{hint}"


def describe(path: Path) -> str:
    """One line about a world file: its `name`, else its first comment line, else ''."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return ""
    try:
        name = tomllib.loads(text).get("name")
    except tomllib.TOMLDecodeError:
        name = None
    if isinstance(name, str) and name.strip():
        return name.strip()
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def copy_worlds(destination: Path) -> tuple[list[Path], list[Path]]:
    """Copy the shipped worlds missing from `destination` (created) into it; files already there are kept.

    Returns (written, kept): the files copied and the shipped names whose file was already there (never
    overwritten, whatever it holds). Each file is written under a temporary name and renamed, so an
    interrupted copy leaves no half file.
    """
    destination.mkdir(parents=True, exist_ok=True)
    written, kept = [], []
    for name, source in shipped_worlds().items():
        target = destination / f"{name}{SUFFIX}"
        if os.path.lexists(target):
            kept.append(target)
            continue
        with replacing(target) as tmp:  # hidden temporary beside it, removed on an error or a signal
            shutil.copyfile(source, tmp)
        written.append(target)
    return written, kept
