"""The table reader: one TOML table at a time, every key checked, errors worded ``FILE: key.path: message``.

`Table` knows the keys a table may have (an unknown one gets a "did you mean"), reads numbers, integers,
booleans, strings and vectors with their bounds, and builds the one-line `ConfigError` for a key. Laws get a
`Table` for `[controller]` in `Law.configure`, and sweep files are read with it too.
"""

from __future__ import annotations

import difflib
import math
from typing import Any, Literal, overload

from ..errors import ConfigError

__all__ = ["Table", "read_vector", "pair", "describe", "fmt", "short_int"]


class Table:
    """One TOML table being read: tracks which keys were used and words errors with the key path."""

    def __init__(self, source: str, path: str, data: Any, allowed: tuple[str, ...]):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise self.error_at(path, f"must be a table, got {describe(data)}")
        self.data = data
        for key in data:
            if key not in allowed:
                hint = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
                suggestion = f"; did you mean '{hint[0]}'?" if hint else f"; known keys: {', '.join(allowed)}"
                raise self.error_at(self.key(key), f"unknown key{suggestion}")

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error_at(self, keypath: str, message: str) -> ConfigError:
        return ConfigError.at(self.source, keypath, message)

    def error(self, name: str, message: str) -> ConfigError:
        return self.error_at(self.key(name), message)

    def has(self, name: str) -> bool:
        return name in self.data

    def table(self, name: str, allowed: tuple[str, ...]) -> Table:
        return Table(self.source, self.key(name), self.data.get(name, {}), allowed)

    # The overloads tell the type checker what the code guarantees: with a default or `required=True` the value
    # is never None.
    @overload
    def number(self, name: str, default: float, *, minimum: float | None = ..., maximum: float | None = ...,
               strict_min: bool = ..., strict_max: bool = ..., required: bool = ...) -> float: ...
    @overload
    def number(self, name: str, default: None = ..., *, minimum: float | None = ..., maximum: float | None = ...,
               strict_min: bool = ..., strict_max: bool = ..., required: Literal[True]) -> float: ...
    @overload
    def number(self, name: str, default: float | None = ..., *, minimum: float | None = ...,
               maximum: float | None = ..., strict_min: bool = ..., strict_max: bool = ...,
               required: bool = ...) -> float | None: ...

    def number(self, name: str, default: float | None = None, *, minimum: float | None = None,
               maximum: float | None = None, strict_min: bool = False, strict_max: bool = False,
               required: bool = False) -> float | None:
        if name not in self.data:
            if required:
                raise self.error(name, "is required")
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {describe(value)}")
        value = float(value)
        if not math.isfinite(value) and not (value == math.inf and maximum is None):
            raise self.error(name, f"must be finite, got {value}")
        if minimum is not None:
            if strict_min and not value > minimum:
                raise self.error(name, f"must be > {fmt(minimum)}, got {fmt(value)}")
            if not strict_min and not value >= minimum:
                raise self.error(name, f"must be >= {fmt(minimum)}, got {fmt(value)}")
        if maximum is not None:
            if strict_max and not value < maximum:
                raise self.error(name, f"must be < {fmt(maximum)}, got {fmt(value)}")
            if not strict_max and not value <= maximum:
                raise self.error(name, f"must be <= {fmt(maximum)}, got {fmt(value)}")
        return value

    @overload
    def integer(self, name: str, default: int, *, minimum: int | None = ..., maximum: int | None = ...,
                required: bool = ...) -> int: ...
    @overload
    def integer(self, name: str, default: None = ..., *, minimum: int | None = ..., maximum: int | None = ...,
                required: Literal[True]) -> int: ...
    @overload
    def integer(self, name: str, default: int | None = ..., *, minimum: int | None = ..., maximum: int | None = ...,
                required: bool = ...) -> int | None: ...

    def integer(self, name: str, default: int | None = None, *, minimum: int | None = None,
                maximum: int | None = None, required: bool = False) -> int | None:
        if name not in self.data:
            if required:
                raise self.error(name, "is required")
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {describe(value)}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {short_int(value)}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be <= {maximum}, got {short_int(value)}")
        return value

    def boolean(self, name: str, default: bool) -> bool:
        if name not in self.data:
            return default
        value = self.data[name]
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {describe(value)}")
        return value

    @overload
    def string(self, name: str, default: str, *, choices: tuple[str, ...] | None = ...,
               required: bool = ...) -> str: ...
    @overload
    def string(self, name: str, default: None = ..., *, choices: tuple[str, ...] | None = ...,
               required: Literal[True]) -> str: ...
    @overload
    def string(self, name: str, default: str | None = ..., *, choices: tuple[str, ...] | None = ...,
               required: bool = ...) -> str | None: ...

    def string(self, name: str, default: str | None = None, *, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str | None:
        if name not in self.data:
            if required:
                raise self.error(name, "is required" + (f" (one of {', '.join(choices)})" if choices else ""))
            return default
        value = self.data[name]
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {describe(value)}")
        if choices is not None and value not in choices:
            hint = difflib.get_close_matches(value, choices, n=1, cutoff=0.6)
            suggestion = f"; did you mean '{hint[0]}'?" if hint else ""
            raise self.error(name, f"unknown value '{value}' (one of {', '.join(choices)}){suggestion}")
        return value

    @overload
    def vector(self, name: str, length: int = ..., *, default: tuple[float, ...],
               required: bool = ...) -> tuple[float, ...]: ...
    @overload
    def vector(self, name: str, length: int, default: tuple[float, ...], *,
               required: bool = ...) -> tuple[float, ...]: ...
    @overload
    def vector(self, name: str, length: int = ..., default: None = ..., *,
               required: Literal[True]) -> tuple[float, ...]: ...
    @overload
    def vector(self, name: str, length: int = ..., default: tuple[float, ...] | None = ..., *,
               required: bool = ...) -> tuple[float, ...] | None: ...

    def vector(self, name: str, length: int = 2, default: tuple[float, ...] | None = None, *,
               required: bool = False) -> tuple[float, ...] | None:
        if name not in self.data:
            if required:
                raise self.error(name, f"is required ({length} numbers)")
            return default
        return read_vector(self, self.key(name), self.data[name], length)

    @overload
    def vectors(self, name: str, length: int = ..., *, required: Literal[True],
                minimum_count: int = ...) -> tuple[tuple[float, ...], ...]: ...
    @overload
    def vectors(self, name: str, length: int = ..., *, required: bool = ...,
                minimum_count: int = ...) -> tuple[tuple[float, ...], ...] | None: ...

    def vectors(self, name: str, length: int = 2, *, required: bool = False,
                minimum_count: int = 0) -> tuple[tuple[float, ...], ...] | None:
        if name not in self.data:
            if required:
                raise self.error(name, f"is required (a list of [{', '.join(['x', 'y', 'z'][:length])}])")
            return None
        value = self.data[name]
        if not isinstance(value, list):
            raise self.error(name, f"must be a list of {length}-number lists, got {describe(value)}")
        if len(value) < minimum_count:
            raise self.error(name, f"needs at least {minimum_count} entries, got {len(value)}")
        return tuple(read_vector(self, f"{self.key(name)}[{k}]", item, length) for k, item in enumerate(value))


def read_vector(table: Table, keypath: str, value: Any, length: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != length:
        raise table.error_at(keypath, f"must be a list of {length} numbers, got {describe(value)}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise table.error_at(keypath, f"must be a list of {length} finite numbers, got {describe(value)}")
        out.append(float(item))
    return tuple(out)


def pair(vector: tuple[float, ...]) -> tuple[float, float]:
    """A 2-vector read by `Table.vector` (length checked there) as the pair type the dataclasses declare."""
    return (vector[0], vector[1])


def describe(value: Any) -> str:
    kind = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{kind} {text}" if not isinstance(value, dict) else kind


def fmt(value: float) -> str:
    return f"{value:g}"


def short_int(value: int) -> str:
    """An integer for a message: in full, or (past 30 digits) its first digits and length."""
    text = str(value)
    return text if len(text) <= 30 else f"{text[:12]}... ({len(text.lstrip('-'))} digits)"
