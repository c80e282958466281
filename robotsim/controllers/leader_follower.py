"""Leader-follower trajectory tracking (the paper's Sec. 3).

heading mode (eq. 12-13): followers cruise at a constant speed V and run heading consensus
    theta_i' = gain * sum_j a_ij wrap(theta_j - theta_i)
over their in-neighbours; the leader tracks its reference trajectory.
formation mode: followers hold offsets o_i (leader frame) by pinned consensus with velocity feed-forward
    u_i = (1 / d_i) sum_j a_ij [ p_j' + phi' J R(phi) (o_i - o_j) + gain (x_j - x_i - R(phi) (o_j - o_i)) ]
where phi is the formation (leader) heading and p_j' the neighbour's point velocity. No robot knows phi:
each reports beta_j = phi_j - theta_j (its estimate, relative to its own heading) and phi_j'; a follower
takes the weighted circular mean of its in-neighbours' beta_j + (theta_j - theta_i), so the leader's
heading (beta = 0) spreads down the graph one hop per control step. Followers trace the leader's path,
not only its heading, with no absolute state.
"""

from __future__ import annotations

import math

import numpy as np

from ..actuation import saturate_norm, unicycle_to_point
from ..config import TrajectorySpec, World
from ..geometry import rotate, to_body_frame
from ..sensing import Measurements
from . import register
from .common import edge_sum, relative_points

__all__ = ["Reference", "LeaderFollower"]

TRACKING_GAIN = 1.0  # 1/s, the leader's position correction towards its reference point


class Reference:
    """The leader's reference point p(t) and velocity p'(t) in the world frame (m, m/s)."""

    def __init__(self, spec: TrajectorySpec | None, start: np.ndarray, heading: float, speed: float) -> None:
        self.spec = spec or TrajectorySpec(kind="line", heading=heading, speed=speed)
        self.start = np.asarray(start, dtype=float)
        s = self.spec
        if s.kind == "circle":
            offset = self.start - np.asarray(s.center)
            self.phase = math.atan2(offset[1], offset[0]) if np.hypot(*offset) > 1e-9 else 0.0
        if s.kind == "waypoints":
            points = [self.start] + [np.asarray(p) for p in s.points]
            if s.loop:
                points.append(np.asarray(s.points[0]))
            self.points = np.array(points)
            seg = np.diff(self.points, axis=0)
            self.lengths = np.hypot(seg[:, 0], seg[:, 1])
            self.cumulative = np.concatenate(([0.0], np.cumsum(self.lengths)))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = self.spec
        if s.kind == "line":
            direction = np.array([math.cos(s.heading), math.sin(s.heading)])
            return self.start + s.speed * t * direction, s.speed * direction
        if s.kind == "circle":
            rate = s.speed / s.radius
            angle = self.phase + rate * t
            c, r = np.asarray(s.center), s.radius
            return (c + r * np.array([math.cos(angle), math.sin(angle)]),
                    r * rate * np.array([-math.sin(angle), math.cos(angle)]))
        if s.kind == "figure_eight":
            w = 2 * math.pi / s.period
            (ax, ay), c = s.size, np.asarray(s.center)
            return (c + np.array([ax * math.sin(w * t), ay * math.sin(2 * w * t)]),
                    np.array([ax * w * math.cos(w * t), 2 * ay * w * math.cos(2 * w * t)]))
        return self._waypoint(t)

    def _waypoint(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = self.spec
        total = self.cumulative[-1]
        if total <= 0:
            return self.points[-1].copy(), np.zeros(2)
        distance = s.speed * t
        if s.loop:
            first = self.lengths[0]  # the run-in from the start to the first waypoint is not repeated
            if distance > total:
                cycle = total - first
                distance = first + (distance - first) % cycle if cycle > 0 else total
        elif distance >= total:
            return self.points[-1].copy(), np.zeros(2)
        k = int(np.searchsorted(self.cumulative, distance, side="right") - 1)
        k = min(max(k, 0), len(self.lengths) - 1)
        while self.lengths[k] == 0 and k + 1 < len(self.lengths):
            k += 1
        direction = (self.points[k + 1] - self.points[k]) / max(self.lengths[k], 1e-12)
        return self.points[k] + (distance - self.cumulative[k]) * direction, s.speed * direction


class LeaderFollower:
    """Followers track the leader by heading consensus or formation consensus; the leader tracks its reference."""

    def __init__(self, world: World, lookahead: float) -> None:
        c = world.controller
        self.gain = c.gain
        self.lookahead = lookahead
        self.mode = c.mode
        self.speed = c.speed
        self.leader = c.leader
        n = world.robots.count
        offsets = np.zeros((n, 2))
        if c.offsets is not None:
            offsets[np.arange(n) != c.leader] = c.offsets
        self.offsets = offsets
        self.frame = np.zeros(n)  # beta_i: formation heading minus own heading, as each robot reports it (rad)
        self.frame_rate = np.zeros(n)  # phi_i': formation turn rate, as each robot reports it (rad/s)
        start = world.robots.positions[c.leader]
        heading = float(world.robots.headings[c.leader])
        point = start + lookahead * np.array([math.cos(heading), math.sin(heading)])
        self.reference = Reference(c.trajectory, point, heading, c.speed)

    def leader_command(self, m: Measurements, time: float) -> np.ndarray:
        """Body-frame look-ahead velocity that moves the leader's point along its reference."""
        pose = m.leader_pose
        target, velocity = self.reference(time)
        point = pose[:2] + self.lookahead * np.array([math.cos(pose[2]), math.sin(pose[2])])
        u_world = velocity + TRACKING_GAIN * (target - point)
        u = to_body_frame(u_world[None, :], pose[2])
        return saturate_norm(u, m.max_speed[self.leader])[0]

    def __call__(self, m: Measurements, time: float) -> np.ndarray:
        n = m.count
        if self.mode == "heading":
            turn = self.gain * edge_sum(m, m.weight * m.relative_heading)
            u = unicycle_to_point(np.full(n, self.speed), turn, self.lookahead)
        else:
            u = self._formation(m)
        if m.leader_pose is not None and 0 <= self.leader < n:
            u[self.leader] = self.leader_command(m, time)
        return u

    def _formation(self, m: Measurements) -> np.ndarray:
        n = m.count
        offsets = self.offsets if len(self.offsets) == n else np.zeros((n, 2))
        if len(self.frame) != n:
            self.frame, self.frame_rate = np.zeros(n), np.zeros(n)
        dh = m.relative_heading
        # the formation frame, from what the in-neighbours reported (their beta_j, phi_j') last step
        angle = self.frame[m.sender] + dh
        has = m.in_degree > 0
        sin_sum = edge_sum(m, m.weight * np.sin(angle))
        cos_sum = edge_sum(m, m.weight * np.cos(angle))
        frame = np.where(has, np.arctan2(sin_sum, cos_sum), self.frame)
        frame_rate = np.where(has, edge_sum(m, m.weight * self.frame_rate[m.sender]) / np.maximum(m.in_degree, 1e-12),
                              self.frame_rate)
        if 0 <= self.leader < n:
            frame[self.leader] = 0.0
            frame_rate[self.leader] = m.turn_rate[self.leader]
        self.frame, self.frame_rate = frame, frame_rate
        slot = rotate(offsets[m.receiver] - offsets[m.sender], frame[m.receiver])  # R(beta_i)(o_i - o_j), own frame
        error = relative_points(m, self.lookahead) + slot
        sweep = frame_rate[m.receiver][:, None] * np.stack((-slot[:, 1], slot[:, 0]), axis=1)
        v, w, l = m.sender_speed, m.sender_turn_rate, self.lookahead
        point_velocity = np.stack((v * np.cos(dh) - l * w * np.sin(dh), v * np.sin(dh) + l * w * np.cos(dh)), axis=1)
        terms = m.weight[:, None] * (point_velocity + sweep + self.gain * error)
        degree = np.maximum(m.in_degree, 1e-12)[:, None]
        u = edge_sum(m, terms).reshape(n, 2) / degree
        return saturate_norm(u, m.max_speed)


@register("leader_follower")
def _factory(world: World, lookahead: float) -> LeaderFollower:
    return LeaderFollower(world, lookahead)
