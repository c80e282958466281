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
goal is not taken by the robot blocking it, the robot turns its nominal command to one
side, the same side for every robot (a traffic convention drawn from the world seed: pass on the right or
on the left), and filters again. Two robots that block each other head-on turn to opposite sides of the
world, so their sideways moves cancel; a robot wedged in a pocket of the cluster stays put, because the
filter cancels the turned command too; a robot whose goal is taken by its blocker (the cluster is packed
there), or that sits in a pocket (touching robots ahead of it on both sides of the line to its goal: sliding
round one only leads into the other), is left alone, so the group settles instead of circling.

The QP: min |u - u_nom|^2 over the box |u_x| <= max_speed, |u_y| <= l max_turn_rate (what the unicycle can
realise) and both families of half-planes, solved exactly, robot by robot, in one compiled pass
(robotsim.kernels.filter_commands, its QP robotsim.kernels.qp). If h < 0
somewhere (robots started inside each other's margin) and the problem is infeasible, that robot's bounds
are relaxed to max(b, 0): it may not close any gap further, and u = 0 is always allowed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ._lazy import kernels as _kernels
from .geometry import dot2
from .world import World

if TYPE_CHECKING:  # the filter's kernels (numba) and the sensor (scipy) load where they are used, so that
    from .sensing import Measurements  # `robotsim check` can ask for safety_range_warning without them

__all__ = ["SafetyFilter", "default_safety_range", "safety_range_warning", "sampling_margin", "barrier_distance",
           "barrier_reach", "listen_steps", "camera_blind_spots", "sensor_warning"]

ESCAPE_TIME = 1.5  # s, how long a robot keeps sliding round its blocker once it has started (hysteresis)
# the compiled filter's array types, as dtype objects (numpy converts a Python type to one on every call)
_FLOAT, _INDEX = np.dtype(np.float64), np.dtype(np.int64)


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


def listen_steps(world: World) -> int:
    """Control steps a robot holds still at the start under lossy proximity sensing (0 without dropout on
    the collision channel): the least k with dropout^k <= DROPOUT_CONFIDENCE, so that every robot already in
    range at the start has been received at least once before anyone moves (robotsim.faults)."""
    from .faults import collision_faults, lost_steps_allowed

    dropout = collision_faults(world).dropout
    return lost_steps_allowed(dropout) if dropout > 0 else 0


def needed_range(world: World) -> float:
    """The proximity range (m) the guarantee needs: the barrier's reach, plus (faulty proximity sensing)
    twice the worst measurement error, once for the tightened barrier and once for a robot that moves in
    unseen (robotsim.faults)."""
    from .faults import worst_error

    return barrier_reach(world) + 2 * worst_error(world)


def default_safety_range(world: World) -> float:
    """Proximity sensing radius (m): world.safety.range, or by default the range the guarantee needs."""
    if world.safety.range is not None:
        return world.safety.range
    return needed_range(world)


def safety_range_warning(world: World, safety_range: float) -> str | None:
    """A plain-words warning when the proximity range is shorter than the barrier's reach, else None."""
    if not world.safety.enabled or world.robots.count < 1:
        return None
    needed = needed_range(world)
    if safety_range < needed and not math.isclose(safety_range, needed):
        v, _, _ = _limits(world)
        return (f"warning: safety.range = {safety_range:g} m is shorter than the {needed:.3g} m at which robots "
                f"at max_speed {v:g} m/s with gamma {world.safety.gamma:g} /s must start to brake; "
                f"collisions are possible")
    return None


def camera_blind_spots(world: World, safety_range: float | None = None) -> list[str]:
    """What the robots' cameras do not see of the filter's range, in words (empty: the camera sees all round,
    through every body, as far as the safety range): the narrowest field of view, occlusion, a camera range
    shorter than `safety_range` (default_safety_range)."""
    robots = world.robots
    if not robots.count:
        return []
    out = []
    fov = np.degrees(np.asarray(robots.fov, dtype=float))
    if np.any(fov < 360.0 - 1e-9):
        narrow, wide = float(fov.min()), float(fov.max())
        cone = f"{narrow:g}-degree" if math.isclose(narrow, wide) else f"{narrow:g}- to {wide:g}-degree"
        out.append(f"outside a robot's {cone} cone")
    if np.any(robots.line_of_sight):
        out.append("hidden behind others")
    reach = default_safety_range(world) if safety_range is None else safety_range
    shortest = float(np.min(robots.camera_range))
    if shortest < reach and not math.isclose(shortest, reach):
        out.append(f"beyond its camera's {shortest:g} m range (the filter needs {reach:.3g} m)")
    return out


def sensor_warning(world: World, safety_range: float | None = None) -> str | None:
    """A one-line warning when the filter senses robots with the consensus camera (`[safety] sensor =
    "camera"`) and the camera is blind somewhere in the filter's range: the collision guarantee is gone."""
    if not world.safety.enabled or world.robots.count < 2 or world.safety.sensor != "camera":
        return None
    blind = camera_blind_spots(world, safety_range)
    if not blind:
        return None
    where = blind[0] if len(blind) == 1 else ", ".join(blind[:-1]) + " or " + blind[-1]
    return (f"warning: safety.sensor = camera: robots {where} are invisible to its safety filter; "
            f"no collision guarantee (docs/safety.md)")


class SafetyFilter:
    """Keeps every sensed robot, wall and obstacle outside the barrier by an exact per-robot QP."""

    # the Measurements report fields it reads where robots differ (the sensor gathers them while the filter is
    # on: `reads`); robots all alike report nothing the filter does not know from its own radius and max_speed
    reports: ClassVar[frozenset[str]] = frozenset({"near_radius", "near_max_speed"})

    def __init__(self, world: World, lookahead: float | None = None, *, count: int | None = None) -> None:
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
        self._step = 0
        self._alike: tuple[float, np.ndarray, np.ndarray] | None = None  # _uniform's answer, once known
        self._alike_known = False
        self._turn_box: np.ndarray | None = None  # (N,) m/s, lookahead max_turn_rate: once per population
        # tighten the barriers by the sensing error bound when the measurements carry one (faulty sensing)
        self.robust = world.safety.robust
        # Lossy proximity sensing: a robot has no memory of a pair it has never received, so at the start (and
        # whenever the robots are renumbered, which voids the memory) it listens before it moves: it holds
        # still for `listen_steps` control steps, after which every robot in range has been received with
        # probability 1 - dropout^listen_steps >= 1 - DROPOUT_CONFIDENCE, the confidence the range already
        # allows for a robot moving in unseen (robotsim.faults, docs/safety.md).
        self.listen_steps = listen_steps(world) if self.robust else 0
        self.robots_changed(world.robots.count if count is None else count)

    def robots_changed(self, count: int) -> None:
        """`count` robots now, renumbered (the robot table's hook, state.PerRobot): no robot is escaping, and a
        robust filter listens again, its sensing memory being void."""
        self._side = np.zeros(count)
        self._until = np.zeros(count, dtype=np.int64)
        self._listen_until = self._step + self.listen_steps  # the step count up to which commands are held at 0
        self._alike_known = False  # the robots' radii and speed limits change only with the robots: ask again
        self._turn_box = None

    def reads(self, radius: np.ndarray, max_speed: np.ndarray) -> frozenset[str]:
        """The report fields the filter reads of robots of these (N,) radii and max_speeds: `reports`, or none
        when every robot is alike (one radius, one positive max_speed: each pair's barrier is then the same)."""
        return frozenset() if _alike(radius, max_speed) else self.reports

    def constraints(self, m: Measurements) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The centre barriers of this step as half-planes z . w <= b on the centre velocity w (body frame):
        (C,) robot, (C, 2) z (the sensed robot's or surface point's offset), (C,) b."""
        rows, normals, bounds = self._half_planes(m, *_proximity(m))[:3]
        return rows, normals, bounds

    def _half_planes(self, m: Measurements, i: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
        """constraints(m), then each proximity pair's barrier distance D (P,), its distance (P,) and whether
        the two are touching (the deadlock rule's inputs); `i`, `z`: _proximity(m)."""
        if not self._tightened(m):
            # one compiled pass: the half-planes grouped by robot, and the pairs' distances
            k = np.ascontiguousarray(m.wall_receiver, _INDEX)
            w = np.ascontiguousarray(m.wall_relative_position, _FLOAT)
            D, shares, wall_distance = self._distances(m)
            pairs, total = len(i), len(i) + len(k)
            rows, normals, bounds = np.empty(total, dtype=np.int64), np.empty((total, 2)), np.empty(total)
            dist, touching = np.empty(pairs), np.empty(pairs, dtype=bool)
            _kernels().barrier_constraints(i, z, k, w, D, shares, wall_distance, float(self.gamma), 2 * self.lookahead,
                                           m.count, rows, normals, bounds, dist, touching)
            return rows, normals, bounds, D, dist, touching
        return self._robust_constraints(m)

    def _tightened(self, m: Measurements) -> bool:
        """Whether this step's barriers are tightened by the sensing error bound (a robust filter, faulty
        proximity sensing): half-planes built in numpy, not in the compiled pass."""
        return self.robust and m.near_uncertainty is not None

    def _distances(self, m: Measurements) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each proximity pair's barrier distance D (P,) (m), each robot's share of a pair's barrier (P,) and
        the wall barrier distance (K,) (m); with every robot alike, one share and one wall distance for all,
        as (1,) arrays (the same numbers, kept with _uniform's answer)."""
        uniform = self._uniform(m)
        i = m.near_receiver
        if uniform is not None:  # every robot alike: one barrier distance, even shares
            D = np.empty(len(i))
            D.fill(uniform[0])  # (np.full, without its Python wrapper)
            return D, uniform[1], uniform[2]
        D = np.asarray(barrier_distance(m.radius[i] + m.near_radius, self.margin, self.world, self.limits))
        own_speed = m.max_speed[i]
        total = own_speed + m.near_max_speed
        share = np.divide(own_speed, total, out=np.full(len(i), 0.5), where=total > 0)
        return D, share, np.asarray(self._wall_distance(m.radius[m.wall_receiver]), dtype=float)

    def _robust_constraints(self, m: Measurements) -> tuple[np.ndarray, ...]:
        """_half_planes() under faulty proximity sensing with a robust filter: the barriers tightened by the
        sensing error bound (numpy: each half-plane doubled, below)."""
        gamma = self.gamma
        i = m.near_receiver
        z = m.near_relative_position
        k = m.wall_receiver
        w = m.wall_relative_position
        D, share, rho = self._distances(m)
        zz = dot2(z, z)
        dist = np.sqrt(zz)
        touching = dist < D + 2 * self.lookahead
        ww = dot2(w, w)
        # Faulty sensing (robotsim.faults): the true offset lies within E of the measured one, so the
        # barrier is kept against the nearest point of that disc, |z| - E (docs/safety.md).
        E = m.near_uncertainty
        E_wall = m.wall_uncertainty if m.wall_uncertainty is not None else np.zeros(len(k))
        near = np.maximum(dist - E, 0.0)
        zz = near * near
        wall_near = np.maximum(np.sqrt(ww) - E_wall, 0.0)
        ww = wall_near * wall_near
        robot_b = share * gamma * (zz - D * D) / 2.0
        wall_b = gamma * (ww - rho * rho) / 2.0
        rows = np.concatenate((i, k)).astype(np.int64)
        # The unicycle step bounds u_x alone: z_x u_x + E |u_x| <= b (the worst offset in the disc) is
        # exactly the two half-planes (z_x + E) u_x <= b and (z_x - E) u_x <= b, given as two rows each.
        # (The slide sees them too: z . w + E |w_x| <= b, a robust-leaning steer.)
        shift: np.ndarray = np.concatenate((np.asarray(E, dtype=float), np.asarray(E_wall, dtype=float)))
        normals = np.concatenate((z, w)).reshape(-1, 2)
        plus, minus = normals.copy(), normals.copy()
        plus[:, 0] += shift
        minus[:, 0] -= shift
        rows = np.concatenate((rows, rows))
        normals = np.concatenate((plus, minus))
        bounds = np.concatenate((robot_b, wall_b, robot_b, wall_b))
        order = rows.argsort(kind="stable")  # grouped by robot, once: the compiled filter relies on it
        return rows.take(order), normals.take(order, axis=0), bounds.take(order), D, dist, touching

    def _wall_distance(self, radius: np.ndarray | float) -> np.ndarray | float:
        """The centre-to-surface distance kept from walls and obstacles: radius + margin / 2, or more to absorb
        a quarter of the pair's sampling error (only the robot moves; |z| ~ 2 rho, one robot turning)."""
        return np.sqrt(np.maximum((radius + self.margin / 2.0) ** 2,
                                  radius ** 2 + sampling_margin(self.world, 2 * radius + self.margin, self.limits) / 4))

    def _uniform(self, m: Measurements) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(robot barrier distance, and as (1,) arrays the even share and the wall distance) when all robots
        have one radius and one positive max_speed, else None; worked out once per population (the robots'
        limits change only with it: robots_changed). The arrays are only read (writable all the same: a
        read-only array is another argument type to the compiled filter)."""
        if not self._alike_known:
            r = m.radius
            self._alike, self._alike_known = None, True
            if _alike(r, m.max_speed):
                self._alike = (float(barrier_distance(r[0] + r[0], self.margin, self.world, self.limits)),
                               np.array([0.5]), np.array([float(self._wall_distance(r[0]))]))
        return self._alike

    def __call__(self, m: Measurements, u: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """Filtered commands (N, 2) for nominal commands u (N, 2); `targets` (N, 2), if given, is where each
        robot's controller wants its centre (own body frame), used to tell a packed cluster from a jam.

        The half-planes come from `constraints`; the per-robot work (the slide QP, the deadlock rule, the
        unicycle projection) runs in one compiled pass, robotsim.kernels.filter_commands; this builds its
        inputs and keeps each robot's escape memory."""
        n = m.count
        u = np.ascontiguousarray(u, _FLOAT)
        if len(self._side) != n:
            raise ValueError(f"measurements of {n} robots, a filter for {len(self._side)} (robots_changed tells it)")
        if n == 0:
            self.active_fraction = self.blocked_fraction = 0.0
            return u
        self._step += 1
        if self._step <= self._listen_until:  # listening: u = 0 satisfies every barrier, seen or not
            self.active_fraction = float(np.count_nonzero(np.any(u != 0.0, axis=1))) / n
            self.blocked_fraction = 0.0
            self.relaxed = 0
            return np.zeros((n, 2))
        has_targets = targets is not None
        goals = np.ascontiguousarray(targets, _FLOAT) if has_targets else u
        max_speed = np.ascontiguousarray(m.max_speed, _FLOAT)
        turn_box = self._turn_box
        if turn_box is None or len(turn_box) != n:  # the robots' turn limits change only with the robots
            turn_box = self._turn_box = np.ascontiguousarray(self.lookahead * m.max_turn_rate, _FLOAT)
        out = np.empty((n, 2))
        i, z = _proximity(m)
        rows, normals, bounds, D, dist, touching = self._half_planes(m, i, z)
        changed, blocked, relaxed = _kernels().filter_commands(
            u, goals, has_targets, max_speed, turn_box, rows, np.ascontiguousarray(normals), bounds, i, z, D, dist,
            touching, self.side, self._side, self._until, self._step, self.escape_steps, out)
        self.active_fraction = changed / n
        self.blocked_fraction = blocked / n
        self.relaxed = relaxed
        return out


def _proximity(m: Measurements) -> tuple[np.ndarray, np.ndarray]:
    """The proximity pairs' receivers (P,) and offsets (P, 2) as the compiled filter takes them."""
    return (np.ascontiguousarray(m.near_receiver, _INDEX),
            np.ascontiguousarray(m.near_relative_position, _FLOAT))


def _alike(radius: np.ndarray, max_speed: np.ndarray) -> bool:
    """Whether there are robots and all have one radius and one positive max_speed."""
    return len(radius) > 0 and radius.min() == radius.max() and max_speed.min() == max_speed.max() \
        and max_speed[0] > 0
