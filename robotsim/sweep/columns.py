"""The columns a sweep's runs.csv will have, known before any run: metric names are checked against them.

A metric (the sweep file's `metrics`, or `--metrics`) names a runs.csv column. The summary's names depend on the
law (each adds its own predictions and measurements), not on how long a run lasts, so the world of one run per
law the sweep uses is built and summarised at t = 0 (no step is taken) and flattened as a task flattens its
summary.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import Any

from .spec import Run, Sweep
from .table import FIXED_HEAD, FIXED_TAIL
from .task import _scalars

__all__ = ["check_metrics", "sweep_columns"]


def _law_kind(run: Run, default: Any) -> Any:
    if "controller.kind" in run.overrides:
        return run.overrides["controller.kind"]
    table = run.overrides.get("controller")
    if isinstance(table, dict):
        return table.get("kind")
    return default


def sweep_columns(sweep: Sweep) -> list[str] | None:
    """Every column of the sweep's runs.csv, in no particular order (one run per law is built, none is run);
    None when a run's world cannot be built (its runs will fail and say why), so the names cannot be known."""
    from ..config import loads
    from ..simulation import Simulation

    columns = [*FIXED_HEAD, *sweep.axis_keys, "seed", *FIXED_TAIL]
    seen: set[Any] = set()
    for run in sweep.runs:
        kind = _law_kind(run, None)
        key = repr(kind)
        if key in seen:
            continue
        seen.add(key)
        try:
            world = loads(sweep.world_text, source=sweep.world_path, overrides=run.overrides)
            summary = Simulation(world).summary().to_dict()
        except Exception:  # a world that cannot be built: its runs say why (failed rows); its names are unknown
            return None
        for name in _scalars(summary):
            column = f"summary.{name}" if name in run.values else name
            if column not in columns:
                columns.append(column)
    return columns


def check_metrics(names: Sequence[str], columns: Sequence[str] | None, origin: str) -> None:
    """A UsageError naming `origin` (where the names came from) for the first name that is not a column
    (nothing to check against when `columns` is None)."""
    from ..errors import UsageError

    if columns is None:
        return
    for name in names:
        if name in columns:
            continue
        hint = difflib.get_close_matches(name, sorted(columns), n=1, cutoff=0.6)
        raise UsageError(f"{origin}: '{name}' is not a runs.csv column of this sweep"
                         + (f"; did you mean '{hint[0]}'?" if hint else " (robotsim sweep --help, docs/sweep.md "
                                                                       "\"What it writes\")"))
