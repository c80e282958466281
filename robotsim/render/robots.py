"""The robots layer: discs in each robot's colour with a heading line, leader rings and the selection ring."""

from __future__ import annotations

import numpy as np
import pygame

from .placed import Placed
from .style import ARENA, LEADER_RING, SELECTED_RING, RobotColors

__all__ = ["draw_robots", "draw_selected", "AA_MAX_ROBOTS"]

AA_MAX_ROBOTS = 300  # anti-alias robots up to this many (aacircle costs ~10-20 us each)


def draw_robots(surf: pygame.Surface, placed: Placed, colors: RobotColors, min_robot_px: float) -> list[str]:
    """Filled discs with a dark outline and a centre-to-rim heading line; leaders get a dark outer ring.

    A robot smaller than `min_robot_px` is drawn as a pale disc of that size with its true-size body as a
    dark dot inside, so 5 mm robots stay visible without pretending to be larger than they are. Returns the
    legend's words for what was drawn.
    """
    on = placed.visible
    every = bool(on.all())
    pix = placed.centres if every else placed.centres[on]
    rpx = placed.radii if every else placed.radii[on]
    true_px = placed.true_radii if every else placed.true_radii[on]
    heading = placed.headings if every else placed.headings[on]
    ids = placed.ids if every else placed.ids[on]
    n = len(pix)
    leaders = np.zeros(n, dtype=bool) if placed.leader_mask is None else placed.leader_mask[on]
    legend = []
    small = true_px < min_robot_px
    if (~small).any():
        legend.append("robot")
    if small.any():
        legend.append("tiny")
    if leaders.any():
        legend.append("leader")
    if n == 0:
        return legend
    tip = pix + rpx[:, None] * np.stack([np.cos(heading), -np.sin(heading)], axis=1)
    centres, tips, radii, true_r = pix.tolist(), tip.tolist(), rpx.tolist(), true_px.tolist()
    pal = (ids % len(colors)).tolist()
    lead = leaders.tolist()
    fills, outlines, markers = colors.fill, colors.outline, colors.marker
    circle, aacircle, aaline, line = pygame.draw.circle, pygame.draw.aacircle, pygame.draw.aaline, pygame.draw.line
    smooth = n <= AA_MAX_ROBOTS
    heading_w = 2 if smooth else 1
    for i in range(n):
        c, r, k = centres[i], radii[i], pal[i]
        if true_r[i] < min_robot_px:
            # enlarged marker in the robot's colour, the true body as a dot in its outline colour
            (aacircle if smooth else circle)(surf, markers[k] if not lead[i] else LEADER_RING, c, r)
            circle(surf, outlines[k], c, r, 1)
            circle(surf, outlines[k] if not lead[i] else ARENA, c, max(true_r[i], 1.0))
            continue
        outline = LEADER_RING if lead[i] else outlines[k]
        ow = min(4, max(1, round(r * 0.16))) if lead[i] else min(3, max(1, round(r * 0.09)))
        if smooth:
            aacircle(surf, fills[k], c, r)
            aacircle(surf, outline, c, r, ow)
            aaline(surf, outline, c, tips[i], heading_w)
        else:
            circle(surf, fills[k], c, r)
            circle(surf, outline, c, r, ow)
            line(surf, outline, c, tips[i], heading_w)
    if leaders.any():
        ring = max(2, round(0.003 * min(surf.get_width(), surf.get_height())))
        for i in np.flatnonzero(leaders).tolist():
            (aacircle if smooth else circle)(surf, LEADER_RING, centres[i], radii[i] + 2 + ring, ring)
    return legend


def draw_selected(surf: pygame.Surface, placed: Placed) -> bool:
    """The orange ring around the selected robot; True when drawn."""
    i = placed.selected
    if i is None or not placed.visible[i]:
        return False
    ring = max(2, round(0.0035 * min(surf.get_width(), surf.get_height())))
    pygame.draw.circle(surf, SELECTED_RING, placed.centres[i].tolist(), placed.radii[i] + 3 + 2 * ring, ring)
    return True
