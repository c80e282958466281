"""Loaders: a world file (or a shipped world's name) or TOML text to a validated `World`."""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError
from ..world import World
from .loaders import from_dict
from .overrides import apply_overrides

__all__ = ["load", "loads", "read_text_file"]


def load(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> World:
    """Read and validate a world file; raise ConfigError (one line) on any problem.

    `overrides` maps key paths to values (`{"controller.gain": 2.0, "robots[0].count": 50, "seed": 7}`); they
    replace the file's values before validation, so they are checked exactly like the file (see apply_overrides).
    """
    source = os.fspath(path)
    if not os.path.exists(source):  # a shipped world's name ('paper_fig9_rendezvous'); a path that exists wins
        from ..catalog import shipped_world, unknown_world_message

        shipped = shipped_world(source)
        if shipped is None:
            raise ConfigError(unknown_world_message(source))
        source = os.fspath(shipped)
    return loads(read_text_file(source, "a world file"), source=source, overrides=overrides)


def read_text_file(source: str, what: str) -> str:
    """The UTF-8 text of a world or sweep file; ConfigError (one line naming the file) if it cannot be read."""
    try:
        with open(source, "rb") as handle:
            raw = handle.read()
    except FileNotFoundError:
        raise ConfigError(f"{source}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{source}: is a directory, not {what}") from None
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a UTF-8 text file") from None


def loads(text: str, *, source: str = "<string>", overrides: Mapping[str, Any] | None = None) -> World:
    """Validate a world given as TOML text, with optional key-path `overrides` (see load)."""
    if text.startswith("\ufeff"):  # a UTF-8 byte-order mark (some Windows editors write one) is not TOML
        text = text[1:]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    if overrides:
        data = apply_overrides(data, overrides, source=source)
    return from_dict(data, source=source)
