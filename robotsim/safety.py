"""Decentralised collision avoidance: each robot filters its own command from its own proximity measurements.

The guarantee (docs/safety.md has the derivation and its assumptions)
---------------------------------------------------------------------
For robots i, j with centres c_i, c_j (z = c_j - c_i, in i's body frame) and D = r_i + r_j + margin, the
barrier h = |z|^2 - D+^2 must satisfy dh/dt >= -gamma h, where D+ = sqrt(D^2 + eps) adds the sampling margin
eps for commands held over one control step (`sampling_margin`). A unicycle's centre moves along its heading
at its forward speed v, and v is exactly u_x (robotsim.actuation: u is the body-frame velocity of the
look-ahead point, v = u_x, omega = u_y / l), so dc_i/dt = (u_x, 0) in the body frame, whatever the turn rate.
Robot i takes the share s_i = vmax_i / (vmax_i + vmax_j) of dh/dt >= -gamma h (a robot that cannot move
takes none, its neighbour all of it), which is the half-plane

    (z_x, 0) . u_i  <=  s_i gamma h / 2                                   (centre barrier, robots)
    (w_x, 0) . u_i  <=  gamma (|w|^2 - (r_i + margin/2)+^2) / 2           (centre barrier, walls, obstacles)

with w the closest wall or obstacle surface point. Then h(t) >= h(0) exp(-gamma t) >= 0: centres never come
closer than D, so the discs never touch and keep `margin` between them. This is exact for the unicycle: no
look-ahead offset enters it, and the turn rate (saturated or not) does not change the centre's velocity.

How the robots get round each other
-----------------------------------
The centre barrier only limits forward speed, so on its own a robot stalls nose to nose. The filter also
keeps the look-ahead points apart (the same barrier on p = c + l h, whose velocity is u itself): its half-planes
z_p . u_i <= s_i gamma h_p / 2 tilt with the geometry, so the exact projection slides the command along the
neighbour's edge, like a single integrator. A symmetric jam (the command points straight into the blocking
robot, the line of six in the paper's Fig. 9, two robots head-on) is a saddle the projection cannot leave;
the deadlock rule breaks it: when the filter keeps less than a quarter of a robot's command and the robot's
goal is not taken by the robot blocking it, the robot turns its nominal command by DEADLOCK_ANGLE to one
side, the same side for every robot (a traffic convention drawn from the world seed: pass on the right or
on the left), and filters again. Two robots that block each other head-on turn to opposite sides of the
world, so their sideways moves cancel; a robot wedged in a pocket of the cluster stays put, because the
filter cancels the turned command too; a robot whose goal is taken by its blocker (the cluster is packed
there), or that sits in a pocket (touching robots ahead of it on both sides of the line to its goal: sliding
round one only leads into the other), is left alone, so the group settles instead of circling.

The QP: min |u - u_nom|^2 over the box |u_x| <= max_speed, |u_y| <= l max_turn_rate (what the unicycle can
realise) and both families of half-planes, solved exactly and batched over robots (robotsim.qp). If h < 0
somewhere (robots started inside each other's margin) and the problem is infeasible, that robot's bounds
are relaxed to max(b, 0): it may not close any gap further, and u = 0 is always allowed.
"""

from __future__ import annotations

import math

import numpy as np

from .config import World
from .geometry import dot2
from .qp import group_starts, solve_box_halfplanes
from .sensing import Measurements

__all__ = ["SafetyFilter", "default_safety_range", "safety_range_warning", "sampling_margin", "barrier_distance",
           "barrier_reach"]

DEADLOCK_KEPT = 0.1  # a robot is blocked when the filter keeps less than this share of its command
DEADLOCK_FLOOR = 0.02  # blocked only if the nominal command exceeds this share of max_speed
ESCAPE_TIME = 1.5  # s, how long a robot keeps sliding round its blocker once it has started (hysteresis)
POCKET_STEP = 0.25  # a touching robot is ahead when it is this many contact distances nearer the goal
GOAL_TAKEN = 1.0  # a goal within this many contact distances D+ of the blocking robot's centre is taken


def _limits(world: World) -> tuple[float, float, float]:
    robots = world.robots
    if not robots.count:
        return 0.0, 0.0, 0.1
    return float(np.max(robots.max_speed)), float(np.max(robots.max_turn_rate)), float(np.max(robots.radius))


def sampling_margin(world: World, distance: float | np.ndarray,
                    limits: tuple[float, float, float] | None = None) -> float | np.ndarray:
    """eps (m^2): how far below 0 the barrier h = |z|^2 - D^2 can dip when commands are held for T s.

    Within one control step a robot's (v, omega) are constant, so its centre accelerates only by turning:
    |d2c/dt2| <= vmax omega_max, |d2z/dt2| <= 2 vmax omega_max. Then d2h/dt2 = 2|dz/dt|^2 + 2 z . d2z/dt2
    >= -4 |z| vmax omega_max, and over a step h(t_k + tau) >= h_k + tau dh/dt(t_k) - R with
    R = 2 T^2 |z| vmax omega_max (|z| <= D + 2 vmax T near the boundary). The barrier condition at the
    samples, dh/dt >= -gamma h, gives h_k+1 >= (1 - gamma T) h_k - R, so (for gamma T <= 1) h stays
    >= -R / (gamma T) at the samples and >= -R (1 + 1 / (gamma T)) between them: that is eps.
    `limits` is _limits(world) when the caller has it already.
    """
    v, w, _ = _limits(world) if limits is None else limits
    T = world.sim.control_dt
    gamma = world.safety.gamma
    remainder = 2 * T * T * (distance + 2 * v * T) * v * w
    return remainder * (1.0 + 1.0 / (gamma * T))


def barrier_distance(contact: np.ndarray | float, margin: float, world: World,
                     limits: tuple[float, float, float] | None = None) -> np.ndarray | float:
    """The centre distance the filter keeps (m): contact + margin, or more if the margin is too thin to
    absorb the sampling error (the filter then keeps sqrt(contact^2 + eps), so h never dips below contact)."""
    wanted = contact + margin
    return np.sqrt(np.maximum(wanted * wanted, contact * contact + sampling_margin(world, wanted, limits)))


def barrier_reach(world: World, lookahead: float | None = None) -> float:
    """The largest centre distance (m) at which any barrier half-plane can bind, plus one step of motion."""
    v, w, r = _limits(world)
    ahead = world.lookahead if lookahead is None else lookahead  # m
    s = world.safety
    D = float(barrier_distance(2 * r, s.margin, world))
    U = math.hypot(v, ahead * w)  # the largest command the box allows (m/s)
    gamma = s.gamma
    reach = (2 * U + math.sqrt(4 * U * U + gamma * gamma * D * D)) / gamma  # |a| U = gamma (d^2 - D^2) / 4
    return reach + 2 * ahead + 2 * v * world.sim.control_dt


def default_safety_range(world: World) -> float:
    """Proximity sensing radius (m): world.safety.range, or by default the reach of the barrier."""
    if world.safety.range is not None:
        return world.safety.range
    return barrier_reach(world)


def safety_range_warning(world: World, safety_range: float) -> str | None:
    """A plain-words warning when the proximity range is shorter than the barrier's reach, else None."""
    if not world.safety.enabled or world.robots.count < 1:
        return None
    needed = barrier_reach(world)
    if safety_range < needed and not math.isclose(safety_range, needed):
        v, _, _ = _limits(world)
        return (f"warning: safety.range = {safety_range:g} m is shorter than the {needed:.3g} m at which robots "
                f"at max_speed {v:g} m/s with gamma {world.safety.gamma:g} /s must start to brake; "
                f"collisions are possible")
    return None


class SafetyFilter:
    """Keeps every sensed robot, wall and obstacle outside the barrier by an exact per-robot QP."""

    def __init__(self, world: World, lookahead: float | None = None) -> None:
        self.margin = world.safety.margin  # m
        self.gamma = world.safety.gamma  # 1/s, barrier decay rate
        self.lookahead = world.lookahead if lookahead is None else lookahead  # m
        self.world = world
        self.limits = _limits(world)  # the largest max_speed, max_turn_rate and radius (fixed by the world)
        # The traffic convention, seeded: +1 pass on the right (turn the command clockwise), -1 on the left.
        convention = np.random.default_rng(np.random.SeedSequence([world.seed, 0x5AFE])).integers(0, 2)
        self.side = 1.0 if convention == 0 else -1.0
        self.active_fraction = 0.0  # share of robots whose command the filter changed this step
        self.blocked_fraction = 0.0  # share of robots the deadlock rule turned this step
        self.relaxed = 0  # robots whose problem was infeasible this step (started inside a margin)
        # each robot's memory of its escape: the side it slides on (+1 left, -1 right, 0 none) and until when
        self.escape_steps = max(1, int(math.ceil(ESCAPE_TIME / world.sim.control_dt)))
        self._side = np.zeros(0)
        self._until = np.zeros(0, dtype=np.int64)
        self._step = 0
        self._uniform_key: tuple | None = None  # (radius, max_speed, _uniform's answer) of the last arrays seen

    def constraints(self, m: Measurements) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The centre barriers of this step as half-planes z . w <= b on the centre velocity w (body frame):
        (C,) robot, (C, 2) z (the sensed robot's or surface point's offset), (C,) b."""
        gamma = self.gamma
        i = m.near_receiver
        z = m.near_relative_position
        k = m.wall_receiver
        w = m.wall_relative_position
        uniform = self._uniform(m)
        rho: np.ndarray | float  # m, the wall barrier distance: one for all, or per wall row
        share: np.ndarray | float  # each robot's share of a pair's barrier
        if uniform is not None:  # every robot alike: one barrier distance, even shares (the same numbers)
            D0, rho = uniform
            D = np.full(len(i), D0)
            share = 0.5
        else:
            D = np.asarray(barrier_distance(m.radius[i] + m.near_radius, self.margin, self.world, self.limits))
            own_speed = m.max_speed[i]
            total = own_speed + m.near_max_speed
            share = np.divide(own_speed, total, out=np.full(len(i), 0.5), where=total > 0)
            rho = self._wall_distance(m.radius[k])
        zz = dot2(z, z)
        dist = np.sqrt(zz)
        self._pair = (D, dist, dist < D + 2 * self.lookahead)  # reused by the deadlock rule this step
        robot_b = share * gamma * (zz - D * D) / 2.0
        wall_b = gamma * (dot2(w, w) - rho * rho) / 2.0
        rows = np.concatenate((i, k)).astype(np.int64)
        order = rows.argsort(kind="stable")  # grouped by robot, once: _segment relies on it
        return rows.take(order), np.concatenate((z, w)).reshape(-1, 2).take(order, axis=0), \
            np.concatenate((robot_b, wall_b)).take(order)

    def _wall_distance(self, radius: np.ndarray | float) -> np.ndarray | float:
        """The centre-to-surface distance kept from walls and obstacles: radius + margin / 2, or more to absorb
        a quarter of the pair's sampling error (only the robot moves; |z| ~ 2 rho, one robot turning)."""
        return np.sqrt(np.maximum((radius + self.margin / 2.0) ** 2,
                                  radius ** 2 + sampling_margin(self.world, 2 * radius + self.margin, self.limits) / 4))

    def _uniform(self, m: Measurements) -> tuple[float, float] | None:
        """(robot barrier distance, wall distance) when all robots have one radius and one positive max_speed,
        else None; worked out once per radius and max_speed arrays (the simulation replaces, never edits them)."""
        key = self._uniform_key
        if key is None or key[0] is not m.radius or key[1] is not m.max_speed:
            r, v = m.radius, m.max_speed
            alike = len(r) > 0 and bool(np.all(r == r[0]) and np.all(v == v[0])) and v[0] > 0
            value = None
            if alike:
                value = (float(barrier_distance(r[0] + r[0], self.margin, self.world, self.limits)),
                         float(self._wall_distance(r[0])))
            self._uniform_key = key = (m.radius, m.max_speed, value)
        return key[2]

    @staticmethod
    def _segment(rows: np.ndarray, starts: np.ndarray, values: np.ndarray, n: int, reduce: np.ufunc,
                 empty: float) -> np.ndarray:
        """(n,) reduce (np.minimum / np.maximum) of `values` grouped by sorted `rows`, whose groups begin at
        `starts` (group_starts(rows)); `empty` for none."""
        out = np.empty(n)
        out.fill(empty)
        if len(rows) == 0:
            return out
        out[rows.take(starts)] = reduce.reduceat(values, starts)
        return out

    def __call__(self, m: Measurements, u: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """Filtered commands (N, 2) for nominal commands u (N, 2); `targets` (N, 2), if given, is where each
        robot's controller wants its centre (own body frame), used to tell a packed cluster from a jam."""
        n = m.count
        u = np.asarray(u, dtype=float)
        if n == 0:
            self.active_fraction = self.blocked_fraction = 0.0
            return u
        rows, normals, bounds = self.constraints(m)
        # 1. the centre as a single integrator: the closest velocity that keeps every barrier (it slides)
        disc = m.max_speed[:, None].repeat(2, axis=1)
        slide = self._solve(u, disc, rows, normals, bounds)
        # 2. the deadlock rule, where the slide keeps almost nothing of the command
        slide = self._deadlock(m, u, slide, targets, disc, rows, normals, bounds)
        # 3. the unicycle: its centre moves at (u_x, 0), so the barriers bound u_x only (exact)
        out = self._unicycle(m, slide, rows, normals, bounds)
        changed = np.abs(out - u) > 1e-9
        self.active_fraction = np.count_nonzero(changed[:, 0] | changed[:, 1]) / n
        return out

    def _unicycle(self, m: Measurements, wanted: np.ndarray, rows: np.ndarray, normals: np.ndarray,
                  bounds: np.ndarray) -> np.ndarray:
        """Exact QP for the realisable command: min |u - wanted|^2 s.t. z_x u_x <= b, the box (separable)."""
        n = m.count
        ux = np.minimum(np.maximum(wanted[:, 0], -m.max_speed), m.max_speed)
        turn = self.lookahead * m.max_turn_rate
        uy = np.minimum(np.maximum(wanted[:, 1], -turn), turn)
        zx = normals[:, 0]
        starts = group_starts(rows)  # each robot's first half-plane (rows are sorted)
        relaxed = np.zeros(n, dtype=bool)
        for attempt in range(2):
            b = bounds if attempt == 0 else np.where(relaxed[rows], np.maximum(bounds, 0.0), bounds)
            ahead = zx > 1e-12
            behind = zx < -1e-12
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = b / zx
            hi = self._segment(rows, starts, np.where(ahead, ratio, np.inf), n, np.minimum, np.inf)
            lo = self._segment(rows, starts, np.where(behind, ratio, -np.inf), n, np.maximum, -np.inf)
            # (a sensed robot straight abeam gives no bound: no forward speed changes that distance)
            infeasible = lo > hi
            if attempt == 0 and np.count_nonzero(infeasible):
                relaxed = infeasible
                continue
            break
        self.relaxed = int(relaxed.sum())
        out = np.empty((n, 2))
        out[:, 0] = np.minimum(np.maximum(ux, lo), np.maximum(lo, hi))
        out[:, 1] = uy
        return out

    def _deadlock(self, m: Measurements, u: np.ndarray, slide: np.ndarray, targets: np.ndarray | None,
                  disc: np.ndarray, rows: np.ndarray, normals: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """Replace the slide of robots stuck in a symmetric jam by a slide round their blocker."""
        n = m.count
        nominal = np.hypot(u[:, 0], u[:, 1])
        kept = np.hypot(slide[:, 0], slide[:, 1])
        if len(self._side) != n:
            self._side = np.zeros(n)
            self._until = np.zeros(n, dtype=np.int64)
        self._step += 1
        escaping = self._until >= self._step
        moving = nominal > DEADLOCK_FLOOR * m.max_speed
        blocked = moving & ((kept < DEADLOCK_KEPT * nominal) | escaping)
        if np.count_nonzero(blocked) and targets is not None:
            blocked &= ~self._goal_taken(m, targets, blocked)
        if np.count_nonzero(blocked):
            blocked &= ~self._pocketed(m, u if targets is None else targets, blocked)
        if np.count_nonzero(blocked):
            sub = blocked.nonzero()[0]
            escape, side = self._escape_commands(m, u, targets, blocked, self._side)
            which = blocked[rows]
            local = np.full(n, -1)
            local[sub] = np.arange(sub.size)
            freed = self._solve(escape[sub], disc[sub], local[rows[which]], normals[which], bounds[which])
            # keep the escape where it frees the robot more than its own command (or, once started, at all)
            size = np.hypot(freed[:, 0], freed[:, 1])
            better = (side[sub] != 0) & ((size > kept[sub]) | (escaping[sub] & (size > DEADLOCK_KEPT * nominal[sub])))
            slide = slide.copy()
            slide[sub[better]] = freed[better]
            blocked[sub[~better]] = False
            starting = blocked & ~escaping
            self._until[starting] = self._step + self.escape_steps
            self._side[blocked] = side[blocked]
        self._until[~blocked] = 0
        self.blocked_fraction = np.count_nonzero(blocked) / n
        return slide

    def _solve(self, u: np.ndarray, box: np.ndarray, rows: np.ndarray, normals: np.ndarray,
               bounds: np.ndarray) -> np.ndarray:
        out, infeasible = solve_box_halfplanes(u, box, rows, normals, bounds)
        if np.count_nonzero(infeasible):
            # Started inside a margin: close no gap further (b >= 0 keeps u = 0 feasible).
            which = infeasible[rows]
            sub = infeasible.nonzero()[0]
            local = np.full(len(u), -1)
            local[sub] = np.arange(sub.size)
            out[sub], _ = solve_box_halfplanes(u[sub], box[sub], local[rows[which]], normals[which],
                                               np.maximum(bounds[which], 0.0))
        return out

    def _escape_commands(self, m: Measurements, u: np.ndarray, targets: np.ndarray | None,
                         blocked: np.ndarray, remembered: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For blocked robots, the command to slide round the robot that blocks them, at full size, and the
        side (+1 round its left, -1 round its right, 0 no blocker found): (N, 2), (N,).

        The blocker is the touching robot most directly in the way of the nominal command. The slide goes
        round it on the side already chosen (`remembered`, nonzero while a robot is escaping), else on the
        side of the robot's goal (or of its command, without a goal); when the goal is straight behind the
        blocker (the symmetric jam), on the side the traffic convention says.
        """
        _, dist, touching = self._pair
        pick = (blocked[m.near_receiver] & touching).nonzero()[0]
        i = m.near_receiver[pick]
        z = m.near_relative_position[pick]
        dist = dist[pick]
        nominal = np.hypot(u[:, 0], u[:, 1])
        direction = u / np.maximum(nominal, 1e-12)[:, None]
        along = dot2(z, direction.take(i, axis=0)) / np.maximum(dist, 1e-12)
        score = np.where(along > 0, along, -np.inf)
        order = np.lexsort((-score, i))
        first = order[group_starts(i[order])] if order.size else order
        first = first[np.isfinite(score[first])]
        escape = u.copy()
        sides = np.zeros(m.count)
        if first.size == 0:
            return escape, sides
        robot = i[first]
        unit = z[first] / dist[first][:, None]
        goal = u[robot] if targets is None else targets[robot]
        cross = unit[:, 0] * goal[:, 1] - unit[:, 1] * goal[:, 0]  # > 0: the goal is left of the blocker
        goal_size = np.hypot(goal[:, 0], goal[:, 1])
        side = np.where(np.abs(cross) > 0.05 * goal_size, np.sign(cross), -self.side)
        side = np.where(remembered[robot] != 0, remembered[robot], side)
        tangent = np.stack((-side * unit[:, 1], side * unit[:, 0]), axis=1)  # unit turned by side * 90 deg
        escape[robot] = tangent * nominal[robot][:, None]
        sides[robot] = side
        return escape, sides

    def _pocketed(self, m: Measurements, goal: np.ndarray, among: np.ndarray) -> np.ndarray:
        """(N,) True where a robot in `among` sits in a pocket: touching robots ahead of it (towards its goal,
        `goal` (N, 2) in its own frame; nearer the goal than it) on both sides of the line to the goal. Sliding
        round one of them only leads into the other, so the robot has reached the cluster's surface and stays (the
        group settles). A single blocker, or blockers all on one side (two robots head-on, a line of robots), is a
        jam to escape."""
        D, _, touching = self._pair
        pick = (among[m.near_receiver] & touching).nonzero()[0]
        i = m.near_receiver[pick]
        z = m.near_relative_position[pick]
        g = goal[i]
        # ahead: nearer the goal by a real step (POCKET_STEP contact distances), not merely beside the robot
        # (robots side by side on a ring all heading in block each other, but none of them is ahead)
        ahead = np.hypot(*(g - z).T) < np.hypot(*g.T) - POCKET_STEP * D[pick]
        cross = g[:, 0] * z[:, 1] - g[:, 1] * z[:, 0]  # > 0: the touching robot is left of the goal line
        left = np.bincount(i[ahead & (cross > 0)], minlength=m.count) > 0
        right = np.bincount(i[ahead & (cross < 0)], minlength=m.count) > 0
        return left & right

    def _goal_taken(self, m: Measurements, targets: np.ndarray, among: np.ndarray) -> np.ndarray:
        """(N,) True where a robot close enough to block it sits on its goal (within GOAL_TAKEN contact
        distances), for the robots in `among` (N,) bool."""
        D, _, touching = self._pair
        pick = (among[m.near_receiver] & touching).nonzero()[0]  # robots that can be blocking it
        i = m.near_receiver[pick]
        gap = targets[i] - m.near_relative_position[pick]
        taken = np.hypot(gap[:, 0], gap[:, 1]) < GOAL_TAKEN * D[pick]
        return np.bincount(i[taken], minlength=m.count) > 0
