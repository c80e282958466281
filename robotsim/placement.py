"""World generation: the start positions of a `[[robots]]` group (line, circle, grid, seeded random) and the
checks that every robot starts inside the arena and clear of the others and of the obstacles.

The functions take plain numbers and arrays (robotsim.config reads the tables) and raise `PlacementError`
with the key that caused the problem, which config words as ``FILE: key.path: message``. Random placement
draws from the generator it is given (config passes the world's placement stream), so it is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .world import ArenaSpec

__all__ = ["PlacementError", "line_positions", "circle_positions", "grid_positions", "random_positions",
           "random_non_overlapping", "check_inside", "check_no_overlap", "RANDOM_GAP", "ALL_PAIRS_UP_TO"]

RANDOM_GAP = 1e-3  # m, the least gap between randomly placed robots (never in exact contact)
ALL_PAIRS_UP_TO = 200  # robots: up to this, overlaps are checked over all pairs (no KD-tree, so no scipy import)
Point = tuple[float, float]


class PlacementError(ValueError):
    """A placement that cannot be made; `key` is the key to blame (relative to the placement table for the
    generators, a whole key path for the checks), the text says why."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


def _g(value: float) -> str:
    return f"{value:g}"


def line_positions(count: int, start: Sequence[float], end: Sequence[float]) -> list[Point]:
    """`count` points evenly from `start` to `end` (both included; one robot sits at the middle)."""
    a, b = np.array(start, dtype=float), np.array(end, dtype=float)
    fractions = np.linspace(0.0, 1.0, count) if count > 1 else np.array([0.5])
    return [(float(p[0]), float(p[1])) for p in (a + f * (b - a) for f in fractions)]


def circle_positions(count: int, center: Sequence[float], radius: float) -> list[Point]:
    """`count` points evenly around a circle of `radius` m, the first on the +x side of `center`."""
    c = np.array(center, dtype=float)
    angles = 2 * math.pi * np.arange(count) / count
    return [(float(c[0] + radius * math.cos(a)), float(c[1] + radius * math.sin(a))) for a in angles]


def grid_positions(count: int, origin: Sequence[float], spacing: float, columns: int) -> list[Point]:
    """`count` points row by row from `origin`, `columns` to a row, `spacing` m apart."""
    o = np.array(origin, dtype=float)
    return [(float(o[0] + spacing * (k % columns)), float(o[1] + spacing * (k // columns))) for k in range(count)]


def random_positions(count: int, radius: float, region: Sequence[float], gap: float, arena: ArenaSpec,
                     rng: np.random.Generator, existing: Sequence[Point],
                     existing_radii: Sequence[float]) -> list[Point]:
    """`count` seeded random centres in `region` [x0, y0, x1, y1], `gap` m clear of each other and of the
    `existing` robots, gap / 2 clear of the walls (when there are walls) and of the obstacles."""
    x0, y0, x1, y1 = region
    if not (x1 > x0 and y1 > y0):
        raise PlacementError("region", f"must be [x0, y0, x1, y1] with x1 > x0 and y1 > y0, got {list(region)}")
    wall_gap = gap / 2 if arena.walls else 0.0
    lo = np.array([max(x0, radius + wall_gap), max(y0, radius + wall_gap)])
    hi = np.array([min(x1, arena.width - radius - wall_gap), min(y1, arena.height - radius - wall_gap)])
    if np.any(hi < lo):
        raise PlacementError("region", f"leaves no room for a robot of radius {_g(radius)} m (and gap "
                                       f"{_g(gap)} m) inside the arena")
    return random_non_overlapping(count, radius, lo, hi, rng, existing, existing_radii, gap, arena.obstacles)


def random_non_overlapping(count: int, radius: float, lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator,
                           existing: Sequence[Point], existing_radii: Sequence[float], gap: float = RANDOM_GAP,
                           obstacles: tuple[tuple[float, float, float], ...] = ()) -> list[Point]:
    """Seeded random sequential placement of discs with centres in the box [lo, hi], at least `gap` (m) from
    each other and from earlier robots (and gap / 2 from obstacles)."""
    area = float(np.prod(hi - lo + 2 * radius))
    if count * math.pi * (radius + gap / 2) ** 2 > 0.5 * area:
        raise PlacementError("region", f"too small for {count} robots of radius {_g(radius)} m with gap "
                                       f"{_g(gap)} m (they would cover over half of it)")
    placed = np.empty((count, 2))
    others = np.array(existing, dtype=float).reshape(-1, 2)
    other_radii = np.array(existing_radii, dtype=float)
    blocks = np.array(obstacles, dtype=float).reshape(-1, 3)
    max_other = float(other_radii.max()) if other_radii.size else 0.0
    tree = None
    if len(others):  # (scipy only when there are earlier robots to avoid: validation stays light)
        from scipy.spatial import cKDTree

        tree = cKDTree(others)
    # A uniform grid of cell size 2 * radius + gap for the new robots: a candidate checks the 3 x 3 cells around it.
    cell = 2 * radius + gap
    grid: dict[tuple[int, int], list[int]] = {}
    n = 0
    attempts = 0
    limit = 200 * count + 1000
    while n < count:
        attempts += 1
        if attempts > limit:
            raise PlacementError("region", f"could not place {count} non-overlapping robots of radius "
                                           f"{_g(radius)} m; enlarge the region or use fewer robots")
        batch = rng.uniform(lo, hi, size=(min(256, 2 * (count - n) + 8), 2))
        if len(blocks):  # clear of every obstacle by half the gap, as the filter keeps them
            reach = np.hypot(batch[:, None, 0] - blocks[None, :, 0], batch[:, None, 1] - blocks[None, :, 1])
            batch = batch[np.all(reach >= blocks[None, :, 2] + radius + gap / 2, axis=1)]
        for point in batch:
            if tree is not None:
                hits = tree.query_ball_point(point, radius + max_other + gap)
                if any(np.hypot(*(others[h] - point)) < radius + other_radii[h] + gap for h in hits):
                    continue
            cx, cy = int(point[0] // cell), int(point[1] // cell)
            if _clashes(point, placed, grid, cx, cy, 2 * radius + gap):
                continue
            placed[n] = point
            grid.setdefault((cx, cy), []).append(n)
            n += 1
            if n == count:
                break
    return [(float(p[0]), float(p[1])) for p in placed]


def _clashes(point: np.ndarray, placed: np.ndarray, grid: dict[tuple[int, int], list[int]], cx: int, cy: int,
             reach: float) -> bool:
    """Whether a robot already in one of the 3 x 3 cells around (cx, cy) is closer than `reach` to `point`."""
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for idx in grid.get((cx + dx, cy + dy), ()):
                if np.hypot(*(placed[idx] - point)) < reach:
                    return True
    return False


def check_inside(keypaths: Sequence[str], pos: np.ndarray, radius: np.ndarray, arena: ArenaSpec) -> None:
    """Every disc (centre `pos`, `radius`) lies inside the arena; else PlacementError at the robot's key path."""
    outside = ((pos[:, 0] - radius < 0) | (pos[:, 0] + radius > arena.width)
               | (pos[:, 1] - radius < 0) | (pos[:, 1] + radius > arena.height))
    if np.any(outside):
        i = int(np.argmax(outside))
        raise PlacementError(keypaths[i], f"robot {i} at ({_g(pos[i, 0])}, {_g(pos[i, 1])}) with radius "
                                          f"{_g(radius[i])} m is not inside the arena {_g(arena.width)} x "
                                          f"{_g(arena.height)} m")


def check_no_overlap(keypaths: Sequence[str], pos: np.ndarray, radius: np.ndarray, arena: ArenaSpec) -> None:
    """No two discs overlap and none overlaps an obstacle; else PlacementError at the later robot's key path."""
    if len(pos) > 1:
        if len(pos) <= ALL_PAIRS_UP_TO:
            i, j = np.triu_indices(len(pos), k=1)
            near = np.hypot(*(pos[i] - pos[j]).T) <= 2 * float(radius.max())
            pairs = np.stack((i[near], j[near]), axis=1)
        else:
            from scipy.spatial import cKDTree

            pairs = cKDTree(pos).query_pairs(2 * float(radius.max()), output_type="ndarray")
        if len(pairs):
            a, b = pairs[:, 0], pairs[:, 1]
            gaps = np.linalg.norm(pos[a] - pos[b], axis=1) - radius[a] - radius[b]
            bad = np.flatnonzero(gaps < 0)
            if bad.size:
                one, other = sorted(int(v) for v in pairs[bad[0]])
                raise PlacementError(keypaths[other], f"robots {one} and {other} overlap (centres "
                                                      f"{np.hypot(*(pos[one] - pos[other])):.3g} m apart, radii "
                                                      f"{_g(radius[one])} + {_g(radius[other])} m)")
    for k, (cx, cy, r) in enumerate(arena.obstacles):
        gaps = np.hypot(pos[:, 0] - cx, pos[:, 1] - cy) - radius - r
        if np.any(gaps < 0):
            robot = int(np.argmax(gaps < 0))
            raise PlacementError(keypaths[robot], f"robot {robot} overlaps obstacles[{k}]")
