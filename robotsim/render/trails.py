"""The trails layer: each robot's recent path as a polyline in a few age bands, older bands paler.

History lives in one ring buffer shared by all robots: rows are sample times, columns are id slots, values
pixel positions. A NaN in a column is a break: the path on either side is drawn, the jump between is not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pygame

from .placed import Placed
from .style import RobotColors

__all__ = ["Trails", "TRAIL_SAMPLES"]

TRAIL_SAMPLES = 48  # trail samples kept per trail_seconds


def _runs(path: list[list[float]], valid: list[bool], start: int, stop: int) -> list[list[list[float]]]:
    """The unbroken pieces of path[start:stop] (two points or more each)."""
    pieces, current = [], []
    for k in range(start, stop):
        if valid[k]:
            current.append(path[k])
        else:
            if len(current) > 1:
                pieces.append(current)
            current = []
    if len(current) > 1:
        pieces.append(current)
    return pieces


class Trails:
    """Trail history for robots known by id, and its drawing; `seconds` of history are drawn."""

    def __init__(self, seconds: float, colors: RobotColors) -> None:
        self.seconds = float(seconds)
        self._colors = colors
        self._capacity = TRAIL_SAMPLES + 2
        self._dt = self.seconds / TRAIL_SAMPLES
        self.reset()

    def reset(self) -> None:
        """Forget all history (also happens by itself when time goes backwards)."""
        self._pts = np.full((self._capacity, 16, 2), np.nan, dtype=np.float32)
        self._times = np.full(self._capacity, np.nan)
        self._head = 0
        self._count = 0
        self._slot_of: dict[int, int] = {}
        self._free: list[int] = list(range(15, -1, -1))
        self._last_ids: np.ndarray | None = None
        self._last_slots = np.zeros(0, dtype=np.intp)
        self._last_time: float | None = None
        self._last_sample = -math.inf

    @property
    def samples(self) -> int:
        """Rows of history held."""
        return self._count

    def _slots(self, ids: np.ndarray) -> np.ndarray:
        """Buffer column of each id; frees (and wipes) the columns of ids that disappeared."""
        if self._last_ids is not None and np.array_equal(ids, self._last_ids):
            return self._last_slots
        id_list = ids.tolist()
        if len(set(id_list)) != len(id_list):
            raise ValueError("ids must be unique")
        present = set(id_list)
        for gone in [i for i in self._slot_of if i not in present]:
            slot = self._slot_of.pop(gone)
            self._pts[:, slot] = np.nan
            self._free.append(slot)
        for i in id_list:
            if i not in self._slot_of:
                if not self._free:
                    self._grow()
                self._slot_of[i] = self._free.pop()
        self._last_ids = ids.copy()
        self._last_slots = np.fromiter((self._slot_of[i] for i in id_list), dtype=np.intp, count=len(id_list))
        return self._last_slots

    def _grow(self) -> None:
        """Double the number of columns."""
        old = self._pts.shape[1]
        grown = np.full((self._capacity, 2 * old, 2), np.nan, dtype=np.float32)
        grown[:, :old] = self._pts
        self._pts = grown
        self._free.extend(range(2 * old - 1, old - 1, -1))

    def _push(self, time: float, slots: np.ndarray, pix: np.ndarray) -> None:
        row = self._head
        self._pts[row] = np.nan
        self._pts[row, slots] = pix
        self._times[row] = time
        self._head = (row + 1) % self._capacity
        self._count = min(self._count + 1, self._capacity)

    def update(self, time: float, ids: np.ndarray, pix: np.ndarray, breaks: Sequence[int] = ()) -> np.ndarray:
        """Record a sample if enough time passed, after a break in the trail of each id in `breaks`; returns
        the id slots."""
        if self._last_time is not None and time < self._last_time:
            self.reset()
        self._last_time = time
        slots = self._slots(ids)
        if len(breaks) and self._count:
            broken = np.isin(ids, np.asarray(list(breaks), dtype=ids.dtype))
            # the moved robots lose their newest point: the old path ends there, no line joins it to the new
            # place, and a robot moved on every frame (held by the mouse) leaves no trail until it is let go
            self._pts[(self._head - 1) % self._capacity, slots[broken]] = np.nan
        if time - self._last_sample >= self._dt * 0.999:
            self._push(time, slots, pix)
            self._last_sample = time
        return slots

    def draw(self, surf: pygame.Surface, placed: Placed, scale: float) -> bool:
        """Sample and draw the trails of `placed`; True when there is history to show (for the legend)."""
        time, ids, pix = placed.time, placed.ids, placed.centres
        slots = self.update(time, ids, pix, placed.scene.trail_breaks)
        n = len(ids)
        if n == 0 or self._count == 0:
            return False
        rows = (self._head - self._count + np.arange(self._count)) % self._capacity
        rows = rows[np.searchsorted(self._times[rows], time - self.seconds, side="left"):]
        if len(rows) == 0:
            return self._count > 1
        # Many robots: fewer samples and bands (Python-side point conversion dominates the cost).
        stride, bands = (1, 4) if n <= 250 else ((2, 2) if n <= 1000 else (4, 1))
        if stride > 1:
            rows = rows[::-1][::stride][::-1]  # keep the newest sample
        ages = time - self._times[rows]
        # (L + 1, N, 2): history for the robots drawn now, then their live position.
        data = np.concatenate([self._pts[rows][:, slots], pix[None].astype(np.float32)], axis=0)
        length = data.shape[0]
        valid = ~np.isnan(data[:, :, 0])
        first = np.argmax(valid, axis=0)  # first valid row per robot (the live row is valid)
        gapped = (valid.sum(axis=0) < length - first).tolist()  # a break after the first point
        # Band k holds rows with age in (T (B-k-1)/B, T (B-k)/B]; the live row belongs to the newest band.
        edges_age = self.seconds * (1.0 - np.arange(1, bands) / bands)
        cuts = [0, *np.searchsorted(-ages, -edges_age, side="left").tolist(), length - 1]
        colors = self._colors.bands[bands]
        pal = (ids % len(self._colors)).tolist()
        first_l = first.tolist()
        width = 2 if scale * 0.02 >= 1.0 or n <= 250 else 1
        draw_lines = pygame.draw.lines
        paths = data.transpose(1, 0, 2).tolist()  # one conversion; bands are list slices of it
        valid_t = valid.T.tolist() if any(gapped) else None
        for k in range(bands):  # oldest band first, so newer trails stay on top
            a, b = cuts[k], cuts[k + 1]  # rows a..b inclusive (b shared with the next band)
            if b <= a:
                continue
            for i in range(n):
                start = max(first_l[i], a)
                if b - start < 1:
                    continue
                if valid_t is not None and gapped[i]:
                    for piece in _runs(paths[i], valid_t[i], start, b + 1):
                        draw_lines(surf, colors[pal[i]][k], False, piece, width)
                else:
                    draw_lines(surf, colors[pal[i]][k], False, paths[i][start:b + 1], width)
        return self._count > 1
