"""Robot numbers: placed beside each robot where they cover no robot and no other number.

Each number first tries its usual place (just off the disc's upper right), then the seven other sides,
turned away from the crowd first, then the same eight sides one line farther out with a thin leader line
back to the disc. A number with nowhere to go is left out, and the legend says numbers are hidden where
robots are crowded. A number keeps last frame's side while it still fits, so labels do not flicker.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pygame

from .primitives import TextCache
from .style import ARENA, TEXT, TEXT_DIM

__all__ = ["Labels", "default_label_rect"]

_SIDES = np.array([(1, -1), (1, 0), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)], dtype=float)  # y down


def default_label_rect(font: pygame.font.Font, cx: float, cy: float, r: float, text: str) -> pygame.Rect:
    """A number's usual place for a disc at (cx, cy) px of radius r px: just off its upper right."""
    w, h = font.size(text)
    offset = 0.72 * r + 2
    rect = pygame.Rect(0, 0, w + 2, h)
    rect.bottomleft = (round(cx + offset), round(cy - offset + 0.25 * h))
    return rect


def _side_rect(w: int, h: int, cx: float, cy: float, distance: float, side: np.ndarray) -> pygame.Rect:
    """A w x h box beside (cx, cy) on `side` (one of eight compass directions), its near edge `distance` px off."""
    unit = side / math.hypot(*side)
    px, py = cx + distance * unit[0], cy + distance * unit[1]
    rect = pygame.Rect(0, 0, w, h)
    x = px if side[0] > 0 else (px - w if side[0] < 0 else px - w / 2)
    y = py if side[1] > 0 else (py - h if side[1] < 0 else py - h / 2)
    rect.topleft = (round(x), round(y))
    return rect


def _hits_discs(rects: Sequence[pygame.Rect], centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(C,) whether each rect covers part of any disc."""
    box = np.array([(r.left, r.top, r.right, r.bottom) for r in rects], dtype=float)  # (C, 4)
    cx, cy = centres[None, :, 0], centres[None, :, 1]
    dx = np.maximum(np.maximum(box[:, 0:1] - cx, 0.0), cx - box[:, 2:3])
    dy = np.maximum(np.maximum(box[:, 1:2] - cy, 0.0), cy - box[:, 3:4])
    return (dx * dx + dy * dy < radii[None, :] ** 2).any(axis=1)


class Labels:
    """Places and draws robot numbers; `shown` and `hidden` describe the last frame."""

    def __init__(self, font: pygame.font.Font, text: TextCache) -> None:
        self.font = font
        self._text = text
        self._side_of: dict[int, tuple[int, int]] = {}  # robot id -> (ring, side) it used last frame
        self.shown: dict[int, pygame.Rect] = {}  # robot id -> where its number went on the last frame
        self.hidden = 0  # numbers left out of the last frame for want of room

    def _candidates(self, k: int, centres: np.ndarray, radii: np.ndarray, near: np.ndarray, w: int, h: int,
                    text: str) -> list[tuple[tuple[int, int], pygame.Rect]]:
        """Robot row k's places in order of preference, each with its (ring, side) key; the first is the usual
        place. `near` marks the robots whose centroid the number turns away from."""
        cx, cy = centres[k]
        r = radii[k]
        away = centres[k] - centres[near].mean(axis=0)
        sides = list(range(1, len(_SIDES)))
        if np.hypot(*away) > 1e-6:
            sides.sort(key=lambda s: -float(_SIDES[s] @ away) / math.hypot(*_SIDES[s]))
        out = [((0, 0), default_label_rect(self.font, cx, cy, r, text))]
        out += [((0, s), _side_rect(w, h, cx, cy, r + 2, _SIDES[s])) for s in sides]
        far = r + 2 + 1.2 * h
        out += [((1, s), _side_rect(w, h, cx, cy, far, _SIDES[s])) for s in (0, *sides)]
        return out

    def place(self, centres: np.ndarray, radii: np.ndarray, ids: np.ndarray, area: pygame.Rect,
              avoid: Sequence[pygame.Rect] = ()) -> list[tuple[int, pygame.Rect, bool]]:
        """(row, box, leader line?) for each number that fits inside `area`, covering no disc, no other number
        and none of the `avoid` boxes."""
        taken: list[pygame.Rect] = list(avoid)
        placed = []
        side_of: dict[int, tuple[int, int]] = {}
        self.hidden = 0
        for k, i in enumerate(ids.tolist()):
            text = str(i)
            w, h = self.font.size(text)
            near = np.hypot(*(centres - centres[k]).T) < 6.0 * max(float(radii[k]), h) + w
            candidates = self._candidates(k, centres, radii, near, w + 2, h, text)
            last = self._side_of.get(i)
            if last is not None:
                candidates.sort(key=lambda c: c[0] != last)  # last frame's side first, the rest in order
            free = ~_hits_discs([rect for _, rect in candidates], centres[near], radii[near])
            for (key, rect), ok in zip(candidates, free.tolist(), strict=True):
                if ok and area.contains(rect) and rect.collidelist(taken) == -1:
                    taken.append(rect)
                    placed.append((k, rect, key[0] == 1))
                    side_of[i] = key
                    break
            else:
                self.hidden += 1
        self._side_of = side_of
        return placed

    def draw(self, surf: pygame.Surface, centres: np.ndarray, radii: np.ndarray, ids: np.ndarray,
             area: pygame.Rect, avoid: Sequence[pygame.Rect] = ()) -> None:
        """Each number beside its robot, dark on a light halo so it reads over edges, trails and robots."""
        self.shown = {}
        id_list = ids.tolist()
        for k, rect, leader in self.place(centres, radii, ids, area, avoid):
            text = str(id_list[k])
            if leader:
                cx, cy = centres[k]
                end = (min(max(cx, rect.left), rect.right - 1), min(max(cy, rect.top), rect.bottom - 1))
                gap = math.hypot(end[0] - cx, end[1] - cy)
                if gap > 0:
                    rim = (cx + (end[0] - cx) * radii[k] / gap, cy + (end[1] - cy) * radii[k] / gap)
                    pygame.draw.aaline(surf, TEXT_DIM, rim, end)
            halo = self._text(text, self.font, ARENA)
            for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                surf.blit(halo, (rect.x + 1 + dx, rect.y + dy))
            surf.blit(self._text(text, self.font, TEXT), (rect.x + 1, rect.y))
            self.shown[id_list[k]] = rect
