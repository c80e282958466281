"""Loaders: a world file (or a shipped world's name) or TOML text to a validated `World`.

A world or sweep file must be a regular file of at most `limits.MAX_FILE_BYTES` (1 MiB) of UTF-8 TOML: a device
(`/dev/zero`), a FIFO or a socket is refused before anything is read, so nothing blocks or fills memory.
"""

from __future__ import annotations

import ast
import errno
import os
import re
import stat
import tomllib
from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError
from ..world import World
from . import limits
from .loaders import from_dict
from .overrides import apply_overrides

__all__ = ["load", "loads", "read_text_file", "parse_toml"]


def load(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None, *,
         overrides_from: str | None = None) -> World:
    """Read and validate a world file; raise ConfigError (one line) on any problem.

    `overrides` maps key paths to values (`{"controller.gain": 2.0, "robots[0].count": 50, "seed": 7}`); they
    replace the file's values before validation, so they are checked exactly like the file (see apply_overrides).
    `overrides_from` names where they came from (the command line passes "--set"): an error about an overridden
    key then reads ``--set key.path: what is wrong`` instead of blaming the file.
    """
    source = os.fspath(path)
    if not os.path.lexists(source):  # a shipped world's name ('paper_fig9_rendezvous'); a path that exists wins
        from ..catalog import shipped_world, unknown_world_message

        shipped = shipped_world(source)
        if shipped is None:
            raise ConfigError(unknown_world_message(source))
        source = os.fspath(shipped)
    return loads(read_text_file(source, "a world file"), source=source, overrides=overrides,
                 overrides_from=overrides_from)


_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISSOCK, "a socket"))


def read_text_file(source: str, what: str) -> str:
    """The UTF-8 text of a world or sweep file (`what` says which); ConfigError (one line naming the file) if it
    cannot be read, is not a regular file or is over `limits.MAX_FILE_BYTES`."""
    try:  # O_NONBLOCK: opening a FIFO with no writer returns at once (a regular file ignores the flag)
        descriptor = os.open(source, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        if os.path.islink(source):
            raise ConfigError(f"{source}: a symbolic link to {os.readlink(source)}, which does not exist") from None
        raise ConfigError(f"{source}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{source}: is a directory, not {what}") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ConfigError(f"{source}: a loop of symbolic links, not {what}") from None
        raise ConfigError(f"{source}: cannot read: {exc.strerror}") from None
    limit = limits.MAX_FILE_BYTES
    try:
        mode = os.fstat(descriptor).st_mode
        if stat.S_ISDIR(mode):
            raise ConfigError(f"{source}: is a directory, not {what}")
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
            raise ConfigError(f"{source}: is {kind}, not {what} (a regular file)")
        with os.fdopen(descriptor, "rb", closefd=False) as handle:
            raw = handle.read(limit + 1)  # no more than the limit, even if the file grows meanwhile
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read: {exc.strerror}") from None
    finally:
        os.close(descriptor)
    if len(raw) > limit:
        raise ConfigError(f"{source}: is over {limit // 2**20} MiB, the limit for {what}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a UTF-8 text file") from None


def loads(text: str, *, source: str = "<string>", overrides: Mapping[str, Any] | None = None,
          overrides_from: str | None = None) -> World:
    """Validate a world given as TOML text, with optional key-path `overrides` (see load)."""
    data = parse_toml(text, source)
    if not overrides:
        return from_dict(data, source=source)
    try:
        return from_dict(apply_overrides(data, overrides, source=source), source=source)
    except ConfigError as exc:
        if overrides_from is None:
            raise
        raise _blame_override(exc, overrides, overrides_from) from None


def _blame_override(exc: ConfigError, overrides: Mapping[str, Any], label: str) -> ConfigError:
    """`exc` worded against the override it is about (``--set key.path: reason``), or, when no override names
    its key, the file's error with the overrides that were in force."""
    key = exc.key
    if key is not None and exc.reason is not None:
        for name in overrides:
            if _within(key, str(name)) or _within(str(name), key):
                return ConfigError(f"{label} {key}: {exc.reason}", source=label, key=key, reason=exc.reason)
    given = ", ".join(f"{label} {name}" for name in overrides)
    return ConfigError(f"{exc} (with {given})", source=exc.source, key=exc.key, reason=exc.reason)


def _within(key: str, prefix: str) -> bool:
    """Whether key path `key` is `prefix` or lies inside it (`graph.kind` in `graph`, `robots[0].count` in
    `robots[0]`)."""
    return key == prefix or key.startswith((f"{prefix}.", f"{prefix}["))


_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)$")
_KEY = r"""(?:[A-Za-z0-9_-]+|"(?:[^"\\]|\\.)*"|'[^']*')"""
_HEADER = re.compile(rf"^\s*(\[\[?)\s*({_KEY}(?:\s*\.\s*{_KEY})*)\s*\]\]?\s*(#.*)?$")
_ASSIGNMENT = re.compile(rf"^\s*({_KEY}(?:\s*\.\s*{_KEY})*)\s*=")


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parsed TOML (a leading byte-order mark ignored); ConfigError ``FILE: invalid TOML: ...`` otherwise, which
    names the key for a key or table given twice."""
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark (some Windows editors write one) is not TOML
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(text, source, str(exc)) from None


def _toml_error(text: str, source: str, message: str) -> ConfigError:
    """The ConfigError for a TOMLDecodeError's `message`: a repeated key or table is named with its key path."""
    where = _POSITION.search(message)
    if where is None:
        return ConfigError(f"{source}: invalid TOML: {message}")
    line = int(where.group(1))
    lines = text.splitlines()
    twice = re.match(r"Cannot declare (\(.*\)) twice", message)
    if twice:
        try:
            parts = ast.literal_eval(twice.group(1))
        except (ValueError, SyntaxError):
            parts = None
        if isinstance(parts, tuple) and parts:
            name = ".".join(str(p) for p in parts)
            return ConfigError.at(source, name, f"invalid TOML: the table is declared twice (line {line})")
    if message.startswith("Cannot overwrite a value"):
        key = _repeated_key(lines, line)
        if key is not None:
            return ConfigError.at(source, key, f"invalid TOML: the key is given twice (line {line}); a table "
                                               f"holds each key once")
    return ConfigError(f"{source}: invalid TOML: {message}")


def _repeated_key(lines: list[str], line: int) -> str | None:
    """The key path of the assignment that ends on `line` (1-based): the nearest `key =` at or above it, under
    the nearest table header above that (`robots[1].count` for the second `[[robots]]`)."""
    start = next((k for k in range(min(line, len(lines)) - 1, -1, -1) if _ASSIGNMENT.match(lines[k])), None)
    if start is None:
        return None
    match = _ASSIGNMENT.match(lines[start])
    assert match is not None
    key = _dotted(match.group(1))
    for k in range(start - 1, -1, -1):
        header = _HEADER.match(lines[k])
        if header is None:
            continue
        table = _dotted(header.group(2))
        if header.group(1) == "[[":
            index = sum(1 for earlier in lines[:k + 1] if (h := _HEADER.match(earlier)) and h.group(1) == "[["
                        and _dotted(h.group(2)) == table) - 1
            table = f"{table}[{index}]"
        return f"{table}.{key}"
    return key


def _dotted(text: str) -> str:
    """A TOML dotted key as one key path: parts stripped of spaces and quotes (`"a" . b` -> `a.b`)."""
    parts = re.findall(_KEY, text)
    return ".".join(p[1:-1] if p[:1] in "\"'" else p for p in parts)
