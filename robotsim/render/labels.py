"""Robot numbers: placed beside each robot where they cover no robot and no other number.

Each number first tries its usual place (just off the disc's upper right), then the seven other sides,
turned away from the crowd first, then the same eight sides one line farther out with a thin leader line
back to the disc. A number with nowhere to go is left out, and the legend says numbers are hidden where
robots are crowded. A number keeps last frame's side while it still fits, so labels do not flicker.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
import pygame

from .primitives import TextCache
from .style import ARENA, TEXT, TEXT_DIM

__all__ = ["Labels", "default_label_rect"]

_SIDES = ((1, -1), (1, 0), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1))  # compass directions, y down
_UNITS = tuple((x / math.hypot(x, y), y / math.hypot(x, y)) for x, y in _SIDES)


def default_label_rect(font: pygame.font.Font, cx: float, cy: float, r: float, text: str) -> pygame.Rect:
    """A number's usual place for a disc at (cx, cy) px of radius r px: just off its upper right."""
    w, h = font.size(text)
    offset = 0.72 * r + 2
    rect = pygame.Rect(0, 0, w + 2, h)
    rect.bottomleft = (round(cx + offset), round(cy - offset + 0.25 * h))
    return rect


def _side_rect(w: int, h: int, cx: float, cy: float, distance: float, side: int) -> pygame.Rect:
    """A w x h box beside (cx, cy) on compass `side`, its near edge or corner `distance` px off."""
    (sx, sy), (ux, uy) = _SIDES[side], _UNITS[side]
    px, py = cx + distance * ux, cy + distance * uy
    x = px if sx > 0 else (px - w if sx < 0 else px - w / 2)
    y = py if sy > 0 else (py - h if sy < 0 else py - h / 2)
    return pygame.Rect(round(x), round(y), w, h)


def _covers_a_disc(rect: pygame.Rect, discs: list[tuple[float, float, float]]) -> bool:
    """Whether `rect` covers part of any (cx, cy, r) disc."""
    left, top, right, bottom = rect.left, rect.top, rect.right, rect.bottom
    for cx, cy, r in discs:
        dx = left - cx if cx < left else (cx - right if cx > right else 0.0)
        dy = top - cy if cy < top else (cy - bottom if cy > bottom else 0.0)
        if dx * dx + dy * dy < r * r:
            return True
    return False


class Labels:
    """Places and draws robot numbers; `shown` and `hidden` describe the last frame."""

    def __init__(self, font: pygame.font.Font, text: TextCache) -> None:
        self.font = font
        self._text = text
        self._side_of: dict[int, tuple[int, int]] = {}  # robot id -> (ring, side) it used last frame
        self.shown: dict[int, pygame.Rect] = {}  # robot id -> where its number went on the last frame
        self.hidden = 0  # numbers left out of the last frame for want of room

    def _candidates(self, cx: float, cy: float, r: float, away: tuple[float, float], w: int, h: int,
                    text: str, last: tuple[int, int] | None) -> Iterator[tuple[tuple[int, int], pygame.Rect]]:
        """(ring, side) keys and boxes in order of preference: last frame's place, the usual place, the other
        sides (turned `away` from the crowd first), then the same one line farther out."""
        sides = sorted(range(1, len(_SIDES)), key=lambda s: -(_UNITS[s][0] * away[0] + _UNITS[s][1] * away[1]))
        keys = [(0, 0), *((0, s) for s in sides), *((1, s) for s in (0, *sides))]
        if last is not None and last in keys:
            keys.remove(last)
            keys.insert(0, last)
        far = r + 2 + 1.2 * h
        for ring, side in keys:
            if ring == 0 and side == 0:
                yield (ring, side), default_label_rect(self.font, cx, cy, r, text)
            else:
                yield (ring, side), _side_rect(w, h, cx, cy, far if ring else r + 2, side)

    def place(self, centres: np.ndarray, radii: np.ndarray, ids: np.ndarray, area: pygame.Rect,
              avoid: Sequence[pygame.Rect] = ()) -> list[tuple[int, pygame.Rect, bool]]:
        """(row, box, leader line?) for each number that fits inside `area`, covering no disc, no other number
        and none of the `avoid` boxes."""
        taken: list[pygame.Rect] = list(avoid)
        placed: list[tuple[int, pygame.Rect, bool]] = []
        side_of: dict[int, tuple[int, int]] = {}
        self.hidden = 0
        n = len(ids)
        if n == 0:
            self._side_of = side_of
            return placed
        gap = np.hypot(centres[:, None, 0] - centres[None, :, 0], centres[:, None, 1] - centres[None, :, 1])
        h = self.font.get_linesize()
        # discs this near may meet one of a number's places (a line out, up to four digits wide); they are also
        # the crowd it turns away from
        reach = radii + float(radii.max()) + 5 * h + 4
        discs = [(float(x), float(y), float(r)) for (x, y), r in zip(centres.tolist(), radii.tolist(), strict=True)]
        for k, i in enumerate(ids.tolist()):
            text = str(i)
            w, th = self.font.size(text)
            near = np.flatnonzero(gap[k] < reach[k]).tolist()
            cx, cy, r = discs[k]
            mx = sum(discs[j][0] for j in near) / len(near)
            my = sum(discs[j][1] for j in near) / len(near)
            local = [discs[j] for j in near]
            for key, rect in self._candidates(cx, cy, r, (cx - mx, cy - my), w + 2, th, text, self._side_of.get(i)):
                if area.contains(rect) and rect.collidelist(taken) == -1 and not _covers_a_disc(rect, local):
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
