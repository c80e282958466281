"""The text band under the title: the clock and each metric in a fixed slot, then free lines.

Values are right-aligned in their slot's reserved monospaced cells (tabular digits), so nothing moves or
reflows as numbers change; the layout is computed once per set of labels, the font shrinking (once) until
every slot fits the frame's width.
"""

from __future__ import annotations

from collections.abc import Sequence

import pygame

from .primitives import TextCache
from .scene import Slot
from .style import TEXT, TEXT_DIM, font
from .viewport import Viewport

__all__ = ["TextBand", "CLOCK_CHARS"]

CLOCK_CHARS = 9  # "1234.56 s"


class TextBand:
    """Draws the band; `widest` remembers, per label, the characters its slot has needed so far."""

    def __init__(self, view: Viewport, text: TextCache) -> None:
        self.view = view
        self._text = text
        self._layouts: dict[tuple[tuple[str, int], ...], tuple[pygame.font.Font, list[tuple[int, int, int]]]] = {}
        self.widest: dict[str, int] = {}

    def layout(self, slots: Sequence[Slot]) -> tuple[pygame.font.Font, list[tuple[int, int, int]]]:
        """Font and (label x, value right edge, value width) per slot, fixed for a given set of labels."""
        key = tuple((sl.label, max(sl.chars, 1)) for sl in slots)
        cached = self._layouts.get(key)
        if cached is not None:
            return cached
        face = self.view.fonts.info
        size = face.get_height()
        margin = self.view.margin
        available = self.view.width - 2 * margin
        while True:
            cell = face.size("0")[0]
            gap = 2 * cell
            x, places = margin, []
            for label, chars in key:
                label_w = face.size(label + " ")[0] if label else 0
                value_w = chars * cell
                places.append((x, x + label_w + value_w, value_w))
                x += label_w + value_w + gap
            if x - gap <= available or size <= 8:
                break
            size -= 1
            face = font(size, mono=True)
        self._layouts[key] = (face, places)
        return face, places

    def slots(self, time: float, metrics: Sequence[Slot]) -> list[Slot]:
        """The clock and the metrics, each slot at least as wide as its widest value so far."""
        out = []
        for sl in (Slot("t", f"{time:.2f} s", CLOCK_CHARS), *metrics):
            # a value longer than its slot widens that slot for the rest of the run, rather than overprint
            chars = max(sl.chars, len(sl.value), self.widest.get(sl.label, 0))
            self.widest[sl.label] = chars
            out.append(sl._replace(chars=chars))
        return out

    def draw(self, surf: pygame.Surface, time: float, metrics: Sequence[Slot], lines: Sequence[str]) -> None:
        """The band for one frame."""
        slots = self.slots(time, metrics)
        face, places = self.layout(slots)
        y = self.view.band_top
        row = self.view.info_h
        for sl, (x, right, _) in zip(slots, places, strict=True):
            if sl.label:
                img = self._text(sl.label, face, TEXT_DIM)
                surf.blit(img, (x, y + (row - img.get_height()) // 2))
            img = self._text(sl.value, face, TEXT)
            surf.blit(img, (right - img.get_width(), y + (row - img.get_height()) // 2))
        x = (places[-1][1] + 2 * face.size("0")[0]) if places else self.view.margin
        for text in (str(t) for t in lines if str(t)):
            img = self._text(text, face, TEXT_DIM)
            if x + img.get_width() > self.view.width - self.view.margin:
                break  # the band never wraps onto the arena
            surf.blit(img, (x, y + (row - img.get_height()) // 2))
            x += img.get_width() + 2 * face.size("0")[0]
