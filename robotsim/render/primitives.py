"""Drawing primitives the layers share: dashed polylines, curved edges, cached text, a surface as an array."""

from __future__ import annotations

import numpy as np
import pygame

from ..palette import Color

__all__ = ["dashed", "TextCache", "surface_to_array", "arc_points"]


def dashed(surf: pygame.Surface, color: Color, pts: np.ndarray, *, dash: float, gap: float, width: int) -> None:
    """A dashed polyline through pixel points `pts` (K, 2): `dash` px on, `gap` px off, measured along the path."""
    seg = np.diff(pts, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    total = float(length.sum())
    if total <= 0:
        return
    cumulative = np.concatenate(([0.0], np.cumsum(length)))
    starts = np.arange(0.0, total, dash + gap)
    ends = np.minimum(starts + dash, total)
    along = np.concatenate([starts, ends])
    xy = np.stack([np.interp(along, cumulative, pts[:, 0]), np.interp(along, cumulative, pts[:, 1])], axis=1)
    k = len(starts)
    for a, b, s0, s1 in zip(xy[:k].tolist(), xy[k:].tolist(), starts.tolist(), ends.tolist(), strict=True):
        # a dash that bends through a vertex follows it
        inner = pts[(cumulative > s0) & (cumulative < s1)].tolist()
        pygame.draw.lines(surf, color, False, [a, *inner, b], width)


def arc_points(start: np.ndarray, end: np.ndarray, bulge: np.ndarray, samples: int = 17) -> np.ndarray:
    """Quadratic Bezier curves from `start` (E, 2) to `end` (E, 2) px whose middle sits `bulge` (E,) px to the
    left of the chord (negative: to the right); (E, samples, 2) points along each."""
    chord = end - start
    length = np.maximum(np.hypot(chord[:, 0], chord[:, 1]), 1e-9)
    normal = np.stack([chord[:, 1], -chord[:, 0]], axis=1) / length[:, None]  # left of the chord, y down
    control = 0.5 * (start + end) + normal * (2.0 * bulge)[:, None]  # the curve's middle is half the control's
    t = np.linspace(0.0, 1.0, samples)[None, :, None]
    return ((1 - t) ** 2 * start[:, None] + 2 * (1 - t) * t * control[:, None] + t**2 * end[:, None])


class TextCache:
    """Rendered text by (font, colour, text); cleared when it passes 1024 entries (metrics repeat when paused)."""

    def __init__(self) -> None:
        self._cache: dict[tuple[int, Color, str], pygame.Surface] = {}

    def __call__(self, text: str, font: pygame.font.Font, color: Color) -> pygame.Surface:
        key = (id(font), color, text)
        img = self._cache.get(key)
        if img is None:
            if len(self._cache) > 1024:
                self._cache.clear()
            img = self._cache[key] = font.render(text, True, color)
        return img


def surface_to_array(surface: pygame.Surface) -> np.ndarray:
    """Copy a Surface into a (height, width, 3) uint8 row-major RGB array (same bytes as tobytes(..., 'RGB'))."""
    w, h = surface.get_size()
    shifts = surface.get_shifts()[:3]
    if surface.get_bytesize() == 4 and not surface.get_locked() and all(s % 8 == 0 for s in shifts):
        # Straight from the 32-bit pixel buffer: ~2.5x faster than tobytes at 1280 x 720, same bytes.
        offsets = [s // 8 if np.little_endian else 3 - s // 8 for s in shifts]
        try:
            # BufferProxy implements the buffer protocol; its stub does not declare it
            raw = np.frombuffer(surface.get_buffer(), dtype=np.uint8).reshape(  # type: ignore[call-overload]
                h, surface.get_pitch())
        except ValueError:
            pass  # a buffer layout we did not expect: use the general path
        else:
            px = raw[:, : 4 * w].reshape(h, w, 4)
            out = np.empty((h, w, 3), dtype=np.uint8)
            for channel, offset in enumerate(offsets):
                out[..., channel] = px[..., offset]
            del raw, px  # releases the buffer, which unlocks the surface
            return out
    return np.frombuffer(pygame.image.tobytes(surface, "RGB"), dtype=np.uint8).reshape(h, w, 3).copy()
