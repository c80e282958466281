"""Off-screen pygame-ce drawing of the arena, robots, graph and trails; `frame()` gives (H, W, 3) uint8 RGB.

One renderer serves both the MP4 writer and the interactive sandbox (which passes its window surface).
World coordinates are metres with y up; pixels have y down. Nothing here needs a display.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

# Drawing here needs no display at all (off-screen Surfaces and fonts only). The video driver is forced to
# "dummy" only where there is no display to find, so the sandbox, which imports this module, still gets a window.
if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")  # robotsim plays no sound
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np
import pygame

__all__ = ["Renderer", "Slot", "robot_color", "PALETTE", "scale_bar_length", "surface_to_array", "TEXT", "TEXT_DIM",
           "SELECTED_RING", "font_path", "format_quantity", "LABELS_AUTO_MAX"]

from .palette import IDENTITY_COLORS, PALETTE, Color, robot_color  # re-exported: render.robot_color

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

REFERENCE = (88, 44, 150)    # the leader's reference path (violet: apart from grey edges and trails)

LABELS_AUTO_MAX = 30          # robot numbers are drawn by default up to this many robots
_TRAIL_SAMPLES = 48           # trail samples kept per trail_seconds
_AA_MAX_ROBOTS = 300          # anti-alias robots up to this many (aacircle costs ~10-20 us each)
_AA_MAX_EDGE_PX = 15000       # anti-alias edges while their total length stays below this (aaline ~0.1 us/px)
_ARROW_MAX_EDGES = 5000       # beyond this, arrowheads are unreadable clutter anyway
_PIXEL_LIMIT = 1.0e5          # px; coordinates are clamped to +-this before reaching pygame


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


def _font(size: int, mono: bool = False) -> pygame.font.Font:
    """DejaVu Sans (Mono) at `size` px, or pygame's bundled font where matplotlib's TTFs are missing."""
    path = font_path(mono)
    return pygame.font.Font(path, size) if path else pygame.font.Font(None, round(size * 1.3))


def format_quantity(value: float | None, unit: str = "") -> str:
    """A metric for the text band: 3 significant digits and its unit, '-' when unknown; at most 11 characters."""
    if value is None or not math.isfinite(value):
        return "-"
    text = f"{value:.3g}"
    if "e" in text:
        text = f"{value:.2e}"
    return f"{text} {unit}" if unit else text


class Slot(NamedTuple):
    """One fixed field of the text band: a label, its value and the characters reserved for the value.

    The value is right-aligned in `chars` monospaced cells, so the band never moves or reflows whatever the
    numbers; a value longer than `chars` widens its slot for the rest of the run (format to fit instead).
    """

    label: str
    value: str
    chars: int = 10


def scale_bar_length(span: float) -> float:
    """Round length (1, 2 or 5 times a power of ten, metres) nearest in ratio to one fifth of `span` metres."""
    if not span > 0 or not math.isfinite(span):
        return 1.0
    goal = span / 5.0
    exponent = math.floor(math.log10(goal))
    candidates = [m * 10.0**e for e in (exponent - 1, exponent, exponent + 1) for m in (1.0, 2.0, 5.0)]
    return min(candidates, key=lambda c: abs(math.log(c / goal)))


def _mix(color: Sequence[float], other: Sequence[float], weight: float) -> Color:
    """`weight` of `color` plus (1 - weight) of `other`, as an int RGB triple."""
    r, g, b = (int(round(weight * c + (1.0 - weight) * o)) for c, o in zip(color, other, strict=True))
    return (r, g, b)


def _format_length(metres: float) -> str:
    """Scale-bar label such as '1 m', '0.5 m', '20 m'."""
    return f"{metres:g} m"


class Renderer:
    """Draws simulation states onto a pygame Surface with a fixed world-to-pixel transform."""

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
    ) -> None:
        """Fit the arena [0, arena_width] x [0, arena_height] metres into a width x height pixel surface.

        `labels`: draw robot numbers (None: only while there are at most LABELS_AUTO_MAX robots).
        """
        if not (arena_width > 0 and arena_height > 0):
            raise ValueError(f"arena size must be > 0 m, got {arena_width} x {arena_height}")
        if width < 16 or height < 16:
            raise ValueError(f"surface size must be at least 16 x 16 px, got {width} x {height}")
        self.arena_width = float(arena_width)
        self.arena_height = float(arena_height)
        self.width = int(width)
        self.height = int(height)
        self.trails = bool(trails)  # may be toggled later (the sandbox does); history is kept per renderer
        self.trail_seconds = float(trail_seconds)
        self.draw_graph = bool(draw_graph)
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        self.walls = bool(walls)
        self._title = str(title)
        self.labels = labels

        if not pygame.font.get_init():
            pygame.font.init()
        short = min(self.width, self.height)
        # DejaVu Sans for words, DejaVu Sans Mono for every number that changes (tabular digits: no jitter).
        self._title_font = _font(max(11, round(0.033 * short)))
        self._info_font = _font(max(9, round(0.024 * short)), mono=True)
        self._small_font = _font(max(8, round(0.020 * short)))
        self._label_font = _font(max(8, round(0.018 * short)), mono=True)
        self._text_cache: dict[str, pygame.Surface] = {}
        self._slot_layouts: dict[tuple[tuple[str, int], ...], tuple[pygame.font.Font, list[tuple[int, int, int]]]] = {}
        self._legend_cache: dict[tuple[str, ...], tuple[pygame.Surface, tuple[str, ...]]] = {}
        self._slot_widest: dict[str, int] = {}  # label -> characters its slot has needed so far
        self.legend_shown: tuple[str, ...] = ()  # the marks the last frame's legend names
        self.min_robot_px = max(3.0, 0.005 * short)  # robots smaller than this are drawn enlarged, true size inside

        # Layout, top to bottom: title, the metrics row (fixed slots), the arena with metre ticks on its left and
        # bottom edges, then a footer with the legend (left) and the scale bar (right), both beside the arena.
        self._margin = max(6, round(0.022 * short))
        self._pad = max(3, round(0.010 * short))
        self._tick_px = max(3, round(0.006 * short))
        self._title_h = self._title_font.get_linesize() if self.title else 0
        self._info_h = self._info_font.get_linesize()
        self._band = self._pad + self._title_h + self._info_h + self._pad
        self._small_h = self._small_font.get_linesize()
        step = scale_bar_length(max(self.arena_width, self.arena_height))
        self._scale_step = step
        self._ticks_x = self._tick_values(self.arena_width, step)
        self._ticks_y = self._tick_values(self.arena_height, step)
        gutter_left = max(self._small_font.size(t)[0] for t in self._tick_texts(self._ticks_y)) + self._tick_px \
            + self._pad
        gutter_bottom = self._tick_px + self._small_h
        # the legend takes a second row only where a row cannot hold every mark's short name (small frames)
        every_mark = sum(self._small_h + 4 + self._small_font.size(t)[0] + 2 * self._pad
                         for t in self._LEGEND_SHORT.values())
        self._legend_rows = 1 if every_mark <= 0.72 * (self.width - 2 * self._margin) else 2
        footer = self._pad + max(self._small_h * self._legend_rows, 2 * self._tick_px + 4) + self._pad
        wall_px = max(2, round(0.004 * short)) if self.walls else 1
        self._wall_px = wall_px
        left = self._margin + gutter_left + wall_px
        top = self._band + self._pad + wall_px
        last_x = self._tick_texts(self._ticks_x)[-1]
        gutter_right = (self._small_font.size(last_x)[0] + 1) // 2 + self._small_font.size(" m")[0]
        avail_w = self.width - left - max(self._margin, gutter_right) - wall_px
        avail_h = self.height - top - wall_px - gutter_bottom - footer - self._margin // 2
        if avail_w <= 4 or avail_h <= 4:
            raise ValueError(f"surface {width} x {height} px leaves no room for the arena")
        self.scale = min(avail_w / self.arena_width, avail_h / self.arena_height)  # px per metre
        self._origin_x = left + 0.5 * (avail_w - self.arena_width * self.scale)
        self._origin_y = top + 0.5 * (avail_h - self.arena_height * self.scale)
        self.arena_rect = pygame.Rect(
            round(self._origin_x), round(self._origin_y),
            round(self.arena_width * self.scale), round(self.arena_height * self.scale),
        )
        # the footer row sits right under the x tick labels, spanning the arena's width
        self._footer_y = self.arena_rect.bottom + wall_px + gutter_bottom + self._pad

        self._surface = pygame.Surface((self.width, self.height))
        self._background = self._build_background()

        # Trail ring buffer shared by all robots: rows are sample times, columns are id slots, pixel coords.
        self._trail_capacity = _TRAIL_SAMPLES + 2
        self._trail_dt = self.trail_seconds / _TRAIL_SAMPLES
        base = np.array(IDENTITY_COLORS, dtype=float)
        self._fill_colors = [tuple(int(v) for v in c) for c in IDENTITY_COLORS]
        self._outline_colors = [tuple(int(v) for v in c * 0.55) for c in base]
        self._marker_colors = [_mix(c, ARENA, 0.45) for c in IDENTITY_COLORS]  # enlarged tiny robots
        self._band_colors = {
            bands: [[_mix(c, ARENA, 0.12 + 0.5 * (k + 1) / bands) for k in range(bands)] for c in IDENTITY_COLORS]
            for bands in (1, 2, 4)
        }
        self.reset_trails()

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
            self._background = self._build_background()

    # ------------------------------------------------------------------ transform

    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Metres (..., 2), y up -> pixels (..., 2) float, y down."""
        xy = np.asarray(xy, dtype=float)
        out = np.empty_like(xy)
        out[..., 0] = self._origin_x + xy[..., 0] * self.scale
        out[..., 1] = self._origin_y + (self.arena_height - xy[..., 1]) * self.scale
        return out

    def pixel_to_world(self, px: np.ndarray) -> np.ndarray:
        """Pixels (..., 2), y down -> metres (..., 2), y up; the inverse of `world_to_pixel`."""
        px = np.asarray(px, dtype=float)
        out = np.empty_like(px)
        out[..., 0] = (px[..., 0] - self._origin_x) / self.scale
        out[..., 1] = self.arena_height - (px[..., 1] - self._origin_y) / self.scale
        return out

    # ------------------------------------------------------------------ static layer

    @staticmethod
    def _tick_values(span: float, step: float) -> list[float]:
        """Multiples of `step` from 0 to `span` metres (both ends included when they fall on a multiple)."""
        count = int(span / step + 1e-9)
        return [k * step for k in range(count + 1)]

    @staticmethod
    def _tick_texts(values: Sequence[float]) -> list[str]:
        """Tick labels in metres; the last one carries the unit ('0', '2', '4 m')."""
        texts = [f"{v:g}" for v in values]
        if texts:
            texts[-1] += " m"
        return texts

    def _build_background(self) -> pygame.Surface:
        """Page, arena floor, grid, metre ticks, obstacles, walls and scale bar: everything that never moves."""
        bg = pygame.Surface((self.width, self.height))
        bg.fill(PAGE)
        rect = self.arena_rect
        bg.fill(ARENA, rect)

        step = self._scale_step
        if step * self.scale >= 12:  # a denser grid is noise
            for v in self._ticks_x[1:]:
                x = round(self._origin_x + v * self.scale)
                if rect.left < x < rect.right - 1:
                    pygame.draw.line(bg, GRID, (x, rect.top), (x, rect.bottom - 1))
            for v in self._ticks_y[1:]:
                y = round(self._origin_y + (self.arena_height - v) * self.scale)
                if rect.top < y < rect.bottom - 1:
                    pygame.draw.line(bg, GRID, (rect.left, y), (rect.right - 1, y))

        if len(self.obstacles):
            centres = self.world_to_pixel(self.obstacles[:, :2])
            for (cx, cy), r in zip(centres.tolist(), (self.obstacles[:, 2] * self.scale).tolist(), strict=True):
                r = max(r, 2.0)
                pygame.draw.aacircle(bg, OBSTACLE, (cx, cy), r)
                pygame.draw.aacircle(bg, OBSTACLE_EDGE, (cx, cy), r, min(3, max(1, round(r * 0.06))))
            # Obstacles may overhang the arena: the page outside stays clean.
            self._clear_outside_arena(bg)

        if self.walls:
            w = self._wall_px
            pygame.draw.rect(bg, WALL, rect.inflate(2 * w, 2 * w), w)
        else:
            pygame.draw.rect(bg, ARENA_EDGE, rect.inflate(2, 2), 1)

        self._draw_ticks(bg)
        if self.title:
            bg.blit(self._title_font.render(self.title, True, TEXT), (self._margin, self._pad))
        self._draw_scale_bar(bg, step)
        return bg

    def _draw_ticks(self, bg: pygame.Surface) -> None:
        """Metre ticks and labels below the bottom edge (x) and left of the left edge (y), thinned to fit."""
        rect, w, tick = self.arena_rect, self._wall_px, self._tick_px
        font = self._small_font
        texts_x, texts_y = self._tick_texts(self._ticks_x), self._tick_texts(self._ticks_y)
        widest = max(font.size(t)[0] for t in texts_x)
        every_x = max(1, math.ceil((widest + 2 * self._pad) / max(self._scale_step * self.scale, 1e-9)))
        every_y = max(1, math.ceil((self._small_h + self._pad) / max(self._scale_step * self.scale, 1e-9)))
        y0 = rect.bottom + w - 1
        for k, (v, text) in enumerate(zip(self._ticks_x, texts_x, strict=True)):
            if k % every_x and k != len(texts_x) - 1:
                continue
            x = min(round(self._origin_x + v * self.scale), rect.right - 1)
            pygame.draw.line(bg, TEXT_DIM, (x, y0), (x, y0 + tick))
            img = font.render(text, True, TEXT_DIM)
            # "4 m": the number, not the unit, centres on its tick
            centre = x + (img.get_width() - font.size(text[:-2])[0]) // 2 if text.endswith(" m") else x
            bg.blit(img, img.get_rect(midtop=(centre, y0 + tick)))
        x0 = rect.left - w
        for k, (v, text) in enumerate(zip(self._ticks_y, texts_y, strict=True)):
            if k % every_y and k != len(texts_y) - 1:
                continue
            y = max(round(self._origin_y + (self.arena_height - v) * self.scale), rect.top)
            pygame.draw.line(bg, TEXT_DIM, (x0 - tick, y), (x0, y))
            img = font.render(text, True, TEXT_DIM)
            bg.blit(img, img.get_rect(midright=(x0 - tick - 2, y)))

    def _clear_outside_arena(self, bg: pygame.Surface) -> None:
        """Repaint the page around the arena rectangle."""
        r = self.arena_rect
        bg.fill(PAGE, (0, 0, self.width, r.top))
        bg.fill(PAGE, (0, r.bottom, self.width, self.height - r.bottom))
        bg.fill(PAGE, (0, r.top, r.left, r.height))
        bg.fill(PAGE, (r.right, r.top, self.width - r.right, r.height))

    def _draw_scale_bar(self, bg: pygame.Surface, step: float) -> None:
        """A `step`-metre bar with end ticks and its label, right-aligned under the arena in the footer."""
        length = step * self.scale
        label = self._small_font.render(_format_length(step), True, TEXT_DIM)
        thick = max(2, round(0.003 * min(self.width, self.height)))
        tick = self._tick_px
        right = self.arena_rect.right
        left = right - length
        y = self._footer_y + self._small_h // 2
        pygame.draw.line(bg, TEXT_DIM, (left, y), (right - 1, y), thick)
        pygame.draw.line(bg, TEXT_DIM, (left, y - tick), (left, y + tick), max(1, thick - 1))
        pygame.draw.line(bg, TEXT_DIM, (right - 1, y - tick), (right - 1, y + tick), max(1, thick - 1))
        bg.blit(label, label.get_rect(midright=(round(left) - self._pad, y)))
        self._legend_right = round(left) - label.get_width() - 6 * self._pad  # the legend must stop here

    # ------------------------------------------------------------------ trails

    def reset_trails(self) -> None:
        """Forget all trail history (also happens automatically when `time` goes backwards)."""
        self._trail_pts = np.full((self._trail_capacity, 16, 2), np.nan, dtype=np.float32)
        self._trail_times = np.full(self._trail_capacity, np.nan)
        self._trail_head = 0
        self._trail_count = 0
        self._slot_of: dict[int, int] = {}
        self._free_slots: list[int] = list(range(15, -1, -1))
        self._last_ids: np.ndarray | None = None
        self._last_slots = np.zeros(0, dtype=np.intp)
        self._last_time: float | None = None
        self._last_sample_time = -math.inf

    def _slots_for(self, ids: np.ndarray) -> np.ndarray:
        """Trail-buffer column of each id; frees (and wipes) the columns of ids that disappeared."""
        if self._last_ids is not None and np.array_equal(ids, self._last_ids):
            return self._last_slots
        id_list = ids.tolist()
        if len(set(id_list)) != len(id_list):
            raise ValueError("ids must be unique")
        present = set(id_list)
        for gone in [i for i in self._slot_of if i not in present]:
            slot = self._slot_of.pop(gone)
            self._trail_pts[:, slot] = np.nan
            self._free_slots.append(slot)
        for i in id_list:
            if i not in self._slot_of:
                if not self._free_slots:
                    self._grow_slots()
                self._slot_of[i] = self._free_slots.pop()
        self._last_ids = ids.copy()
        self._last_slots = np.fromiter((self._slot_of[i] for i in id_list), dtype=np.intp, count=len(id_list))
        return self._last_slots

    def _grow_slots(self) -> None:
        """Double the number of trail columns."""
        old = self._trail_pts.shape[1]
        grown = np.full((self._trail_capacity, 2 * old, 2), np.nan, dtype=np.float32)
        grown[:, :old] = self._trail_pts
        self._trail_pts = grown
        self._free_slots.extend(range(2 * old - 1, old - 1, -1))

    def _update_trails(self, time: float, ids: np.ndarray, pix: np.ndarray) -> np.ndarray:
        """Record a trail sample if enough sim time passed; returns the id slots of this frame."""
        if self._last_time is not None and time < self._last_time:
            self.reset_trails()
        self._last_time = time
        slots = self._slots_for(ids)
        if time - self._last_sample_time >= self._trail_dt * 0.999:
            row = self._trail_head
            self._trail_pts[row] = np.nan
            self._trail_pts[row, slots] = pix
            self._trail_times[row] = time
            self._trail_head = (row + 1) % self._trail_capacity
            self._trail_count = min(self._trail_count + 1, self._trail_capacity)
            self._last_sample_time = time
        return slots

    def _draw_trails(self, surf: pygame.Surface, time: float, ids: np.ndarray, slots: np.ndarray,
                     pix: np.ndarray) -> None:
        """Polylines of recent positions in a few age bands, older bands lighter (blended into the floor)."""
        n = len(ids)
        if n == 0 or self._trail_count == 0:
            return
        cap = self._trail_capacity
        rows = (self._trail_head - self._trail_count + np.arange(self._trail_count)) % cap
        times = self._trail_times[rows]
        rows = rows[np.searchsorted(times, time - self.trail_seconds, side="left"):]
        if len(rows) == 0:
            return
        # Many robots: fewer samples and bands (Python-side point conversion dominates the cost).
        stride, bands = (1, 4) if n <= 250 else ((2, 2) if n <= 1000 else (4, 1))
        if stride > 1:
            rows = rows[::-1][::stride][::-1]  # keep the newest sample
        ages = time - self._trail_times[rows]
        # (L + 1, N, 2): history for the robots drawn now, then their live position.
        data = np.concatenate([self._trail_pts[rows][:, slots], pix[None].astype(np.float32)], axis=0)
        length = data.shape[0]
        first = np.argmax(~np.isnan(data[:, :, 0]), axis=0)  # first valid row per robot (live row is valid)
        # Band k holds rows with age in (T (B-k-1)/B, T (B-k)/B]; the live row belongs to the newest band.
        edges_age = self.trail_seconds * (1.0 - np.arange(1, bands) / bands)
        cuts = [0, *np.searchsorted(-ages, -edges_age, side="left").tolist(), length - 1]
        colors = self._band_colors[bands]
        pal = (ids % len(IDENTITY_COLORS)).tolist()
        first_l = first.tolist()
        width = 2 if self.scale * 0.02 >= 1.0 or n <= 250 else 1
        draw_lines = pygame.draw.lines
        paths = data.transpose(1, 0, 2).tolist()  # one conversion; bands are list slices of it
        for k in range(bands):  # oldest band first, so newer trails stay on top
            a, b = cuts[k], cuts[k + 1]  # rows a..b inclusive (b shared with the next band)
            if b <= a:
                continue
            for i in range(n):
                start = first_l[i]
                if start < a:
                    start = a
                if b - start < 1:
                    continue
                draw_lines(surf, colors[pal[i]][k], False, paths[i][start:b + 1], width)

    # ------------------------------------------------------------------ frame

    def draw(
        self,
        poses: np.ndarray,
        radii: np.ndarray,
        *,
        time: float,
        ids: np.ndarray | None = None,
        leader_mask: np.ndarray | None = None,
        edges: np.ndarray | None = None,
        directed: bool = False,
        lines: Sequence[str] = (),
        selected: int | None = None,
        target: Sequence[float] | None = None,
        points: np.ndarray | None = None,
        surface: pygame.Surface | None = None,
        metrics: Sequence[Slot] = (),
        reference: np.ndarray | None = None,
        reference_now: int | None = None,
    ) -> pygame.Surface:
        """Draw one state: poses (N, 3) x, y, heading; radii (N,) m; edges (E, 2) row indices [sender, receiver].

        `points` (N, 2) m are what the law drives (e.g. look-ahead points), drawn as dots. `metrics` are the text
        band's fixed slots (after the clock); `lines` free text after them. `target` is the predicted meeting
        point (m), drawn on top of all with its coordinates. `reference` (K, 2) m is the leader's reference path
        sampled in time order, `reference_now` the index of the present sample: the part behind is drawn solid
        and light, the part ahead dashed.
        """
        poses = np.asarray(poses, dtype=float)
        if poses.size == 0:
            poses = poses.reshape(0, 3)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must be (N, 3) x, y, heading, got shape {poses.shape}")
        n = poses.shape[0]
        radii = np.broadcast_to(np.asarray(radii, dtype=float), (n,))
        ids = np.arange(n) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
        if ids.shape != (n,):
            raise ValueError(f"ids must be (N,) = ({n},), got shape {ids.shape}")
        if leader_mask is not None:
            leader_mask = np.asarray(leader_mask, dtype=bool).reshape(-1)
            if leader_mask.shape != (n,):
                raise ValueError(f"leader_mask must be (N,) = ({n},), got shape {leader_mask.shape}")
        surf = self._surface if surface is None else surface
        if surf.get_size() != (self.width, self.height):
            raise ValueError(f"surface is {surf.get_size()} px, renderer was built for {(self.width, self.height)}")
        time = float(time)
        if edges is not None and self.draw_graph:
            edges = np.asarray(edges)
            if edges.size == 0:
                edges = None
            else:
                if edges.ndim != 2 or edges.shape[1] != 2:
                    raise ValueError(f"edges must be (E, 2) [sender, receiver], got shape {edges.shape}")
                edges = edges.astype(np.intp, copy=False)
                if edges.min() < 0 or edges.max() >= n:
                    raise ValueError(f"edges must index rows of poses (0..{n - 1}), "
                                     f"got range {edges.min()}..{edges.max()}")
        else:
            edges = None
        selected = None if selected is None or not 0 <= int(selected) < n else int(selected)

        # A diverging simulation must not hang or crash the drawing: robots with non-finite state are left out.
        finite = np.isfinite(poses).all(axis=1) & np.isfinite(radii)
        if not finite.all():
            keep = np.cumsum(finite) - 1  # old row -> new row
            if edges is not None:
                edges = keep[edges[finite[edges].all(axis=1)]]
            selected = int(keep[selected]) if selected is not None and finite[selected] else None
            poses, radii, ids = poses[finite], radii[finite], ids[finite]
            leader_mask = None if leader_mask is None else leader_mask[finite]
            if points is not None and len(points) == len(finite):
                points = np.asarray(points)[finite]

        surf.blit(self._background, (0, 0))
        legend: list[str] = []
        # pygame's line rasteriser stalls on coordinates beyond ~1e6 px; nothing that far is visible anyway.
        raw = self.world_to_pixel(poses[:, :2])
        true_px = radii * self.scale
        rpx = np.maximum(true_px, self.min_robot_px)
        reach = rpx + 8.0  # rings around the disc
        on_screen = ((raw[:, 0] + reach > 0) & (raw[:, 0] - reach < self.width)
                     & (raw[:, 1] + reach > 0) & (raw[:, 1] - reach < self.height))
        pix = np.clip(raw, -_PIXEL_LIMIT, _PIXEL_LIMIT)
        rpx = np.minimum(rpx, _PIXEL_LIMIT)

        if self.trails and self.trail_seconds > 0:
            slots = self._update_trails(time, ids, pix)
            self._draw_trails(surf, time, ids, slots, pix)
            if n and self._trail_count > 1:
                legend.append("trail")

        if edges is not None:
            self._draw_edges(surf, pix, rpx, edges, directed)
            legend.append("directed edge" if directed else "edge")

        if reference is not None:
            if self._draw_reference(surf, np.asarray(reference, dtype=float), reference_now):
                legend.append("reference")

        if on_screen.all():
            self._draw_robots(surf, pix, rpx, true_px, poses[:, 2], ids, leader_mask)
        else:
            self._draw_robots(surf, pix[on_screen], rpx[on_screen], true_px[on_screen], poses[on_screen, 2],
                              ids[on_screen], None if leader_mask is None else leader_mask[on_screen])
        small = true_px[on_screen] < self.min_robot_px
        if (~small).any():
            legend.append("robot")
        if small.any():
            legend.append("tiny")
        if leader_mask is not None and leader_mask[on_screen].any():
            legend.append("leader")
        if self._labels_on(n):
            self._draw_labels(surf, pix[on_screen], rpx[on_screen], ids[on_screen])
            legend.append("labelled")

        if selected is not None and on_screen[selected]:
            ring = max(2, round(0.0035 * min(self.width, self.height)))
            pygame.draw.circle(surf, SELECTED_RING, pix[selected].tolist(), rpx[selected] + 3 + 2 * ring, ring)
            legend.append("selected")
        if points is not None:
            self._draw_points(surf, np.asarray(points, dtype=float).reshape(-1, 2), ids)
            legend.append("points")
        if target is not None:
            point = np.asarray(target, dtype=float).reshape(2)
            if np.isfinite(point).all():
                # on top of everything in the arena: the cluster never hides it, nor its label a robot
                keep = np.flatnonzero(on_screen)
                self._draw_target(surf, point, self._robot_rects(pix[keep], rpx[keep], ids[keep],
                                                                 labels=self._labels_on(n)))
                legend.append("target")

        self._draw_text(surf, time, metrics, lines)
        self._draw_legend(surf, tuple(legend))
        return surf

    def _labels_on(self, n: int) -> bool:
        """Whether robot numbers are drawn for `n` robots."""
        return n > 0 and (n <= LABELS_AUTO_MAX if self.labels is None else bool(self.labels))

    def frame(
        self,
        poses: np.ndarray,
        radii: np.ndarray,
        *,
        time: float,
        ids: np.ndarray | None = None,
        leader_mask: np.ndarray | None = None,
        edges: np.ndarray | None = None,
        directed: bool = False,
        lines: Sequence[str] = (),
        selected: int | None = None,
        target: Sequence[float] | None = None,
        points: np.ndarray | None = None,
        surface: pygame.Surface | None = None,
        metrics: Sequence[Slot] = (),
        reference: np.ndarray | None = None,
        reference_now: int | None = None,
    ) -> np.ndarray:
        """Draw one state and return it as a fresh (height, width, 3) uint8 row-major RGB array."""
        surf = self.draw(poses, radii, time=time, ids=ids, leader_mask=leader_mask, edges=edges,
                         directed=directed, lines=lines, selected=selected, target=target, points=points,
                         surface=surface, metrics=metrics, reference=reference, reference_now=reference_now)
        return surface_to_array(surf)

    # ------------------------------------------------------------------ pieces

    def _draw_edges(self, surf: pygame.Surface, pix: np.ndarray, rpx: np.ndarray, edges: np.ndarray,
                    directed: bool) -> None:
        """Thin grey sender-receiver lines, with an arrowhead at the receiver's rim when directed."""
        edges = edges[edges[:, 0] != edges[:, 1]]
        if len(edges) == 0:
            return
        src, dst = pix[edges[:, 0]], pix[edges[:, 1]]
        d = dst - src
        dist = np.hypot(d[:, 0], d[:, 1])
        smooth = float(dist.sum()) <= _AA_MAX_EDGE_PX
        line = pygame.draw.aaline if smooth else pygame.draw.line
        for x0, y0, x1, y1 in np.concatenate([src, dst], axis=1).tolist():
            line(surf, EDGE, (x0, y0), (x1, y1))
        if not directed or len(edges) > _ARROW_MAX_EDGES:
            return
        size = max(5.0, 0.011 * min(self.width, self.height))  # arrow length, px
        r_dst = rpx[edges[:, 1]]
        keep = dist > rpx[edges[:, 0]] + r_dst + size
        if not keep.any():
            return
        u = d[keep] / dist[keep, None]
        normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
        tip = dst[keep] - u * (r_dst[keep, None] + 1.5)
        base = tip - u * size
        tri = np.stack([tip, base + normal * (0.42 * size), base - normal * (0.42 * size)], axis=1)
        for t in tri.tolist():
            pygame.draw.polygon(surf, ARROW, t)
            if smooth:
                pygame.draw.aalines(surf, ARROW, True, t)

    def _draw_robots(self, surf: pygame.Surface, pix: np.ndarray, rpx: np.ndarray, true_px: np.ndarray,
                     heading: np.ndarray, ids: np.ndarray, leader_mask: np.ndarray | None) -> None:
        """Filled discs with a dark outline and a centre-to-rim heading line; leaders get a dark outer ring.

        A robot smaller than `min_robot_px` is drawn as a pale disc of that size with its true-size body as a
        dark dot inside, so 5 mm robots stay visible without pretending to be larger than they are.
        """
        n = len(pix)
        if n == 0:
            return
        tip = pix + rpx[:, None] * np.stack([np.cos(heading), -np.sin(heading)], axis=1)
        centres, tips, radii, true_r = pix.tolist(), tip.tolist(), rpx.tolist(), true_px.tolist()
        pal = (ids % len(IDENTITY_COLORS)).tolist()
        leaders = np.zeros(n, dtype=bool) if leader_mask is None else leader_mask
        lead = leaders.tolist()
        fills, outlines, markers = self._fill_colors, self._outline_colors, self._marker_colors
        circle, aacircle, aaline, line = pygame.draw.circle, pygame.draw.aacircle, pygame.draw.aaline, pygame.draw.line
        smooth = n <= _AA_MAX_ROBOTS
        heading_w = 2 if smooth else 1
        tiny = self.min_robot_px
        for i in range(n):
            c, r, k = centres[i], radii[i], pal[i]
            if true_r[i] < tiny:
                # enlarged marker in the robot's colour, the true body as a dot in its outline colour
                (aacircle if smooth else circle)(surf, markers[k] if not lead[i] else LEADER_RING, c, r)
                circle(surf, outlines[k], c, r, 1)
                circle(surf, outlines[k] if not lead[i] else ARENA, c, max(true_r[i], 1.0))
                continue
            outline = LEADER_RING if lead[i] else outlines[k]
            ow = min(4, max(1, round(r * 0.16))) if lead[i] else min(3, max(1, round(r * 0.09)))
            if smooth:
                aacircle(surf, fills[k], c, r)
                aacircle(surf, outline, c, r, ow)
                aaline(surf, outline, c, tips[i], heading_w)
            else:
                circle(surf, fills[k], c, r)
                circle(surf, outline, c, r, ow)
                line(surf, outline, c, tips[i], heading_w)
        if leaders.any():
            ring = max(2, round(0.003 * min(self.width, self.height)))
            for i in np.flatnonzero(leaders).tolist():
                r = radii[i] + 2 + ring
                (aacircle if smooth else circle)(surf, LEADER_RING, centres[i], r, ring)

    def _draw_points(self, surf: pygame.Surface, points: np.ndarray, ids: np.ndarray) -> None:
        """Dots in each robot's colour with a dark rim at world points (the points the law drives)."""
        keep = np.isfinite(points).all(axis=1)
        if len(points) != len(ids) or not keep.any():
            return
        pix = np.clip(self.world_to_pixel(points[keep]), -_PIXEL_LIMIT, _PIXEL_LIMIT)
        r = max(2.0, 0.0045 * min(self.width, self.height))
        colours = self._fill_colors
        for centre, robot in zip(pix.tolist(), ids[keep].tolist(), strict=True):
            pygame.draw.circle(surf, TEXT, centre, r + 1)
            pygame.draw.circle(surf, colours[robot % len(colours)], centre, r)

    def label_rect(self, xy: Sequence[float], radius: float, robot_id: int) -> pygame.Rect:
        """Where robot `robot_id`'s number goes for a robot at world point `xy` (m) of `radius` (m): upper right."""
        centre = self.world_to_pixel(np.asarray(xy, dtype=float).reshape(2))
        r = max(radius * self.scale, self.min_robot_px)
        return self._label_rect_px(float(centre[0]), float(centre[1]), r, str(int(robot_id)))

    def _label_rect_px(self, cx: float, cy: float, r: float, text: str) -> pygame.Rect:
        w, h = self._label_font.size(text)
        offset = 0.72 * r + 2  # just outside the disc, towards the upper right
        rect = pygame.Rect(0, 0, w + 2, h)
        rect.bottomleft = (round(cx + offset), round(cy - offset + 0.25 * h))
        return rect

    def _draw_labels(self, surf: pygame.Surface, pix: np.ndarray, rpx: np.ndarray, ids: np.ndarray) -> None:
        """Each robot's number beside it, dark on a light halo so it reads over edges, trails and other robots."""
        font = self._label_font
        for (cx, cy), r, i in zip(pix.tolist(), rpx.tolist(), ids.tolist(), strict=True):
            text = str(i)
            rect = self._label_rect_px(cx, cy, r, text)
            halo = self._text(text, font, ARENA)
            for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                surf.blit(halo, (rect.x + 1 + dx, rect.y + dy))
            surf.blit(self._text(text, font, TEXT), (rect.x + 1, rect.y))

    def _draw_reference(self, surf: pygame.Surface, reference: np.ndarray, now: int | None) -> bool:
        """The leader's reference path: behind `now` solid and light, ahead dashed and dark, a dot at `now`."""
        if reference.ndim != 2 or reference.shape[1] != 2 or len(reference) < 2:
            return False
        pts = np.clip(self.world_to_pixel(reference), -_PIXEL_LIMIT, _PIXEL_LIMIT)
        keep = np.isfinite(pts).all(axis=1)
        if not keep.all():
            return False
        now = len(pts) - 1 if now is None else min(max(int(now), 0), len(pts) - 1)
        width = max(2, round(0.0028 * min(self.width, self.height)))
        if now >= 1:
            pygame.draw.lines(surf, _mix(REFERENCE, ARENA, 0.5), False, pts[: now + 1].tolist(), width)
        if now < len(pts) - 1:
            _dashed(surf, REFERENCE, pts[now:], dash=3.0 * width + 4, gap=2.0 * width + 3, width=width)
        pygame.draw.circle(surf, REFERENCE, pts[now].tolist(), width + 2)
        return True

    def _robot_rects(self, pix: np.ndarray, rpx: np.ndarray, ids: np.ndarray, *, labels: bool) -> list[pygame.Rect]:
        """The screen boxes of the robots' discs (and of their numbers, when drawn): what a label must not cover."""
        rects = []
        for (cx, cy), r, i in zip(pix.tolist(), rpx.tolist(), ids.tolist(), strict=True):
            rects.append(pygame.Rect(round(cx - r), round(cy - r), round(2 * r) + 1, round(2 * r) + 1))
            if labels:
                rects.append(self._label_rect_px(cx, cy, r, str(i)))
        return rects

    def _target_marks(self, target: np.ndarray) -> tuple[tuple[float, float], float, str]:
        """The predicted point's cross: its centre (px), its half-size (px) and its label's text."""
        point = np.asarray(target, dtype=float)
        cx, cy = np.clip(self.world_to_pixel(point), -_PIXEL_LIMIT, _PIXEL_LIMIT).tolist()
        return (cx, cy), max(5.0, 0.011 * min(self.width, self.height)), f"({point[0]:.2f}, {point[1]:.2f}) m"

    def target_label_rect(self, target: np.ndarray, avoid: Sequence[pygame.Rect]) -> pygame.Rect:
        """Where the predicted point's coordinates go: the nearest place below, above, right or left of the
        cross (stepping outwards, inside the arena) that covers none of the `avoid` boxes (robots and their
        numbers); failing that, the nearest place that covers the fewest of them."""
        (cx, cy), s, label = self._target_marks(target)
        w, h = self._label_font.size(label)
        box = pygame.Rect(0, 0, w + 4, h)
        arena = self.arena_rect
        reach = max(arena.width, arena.height)
        step = max(h // 2, 4)
        gap = round(s) + 3
        places = []  # nearest first
        for k in range(reach // step + 1):
            for side in ("below", "above", "right", "left"):
                rect = box.copy()
                if side == "below":
                    rect.midtop = (round(cx), round(cy) + gap + k * step)
                elif side == "above":
                    rect.midbottom = (round(cx), round(cy) - gap - k * step)
                elif side == "right":
                    rect.midleft = (round(cx) + gap + k * step, round(cy))
                else:
                    rect.midright = (round(cx) - gap - k * step, round(cy))
                if arena.contains(rect):
                    if rect.collidelist(avoid) == -1:
                        return rect
                    places.append(rect)
        if places:  # everywhere covers something: the first of those covering the fewest
            return min(places, key=lambda rect: len(rect.collidelistall(avoid)))
        box.midtop = (round(cx), round(cy) + gap)
        return box.clamp(arena)

    def _draw_target(self, surf: pygame.Surface, target: np.ndarray, avoid: Sequence[pygame.Rect] = ()) -> None:
        """An x-shaped cross at the predicted meeting point, its coordinates in metres nearby, clear of the
        robots and their numbers (a thin line joins a label pushed away from the cross)."""
        (cx, cy), s, label = self._target_marks(target)
        w = max(2, round(s / 3))
        rect = self.target_label_rect(target, avoid)
        end = (min(max(cx, rect.left), rect.right), min(max(cy, rect.top), rect.bottom))
        if math.hypot(end[0] - cx, end[1] - cy) > s + 6:  # pushed out past its first place: a line back
            pygame.draw.line(surf, TARGET, (cx, cy), end, 1)
        for dx, dy in ((s, s), (s, -s)):
            pygame.draw.line(surf, ARENA, (cx - dx, cy - dy), (cx + dx, cy + dy), w + 3)
        for dx, dy in ((s, s), (s, -s)):
            pygame.draw.line(surf, TARGET, (cx - dx, cy - dy), (cx + dx, cy + dy), w)
        text = self._text(label, self._label_font, TARGET)
        back = pygame.Surface(rect.size, pygame.SRCALPHA)
        back.fill((*ARENA, 225))
        surf.blit(back, rect.topleft)
        surf.blit(text, text.get_rect(center=rect.center))

    def _text(self, text: str, font: pygame.font.Font, color: Color) -> pygame.Surface:
        """Rendered text, cached (metrics repeat often, e.g. when paused)."""
        key = f"{id(font)}|{color}|{text}"
        img = self._text_cache.get(key)
        if img is None:
            if len(self._text_cache) > 1024:
                self._text_cache.clear()
            img = self._text_cache[key] = font.render(text, True, color)
        return img

    def _slot_layout(self, slots: Sequence[Slot]) -> tuple[pygame.font.Font, list[tuple[int, int, int]]]:
        """Font and (label x, value right edge, value width) per slot, fixed for a given set of labels.

        Computed once per sequence of (label, chars); the font shrinks (once) until every slot fits the width.
        """
        key = tuple((sl.label, max(sl.chars, 1)) for sl in slots)
        cached = self._slot_layouts.get(key)
        if cached is not None:
            return cached
        size = self._info_font.get_height()
        font = self._info_font
        available = self.width - 2 * self._margin
        while True:
            cell = font.size("0")[0]
            gap = 2 * cell
            x, places = self._margin, []
            for label, chars in key:
                label_w = font.size(label + " ")[0] if label else 0
                value_w = chars * cell
                places.append((x, x + label_w + value_w, value_w))
                x += label_w + value_w + gap
            if x - gap <= available or size <= 8:
                break
            size -= 1
            font = _font(size, mono=True)
        self._slot_layouts[key] = (font, places)
        return font, places

    def _draw_text(self, surf: pygame.Surface, time: float, metrics: Sequence[Slot], lines: Sequence[str]) -> None:
        """The clock and each metric in its fixed slot (values right-aligned, tabular digits), then free lines.

        A slot whose value outgrows its reserved characters widens for good (its label set is re-laid once).
        """
        slots = []
        for sl in (Slot("t", f"{time:.2f} s", 9), *metrics):
            # a value longer than its slot widens that slot for the rest of the run, rather than overprint
            chars = max(sl.chars, len(sl.value), self._slot_widest.get(sl.label, 0))
            self._slot_widest[sl.label] = chars
            slots.append(sl._replace(chars=chars))
        font, places = self._slot_layout(slots)
        y = self._pad + self._title_h
        baseline_box = self._info_h
        for sl, (x, right, _) in zip(slots, places, strict=True):
            if sl.label:
                img = self._text(sl.label, font, TEXT_DIM)
                surf.blit(img, (x, y + (baseline_box - img.get_height()) // 2))
            img = self._text(sl.value, font, TEXT)
            surf.blit(img, (right - img.get_width(), y + (baseline_box - img.get_height()) // 2))
        x = (places[-1][1] + 2 * font.size("0")[0]) if places else self._margin
        for text in (str(t) for t in lines if str(t)):
            img = self._text(text, font, TEXT_DIM)
            if x + img.get_width() > self.width - self._margin:
                break  # the band never wraps onto the arena
            surf.blit(img, (x, y + (baseline_box - img.get_height()) // 2))
            x += img.get_width() + 2 * font.size("0")[0]

    _LEGEND_TEXT = {
        "robot": "robot (heading)",
        "tiny": "small robot, enlarged (dot: true size)",
        "leader": "leader",
        "selected": "selected",
        "trail": "trail",
        "edge": "sensing edge",
        "directed edge": "edge (arrow: who senses)",
        "reference": "leader reference (ahead dashed)",
        "points": "driven point (look-ahead)",
        "target": "predicted meeting point",
    }

    _LEGEND_SHORT = {
        "robot": "robot",
        "tiny": "enlarged (dot: true size)",
        "leader": "leader",
        "selected": "selected",
        "trail": "trail",
        "edge": "edge",
        "directed edge": "edge (arrow: senses)",
        "reference": "reference (ahead dashed)",
        "points": "driven point",
        "target": "predicted point",
    }

    def _draw_legend(self, surf: pygame.Surface, items: tuple[str, ...]) -> None:
        """A one-row key to every mark on this frame, in the footer under the arena's left half."""
        if not items:
            self.legend_shown = ()
            return
        cached = self._legend_cache.get(items)
        if cached is None:
            cached = self._legend_cache[items] = self._build_legend(items)
        img, self.legend_shown = cached
        # under the arena's left edge when it fits there, else moved left as far as the page margin
        x = min(self.arena_rect.left, max(self._margin, self._legend_right - img.get_width()))
        if img.get_height() > self._small_h:
            x = self._margin  # two rows: laid out from the page margin (the first row stops before the scale bar)
        surf.blit(img, (x, self._footer_y))

    def _build_legend(self, items: tuple[str, ...]) -> tuple[pygame.Surface, tuple[str, ...]]:
        """The legend for `items` as a transparent surface and the marks it names.

        Full words on one row where they fit, else short words, on as many rows as were reserved (the first row
        stops before the scale bar, a second may run under it), the font shrinking down to 8 px before anything
        is left out.
        """
        order = [k for k in self._LEGEND_TEXT if k in items]
        first_row = max(1, self._legend_right - self._margin)
        full_row = max(1, self.arena_rect.right - self._margin)
        limits = [first_row] + [full_row] * (self._legend_rows - 1)
        small = self._small_font.get_height()
        attempts = [(self._LEGEND_TEXT, small, limits[:1]), (self._LEGEND_SHORT, small, limits[:1])]
        attempts += [(self._LEGEND_SHORT, k, limits) for k in range(small, 7, -1)]
        for table, size, rows in attempts:
            words = dict(table)
            if "labelled" in items:
                words["robot"] = "robot (number, heading)" if table is self._LEGEND_TEXT else "robot (no., heading)"
            font = self._small_font if size == small else _font(size)
            icon = min(self._small_h, font.get_linesize() + 2)
            gap = 2 * self._pad
            texts = [font.render(words[key], True, TEXT_DIM) for key in order]
            places, row, x = [], 0, 0
            for text in texts:
                width = icon + 4 + text.get_width()
                if x and x + width > rows[row]:
                    row, x = row + 1, 0
                if row >= len(rows) or width > rows[row]:
                    break
                places.append((x, row))
                x += width + gap
            if len(places) == len(texts):
                break
        height = self._small_h * len(rows)
        out = pygame.Surface((max(limits), height), pygame.SRCALPHA)
        shown = []
        right = 1
        for key, text, (x, row) in zip(order, texts, places, strict=False):  # places may stop short
            y = row * self._small_h
            self._legend_icon(out, key, pygame.Rect(x, y + (self._small_h - icon) // 2, icon, icon))
            out.blit(text, (x + icon + 4, y + (self._small_h - text.get_height()) // 2))
            right = max(right, x + icon + 4 + text.get_width())
            shown.append(key)
        return out.subsurface((0, 0, right, height)).copy(), tuple(shown)

    def _legend_icon(self, surf: pygame.Surface, key: str, box: pygame.Rect) -> None:
        """The mark `key` drawn as it appears in the arena, in a `box`."""
        c = box.center
        r = max(3, box.height // 2 - 2)
        color = IDENTITY_COLORS[0]
        if key == "robot":
            pygame.draw.circle(surf, color, c, r)
            pygame.draw.circle(surf, self._outline_colors[0], c, r, 1)
            pygame.draw.line(surf, self._outline_colors[0], c, (c[0] + r, c[1]), 2)
        elif key == "tiny":
            pygame.draw.circle(surf, self._marker_colors[0], c, r)
            pygame.draw.circle(surf, self._outline_colors[0], c, r, 1)
            pygame.draw.circle(surf, self._outline_colors[0], c, max(1, r // 3))
        elif key == "leader":
            pygame.draw.circle(surf, color, c, r - 2)
            pygame.draw.circle(surf, LEADER_RING, c, r, 2)
        elif key == "selected":
            pygame.draw.circle(surf, SELECTED_RING, c, r, 2)
        elif key == "trail":
            pygame.draw.line(surf, self._band_colors[2][0][0], (box.left, c[1] + 2), (c[0], c[1] + 2), 2)
            pygame.draw.line(surf, self._band_colors[2][0][1], (c[0], c[1] + 2), (box.right, c[1] - 2), 2)
        elif key in ("edge", "directed edge"):
            pygame.draw.line(surf, EDGE, (box.left, c[1]), (box.right - 1, c[1]))
            if key == "directed edge":
                pygame.draw.polygon(surf, ARROW, [(box.right - 1, c[1]), (box.right - 6, c[1] - 3),
                                                  (box.right - 6, c[1] + 3)])
        elif key == "reference":
            _dashed(surf, REFERENCE, np.array([[box.left, c[1]], [box.right, c[1]]], dtype=float), dash=5, gap=3,
                    width=2)
        elif key == "points":
            dot = max(2, r // 2)
            pygame.draw.circle(surf, TEXT, c, dot + 1)
            pygame.draw.circle(surf, color, c, dot)
        elif key == "target":
            s = r - 1
            for dx, dy in ((s, s), (s, -s)):
                pygame.draw.line(surf, TARGET, (c[0] - dx, c[1] - dy), (c[0] + dx, c[1] + dy), 2)


def _dashed(surf: pygame.Surface, color: Color, pts: np.ndarray, *, dash: float, gap: float, width: int) -> None:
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
    for a, b, s0, s1 in zip(xy[:k].tolist(), xy[k:].tolist(), starts.tolist(), ends.tolist(),
                              strict=True):
        # a dash that bends through a vertex follows it
        inner = pts[(cumulative > s0) & (cumulative < s1)].tolist()
        pygame.draw.lines(surf, color, False, [a, *inner, b], width)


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
