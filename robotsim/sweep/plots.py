"""A sweep's figure: each chosen metric against each axis, mean and 5-95 % band over seeds, theory overlaid.

One row per axis, one column per metric. Where the other axes take several values, each combination is its
own line (up to six; beyond that the runs are pooled). Theory from the runs' summaries: the delay and period
stability bounds (`delay_bound`, `period_bound`) as vertical lines on a delay or period axis, and the
predicted rate and convergence time as dashed curves beside the measured ones. Matplotlib's Agg backend:
no display needed.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..fileio import write_atomic
from .table import read_runs

if TYPE_CHECKING:
    from .spec import Sweep

__all__ = ["BOUND_LINES", "THEORY_CURVES", "plot_sweep", "sweep_figure"]

THEORY_CURVES = {"measured_rate": "predicted_rate", "measured_rate_late": "predicted_rate",
                 "convergence_time": "predicted_convergence_time"}
BOUND_LINES = {"sensing.delay": ("delay_bound", "tau*"), "controller.period": ("period_bound", "T*")}
MAX_LINES = 6  # combinations of the other axes drawn as separate lines


def _number(cell: str | None) -> float | None:
    """A CSV cell as a number: booleans as 0 / 1 (so `converged` plots as the fraction converged)."""
    if cell is None or cell == "":
        return None
    if cell in ("true", "True"):
        return 1.0
    if cell in ("false", "False"):
        return 0.0
    try:
        value = float(cell)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _band(samples: list[float]) -> tuple[float, float, float]:
    values = np.asarray(samples, dtype=float)
    return float(values.mean()), float(np.percentile(values, 5)), float(np.percentile(values, 95))


def _label(cell: str) -> str:
    try:
        value = json.loads(cell)
    except ValueError:
        return cell
    if isinstance(value, dict):
        return ", ".join(f"{k}={v}" for k, v in value.items())
    return cell


def sweep_figure(rows: Sequence[dict[str, str]], axis_keys: Sequence[str], metrics: Sequence[str], *,
                 title: str = "", mode: str = "grid") -> Any:
    """The matplotlib Figure of a sweep's ok rows (see the module docstring); random mode: one dot per run."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    ok = [row for row in rows if row.get("status") == "ok"]
    failed = len(rows) - len(ok)
    fig = Figure(figsize=(4.2 * len(metrics), 3.3 * len(axis_keys) + 0.6), layout="constrained")
    grid = fig.subplots(len(axis_keys), len(metrics), squeeze=False)
    for a, key in enumerate(axis_keys):
        others = [k for k in axis_keys if k != key]
        combos: list[tuple[str, ...] | None] = sorted({tuple(row.get(k, "") for k in others) for row in ok})  # type: ignore[assignment]
        if len(combos) > MAX_LINES:
            combos = [None]  # pooled
        x_cells = sorted({row.get(key, "") for row in ok}, key=lambda c: (_number(c) is None, _number(c) or 0, c))
        numeric = all(_number(c) is not None for c in x_cells)
        position: dict[str, float] = {c: (_number(c) or 0.0) if numeric else float(i) for i, c in enumerate(x_cells)}
        axis = _Axis(key, others, x_cells, numeric, position)
        for m, metric in enumerate(metrics):
            _draw_panel(grid[a][m], ok, axis, combos, metric, mode)
    runs = len({row.get("run") for row in rows})
    fig.suptitle(f"{title}: {runs} runs" + (f", {failed} failed (not drawn)" if failed else ""), fontsize="medium")
    return fig


class _Axis(NamedTuple):
    """One sweep axis as a row of panels: its key, the other axes, its values in order and where each is drawn."""

    key: str
    others: list[str]
    x_cells: list[str]
    numeric: bool  # every value is a number: drawn at its value, else at its index with the value as tick label
    position: dict[str, float]


def _draw_panel(ax: Any, ok: list[dict[str, str]], axis: _Axis, combos: list[tuple[str, ...] | None], metric: str,
                mode: str) -> None:
    """One metric against one axis: the runs (random mode) or a line per combination, then bounds and labels."""
    drawn: list[float] = []  # the y values drawn, to choose a log scale
    if mode == "random" and axis.numeric:  # every run is its own point in parameter space: no lines, no bands
        pairs = [(axis.position[row.get(axis.key, "")], y) for row in ok
                 if (y := _number(row.get(metric))) is not None]
        if pairs:
            ax.plot(*zip(*pairs, strict=False), "o", color="C0", markersize=3.5, alpha=0.7, label="one run each")
            drawn.extend(y for _, y in pairs)
        combos_here: list[Any] = []
    else:
        combos_here = list(combos)
    if axis.key == "safety.margin" and metric == "min_clearance" and axis.numeric:
        span = [min(axis.position.values()), max(axis.position.values())]
        ax.plot(span, span, "k:", linewidth=1.2, label="guarantee: clearance >= margin")
    for c, combo in enumerate(combos_here):
        group = [row for row in ok if combo is None or tuple(row.get(k, "") for k in axis.others) == combo]
        drawn.extend(_draw_line(ax, c, combo, group, axis, metric))
    _draw_bounds(ax, ok, axis, combos_here)
    if not axis.numeric:
        ax.set_xticks([axis.position[c] for c in axis.x_cells], [_label(c) for c in axis.x_cells], rotation=20,
                      fontsize="small")
    ax.set_xlabel(axis.key)
    ax.set_ylabel(f"fraction {metric}" if metric == "converged" else metric)
    ax.grid(True, alpha=0.3)
    if metric.startswith("disagreement") and any(v > 0 for v in drawn):
        # consensus decays exponentially: log scale (summaries round below 1e-9 to 0: those are not drawn)
        ax.set_yscale("log", nonpositive="mask")
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize="x-small", loc="best")


def _draw_line(ax: Any, c: int, combo: tuple[str, ...] | None, group: list[dict[str, str]], axis: _Axis,
               metric: str) -> list[float]:
    """One combination of the other axes (or all runs pooled): mean over seeds, 5-95 % band and theory curve.

    A metric with a theory curve is averaged only over the runs where the linear theory applies; the others are
    drawn as grey crosses. Only the first line's band, theory and crosses are labelled, so the legend names each
    kind once. Returns the y values drawn (band lows and crosses) for the log-scale choice.
    """
    theory_name = THEORY_CURVES.get(metric)
    xs, means, lows, highs, theory_x, theory_y = [], [], [], [], [], []
    outside: list[tuple[float, float]] = []  # measured where the linear theory does not apply
    for cell in axis.x_cells:
        at = [row for row in group if row.get(axis.key, "") == cell]
        if theory_name:  # a measured rate is compared with theory only where the theory applies
            outside += [(axis.position[cell], v) for row in at if row.get("theory_applies") == "false"
                        and (v := _number(row.get(metric))) is not None]
            at_values = [row for row in at if row.get("theory_applies") != "false"]
        else:
            at_values = at
        values = [v for v in (_number(row.get(metric)) for row in at_values) if v is not None]
        if values:
            mean, low, high = _band(values)
            xs.append(axis.position[cell])
            means.append(mean)
            lows.append(low)
            highs.append(high)
        if theory_name:
            predicted = [v for v in (_number(row.get(theory_name)) for row in at) if v is not None]
            if predicted:
                theory_x.append(axis.position[cell])
                theory_y.append(float(np.mean(predicted)))
    color = f"C{c % 10}"
    label = None
    if combo is not None and axis.others:
        label = ", ".join(f"{k} = {_label(v)}" for k, v in zip(axis.others, combo, strict=False))
    if xs:
        ax.plot(xs, means, "o-", color=color, markersize=3.5, label=label or "mean over seeds")
        if any(h > lo for lo, h in zip(lows, highs, strict=False)):
            ax.fill_between(xs, lows, highs, color=color, alpha=0.2, linewidth=0,
                            label="5-95 % over seeds" if c == 0 else None)
    if theory_x:
        ax.plot(theory_x, theory_y, "--", color=color, linewidth=1.2,
                label=f"theory ({theory_name})" if c == 0 else None)
    if outside:
        ax.plot(*zip(*outside, strict=False), "x", color="0.55", markersize=4,
                label="theory does not apply (theory_caveats)" if c == 0 else None)
    return lows + [y for _, y in outside]


def _draw_bounds(ax: Any, ok: list[dict[str, str]], axis: _Axis, combos_here: list[Any]) -> None:
    """The stability bound of a delay or period axis (BOUND_LINES) as vertical lines, at most MAX_LINES.

    The bound can depend on the other axes (tau* = pi / (2 gain lambda_max)): one line per value, in the colour
    of the line it belongs to when it differs between lines, else black.
    """
    bound = BOUND_LINES.get(axis.key)
    if not bound or not axis.numeric:
        return
    groups = combos_here or [None]
    found: dict[float, set[int]] = {}
    for c, combo in enumerate(groups):
        for row in ok:
            if combo is None or tuple(row.get(k, "") for k in axis.others) == combo:
                value = _number(row.get(bound[0]))
                if value is not None:
                    found.setdefault(round(value, 6), set()).add(c)
    shared = len(found) == 1
    for k, (value, owners) in enumerate(sorted(found.items())[:MAX_LINES]):
        color = "k" if shared or len(owners) > 1 else f"C{min(owners) % 10}"
        ax.axvline(value, color=color, linestyle=":", linewidth=1.2,
                   label=f"{bound[1]} = {value:.3g} ({bound[0]})" if shared or k < MAX_LINES else None)


def plot_sweep(runs_csv: str | os.PathLike, sweep: Sweep, path: str | os.PathLike, *,
               metrics: Sequence[str] | None = None) -> Path:
    """Draw runs.csv's metrics against the sweep's axes and write the figure (temporary name, then rename)."""
    from ..errors import UsageError

    path = Path(path)
    rows = read_runs(runs_csv)
    chosen = list(metrics or sweep.metrics)
    columns = set(rows[0]) if rows else set()
    unknown = [m for m in chosen if rows and m not in columns]
    if unknown:
        import difflib

        hint = difflib.get_close_matches(unknown[0], sorted(columns), n=1, cutoff=0.6)
        raise UsageError(f"--metrics {unknown[0]}: not a column of {runs_csv}"
                         + (f"; did you mean '{hint[0]}'?" if hint else ""))
    fig = sweep_figure(rows, sweep.axis_keys, chosen, title=sweep.stem, mode=sweep.mode)
    suffix = path.suffix.lower()
    write_atomic(path, lambda out: fig.savefig(out, format=suffix[1:], dpi=110))
    return path
