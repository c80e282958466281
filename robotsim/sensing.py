"""The sensing layer: the only way controllers learn about the world.

Each robot receives, for each graph in-neighbour within sensing range, the neighbour's position relative to
its own, in its own body frame, and the relative heading (plus what the neighbour reports of itself: its
forward speed, turn rate and speed budget per unit edge weight, gathered only when a reader declares them:
Law.reports, SafetyFilter.reports; REPORTS lists these fields). For collision avoidance it also receives the
relative positions of every robot and wall surface within its safety range, graph neighbour or not.
Nothing absolute is handed out, with one stated exception: a leader that tracks a world-fixed reference
trajectory is given its own pose (it localises itself; followers never are).
Everything is arrays over edges; the neighbour search is a Verlet list (NeighbourList) built from a
cell grid in compiled code, and every query of a step is one compiled pass over it.

Delay (`[sensing] delay = tau`): every graph measurement is tau seconds old, on both ends of the edge, the
standard delayed consensus x_i' = sum_j a_ij (x_j(t - tau) - x_i(t - tau)) (Olfati-Saber and Murray 2004,
stable on undirected graphs for tau < pi / (2 gain lambda_max)). The sensor keeps a ring buffer of the last
round(tau / control_dt) + 1 poses; relative positions and headings are those of the delayed poses, in the
receiver's delayed frame, and `frame_turn` is the receiver's own rotation since then (odometry), so a
controller can express the old vector in its current frame. Collision sensing (the `near_` and `wall_`
fields) is not delayed: delay models the consensus information channel.
Dropout (`[sensing] dropout = p`): each graph measurement (receiver i of sender j) is lost independently with
probability p in every control step, drawn from the sensing random stream.
Cameras (`[robots.camera]`): each receiver measures only the graph in-neighbours within its camera's range,
with some of their body in its field of view and, with line of sight, no other body or obstacle on the centre
line (robotsim.vision); the sensing graph is then directed and changes with the poses. `Sensor.sight` keeps
the edges measured and those a body hid, for observers.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .geometry import dot2, unit_complex, wrap_angle
from .graph import Topology
from .kernels import (
    graph_measurements,
    largest_move_squared,
    pairs_within_radius,
    radius_queries_bounded,
    sensed_measurements,
    smallest_clearance_within,
    wall_offsets,
)
from .kernels import own_motion as own_motion_kernel
from .reports import REPORTS, NotGathered, UndeclaredReport
from .vision import Sight, visible

if TYPE_CHECKING:  # the KD-tree serves only queries beyond the list's cutoff: scipy loads where it is used
    from scipy.spatial import cKDTree

    from .channel import CameraChannel

__all__ = ["Measurements", "Sensor", "NeighbourSearch", "NeighbourList", "own_motion", "NotGathered",
           "UndeclaredReport", "REPORTS", "Sight"]

_NO_EDGES = np.zeros(0, dtype=np.int64)
# the record's array types, as dtype objects (numpy converts a Python type to one on every call)
_FLOAT, _COMPLEX = np.dtype(np.float64), np.dtype(np.complex128)


@dataclass(frozen=True)
class Measurements:
    """What the robots sensed in one control step, as arrays (body frames, SI units).

    Each step's record is new and never written into afterwards, so a law or observer may keep it past the
    step; read it, do not write into it (some arrays are the simulation's own): docs/laws.md, the ownership
    rule."""

    count: int
    # graph in-neighbours: edge e is "receiver[e] measures sender[e]"
    receiver: np.ndarray  # (E,) int
    sender: np.ndarray  # (E,) int
    weight: np.ndarray  # (E,) a_ij
    relative_position: np.ndarray  # (E, 2) m, sender minus receiver, receiver's body frame
    relative_heading_unit: np.ndarray  # (E,) complex, exp(1j (theta_sender - theta_receiver))
    # The neighbour-report fields (REPORTS: sender_speed, sender_turn_rate, sender_budget, near_radius,
    # near_max_speed) are gathered only when a reader declares them (Law.reports, SafetyFilter.reports);
    # undeclared, each holds a NotGathered that raises UndeclaredReport on use.
    sender_speed: np.ndarray  # (E,) m/s, the sender's forward speed (it reports it)
    sender_turn_rate: np.ndarray  # (E,) rad/s, the sender's turn rate (it reports it)
    sender_budget: np.ndarray  # (E,) m/s, the sender's max_speed / in-degree (it reports it)
    in_degree: np.ndarray  # (N,) sum of the weights of each robot's measured in-neighbours
    # proximity (collision avoidance): every robot within the safety range
    near_receiver: np.ndarray  # (P,) int
    near_relative_position: np.ndarray  # (P, 2) m, receiver's body frame
    near_radius: np.ndarray  # (P,) m, the sensed robot's radius
    near_relative_heading_unit: np.ndarray  # (P,) complex, exp(1j (theta_sensed - theta_receiver))
    near_max_speed: np.ndarray  # (P,) m/s, the sensed robot's max_speed (it reports it; 0 = cannot move)
    # walls and obstacles within the safety range: the closest surface point
    wall_receiver: np.ndarray  # (K,) int
    wall_relative_position: np.ndarray  # (K, 2) m, receiver's body frame
    # each robot's own intrinsic quantities (no absolute state)
    radius: np.ndarray  # (N,) m
    max_speed: np.ndarray  # (N,) m/s
    max_turn_rate: np.ndarray  # (N,) rad/s
    speed: np.ndarray  # (N,) m/s, own forward speed (odometry)
    turn_rate: np.ndarray  # (N,) rad/s, own turn rate (gyro)
    leader: int | None = None
    leader_pose: np.ndarray | None = None  # (3,) the leader's own localisation, for its reference only
    frame_turn: np.ndarray | None = None  # (N,) rad, own rotation since the (delayed) measurement; None: no delay
    # odometry: own motion since the previous control step (dx, dy in the previous body frame, dtheta)
    odometry: np.ndarray | None = None  # (N, 3)
    odometry_turn: np.ndarray | None = None  # (N,) complex exp(1j dtheta): the odometry's turn, ready to rotate by
    # faulty proximity sensing (robotsim.faults): how far each near_ / wall_ relative position may be from the
    # truth (m); None: exact
    near_uncertainty: np.ndarray | None = None  # (P,)
    wall_uncertainty: np.ndarray | None = None  # (K,)

    def gathered(self, name: str) -> bool:
        """Whether the report field `name` (REPORTS) was gathered: a reader declared it (else it holds a
        NotGathered, which raises on use)."""
        return not isinstance(getattr(self, name), NotGathered)

    @property
    def edge_count(self) -> int:
        return int(self.receiver.size)

    @classmethod
    def of(cls, fields: dict[str, object]) -> Measurements:
        """The record of `fields`, every field by name: what Measurements(**fields) makes, made the quick way
        (the frozen dataclass's own __init__ sets its 30 fields one object.__setattr__ call at a time, a
        twentieth of a small world's step; this fills the instance's dict at once)."""
        record = object.__new__(cls)
        record.__dict__.update(fields)
        return record

    @functools.cached_property
    def relative_heading(self) -> np.ndarray:
        """(E,) rad in [-pi, pi], theta_sender - theta_receiver (computed on first use: laws that only turn
        vectors between frames need its cosine and sine alone, relative_heading_cs)."""
        return np.angle(self.relative_heading_unit)

    @functools.cached_property
    def near_relative_heading(self) -> np.ndarray:
        """(P,) rad in [-pi, pi], theta_sensed - theta_receiver for the proximity measurements."""
        return np.angle(self.near_relative_heading_unit)

    @property
    def relative_heading_cs(self) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of relative_heading (E,), for every law that turns a neighbour's vector into its own
        frame (the sensor forms them as products of the two robots' compass readings: no trigonometry per
        edge)."""
        return self.relative_heading_unit.real, self.relative_heading_unit.imag


def both_ways(pairs: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(K, 2) unordered pairs as directed edges both ways: receiver (2K,), sender (2K,), sorted by receiver
    then sender (the order every neighbour array here is kept in)."""
    receiver = np.concatenate((pairs[:, 0], pairs[:, 1]))
    sender = np.concatenate((pairs[:, 1], pairs[:, 0]))
    order = (receiver * max(count, 1) + sender).argsort()  # the keys are unique: any sort gives one order
    return receiver[order], sender[order]


class NeighbourSearch:
    """The robots near each other at one instant, shared by proximity graphs, safety sensing and clearance.

    Built from a KD-tree, or (the fast path, `NeighbourList.search`) from a Verlet list's candidate pairs: a
    superset of every pair within `cutoff`, as directed index arrays sorted by receiver, then sender. Queries
    within the cutoff then cost one compiled pass over the candidates, with no tree and no sort, and return
    the same pairs a KD-tree would (distance <= radius, compared as squared distances). The radii a step
    asks for (`radii` as directed neighbours, `pair_radii` as unordered pairs) are answered together by one
    pass, kernels.radius_queries, on the first query of any of them. A query's world offsets are taken from
    the positions only when asked (`neighbours`): the step's own measurements take them as they turn them
    into the receivers' frames (`neighbour_pairs` and `positions`), so the query writes none.
    """

    def __init__(self, positions: np.ndarray, *, candidates: tuple[np.ndarray, np.ndarray] | None = None,
                 cutoff: float = 0.0, tree: cKDTree | None = None, radii: tuple[float, ...] = (),
                 pair_radii: tuple[float, ...] = ()) -> None:
        self.positions = positions
        self._tree = tree
        self._candidates = candidates
        self.cutoff = cutoff if candidates is not None else 0.0  # m, queries up to here use the candidates
        # the step's own queries, answered in one pass on first use: {radius: wants unordered pairs too}
        self._planned = _planned_queries(tuple(radii), tuple(pair_radii), self.cutoff) if radii or pair_radii \
            else {}
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # {radius: (receiver, sender)}
        self._offsets: dict[float, np.ndarray] = {}  # {radius: (K, 2) world offsets}, made when asked
        self._pair_cache: dict[float, np.ndarray] = {}
        # directed rows of a pairs query, not cut out of the query's arrays until asked: (arrays, first, stop)
        self._uncut: dict[float, tuple[np.ndarray, np.ndarray, int, int]] = {}

    @property
    def tree(self) -> cKDTree | None:
        """A KD-tree of the positions (built on first use: the Verlet path rarely needs one)."""
        if self._tree is None and len(self.positions):
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.positions)
        return self._tree

    def _query(self, radii: dict[float, bool]) -> None:
        """Answer the queries `radii` ({radius: unordered pairs too}) from the candidates, in one pass."""
        if self._candidates is None:
            raise ValueError("candidate queries need candidates (NeighbourList.search)")
        receiver, sender = self._candidates
        order, limits, once = _query_plan(tuple(radii.items()))
        queries = len(order)
        rows = np.empty(2 * queries + 2, dtype=np.int64)  # each query's first row, then its first pair
        near_receiver, near_sender, pairs = radius_queries_bounded(self.positions, receiver, sender, limits, once,
                                                                   rows)
        bounds = rows.tolist()  # (Python ints: slicing by them is quicker than by numpy's)
        cache = self._cache
        for k, radius in enumerate(order):
            a, b = bounds[k], bounds[k + 1]
            if radii[radius]:  # asked for its pairs (the contact reach): its directed rows are cut when asked
                self._pair_cache[radius] = pairs[bounds[queries + 1 + k]:bounds[queries + 2 + k]]
                self._uncut[radius] = (near_receiver, near_sender, a, b)
            else:
                cache[radius] = near_receiver[a:b], near_sender[a:b]

    def _answered(self, radius: float, pairs: bool) -> None:
        """Run the step's planned queries if `radius` is one of them, else this query alone."""
        if radius in self._planned and (self._planned[radius] or not pairs):
            planned, self._planned = self._planned, {}
            self._query(planned)
        answered = radius in self._pair_cache if pairs else (radius in self._cache or radius in self._uncut)
        if not answered:
            self._query({radius: pairs})

    def neighbour_pairs(self, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Directed pairs within `radius` (m), both ways: receiver (K,), sender (K,) sorted by receiver then
        sender (their world offsets: `neighbours`)."""
        hit = self._cache.get(radius)
        if hit is not None:
            return hit
        if self._candidates is not None and radius <= self.cutoff:
            if radius not in self._uncut:
                self._answered(radius, False)
            uncut = self._uncut.pop(radius, None)
            if uncut is not None:  # a pairs query's directed rows, cut now
                receiver, sender, a, b = uncut
                self._cache[radius] = receiver[a:b], sender[a:b]
            return self._cache[radius]
        hit = both_ways(self._tree_pairs(radius), len(self.positions))
        self._cache[radius] = hit
        return hit

    def neighbours(self, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """neighbour_pairs(radius) and their offsets (K, 2) = position[sender] - position[receiver] (world
        frame, m), taken from the positions on first ask."""
        receiver, sender = self.neighbour_pairs(radius)
        offset = self._offsets.get(radius)
        if offset is None:
            offset = self.positions.take(sender, axis=0) - self.positions.take(receiver, axis=0)
            self._offsets[radius] = offset
        return receiver, sender, offset

    def pairs(self, radius: float) -> np.ndarray:
        """(K, 2) unordered pairs i < j closer than `radius` (m)."""
        if self._candidates is not None and 0 < radius <= self.cutoff:
            hit = self._pair_cache.get(radius)
            if hit is None:
                self._answered(radius, True)
                hit = self._pair_cache[radius]
            return hit
        return self._tree_pairs(radius)

    def candidates_within(self, reach: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The Verlet list's candidate pairs (receiver, sender) sorted by receiver, a superset of every pair
        within `reach` (m) of the search's positions, when the cutoff covers `reach`; else None."""
        if self._candidates is None or not reach <= self.cutoff:
            return None
        return self._candidates

    def smallest_gap_within_cutoff(self, positions: np.ndarray, radii: np.ndarray) -> float | None:
        """The smallest gap (m) at `positions` (N, 2) between the robots of the pairs within the cutoff (at the
        search's own positions), as physics.clearance over pairs(cutoff) gives it; None when no pair is
        within (or there are no candidates). One compiled pass over the candidates: no query's arrays."""
        if self._candidates is None or not self.cutoff > 0:
            return None
        receiver, sender = self._candidates
        found, gap = smallest_clearance_within(self.positions, positions, radii, receiver, sender,
                                               self.cutoff * self.cutoff)
        return float(gap) if found else None

    def _tree_pairs(self, radius: float) -> np.ndarray:
        if len(self.positions) < 2 or not radius > 0:
            return np.zeros((0, 2), dtype=np.int64)
        if not math.isfinite(radius):
            i, j = np.triu_indices(len(self.positions), k=1)
            return np.stack((i, j), axis=1)
        tree = self.tree
        if tree is None:  # no positions (handled above); keeps the type checker's None out
            return np.zeros((0, 2), dtype=np.int64)
        return tree.query_pairs(radius, output_type="ndarray").astype(np.int64)


class NeighbourList:
    """A Verlet neighbour list, as molecular-dynamics codes keep one: every pair within cutoff + skin.

    It is rebuilt (one compiled pass: kernels.pairs_within_radius, every pair or a cell grid) only once some
    robot has moved more than skin / 2 since the last build: until then no pair can have come from beyond
    cutoff + skin to within cutoff, so queries within the cutoff are exact. At 0.5 m/s and a 0.4 m skin that
    is a rebuild every 40 control steps of 0.01 s.
    `radii` and `pair_radii` (m) are the queries every step asks (NeighbourSearch answers them in one pass).
    """

    def __init__(self, cutoff: float, skin: float, *, radii: tuple[float, ...] = (),
                 pair_radii: tuple[float, ...] = ()) -> None:
        self.cutoff = float(cutoff)  # m
        self.skin = float(skin)  # m
        self.radii = tuple(radii)
        self.pair_radii = tuple(pair_radii)
        self.rebuilds = 0
        self._anchor: np.ndarray | None = None  # positions at the last build
        # the candidate pairs (K,) each, int32 (kernels.pairs_within_radius): kept between rebuilds
        self._receiver = self._sender = np.zeros(0, dtype=np.int32)

    @property
    def candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """The kept candidate pairs, directed, as int32 receiver (K,) and sender (K,) sorted by receiver."""
        return self._receiver, self._sender

    def search(self, positions: np.ndarray) -> NeighbourSearch:
        """The neighbour search for `positions` (N, 2), from the list (rebuilt if some robot moved too far)."""
        n = len(positions)
        if n < 2 or not (math.isfinite(self.cutoff) and self.cutoff > 0):
            return NeighbourSearch(positions)
        anchor = self._anchor
        moved = np.inf
        if anchor is not None and anchor.shape == positions.shape:
            moved = largest_move_squared(positions, anchor)
        if not moved <= (0.5 * self.skin) ** 2:
            if not np.isfinite(positions).all():  # as a KD-tree would refuse them
                raise ValueError("robot positions must be finite (a nan or inf position)")
            self._receiver, self._sender = pairs_within_radius(positions, self.cutoff + self.skin)
            self._anchor = positions.copy()
            self.rebuilds += 1
        return NeighbourSearch(positions, candidates=(self._receiver, self._sender), cutoff=self.cutoff,
                               radii=self.radii, pair_radii=self.pair_radii)


@functools.lru_cache(maxsize=64)
def _planned_queries(radii: tuple[float, ...], pair_radii: tuple[float, ...], cutoff: float) -> dict[float, bool]:
    """{radius: wants unordered pairs too} of the step's queries within `cutoff` (m), in the order asked (the
    same few every step: worked out once, and shared: never edited)."""
    planned: dict[float, bool] = {}
    for radius in radii:
        if 0 < radius <= cutoff:
            planned[float(radius)] = False
    for radius in pair_radii:
        if 0 < radius <= cutoff:
            planned[float(radius)] = True
    return planned


@functools.lru_cache(maxsize=64)
def _query_plan(radii: tuple[tuple[float, bool], ...]) -> tuple[tuple[float, ...], np.ndarray, np.ndarray]:
    """The radii (m), their squares and whether each wants unordered pairs, as kernels.radius_queries takes
    them (the same few queries every step: made once)."""
    order = tuple(radius for radius, _ in radii)
    limits = np.array([radius * radius for radius in order], dtype=float)
    once = np.array([pairs for _, pairs in radii], dtype=np.bool_)
    limits.setflags(write=False)
    once.setflags(write=False)
    return order, limits, once


def _empty(shape: int | tuple[int, ...], dtype: type | np.dtype = float) -> np.ndarray:
    return np.zeros(shape, dtype=dtype)


def own_motion(before: np.ndarray, compass_before: np.ndarray, poses: np.ndarray, compass: np.ndarray,
               velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What each robot senses of its own motion, in one compiled pass: (N,) forward speeds (m/s) from
    `velocities` (N, 3) along `compass` (N,) exp(1j heading) of `poses`; and since `before` (N, 3) poses
    (with their compass), (N, 3) dx, dy in the earlier frame and dtheta, and (N,) exp(1j dtheta) (a product
    of the two compass readings: no trigonometry)."""
    n = len(poses)
    speeds, odometry, turn = np.empty(n), np.empty((n, 3)), np.empty(n, dtype=np.complex128)
    own_motion_kernel(before, poses, compass_before, compass, velocities, True, odometry, turn, speeds)
    return speeds, odometry, turn


class _Sensed(NamedTuple):
    """The state a step's graph measurements are taken of: the delayed one with a delay, else the present."""

    poses: np.ndarray  # (N, 3)
    speeds: np.ndarray  # (N,)
    turn_rates: np.ndarray | None  # (N,)
    frame_turn: np.ndarray | None  # (N,) rad, each robot's own rotation since then; None without delay
    compass_now: np.ndarray  # (N,) exp(1j heading) now
    compass: np.ndarray  # (N,) exp(1j heading) of the sensed poses
    delayed: bool


class Sensor:
    """Turns true poses into per-robot measurements (seeded noise), for one world.

    A step's graph measurements go through named stages (`measure`): the state sensed (`_sensed`: delayed or
    now), the edges in range (`_in_range`), in each camera's view (`_in_view`: field of view and line of sight,
    robotsim.vision), the channel's loss (`_lose`), the measurement in each receiver's frame, the channel's
    errors (`_perturb`), and the record (`_record`). `sight` is the last step's Sight."""

    def __init__(self, *, sensing_range: float, noise: float, safety_range: float, graph_radius: float | None,
                 arena_size: tuple[float, float] | None, obstacles: tuple[tuple[float, float, float], ...],
                 rng: np.random.Generator, delay_steps: int = 0, dropout: float = 0.0,
                 robot_delay_steps: np.ndarray | None = None, cameras: bool = False,
                 channel: CameraChannel | None = None) -> None:
        self.sensing_range = sensing_range
        self.noise = noise
        self.safety_range = safety_range
        self.graph_radius = graph_radius  # proximity graphs only
        self.arena_size = arena_size  # None when there are no walls
        self.obstacles = np.array(obstacles, dtype=float).reshape(-1, 3)
        self._arena = np.array(arena_size if arena_size is not None else (0.0, 0.0), dtype=float)  # m, the walls'
        self.rng = rng
        self.delay_steps = int(delay_steps)  # control steps of measurement age (the largest, per robot)
        # (N,) each receiver's own delay in control steps (`[[robots]] delay`), None when they are all equal
        delays = None if robot_delay_steps is None else np.asarray(robot_delay_steps, dtype=np.int64)
        self.robot_delay_steps = None if delays is None or len(set(delays.tolist())) <= 1 else delays
        if self.robot_delay_steps is not None:
            self.delay_steps = max(self.delay_steps, int(self.robot_delay_steps.max()))
        self.dropout = float(dropout)  # probability a graph measurement is lost per control step
        # its own stream, so switching dropout on does not change the noise sequence
        seed_seq = getattr(rng.bit_generator, "seed_seq", None)
        self.dropout_rng = np.random.Generator(np.random.PCG64(seed_seq.spawn(1)[0])) \
            if dropout > 0 and isinstance(seed_seq, np.random.SeedSequence) else rng
        # whether `measure` reads each receiver's camera (fov, line_of_sight, camera_range): some camera differs
        # from the all-round sensor of `[sensing] range` (World.per_robot_camera)
        self.cameras = bool(cameras)
        # each receiver's camera errors and loss (robotsim.channel); None: [sensing] noise and dropout alone
        self.channel = channel
        self._step: int | None = None  # the control step being sensed (remember), which bursts are counted in
        self._history: np.ndarray | None = None  # (delay_steps + 1, N, 5): x, y, heading, speed, turn rate
        self._history_step = -1
        self.reports: frozenset[str] = frozenset(REPORTS)  # the report fields gathered (declare() sets them)
        self._absent: dict[str, NotGathered] = {}
        self._occluded: tuple[np.ndarray, np.ndarray] = (_NO_EDGES, _NO_EDGES)  # this step's, for `sight`
        # what the cameras of this population are: (N,) half openings (rad), whether some has line of sight,
        # whether all see all round, the blocker reach (m); worked out on first use, void when robots change
        self._camera: tuple[np.ndarray, bool, bool, float] | None = None
        self._seen: tuple[np.ndarray, np.ndarray] = (_NO_EDGES, _NO_EDGES)  # the last measure's edges, for `sight`
        self._walls = arena_size is not None  # whether the arena has walls (the kernel's flag)
        self._reach = float(safety_range)  # m, the walls' and obstacles' reach (the kernel's float)

    @property
    def sight(self) -> Sight:
        """The edges measured and occluded in the last measure (none before the first)."""
        return Sight(*self._seen, *self._occluded)

    def declare(self, reports: frozenset[str], reader: str) -> None:
        """Gather only the report fields `reports` (of REPORTS) from now on; the others hold a NotGathered that
        names `reader` (e.g. "law Rendezvous") when used."""
        unknown = sorted(set(reports) - set(REPORTS))
        if unknown:
            raise ValueError(f"{reader}: {', '.join(unknown)} not a report field ({', '.join(REPORTS)})")
        self.reports = frozenset(reports)
        self._absent = {name: NotGathered(name, reader) for name in REPORTS if name not in self.reports}

    def robots_changed(self, count: int) -> None:
        """Robots were added or removed: the delay's past starts again from the next state (the present)."""
        self._history = None
        self._camera = None
        self._seen = self._occluded = (_NO_EDGES, _NO_EDGES)
        if self.channel is not None:
            self.channel.robots_changed(count)

    def blocker_reach(self, radius: np.ndarray, line_of_sight: np.ndarray, camera_range: np.ndarray) -> float:
        """m, how far from a robot with line of sight another body may block one of its edges: sqrt(R^2 +
        r_max^2) for its longest edge R (its camera range, or the proximity graph's radius) and the largest
        radius r_max; 0 when no camera has line of sight, inf when a range is unlimited. A neighbour search
        whose cutoff covers it serves as the blocking bodies' candidates (Simulation.neighbour_list)."""
        if not self.cameras or not len(radius) or not np.any(line_of_sight):
            return 0.0
        longest = float(np.max(np.asarray(camera_range)[np.asarray(line_of_sight, dtype=bool)]))
        if self.graph_radius is not None:
            longest = min(longest, self.graph_radius)
        return math.hypot(longest, float(np.max(radius)))

    def remember(self, step: int, poses: np.ndarray, speeds: np.ndarray,
                 turn_rates: np.ndarray | None = None) -> None:
        """Keep the state of control step `step` in the delay ring buffer (once per step; no-op without delay)."""
        self._step = step
        if self.delay_steps <= 0 or step == self._history_step:
            return
        state = np.column_stack((poses, speeds, np.zeros(len(poses)) if turn_rates is None else turn_rates))
        slots = self.delay_steps + 1
        if self._history is None or step < self._history_step:  # the first step (or a reset): the past is now
            self._history = np.repeat(state[None], slots, axis=0)
        self._history[step % slots] = state
        self._history_step = step

    def delayed(self, poses: np.ndarray, speeds: np.ndarray, turn_rates: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Poses, speeds and turn rates of `delay_steps` control steps ago (the current ones without delay)."""
        if self.delay_steps <= 0 or self._history is None:
            return poses, speeds, turn_rates
        old = self._history[(self._history_step - self.delay_steps) % (self.delay_steps + 1)]
        return old[:, :3], old[:, 3], old[:, 4]

    def topology(self, search: NeighbourSearch, static: Topology | None) -> Topology:
        """The graph at this instant: the static one, or the proximity graph of the current positions."""
        if static is not None:
            return static
        if self.graph_radius is None:
            raise ValueError("a proximity graph needs graph_radius")
        receiver, sender = search.neighbour_pairs(self.graph_radius)
        weight = np.empty(len(sender))
        weight.fill(1.0)  # (np.ones, without its Python wrapper)
        return Topology(len(search.positions), sender, receiver, weight, False)

    def measure(self, poses: np.ndarray, speeds: np.ndarray, topology: Topology, search: NeighbourSearch, *,
                turn_rates: np.ndarray | None = None,
                radius: np.ndarray, max_speed: np.ndarray, max_turn_rate: np.ndarray,
                leader: int | None = None,
                odometry: np.ndarray | None = None, compass: np.ndarray | None = None,
                odometry_turn: np.ndarray | None = None, graph_of_search: bool = False,
                fov: np.ndarray | None = None, line_of_sight: np.ndarray | None = None,
                camera_range: np.ndarray | None = None) -> Measurements:
        """All measurements for one control step (`compass`: exp(1j heading) of `poses`, if known already).

        `graph_of_search`: `topology` is this sensor's proximity graph of `search` (Sensor.topology), whose
        positions are those of `poses`: its edges are then within the graph radius, and without delay need
        no range check when that radius is within the sensing range. `fov` (N,) rad, `line_of_sight` (N,) and
        `camera_range` (N,) m are each receiver's camera, read when the sensor has `cameras`: a graph edge out
        of its receiver's range, cone or line of sight is not measured (a robot that sees no one has no rows)."""
        n = len(poses)
        sensed = self._sensed(poses, speeds, turn_rates, compass)
        camera = (fov, line_of_sight, camera_range) if self.cameras and fov is not None \
            and line_of_sight is not None and camera_range is not None else None
        receiver, sender, weight = self._in_range(sensed, topology, graph_of_search,
                                                  None if camera is None else camera[2])
        self._occluded = (_NO_EDGES, _NO_EDGES)
        if camera is not None:
            receiver, sender, weight = self._in_view(sensed, receiver, sender, weight, radius, *camera, search)
        receiver, sender, weight = self._lose(receiver, sender, weight)
        # world offsets (from the positions) into each receiver's frame, exp(1j (theta_j - theta_i)) and the
        # in-degrees, one compiled pass over the edges; the proximity pairs' and the walls' the same way, in
        # the same call (kernels.sensed_measurements), into the arrays of the record made here.
        near_receiver, near_sender = search.neighbour_pairs(self.safety_range)
        weight = np.ascontiguousarray(weight, _FLOAT)
        edges, pairs = len(receiver), len(near_receiver)
        relative_position, heading_unit = np.empty((edges, 2)), np.empty(edges, _COMPLEX)
        budget, in_degree = np.empty(n), np.empty(n)
        near_relative, near_heading_unit = np.empty((pairs, 2)), np.empty(pairs, _COMPLEX)
        wall_receiver, wall_relative = sensed_measurements(
            sensed.poses[:, :2], sensed.compass, receiver, sender, weight, max_speed, search.positions,
            sensed.compass_now, near_receiver, near_sender, poses[:, :2], self._arena, self._walls,
            self._reach, self.obstacles, relative_position, heading_unit, budget, in_degree, near_relative,
            near_heading_unit)
        frame_turn = sensed.frame_turn
        if self.robot_delay_steps is not None and len(self.robot_delay_steps) == n and self._history is not None \
                and self._history.shape[1] == n:
            relative_position, heading_unit, budget, in_degree, frame_turn = self._per_robot_delay(
                poses, receiver, sender, weight, max_speed)
        relative_position = self._perturb(relative_position, receiver, sender)
        self._seen = (receiver, sender)
        fields: dict[str, object] = {
            "count": n,
            "receiver": receiver, "sender": sender, "weight": weight,
            "relative_position": relative_position, "relative_heading_unit": heading_unit, "in_degree": in_degree,
            "near_receiver": near_receiver, "near_relative_position": near_relative,
            "near_relative_heading_unit": near_heading_unit,
            "wall_receiver": wall_receiver, "wall_relative_position": wall_relative,
            "radius": radius, "max_speed": max_speed, "max_turn_rate": max_turn_rate, "speed": speeds,
            "turn_rate": np.zeros(n) if turn_rates is None else turn_rates,
            "leader": leader, "leader_pose": poses[leader].copy() if leader is not None and 0 <= leader < n else None,
            "frame_turn": frame_turn, "odometry": odometry,
            "odometry_turn": odometry_turn, "near_uncertainty": None, "wall_uncertainty": None,
        }
        self._gather_reports(fields, sensed, budget, sender, near_sender, radius, max_speed)
        return Measurements.of(fields)

    def _sensed(self, poses: np.ndarray, speeds: np.ndarray, turn_rates: np.ndarray | None,
                compass: np.ndarray | None) -> _Sensed:
        """The state measured this step (`delay_steps` old, else now) and both instants' compass readings:
        each robot's own compass as a unit complex number, once per robot, so that every frame change is a
        gather and one complex product per edge, no trigonometry per edge."""
        compass_now = unit_complex(poses[:, 2]) if compass is None else compass
        if self.delay_steps <= 0:
            return _Sensed(poses, speeds, turn_rates, None, compass_now, compass_now, False)
        sensed_poses, sensed_speeds, sensed_turn_rates = self.delayed(poses, speeds, turn_rates)
        frame_turn = np.asarray(wrap_angle(poses[:, 2] - sensed_poses[:, 2])).reshape(-1)
        compass_sensed = unit_complex(sensed_poses[:, 2])
        return _Sensed(sensed_poses, sensed_speeds, sensed_turn_rates, frame_turn, compass_now, compass_sensed, True)

    def _in_range(self, sensed: _Sensed, topology: Topology, graph_of_search: bool,
                  camera_range: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The graph edges whose sender (at the sensed instant) is within its receiver's range: `[sensing] range`,
        or each receiver's `camera_range` (N,) m when given. A proximity graph of this step's search without
        delay is within its radius already: no check when that radius is within every range."""
        receiver, sender, weight = topology.receiver, topology.sender, topology.weight
        shortest = self.sensing_range if camera_range is None else float(np.min(camera_range, initial=math.inf))
        if not math.isfinite(shortest) or (graph_of_search and not sensed.delayed and self.graph_radius is not None
                                           and self.graph_radius <= shortest):
            return receiver, sender, weight
        positions = sensed.poses[:, :2]
        world_offset = positions.take(sender, axis=0) - positions.take(receiver, axis=0)
        limit = self.sensing_range ** 2 if camera_range is None else np.square(camera_range).take(receiver)
        seen = dot2(world_offset, world_offset) <= limit
        if seen.all():
            return receiver, sender, weight
        kept = seen.nonzero()[0]
        return receiver[kept], sender[kept], weight[kept]

    def _in_view(self, sensed: _Sensed, receiver: np.ndarray, sender: np.ndarray, weight: np.ndarray,
                 radius: np.ndarray, fov: np.ndarray, line_of_sight: np.ndarray, camera_range: np.ndarray,
                 search: NeighbourSearch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges in range that each receiver's camera sees at the sensed instant (robotsim.vision.visible:
        some of the sender's body in the cone, and the centre line clear of other bodies and obstacles for a
        camera with line of sight); the edges in the cone but blocked are kept for `sight`. The blocking bodies
        come from this step's neighbour search (without delay: its positions are the sensed ones)."""
        camera = self._camera
        if camera is None or len(camera[0]) != len(fov):
            camera = self._camera = (0.5 * fov, bool(np.any(line_of_sight)), bool(np.all(fov >= 2 * math.pi)),
                                     self.blocker_reach(radius, line_of_sight, camera_range))
        half_fov, some_line_of_sight, all_round, reach = camera
        if not len(receiver) or (all_round and not some_line_of_sight):
            return receiver, sender, weight
        in_view, blocked = visible(sensed.poses[:, :2], sensed.compass, radius, receiver, sender, half_fov,
                                   line_of_sight, obstacles=self.obstacles,
                                   search=None if sensed.delayed else search,
                                   reach=reach if math.isfinite(reach) else None)
        hidden = (in_view & blocked).nonzero()[0]
        if len(hidden):
            self._occluded = (receiver[hidden], sender[hidden])
        kept = (in_view & ~blocked).nonzero()[0]
        if len(kept) == len(receiver):
            return receiver, sender, weight
        return receiver[kept], sender[kept], weight[kept]

    # The channel: what of the seen edges is lost (`_lose`, before the measurement: the in-degrees count only
    # what arrives) and how each reading errs (`_perturb`). Each draws from its own stream, in a fixed order
    # per step, so a world's bits depend only on its seed. With a CameraChannel (robotsim.channel) each
    # receiver's camera decides: independent or bursty loss, range-and-bearing errors, Cartesian noise, wild
    # readings; the loss and the Cartesian noise draw from the streams `[sensing] dropout` and `noise` use.
    def _lose(self, receiver: np.ndarray, sender: np.ndarray, weight: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges whose reading arrives: each lost independently with probability `dropout`, or as the
        receiver's camera channel loses it (independently or in bursts, per pair)."""
        if self.channel is not None:
            lost = self.channel.lost(receiver, sender, self._step)
            if lost is None:
                return receiver, sender, weight
            kept = (~lost).nonzero()[0]
            return receiver[kept], sender[kept], weight[kept]
        if self.dropout > 0 and len(receiver):
            kept = (self.dropout_rng.random(len(receiver)) >= self.dropout).nonzero()[0]
            return receiver[kept], sender[kept], weight[kept]
        return receiver, sender, weight

    def _perturb(self, relative_position: np.ndarray, receiver: np.ndarray, sender: np.ndarray  # noqa: ARG002
                 ) -> np.ndarray:
        """The readings with their errors: Cartesian Gaussian noise of std `noise` (m) per axis, or the
        receiver's camera channel's errors (CameraChannel.readings)."""
        if self.channel is not None:
            return self.channel.readings(receiver, relative_position)
        if self.noise > 0 and len(receiver):
            return relative_position + self.rng.normal(0.0, self.noise, size=relative_position.shape)
        return relative_position

    def _gather_reports(self, fields: dict[str, object], sensed: _Sensed, budget: np.ndarray, sender: np.ndarray,
                        near_sender: np.ndarray, radius: np.ndarray, max_speed: np.ndarray) -> None:
        """What each neighbour reports of itself (REPORTS), per edge or pair, for the declared fields only; the
        undeclared ones hold their NotGathered."""
        reports = self.reports
        fields.update(self._absent)
        if "sender_speed" in reports or "sender_turn_rate" in reports:
            speeds, turn_rates = sensed.speeds, sensed.turn_rates
            if turn_rates is None:
                turn_rates = np.zeros(len(speeds))
            if sensed.delayed:  # the delay ring buffer's rows are written over later: the record's own
                speeds, turn_rates = np.array(speeds, dtype=float), np.array(turn_rates, dtype=float)
            if "sender_speed" in reports:
                fields["sender_speed"] = speeds.take(sender)
            if "sender_turn_rate" in reports:
                fields["sender_turn_rate"] = turn_rates.take(sender)
        if "sender_budget" in reports:
            fields["sender_budget"] = budget.take(sender)
        if "near_radius" in reports:
            fields["near_radius"] = radius.take(near_sender)
        if "near_max_speed" in reports:
            fields["near_max_speed"] = max_speed.take(near_sender)

    def _per_robot_delay(self, poses: np.ndarray, receiver: np.ndarray, sender: np.ndarray, weight: np.ndarray,
                         max_speed: np.ndarray) -> tuple[np.ndarray, ...]:
        """The graph measurements with each receiver's own delay d_i: both ends of its edges d_i steps old, in
        its frame of then, x_j(t - tau_i) - x_i(t - tau_i). One pass of the graph kernel over the robots' states
        stacked once per distinct delay, each edge reading the copy of its receiver's delay."""
        n, delays, slots = len(poses), self.robot_delay_steps, self.delay_steps + 1
        assert delays is not None and self._history is not None
        distinct, group = np.unique(delays, return_inverse=True)
        past = self._history[(self._history_step - distinct) % slots]  # (G, N, 5)
        stacked = past[:, :, :3].reshape(-1, 3)
        compass = unit_complex(stacked[:, 2])
        offset = (group * n)[receiver]  # the receiver's copy, for both ends of its edges
        relative, heading, _, in_degree = graph_measurements(
            np.ascontiguousarray(stacked[:, :2]), compass, receiver + offset, sender + offset,
            weight, np.tile(max_speed, len(distinct)), n * len(distinct))
        in_degree = in_degree.reshape(len(distinct), n).sum(axis=0)
        budget = np.divide(max_speed, in_degree, out=np.full(n, np.inf), where=in_degree > 0)
        own_then = past[group, np.arange(n), 2]
        frame_turn = np.asarray(wrap_angle(poses[:, 2] - own_then)).reshape(-1)
        return relative, heading, budget, in_degree, frame_turn

    def walls(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest wall and obstacle surface points within the safety range: (K,) robot, (K, 2) world offset
        (one compiled pass over robots: most robots of a large arena are far from every wall)."""
        if self.arena_size is None and not len(self.obstacles):
            return _empty(0, np.int64), _empty((0, 2))
        return wall_offsets(positions, self._arena, self.arena_size is not None, float(self.safety_range),
                            self.obstacles)
