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
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from ..actuation import saturate_norm, unicycle_to_point
from ..geometry import rotate, to_body_frame, wrap_angle
from ..world import TrajectorySpec
from .base import ControllerTable, Law, LawContext, Parameter
from .common import edge_sum, relative_points
from .quantity import FORMATION_TOLERANCE, HEADING_TOLERANCE, Condition, Group, Headings, Quantity

if TYPE_CHECKING:
    from ..sensing import Measurements
    from ..world import RobotSpec

__all__ = ["Reference", "LeaderFollower", "LeaderHeadings", "FormationErrors"]

TRACKING_GAIN = 1.0  # 1/s, the leader's position correction towards its reference point

T = TypeVar("T")


def _given(value: T | None, key: str) -> T:
    """A trajectory field its kind requires (config.load always sets it for that kind)."""
    if value is None:
        raise ValueError(f"leader.trajectory.{key}: required for this kind of trajectory")
    return value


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
            heading, speed = _given(s.heading, "heading"), _given(s.speed, "speed")
            direction = np.array([math.cos(heading), math.sin(heading)])
            return self.start + speed * t * direction, speed * direction
        if s.kind == "circle":
            r = _given(s.radius, "radius")
            rate = _given(s.speed, "speed") / r
            angle = self.phase + rate * t
            c = np.asarray(s.center)
            return (c + r * np.array([math.cos(angle), math.sin(angle)]),
                    r * rate * np.array([-math.sin(angle), math.cos(angle)]))
        if s.kind == "figure_eight":
            w = 2 * math.pi / _given(s.period, "period")
            (ax, ay), c = _given(s.size, "size"), np.asarray(s.center)
            return (c + np.array([ax * math.sin(w * t), ay * math.sin(2 * w * t)]),
                    np.array([ax * w * math.cos(w * t), 2 * ay * w * math.cos(2 * w * t)]))
        return self._waypoint(t)

    def _waypoint(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = self.spec
        total = self.cumulative[-1]
        if total <= 0:
            return self.points[-1].copy(), np.zeros(2)
        distance = _given(s.speed, "speed") * t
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


class LeaderHeadings(Headings):
    """Heading mode's judge: every follower's heading against the leader's (rad)."""

    def __init__(self, law: LeaderFollower) -> None:
        super().__init__()
        self.law = law

    def errors(self, group: Group) -> np.ndarray:
        """(N,) |heading - the leader's heading| (rad)."""
        return np.abs(wrap_angle(group.poses[:, 2] - group.poses[self.law.leader, 2]))

    def disagreement(self, group: Group) -> float:
        """RMS over robots of the heading error to the leader (rad); without a leader, the headings' spread."""
        if group.count == 0 or not 0 <= self.law.leader < group.count:
            return super().disagreement(group)
        return float(np.sqrt(np.mean(self.errors(group) ** 2)))

    def condition(self, group: Group) -> Condition:
        """Every follower within HEADING_TOLERANCE of the leader's heading."""
        followers = _followers(self.law, group)
        if isinstance(followers, Condition):
            return followers
        worst = float(self.errors(group)[followers].max())
        holds = worst < HEADING_TOLERANCE
        return Condition(holds, numbers={"heading_error": worst},
                         explain=lambda: f"followers' largest heading error {worst:.3g} rad "
                                         f"{'<' if holds else 'not <'} {HEADING_TOLERANCE:g} rad")

    def predict(self, weights: np.ndarray, group: Group) -> dict[str, Any]:  # noqa: ARG002 - Quantity.predict's
        """Followers agree with the leader, whatever the weights: nothing to predict from them."""
        return {}

    def measured(self, group: Group) -> dict[str, Any]:
        """The followers' largest heading error to the leader (rad)."""
        if group.count > 1 and 0 <= self.law.leader < group.count:
            followers = np.arange(group.count) != self.law.leader
            return {"heading_error_final": round(float(self.errors(group)[followers].max()), 9)}
        return {"heading_error_final": None}


class FormationErrors(LeaderHeadings):
    """Formation mode's judge: each robot's distance from its slot around the leader (m); the summary's
    measured value is the followers' largest heading error, as in heading mode."""

    def __init__(self, law: LeaderFollower) -> None:
        Quantity.__init__(self, "formation error", "m", points=False, tolerance=FORMATION_TOLERANCE)
        self.law = law

    def driven(self, group: Group) -> np.ndarray:
        """(N,) formation errors (m); zeros without a leader."""
        return self.slot_errors(group) if 0 <= self.law.leader < group.count else np.zeros(group.count)

    def slot_errors(self, group: Group) -> np.ndarray:
        """(N,) distance of each robot from its formation slot around the leader (m); 0 for the leader."""
        law = self.law
        offsets = law.offsets if len(law.offsets) == group.count else np.zeros((group.count, 2))
        leader = group.poses[law.leader]
        slots = leader[:2] + rotate(offsets, leader[2])
        return np.asarray(np.hypot(*(group.poses[:, :2] - slots).T))

    def disagreement(self, group: Group) -> float:
        """RMS over robots of the formation error (m); 0 without a leader."""
        if group.count == 0 or not 0 <= self.law.leader < group.count:
            return 0.0
        return float(np.sqrt(np.mean(self.slot_errors(group) ** 2)))

    def condition(self, group: Group) -> Condition:
        """Every follower within FORMATION_TOLERANCE of its slot."""
        followers = _followers(self.law, group)
        if isinstance(followers, Condition):
            return followers
        worst = float(self.slot_errors(group)[followers].max())
        holds = worst < FORMATION_TOLERANCE
        return Condition(holds, numbers={"formation_error": worst},
                         explain=lambda: f"followers' largest formation error {worst:.3g} m "
                                         f"{'<' if holds else 'not <'} {FORMATION_TOLERANCE:g} m")


def _followers(law: LeaderFollower, group: Group) -> np.ndarray | Condition:
    """The followers' mask, or the condition when there is nothing to judge (no robots, no leader, no one else)."""
    if group.count == 0:
        return Condition(True, "no robots")
    if not 0 <= law.leader < group.count:
        return Condition(False, "the leader was removed: nothing to converge to")
    followers = np.arange(group.count) != law.leader
    if not followers.any():
        return Condition(True, "the leader alone")
    return followers


class LeaderFollower(Law):
    """Leader-follower tracking (paper Sec. 3): followers run heading consensus or keep formation offsets."""

    name = "leader_follower"
    reports = frozenset({"sender_speed", "sender_turn_rate"})  # formation mode feeds the neighbours' motion forward
    parameters = (
        Parameter("leader", int, 0, "", "the leader's robot number (default: the robot with role = 'leader', else 0)",
                  minimum=0),
        Parameter("mode", str, "heading", "", "heading: cruise at speed and agree on headings; formation: hold "
                  "offsets", choices=("heading", "formation")),
        Parameter("speed", float, 0.2, "m/s", "followers' cruise speed (heading mode) and the trajectory's "
                  "default speed", minimum=0.0),
        Parameter("offsets", "vectors", None, "m", "formation mode: one [dx, dy] per follower, leader frame"),
    )
    state = ("offsets", "frame", "frame_rate")
    drives = "heading (rad) in heading mode, formation error (m) in formation mode"
    has_leader = True

    def __init__(self, context: LawContext) -> None:
        super().__init__(context)
        world, lookahead, params = context.world, context.lookahead, context.params
        n = world.robots.count
        self.mode = str(params["mode"])
        self.quantity: LeaderHeadings = LeaderHeadings(self) if self.mode == "heading" else FormationErrors(self)
        self.speed = float(params["speed"])  # m/s
        leader = int(params["leader"])
        self.leader = leader if 0 <= leader < n else -1
        offsets = np.zeros((n, 2))
        if params["offsets"] is not None:
            offsets[np.arange(n) != leader] = params["offsets"]
        self.offsets = offsets  # (N, 2) m, each robot's slot in the leader's frame (the leader's is 0)
        self.frame = np.zeros(n)  # beta_i: formation heading minus own heading, as each robot reports it (rad)
        self.frame_rate = np.zeros(n)  # phi_i': formation turn rate, as each robot reports it (rad/s)
        start = world.robots.positions[leader]
        heading = float(world.robots.headings[leader])
        point = start + lookahead * np.array([math.cos(heading), math.sin(heading)])
        self.reference: Reference = Reference(world.controller.trajectory, point, heading, self.speed)

    @classmethod
    def configure(cls, params: dict[str, Any], table: ControllerTable, robots: RobotSpec) -> dict[str, Any]:
        """The leader (by number or role), the cruise speed against max_speed, offsets for formation mode."""
        mask = robots.leader_mask
        if table.has("leader"):
            if params["leader"] >= robots.count:
                raise table.error("leader", f"names robot {params['leader']}, but robots are numbered "
                                            f"0..{robots.count - 1}")
        elif mask.any():
            params["leader"] = int(np.argmax(mask))
        if mask.sum() > 1:
            raise table.error_at("robots", "more than one robot has role = 'leader'")
        leader = params["leader"]
        if mask.any() and int(np.argmax(mask)) != leader:
            raise table.error("leader", f"is robot {leader}, but robot {int(np.argmax(mask))} has role = 'leader'")
        speed = params["speed"]
        if float(np.max(robots.max_speed)) < speed and speed > 0:
            slow = int(np.argmin(robots.max_speed))
            raise table.error("speed", f"{speed:g} m/s exceeds robot {slow}'s max_speed "
                                       f"{float(robots.max_speed[slow]):g} m/s")
        if params["mode"] == "formation":
            rows = params["offsets"]
            if rows is None:
                raise table.error("offsets", "is required (a list of [x, y])")
            if len(rows) != robots.count - 1:
                raise table.error("offsets", f"needs one [dx, dy] per follower ({robots.count - 1}), got {len(rows)}")
            offsets = np.array(rows, dtype=float).reshape(-1, 2)
            offsets.setflags(write=False)
            params["offsets"] = offsets
        elif params["offsets"] is not None:
            raise table.error("offsets", "is only used with mode = 'formation'")
        return params

    # ------------------------------------------------------------------ live edits

    def restart(self, count: int) -> None:
        """The formation frame is estimated again from the leader outwards (slots stay where they are)."""
        self.frame, self.frame_rate = np.zeros(count), np.zeros(count)

    def robot_added(self, position: np.ndarray, poses: np.ndarray) -> None:
        """The new robot's formation slot is where it was put, in the leader's frame; other rows start at 0."""
        n = len(poses)
        super().robot_added(position, poses)
        if 0 <= self.leader < n and len(self.offsets) == n + 1:
            leader = poses[self.leader]
            self.offsets[n] = to_body_frame((position - leader[:2])[None, :], leader[2]).reshape(2)

    def consensus_gain(self) -> float | None:
        """Heading mode runs theta' = -g L theta; formation mode normalises by the in-degree (no such g)."""
        return self.gain if self.mode == "heading" else None

    def leader_command(self, m: Measurements, time: float) -> np.ndarray:
        """Body-frame look-ahead velocity that moves the leader's point along its reference."""
        pose = m.leader_pose
        if pose is None:  # Measurements carry the leader's pose whenever the law has a leader
            raise ValueError("leader-follower: the measurements carry no leader pose")
        target, velocity = self.reference(time)
        point = pose[:2] + self.lookahead * np.array([math.cos(pose[2]), math.sin(pose[2])])
        u_world = velocity + TRACKING_GAIN * (target - point)
        u = to_body_frame(u_world[None, :], pose[2])
        return saturate_norm(u, m.max_speed[self.leader])[0]

    def step(self, m: Measurements, time: float) -> np.ndarray:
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
        v, w, ahead = m.sender_speed, m.sender_turn_rate, self.lookahead  # m/s, rad/s, m
        point_velocity = np.stack((v * np.cos(dh) - ahead * w * np.sin(dh), v * np.sin(dh) + ahead * w * np.cos(dh)),
                                  axis=1)
        terms = m.weight[:, None] * (point_velocity + sweep + self.gain * error)
        degree = np.maximum(m.in_degree, 1e-12)[:, None]
        u = edge_sum(m, terms).reshape(n, 2) / degree
        return saturate_norm(u, m.max_speed)

