"""Robot colours, one palette for videos, the sandbox and plots (no pygame or matplotlib needed to read it)."""

from __future__ import annotations

__all__ = ["Color", "PALETTE", "robot_color"]

Color = tuple[int, int, int]

# Qualitative palette (tab10 hues without its grey, which would read as an obstacle or a graph edge).
PALETTE: tuple[Color, ...] = (
    (31, 119, 180),   # blue
    (255, 127, 14),   # orange
    (44, 160, 44),    # green
    (214, 39, 40),    # red
    (148, 103, 189),  # purple
    (140, 86, 75),    # brown
    (227, 119, 194),  # pink
    (188, 189, 34),   # olive
    (23, 190, 207),   # cyan
)


def robot_color(i: int) -> Color:
    """RGB 0-255 colour of robot identity `i`, shared by videos and plots (divide by 255 for matplotlib)."""
    return PALETTE[int(i) % len(PALETTE)]
