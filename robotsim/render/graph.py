"""The graph layer: sensing edges as thin grey lines, with an arrowhead at the receiver on a directed graph.

An edge that would lie on top of another edge, running through the middle of a robot between (robots in a
row, as at Fig. 9's start), is drawn as an arc bowing out of the row towards the arena's centre, higher the
longer it is, so nested edges read like an arc diagram; an edge that merely crosses a crowd stays straight.
"""

from __future__ import annotations

import numpy as np
import pygame

from .placed import Placed
from .primitives import arc_points
from .style import ARROW, EDGE

__all__ = ["draw_edges", "hidden_edges", "AA_MAX_EDGE_PX", "ARC_MAX_ROBOTS", "ARROW_MAX_EDGES"]

AA_MAX_EDGE_PX = 15000  # anti-alias edges while their total length stays below this (aaline ~0.1 us/px)
ARROW_MAX_EDGES = 5000  # beyond this, arrowheads are unreadable clutter anyway
ARC_MAX_ROBOTS = 100    # edges are checked against robots (E x N distances) up to this many robots
ARC_BULGE = 0.22        # an arc's height as a share of its chord ...
ARC_MAX_HEIGHT = 0.25   # ... and at most this share of the arena's shorter side
ARC_NEAR = 0.35         # a point this many radii or nearer a line lies on it


def hidden_edges(start: np.ndarray, end: np.ndarray, edges: np.ndarray, centres: np.ndarray,
                 radii: np.ndarray) -> np.ndarray:
    """(E,) whether edge k's straight line from start[k] to end[k] would hide the graph's shape: it passes
    through the middle of a robot other than its ends (within ARC_NEAR of that robot's radius of its centre)
    and lies along another edge (both of that edge's ends within the same distance of its line, the two
    overlapping by more than a radius)."""
    d = end - start
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    u = d / length[:, None]
    tol = ARC_NEAR * float(np.median(radii))
    rel = centres[None, :, :] - start[:, None, :]  # (E, N, 2)
    along = (rel * u[:, None, :]).sum(axis=2)
    across = np.abs(rel[..., 0] * u[:, None, 1] - rel[..., 1] * u[:, None, 0])
    through = (across < ARC_NEAR * radii[None, :]) & (along > 0) & (along < length[:, None])
    rows = np.arange(len(edges))
    through[rows, edges[:, 0]] = False
    through[rows, edges[:, 1]] = False
    candidates = np.flatnonzero(through.any(axis=1))
    out = np.zeros(len(edges), dtype=bool)
    if len(candidates) == 0:
        return out
    # for each candidate c and every edge e: e's two ends in line with c, and their spans overlapping
    a, b = along[candidates][:, edges[:, 0]], along[candidates][:, edges[:, 1]]  # (C, E)
    in_line = (across[candidates][:, edges[:, 0]] < tol) & (across[candidates][:, edges[:, 1]] < tol)
    overlap = np.minimum(np.maximum(a, b), length[candidates, None]) - np.maximum(np.minimum(a, b), 0.0)
    along_other = in_line & (overlap > float(np.median(radii)))
    along_other[np.arange(len(candidates)), candidates] = False  # not itself
    out[candidates] = along_other.any(axis=1)
    return out


def _arrows(surf: pygame.Surface, tips: np.ndarray, toward: np.ndarray, size: float, smooth: bool) -> None:
    """Filled arrowheads with their tips at `tips` (K, 2) px, pointing along unit vectors `toward` (K, 2)."""
    normal = np.stack([-toward[:, 1], toward[:, 0]], axis=1)
    base = tips - toward * size
    tri = np.stack([tips, base + normal * (0.42 * size), base - normal * (0.42 * size)], axis=1)
    for t in tri.tolist():
        pygame.draw.polygon(surf, ARROW, t)
        if smooth:
            pygame.draw.aalines(surf, ARROW, True, t)


def _arcs(a: np.ndarray, b: np.ndarray, centre: tuple[float, float], cap: float) -> np.ndarray:
    """(E, samples, 2) arcs from a to b px bowing towards `centre` (upwards when on its level), at most `cap`
    px high."""
    chord = b - a
    length = np.hypot(chord[:, 0], chord[:, 1])
    bulge = np.minimum(ARC_BULGE * length, cap)
    left = np.stack([chord[:, 1], -chord[:, 0]], axis=1) / np.maximum(length, 1e-9)[:, None]  # y down
    toward = ((np.asarray(centre) - 0.5 * (a + b)) * left).sum(axis=1)
    up = -left[:, 1]  # how far "left" points up the screen
    side = np.where(np.abs(toward) > 1.0, np.sign(toward), np.where(up >= 0, 1.0, -1.0))
    return arc_points(a, b, side * bulge)


def draw_edges(surf: pygame.Surface, placed: Placed, arrow_size: float, arena: pygame.Rect) -> bool:
    """Draw the scene's edges; True when there were any (for the legend)."""
    edges = placed.edges
    if edges is None:
        return False
    directed = placed.scene.directed
    pix, rpx = placed.centres, placed.radii
    edges = edges[edges[:, 0] != edges[:, 1]]
    if len(edges) == 0:
        return True
    src, dst = pix[edges[:, 0]], pix[edges[:, 1]]
    d = dst - src
    dist = np.hypot(d[:, 0], d[:, 1])
    smooth = float(dist.sum()) <= AA_MAX_EDGE_PX
    arced = np.zeros(len(edges), dtype=bool)
    if placed.count <= ARC_MAX_ROBOTS:
        arced = hidden_edges(src, dst, edges, pix, rpx)
    line = pygame.draw.aaline if smooth else pygame.draw.line
    for x0, y0, x1, y1 in np.concatenate([src[~arced], dst[~arced]], axis=1).tolist():
        line(surf, EDGE, (x0, y0), (x1, y1))
    curves = None
    if arced.any():
        # the same side for an edge whichever way it runs: left of the lower row number towards the higher
        low, high = np.minimum(edges[arced, 0], edges[arced, 1]), np.maximum(edges[arced, 0], edges[arced, 1])
        curves = _arcs(pix[low], pix[high], arena.center, ARC_MAX_HEIGHT * min(arena.width, arena.height))
        forward = edges[arced, 0] == low
        curves[~forward] = curves[~forward, ::-1]  # sender first
        lines = pygame.draw.aalines if smooth else pygame.draw.lines
        for curve in curves.tolist():
            lines(surf, EDGE, False, curve)
    if not directed or len(edges) > ARROW_MAX_EDGES:
        return True
    r_dst = rpx[edges[:, 1]]
    straight = ~arced & (dist > rpx[edges[:, 0]] + r_dst + arrow_size)
    if straight.any():
        u = d[straight] / dist[straight, None]
        _arrows(surf, dst[straight] - u * (r_dst[straight, None] + 1.5), u, arrow_size, smooth)
    if curves is not None:
        # along the curve's last piece, at the receiver's rim
        ends = curves[:, -1]
        rim = r_dst[arced] + 1.5
        prev = curves[:, -3]
        u = ends - prev
        u /= np.maximum(np.hypot(u[:, 0], u[:, 1]), 1e-9)[:, None]
        _arrows(surf, ends - u * rim[:, None], u, arrow_size, smooth)
    return True
