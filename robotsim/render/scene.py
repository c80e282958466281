"""What one frame shows, as plain data: the robots, the graph, the marks and the text band's fields.

A `Scene` is built by robotsim.scene from a simulation (video and sandbox alike) or by hand; the renderer
draws it and never sees a simulation. World units: metres, radians, seconds; y up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = ["Scene", "Slot", "format_quantity", "quantity_chars"]


def quantity_chars(unit: str = "") -> int:
    """Characters the widest `format_quantity` value takes with `unit` ('-1.23e-12 rad': 13): a text-band slot
    that reserves this many never widens."""
    return len("-1.23e-12") + (len(unit) + 1 if unit else 0)


def format_quantity(value: float | None, unit: str = "") -> str:
    """A metric for the text band: 3 significant digits and its unit, '-' when unknown; at most
    `quantity_chars(unit)` characters."""
    if value is None or not math.isfinite(value):
        return "-"
    text = f"{value:.3g}"
    if "e" in text:
        text = f"{value:.2e}"
        if len(text) > 9:  # a negative three-digit exponent: a power of ten is all that fits
            text = f"{value:.0e}"
    return f"{text} {unit}" if unit else text


class Slot(NamedTuple):
    """One fixed field of the text band: a label, its value and the characters reserved for the value.

    The value is right-aligned in `chars` monospaced cells, so the band never moves or reflows whatever the
    numbers; reserve the widest value the field can take (`quantity_chars`). A longer value widens its
    slot for the rest of the run rather than overprint its neighbour.
    """

    label: str
    value: str
    chars: int = 10


@dataclass(frozen=True, eq=False)
class Scene:
    """One frame's content.

    poses (N, 3) x, y, heading; radii (N,) or one radius for all, m; ids (N,) each robot's number (colour,
    label and trail follow it; default 0..N-1); edges (E, 2) row indices [sender, receiver] of poses;
    `directed` draws an arrowhead at each receiver. `fov` (N,) rad and `camera_range` (N,) m are each robot's
    camera, drawn as a cone centred on its heading (None: no cones; a range of inf reaches the arena's edge);
    `occluded` (K, 2) [sender, receiver] rows are lines of sight a body blocked, drawn dashed. `metrics` are
    the text band's fixed slots (after the clock), `lines` free text after them. `points` (N, 2) m are what the
    law drives (look-ahead points). `target` is the predicted meeting point (m), drawn on top of all with its
    coordinates. `reference` (K, 2) m is the leader's reference path sampled in time order, `reference_now` the
    index of the present sample. `selected` is a row (the sandbox's ring); `trail_breaks` are ids whose trail
    restarts here (moved by hand, so no line joins where they were to where they are). `title` replaces the
    frame's title (None: keep it).
    """

    poses: np.ndarray
    radii: np.ndarray | float
    time: float = 0.0
    ids: np.ndarray | None = None
    leader_mask: np.ndarray | None = None
    edges: np.ndarray | None = None
    directed: bool = False
    fov: np.ndarray | None = None
    camera_range: np.ndarray | None = None
    occluded: np.ndarray | None = None
    metrics: Sequence[Slot] = ()
    lines: Sequence[str] = ()
    selected: int | None = None
    points: np.ndarray | None = None
    target: tuple[float, float] | None = None
    reference: np.ndarray | None = None
    reference_now: int | None = None
    trail_breaks: Sequence[int] = field(default=())
    title: str | None = None
