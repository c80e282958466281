"""Vision: which edges a robot's camera sees, by its field of view and by line of sight past other bodies."""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .common import _run_starts


@njit
def _crosses(px, py, vx, vy, inverse, cx, cy, r):  # pragma: no cover - compiled
    """Whether the segment p .. p + v (inverse = 1 / |v|^2) passes through the open disc of centre c, radius r.

    The point of the segment closest to c (its parameter clamped to [0, 1], without a branch) is strictly
    closer than r: a line that only touches the disc, or passes beside it, is clear."""
    wx, wy = cx - px, cy - py
    s = min(max((wx * vx + wy * vy) * inverse, 0.0), 1.0)
    ex, ey = wx - s * vx, wy - s * vy
    return ex * ex + ey * ey < r * r


@njit
def _relative_discs(positions, radius, i, blocker_sender, first, last, wx, wy, disc, ids):  # pragma: no cover
    """Write the candidates blocker_sender[first:last] of receiver i into the scratch rows 0 .. last - first:
    their centres relative to i's (wx, wy), radii (disc) and robot numbers (ids); returns how many."""
    px, py = positions[i, 0], positions[i, 1]
    for c in range(last - first):
        k = blocker_sender[first + c]
        wx[c], wy[c] = positions[k, 0] - px, positions[k, 1] - py
        disc[c], ids[c] = radius[k], k
    return last - first


@njit
def _robot_in_the_way(wx, wy, disc, ids, count, vx, vy, inverse, j):  # pragma: no cover - compiled
    """Whether the segment from the receiver's centre to v (inverse = 1 / |v|^2) passes through one of the
    first `count` scratch discs (_relative_discs) other than sender j's: _crosses's test, written out.

    The loop counts hits without leaving early, over contiguous rows and with no call in it, so that it
    compiles to vector instructions: testing all of a receiver's candidates that way is quicker, even in a
    packed crowd where most edges are hidden, than a loop that stops at the first hit (and than one that
    stops after each block of rows)."""
    hits = 0
    for c in range(count):
        s = min(max((wx[c] * vx + wy[c] * vy) * inverse, 0.0), 1.0)
        ex, ey = wx[c] - s * vx, wy[c] - s * vy
        hits += (ex * ex + ey * ey < disc[c] * disc[c]) & (ids[c] != j)
    return hits > 0


@njit
def camera_view(positions, compass, radius, receiver, sender, half_fov, line_of_sight, blocker_receiver,
                blocker_sender, obstacles, seen, blocked):  # pragma: no cover - compiled
    """Per edge e (receiver[e] looks at sender[e]): seen[e] = some of the sender's disc is in the receiver's cone,
    blocked[e] = seen, the receiver has line of sight, and another body or obstacle is on the centre line.

    The cone of receiver i is centred on its heading `compass[i]` (exp(1j theta)) with half-opening
    half_fov[i] (rad; >= pi: all round). A sender j at distance d with radius r_j subtends a half-angle
    asin(r_j / d) about its bearing beta, so part of its disc is in the cone when |beta| <= half + asin(r_j / d)
    (any body covering the receiver's centre, d <= r_j, is seen): a close robot whose centre is just outside
    the cone is still seen. Tested without trigonometry, as cos(beta) >= cos(half + asin(r_j / d)), once
    half + asin(r_j / d) >= pi is ruled out.
    Line of sight (line_of_sight[i]): the segment from i's centre to j's is blocked when it passes through
    the disc of a robot k other than i and j, strictly (kernels' _crosses), or of an obstacle (M, 3) of
    `obstacles` (cx, cy, radius). The robots that may block i's edges are i's rows of blocker_receiver and
    blocker_sender (K,), a neighbour search's candidate pairs sorted by receiver: they must hold every robot
    within the longest of i's edges plus the largest radius. They are copied relative to i into scratch rows
    when i's edges begin (every edge of i is then tested against them: _robot_in_the_way), so edges grouped
    by receiver, as a graph's are, copy each receiver's once. `seen` and `blocked` (E,) bool are written."""
    n = positions.shape[0]
    cos_half = np.empty(n)
    sin_half = np.empty(n)
    for robot in range(n):
        cos_half[robot] = math.cos(min(half_fov[robot], math.pi))
        sin_half[robot] = math.sin(min(half_fov[robot], math.pi))
    start, _ = _run_starts(blocker_receiver, n)
    most = 0
    for robot in range(n):
        most = max(most, start[robot + 1] - start[robot])
    wx, wy, disc, ids = np.empty(most), np.empty(most), np.empty(most), np.empty(most, dtype=np.int64)
    copied, count = np.uint64(n), 0  # the receiver whose candidates the scratch rows hold (n: none), how many
    for e in range(receiver.shape[0]):
        i, j = np.uint64(receiver[e]), np.uint64(sender[e])  # unsigned: indexing without the negative fix-up
        px, py = positions[i, 0], positions[i, 1]
        vx, vy = positions[j, 0] - px, positions[j, 1] - py
        length2 = vx * vx + vy * vy
        r = radius[j]
        half = half_fov[i]
        inside = True
        if half < math.pi and length2 > r * r:
            if half >= 0.5 * math.pi and r * r >= length2 * sin_half[i] * sin_half[i]:
                inside = True  # half + asin(r / d) >= pi: the whole circle of directions
            else:
                heading = compass[i]
                forward = vx * heading.real + vy * heading.imag  # d cos(beta)
                inside = forward >= cos_half[i] * math.sqrt(length2 - r * r) - sin_half[i] * r
        seen[e] = inside
        hidden = False
        if inside and line_of_sight[i] and length2 > 0.0:
            inverse = 1.0 / length2
            if copied != i:
                copied = i
                count = _relative_discs(positions, radius, i, blocker_sender, start[i], start[i + np.uint64(1)],
                                        wx, wy, disc, ids)
            # j as int64, the type of ids: comparing uint64 with int64 would go through floats
            hidden = _robot_in_the_way(wx, wy, disc, ids, count, vx, vy, inverse, np.int64(sender[e]))
            if not hidden:
                for m in range(obstacles.shape[0]):
                    if _crosses(px, py, vx, vy, inverse, obstacles[m, 0], obstacles[m, 1], obstacles[m, 2]):
                        hidden = True
                        break
        blocked[e] = hidden
