"""The layer that never moves: page, arena floor, grid, obstacles, walls, metre ticks, title and scale bar."""

from __future__ import annotations

import numpy as np
import pygame

from .style import ARENA, ARENA_EDGE, GRID, OBSTACLE, OBSTACLE_EDGE, PAGE, TEXT, WALL
from .viewport import Viewport

__all__ = ["draw_background"]


def _clear_outside_arena(bg: pygame.Surface, view: Viewport) -> None:
    """Repaint the page around the arena rectangle (obstacles may overhang it)."""
    r, w, h = view.arena_rect, view.width, view.height
    bg.fill(PAGE, (0, 0, w, r.top))
    bg.fill(PAGE, (0, r.bottom, w, h - r.bottom))
    bg.fill(PAGE, (0, r.top, r.left, r.height))
    bg.fill(PAGE, (r.right, r.top, w - r.right, r.height))


def draw_background(view: Viewport, obstacles: np.ndarray, *, walls: bool, title: str) -> pygame.Surface:
    """A new surface with everything that never moves; `obstacles` (K, 3) x, y, radius in m."""
    bg = pygame.Surface((view.width, view.height))
    bg.fill(PAGE)
    rect = view.arena_rect
    bg.fill(ARENA, rect)
    view.grid_lines(bg, GRID)
    if len(obstacles):
        centres = view.world_to_pixel(obstacles[:, :2])
        for (cx, cy), r in zip(centres.tolist(), (obstacles[:, 2] * view.scale).tolist(), strict=True):
            r = max(r, 2.0)
            pygame.draw.aacircle(bg, OBSTACLE, (cx, cy), r)
            pygame.draw.aacircle(bg, OBSTACLE_EDGE, (cx, cy), r, min(3, max(1, round(r * 0.06))))
        _clear_outside_arena(bg, view)
    if walls:
        w = view.wall_px
        pygame.draw.rect(bg, WALL, rect.inflate(2 * w, 2 * w), w)
    else:
        pygame.draw.rect(bg, ARENA_EDGE, rect.inflate(2, 2), 1)
    view.draw_ticks(bg)
    if title:
        bg.blit(view.fonts.title.render(title, True, TEXT), (view.margin, view.pad))
    view.draw_scale_bar(bg)
    return bg
