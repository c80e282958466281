"""runs.csv: a row per finished run, appended as it ends, always a valid table on disk."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["RunTable", "read_runs"]

FIXED_HEAD = ("run",)  # then each axis key, then "seed"
FIXED_TAIL = ("step_time_median", "step_time_max", "step_cpu_median", "step_cpu_max", "nonfinite", "wall_time",
              "status", "error", "world_hash")


def _cell(value: Any) -> str:
    """A CSV cell: empty for None, repr-exact floats, JSON for tables and lists."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, separators=(", ", ": "))
    return str(value)


class RunTable:
    """runs.csv: rows appended (and flushed) as runs end; rewritten sorted by run index when the sweep stops.

    A run whose summary has a name the header lacks rewrites the file with the wider header (atomically), so the
    file on disk is always a valid table; a sweep killed hard loses only a half-written last line.
    """

    def __init__(self, path: Path, axis_keys: Sequence[str], rows: Mapping[int, dict[str, str]] | None = None) -> None:
        self.path = path
        self.axis_keys = list(axis_keys)
        self.rows: dict[int, dict[str, str]] = dict(rows or {})
        self.summary_keys: list[str] = []
        for index in sorted(self.rows):
            self._learn(self.rows[index])
        self._handle: TextIO | None = None
        self._rewrite(sorted_rows=True)

    def _head(self) -> list[str]:
        return [*FIXED_HEAD, *self.axis_keys, "seed"]

    @property
    def columns(self) -> list[str]:
        return [*self._head(), *self.summary_keys, *FIXED_TAIL]

    def _learn(self, row: Mapping[str, str]) -> bool:
        known = set(self._head()) | set(FIXED_TAIL) | set(self.summary_keys)
        new = [key for key in row if key not in known]
        self.summary_keys.extend(new)
        return bool(new)

    def _line(self, row: Mapping[str, str]) -> str:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow([row.get(column, "") for column in self.columns])
        return buffer.getvalue()

    def _rewrite(self, *, sorted_rows: bool) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None
        order = sorted(self.rows) if sorted_rows else list(self.rows)
        if sorted_rows:  # canonical column order: first appearance in run order (the same for any worker count)
            self.summary_keys = []
            for index in order:
                self._learn(self.rows[index])
        text = self._line({c: c for c in self.columns}) + "".join(self._line(self.rows[i]) for i in order)
        _write_text_atomic(self.path, text)
        self._handle = open(self.path, "a", encoding="utf-8", newline="")

    def append(self, index: int, row: dict[str, str]) -> None:
        """Add a finished run: one line written and flushed (or the whole file, if its header must widen)."""
        self.rows[index] = row
        if self._learn(row):
            self._rewrite(sorted_rows=False)
            return
        assert self._handle is not None
        self._handle.write(self._line(row))
        self._handle.flush()

    def close(self) -> None:
        """Rewrite the table sorted by run index and close it."""
        self._rewrite(sorted_rows=True)
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def _write_text_atomic(path: Path, text: str) -> None:
    """Write to a temporary file beside `path`, then rename: never half a file under the real name."""
    from ..fileio import write_atomic

    write_atomic(path, lambda out: out.write(text.encode("utf-8")))


def read_runs(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a runs.csv (strings; a half-written last line from a killed sweep is skipped)."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            return []
        return [dict(zip(header, cells, strict=False)) for cells in reader if len(cells) == len(header)]
