"""Key-path overrides (`--set controller.gain=2`, a sweep's axes): set values in a parsed world before it is
validated, so an override is checked exactly like the file's own value."""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["apply_overrides", "plain_value"]

_KEY_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[\d+\])*)$")


def plain_value(value: Any) -> Any:
    """numpy scalars and tuples as the plain values tomllib would give (so validation treats them alike)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [plain_value(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain_value(v) for k, v in value.items()}
    return value


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], *, source: str = "<dict>") -> dict[str, Any]:
    """A copy of parsed world `data` with each key path set to its value (the file itself is untouched).

    Key paths are dotted names with list indices, as errors print them: `controller.gain`, `sensing.delay`,
    `seed`, `robots[0].count`. Missing tables on the way are created (validation then rejects unknown names
    with a "did you mean"); a table value replaces the whole table (`graph = {kind = "ring"}`). Indices must
    name an existing array element.
    """
    data = copy.deepcopy(data)
    for keypath, value in overrides.items():
        parts = keypath.split(".") if isinstance(keypath, str) else []
        matches = [_KEY_PART.match(part) for part in parts]
        if not parts or not all(matches):
            raise ConfigError.at(source, keypath, "not a key path (like controller.gain or robots[0].count)")
        node: Any = data
        walked = ""
        steps: list[tuple[str, str | int]] = []  # (key path so far, key or index)
        for match in matches:
            assert match is not None
            name = match.group(1)
            walked = f"{walked}.{name}" if walked else name
            steps.append((walked, name))
            for index in re.findall(r"\[(\d+)\]", match.group(2)):
                walked = f"{walked}[{index}]"
                steps.append((walked, int(index)))
        for k, (where, key) in enumerate(steps):
            last = k == len(steps) - 1
            if isinstance(key, int):
                if not isinstance(node, list):
                    raise ConfigError.at(source, where, f"{where.rsplit('[', 1)[0]} is not an array")
                if key >= len(node):
                    raise ConfigError.at(source, where, f"no such element (the file has {len(node)})")
                if last:
                    node[key] = plain_value(value)
                else:
                    node = node[key]
                continue
            if not isinstance(node, dict):
                raise ConfigError.at(source, where, f"{steps[k - 1][0]} is not a table")
            if last:
                node[key] = plain_value(value)
            else:
                if key not in node:
                    node[key] = [] if isinstance(steps[k + 1][1], int) else {}
                node = node[key]
    return data
