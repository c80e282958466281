"""The legend: a key to every mark on the frame, in the footer under the arena's left half.

Full words on one row where they fit, else short words, on as many rows as the viewport reserved (the first
row stops before the scale bar, a second may run under it), the font shrinking down to 8 px before anything
is left out. Once a frame has needed shorter words or a smaller font, later frames keep them, so the legend
does not flicker as marks come and go (numbers hidden in a crowd, say). `shown` says which marks the last
frame's legend names.
"""

from __future__ import annotations

import numpy as np
import pygame

from .primitives import dashed
from .style import (
    ARENA,
    ARROW,
    EDGE,
    LEADER_RING,
    OCCLUDED,
    REFERENCE,
    SELECTED_RING,
    TARGET,
    TEXT,
    TEXT_DIM,
    RobotColors,
    font,
    mix,
)
from .viewport import Viewport

__all__ = ["Legend", "LEGEND_TEXT", "LEGEND_SHORT", "one_row_width"]

LEGEND_TEXT = {
    "robot": "robot (heading)",
    "tiny": "small robot, enlarged (dot: true size)",
    "leader": "leader",
    "selected": "selected",
    "trail": "trail",
    "edge": "sensing edge",
    "directed edge": "edge (arrow: who senses)",
    "cone": "camera cone (field of view, range)",
    "occluded": "line of sight blocked (dashed)",
    "reference": "leader reference (ahead dashed)",
    "points": "driven point (look-ahead)",
    "target": "predicted meeting point",
    "crowded": "some numbers hidden (crowded)",
}

LEGEND_SHORT = {
    "robot": "robot",
    "tiny": "enlarged (dot: true size)",
    "leader": "leader",
    "selected": "selected",
    "trail": "trail",
    "edge": "edge",
    "directed edge": "edge (arrow: senses)",
    "cone": "camera cone",
    "occluded": "blocked",
    "reference": "reference (ahead dashed)",
    "points": "driven point",
    "target": "predicted point",
    "crowded": "numbers hidden",
}

# the marks whose short names decide, once per frame size, whether the legend gets a second row; the rare
# "numbers hidden" and the cameras' marks (only in worlds with cameras) are not counted: when they do not fit,
# the legend's font shrinks as for any other mark
_ROW_MARKS = tuple(k for k in LEGEND_SHORT if k not in ("crowded", "cone", "occluded"))


def one_row_width(small: pygame.font.Font, pad: int) -> int:
    """Px every mark's short name takes on one row in `small` (the viewport decides on a second row)."""
    h = small.get_linesize()
    return sum(h + 4 + small.size(LEGEND_SHORT[k])[0] + 2 * pad for k in _ROW_MARKS)


class Legend:
    """Builds (cached per set of marks) and draws the legend."""

    def __init__(self, view: Viewport, colors: RobotColors) -> None:
        self.view = view
        self._colors = colors
        self._cache: dict[tuple[str, ...], tuple[pygame.Surface, tuple[str, ...]]] = {}
        self._least = 0  # the most compact wording any frame has needed so far (an index into the attempts)
        self.shown: tuple[str, ...] = ()

    def draw(self, surf: pygame.Surface, items: tuple[str, ...]) -> None:
        """The legend for the marks `items` ("labelled" makes the robot's words mention its number)."""
        if not items:
            self.shown = ()
            return
        cached = self._cache.get(items)
        if cached is None:
            least = self._least
            cached = self._cache[items] = self._build(items)
            if self._least != least:  # more compact from now on: what was built before is stale
                self._cache = {items: cached}
        img, self.shown = cached
        view = self.view
        # under the arena's left edge when it fits there, else moved left as far as the page margin
        x = min(view.arena_rect.left, max(view.margin, view.legend_right - img.get_width()))
        if img.get_height() > view.small_h:
            x = view.margin  # two rows: laid out from the page margin (the first row stops before the scale bar)
        surf.blit(img, (x, view.footer_y))

    def _build(self, items: tuple[str, ...]) -> tuple[pygame.Surface, tuple[str, ...]]:
        """The legend for `items` as a transparent surface and the marks it names."""
        view = self.view
        order = [k for k in LEGEND_TEXT if k in items]
        first_row = max(1, view.legend_right - view.margin)
        full_row = max(1, view.arena_rect.right - view.margin)
        limits = [first_row] + [full_row] * (view.legend_rows - 1)
        small_font = view.fonts.small
        small = small_font.get_height()
        attempts = [(LEGEND_TEXT, small, limits[:1]), (LEGEND_SHORT, small, limits[:1])]
        attempts += [(LEGEND_SHORT, k, limits) for k in range(small, 7, -1)]
        for attempt, (table, size, rows) in enumerate(attempts):
            if attempt < self._least:
                continue
            words = dict(table)
            if "labelled" in items:
                words["robot"] = "robot (number, heading)" if table is LEGEND_TEXT else "robot (no., heading)"
            face = small_font if size == small else font(size)
            icon = min(view.small_h, face.get_linesize() + 2)
            gap = 2 * view.pad
            texts = [face.render(words[key], True, TEXT_DIM) for key in order]
            places, row, x = [], 0, 0
            for text in texts:
                width = icon + 4 + text.get_width()
                if x and x + width > rows[row]:
                    row, x = row + 1, 0
                if row >= len(rows) or width > rows[row]:
                    break
                places.append((x, row))
                x += width + gap
            if len(places) == len(texts):
                self._least = attempt
                break
        height = view.small_h * len(rows)
        out = pygame.Surface((max(limits), height), pygame.SRCALPHA)
        shown = []
        right = 1
        for key, text, (x, row) in zip(order, texts, places, strict=False):  # places may stop short
            y = row * view.small_h
            self._icon(out, key, pygame.Rect(x, y + (view.small_h - icon) // 2, icon, icon))
            out.blit(text, (x + icon + 4, y + (view.small_h - text.get_height()) // 2))
            right = max(right, x + icon + 4 + text.get_width())
            shown.append(key)
        return out.subsurface((0, 0, right, height)).copy(), tuple(shown)

    def _icon(self, surf: pygame.Surface, key: str, box: pygame.Rect) -> None:
        """The mark `key` drawn as it appears in the arena, in a `box`."""
        c = box.center
        r = max(3, box.height // 2 - 2)
        colors = self._colors
        color, outline = colors.fill[0], colors.outline[0]
        if key == "robot":
            pygame.draw.circle(surf, color, c, r)
            pygame.draw.circle(surf, outline, c, r, 1)
            pygame.draw.line(surf, outline, c, (c[0] + r, c[1]), 2)
        elif key == "tiny":
            pygame.draw.circle(surf, colors.marker[0], c, r)
            pygame.draw.circle(surf, outline, c, r, 1)
            pygame.draw.circle(surf, outline, c, max(1, r // 3))
        elif key == "leader":
            pygame.draw.circle(surf, color, c, r - 2)
            pygame.draw.circle(surf, LEADER_RING, c, r, 2)
        elif key == "selected":
            pygame.draw.circle(surf, SELECTED_RING, c, r, 2)
        elif key == "trail":
            pygame.draw.line(surf, colors.bands[2][0][0], (box.left, c[1] + 2), (c[0], c[1] + 2), 2)
            pygame.draw.line(surf, colors.bands[2][0][1], (c[0], c[1] + 2), (box.right, c[1] - 2), 2)
        elif key in ("edge", "directed edge"):
            pygame.draw.line(surf, EDGE, (box.left, c[1]), (box.right - 1, c[1]))
            if key == "directed edge":
                pygame.draw.polygon(surf, ARROW, [(box.right - 1, c[1]), (box.right - 6, c[1] - 3),
                                                  (box.right - 6, c[1] + 3)])
        elif key == "cone":
            apex = (box.left + 1, c[1])
            wedge = [apex, (box.right - 1, box.top + 1), (box.right - 1, box.bottom - 2)]
            pygame.draw.polygon(surf, mix(color, ARENA, 0.2), wedge)
            pygame.draw.lines(surf, mix(color, ARENA, 0.55), True, wedge, 1)
        elif key == "occluded":
            dashed(surf, OCCLUDED, np.array([[box.left, c[1]], [box.right, c[1]]], dtype=float), dash=4, gap=3,
                   width=1)
        elif key == "reference":
            dashed(surf, REFERENCE, np.array([[box.left, c[1]], [box.right, c[1]]], dtype=float), dash=5, gap=3,
                   width=2)
        elif key == "points":
            dot = max(2, r // 2)
            pygame.draw.circle(surf, TEXT, c, dot + 1)
            pygame.draw.circle(surf, color, c, dot)
        elif key == "target":
            s = r - 1
            for dx, dy in ((s, s), (s, -s)):
                pygame.draw.line(surf, TARGET, (c[0] - dx, c[1] - dy), (c[0] + dx, c[1] + dy), 2)
        elif key == "crowded":
            face = self.view.fonts.label
            glyph = face.render("#", True, TEXT_DIM)
            surf.blit(glyph, glyph.get_rect(center=c))
            pygame.draw.line(surf, TEXT_DIM, (box.left + 1, box.bottom - 2), (box.right - 2, box.top + 1), 1)
