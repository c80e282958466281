"""A run's key numbers as a small HTML table (Jupyter's view of a result, the run report's header).

Plain Python: it imports nothing of robotsim, so the notebook, the report and the summary all share it.
"""

from __future__ import annotations

import html
from typing import Any

__all__ = ["KEY_NUMBERS", "summary_dict", "summary_html"]

# (summary key, label, unit) shown inline for a run; "a.b" is entry b of the summary's dict a
KEY_NUMBERS = (
    ("law", "law", ""),
    ("robots", "robots", ""),
    ("sim_time", "simulated", "s"),
    ("converged", "converged", ""),
    ("convergence_time", "converged at", "s"),
    ("predicted_convergence_time", "predicted to converge by", "s"),
    ("final_meeting_point", "met at", "m"),  # "centroid at the end (not met)" when the run did not converge
    ("predicted_meeting_point", "predicted meeting point", "m"),
    ("final_spread", "final spread", "m"),
    ("disagreement_final", "final disagreement", ""),
    ("measured_rate", "measured rate", "1/s"),
    ("predicted_rate", "predicted rate", "1/s"),
    ("measured_rate_window", "measured rate where the theory applies", "1/s"),
    ("theory_applies", "linear theory applies", ""),
    ("theory_caveats", "why not", ""),
    ("measured_graph.spanning_tree_fraction", "share of steps whose measured graph has a directed spanning tree",
     ""),
    ("measured_graph.mean_in_degree", "mean in- (= out-) degree of the measured graph", ""),
    ("robot_contacts", "robot contacts", ""),
    ("min_clearance", "minimum clearance", "m"),
)


def _value(value: Any, unit: str) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        text = "; ".join(value)  # reasons, e.g. theory_caveats
    elif isinstance(value, (list, tuple)):
        text = "(" + ", ".join(f"{float(v):.4g}" for v in value) + ")"
    elif isinstance(value, float):
        text = f"{value:.4g}"
    else:
        text = str(value)
    return f"{text} {unit}" if unit else text


def _label(key: str, label: str, summary: dict[str, Any]) -> str:
    """A row's label; the driven points' final mean is where they met only when the run converged."""
    if key == "final_meeting_point" and not summary.get("converged"):
        return "centroid at the end (not met)"
    return label


def summary_dict(summary: Any) -> dict[str, Any]:
    """A run's summary as a plain dict, whether it is one already or a typed summary with `to_dict()`."""
    to_dict = getattr(summary, "to_dict", None)
    return dict(to_dict()) if callable(to_dict) else dict(summary)


def _entry(summary: dict[str, Any], key: str) -> Any:
    """summary[key], or for "a.b" summary["a"]["b"]; None where absent."""
    value: Any = summary
    for part in key.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    return value


def summary_html(summary: Any, *, title: str | None = None) -> str:
    """A small table of the run's key numbers (those the summary has), with units."""
    summary = summary_dict(summary)
    e = html.escape
    quantity_unit = str(summary.get("quantity_unit") or "")  # the law's: m or rad
    rows = "".join(
        f"<tr><td style=\"color:#585d66;padding:1px 10px 1px 0\">{e(_label(key, label, summary))}</td>"
        f"<td style=\"font-family:monospace\">"
        f"{e(_value(_entry(summary, key), quantity_unit if key == 'disagreement_final' else unit))}</td></tr>"
        for key, label, unit in KEY_NUMBERS if _entry(summary, key) not in (None, "", []))
    head = f"<b>{e(title)}</b>" if title else ""
    return f"<div>{head}<table style=\"border-collapse:collapse\">{rows}</table></div>"
