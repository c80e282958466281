"""The renderer: draws a Scene layer by layer onto a pygame Surface; `frame()` gives (H, W, 3) uint8 RGB.

One renderer serves both the MP4 writer and the interactive sandbox (which passes its window surface).
Layers, bottom to top: background (robotsim.render.background), trails, camera cones, graph edges, blocked
lines of sight, reference path, robots, robot numbers, selection ring, predicted point's cross, driven points,
the cross's coordinates, the text band and the legend. Nothing here needs a display.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pygame

from .background import draw_background
from .band import TextBand
from .cones import Cones, draw_occluded
from .graph import draw_edges
from .labels import Labels, default_label_rect
from .legend import Legend, one_row_width
from .markers import Target, draw_points
from .placed import Placed, place
from .primitives import TextCache, surface_to_array
from .reference import draw_reference
from .robots import draw_robots, draw_selected
from .scene import Scene
from .style import Fonts, RobotColors
from .trails import Trails
from .viewport import Viewport

__all__ = ["Renderer", "LABELS_AUTO_MAX"]

LABELS_AUTO_MAX = 30  # robot numbers are drawn by default up to this many robots


class Renderer:
    """Draws scenes onto a pygame Surface with a fixed world-to-pixel transform (`view`)."""

    def __init__(
        self,
        arena_width: float,
        arena_height: float,
        *,
        width: int = 1280,
        height: int = 720,
        trails: bool = True,
        trail_seconds: float = 4.0,
        draw_graph: bool = True,
        obstacles: Sequence[tuple[float, float, float]] = (),
        walls: bool = True,
        title: str = "",
        labels: bool | None = None,
        cones: bool = True,
        occluded: bool = False,
    ) -> None:
        """Fit the arena [0, arena_width] x [0, arena_height] metres into a width x height pixel surface.

        `labels`: draw robot numbers (None: only while there are at most LABELS_AUTO_MAX robots). `trails`
        and `draw_graph` may be switched later (the sandbox does); trail history is kept per renderer. `cones`
        draws the scene's camera cones and `occluded` its blocked lines of sight (both switchable too).
        """
        width, height = int(width), int(height)
        if width < 16 or height < 16:
            raise ValueError(f"surface size must be at least 16 x 16 px, got {width} x {height}")
        self.trails = bool(trails)
        self.draw_graph = bool(draw_graph)
        self.cones = bool(cones)
        self.occluded = bool(occluded)
        self.labels = labels
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        self.walls = bool(walls)
        self._title = str(title)
        fonts = Fonts.for_frame(width, height)
        pad = max(3, round(0.010 * min(width, height)))
        self.view = Viewport(arena_width, arena_height, width, height, fonts, title=bool(self._title),
                             walls=self.walls, legend_width=one_row_width(fonts.small, pad))
        self.width, self.height = width, height
        self.colors = RobotColors()
        self._text = TextCache()
        self.trail_layer = Trails(trail_seconds, self.colors)
        self.cone_layer = Cones(self.colors)
        self.band = TextBand(self.view, self._text)
        self.legend = Legend(self.view, self.colors)
        self.numbers = Labels(fonts.label, self._text)
        self.target = Target(self.view, self._text)
        self._surface = pygame.Surface((width, height))
        self._background = draw_background(self.view, self.obstacles, walls=self.walls, title=self._title)

    # ------------------------------------------------------------------ settings and geometry

    @property
    def title(self) -> str:
        """The title drawn above the arena; setting a different one redraws the background once."""
        return self._title

    @title.setter
    def title(self, value: str) -> None:
        value = str(value)
        if value != self._title:
            if not value or not self._title:
                raise ValueError("a renderer keeps its layout: change a title, do not add or remove one")
            self._title = value
            self._background = draw_background(self.view, self.obstacles, walls=self.walls, title=value)

    @property
    def scale(self) -> float:
        """Pixels per metre."""
        return self.view.scale

    @property
    def arena_rect(self) -> pygame.Rect:
        """The arena floor on the surface, px."""
        return self.view.arena_rect

    @property
    def trail_seconds(self) -> float:
        """Seconds of history each trail shows."""
        return self.trail_layer.seconds

    @property
    def legend_shown(self) -> tuple[str, ...]:
        """The marks the last frame's legend names."""
        return self.legend.shown

    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Metres (..., 2), y up -> pixels (..., 2) float, y down."""
        return self.view.world_to_pixel(xy)

    def pixel_to_world(self, px: np.ndarray) -> np.ndarray:
        """Pixels (..., 2), y down -> metres (..., 2), y up."""
        return self.view.pixel_to_world(px)

    def reset_trails(self) -> None:
        """Forget all trail history (also happens by itself when the scene's time goes backwards)."""
        self.trail_layer.reset()

    def label_rect(self, xy: Sequence[float], radius: float, robot_id: int) -> pygame.Rect:
        """The usual place of robot `robot_id`'s number for a robot at world point `xy` (m) of `radius` (m):
        just off its upper right (where it goes unless that covers another robot or number)."""
        cx, cy = self.view.world_to_pixel(np.asarray(xy, dtype=float).reshape(2)).tolist()
        r = max(radius * self.view.scale, self.view.min_robot_px)
        return default_label_rect(self.view.fonts.label, cx, cy, r, str(int(robot_id)))

    def target_label_rect(self, target: np.ndarray, avoid: Sequence[pygame.Rect]) -> pygame.Rect:
        """Where the predicted point's coordinates go, clear of the `avoid` boxes (see markers.Target)."""
        return self.target.label_rect(np.asarray(target, dtype=float), avoid)

    def labels_on(self, n: int) -> bool:
        """Whether robot numbers are drawn for `n` robots."""
        return n > 0 and (n <= LABELS_AUTO_MAX if self.labels is None else bool(self.labels))

    # ------------------------------------------------------------------ drawing

    def draw(self, scene: Scene, surface: pygame.Surface | None = None) -> pygame.Surface:
        """Draw `scene` onto `surface` (default: the renderer's own) and return the surface."""
        surf = self._surface if surface is None else surface
        if surf.get_size() != (self.width, self.height):
            raise ValueError(f"surface is {surf.get_size()} px, renderer was built for {(self.width, self.height)}")
        if scene.title is not None:
            self.title = scene.title
        placed = place(scene, self.view, graph=self.draw_graph, cones=self.cones, occluded=self.occluded)
        surf.blit(self._background, (0, 0))
        legend: list[str] = []
        if self.trails and self.trail_layer.seconds > 0 and self.trail_layer.draw(surf, placed, self.view.scale) \
                and placed.count:
            legend.append("trail")
        if self.cone_layer.draw(surf, placed, self.view.arena_rect):
            legend.append("cone")
        if draw_edges(surf, placed, self.target.size, self.view.arena_rect):
            legend.append("directed edge" if scene.directed else "edge")
        if draw_occluded(surf, placed, self.view.arena_rect):  # over the edges: a blocked line may run along one
            legend.append("occluded")
        if draw_reference(surf, self.view, scene.reference, scene.reference_now):
            legend.append("reference")
        legend += draw_robots(surf, placed, self.colors, self.view.min_robot_px)
        legend += self._draw_numbers(surf, placed)
        if draw_selected(surf, placed):
            legend.append("selected")
        legend += self._draw_marks(surf, placed)
        self.band.draw(surf, placed.time, scene.metrics, scene.lines)
        self.legend.draw(surf, tuple(legend))
        return surf

    def frame(self, scene: Scene, surface: pygame.Surface | None = None) -> np.ndarray:
        """Draw `scene` and return it as a fresh (height, width, 3) uint8 row-major RGB array."""
        return surface_to_array(self.draw(scene, surface))

    def _target_point(self, placed: Placed) -> np.ndarray | None:
        if placed.scene.target is None:
            return None
        point = np.asarray(placed.scene.target, dtype=float).reshape(2)
        return point if np.isfinite(point).all() else None

    def _draw_numbers(self, surf: pygame.Surface, placed: Placed) -> list[str]:
        """Robot numbers (when on for this many robots); the legend's words for them."""
        self.numbers.shown, self.numbers.hidden = {}, 0
        if not self.labels_on(placed.count):
            return []
        on = placed.visible
        point = self._target_point(placed)
        avoid = [] if point is None else [self.target.box(point)]
        self.numbers.draw(surf, placed.centres[on], placed.radii[on], placed.ids[on], self.view.arena_rect, avoid)
        return ["labelled", "crowded"] if self.numbers.hidden else ["labelled"]

    def _draw_marks(self, surf: pygame.Surface, placed: Placed) -> list[str]:
        """The predicted point's cross, the driven points on top of it, then the cross's coordinates."""
        legend = []
        point = self._target_point(placed)
        if point is not None:
            self.target.draw_cross(surf, point)
        if draw_points(surf, placed, self.view, self.colors):
            legend.append("points")
        if point is not None:
            on = placed.visible
            avoid = [pygame.Rect(round(cx - r), round(cy - r), round(2 * r) + 1, round(2 * r) + 1)
                     for (cx, cy), r in zip(placed.centres[on].tolist(), placed.radii[on].tolist(), strict=True)]
            self.target.draw_label(surf, point, avoid + list(self.numbers.shown.values()))
            legend.append("target")
        return legend
