"""The scene glue below both front ends: what a frame of a simulation shows (video and sandbox alike).

`scene_of(view)` gives the `robotsim.render.Scene` of the current state: the title (with the safety filter's
live state), the text band's fixed slots (with units), the graph (with cameras: the edges the last step
measured, the lines of sight a body blocked and each robot's cone), the points the law drives (when they differ
visibly from the centres), the leader's reference path ahead and behind, and the predicted meeting point.
It reads only the simulation's read-only view (`sim.view`, a robotsim.state.StateView).
`make_renderer(world, ...)` builds the renderer; pygame is imported only when a renderer is made.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from .render.scene import Scene, Slot, format_quantity, quantity_chars
from .world import World

if TYPE_CHECKING:
    from .render import Renderer
    from .state import StateView
    from .video import VideoWriter

__all__ = ["scene_of", "frame_of", "make_renderer", "cones_on", "title_of", "video_observer", "VISIBLE_OFFSET",
           "REFERENCE_SECONDS"]

REFERENCE_SECONDS = 5.0  # s, least of the leader's reference path drawn behind and ahead of the present
VISIBLE_OFFSET = 1.0  # look-ahead points are drawn when they sit this many radii or more ahead (outside the body)
_SAFETY_WORDS = re.compile(r"\bsafety (on|off)\b", re.IGNORECASE)


def title_of(name: str, safety_enabled: bool) -> str:
    """The world's name as a title, with any "safety on/off" in it saying what the filter does now."""
    return _SAFETY_WORDS.sub("safety on" if safety_enabled else "safety OFF", name)


def mentions_safety(name: str) -> bool:
    """Whether a world's name says "safety on" or "safety off" (then `title_of` keeps it true)."""
    return _SAFETY_WORDS.search(name) is not None


def _length(metres: float) -> str:
    """A clearance for the text band: cm below a metre, m above, '-' before there is one."""
    if metres == float("inf"):
        return "-"
    return format_quantity(metres * 100, "cm") if metres < 1.0 else format_quantity(metres, "m")


def scene_of(sim: StateView) -> Scene:
    """The frame of the simulation's current state (shared by video and sandbox)."""
    world = sim.world
    law = sim.law
    # the text band's fixed slots: counts, and every quantity with its unit (the law's: m or rad), each as
    # wide as its widest value so that nothing moves when a number widens
    unit = law.quantity.unit
    metrics = [
        Slot("N", str(sim.count), 6),
        Slot("disagreement", format_quantity(sim.disagreement(), unit), quantity_chars(unit)),
        Slot("edges", str(sim.sight.edge_count if sim.world.has_camera else sim.topology.edge_count), 7),
        Slot("contacts", str(sim.contacts), 5),
        Slot("min clearance", _length(sim.clearance_after_start), quantity_chars("cm")),  # what robots reached
    ]
    if sim.start_clearance < world.safety.margin:  # a start inside the margin is where the world put them
        metrics.append(Slot("at start", _length(sim.start_clearance), quantity_chars("cm")))
    # the law's driven points, when they are points and sit visibly apart from the centres
    points = None
    if law.quantity.points and sim.count and sim.lookahead >= VISIBLE_OFFSET * float(np.median(sim.radius)):
        points = sim.driven()
    # the leader's reference points from `span` s behind (not before t = 0) to `span` s ahead
    reference, reference_now = None, None
    track = getattr(law, "reference", None)  # only leader-following laws have one
    if track is not None and callable(track) and 0 <= sim.leader < sim.count:
        span = max(REFERENCE_SECONDS, world.render.trail_seconds)  # at least as far back as the trails reach
        times = sim.time + np.linspace(-span, span, 81)
        times = times[times >= 0.0]
        reference = np.array([track(float(t))[0] for t in times])
        reference_now = int(np.searchsorted(times, sim.time))
    predicted = sim.theory.get("predicted_meeting_point")
    target = None if predicted is None else (float(predicted[0]), float(predicted[1]))
    edges, directed, occluded = _graph_of(sim)
    return Scene(
        poses=sim.poses, radii=sim.radius, time=sim.time, ids=sim.ids, leader_mask=sim.leader_mask,
        edges=edges if world.render.graph else None, directed=directed, fov=sim.fov, camera_range=sim.camera_range,
        occluded=occluded, metrics=metrics, points=points, target=target,
        reference=reference, reference_now=reference_now, title=title_of(world.name, sim.safety_enabled))


def _graph_of(sim: StateView) -> tuple[np.ndarray | None, bool, np.ndarray | None]:
    """(edges (E, 2) [sender, receiver], directed, occluded (K, 2) [sender, receiver] or None) to draw. With
    cameras, the edges the last step actually measured (none before the first step) and the lines of sight a
    body blocked; without, the sensing graph (its undirected pairs once each)."""
    if not sim.world.has_camera:
        return sim.topology.undirected_pairs(), sim.topology.directed, None
    if not sim.steps:
        return None, True, None
    sight = sim.sight
    edges = np.stack((sight.sender, sight.receiver), axis=1)
    occluded = np.stack((sight.occluded_sender, sight.occluded_receiver), axis=1) if sight.occluded_count else None
    return edges, True, occluded


def frame_of(sim: StateView, renderer: Renderer) -> np.ndarray:
    """One video frame (H, W, 3) uint8 of the simulation's current state."""
    return renderer.frame(scene_of(sim))


def cones_on(world: World) -> bool:
    """Whether the world's frames draw camera cones: `[render] cones`, by default when some camera's field of
    view is under 360 degrees."""
    if world.render.cones is not None:
        return world.render.cones
    return bool(np.any(world.robots.fov < 2 * np.pi))


def make_renderer(world: World, width: int, height: int) -> Renderer:
    """The video's renderer for a world, `width` x `height` px."""
    from .render import Renderer

    return Renderer(world.arena.width, world.arena.height, width=width, height=height,
                    trails=world.render.trails, trail_seconds=world.render.trail_seconds,
                    draw_graph=world.render.graph, obstacles=world.arena.obstacles, walls=world.arena.walls,
                    title=world.name, labels=world.render.labels, cones=cones_on(world),
                    occluded=world.render.occluded)


def video_observer(writer: VideoWriter, renderer: Renderer, world: World) -> Callable[[StateView], None]:
    """An observer that draws a frame whenever video time passes a frame boundary (world.render.fps, speedup)."""
    interval = world.render.speedup / world.render.fps  # sim seconds per video frame
    state = {"next": 0.0}

    def observe(s: StateView) -> None:
        while s.time + 1e-9 >= state["next"]:
            writer.write(frame_of(s, renderer))
            state["next"] += interval

    return observe
