"""Drawing robotsim's frames with pygame-ce: a typed `Scene`, a viewport, one layer per mark, a compositor.

    from robotsim.render import headless
    headless()                                   # no display: before pygame is first imported
    from robotsim.render import Renderer, Scene  # (these import pygame)
    renderer = Renderer(8.0, 3.0, width=1280, height=720, title="demo")
    rgb = renderer.frame(Scene(poses, radii=0.1, time=0.0, edges=edges))

| module | what it draws or holds |
|---|---|
| scene | `Scene` (one frame's content) and `Slot` (a text-band field) |
| viewport | layout, the world-to-pixel transform, metre ticks, scale bar |
| background | page, arena, grid, obstacles, walls, title (drawn once) |
| trails, graph, reference, robots, labels, markers | one layer each |
| band, legend | the text band and the key to the marks |
| compositor | `Renderer`: the layers in order |
| sdl | `headless()` / `quiet()`: SDL set-up, an explicit call |

Importing this package sets nothing in the environment and imports pygame only when a drawing name is used,
so `headless()` can run first.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..palette import PALETTE, Color, robot_color
from .scene import Scene, Slot, format_quantity, quantity_chars
from .sdl import display_present, headless, quiet

if TYPE_CHECKING:
    from .compositor import LABELS_AUTO_MAX, Renderer
    from .primitives import surface_to_array
    from .style import (
        ARENA,
        OBSTACLE,
        PAGE,
        SELECTED_RING,
        TEXT,
        TEXT_DIM,
        WALL,
        font_path,
    )
    from .viewport import scale_bar_length

__all__ = ["Renderer", "Scene", "Slot", "headless", "quiet", "display_present", "robot_color", "PALETTE", "Color",
           "scale_bar_length", "surface_to_array", "TEXT", "TEXT_DIM", "SELECTED_RING", "ARENA", "OBSTACLE",
           "PAGE", "WALL", "font_path", "format_quantity", "quantity_chars", "LABELS_AUTO_MAX"]

_LAZY = {  # public name -> submodule (these import pygame)
    "Renderer": "compositor", "LABELS_AUTO_MAX": "compositor", "surface_to_array": "primitives",
    "scale_bar_length": "viewport",
    **{name: "style" for name in ("ARENA", "OBSTACLE", "PAGE", "SELECTED_RING", "TEXT", "TEXT_DIM", "WALL",
                                  "font_path")},
}


def __getattr__(name: str) -> Any:
    """Import a drawing name's module on first use (PEP 562) and keep the name here."""
    if name not in _LAZY:
        raise AttributeError(f"module 'robotsim.render' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The package's names, lazy ones included."""
    return sorted(set(globals()) | set(__all__))
