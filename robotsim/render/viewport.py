"""The frame's geometry: where the title, text band, arena and footer go, the world-to-pixel transform, the
metre ticks on the arena's edges and the scale bar under it.

World coordinates are metres with y up; pixels have y down. Layout, top to bottom: the title, the text band
(one row of fixed slots), the arena with metre ticks on its left and bottom edges, then a footer with the
legend (left) and the scale bar (right), both under the arena.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pygame

from .style import TEXT_DIM, Fonts

__all__ = ["Viewport", "scale_bar_length", "tick_values", "tick_texts"]


def scale_bar_length(span: float) -> float:
    """Round length (1, 2 or 5 times a power of ten, metres) nearest in ratio to one fifth of `span` metres."""
    if not span > 0 or not math.isfinite(span):
        return 1.0
    goal = span / 5.0
    exponent = math.floor(math.log10(goal))
    candidates = [m * 10.0**e for e in (exponent - 1, exponent, exponent + 1) for m in (1.0, 2.0, 5.0)]
    return min(candidates, key=lambda c: abs(math.log(c / goal)))


def tick_values(span: float, step: float) -> list[float]:
    """Multiples of `step` from 0 to `span` metres (both ends included when they fall on a multiple)."""
    count = int(span / step + 1e-9)
    return [k * step for k in range(count + 1)]


def tick_texts(values: Sequence[float]) -> list[str]:
    """Tick labels in metres; the last one carries the unit ('0', '2', '4 m')."""
    texts = [f"{v:g}" for v in values]
    if texts:
        texts[-1] += " m"
    return texts


class Viewport:
    """Fits the arena [0, arena_width] x [0, arena_height] m into a width x height px frame.

    Public geometry (px): `scale` (px per metre), `arena_rect`, `margin`, `pad`, `tick_px`, `wall_px`,
    `title_h`, `info_h` (the text band's row), `band_top` (its top), `small_h` (a tick or legend row),
    `footer_y` (the legend's and scale bar's row), `legend_rows`, `legend_right` (where the legend must
    stop: left of the scale bar), `min_robot_px` (robots smaller than this are drawn enlarged).
    """

    def __init__(self, arena_width: float, arena_height: float, width: int, height: int, fonts: Fonts, *,
                 title: bool, walls: bool, legend_width: int) -> None:
        """`title`: whether a title row is reserved; `legend_width`: px the legend needs for every mark on one
        row in short words (it takes a second row when that is more than 72 % of the frame's width)."""
        if not (arena_width > 0 and arena_height > 0):
            raise ValueError(f"arena size must be > 0 m, got {arena_width} x {arena_height}")
        if width < 16 or height < 16:
            raise ValueError(f"surface size must be at least 16 x 16 px, got {width} x {height}")
        self.arena_width, self.arena_height = float(arena_width), float(arena_height)
        self.width, self.height = int(width), int(height)
        self.fonts = fonts
        short = min(self.width, self.height)
        self.min_robot_px = max(3.0, 0.005 * short)
        self.margin = max(6, round(0.022 * short))
        self.pad = max(3, round(0.010 * short))
        self.tick_px = max(3, round(0.006 * short))
        self.title_h = fonts.title.get_linesize() if title else 0
        self.info_h = fonts.info.get_linesize()
        self.band_top = self.pad + self.title_h
        self.small_h = fonts.small.get_linesize()
        self.step = scale_bar_length(max(self.arena_width, self.arena_height))  # m, grid, ticks and scale bar
        self.ticks_x = tick_values(self.arena_width, self.step)
        self.ticks_y = tick_values(self.arena_height, self.step)
        small = fonts.small
        gutter_left = max(small.size(t)[0] for t in tick_texts(self.ticks_y)) + self.tick_px + self.pad
        gutter_bottom = self.tick_px + self.small_h
        self.legend_rows = 1 if legend_width <= 0.72 * (self.width - 2 * self.margin) else 2
        footer = self.pad + max(self.small_h * self.legend_rows, 2 * self.tick_px + 4) + self.pad
        self.wall_px = max(2, round(0.004 * short)) if walls else 1
        left = self.margin + gutter_left + self.wall_px
        top = self.band_top + self.info_h + 2 * self.pad + self.wall_px
        gutter_right = (small.size(tick_texts(self.ticks_x)[-1])[0] + 1) // 2 + small.size(" m")[0]
        avail_w = self.width - left - max(self.margin, gutter_right) - self.wall_px
        avail_h = self.height - top - self.wall_px - gutter_bottom - footer - self.margin // 2
        if avail_w <= 4 or avail_h <= 4:
            raise ValueError(f"surface {width} x {height} px leaves no room for the arena")
        self.scale = min(avail_w / self.arena_width, avail_h / self.arena_height)  # px per metre
        self.origin_x = left + 0.5 * (avail_w - self.arena_width * self.scale)
        self.origin_y = top + 0.5 * (avail_h - self.arena_height * self.scale)
        self.arena_rect = pygame.Rect(round(self.origin_x), round(self.origin_y),
                                      round(self.arena_width * self.scale), round(self.arena_height * self.scale))
        # the footer row sits right under the x tick labels, spanning the arena's width
        self.footer_y = self.arena_rect.bottom + self.wall_px + gutter_bottom + self.pad
        bar_label = small.size(f"{self.step:g} m")[0]
        self.legend_right = round(self.arena_rect.right - self.step * self.scale) - bar_label - 6 * self.pad

    # ------------------------------------------------------------------ transform

    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Metres (..., 2), y up -> pixels (..., 2) float, y down."""
        xy = np.asarray(xy, dtype=float)
        out = np.empty_like(xy)
        out[..., 0] = self.origin_x + xy[..., 0] * self.scale
        out[..., 1] = self.origin_y + (self.arena_height - xy[..., 1]) * self.scale
        return out

    def pixel_to_world(self, px: np.ndarray) -> np.ndarray:
        """Pixels (..., 2), y down -> metres (..., 2), y up; the inverse of `world_to_pixel`."""
        px = np.asarray(px, dtype=float)
        out = np.empty_like(px)
        out[..., 0] = (px[..., 0] - self.origin_x) / self.scale
        out[..., 1] = self.arena_height - (px[..., 1] - self.origin_y) / self.scale
        return out

    # ------------------------------------------------------------------ ticks and scale bar

    def grid_lines(self, surf: pygame.Surface, color: tuple[int, int, int]) -> None:
        """Thin lines across the arena at every tick (left out when denser than 12 px: noise)."""
        rect = self.arena_rect
        if self.step * self.scale < 12:
            return
        for v in self.ticks_x[1:]:
            x = round(self.origin_x + v * self.scale)
            if rect.left < x < rect.right - 1:
                pygame.draw.line(surf, color, (x, rect.top), (x, rect.bottom - 1))
        for v in self.ticks_y[1:]:
            y = round(self.origin_y + (self.arena_height - v) * self.scale)
            if rect.top < y < rect.bottom - 1:
                pygame.draw.line(surf, color, (rect.left, y), (rect.right - 1, y))

    def draw_ticks(self, surf: pygame.Surface) -> None:
        """Metre ticks and labels below the bottom edge (x) and left of the left edge (y), thinned to fit."""
        rect, w, tick = self.arena_rect, self.wall_px, self.tick_px
        small = self.fonts.small
        texts_x, texts_y = tick_texts(self.ticks_x), tick_texts(self.ticks_y)
        widest = max(small.size(t)[0] for t in texts_x)
        spacing = max(self.step * self.scale, 1e-9)
        every_x = max(1, math.ceil((widest + 2 * self.pad) / spacing))
        every_y = max(1, math.ceil((self.small_h + self.pad) / spacing))
        y0 = rect.bottom + w - 1
        for k, (v, text) in enumerate(zip(self.ticks_x, texts_x, strict=True)):
            if k % every_x and k != len(texts_x) - 1:
                continue
            x = min(round(self.origin_x + v * self.scale), rect.right - 1)
            pygame.draw.line(surf, TEXT_DIM, (x, y0), (x, y0 + tick))
            img = small.render(text, True, TEXT_DIM)
            # "4 m": the number, not the unit, centres on its tick
            centre = x + (img.get_width() - small.size(text[:-2])[0]) // 2 if text.endswith(" m") else x
            surf.blit(img, img.get_rect(midtop=(centre, y0 + tick)))
        x0 = rect.left - w
        for k, (v, text) in enumerate(zip(self.ticks_y, texts_y, strict=True)):
            if k % every_y and k != len(texts_y) - 1:
                continue
            y = max(round(self.origin_y + (self.arena_height - v) * self.scale), rect.top)
            pygame.draw.line(surf, TEXT_DIM, (x0 - tick, y), (x0, y))
            img = small.render(text, True, TEXT_DIM)
            surf.blit(img, img.get_rect(midright=(x0 - tick - 2, y)))

    def draw_scale_bar(self, surf: pygame.Surface) -> None:
        """A `step`-metre bar with end ticks and its label, right-aligned under the arena in the footer."""
        length = self.step * self.scale
        label = self.fonts.small.render(f"{self.step:g} m", True, TEXT_DIM)
        thick = max(2, round(0.003 * min(self.width, self.height)))
        tick = self.tick_px
        right = self.arena_rect.right
        left = right - length
        y = self.footer_y + self.small_h // 2
        pygame.draw.line(surf, TEXT_DIM, (left, y), (right - 1, y), thick)
        pygame.draw.line(surf, TEXT_DIM, (left, y - tick), (left, y + tick), max(1, thick - 1))
        pygame.draw.line(surf, TEXT_DIM, (right - 1, y - tick), (right - 1, y + tick), max(1, thick - 1))
        surf.blit(label, label.get_rect(midright=(round(left) - self.pad, y)))
