"""The scene glue below both front ends: what the renderer draws of a simulation (video and sandbox alike).

`scene_of(sim)` gives the renderer's keyword arguments for the current state: the text band's fixed slots (with
units), the graph, the points the law drives (when they differ visibly from the centres), the leader's reference
path ahead and behind, and the predicted meeting point on top.
`make_renderer(world, ...)` builds the renderer; pygame is imported only when a renderer is made.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .world import World

if TYPE_CHECKING:
    from .render import Renderer
    from .state import StateView
    from .video import VideoWriter

__all__ = ["scene_of", "frame_of", "make_renderer", "title_of", "VISIBLE_OFFSET", "REFERENCE_SECONDS"]

REFERENCE_SECONDS = 5.0  # s, least of the leader's reference path drawn behind and ahead of the present
VISIBLE_OFFSET = 1.0  # look-ahead points are drawn when they sit this many radii or more ahead (outside the body)
_SAFETY_WORDS = re.compile(r"\bsafety (on|off)\b", re.IGNORECASE)


def title_of(name: str, safety_enabled: bool) -> str:
    """The world's name as a title, with any "safety on/off" in it saying what the filter does now."""
    return _SAFETY_WORDS.sub("safety on" if safety_enabled else "safety OFF", name)


def _drawn_points(sim: StateView) -> np.ndarray | None:
    """The law's driven points, when they are points and sit visibly apart from the centres; else None."""
    law = sim.law
    if not law.quantity.points or sim.count == 0:
        return None
    if sim.lookahead < VISIBLE_OFFSET * float(np.median(sim.radius)):
        return None
    return sim.driven()


def _length(metres: float) -> str:
    """A clearance for the text band: cm below a metre, m above, '-' before there is one."""
    from .render import format_quantity

    if metres == float("inf"):
        return "-"
    return format_quantity(metres * 100, "cm") if metres < 1.0 else format_quantity(metres, "m")


def _metrics(sim: StateView) -> list[Any]:
    """The text band's fixed slots: counts, and every quantity with its unit (the law's: m or rad)."""
    from .render import Slot, format_quantity

    slots = [
        Slot("N", str(sim.count), 6),
        Slot("disagreement", format_quantity(sim.disagreement(), sim.law.quantity.unit), 10),
        Slot("edges", str(sim.topology.edge_count), 7),
        Slot("contacts", str(sim.contacts), 5),
        Slot("min clearance", _length(sim.clearance_after_start), 9),  # what the robots reached
    ]
    if sim.start_clearance < sim.world.safety.margin:  # a start inside the margin is where the world put them
        slots.append(Slot("at start", _length(sim.start_clearance), 9))
    return slots


def _reference_path(sim: StateView) -> tuple[np.ndarray | None, int | None]:
    """The leader's reference points from `span` s behind (not before t = 0) to `span` s ahead, and the index of
    the present one; (None, None) for a law without a reference or a world without its leader."""
    track = getattr(sim.law, "reference", None)
    leader = sim.leader
    if track is None or not callable(track) or not 0 <= leader < sim.count:
        return None, None
    span = max(REFERENCE_SECONDS, sim.world.render.trail_seconds)  # at least as far back as the trails reach
    times = sim.time + np.linspace(-span, span, 81)
    times = times[times >= 0.0]
    return np.array([track(float(t))[0] for t in times]), int(np.searchsorted(times, sim.time))


def scene_of(sim: StateView) -> dict[str, Any]:
    """The renderer keyword arguments for the current state (shared by video and sandbox)."""
    world = sim.world
    predicted = sim.theory.get("predicted_meeting_point")
    reference, reference_now = _reference_path(sim)
    return {
        "time": sim.time,
        "ids": sim.ids,
        "leader_mask": sim.leader_mask,
        "edges": sim.topology.undirected_pairs() if world.render.graph else None,
        "directed": sim.topology.directed,
        "metrics": _metrics(sim),
        "points": _drawn_points(sim),
        "target": None if predicted is None else tuple(predicted),
        "reference": reference,
        "reference_now": reference_now,
    }


def frame_of(sim: StateView, renderer: Renderer) -> np.ndarray:
    """One video frame (H, W, 3) uint8 of the simulation's current state."""
    renderer.title = title_of(sim.world.name, sim.safety_enabled)
    return renderer.frame(sim.poses, sim.radius, **scene_of(sim))


def make_renderer(world: World, width: int, height: int) -> Renderer:
    """The video's renderer for a world, `width` x `height` px."""
    from .render import Renderer

    return Renderer(world.arena.width, world.arena.height, width=width, height=height,
                    trails=world.render.trails, trail_seconds=world.render.trail_seconds,
                    draw_graph=world.render.graph, obstacles=world.arena.obstacles, walls=world.arena.walls,
                    title=world.name, labels=world.render.labels)


def video_observer(writer: VideoWriter, renderer: Renderer, world: World) -> Callable[[StateView], None]:
    """An observer that draws a frame whenever video time passes a frame boundary (world.render.fps, speedup)."""
    interval = world.render.speedup / world.render.fps  # sim seconds per video frame
    state = {"next": 0.0}

    def observe(s: StateView) -> None:
        while s.time + 1e-9 >= state["next"]:
            writer.write(frame_of(s, renderer))
            state["next"] += interval

    return observe
