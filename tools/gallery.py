"""Regenerate the README's gallery: frames of four shipped worlds and one plot, as small PNGs in docs/gallery/.

    python tools/gallery.py            # all of them (about a minute: swarm_1000 runs 15 s of 1000 robots)
    python tools/gallery.py fig9       # only the named ones (keys of SHOTS, or "plot")

Each frame is drawn by the same renderer as the videos, at the moment given below, and written as a compressed
RGB PNG (flat colours: 20-40 KB each).
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from robotsim.config import load  # noqa: E402
from robotsim.render import headless  # noqa: E402

headless()
from robotsim.scene import frame_of, make_renderer  # noqa: E402
from robotsim.simulation import Simulation  # noqa: E402

OUT = ROOT / "docs" / "gallery"
SIZE = (960, 540)  # px of every frame
# name -> (world, time of the frame in s, caption)
SHOTS = {
    "fig9": ("paper_fig9_rendezvous", 6.0, "Fig. 9: six robots on the Fig. 4 graph close in on the predicted point"),
    "head_on_ring": ("head_on_ring", 6.0, "Head-on ring: 20 robots through the centre, the safety filter's worst case"),
    "leader": ("showcase_figure_eight", 18.0, "A leader on a figure-eight, its reference ahead; six followers in V"),
    "swarm": ("swarm_1000", 15.0, "1000 robots on a proximity graph split into clusters"),
}
PLOT_WORLD = "paper_fig9_rendezvous"


def save_png(image: np.ndarray, path: Path) -> int:
    """Write an (H, W, 3) uint8 frame as a compressed RGB PNG; returns its size in bytes.

    The frames are mostly flat colour, so plain RGB compresses to 20-40 KB; a reduced palette would save half
    of that but shifts the robots' colours away from the video's.
    """
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image, "RGB").save(buffer, format="PNG", optimize=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(buffer.getvalue())
    return len(buffer.getvalue())


def shoot(world_name: str, time: float) -> np.ndarray:
    """The video frame of `world_name` at `time` s (trails drawn from the frames before it, as in the video)."""
    world = load(world_name)
    sim = Simulation(world, record=False)
    renderer = make_renderer(world, *SIZE)
    steps = int(round(time / world.sim.control_dt))
    every = max(1, int(round(world.render.speedup / world.render.fps / world.sim.control_dt)))
    for k in range(steps):
        sim.step()
        if k % every == 0 and k * world.sim.control_dt > time - world.render.trail_seconds - 1.0:
            frame_of(sim, renderer)  # for the trails
    return frame_of(sim, renderer)


def plot_png(world_name: str, path: Path) -> int:
    """The paper-style figure of a whole run of `world_name`, as a small PNG."""
    from PIL import Image
    from robotsim import logs
    from robotsim.notebook import summary_dict
    from robotsim.plots import figure

    world = load(world_name)
    result = Simulation(world).run()
    fig = figure(logs.RunLog(result.recorder.arrays(), logs.world_dict(world), summary_dict(result.summary)))
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=60)
    image = np.asarray(Image.open(io.BytesIO(buffer.getvalue())).convert("RGB"))
    return save_png(image, path)


def main(argv: list[str]) -> int:
    wanted = argv or [*SHOTS, "plot"]
    unknown = [w for w in wanted if w not in SHOTS and w != "plot"]
    if unknown:
        print(f"gallery: unknown shot {unknown[0]!r}; choose from {', '.join([*SHOTS, 'plot'])}", file=sys.stderr)
        return 2
    total = 0
    for key in wanted:
        if key == "plot":
            path = OUT / "fig9_plots.png"
            size = plot_png(PLOT_WORLD, path)
        else:
            world_name, time, _ = SHOTS[key]
            path = OUT / f"{key}.png"
            size = save_png(shoot(world_name, time), path)
        total += size
        print(f"{path.relative_to(ROOT)}: {size / 1000:.0f} KB")
    print(f"{total / 1000:.0f} KB in all")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
