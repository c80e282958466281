"""Robot colours, one palette for videos, the sandbox and plots (no pygame or matplotlib needed to read it)."""

from __future__ import annotations

import colorsys
import math

__all__ = ["Color", "PALETTE", "IDENTITY_COLORS", "robot_color"]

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
_COLOR_COUNT = 256  # identity colours before any repeats (the first len(PALETTE) are PALETTE)


def _identity_colors(count: int) -> tuple[Color, ...]:
    """PALETTE, then hues stepped by the golden angle at three lightness levels: no near repeat for `count` ids.

    Neighbouring numbers get far-apart hues (0.618 turn apart) and alternate in lightness, so robots 9 and 19,
    say, are not the same blue as robot 0 the way a ten-colour cycle makes them.
    """
    colors = list(PALETTE)
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    k = 0
    while len(colors) < count:
        hue = (0.11 + k * golden) % 1.0
        lightness, saturation = ((0.45, 0.75), (0.33, 0.70), (0.58, 0.65))[k % 3]
        r, g, b = colorsys.hls_to_rgb(hue, lightness, saturation)
        colors.append((round(255 * r), round(255 * g), round(255 * b)))
        k += 1
    return tuple(colors)


IDENTITY_COLORS: tuple[Color, ...] = _identity_colors(_COLOR_COUNT)


def robot_color(i: int) -> Color:
    """RGB 0-255 colour of robot identity `i`, shared by videos and plots (divide by 255 for matplotlib).

    The first nine are the tab10 hues; then 247 more that do not repeat a hue pattern, so colours cycle only
    every 256 robots (and robot numbers are drawn on the video up to 30 robots by default).
    """
    return IDENTITY_COLORS[int(i) % len(IDENTITY_COLORS)]
