"""The step state: every per-robot array of a running world in one table, and the read-only view observers get.

`RobotState` is the table: one row per robot of pose, velocity, radius, speed limits, mass, leader mask, id
and last command, laid out as arrays over robots (a batch of worlds or a multi-core step would add a leading
axis or split the rows; nothing here assumes one process). Rows are added and removed in one place,
`RobotState.add` and `RobotState.remove`, which also tell every stage that keeps per-robot memory of its
own (the law's state arrays, the sensor's delay history, the safety filter's escape sides, the faulty
proximity channel's history) through the `PerRobot` hooks, so that nothing detects a new population by
comparing array shapes.

`StepCache` keeps what several readers derive from one state (the compass of the poses, read-only views,
the disagreement, the cluster radius) with explicit invalidation: `moved()` whenever poses or velocities
change, `commanded()` whenever the commands change, `robots_changed()` whenever rows or limits change. It
never relies on an array keeping its identity.

`StateView` is what observers (metrics, the recorder, the renderer's scene, the notebook, sweep tasks, the
observers of `Simulation.run`) receive: read-only properties over the running simulation, typed by
`StepSource`, so that observers never import the simulation (and cannot write into it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ._lazy import kernels as _kernels
from .geometry import hex_packing_radius, unit_complex
from .laws import Group

if TYPE_CHECKING:
    from .graph import GraphReport, Topology
    from .laws import Law
    from .sensing import NeighbourSearch, Sensor
    from .vision import Sight
    from .world import RobotSpec, World

__all__ = ["RobotState", "PerRobot", "StepCache", "StateView", "StepSource", "Observer", "CLUSTER_FACTOR",
           "cluster_base_radius", "read_only"]

CLUSTER_FACTOR = 1.5  # cluster radius allowed, in hexagonal-packing radii


def cluster_base_radius(count: int, radius: np.ndarray, margin: float, safety_enabled: bool) -> float:
    """The hexagonal-packing radius (m) of `count` discs of the mean radius, each with half the safety margin
    when the filter is on: the one base of both the convergence test and the summary's `cluster_ratio`."""
    if count == 0:
        return 0.0
    r = float(np.mean(radius)) + (margin / 2 if safety_enabled else 0.0)
    return hex_packing_radius(count, r)


def read_only(array: np.ndarray) -> np.ndarray:
    """A view of `array` that cannot be written through."""
    view = array.view()
    view.setflags(write=False)
    return view


class PerRobot(Protocol):
    """A stage's own per-robot memory, resized with the table (RobotState.add / remove call these)."""

    def robots_changed(self, count: int) -> None:
        """Rows were added or removed: `count` robots now, renumbered; memory of the old rows is void."""


_ROW_DEFAULTS = {"speed_command": 0.0, "turn_command": 0.0, "leader_mask": False,
                 "fov": 2 * np.pi, "line_of_sight": False, "camera_range": np.inf}  # an all-round camera


class RobotState:
    """The per-robot arrays of one world, first axis = robots; resized only by `add` and `remove`."""

    ROWS = ("radius", "max_speed", "max_turn_rate", "mass", "leader_mask", "ids", "speed_command", "turn_command",
            "fov", "line_of_sight", "camera_range")

    def __init__(self, robots: RobotSpec, poses: np.ndarray, velocities: np.ndarray) -> None:
        self.radius = robots.radius.copy()  # (N,) m
        self.max_speed = robots.max_speed.copy()  # (N,) m/s
        self.max_turn_rate = robots.max_turn_rate.copy()  # (N,) rad/s
        self.mass = robots.mass.copy()  # (N,) kg
        self.leader_mask = robots.leader_mask.copy()  # (N,) bool
        self.ids = np.arange(robots.count)  # (N,) each robot's id (kept when others are removed)
        self.next_id = robots.count
        self.speed_command = np.zeros(robots.count)  # (N,) m/s, the last forward speed commanded
        self.turn_command = np.zeros(robots.count)  # (N,) rad/s, the last turn rate commanded
        self.fov = robots.fov.copy()  # (N,) rad, each camera's opening (robotsim.vision)
        self.line_of_sight = robots.line_of_sight.copy()  # (N,) bool
        self.camera_range = robots.camera_range.copy()  # (N,) m
        self.poses = poses  # (N, 3) x, y, heading (m, m, rad), as the physics last read them
        self.velocities = velocities  # (N, 3) vx, vy, omega
        self.parts: list[PerRobot] = []  # stages with per-robot memory of their own, told of every resize
        self.cache = StepCache()

    @property
    def count(self) -> int:
        return len(self.radius)

    def set_motion(self, poses: np.ndarray, velocities: np.ndarray) -> None:
        """The robots' poses and velocities now (a physics read); what was derived from the last ones goes.

        The arrays are replaced here and never written into (nor is the compass, remade on demand), so a
        reference to them is a snapshot of this state (the odometry's anchor keeps one)."""
        self.poses, self.velocities = poses, velocities
        self.cache.moved()

    def set_commands(self, speed: np.ndarray, turn_rate: np.ndarray) -> None:
        """The (N,) forward speeds (m/s) and turn rates (rad/s) just commanded; their old views go."""
        self.speed_command, self.turn_command = speed, turn_rate
        self.cache.commanded()

    def add(self, **row: Any) -> None:
        """Append one robot: `row` gives radius, max_speed, max_turn_rate and mass (leader_mask, commands:
        false and zero unless given); its id is the next unused one. Poses come with the next set_motion."""
        values = {**_ROW_DEFAULTS, **row, "ids": self.next_id}
        for name in self.ROWS:
            setattr(self, name, np.append(getattr(self, name), values[name]))
        self.next_id += 1
        self._resized()

    def remove(self, index: int) -> None:
        """Remove robot `index`; later rows move down by one (their ids stay)."""
        for name in self.ROWS:
            setattr(self, name, np.delete(getattr(self, name), index))
        self._resized()

    def _resized(self) -> None:
        self.cache.robots_changed()
        for part in self.parts:
            part.robots_changed(self.count)

    def compass(self) -> np.ndarray:
        """(N,) exp(1j heading) of the current poses, computed once per state (StepCache)."""
        cache = self.cache
        if cache.compass is None:
            cache.compass = unit_complex(self.poses[:, 2])
        return cache.compass


class StepCache:
    """What several readers derive from one state, kept until that state changes (explicit invalidation).

    - `compass`: exp(1j heading) of the current poses (sensing, speeds, look-ahead points);
    - `views`: read-only views of RobotState's arrays by name (`view`), handed to observers;
    - `disagreement`: the law's disagreement of the current state (the condition, recorder and scene share it);
    - `cluster_radius`: CLUSTER_FACTOR hexagonal-packing radii of the robots (m);
    `moved()` voids the compass, the pose and velocity views and the disagreement, `commanded()` the command
    views, `robots_changed()` and `limits_changed()` all of them."""

    def __init__(self) -> None:
        self.compass: np.ndarray | None = None
        self.views: dict[str, np.ndarray] = {}
        self.disagreement: float | None = None
        self.cluster_radius: float | None = None

    def view(self, robots: RobotState, name: str) -> np.ndarray:
        """A read-only view of `robots.<name>`, made once until the array's invalidation."""
        view = self.views.get(name)
        if view is None:
            view = self.views[name] = read_only(getattr(robots, name))
        return view

    def moved(self) -> None:
        """Poses or velocities changed."""
        self.compass = self.disagreement = None
        views = self.views
        views.pop("poses", None)
        views.pop("velocities", None)

    def commanded(self) -> None:
        """The commands changed."""
        views = self.views
        views.pop("speed_command", None)
        views.pop("turn_command", None)

    def robots_changed(self) -> None:
        """Robots were added or removed (or their radii, or the safety filter's switch, changed)."""
        self.compass = self.disagreement = self.cluster_radius = None
        self.views.clear()

    limits_changed = robots_changed


class StepSource(Protocol):
    """What a StateView reads: the public state of a running simulation (robotsim.simulation.Simulation)."""

    world: World
    law: Law
    robots: RobotState
    time: float
    steps: int
    topology: Topology
    search: NeighbourSearch
    sensor: Sensor
    theory: dict[str, Any]
    lookahead: float
    safety_range: float
    safety_enabled: bool
    safety_active_steps: float
    initial_poses: np.ndarray
    initial_report: GraphReport
    delay_steps: int
    period_steps: int
    wall_time: float
    contact_reach: float

    @property
    def contacts(self) -> int: ...

    @property
    def wall_contacts(self) -> int: ...

    @property
    def min_clearance(self) -> float: ...

    @property
    def start_clearance(self) -> float: ...

    @property
    def clearance_after_start(self) -> float: ...

    @property
    def recorded(self) -> tuple[np.ndarray, np.ndarray] | None: ...


class StateView:
    """A running simulation as observers see it: read-only properties (arrays are read-only views)."""

    __slots__ = ("_source",)

    def __init__(self, source: StepSource) -> None:
        self._source = source

    # the clock and the world
    @property
    def world(self) -> World:
        return self._source.world

    @property
    def law(self) -> Law:
        """The law running (its observer side: driven, disagreement, condition)."""
        return self._source.law

    @property
    def time(self) -> float:
        """s of simulated time."""
        return self._source.time

    @property
    def steps(self) -> int:
        """Control steps taken."""
        return self._source.steps

    # the robots
    @property
    def count(self) -> int:
        return self._source.robots.count

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) x, y, heading (read-only)."""
        robots = self._source.robots
        return robots.cache.view(robots, "poses")

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) vx, vy, omega (read-only)."""
        robots = self._source.robots
        return robots.cache.view(robots, "velocities")

    @property
    def compass(self) -> np.ndarray:
        """(N,) exp(1j heading) of the poses."""
        return self._source.robots.compass()

    @property
    def radius(self) -> np.ndarray:
        robots = self._source.robots
        return robots.cache.view(robots, "radius")

    @property
    def fov(self) -> np.ndarray:
        """(N,) rad, each robot's camera opening (2 pi: all round)."""
        robots = self._source.robots
        return robots.cache.view(robots, "fov")

    @property
    def camera_range(self) -> np.ndarray:
        """(N,) m, each robot's camera range."""
        robots = self._source.robots
        return robots.cache.view(robots, "camera_range")

    @property
    def max_speed(self) -> np.ndarray:
        robots = self._source.robots
        return robots.cache.view(robots, "max_speed")

    @property
    def max_turn_rate(self) -> np.ndarray:
        robots = self._source.robots
        return robots.cache.view(robots, "max_turn_rate")

    @property
    def leader_mask(self) -> np.ndarray:
        robots = self._source.robots
        return robots.cache.view(robots, "leader_mask")

    @property
    def ids(self) -> np.ndarray:
        robots = self._source.robots
        return robots.cache.view(robots, "ids")

    @property
    def speed_command(self) -> np.ndarray:
        """(N,) m/s, the forward speeds last commanded."""
        robots = self._source.robots
        return robots.cache.view(robots, "speed_command")

    @property
    def turn_command(self) -> np.ndarray:
        """(N,) rad/s, the turn rates last commanded."""
        robots = self._source.robots
        return robots.cache.view(robots, "turn_command")

    @property
    def leader(self) -> int:
        """The leader's robot number for laws with a leader, else -1."""
        return self._source.law.leader

    @property
    def lookahead(self) -> float:
        return self._source.lookahead

    # the graph, the neighbours, the theory
    @property
    def topology(self) -> Topology:
        return self._source.topology

    @property
    def sight(self) -> Sight:
        """The edges the cameras measured in the last step, and those a body hid (robotsim.vision.Sight)."""
        return self._source.sensor.sight

    @property
    def search(self) -> NeighbourSearch:
        """This step's neighbour search (pairs and neighbours within radii: read it, do not keep it)."""
        return self._source.search

    @property
    def contact_reach(self) -> float:
        """m, centre distance within which two robots could touch before the next control step."""
        return self._source.contact_reach

    @property
    def theory(self) -> dict[str, Any]:
        """The predictions from the graph at t = 0 or the last live change (do not edit)."""
        return self._source.theory

    @property
    def initial_poses(self) -> np.ndarray:
        return read_only(self._source.initial_poses)

    @property
    def initial_report(self) -> GraphReport:
        return self._source.initial_report

    @property
    def delay_steps(self) -> int:
        return self._source.delay_steps

    @property
    def period_steps(self) -> int:
        return self._source.period_steps

    # safety, contacts, clearance
    @property
    def safety_enabled(self) -> bool:
        return self._source.safety_enabled

    @property
    def safety_range(self) -> float:
        return self._source.safety_range

    @property
    def safety_active_steps(self) -> float:
        return self._source.safety_active_steps

    @property
    def contacts(self) -> int:
        return self._source.contacts

    @property
    def wall_contacts(self) -> int:
        return self._source.wall_contacts

    @property
    def min_clearance(self) -> float:
        """The smallest gap between two robots so far (m; inf: never close)."""
        return self._source.min_clearance

    @property
    def start_clearance(self) -> float:
        """m, the smallest gap at t = 0 (where the world put them)."""
        return self._source.start_clearance

    @property
    def clearance_after_start(self) -> float:
        """m, the smallest gap the robots reached after the start."""
        return self._source.clearance_after_start

    @property
    def wall_time(self) -> float:
        return self._source.wall_time

    @property
    def recorded(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(time, disagreement) of the recorded rows, or None without a recorder."""
        return self._source.recorded

    # judging
    def cluster_radius(self) -> float:
        """CLUSTER_FACTOR x the hexagonal-packing radius of the robots (m)."""
        source = self._source
        cache = source.robots.cache
        if cache.cluster_radius is None:
            cache.cluster_radius = CLUSTER_FACTOR * cluster_base_radius(
                self.count, source.robots.radius, source.world.safety.margin, source.safety_enabled)
        return cache.cluster_radius

    def group(self) -> Group:
        """The robots as the law's observer side sees them now."""
        source = self._source
        robots = source.robots
        view = robots.cache.view
        return Group(view(robots, "poses"), view(robots, "velocities"), view(robots, "radius"),
                     view(robots, "max_speed"), source.lookahead, self.cluster_radius(),
                     source.theory.get("predicted_noise_disagreement"), robots.compass())

    def disagreement(self) -> float:
        """The law's disagreement now (its unit: m or rad), once per state."""
        cache = self._source.robots.cache
        if cache.disagreement is None:
            cache.disagreement = self._source.law.quantity.disagreement(self.group())
        return cache.disagreement

    def command_saturation(self, fraction: float) -> tuple[bool, bool, float]:
        """Of the last commands: (some robot's look-ahead point speed sqrt(v^2 + (l omega)^2) at `fraction` of
        its max_speed or above, some |turn rate| at `fraction` of its max_turn_rate or above, the largest
        |turn rate| in rad/s); (False, False, 0) before any command or with no robots."""
        robots = self._source.robots
        count = len(robots.radius)
        if count == 0 or len(robots.speed_command) != count:
            return False, False, 0.0
        return _kernels().command_saturation(robots.speed_command, robots.turn_command, float(self._source.lookahead),
                                             robots.max_speed, robots.max_turn_rate, fraction)

    def keep_disagreement(self, value: float) -> None:
        """The law's disagreement of this state as its condition found it (later readers take it from here)."""
        self._source.robots.cache.disagreement = value

    def driven(self) -> np.ndarray:
        """What the law drives now: (N, 2) points (m) or (N,) values."""
        return self._source.law.quantity.driven(self.group())


Observer = Callable[[StateView], None]  # what Simulation.run calls after every control step
