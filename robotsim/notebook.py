"""Runs shown inline in Jupyter: `robotsim.show(world)` renders a quick clip and returns an object whose
`_repr_html_` embeds the video (as a data URI) beside the run's key numbers; `Result` shows the numbers too.

Nothing here needs Jupyter: `_repr_html_` is the plain-HTML protocol IPython calls, so tests call it directly.
"""

from __future__ import annotations

import base64
import html
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["show", "Clip", "summary_html", "summary_dict", "KEY_NUMBERS"]

# (summary key, label, unit) shown inline for a run
KEY_NUMBERS = (
    ("robots", "robots", ""),
    ("sim_time", "simulated", "s"),
    ("converged", "converged", ""),
    ("convergence_time", "converged at", "s"),
    ("predicted_convergence_time", "predicted to converge by", "s"),
    ("final_meeting_point", "met at", "m"),
    ("predicted_meeting_point", "predicted meeting point", "m"),
    ("final_spread", "final spread", "m"),
    ("disagreement_final", "final disagreement", ""),
    ("measured_rate", "measured rate", "1/s"),
    ("predicted_rate", "predicted rate", "1/s"),
    ("measured_rate_window", "measured rate where the theory applies", "1/s"),
    ("theory_applies", "linear theory applies", ""),
    ("theory_caveats", "why not", ""),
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


def summary_dict(summary: Any) -> dict[str, Any]:
    """A run's summary as a plain dict, whether it is one already or a typed summary with `to_dict()`."""
    to_dict = getattr(summary, "to_dict", None)
    return dict(to_dict()) if callable(to_dict) else dict(summary)


def summary_html(summary: Any, *, title: str | None = None) -> str:
    """A small table of the run's key numbers (those the summary has), with units."""
    summary = summary_dict(summary)
    e = html.escape
    quantity_unit = str(summary.get("quantity_unit") or "")  # the law's: m or rad
    rows = "".join(
        f"<tr><td style=\"color:#585d66;padding:1px 10px 1px 0\">{e(label)}</td>"
        f"<td style=\"font-family:monospace\">"
        f"{e(_value(summary[key], quantity_unit if key == 'disagreement_final' else unit))}</td></tr>"
        for key, label, unit in KEY_NUMBERS if summary.get(key) is not None and summary.get(key) != [])
    head = f"<b>{e(title)}</b>" if title else ""
    return f"<div>{head}<table style=\"border-collapse:collapse\">{rows}</table></div>"


@dataclass
class Clip:
    """A rendered run: the MP4's bytes, the run's result and its world; shows itself in a notebook."""

    video: bytes
    result: Any
    world: Any

    def _repr_html_(self) -> str:
        data = base64.b64encode(self.video).decode("ascii")
        video = (f"<video controls autoplay muted loop playsinline style=\"max-width:100%\" "
                 f"src=\"data:video/mp4;base64,{data}\"></video>")
        return (f"<div style=\"display:flex;gap:16px;align-items:flex-start;flex-wrap:wrap\">"
                f"<div>{video}</div>{summary_html(self.result.summary, title=self.world.name)}</div>")

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the clip's MP4 to `path` (temporary name, then rename)."""
        from .fileio import write_atomic

        path = Path(path)
        write_atomic(path, lambda out: out.write(self.video))
        return path


def show(world: Any, *, duration: float | None = None, width: int = 640, height: int = 368) -> Clip:
    """Run `world` (a World, a path or a shipped world's name) to `duration` s (default its own) and film it.

    The clip is small (640 x 368 px by default) so it embeds well; no file is left behind.
    """
    from .config import load
    from .scene import make_renderer, video_observer
    from .simulation import Simulation
    from .video import VideoWriter, even_size
    from .world import World

    if not isinstance(world, World):
        world = load(world)
    width, height = even_size(width, height)
    sim = Simulation(world)
    renderer = make_renderer(world, width, height)
    with tempfile.TemporaryDirectory(prefix="robotsim-show-") as folder:
        path = Path(folder) / "clip.mp4"
        writer = VideoWriter(path, width, height, world.render.fps)
        try:
            result = sim.run(duration, observers=[video_observer(writer, renderer, world)])
            writer.close()
        except BaseException:
            writer.abort()
            raise
        video = path.read_bytes()
    return Clip(video=video, result=result, world=world)
