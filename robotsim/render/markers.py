"""The marks layer: the points the law drives and the predicted meeting point with its coordinates.

The driven points are drawn after the predicted point's cross, so where they meet at it (a converged
look-ahead rendezvous) they stay in sight on top of it instead of hiding under it; a thin line in each
robot's colour joins it to its point, so a body beside the cross reads as "my point is there".
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pygame

from .placed import Placed
from .primitives import TextCache
from .style import ARENA, PIXEL_LIMIT, TARGET, TEXT, RobotColors, mix
from .viewport import Viewport

__all__ = ["draw_points", "Target"]


def draw_points(surf: pygame.Surface, placed: Placed, view: Viewport, colors: RobotColors) -> bool:
    """Dots in each robot's colour with a dark rim at the points the law drives; True when drawn."""
    points = placed.points
    if points is None:
        return False
    keep = np.isfinite(points).all(axis=1)
    if len(points) != placed.count or not keep.any():
        return True
    pix = np.clip(view.world_to_pixel(points[keep]), -PIXEL_LIMIT, PIXEL_LIMIT)
    bodies = placed.centres[keep]
    r = max(2.0, 0.0045 * min(view.width, view.height))
    fills = colors.fill
    robots = (placed.ids[keep] % len(fills)).tolist()
    for body, centre, robot in zip(bodies.tolist(), pix.tolist(), robots, strict=True):
        if math.hypot(centre[0] - body[0], centre[1] - body[1]) > 2 * r:
            pygame.draw.aaline(surf, mix(fills[robot], ARENA, 0.6), body, centre)
    for centre, robot in zip(pix.tolist(), robots, strict=True):
        pygame.draw.circle(surf, TEXT, centre, r + 1)
        pygame.draw.circle(surf, fills[robot], centre, r)
    return True


class Target:
    """The predicted meeting point: an x-shaped cross, its coordinates in metres nearby, clear of the robots
    and their numbers (a thin line joins a label pushed away from the cross)."""

    def __init__(self, view: Viewport, text: TextCache) -> None:
        self.view = view
        self._text = text
        self.size = max(5.0, 0.011 * min(view.width, view.height))  # px, half the cross's width

    def marks(self, target: np.ndarray) -> tuple[tuple[float, float], str]:
        """The cross's centre (px) and its label's text."""
        point = np.asarray(target, dtype=float)
        cx, cy = np.clip(self.view.world_to_pixel(point), -PIXEL_LIMIT, PIXEL_LIMIT).tolist()
        return (cx, cy), f"({point[0]:.2f}, {point[1]:.2f}) m"

    def box(self, target: np.ndarray) -> pygame.Rect:
        """The cross's screen box (what robot numbers keep clear of)."""
        (cx, cy), _ = self.marks(target)
        s = round(self.size) + 2
        return pygame.Rect(round(cx) - s, round(cy) - s, 2 * s + 1, 2 * s + 1)

    def label_rect(self, target: np.ndarray, avoid: Sequence[pygame.Rect]) -> pygame.Rect:
        """Where the coordinates go: the nearest place below, above, right or left of the cross (stepping
        outwards, inside the arena) that covers none of the `avoid` boxes (robots and their numbers); failing
        that, the nearest place that covers the fewest of them."""
        (cx, cy), label = self.marks(target)
        w, h = self.view.fonts.label.size(label)
        box = pygame.Rect(0, 0, w + 4, h)
        arena = self.view.arena_rect
        reach = max(arena.width, arena.height)
        step = max(h // 2, 4)
        gap = round(self.size) + 3
        places = []  # nearest first
        x, y = round(cx), round(cy)
        for k in range(reach // step + 1):
            for side in ("below", "above", "right", "left"):
                rect = box.copy()
                if side == "below":
                    rect.midtop = (x, y + gap + k * step)
                elif side == "above":
                    rect.midbottom = (x, y - gap - k * step)
                elif side == "right":
                    rect.midleft = (x + gap + k * step, y)
                else:
                    rect.midright = (x - gap - k * step, y)
                if arena.contains(rect):
                    if rect.collidelist(avoid) == -1:
                        return rect
                    places.append(rect)
        if places:  # everywhere covers something: the first of those covering the fewest
            return min(places, key=lambda rect: len(rect.collidelistall(avoid)))
        box.midtop = (x, y + gap)
        return box.clamp(arena)

    def draw_cross(self, surf: pygame.Surface, target: np.ndarray) -> None:
        """The cross, on a light outline so it reads over robots."""
        (cx, cy), _ = self.marks(target)
        s = self.size
        w = max(2, round(s / 3))
        for dx, dy in ((s, s), (s, -s)):
            pygame.draw.line(surf, ARENA, (cx - dx, cy - dy), (cx + dx, cy + dy), w + 3)
        for dx, dy in ((s, s), (s, -s)):
            pygame.draw.line(surf, TARGET, (cx - dx, cy - dy), (cx + dx, cy + dy), w)

    def draw_label(self, surf: pygame.Surface, target: np.ndarray, avoid: Sequence[pygame.Rect]) -> None:
        """The coordinates in their place, with a line back to the cross when pushed away from it."""
        (cx, cy), label = self.marks(target)
        rect = self.label_rect(target, avoid)
        end = (min(max(cx, rect.left), rect.right), min(max(cy, rect.top), rect.bottom))
        if math.hypot(end[0] - cx, end[1] - cy) > self.size + 6:  # pushed out past its first place: a line back
            pygame.draw.line(surf, TARGET, (cx, cy), end, 1)
        text = self._text(label, self.view.fonts.label, TARGET)
        back = pygame.Surface(rect.size, pygame.SRCALPHA)
        back.fill((*ARENA, 225))
        surf.blit(back, rect.topleft)
        surf.blit(text, text.get_rect(center=rect.center))
