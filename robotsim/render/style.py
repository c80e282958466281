"""Colours, sizes and fonts shared by every layer of a frame."""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pygame

from ..palette import IDENTITY_COLORS, Color

__all__ = ["PAGE", "ARENA", "GRID", "ARENA_EDGE", "WALL", "OBSTACLE", "OBSTACLE_EDGE", "EDGE", "ARROW", "TEXT",
           "TEXT_DIM", "LEADER_RING", "SELECTED_RING", "TARGET", "REFERENCE", "OCCLUDED", "PIXEL_LIMIT", "Fonts",
           "font", "font_path", "mix", "RobotColors"]

PAGE = (241, 242, 245)        # outside the arena
ARENA = (255, 255, 255)       # arena floor
GRID = (230, 233, 238)        # 1-2-5 grid at the scale-bar spacing
ARENA_EDGE = (200, 204, 210)  # arena outline when there are no walls
WALL = (46, 50, 58)
OBSTACLE = (186, 189, 196)
OBSTACLE_EDGE = (120, 124, 132)
EDGE = (150, 155, 163)        # communication-graph lines
ARROW = (105, 110, 120)
TEXT = (28, 31, 36)
TEXT_DIM = (88, 93, 102)
LEADER_RING = (20, 22, 26)
SELECTED_RING = (255, 166, 0)
TARGET = (200, 20, 70)
REFERENCE = (88, 44, 150)     # the leader's reference path (violet: apart from grey edges and trails)
OCCLUDED = (214, 96, 77)      # a line of sight a body blocked (dashed)

PIXEL_LIMIT = 1.0e5  # px; coordinates are clamped to +-this before reaching pygame (its rasteriser stalls beyond)


def font_path(mono: bool = False) -> str | None:
    """Path of DejaVu Sans (or DejaVu Sans Mono) as matplotlib ships it, found without importing matplotlib.

    Every machine with robotsim has matplotlib, so every machine draws the same glyphs with proper kerning
    (pygame's bundled default font spaces some letter pairs apart). None if the file is missing.
    """
    try:
        spec = importlib.util.find_spec("matplotlib")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    name = "DejaVuSansMono.ttf" if mono else "DejaVuSans.ttf"
    for folder in spec.submodule_search_locations:
        path = Path(folder) / "mpl-data" / "fonts" / "ttf" / name
        if path.is_file():
            return str(path)
    return None


def font(size: int, mono: bool = False) -> pygame.font.Font:
    """DejaVu Sans (Mono) at `size` px, or pygame's bundled font where matplotlib's TTFs are missing."""
    if not pygame.font.get_init():
        pygame.font.init()
    path = font_path(mono)
    return pygame.font.Font(path, size) if path else pygame.font.Font(None, round(size * 1.3))


@dataclass(frozen=True)
class Fonts:
    """The four faces of a frame, sized from its short side: words in DejaVu Sans, changing numbers in Mono."""

    title: pygame.font.Font
    info: pygame.font.Font   # the text band (tabular digits: no jitter)
    small: pygame.font.Font  # ticks, legend, scale bar
    label: pygame.font.Font  # robot numbers and the predicted point's coordinates

    @classmethod
    def for_frame(cls, width: int, height: int) -> Fonts:
        """Fonts for a `width` x `height` px frame."""
        short = min(width, height)
        return cls(title=font(max(11, round(0.033 * short))), info=font(max(9, round(0.024 * short)), mono=True),
                   small=font(max(8, round(0.020 * short))), label=font(max(8, round(0.018 * short)), mono=True))


def mix(color: Sequence[float], other: Sequence[float], weight: float) -> Color:
    """`weight` of `color` plus (1 - weight) of `other`, as an int RGB triple."""
    r, g, b = (int(round(weight * c + (1.0 - weight) * o)) for c, o in zip(color, other, strict=True))
    return (r, g, b)


class RobotColors:
    """Per-identity colours: fill, outline, enlarged-marker fill and trail bands (older bands paler)."""

    def __init__(self) -> None:
        self.fill: list[Color] = list(IDENTITY_COLORS)
        self.outline: list[Color] = [(int(r * 0.55), int(g * 0.55), int(b * 0.55)) for r, g, b in IDENTITY_COLORS]
        self.marker: list[Color] = [mix(c, ARENA, 0.45) for c in IDENTITY_COLORS]  # enlarged tiny robots
        self.bands: dict[int, list[list[Color]]] = {
            count: [[mix(c, ARENA, 0.12 + 0.5 * (k + 1) / count) for k in range(count)] for c in IDENTITY_COLORS]
            for count in (1, 2, 4)
        }

    def __len__(self) -> int:
        return len(self.fill)
