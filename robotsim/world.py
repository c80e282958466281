"""The frozen specs of a world: what the world file says, validated, as immutable dataclasses and arrays.

`robotsim.config` builds a `World` from TOML; graph, laws, sensing, safety and the simulation loop read it.
Derived values that several stages need (physics steps per control step, the sensing delay in control steps,
the default look-ahead) are properties beside the data they come from, so no stage climbs to another for them.
This module imports numpy only and nothing of robotsim: every other module may import it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "World",
    "SimSpec",
    "ArenaSpec",
    "RobotSpec",
    "ChannelSpec",
    "GraphSpec",
    "ControllerSpec",
    "TrajectorySpec",
    "SafetySpec",
    "RingSpec",
    "SensingSpec",
    "RenderSpec",
    "RecordSpec",
    "frozen_array",
    "steps_of",
    "GRAPH_KINDS",
    "TRAJECTORY_KINDS",
    "PLACEMENT_KINDS",
    "FAULT_CHANNELS",
    "SAFETY_SENSORS",
    "COMMON_CONTROLLER_KEYS",
]

GRAPH_KINDS = ("explicit", "complete", "ring", "path", "star", "tree", "random", "proximity")
TRAJECTORY_KINDS = ("line", "circle", "figure_eight", "waypoints")
PLACEMENT_KINDS = ("random", "line", "circle", "grid")
FAULT_CHANNELS = ("graph", "all")
SAFETY_SENSORS = ("ring", "camera")  # what the safety filter senses other robots with ([safety] sensor)
COMMON_CONTROLLER_KEYS = ("kind", "gain", "lookahead", "period")  # the [controller] keys every law shares


def frozen_array(values: Any, dtype: Any) -> np.ndarray:
    """A new read-only numpy array of `values` (specs hold only arrays nobody can edit in place)."""
    array = np.array(values, dtype=dtype)
    array.setflags(write=False)
    return array


def steps_of(seconds: float, control_dt: float) -> int:
    """A delay of `seconds` in whole control steps of `control_dt` s: the nearest, at least 1 when it is > 0."""
    if not seconds > 0:
        return 0
    return max(1, int(round(seconds / control_dt)))


@dataclass(frozen=True, kw_only=True)
class SimSpec:
    """Clock: physics step `dt` (s), control period `control_dt` (s, a multiple of dt), `duration` (s)."""

    dt: float = 0.01
    duration: float = 20.0
    control_dt: float = 0.01

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.dt))

    @property
    def control_steps(self) -> int:
        """Control steps in `duration`."""
        return int(round(self.duration / self.control_dt))


@dataclass(frozen=True, kw_only=True)
class ArenaSpec:
    """The arena [0, width] x [0, height] in metres, optional border walls and static disc obstacles."""

    width: float = 10.0
    height: float = 10.0
    walls: bool = True
    obstacles: tuple[tuple[float, float, float], ...] = ()  # (cx, cy, radius), m


@dataclass(frozen=True, kw_only=True)
class ChannelSpec:
    """Each robot's consensus camera channel, as (N,) arrays over receivers (`[robots.camera]`, robotsim.channel).

    `noise` (m) is the Cartesian std per axis of a relative position; a reading's range error has std
    range_noise + range_noise_per_m * d at true distance d (m), its bearing error std `bearing_noise` (rad);
    `outliers` is the probability a reading is wild (uniform over the camera's range and cone); `loss` the mean
    fraction of readings lost, in bursts of `burst` control steps on average (0: independent loss).
    """

    noise: np.ndarray  # m
    range_noise: np.ndarray  # m
    range_noise_per_m: np.ndarray  # m per m
    bearing_noise: np.ndarray  # rad
    outliers: np.ndarray  # probability
    loss: np.ndarray  # mean fraction
    burst: np.ndarray  # control steps; 0 = independent loss


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """All robots as arrays, numbered in file order: positions (N, 2) m, headings (N,) rad, limits per robot.

    `delay` (N,) s is each robot's sensing delay: its group's `delay` (a `[min, max]` range: each robot's own
    draw, robotsim.channel.latencies), else `[sensing] delay`. The camera
    (`[robot.camera]`, `[robots.camera]`): `fov` (N,) rad, the total opening centred on the heading (2 pi: all
    round); `line_of_sight` (N,) whether bodies and obstacles block the view; `camera_range` (N,) m; `channel`
    the errors and loss of each robot's readings.
    """

    positions: np.ndarray
    headings: np.ndarray
    radius: np.ndarray  # m
    max_speed: np.ndarray  # m/s
    max_turn_rate: np.ndarray  # rad/s
    mass: np.ndarray  # kg
    leader_mask: np.ndarray  # bool
    delay: np.ndarray  # s, age of the measurements each robot receives
    fov: np.ndarray  # rad, the camera's total opening (2 pi: all round)
    line_of_sight: np.ndarray  # bool, other bodies and obstacles block the camera
    camera_range: np.ndarray  # m
    channel: ChannelSpec

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])


@dataclass(frozen=True, kw_only=True)
class GraphSpec:
    """The communication graph rule; `edges` rows are [sender, receiver] when directed."""

    kind: str = "complete"
    edges: np.ndarray | None = None  # (E, 2) int
    directed: bool = False
    weights: np.ndarray | None = None  # (E,) positive
    radius: float | None = None  # proximity, m
    p: float | None = None  # random (Erdos-Renyi)
    branching: int = 2  # tree


@dataclass(frozen=True, kw_only=True)
class TrajectorySpec:
    """The leader's reference trajectory (world frame)."""

    kind: str = "line"
    heading: float | None = None  # line, rad (default: the leader's initial heading)
    speed: float | None = None  # line, circle, waypoints, m/s (default: controller speed)
    center: tuple[float, float] | None = None  # circle, figure_eight
    radius: float | None = None  # circle, m
    size: tuple[float, float] | None = None  # figure_eight half-extents (ax, ay), m
    period: float | None = None  # figure_eight, s
    points: tuple[tuple[float, float], ...] = ()  # waypoints
    loop: bool = False  # waypoints


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """The consensus law: the keys every law shares, and the law's own parameters (robotsim.laws)."""

    kind: str = "rendezvous"  # a shipped or registered law's name, or MODULE:NAME
    gain: float = 1.0  # 1/s
    lookahead: float | None = None  # m; point-offset distance (default: half the smallest radius)
    period: float | None = None  # s; sample-and-hold period of discrete-time consensus
    params: dict[str, Any] = field(default_factory=dict)  # the law's declared parameters, validated
    leader: int = -1  # the leader's robot number for laws with a leader, else -1
    trajectory: TrajectorySpec | None = None  # the leader's reference ([leader] trajectory)

    def __getitem__(self, name: str) -> Any:
        """A law parameter's value: `world.controller["speed"]`."""
        return self.params[name]


@dataclass(frozen=True, kw_only=True)
class RingSpec:
    """`[safety.ring]`: the collision ring's own faults (robotsim.faults applies them and their error bound)."""

    noise: float = 0.0  # m, std of each relative position per axis
    delay: float = 0.0  # s, age of every reading
    dropout: float = 0.0  # probability a reading of a robot is lost in a control step


@dataclass(frozen=True, kw_only=True)
class SafetySpec:
    """Decentralised collision avoidance."""

    enabled: bool = True
    margin: float = 0.05  # m
    gamma: float = 5.0  # 1/s, barrier decay rate
    range: float | None = None  # m, proximity sensing radius (default from max_speed and gamma)
    robust: bool = True  # tighten the barriers by the sensing error bound when proximity sensing is faulty
    # what the filter senses robots with: "ring" (all round, within `range`) or "camera" (what each robot's
    # consensus camera sees of them: its range, field of view and line of sight)
    sensor: str = "ring"
    ring: RingSpec = field(default_factory=RingSpec)  # the ring's own faults, as [safety.ring] states them


@dataclass(frozen=True, kw_only=True)
class SensingSpec:
    """What a robot measures of its neighbours."""

    range: float = math.inf  # m
    noise: float = 0.0  # m, std of relative-position noise
    delay: float = 0.0  # s, age of every measurement (a [[robots]] group's `delay` overrides it: RobotSpec.delay)
    dropout: float = 0.0  # probability an edge's measurement is lost in a control step
    faults: str = "graph"  # where noise, delay and dropout apply: "graph" (consensus only) or "all" (+ proximity)


@dataclass(frozen=True, kw_only=True)
class RenderSpec:
    """Video output."""

    width: int = 1280
    height: int = 720
    fps: float = 30.0
    trails: bool = True
    trail_seconds: float = 4.0
    graph: bool = True
    speedup: float = 1.0  # sim seconds per video second
    labels: bool | None = None  # robot numbers on the video; None: on up to 30 robots
    cones: bool | None = None  # each robot's camera cone; None: on when some camera's field of view is under 360
    occluded: bool = False  # also draw the lines of sight a body blocked (dashed)


@dataclass(frozen=True, kw_only=True)
class RecordSpec:
    """What the recorder keeps: every `every`-th control step (`chosen`: decimated by load to fit the
    recorder's memory limit, because the file did not say)."""

    every: int = 1
    chosen: bool = False


@dataclass(frozen=True, kw_only=True)
class World:
    """A validated, immutable world."""

    name: str
    seed: int
    source: str  # the file it came from ("<string>" for loads)
    sim: SimSpec
    arena: ArenaSpec
    robots: RobotSpec
    graph: GraphSpec
    controller: ControllerSpec
    safety: SafetySpec
    sensing: SensingSpec
    render: RenderSpec
    record: RecordSpec = field(default_factory=RecordSpec)

    @property
    def lookahead(self) -> float:
        """The look-ahead distance (m): `[controller] lookahead`, by default half the smallest robot radius."""
        if self.controller.lookahead:
            return self.controller.lookahead
        return 0.5 * (float(np.min(self.robots.radius)) if self.robots.count else 0.1)

    @property
    def has_camera(self) -> bool:
        """Whether some robot's camera sees less than today's all-round sensor: a field of view under 2 pi, line
        of sight, or a camera range below `[sensing] range`."""
        robots = self.robots
        return bool(np.any(robots.fov < 2 * math.pi) or np.any(robots.line_of_sight)
                    or np.any(robots.camera_range < self.sensing.range))

    @property
    def link_loss(self) -> tuple[float, bool]:
        """The largest mean fraction of consensus readings lost (`[sensing] dropout` or a camera's `loss`), and
        whether some robot loses them in bursts."""
        channel = self.robots.channel
        loss = max([self.sensing.dropout, *channel.loss.tolist()])
        return float(loss), bool(np.any((channel.burst > 0) & (channel.loss > 0)))

    @property
    def per_robot_camera(self) -> bool:
        """Whether the sensor must read each robot's camera: has_camera, or some camera range differs from
        `[sensing] range` (a group that sees farther)."""
        return self.has_camera or bool(np.any(self.robots.camera_range != self.sensing.range))

    @property
    def delay_steps(self) -> int:
        """`[sensing] delay` in whole control steps (nearest; at least 1 when a delay is set)."""
        return steps_of(self.sensing.delay, self.sim.control_dt)

    @property
    def robot_delay_steps(self) -> np.ndarray:
        """(N,) int: each robot's sensing delay (`robots.delay`) in whole control steps, rounded as delay_steps."""
        delay = np.asarray(self.robots.delay, dtype=float)
        steps = np.rint(delay / self.sim.control_dt).astype(np.int64)
        return np.where(delay > 0, np.maximum(steps, 1), 0)

    @property
    def period_steps(self) -> int:
        """`[controller] period` in control steps (1: the controller runs every control step)."""
        period = self.controller.period
        if period is None:
            return 1
        return max(1, int(round(period / self.sim.control_dt)))

    @property
    def stem(self) -> str:
        """The file name without directory and extension (for default outputs)."""
        base = os.path.basename(self.source)
        return os.path.splitext(base)[0] or "world"
