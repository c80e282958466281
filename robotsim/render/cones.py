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
ARC_STEP = math.pi / 24  # rad between the points of a cone's arc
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
        shapes = [_outline(c, h, f, r) for c, h, f, r in zip(placed.centres[rows].tolist(),
                                                             placed.headings[rows].tolist(), fov[rows].tolist(),
                                                             reach[rows].tolist(), strict=True)]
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


def _outline(centre: list[float], heading: float, fov: float, radius: float) -> list[tuple[float, float]]:
    """The cone's outline in px (y down): the apex, then the arc from heading - fov/2 to heading + fov/2; an
    all-round cone is its circle alone."""
    whole = fov >= 2 * math.pi - 1e-9
    span = 2 * math.pi if whole else fov
    count = max(3, math.ceil(span / ARC_STEP)) + (0 if whole else 1)
    angles = heading - 0.5 * span + span * np.arange(count) / (count if whole else count - 1)
    x = centre[0] + radius * np.cos(angles)
    y = centre[1] - radius * np.sin(angles)
    arc = list(zip(x.tolist(), y.tolist(), strict=True))
    return arc if whole else [(centre[0], centre[1]), *arc]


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
