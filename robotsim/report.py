"""A run's report: one self-contained HTML page with the video, the paper-style plots, theory against
measurement, the world file, versions and the command that reproduces it.

The page needs no server and no network: the plots are embedded as PNG data URIs, the styles are inline, and
the video is linked by a path relative to the page (the MP4 beside it; H.264 plays in Chromium, Firefox and
Safari). `robotsim run WORLD --report out/NAME.html` writes it, under a temporary name then renamed.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
import platform
import shlex
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from .notebook import summary_dict
from .sensed_graph import graph_line

__all__ = ["theory_rows", "versions", "render_report", "write_report", "html_page", "SUFFIXES"]

SUFFIXES = (".html", ".htm")
_PACKAGES = ("robotsim", "numpy", "scipy", "pymunk", "networkx", "pygame-ce", "imageio", "imageio-ffmpeg",
             "matplotlib")


def versions() -> dict[str, str]:
    """Python, the platform and the installed version of each package robotsim runs on."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _number(value: Any, unit: str = "", digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, (list, tuple)):
        return "(" + ", ".join(f"{float(v):.{digits}g}" for v in value) + ")" + (f" {unit}" if unit else "")
    if isinstance(value, bool):
        return "yes" if value else "no"
    v = float(value)
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}" + (f" {unit}" if unit else "")


def _distance(a: Sequence[float] | None, b: Sequence[float] | None) -> float | None:
    if a is None or b is None:
        return None
    return math.dist([float(v) for v in a], [float(v) for v in b])


def theory_rows(summary: dict) -> list[tuple[str, str, str, str, str]]:
    """(quantity, predicted, measured, difference, note) for each prediction the summary carries."""
    rows: list[tuple[str, str, str, str, str]] = []
    s = summary.get
    if s("predicted_meeting_point") is not None:
        d = _distance(s("predicted_meeting_point"), s("final_meeting_point"))
        rows.append(("meeting point of the look-ahead points", _number(s("predicted_meeting_point"), "m"),
                     _number(s("final_meeting_point"), "m"), _number(d, "m"), "distance; p^T x(0), eq. 16"))
    if s("predicted_consensus") is not None and s("predicted_meeting_point") is not None:  # a meeting group
        d = _distance(s("predicted_consensus"), s("final_centroid"))
        rows.append(("consensus of the centres", _number(s("predicted_consensus"), "m"),
                     _number(s("final_centroid"), "m"), _number(d, "m"), "final centroid; distance"))
    predicted_heading = s("predicted_heading")
    if predicted_heading is not None:
        headings = s("final_headings") or []
        measured = math.atan2(sum(math.sin(h) for h in headings), sum(math.cos(h) for h in headings)) \
            if headings else None
        diff = None if measured is None else abs(math.remainder(measured - float(predicted_heading), 2 * math.pi))
        rows.append(("common heading", _number(predicted_heading, "rad"), _number(measured, "rad"),
                     _number(diff, "rad"), "circular mean of the final headings"))
    rate, measured_rate = s("predicted_rate"), s("measured_rate")
    if rate is not None or measured_rate is not None:
        diff = None if rate is None or measured_rate is None else measured_rate - rate
        rows.append(("convergence rate of the disagreement", _number(rate, "1/s"), _number(measured_rate, "1/s"),
                     _number(diff, "1/s"), "slope of ln(disagreement); measured minus predicted"))
        window, windowed = s("theory_window"), s("measured_rate_window")
        if window is not None and windowed is not None and rate is not None:
            rows.append((f"rate where the theory applies (t = {window[0]:.3g}-{window[1]:.3g} s)",
                         _number(rate, "1/s"), _number(windowed, "1/s"), _number(windowed - rate, "1/s"),
                         "fitted over that window only"))
    t_pred, t_meas = s("predicted_convergence_time"), s("convergence_time")
    if t_pred is not None or t_meas is not None:
        diff = None if t_pred is None or t_meas is None else t_meas - t_pred
        rows.append(("time to converge", _number(t_pred, "s"), _number(t_meas, "s"), _number(diff, "s"),
                     "predicted: disagreement / 100; measured: the run's own test, held 1 s"))
    if s("delay_bound") is not None:
        bound, used = s("delay_bound"), s("delay_effective")
        continuous = _number(s("delay_bound_continuous"), "s")
        rows.append(("delay bound tau*", _number(bound, "s"), _number(used, "s") + " used",
                     _number(None if used is None else bound - used, "s"),
                     f"as the world runs; stable while the delay is below it (continuous {continuous})"))
    if s("period_bound") is not None:
        bound, used = s("period_bound"), s("period_effective")
        continuous = _number(s("period_bound_continuous"), "s")
        rows.append(("sample period bound T*", _number(bound, "s"), _number(used, "s") + " used",
                     _number(None if used is None else bound - used, "s"),
                     f"as the world runs; stable while the period is below it (continuous {continuous})"))
    if s("predicted_noise_disagreement") is not None:
        unit = s("quantity_unit") or "m"
        pred, meas = s("predicted_noise_disagreement"), s("disagreement_final")
        rows.append(("steady disagreement under measurement noise", _number(pred, unit), _number(meas, unit),
                     _number(None if meas is None else meas - pred, unit), "final value; measured minus predicted"))
    if s("time_constant") is not None:
        rows.append(("time constant 1 / (gain lambda2)", _number(s("time_constant"), "s"), "-", "-",
                     "the slowest mode of the graph at t = 0"))
    if s("theory_applies") is False:  # every prediction is marked, each reason on a row of its own
        rows = [(q, p, m, d, f"theory does not apply; {n}") for q, p, m, d, n in rows]
        rows += [("why the linear theory does not apply", "-", "-", "-", reason)
                 for reason in s("theory_caveats") or []]
    return rows


def _plot_png(world: Any, result: Any) -> bytes | None:
    """The paper-style figure as PNG bytes (None without a recorder)."""
    if result.recorder is None:
        return None
    from . import logs
    from .plots import figure

    arrays = result.recorder.arrays()
    run = logs.RunLog(arrays, logs.world_dict(world), summary_dict(result.summary))
    fig = figure(run)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buffer.getvalue()


_STYLE = """
body { font-family: "DejaVu Sans", system-ui, sans-serif; margin: 2rem auto; max-width: 72rem; color: #1c1f24;
       padding: 0 1rem; line-height: 1.45; }
h1 { font-size: 1.6rem; margin-bottom: .2rem; } h2 { font-size: 1.2rem; margin-top: 2rem; }
.sub { color: #585d66; margin-top: 0; }
video, img { max-width: 100%; border: 1px solid #d0d4da; }
table { border-collapse: collapse; margin: .5rem 0; font-variant-numeric: tabular-nums; }
th, td { border-bottom: 1px solid #e1e4e8; padding: .3rem .7rem; text-align: left; vertical-align: top; }
th { background: #f1f2f5; } td.num { font-family: "DejaVu Sans Mono", monospace; white-space: nowrap; }
td.words { white-space: normal; overflow-wrap: anywhere; }
.facts td.words { max-width: 40rem; }
.note { color: #585d66; font-size: .85rem; white-space: normal; display: block; max-width: 40rem;
        font-family: "DejaVu Sans", system-ui, sans-serif; }
pre { background: #f6f7f9; border: 1px solid #e1e4e8; padding: .8rem; overflow-x: auto; font-size: .85rem; }
code { font-family: "DejaVu Sans Mono", monospace; }
.facts td:first-child { color: #585d66; }
"""


# what the summary's wall_time measures (robotsim.simulation: the sum of the control steps' own durations)
WORDS = ("how it met", "why not met", "measured graph")  # facts that are sentences: they wrap
WALL_TIME_NOTE = ("the control steps alone (sensing, the law, the safety filter, physics, recording); not "
                  "loading or building the world, drawing and encoding the video, or writing the outputs")


def render_report(world: Any, result: Any, *, video: str | None = None, command: Sequence[str] | None = None,
                  world_text: str | None = None, plot_png: bytes | None = None) -> str:
    """The page as a string. `video` is the MP4's path relative to the page (None: no video)."""
    summary = summary_dict(result.summary)
    e = html.escape
    parts = [f"<p class=\"sub\">robotsim run report, {e(datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC'))}"
             f" &middot; {summary.get('robots', '-')} robots &middot; seed {summary.get('seed', '-')}</p>\n"]
    met = summary.get("convergence_time")
    state = (f"converged at t = {met:g} s" if summary.get("converged") and met is not None else "not converged")
    # (label, value, note): a sentence wraps (class words); a number stays on one line (class num)
    facts: list[tuple[str, str, str]] = [
        ("law", " driving ".join(str(v) for v in (summary.get("law"), summary.get("quantity")) if v) or "-", ""),
        ("outcome", f"{state} (ran {summary.get('sim_time', 0):g} s)", ""),
        ("how it met" if summary.get("converged") else "why not met", str(summary.get("convergence") or "-"), ""),
        ("final disagreement", _number(summary.get("disagreement_final"), summary.get("quantity_unit") or ""), ""),
        ("final spread", _number(summary.get("final_spread"), "m"), ""),
        ("robot contacts", str(summary.get("robot_contacts", "-")), ""),
        ("minimum clearance", _number(summary.get("min_clearance"), "m"), ""),
        ("wall time", _number(summary.get("wall_time"), "s", 3), WALL_TIME_NOTE),
    ]
    graph = graph_line(summary.get("measured_graph") or {})
    if graph:  # what the sensor measured, over the run
        facts.insert(-1, ("measured graph", graph.removeprefix("measured graph: "), ""))
    parts.append("<table class=\"facts\">\n" + "".join(
        f"<tr><td>{e(k)}</td><td class=\"{'words' if k in WORDS else 'num'}\">{e(v)}"
        + (f"<span class=\"note\">{e(note)}</span>" if note else "") + "</td></tr>\n"
        for k, v, note in facts) + "</table>\n")
    parts.append("<h2>Video</h2>\n")
    if video is not None:
        parts.append(f"<video controls muted preload=\"auto\" src=\"{e(video)}\" width=\"{world.render.width}\">"
                     f"<a href=\"{e(video)}\">{e(video)}</a></video>\n"
                     f"<p class=\"sub\">{e(video)} (beside this page)</p>\n")
    else:
        parts.append("<p>No video for this run (--no-video).</p>\n")
    parts.append("<h2>Theory against measurement</h2>\n")
    rows = theory_rows(summary)
    if rows:
        parts.append("<table class=\"theory\">\n<tr><th>quantity</th><th>predicted</th><th>measured</th>"
                     "<th>difference</th><th>note</th></tr>\n" + "".join(
                         f"<tr><td>{e(q)}</td><td class=\"num\">{e(p)}</td><td class=\"num\">{e(m)}</td>"
                         f"<td class=\"num\">{e(d)}</td><td>{e(n)}</td></tr>\n" for q, p, m, d, n in rows)
                     + "</table>\n")
    else:
        parts.append("<p>This law carries no prediction to compare.</p>\n")
    parts.append("<h2>Plots</h2>\n")
    if plot_png is not None:
        data = base64.b64encode(plot_png).decode("ascii")
        parts.append(f"<img alt=\"paper-style plots of the run\" src=\"data:image/png;base64,{data}\">\n")
    else:
        parts.append("<p>No plots: the run kept no record.</p>\n")
    if command:
        parts.append(f"<h2>Reproduce</h2>\n<pre><code>{e(shlex.join(command))}</code></pre>\n")
    parts.append("<h2>Versions</h2>\n<table class=\"facts\">\n" + "".join(
        f"<tr><td>{e(k)}</td><td class=\"num\">{e(v)}</td></tr>\n" for k, v in versions().items()) + "</table>\n")
    if world_text is not None:
        parts.append(f"<h2>World file</h2>\n<p class=\"sub\">{e(str(world.source))}</p>\n"
                     f"<pre><code>{e(world_text)}</code></pre>\n")
    return html_page(f"{world.name}: robotsim run report", world.name, "".join(parts))


def html_page(title: str, heading: str, body: str) -> str:
    """A whole page in the report's design (inline styles, nothing fetched): `body` is trusted HTML.

    Other pages (a sweep's report, say) reuse it so every robotsim page looks alike.
    """
    e = html.escape
    return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{e(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
            f"<h1>{e(heading)}</h1>\n{body}</body>\n</html>\n")


def write_report(path: str | os.PathLike[str], world: Any, result: Any, *, video: str | os.PathLike[str] | None = None,
                 command: Sequence[str] | None = None) -> Path:
    """Write the report page to `path` (temporary name, then rename); `video` is the MP4's real path."""
    from .fileio import write_atomic

    path = Path(path)
    relative = None
    if video is not None:
        relative = Path(os.path.relpath(Path(video).resolve(), path.resolve().parent)).as_posix()
    try:
        text = Path(world.source).read_text(encoding="utf-8")
    except OSError:
        text = None
    page = render_report(world, result, video=relative, command=command or [sys.argv[0], *sys.argv[1:]],
                         world_text=text, plot_png=_plot_png(world, result))
    write_atomic(path, lambda out: out.write(page.encode("utf-8")))
    return path
