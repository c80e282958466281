"""Off-screen pygame-ce drawing of the arena, robots, graph and trails; `frame()` gives (H, W, 3) uint8 RGB.

One renderer serves both the MP4 writer and the interactive sandbox (which passes its window surface).
World coordinates are metres with y up; pixels have y down. Nothing here needs a display.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence

# Drawing here needs no display at all (off-screen Surfaces and fonts only). The video driver is forced to
# "dummy" only where there is no display to find, so the sandbox, which imports this module, still gets a window.
if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")  # robotsim plays no sound
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np
import pygame

__all__ = ["Renderer", "robot_color", "PALETTE", "scale_bar_length", "surface_to_array", "TEXT", "TEXT_DIM",
           "SELECTED_RING"]

from .palette import PALETTE, Color, robot_color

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

_TRAIL_SAMPLES = 48           # trail samples kept per trail_seconds
_AA_MAX_ROBOTS = 300          # anti-alias robots up to this many (aacircle costs ~10-20 us each)
_AA_MAX_EDGE_PX = 15000       # anti-alias edges while their total length stays below this (aaline ~0.1 us/px)
_ARROW_MAX_EDGES = 5000       # beyond this, arrowheads are unreadable clutter anyway
_PIXEL_LIMIT = 1.0e5          # px; coordinates are clamped to +-this before reaching pygame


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
    ) -> None:
        """Fit the arena [0, arena_width] x [0, arena_height] metres into a width x height pixel surface."""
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

        if not pygame.font.get_init():
            pygame.font.init()
        short = min(self.width, self.height)
        self._title_font = pygame.font.Font(None, max(16, round(0.044 * short)))
        self._info_font = pygame.font.Font(None, max(14, round(0.034 * short)))
        self._small_font = pygame.font.Font(None, max(13, round(0.030 * short)))
        self._text_cache: dict[str, pygame.Surface] = {}

        # Layout: a text band on top, the arena fitted (aspect kept, centred) in the rest, with a margin.
        self._margin = max(6, round(0.028 * short))
        self._pad = max(4, round(0.014 * short))
        self._title_h = self._title_font.get_linesize() if self.title else 0
        self._info_h = self._info_font.get_linesize()
        self._band = self._pad + self._title_h + self._info_h + self._pad
        # Width reserved for the clock so the metrics after it do not jitter as digits change.
        self._time_w = self._info_font.size("t = 88.88 s")[0]
        wall_px = max(2, round(0.004 * short)) if self.walls else 1
        self._wall_px = wall_px
        left, top = self._margin + wall_px, self._band + self._pad + wall_px
        avail_w = self.width - 2 * (self._margin + wall_px)
        avail_h = self.height - top - self._margin - wall_px
        if avail_w <= 4 or avail_h <= 4:
            raise ValueError(f"surface {width} x {height} px leaves no room for the arena")
        self.scale = min(avail_w / self.arena_width, avail_h / self.arena_height)  # px per metre
        self._origin_x = left + 0.5 * (avail_w - self.arena_width * self.scale)
        self._origin_y = top + 0.5 * (avail_h - self.arena_height * self.scale)
        self.arena_rect = pygame.Rect(
            round(self._origin_x), round(self._origin_y),
            round(self.arena_width * self.scale), round(self.arena_height * self.scale),
        )

        self._surface = pygame.Surface((self.width, self.height))
        self._background = self._build_background()

        # Trail ring buffer shared by all robots: rows are sample times, columns are id slots, pixel coords.
        self._trail_capacity = _TRAIL_SAMPLES + 2
        self._trail_dt = self.trail_seconds / _TRAIL_SAMPLES
        base = np.array(PALETTE, dtype=float)
        self._fill_colors = [tuple(int(v) for v in c) for c in PALETTE]
        self._outline_colors = [tuple(int(v) for v in c * 0.55) for c in base]
        self._band_colors = {
            bands: [[_mix(c, ARENA, 0.12 + 0.5 * (k + 1) / bands) for k in range(bands)] for c in PALETTE]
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

    def _build_background(self) -> pygame.Surface:
        """Page, arena floor, grid, obstacles, walls and scale bar: everything that never moves."""
        bg = pygame.Surface((self.width, self.height))
        bg.fill(PAGE)
        rect = self.arena_rect
        bg.fill(ARENA, rect)

        step = scale_bar_length(self.arena_width)
        if step * self.scale >= 12:  # a denser grid is noise
            for k in range(1, int(self.arena_width / step + 1e-9) + 1):
                x = round(self._origin_x + k * step * self.scale)
                if rect.left < x < rect.right - 1:
                    pygame.draw.line(bg, GRID, (x, rect.top), (x, rect.bottom - 1))
            for k in range(1, int(self.arena_height / step + 1e-9) + 1):
                y = round(self._origin_y + (self.arena_height - k * step) * self.scale)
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

        if self.title:
            bg.blit(self._title_font.render(self.title, True, TEXT), (self._margin, self._pad))
        self._draw_scale_bar(bg, step)
        return bg

    def _clear_outside_arena(self, bg: pygame.Surface) -> None:
        """Repaint the page around the arena rectangle."""
        r = self.arena_rect
        bg.fill(PAGE, (0, 0, self.width, r.top))
        bg.fill(PAGE, (0, r.bottom, self.width, self.height - r.bottom))
        bg.fill(PAGE, (0, r.top, r.left, r.height))
        bg.fill(PAGE, (r.right, r.top, self.width - r.right, r.height))

    def _draw_scale_bar(self, bg: pygame.Surface, step: float) -> None:
        """A `step`-metre bar with end ticks and a label, right-aligned in the text band."""
        length = step * self.scale
        label = self._small_font.render(_format_length(step), True, TEXT_DIM)
        thick = max(2, round(0.004 * min(self.width, self.height)))
        tick = max(4, round(1.6 * thick + 2))
        right = self.arena_rect.right
        left = right - length
        y = self._band - self._pad - tick  # bar sits on the lower part of the band
        pygame.draw.line(bg, TEXT_DIM, (left, y), (right - 1, y), thick)
        pygame.draw.line(bg, TEXT_DIM, (left, y - tick), (left, y + tick), max(1, thick - 1))
        pygame.draw.line(bg, TEXT_DIM, (right - 1, y - tick), (right - 1, y + tick), max(1, thick - 1))
        bg.blit(label, label.get_rect(midbottom=(round((left + right) / 2), y - tick - 1)))
        self._text_right = left - label.get_width() - 2 * self._pad  # info text must stop here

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
        pal = (ids % len(PALETTE)).tolist()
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
    ) -> pygame.Surface:
        """Draw one state: poses (N, 3) x, y, heading; radii (N,) m; edges (E, 2) row indices [sender, receiver];
        points (N, 2) m, what the law drives (e.g. look-ahead points), drawn as dots; target on top of all."""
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
        # pygame's line rasteriser stalls on coordinates beyond ~1e6 px; nothing that far is visible anyway.
        raw = self.world_to_pixel(poses[:, :2])
        rpx = np.maximum(radii * self.scale, 2.0)
        reach = rpx + 8.0  # rings around the disc
        on_screen = ((raw[:, 0] + reach > 0) & (raw[:, 0] - reach < self.width)
                     & (raw[:, 1] + reach > 0) & (raw[:, 1] - reach < self.height))
        pix = np.clip(raw, -_PIXEL_LIMIT, _PIXEL_LIMIT)
        rpx = np.minimum(rpx, _PIXEL_LIMIT)

        if self.trails and self.trail_seconds > 0:
            slots = self._update_trails(time, ids, pix)
            self._draw_trails(surf, time, ids, slots, pix)

        if edges is not None:
            self._draw_edges(surf, pix, rpx, edges, directed)

        if on_screen.all():
            self._draw_robots(surf, pix, rpx, poses[:, 2], ids, leader_mask)
        else:
            self._draw_robots(surf, pix[on_screen], rpx[on_screen], poses[on_screen, 2], ids[on_screen],
                              None if leader_mask is None else leader_mask[on_screen])

        if selected is not None and on_screen[selected]:
            ring = max(2, round(0.0035 * min(self.width, self.height)))
            pygame.draw.circle(surf, SELECTED_RING, pix[selected].tolist(), rpx[selected] + 3 + 2 * ring, ring)
        if points is not None:
            self._draw_points(surf, np.asarray(points, dtype=float).reshape(-1, 2), ids)
        if target is not None:
            point = np.asarray(target, dtype=float).reshape(2)
            if np.isfinite(point).all():
                self._draw_target(surf, point)

        self._draw_text(surf, time, lines)
        return surf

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
    ) -> np.ndarray:
        """Draw one state and return it as a fresh (height, width, 3) uint8 row-major RGB array."""
        surf = self.draw(poses, radii, time=time, ids=ids, leader_mask=leader_mask, edges=edges,
                         directed=directed, lines=lines, selected=selected, target=target, points=points,
                         surface=surface)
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

    def _draw_robots(self, surf: pygame.Surface, pix: np.ndarray, rpx: np.ndarray, heading: np.ndarray,
                     ids: np.ndarray, leader_mask: np.ndarray | None) -> None:
        """Filled discs with a dark outline and a centre-to-rim heading line; leaders get a dark outer ring."""
        n = len(pix)
        if n == 0:
            return
        tip = pix + rpx[:, None] * np.stack([np.cos(heading), -np.sin(heading)], axis=1)
        centres, tips, radii = pix.tolist(), tip.tolist(), rpx.tolist()
        pal = (ids % len(PALETTE)).tolist()
        leaders = np.zeros(n, dtype=bool) if leader_mask is None else leader_mask
        lead = leaders.tolist()
        fills, outlines = self._fill_colors, self._outline_colors
        circle, aacircle, aaline, line = pygame.draw.circle, pygame.draw.aacircle, pygame.draw.aaline, pygame.draw.line
        smooth = n <= _AA_MAX_ROBOTS
        heading_w = 2 if smooth else 1
        for i in range(n):
            c, r, k = centres[i], radii[i], pal[i]
            if r < 3.0:
                circle(surf, fills[k] if not lead[i] else LEADER_RING, c, r)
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

    def _draw_target(self, surf: pygame.Surface, target: np.ndarray) -> None:
        """A small x-shaped cross at a world point (e.g. the predicted consensus point)."""
        cx, cy = np.clip(self.world_to_pixel(target), -_PIXEL_LIMIT, _PIXEL_LIMIT).tolist()
        s = max(4.0, 0.009 * min(self.width, self.height))
        w = max(2, round(s / 3))
        for dx, dy in ((s, s), (s, -s)):
            pygame.draw.line(surf, ARENA, (cx - dx, cy - dy), (cx + dx, cy + dy), w + 2)
        for dx, dy in ((s, s), (s, -s)):
            pygame.draw.line(surf, TARGET, (cx - dx, cy - dy), (cx + dx, cy + dy), w)

    def _text(self, text: str, font: pygame.font.Font, color: Color) -> pygame.Surface:
        """Rendered text, cached (metrics repeat often, e.g. when paused)."""
        key = f"{id(font)}|{color}|{text}"
        img = self._text_cache.get(key)
        if img is None:
            if len(self._text_cache) > 512:
                self._text_cache.clear()
            img = self._text_cache[key] = font.render(text, True, color)
        return img

    def _draw_text(self, surf: pygame.Surface, time: float, lines: Sequence[str]) -> None:
        """Time, then each metrics line, flowing left to right in the band (wrapping over the arena if long)."""
        items = [self._text(f"t = {time:.2f} s", self._info_font, TEXT)]
        items += [self._text(str(s), self._info_font, TEXT_DIM) for s in lines if str(s)]
        gap = 3 * self._pad
        x0 = self._margin
        x, y = x0, self._pad + self._title_h
        limit = self._text_right
        for n, img in enumerate(items):
            w = max(img.get_width(), self._time_w) if n == 0 else img.get_width()
            if x > x0 and x + w > limit:
                x, y = x0, y + self._info_h
                limit = self.width - self._margin
            if y >= self._pad + self._title_h + self._info_h:  # overflow row: keep it legible over the arena
                back = pygame.Surface((w + 2 * self._pad, self._info_h), pygame.SRCALPHA)
                back.fill((*PAGE, 215))
                surf.blit(back, (x - self._pad, y))
            surf.blit(img, (x, y + (self._info_h - img.get_height()) // 2 + 1))
            x += w + gap
            if n == 0:
                gap = 2 * gap // 3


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
