"""The camera layer: each robot's field of view as a pale cone in its colour, and blocked lines of sight dashed.

A cone is centred on the robot's heading, opens `fov` in total and reaches the camera's range (a camera with no
range reaches across the arena); an all-round camera with a range is a disc, one without a range is not drawn
(it sees everything the old sensor saw). The cones share one translucent overlay, so where several overlap the
floor is tinted once and each cone's rim still shows. A line of sight that a body blocked (the sensor's
occluded receiver -> sender pairs) is a thin dashed line, from the robot that looked to the one it could not
see; measured edges are drawn by the graph layer.
"""

from __future__ import annotations

import math

import numpy as np
import pygame

from .placed import Placed
from .style import OCCLUDED, RobotColors, mix

__all__ = ["Cones", "draw_occluded", "CONE_ALPHA", "CONE_RIM_MAX", "OCCLUDED_MAX_LINES"]

CONE_ALPHA = 34  # of 255: the cones' tint over the floor
CONE_RIM_MAX = 400  # cones get a rim up to this many robots (beyond, the tint alone reads better)
ARC_STEP, ARC_STEP_MAX = math.pi / 24, math.pi / 6  # rad between the points of a cone's arc, at least / most
SAG = 0.75  # px, how far a cone's arc may stray from its circle between two of its points
OCCLUDED_MAX_LINES = 3000  # blocked lines of sight drawn per frame at most (beyond, the first this many)
DASH, GAP = 4.0, 4.0  # px of a blocked line's dashes


class Cones:
    """Draws the scene's camera cones through one translucent overlay kept between frames."""

    def __init__(self, colors: RobotColors) -> None:
        self._colors = colors
        self._overlay: pygame.Surface | None = None

    def draw(self, surf: pygame.Surface, placed: Placed, arena: pygame.Rect) -> bool:
        """Draw every visible robot's cone inside `arena`; True when any was drawn (for the legend)."""
        fov, reach = placed.fov, placed.cone_radii
        if fov is None or reach is None or placed.count == 0:
            return False
        drawn = placed.visible & (reach > 0) & ((fov < 2 * math.pi - 1e-9) | (reach < _diagonal(surf)))
        if not drawn.any():
            return False
        overlay = self._overlay
        if overlay is None or overlay.get_size() != surf.get_size():
            overlay = self._overlay = pygame.Surface(surf.get_size(), pygame.SRCALPHA)
        overlay.fill((0, 0, 0, 0), arena)
        rows = np.flatnonzero(drawn)
        shapes = _outlines(placed.centres[rows], placed.headings[rows], fov[rows], reach[rows])
        palette = (placed.ids[rows] % len(self._colors)).tolist()
        fills = self._colors.fill
        for shape, k in zip(shapes, palette, strict=True):
            pygame.draw.polygon(overlay, (*fills[k], CONE_ALPHA), shape)
        surf.blit(overlay, arena.topleft, area=arena)
        if len(rows) <= CONE_RIM_MAX:
            clip = surf.get_clip()
            surf.set_clip(arena)
            for shape, k in zip(shapes, palette, strict=True):
                pygame.draw.lines(surf, mix(fills[k], (255, 255, 255), 0.55), True, shape, 1)
            surf.set_clip(clip)
        return True


def _diagonal(surf: pygame.Surface) -> float:
    width, height = surf.get_size()
    return float(np.hypot(width, height))


def _outlines(centres: np.ndarray, headings: np.ndarray, fov: np.ndarray, radii: np.ndarray
              ) -> list[list[list[float]]]:
    """Each cone's outline in px (y down), all at once: the apex, then the arc from heading - fov/2 to
    heading + fov/2 in as many points as the widest cone needs; an all-round cone is its circle alone."""
    whole = fov >= 2 * math.pi - 1e-9
    span = np.where(whole, 2 * math.pi, fov)
    # the arc's chords stray at most SAG px from the circle: a step of sqrt(8 SAG / r) rad for the largest r
    step = min(max(math.sqrt(8.0 * SAG / max(float(radii.max()), 1.0)), ARC_STEP), ARC_STEP_MAX)
    count = max(4, math.ceil(float(span.max()) / step) + 1)
    # an all-round cone's points go round once without repeating the first; a partial cone's end on its edge
    share = np.where(whole[:, None], np.arange(count) / count, np.linspace(0.0, 1.0, count))
    angles = (headings - 0.5 * span)[:, None] + span[:, None] * share
    arc = np.stack([centres[:, 0, None] + radii[:, None] * np.cos(angles),
                    centres[:, 1, None] - radii[:, None] * np.sin(angles)], axis=2)  # (N, count, 2)
    points = arc.tolist()
    apexes = centres.tolist()
    return [ring if full else [apex, *ring] for ring, apex, full in zip(points, apexes, whole.tolist(), strict=True)]


def draw_occluded(surf: pygame.Surface, placed: Placed, arena: pygame.Rect) -> bool:
    """Blocked lines of sight as dashed lines from the robot that looked (receiver) towards the one it did not
    see (sender), rim to rim; True when any was drawn."""
    blocked = placed.occluded
    if blocked is None or len(blocked) == 0:
        return False
    blocked = blocked[:OCCLUDED_MAX_LINES]
    start, end = placed.centres[blocked[:, 1]], placed.centres[blocked[:, 0]]
    d = end - start
    length = np.hypot(d[:, 0], d[:, 1])
    rim_start, rim_end = placed.radii[blocked[:, 1]], placed.radii[blocked[:, 0]]
    keep = length > rim_start + rim_end + 1.0
    if not keep.any():
        return False
    start, d, length = start[keep], d[keep], length[keep]
    unit = d / length[:, None]
    first, usable = rim_start[keep], length - rim_start[keep] - rim_end[keep]
    dashes = np.ceil(usable / (DASH + GAP)).astype(np.int64)
    line = np.repeat(np.arange(len(usable)), dashes)
    k = np.arange(int(dashes.sum())) - np.repeat(np.cumsum(dashes) - dashes, dashes)  # dash index in its line
    a = first[line] + k * (DASH + GAP)
    b = np.minimum(a + DASH, first[line] + usable[line])
    p0 = start[line] + unit[line] * a[:, None]
    p1 = start[line] + unit[line] * b[:, None]
    clip = surf.get_clip()
    surf.set_clip(arena)
    for x0, y0, x1, y1 in np.concatenate([p0, p1], axis=1).tolist():
        pygame.draw.line(surf, OCCLUDED, (x0, y0), (x1, y1))
    surf.set_clip(clip)
    return True
