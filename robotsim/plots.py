"""The paper's figure types from a recorded run, with matplotlib's Agg backend (no display needed).

One figure, six panels: each robot's x(t) and y(t) (the paper's Figs. 6-9), headings theta(t) (Fig. 5), the
paths in the plane with start and end marks, the disagreement on a log scale with the predicted slope
overlaid, and the number of graph edges with the minimum clearance. Robot colours follow the video's palette.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from .fileio import write_atomic
from .laws import lookahead_points
from .logs import RunLog
from .palette import robot_color
from .scene import VISIBLE_OFFSET

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

__all__ = ["robot_color", "figure", "save_figure", "SUFFIXES"]

SUFFIXES = (".png", ".pdf", ".svg")

DATA_HEIGHT = 0.6  # of the graph-and-clearance panel's height, where its curves are drawn (the facts go above)


def _rgb(i: int) -> tuple[float, float, float]:
    r, g, b = robot_color(i)
    return (r / 255.0, g / 255.0, b / 255.0)


def _drives_points(summary: dict) -> bool:
    """The law drives points in the plane (logs from before the law contract: they had a meeting point)."""
    return bool(summary.get("quantity_points", summary.get("final_meeting_point") is not None))


def _quantity(summary: dict) -> tuple[str, str]:
    """The disagreement panel's title and unit: the quantity the law drives (from the run's summary)."""
    points = _drives_points(summary)
    name = summary.get("quantity") or ("look-ahead point" if points else "heading")
    unit = summary.get("quantity_unit") or ("m" if points else "rad")
    if points:
        return f"disagreement |p - 1c| ({name}s)", unit
    return f"{name} disagreement", unit


def figure(run: RunLog, *, title: str | None = None) -> Figure:
    """A matplotlib Figure of a run (Agg canvas; the caller saves or closes it).

    Six panels on a 2x3 grid: the driven quantity's x, y and the headings against time, the paths in the plane,
    the disagreement on a log scale, and the graph's edges with the minimum clearance.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    a = run.arrays
    world = run.world
    summary = run.summary
    t = np.asarray(a["time"], dtype=float)
    poses = np.asarray(a["poses"], dtype=float)
    n = poses.shape[1]
    drives_points = _drives_points(summary)

    fig = Figure(figsize=(15, 8.6), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3)
    # fixed margins: a constrained layout would cost half the drawing time
    fig.subplots_adjust(left=0.05, right=0.955, bottom=0.065, top=0.925, wspace=0.26, hspace=0.3)
    (ax_x, ax_y, ax_h), (ax_path, ax_d, ax_e) = axes
    name = title or summary.get("world") or world.get("name", "run")
    fig.suptitle(name, fontsize=13)

    headings = np.unwrap(poses[:, :, 2], axis=0) if len(t) else poses[:, :, 2]
    lookahead = float(summary.get("lookahead") or 0.0)
    centres = poses[:, :, :2]
    points = lookahead_points(poses, lookahead) if drives_points else centres  # show what the law drives
    radius = float(np.median(world.get("robots", {}).get("radius") or [0.0]))
    # the look-ahead points' paths, where they differ visibly from the centres' (robotsim.scene's rule)
    draw_points = drives_points and lookahead >= VISIBLE_OFFSET * radius
    _draw_robots(axes, t, poses, points, headings, summary.get("leader"), draw_points)
    predicted = _draw_predictions(axes, t, headings, summary, drives_points)
    _label_motion_panels(axes, lookahead, drives_points, draw_points, bool(predicted))
    _draw_disagreement(ax_d, t, np.asarray(a["disagreement"], dtype=float), world, summary)
    _draw_graph_and_clearance(ax_e, t, np.asarray(a["edges"]), np.asarray(a["min_clearance"], dtype=float),
                              _facts(world, summary))
    _legends(axes, n, drives_points and predicted is not None)
    return fig


def _draw_robots(axes: np.ndarray, t: np.ndarray, poses: np.ndarray, points: np.ndarray, headings: np.ndarray,
                 leader: int | None, draw_points: bool) -> None:
    """Each robot's x(t), y(t), heading(t) and path in its video colour, the leader's lines drawn thicker.

    The path panel marks each start (open circle) and end (square) and, with ``draw_points``, the look-ahead
    point's own path (dotted) and end (dot). Many robots get thinner lines and smaller marks so they stay legible.
    """
    (ax_x, ax_y, ax_h), (ax_path, _, _) = axes
    n = poses.shape[1]
    many = n > 12
    width = 0.8 if many else 1.6
    mark = 3 if many else 6
    for i in range(n):
        color = _rgb(i)
        label = f"robot {i}" + (" (leader)" if leader == i else "")
        kw = dict(color=color, lw=width * (1.6 if leader == i else 1.0), label=label)
        ax_x.plot(t, points[:, i, 0], **kw)
        ax_y.plot(t, points[:, i, 1], **kw)
        ax_h.plot(t, headings[:, i], **kw)
        ax_path.plot(poses[:, i, 0], poses[:, i, 1], color=color, lw=width)
        ax_path.plot(poses[0, i, 0], poses[0, i, 1], "o", color=color, ms=mark, mfc="white", mew=1.6 * mark / 6)
        ax_path.plot(poses[-1, i, 0], poses[-1, i, 1], "s", color=color, ms=mark)
        if draw_points:
            ax_path.plot(points[:, i, 0], points[:, i, 1], color=color, lw=0.6 * width, ls=":")
            ax_path.plot(points[-1, i, 0], points[-1, i, 1], ".", color="black", ms=mark * 0.8)


def _draw_predictions(axes: np.ndarray, t: np.ndarray, headings: np.ndarray, summary: dict,
                      drives_points: bool) -> list | None:
    """The theory's predicted meeting point (dashed on x and y, a star on the paths) and balanced heading.

    Returns the predicted meeting point the summary gives (None without one) for the titles and legends.
    """
    (ax_x, ax_y, ax_h), (ax_path, _, _) = axes
    predicted = summary.get("predicted_meeting_point") or summary.get("predicted_consensus")
    if drives_points and predicted is not None and len(predicted) == 2:
        for ax, value in ((ax_x, predicted[0]), (ax_y, predicted[1])):
            ax.axhline(value, color="black", ls="--", lw=1.0, label=f"predicted c = {value:.3g} m")
        # on top of every path and mark, never hidden
        ax_path.plot(*predicted, marker="*", color="black", mfc="gold", ms=15, ls="none", zorder=10)
    heading_target = summary.get("predicted_heading")
    if heading_target is not None and len(t):
        # drawn on the branch nearest the robots' final unwrapped headings
        final = float(np.mean(headings[-1]))
        level = heading_target + 2 * math.pi * round((final - heading_target) / (2 * math.pi))
        ax_h.axhline(level, color="black", ls="--", lw=1.0, label=f"balanced average {heading_target:.3g} rad")
    return predicted


def _label_motion_panels(axes: np.ndarray, lookahead: float, drives_points: bool, draw_points: bool,
                         predicted: bool) -> None:
    """Titles and axis labels of the x, y, heading and path panels, naming the look-ahead point when it is driven.

    The path panel's title is its key: it lists only the marks that are drawn.
    """
    (ax_x, ax_y, ax_h), (ax_path, _, _) = axes
    what = f"look-ahead point ({lookahead:g} m ahead) " if drives_points else ""
    ax_x.set(title=f"{what}x against time", xlabel="time t (s)", ylabel="x (m)")
    ax_y.set(title=f"{what}y against time", xlabel="time t (s)", ylabel="y (m)")
    ax_h.set(title="headings against time", xlabel="time t (s)", ylabel="heading θ (rad, unwrapped)")
    marks = ", · look-ahead point" if draw_points else ""
    ax_path.set(title="paths (○ start, ■ end" + marks + (", ★ predicted c)" if drives_points and predicted else ")"),
                xlabel="x (m)", ylabel="y (m)")
    ax_path.set_aspect("equal", adjustable="datalim")


def _draw_disagreement(ax_d: Axes, t: np.ndarray, d: np.ndarray, world: dict, summary: dict) -> None:
    """The disagreement on a log scale with the measured fit and the predicted slope over the fit window.

    Both slopes start from the fit at the window's start and run over the fitted samples only, so they compare
    directly; the y range follows the simulated curve, and a prediction far off it is cut where it leaves it.
    """
    from .theory import rate_window

    quantity, unit = _quantity(summary)
    positive = np.isfinite(d) & (d > 0)
    ax_d.semilogy(t[positive], d[positive], color="black", lw=1.6, label="simulated")
    window = rate_window(t, d)
    rate = summary.get("predicted_rate")
    measured = summary.get("measured_rate")
    low = high = None
    if positive.any():
        high = float(d[positive].max()) * 2
        low = max(float(d[positive].min()), high * 0.5e-12) * 0.5
    if window.sum() >= 3:
        span = t[window]
        t0 = float(span[0])
        slope, intercept = np.polyfit(span, np.log(d[window]), 1)
        d0 = float(np.exp(intercept + slope * t0))  # both lines start from the fit at the window's start
        # the fit window shaded: the lines run over the samples fitted, no further
        ax_d.axvspan(t0, float(span[-1]), color="tab:blue", alpha=0.07, lw=0, label="fit window")
        if measured is not None:
            ax_d.semilogy(span, d0 * np.exp(measured * (span - t0)), color="tab:blue", lw=2.4, alpha=0.6,
                          label=f"measured slope {measured:.3g} 1/s")
        if rate is not None:
            pred = d0 * np.exp(rate * (span - t0))
            # a prediction far off the measured slope leaves the panel: drawn only while it is inside it
            inside = np.ones(span.shape, dtype=bool) if low is None else (pred >= low) & (pred <= high)
            ax_d.semilogy(np.where(inside, span, np.nan), np.where(inside, pred, np.nan), color="tab:red", ls="--",
                          lw=1.6, label=_predicted_label(world, summary, rate))
    ax_d.set(title=quantity, xlabel="time t (s)", ylabel=f"disagreement ({unit}, log scale)")
    if low is not None:
        ax_d.set_ylim(low, high)
    ax_d.legend(loc="best", fontsize=8)
    ax_d.grid(True, which="major", alpha=0.3)


def _draw_graph_and_clearance(ax_e: Axes, t: np.ndarray, edges: np.ndarray, clearance: np.ndarray, facts: str) -> None:
    """The graph's edge count (left axis) and the minimum clearance so far (right axis), with the facts box.

    Both curves keep to the lower DATA_HEIGHT of the panel so the facts box sits in the band above them, never
    over a curve.
    """
    ax_e.step(t, edges, where="post", color="tab:gray", lw=1.4)
    ax_e.set(title="graph and clearance", xlabel="time t (s)", ylabel="edges in the graph")
    ax_e.set_ylim(0, max(int(edges.max()) if edges.size else 1, 1) / DATA_HEIGHT)
    # a linear axis's default locator is a MaxNLocator: integer ticks for a count
    cast("MaxNLocator", ax_e.yaxis.get_major_locator()).set_params(integer=True)
    ax_c = ax_e.twinx()
    ax_c.plot(t, clearance * 100, color="tab:purple", lw=1.4)
    ax_c.set_ylabel("min clearance so far (cm)", color="tab:purple")
    finite = clearance[np.isfinite(clearance)] * 100
    if finite.size:
        bottom, top = min(0.0, float(finite.min())) - 0.5, float(finite.max()) + 0.5
        ax_c.set_ylim(bottom, bottom + (top - bottom) / DATA_HEIGHT)
    ax_e.set_ylabel("edges in the graph", color="tab:gray")  # each axis labelled in its curve's colour
    ax_c.text(0.02, 0.97, facts, transform=ax_e.transAxes, fontsize=8, va="top", family="monospace",
              bbox=dict(boxstyle="round", fc="white", ec="0.8", alpha=0.9))


def _legends(axes: np.ndarray, n: int, predicted_points: bool) -> None:
    """Grids on the time panels; the robots' legend on the heading panel and the predictions' on the x panel.

    With more than 12 robots a legend of robots would cover the curves, so none is drawn.
    """
    (ax_x, ax_y, ax_h), _ = axes
    for ax in (ax_x, ax_y, ax_h):
        ax.grid(True, alpha=0.3)
    handles, labels = ax_x.get_legend_handles_labels()
    if n > 12:
        return
    ax_h.legend(*ax_h.get_legend_handles_labels(), loc="best", fontsize=8, ncol=1 if n <= 6 else 2)
    if predicted_points:
        ax_x.legend([h for h, lab in zip(handles, labels, strict=True) if lab.startswith("predicted")],
                    [lab for lab in labels if lab.startswith("predicted")], loc="best", fontsize=8)


def _predicted_label(world: dict, summary: dict, rate: float) -> str:
    delay = summary.get("delay_effective") or 0
    period = world.get("controller", {}).get("period")
    extra = []
    if delay:
        extra.append(f"delay {delay:g} s")
    if period:
        extra.append(f"period {period:g} s")
    if extra:
        return f"predicted slope {rate:.3g} 1/s ({', '.join(extra)})"
    at_start = " (graph at t = 0)" if world.get("graph", {}).get("kind") == "proximity" else ""
    return f"predicted slope −g Re λ₂ ≈ {rate:.3g} 1/s{at_start}"


def _facts(world: dict, summary: dict) -> str:
    def fmt(value, unit=""):
        return "-" if value is None else f"{value:.3g}{unit}"

    lines = [f"robots {summary.get('robots')}, {world.get('graph', {}).get('kind')} graph, "
             f"{summary.get('law') or world.get('controller', {}).get('kind')}, gain "
             f"{world.get('controller', {}).get('gain')}",
             f"rate: measured {fmt(summary.get('measured_rate'))}, predicted {fmt(summary.get('predicted_rate'))} 1/s",
             f"bounds: delay τ* {fmt(summary.get('delay_bound'), ' s')}, "
             f"period T* {fmt(summary.get('period_bound'), ' s')}",
             f"final disagreement {fmt(summary.get('disagreement_final'))}, contacts {summary.get('robot_contacts')}"]
    return "\n".join(lines)


def save_figure(run: RunLog, path: str | os.PathLike, *, title: str | None = None) -> Path:
    """Draw and write the figure (.png, .pdf or .svg) to a temporary name, then rename."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: a plot must end in {', '.join(SUFFIXES)}")
    fig = figure(run, title=title)
    write_atomic(path, lambda out: fig.savefig(out, format=suffix[1:]))
    return path
