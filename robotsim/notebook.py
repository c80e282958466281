"""Runs shown inline in Jupyter: `robotsim.show(world)` renders a quick clip and returns an object whose
`_repr_html_` embeds the video (as a data URI) beside the run's key numbers; `Result` shows the numbers too.

Nothing here needs Jupyter: `_repr_html_` is the plain-HTML protocol IPython calls, so tests call it directly.
"""

from __future__ import annotations

import base64
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .keynumbers import KEY_NUMBERS, summary_dict, summary_html

__all__ = ["show", "Clip", "summary_html", "summary_dict", "KEY_NUMBERS"]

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
    from .render import headless

    headless()  # the clip is drawn off-screen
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
            result = sim.run(until=duration, observers=[video_observer(writer, renderer, world)])
            writer.close()
        except BaseException:
            writer.abort()
            raise
        video = path.read_bytes()
    return Clip(video=video, result=result, world=world)
