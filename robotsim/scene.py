"""The scene glue below both front ends: what the renderer draws of a simulation (video and sandbox alike).

`scene_of(sim)` gives the renderer's keyword arguments for the current state: the info line, the graph, the
points the law drives (when they differ visibly from the centres) and the predicted meeting point on top.
`make_renderer(world, ...)` builds the renderer; pygame is imported only when a renderer is made.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import World

if TYPE_CHECKING:
    from .render import Renderer
    from .simulation import Simulation

__all__ = ["scene_of", "frame_of", "make_renderer", "title_of", "VISIBLE_OFFSET"]

VISIBLE_OFFSET = 1.0  # look-ahead points are drawn when they sit this many radii or more ahead (outside the body)
_SAFETY_WORDS = re.compile(r"\bsafety (on|off)\b", re.IGNORECASE)


def title_of(name: str, safety_enabled: bool) -> str:
    """The world's name as a title, with any "safety on/off" in it saying what the filter does now."""
    return _SAFETY_WORDS.sub("safety on" if safety_enabled else "safety OFF", name)


def _drawn_points(sim: Simulation) -> np.ndarray | None:
    """The law's driven points, when they are points and sit visibly apart from the centres; else None."""
    law = sim.law
    if not law.quantity.points or sim.count == 0:
        return None
    if sim.lookahead < VISIBLE_OFFSET * float(np.median(sim.radius)):
        return None
    return sim.driven()


def scene_of(sim: Simulation) -> dict[str, Any]:
    """The renderer keyword arguments for the current state (shared by video and sandbox)."""
    world = sim.world
    clearance = sim.min_clearance
    unit = sim.law.quantity.unit
    lines = [f"N = {sim.count}   disagreement {sim.disagreement():.3g} {unit}   edges {sim.topology.edge_count}   "
             f"contacts {sim.contacts}   min clearance "
             f"{(f'{clearance * 100:.1f} cm') if clearance != float('inf') else '-'}"]
    predicted = sim.theory.get("predicted_meeting_point")
    return {
        "time": sim.time,
        "ids": sim.ids,
        "leader_mask": sim.leader_mask,
        "edges": sim.topology.undirected_pairs() if world.render.graph else None,
        "directed": sim.topology.directed,
        "lines": lines,
        "points": _drawn_points(sim),
        "target": None if predicted is None else tuple(predicted),
    }


def frame_of(sim: Simulation, renderer: Renderer) -> np.ndarray:
    """One video frame (H, W, 3) uint8 of the simulation's current state."""
    renderer.title = title_of(sim.world.name, sim.safety_enabled)
    return renderer.frame(sim.poses, sim.radius, **scene_of(sim))


def make_renderer(world: World, width: int, height: int) -> Renderer:
    """The video's renderer for a world, `width` x `height` px."""
    from .render import Renderer

    return Renderer(world.arena.width, world.arena.height, width=width, height=height,
                    trails=world.render.trails, trail_seconds=world.render.trail_seconds,
                    draw_graph=world.render.graph, obstacles=world.arena.obstacles, walls=world.arena.walls,
                    title=world.name)
