"""The reference layer: the leader's reference path, solid and light behind the present, dashed ahead."""

from __future__ import annotations

import numpy as np
import pygame

from .primitives import dashed
from .style import ARENA, PIXEL_LIMIT, REFERENCE, mix
from .viewport import Viewport

__all__ = ["draw_reference"]


def draw_reference(surf: pygame.Surface, view: Viewport, reference: np.ndarray | None, now: int | None) -> bool:
    """The path `reference` (K, 2) m with a dot at sample `now`; True when drawn."""
    if reference is None:
        return False
    reference = np.asarray(reference, dtype=float)
    if reference.ndim != 2 or reference.shape[1] != 2 or len(reference) < 2:
        return False
    pts = np.clip(view.world_to_pixel(reference), -PIXEL_LIMIT, PIXEL_LIMIT)
    if not np.isfinite(pts).all():
        return False
    now = len(pts) - 1 if now is None else min(max(int(now), 0), len(pts) - 1)
    width = max(2, round(0.0028 * min(view.width, view.height)))
    if now >= 1:
        pygame.draw.lines(surf, mix(REFERENCE, ARENA, 0.5), False, pts[: now + 1].tolist(), width)
    if now < len(pts) - 1:
        dashed(surf, REFERENCE, pts[now:], dash=3.0 * width + 4, gap=2.0 * width + 3, width=width)
    pygame.draw.circle(surf, REFERENCE, pts[now].tolist(), width + 2)
    return True
