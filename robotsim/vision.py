"""Cameras: which neighbours a robot sees, by its field of view and by line of sight past other bodies.

The model (world keys `[robots.camera]` fov and line_of_sight, docs/sensing.md):
- Field of view: a cone of total opening `fov` centred on the robot's heading. A neighbour is in view when
  ANY part of its body, the disc of its radius, is inside the cone: at distance d a disc of radius r subtends
  a half-angle asin(r / d) about its bearing, which widens the test, so a close robot whose centre is just
  outside the cone is still seen (a centre-only cone test drops exactly those).
- Line of sight: the segment between the two centres must not pass through another robot's disc or an
  obstacle disc (strictly: a line that touches a disc or passes beside it is clear). A partly hidden
  neighbour whose centre line is clear is seen.
- Range is the centre distance (the Sensor cuts it before the cone, as `[sensing] range` always did).

`visible` works over any edge arrays (receiver, sender): the sensor's graph edges, or the proximity pairs of
the collision channel. It runs as one compiled pass (kernels.vision.camera_view). The bodies that may block
an edge are taken from a neighbour search, never from all robots: the step's NeighbourSearch when its
cutoff reaches far enough, else a cell-grid pairs query of the reach needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .kernels import camera_view, pairs_within_radius

__all__ = ["Sight", "visible", "blockers", "NO_OBSTACLES"]

NO_OBSTACLES = np.zeros((0, 3))
_NONE = np.zeros(0, dtype=np.int32)  # the candidate pairs' type (kernels.pairs_within_radius)


class NeighbourSearch(Protocol):
    """What the blocker search needs of a neighbour search (robotsim.sensing.NeighbourSearch is one)."""

    def candidates_within(self, reach: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Candidate pairs (receiver, sender) sorted by receiver, a superset of every pair within `reach` (m),
        or None when the search cannot cover `reach`."""
        ...


@dataclass(frozen=True)
class Sight:
    """What the cameras saw in one control step, as directed edges (receiver sees sender).

    `receiver`, `sender` (E,): the edges measured (in range, in the cone, in line of sight and not lost);
    `occluded_receiver`, `occluded_sender` (B,): the edges in range and in the cone whose line of sight a body
    or obstacle blocked."""

    receiver: np.ndarray
    sender: np.ndarray
    occluded_receiver: np.ndarray
    occluded_sender: np.ndarray

    @classmethod
    def of(cls, receiver: np.ndarray, sender: np.ndarray, occluded_receiver: np.ndarray | None = None,
           occluded_sender: np.ndarray | None = None) -> Sight:
        """The sight of measured edges (receiver, sender), with no occluded edges unless given."""
        return cls(receiver, sender, _NONE if occluded_receiver is None else occluded_receiver,
                   _NONE if occluded_sender is None else occluded_sender)

    @property
    def edge_count(self) -> int:
        return int(self.receiver.size)

    @property
    def occluded_count(self) -> int:
        return int(self.occluded_receiver.size)


def blockers(positions: np.ndarray, reach: float, search: NeighbourSearch | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """The bodies that may block each robot's view within `reach` (m), as directed candidate pairs (receiver,
    sender) sorted by receiver: `search`'s own candidates when it is a search of these `positions` whose
    cutoff covers `reach`, else every pair within `reach` (kernels.pairs_within_radius)."""
    if search is not None:
        candidates = search.candidates_within(reach)
        if candidates is not None:
            return candidates
    if len(positions) < 2 or not reach > 0:
        return _NONE, _NONE
    if not math.isfinite(reach):  # no bound: any robot may be in the way
        reach = float(np.hypot(*np.ptp(positions, axis=0))) + 1.0  # beyond the robots' bounding box
    return pairs_within_radius(np.ascontiguousarray(positions, dtype=float), float(reach))


def visible(positions: np.ndarray, compass: np.ndarray, radius: np.ndarray, receiver: np.ndarray,
            sender: np.ndarray, half_fov: np.ndarray, line_of_sight: np.ndarray, *,
            obstacles: np.ndarray = NO_OBSTACLES, search: NeighbourSearch | None = None,
            reach: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Which edges (receiver[e] looks at sender[e]) each receiver's camera sees: (E,) `in_view`, some of the
    sender's disc in the receiver's cone, and (E,) `blocked`, in view but with the centre line through another
    robot's disc or an obstacle (only for receivers with `line_of_sight`). An edge is seen when
    in_view & ~blocked.

    `positions` (N, 2) m and `compass` (N,) exp(1j heading) of the instant seen, `radius` (N,) m, `half_fov`
    (N,) rad (half the opening; pi: all round), `line_of_sight` (N,) bool, `obstacles` (M, 3) cx, cy, radius.
    `search`: a neighbour search of these positions, whose candidates serve as the blocking bodies when its
    cutoff reaches `reach` (m; default: the longest edge of a receiver with line of sight plus the largest
    radius); otherwise they come from a cell grid of that reach (`blockers`)."""
    count = len(receiver)
    in_view = np.empty(count, dtype=np.bool_)
    blocked = np.empty(count, dtype=np.bool_)
    if not count:
        return in_view, blocked
    positions = np.ascontiguousarray(positions, dtype=float)
    line_of_sight = np.ascontiguousarray(line_of_sight, dtype=np.bool_)
    block_receiver, block_sender = _NONE, _NONE
    if line_of_sight.any():
        if reach is None:
            looking = line_of_sight[receiver]
            offset = positions[sender[looking]] - positions[receiver[looking]]
            longest = math.sqrt(float(np.max(np.einsum("ij,ij->i", offset, offset), initial=0.0)))
            reach = longest + float(np.max(radius, initial=0.0))
        block_receiver, block_sender = blockers(positions, reach, search)
    camera_view(positions, np.ascontiguousarray(compass, dtype=np.complex128), np.ascontiguousarray(radius, float),
                receiver, sender, np.ascontiguousarray(half_fov, float), line_of_sight, block_receiver,
                block_sender, np.ascontiguousarray(obstacles, dtype=float).reshape(-1, 3), in_view, blocked)
    return in_view, blocked
