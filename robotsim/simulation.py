"""The simulation loop: sense -> control -> safety -> actuate -> physics, on one seeded clock.

`Simulation` owns the clock, the random streams and the pymunk world. Controllers and the safety filter only
ever receive `Measurements`; `poses` is for users, observers and renderers.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from .actuation import point_to_unicycle
from .config import World
from .controllers import make_controller
from .faults import ProximityFaults, faulty_proximity
from .geometry import hex_packing_radius, rotate, rotate_unit, to_body_frame, unit_complex, wrap_angle
from .graph import GraphReport, Topology, analyze, static_topology, with_robot, without_robot
from .physics import Physics, clearance
from .recorder import Recorder
from .safety import SafetyFilter, default_safety_range, safety_range_warning
from .sensing import NeighbourList, Sensor

__all__ = ["Simulation", "Result", "delay_steps", "period_steps", "STAGES"]

NEIGHBOUR_SKIN = 0.4  # m, Verlet skin: the neighbour list is rebuilt once some robot has moved half of it
CONTACT_SLACK = 0.05  # m, added to the contact reach: pairs farther apart keep at least this gap for a step
STAGES = ("sense", "control", "safety", "actuate", "physics", "record")  # Simulation.stage_seconds order

SETTLED_SPEED_FRACTION = 0.02  # a group is at rest when its mean speed is below 2 % of max_speed
HOLD_TIME = 1.0  # s, how long a condition must hold to count as converged
HEADING_TOLERANCE = 0.05  # rad
FORMATION_TOLERANCE = 0.05  # m
CLUSTER_FACTOR = 1.5  # cluster radius allowed, in hexagonal-packing radii
# per-robot arrays a controller may keep (rows follow robots added or removed live; new rows start at 0)
CONTROLLER_ROBOT_STATE = ("offsets", "frame", "frame_rate")


@dataclass
class Result:
    """What `Simulation.run()` returns: the summary dict and the recorder's arrays."""

    summary: dict
    recorder: Recorder | None = None


@dataclass
class _Convergence:
    since: float | None = None  # when the condition last became true (s)


class Simulation:
    """A running world. `step()` advances one control step; `run()` runs to world.sim.duration."""

    def __init__(self, world: World, *, record: bool = True) -> None:
        self.world = world
        root = np.random.SeedSequence(world.seed)
        sensing_seed, control_seed, spare = root.spawn(3)
        self.rng = np.random.Generator(np.random.PCG64(root))
        self.control_rng = np.random.Generator(np.random.PCG64(control_seed))
        robots = world.robots
        self.radius = robots.radius.copy()
        self.max_speed = robots.max_speed.copy()
        self.max_turn_rate = robots.max_turn_rate.copy()
        self.mass = robots.mass.copy()
        self.leader_mask = robots.leader_mask.copy()
        c = world.controller
        # the leader's robot number (it shifts when robots are removed live), -1 for none
        self.leader = c.leader if c.kind == "leader_follower" and 0 <= c.leader < robots.count else -1
        self.ids = np.arange(robots.count)
        self._next_id = robots.count
        self.physics = Physics(world.arena, robots.positions, robots.headings, self.radius, self.mass)
        self.static_topology = static_topology(world.graph, robots.count, world.seed)
        smallest = float(self.radius.min()) if robots.count else 0.1
        self.lookahead = world.controller.lookahead or 0.5 * smallest  # m
        self.safety_range = default_safety_range(world)
        # None, or a one-line warning that the proximity range is too short to brake in time (cli prints it)
        self.safety_range_warning = safety_range_warning(world, self.safety_range)
        arena = world.arena
        self.delay_steps = delay_steps(world)
        self.period_steps = period_steps(world)
        self.sensor = Sensor(
            sensing_range=world.sensing.range, noise=world.sensing.noise, safety_range=self.safety_range,
            graph_radius=world.graph.radius, arena_size=(arena.width, arena.height) if arena.walls else None,
            obstacles=arena.obstacles, rng=np.random.Generator(np.random.PCG64(sensing_seed)),
            delay_steps=self.delay_steps, dropout=world.sensing.dropout)
        # `[sensing] faults = "all"`: the collision channel is noisy, delayed and lossy too (robotsim.faults)
        self.proximity_faults = ProximityFaults(world, self.delay_steps) if faulty_proximity(world) else None
        self.controller = make_controller(world, self.lookahead)
        self._held: tuple[np.ndarray, np.ndarray] | None = None  # sample and hold: (u, own headings at the sample)
        self.safety = SafetyFilter(world, self.lookahead) if world.safety.enabled else None
        self.safety_enabled = world.safety.enabled
        self._base_gain = float(getattr(self.controller, "gain", world.controller.gain))
        self.gain_scale = 1.0  # multiplies the controller's gain live (sandbox + / -)
        self._recording = record  # stops for good once robots are added or removed
        self.time = 0.0  # s
        self.steps = 0  # control steps taken
        self.overrides: dict[int, tuple[float, float]] = {}  # robot -> (v, omega), e.g. keyboard driving
        self._poses, self._velocities = self.physics.read()
        self._compasses: list[tuple[np.ndarray, np.ndarray]] = []  # (poses, their compass), newest first
        self._odometry_poses = self._poses.copy()  # poses at the last control step, for odometry
        self.initial_poses = self._poses.copy()  # the prediction's start: t = 0, or the last live change
        self.speed_command = np.zeros(robots.count)
        self.turn_command = np.zeros(robots.count)
        self.min_clearance = math.inf
        self.safety_active_steps = 0.0
        # one Verlet neighbour list feeds the proximity graph, safety sensing and clearance accounting
        self._neighbours = NeighbourList(self._neighbour_cutoff(), NEIGHBOUR_SKIN)
        self._search = self._neighbours.search(self._poses[:, :2])
        self.topology: Topology = self.sensor.topology(self._search, self.static_topology)
        self.initial_report: GraphReport = analyze(self.topology)
        self._theory = self._predictions()
        self.min_clearance = min(self.min_clearance, self._clearance_now(self._candidate_pairs()))
        self._converged = _Convergence()
        self.wall_time = 0.0
        self.stage_seconds = np.zeros(len(STAGES))  # the last step's time per stage (s)
        self.recorder = Recorder(world, robots.count) if record else None
        if self.recorder is not None:
            self.recorder.record(self)

    # ------------------------------------------------------------------ state for users

    @property
    def count(self) -> int:
        return self.physics.count

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) x, y, heading of every robot: read-only, for users and observers, never for controllers."""
        view = self._poses.view()
        view.setflags(write=False)
        return view

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) vx, vy, omega of every robot (read-only)."""
        view = self._velocities.view()
        view.setflags(write=False)
        return view

    @property
    def speeds(self) -> np.ndarray:
        """(N,) forward speed of every robot along its heading (m/s)."""
        compass = self._compass(self._poses)
        return self._velocities[:, 0] * compass.real + self._velocities[:, 1] * compass.imag

    def _compass(self, poses: np.ndarray) -> np.ndarray:
        """exp(1j heading) of `poses` (N,), once per poses array: the current poses' compass serves the
        speeds, sensing and next step's odometry. (Poses arrays are replaced by each read, never edited.)"""
        for known, compass in self._compasses:
            if known is poses:
                return compass
        compass = unit_complex(poses[:, 2])
        self._compasses = [(poses, compass)] + self._compasses[:1]
        return compass

    def _keep_odometry_poses(self) -> None:
        """Odometry counts from here: a copy of the current poses (and their compass)."""
        self._odometry_poses = self._poses.copy()
        self._compasses = [(self._odometry_poses, self._compass(self._poses))] + self._compasses[:2]

    @property
    def contacts(self) -> int:
        return self.physics.contacts_begun

    # ------------------------------------------------------------------ the loop

    def _contact_reach(self) -> float:
        """Centre distance (m) within which two robots could touch before the next control step."""
        return 2 * float(self.radius.max(initial=0.0)) + 2 * float(self.max_speed.max(initial=0.0)) * \
            self.world.sim.control_dt + CONTACT_SLACK

    def _neighbour_cutoff(self) -> float:
        """The farthest any neighbour query reaches (m): graph radius, safety range, contact reach."""
        graph = self.world.graph.radius if self.static_topology is None and self.world.graph.radius else 0.0
        return max(graph, self.safety_range, self._contact_reach())

    def _candidate_pairs(self) -> np.ndarray:
        """Pairs that could touch before the next control step (for geometric clearance)."""
        return self._search.pairs(self._contact_reach())

    def _clearance_now(self, pairs: np.ndarray) -> float:
        """Smallest gap over `pairs`; with no pair that close, the exact nearest-neighbour gap."""
        if len(pairs) == 0 and self.count > 1:
            # No pair was within contact reach at the step's start, and no two robots close more than
            # 2 max_speed control_dt in a step: every gap stays above CONTACT_SLACK. If the smallest gap so
            # far is already below that, this step cannot lower it: skip the exact search.
            if self.min_clearance <= CONTACT_SLACK:
                return math.inf
            search = self._search
            if search.cutoff > 0:  # any pair within the list's cutoff includes the nearest one
                near = search.pairs(search.cutoff)
                if len(near):
                    return clearance(self._poses[:, :2], self.radius, near)
            distance, index = search.tree.query(self._poses[:, :2], k=2)
            return float(np.min(distance[:, 1] - self.radius - self.radius[index[:, 1]]))
        return clearance(self._poses[:, :2], self.radius, pairs)

    def measure(self):
        """Measurements for the current state (what every robot senses now)."""
        leader = self.leader if self.leader >= 0 else None
        if leader is not None and not (0 <= leader < self.count and self.leader_mask[leader]):
            leader = None
        speeds = self.speeds
        turn_rates = self._velocities[:, 2]
        self.sensor.remember(self.steps, self._poses, speeds, turn_rates)
        odometry, turn = self._odometry()
        measured = self.sensor.measure(
            self._poses, speeds, self.topology, self._search, turn_rates=turn_rates,
            radius=self.radius, max_speed=self.max_speed,
            max_turn_rate=self.max_turn_rate, leader=leader, odometry=odometry, odometry_turn=turn,
            compass=self._compass(self._poses))
        if self.proximity_faults is not None:
            measured = self.proximity_faults.apply(measured, self.steps, self._poses[:, :2],
                                                   self._compass(self._poses), self._search, self.sensor)
        return measured

    def _odometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Each robot's own motion since the last control step: (N, 3) dx, dy in its previous frame and
        dtheta, and (N,) exp(1j dtheta) (a product of the two compass readings: no trigonometry)."""
        before = self._odometry_poses
        if before.shape != self._poses.shape:
            return np.zeros((self.count, 3)), np.ones(self.count, dtype=np.complex128)
        back = self._compass(before).conj()
        odometry = np.empty((self.count, 3))
        odometry[:, :2] = rotate_unit(self._poses[:, :2] - before[:, :2], back)
        odometry[:, 2] = wrap_angle(self._poses[:, 2] - before[:, 2])
        return odometry, self._compass(self._poses) * back

    def step(self) -> None:
        """One control step: sense -> control -> safety -> actuate -> physics (control_dt / dt substeps)."""
        clock = _time.perf_counter
        started = clock()
        stage = self.stage_seconds  # seconds spent in each of STAGES this step (tools/bench.py reads it)
        sim = self.world.sim
        measurements = self.measure()
        t1 = clock()
        u = self._control(measurements)
        for index, (v, omega) in self.overrides.items():
            if 0 <= index < self.count:
                u[index] = (v, omega * self.lookahead)
        t2 = clock()
        if self.safety is not None and self.safety_enabled:
            u = self.safety(measurements, u, getattr(self.controller, "targets", None))
            self.safety_active_steps += self.safety.active_fraction
        t3 = clock()
        self.speed_command, self.turn_command = point_to_unicycle(u, self.lookahead, self.max_speed,
                                                                  self.max_turn_rate)
        t4 = clock()
        pairs = self._candidate_pairs()
        actuate, physics, record = 0.0, 0.0, clock() - t4
        for _ in range(sim.substeps):
            a = clock()
            self.physics.command(self.speed_command, self.turn_command, sim.dt)
            b = clock()
            self.physics.step(sim.dt)
            self._poses, self._velocities = self.physics.read()
            c = clock()
            self.min_clearance = min(self.min_clearance, self._clearance_now(pairs))
            actuate += b - a
            physics += c - b
            record += clock() - c
        self.steps += 1
        self.time = self.steps * sim.control_dt
        t5 = clock()
        self._search = self._neighbours.search(self._poses[:, :2])
        self.topology = self.sensor.topology(self._search, self._topology_source())
        t6 = clock()
        self._update_convergence()
        if self.recorder is not None and self._recording:
            self.recorder.record(self)
        t7 = clock()
        stage[0] = (t1 - started) + (t6 - t5)  # sense: measurements and the next step's neighbour search
        stage[1] = t2 - t1  # control
        stage[2] = t3 - t2  # safety
        stage[3] = (t4 - t3) + actuate  # actuate: unicycle mapping, saturation, batched command write
        stage[4] = physics  # physics: pymunk steps and the batched state read
        stage[5] = record + (t7 - t6)  # record: clearance accounting, convergence, recorder
        self.wall_time += t7 - started

    def _control(self, measurements) -> np.ndarray:
        """The controller's output; with `[controller] period = T`, sampled every T and held in between.

        Position laws (`hold_in_world_frame`) hold the look-ahead point's world velocity, turned into the
        current body frame by the robot's own rotation since the sample, so x[k+1] = x[k] + T u[k] exactly as
        in discrete-time consensus; heading laws hold (v, omega).
        """
        if self.period_steps <= 1:
            self._keep_odometry_poses()  # odometry counts from each controller call
            return self.controller(measurements, self.time)
        held = self._held
        if held is None or self.steps % self.period_steps == 0 or len(held[0]) != self.count:
            u = np.array(self.controller(measurements, self.time), dtype=float)
            self._keep_odometry_poses()
            self._held = (u.copy(), self._poses[:, 2].copy())
            return u
        u, headings = held
        if getattr(self.controller, "hold_in_world_frame", False):
            return rotate(u, wrap_angle(headings - self._poses[:, 2]))
        return u.copy()

    def _topology_source(self) -> Topology | None:
        return self.static_topology

    def run(self, duration: float | None = None, *, observers: Iterable[Callable[["Simulation"], None]] = (),
            progress: Callable[[int, int], None] | None = None) -> Result:
        """Run to `duration` (default world.sim.duration); observers are called after every control step."""
        duration = self.world.sim.duration if duration is None else duration
        total = int(round(duration / self.world.sim.control_dt))
        observers = list(observers)
        for observer in observers:
            observer(self)
        for k in range(total):
            self.step()
            for observer in observers:
                observer(self)
            if progress is not None:
                progress(k + 1, total)
        return Result(summary=self.summary(), recorder=self.recorder)

    # ------------------------------------------------------------------ live changes (the sandbox)

    @property
    def gain_scale(self) -> float:
        """Factor on the world's consensus gain, applied to the controller at once."""
        return self._gain_scale

    @gain_scale.setter
    def gain_scale(self, value: float) -> None:
        if not value > 0:
            raise ValueError(f"gain_scale must be > 0, got {value}")
        self._gain_scale = float(value)
        if hasattr(self.controller, "gain"):
            self.controller.gain = self._base_gain * self._gain_scale
        if hasattr(self, "initial_report"):  # predictions follow the live gain (not yet made in __init__)
            self._theory = self._predictions()

    @property
    def gain(self) -> float:
        """The consensus gain in use now: the world's gain times gain_scale (1/s)."""
        return self._base_gain * self._gain_scale

    def set_safety(self, enabled: bool) -> None:
        """Switch the safety filter on or off live (built on first use if the world had it off)."""
        if enabled and self.safety is None:
            self.safety = SafetyFilter(self.world, self.lookahead)
        self.safety_enabled = bool(enabled)

    def reset(self) -> None:
        """Back to the world's initial state: the same as a fresh Simulation(world) (same seed and graph)."""
        self.__init__(self.world, record=self.recorder is not None)

    def teleport(self, index: int, position, heading: float | None = None) -> None:
        """Move robot `index` to `position` (m), e.g. dragged with the mouse; the others react from here."""
        self.physics.teleport(index, position, heading)
        self._refresh(disturbed=True)

    def add_robot(self, position, heading: float = 0.0) -> int:
        """Add a robot like its nearest follower at `position` (m); returns its number (the last one).

        It joins proximity graphs by their rule; on a fixed graph it senses (and, if undirected, is sensed
        by) its nearest robot. Formation worlds give it the slot where it was put, in the leader's frame.
        """
        position = np.asarray(position, dtype=float).reshape(2)
        n = self.count
        nearest = None
        template = None
        if n:
            distance = np.hypot(*(self._poses[:, :2] - position).T)
            nearest = int(np.argmin(distance))
            followers = np.flatnonzero(~self.leader_mask)
            template = int(followers[np.argmin(distance[followers])]) if followers.size else nearest
        radius, max_speed, max_turn_rate, mass = (0.1, 0.5, 4.0, 1.0) if template is None else (
            self.radius[template], self.max_speed[template], self.max_turn_rate[template], self.mass[template])
        self.radius = np.append(self.radius, radius)
        self.max_speed = np.append(self.max_speed, max_speed)
        self.max_turn_rate = np.append(self.max_turn_rate, max_turn_rate)
        self.mass = np.append(self.mass, mass)
        self.leader_mask = np.append(self.leader_mask, False)
        self.ids = np.append(self.ids, self._next_id)
        self._next_id += 1
        self.speed_command = np.append(self.speed_command, 0.0)
        self.turn_command = np.append(self.turn_command, 0.0)
        index = self.physics.add_robot(position, float(heading), float(radius), float(mass))
        if self.static_topology is not None:
            self.static_topology = with_robot(self.static_topology, nearest)
        for name in CONTROLLER_ROBOT_STATE:
            state = getattr(self.controller, name, None)
            if isinstance(state, np.ndarray) and len(state) == n:
                row = np.zeros((1, *state.shape[1:]))
                if name == "offsets" and 0 <= self.leader < n:  # its formation slot is where it was put
                    leader = self._poses[self.leader]
                    row = to_body_frame((position - leader[:2])[None, :], leader[2]).reshape(1, 2)
                setattr(self.controller, name, np.concatenate((state, row)))
        self._refresh(disturbed=True, population_changed=True)
        return index

    def remove_robot(self, index: int) -> None:
        """Remove robot `index`; later robots are renumbered down by one (their ids stay)."""
        if not 0 <= index < self.count:
            raise IndexError(f"no robot {index} (there are {self.count})")
        for name in ("radius", "max_speed", "max_turn_rate", "mass", "leader_mask", "ids", "speed_command",
                     "turn_command"):
            setattr(self, name, np.delete(getattr(self, name), index))
        self.physics.remove_robot(index)
        if self.static_topology is not None:
            self.static_topology = without_robot(self.static_topology, index)
        for name in CONTROLLER_ROBOT_STATE:
            state = getattr(self.controller, name, None)
            if isinstance(state, np.ndarray) and len(state) == self.count + 1:
                setattr(self.controller, name, np.delete(state, index, axis=0))
        if index == self.leader:
            self.leader = -1
        elif index < self.leader:
            self.leader -= 1
        if hasattr(self.controller, "leader"):
            self.controller.leader = self.leader
        self.overrides = {k - (k > index): v for k, v in self.overrides.items() if k != index}
        self._refresh(disturbed=True, population_changed=True)

    def _refresh(self, *, disturbed: bool, population_changed: bool = False) -> None:
        """Re-read the state after a live change; the consensus prediction restarts from here."""
        self._poses, self._velocities = self.physics.read()
        if population_changed:  # new radii and speeds may reach farther; rows are renumbered
            self._neighbours = NeighbourList(self._neighbour_cutoff(), NEIGHBOUR_SKIN)
        self._search = self._neighbours.search(self._poses[:, :2])
        self.topology = self.sensor.topology(self._search, self._topology_source())
        if population_changed:
            self._recording = False  # the recorder's arrays have a fixed robot count
        if disturbed:
            self.initial_poses = self._poses.copy()
            self._keep_odometry_poses()
            self._converged = _Convergence()
            restart = getattr(self.controller, "restart", None)
            if restart is not None:  # consensus estimates start again from here, like the prediction
                restart(self.count)
        if population_changed:  # a move keeps a fixed graph (and its spectrum); adding or removing does not
            self.initial_report = analyze(self.topology)
        if disturbed:
            self._theory = self._predictions()

    # ------------------------------------------------------------------ metrics

    def disagreement(self) -> float:
        """How far the group is from agreement: m for positions, rad for headings (RMS over robots)."""
        c = self.world.controller
        poses = self._poses
        if self.count == 0:
            return 0.0
        if c.kind == "leader_follower" and 0 <= self.leader < self.count:
            if c.mode == "heading":
                return float(np.sqrt(np.mean(wrap_angle(poses[:, 2] - poses[self.leader, 2]) ** 2)))
            return float(np.sqrt(np.mean(self.formation_errors() ** 2)))
        if c.kind == "flocking":
            mean = math.atan2(np.mean(np.sin(poses[:, 2])), np.mean(np.cos(poses[:, 2])))
            return float(np.sqrt(np.mean(wrap_angle(poses[:, 2] - mean) ** 2)))
        points = self.lookahead_points()
        centred = points - points.mean(axis=0)
        return float(np.sqrt(np.mean(np.sum(centred**2, axis=1))))

    def lookahead_points(self) -> np.ndarray:
        """(N, 2) the points the rendezvous law drives to consensus, `lookahead` ahead of each centre (m)."""
        h = self._poses[:, 2]
        return self._poses[:, :2] + self.lookahead * np.stack((np.cos(h), np.sin(h)), axis=1)

    def formation_errors(self) -> np.ndarray:
        """(N,) distance of each robot from its formation slot around the leader (m); 0 for the leader."""
        offsets = getattr(self.controller, "offsets", None)  # kept in step with added/removed robots
        if offsets is None or len(offsets) != self.count:
            offsets = np.zeros((self.count, 2))
        leader = self._poses[self.leader]
        slots = leader[:2] + rotate(offsets, leader[2])
        return np.hypot(*(self._poses[:, :2] - slots).T)

    def heading_errors(self) -> np.ndarray:
        return np.abs(wrap_angle(self._poses[:, 2] - self._poses[self.leader, 2]))

    def cluster_radius_allowed(self) -> float:
        """CLUSTER_FACTOR x the hexagonal-packing radius of the robots (with half the safety margin each)."""
        r = float(self.radius.mean()) if self.count else 0.0
        if self.safety_enabled:
            r += self.world.safety.margin / 2
        return CLUSTER_FACTOR * hex_packing_radius(self.count, r)

    def spread(self) -> float:
        """Largest distance of a robot from the centroid (m)."""
        if self.count == 0:
            return 0.0
        centred = self._poses[:, :2] - self._poses[:, :2].mean(axis=0)
        return float(np.hypot(centred[:, 0], centred[:, 1]).max())

    def _condition_holds(self) -> bool:
        c = self.world.controller
        if self.count == 0:
            return True
        if c.kind == "leader_follower":
            if not 0 <= self.leader < self.count:
                return False  # the leader was removed: nothing to converge to
            followers = np.arange(self.count) != self.leader
            if not followers.any():
                return True
            if c.mode == "heading":
                return bool(self.heading_errors()[followers].max() < HEADING_TOLERANCE)
            return bool(self.formation_errors()[followers].max() < FORMATION_TOLERANCE)
        if c.kind == "flocking":
            return self.disagreement() < HEADING_TOLERANCE
        # Met: the group is packed within the allowed cluster radius and at rest as a whole (its mean speed
        # below SETTLED_SPEED_FRACTION of max_speed). A packed cluster keeps settling for a while, one robot
        # easing into a gap at a few cm/s; that is a met group, not a moving one.
        speed = np.hypot(self._velocities[:, 0], self._velocities[:, 1])
        resting = speed.mean() < SETTLED_SPEED_FRACTION * max(float(self.max_speed.max()), 1e-9)
        return bool(resting and self.spread() <= self.cluster_radius_allowed())

    def _update_convergence(self) -> None:
        if self._condition_holds():
            if self._converged.since is None:
                self._converged.since = self.time
        else:
            self._converged.since = None

    @property
    def converged(self) -> bool:
        since = self._converged.since
        return since is not None and self.time - since >= HOLD_TIME - 1e-9

    def _predictions(self) -> dict:
        """What linear consensus theory predicts for this run, from the graph at t = 0 (see robotsim.analysis)."""
        from .analysis import bounds, consensus_gain, predicted_rate

        world = self.world
        report = self.initial_report
        gain = consensus_gain(world)
        if gain is not None:
            gain *= self._gain_scale  # the sandbox's live gain
        lap_symmetric = not self.topology.directed
        b = bounds(report, gain, lap_symmetric)
        # without a spanning tree there is no one consensus to converge to: no rate, no convergence time
        spectrum = report.spectrum if report.has_spanning_tree else None
        rate = predicted_rate(spectrum, gain, world.sim.control_dt, delay_steps=self.delay_steps,
                              period_steps=self.period_steps)
        out = {
            "predicted_rate": None if rate is None else round(rate, 9),
            "predicted_convergence_time": (round(math.log(100.0) / -rate, 9) if rate is not None and rate < 0
                                           else None),
            "time_constant": None if b.time_constant is None else round(b.time_constant, 9),
            "delay_bound": None if b.delay_bound is None else round(b.delay_bound, 9),
            "period_bound": None if b.period_bound is None else round(b.period_bound, 9),
        }
        if world.controller.kind == "rendezvous" and report.consensus_weights is not None and self.count:
            # the law drives the look-ahead points: they meet at p^T (their initial positions)
            out["predicted_meeting_point"] = _round(report.consensus_weights @ self.lookahead_points())
        if world.controller.kind == "flocking" and report.consensus_weights is not None and self.count:
            h = self._poses[:, 2]
            reference = math.atan2(np.mean(np.sin(h)), np.mean(np.cos(h)))
            out["predicted_heading"] = round(float(wrap_angle(
                reference + report.consensus_weights @ wrap_angle(h - reference))), 9)
        return out

    def measured_rate(self) -> float | None:
        """Fitted slope of ln(disagreement) over the middle of the recorded run (1/s); None without a recorder."""
        from .analysis import measured_rate

        if self.recorder is None or self.recorder.rows < 5:
            return None
        arrays = self.recorder.arrays()
        rate = measured_rate(arrays["time"], arrays["disagreement"])
        return None if rate is None else round(rate, 9)

    def summary(self) -> dict:
        """The JSON-able summary of the run so far."""
        world = self.world
        poses = self._poses
        initial = self.initial_poses
        report = self.initial_report
        predicted = report.predicted(initial[:, :2]) if len(initial) == self.count else None
        c = world.controller
        heading_error = None
        if c.kind == "leader_follower" and self.count > 1 and 0 <= self.leader < self.count:
            followers = np.arange(self.count) != self.leader
            heading_error = float(self.heading_errors()[followers].max())
        cluster_base = hex_packing_radius(self.count, float(self.radius.mean()) + world.safety.margin / 2) \
            if self.count else 0.0
        return {
            "world": world.name,
            "source": world.source,
            "seed": world.seed,
            "robots": self.count,
            "steps": self.steps,
            "sim_time": round(self.time, 9),
            "wall_time": round(self.wall_time, 6),
            "initial_positions": _round(initial[:, :2]),
            "final_positions": _round(poses[:, :2]),
            "final_headings": _round(poses[:, 2]),
            "initial_centroid": _round(initial[:, :2].mean(axis=0)) if len(initial) else None,
            "final_centroid": _round(poses[:, :2].mean(axis=0)) if self.count else None,
            "final_meeting_point": (_round(self.lookahead_points().mean(axis=0))
                                    if self.count and c.kind == "rendezvous" else None),
            "predicted_consensus": None if predicted is None else _round(predicted),
            "final_spread": round(self.spread(), 9),
            "cluster_ratio": round(self.spread() / cluster_base, 6) if cluster_base > 0 else None,
            "robot_contacts": int(self.physics.contacts_begun),
            "wall_contacts": int(self.physics.wall_contacts_begun),
            "min_clearance": None if not math.isfinite(self.min_clearance) else round(self.min_clearance, 9),
            "safety_active_fraction": round(self.safety_active_steps / max(self.steps, 1), 6),
            "disagreement_final": round(self.disagreement(), 9),
            **self._theory,
            "measured_rate": self.measured_rate(),
            "delay_effective": round(self.delay_steps * world.sim.control_dt, 9),
            "period_effective": round(self.period_steps * world.sim.control_dt, 9),
            "converged": self.converged,
            "convergence_time": round(self._converged.since, 9) if self.converged else None,
            "heading_error_final": None if heading_error is None else round(heading_error, 9),
            "lookahead": self.lookahead,
            "safety_range": self.safety_range,
            "graph": {**report.as_dict(), "edges": self.topology.edge_count},
        }


def delay_steps(world: World) -> int:
    """`[sensing] delay` in whole control steps (nearest; at least 1 when a delay is set)."""
    delay = world.sensing.delay
    if not delay > 0:
        return 0
    return max(1, int(round(delay / world.sim.control_dt)))


def period_steps(world: World) -> int:
    """`[controller] period` in control steps (1: the controller runs every control step)."""
    period = world.controller.period
    if period is None:
        return 1
    return max(1, int(round(period / world.sim.control_dt)))


def _round(values: np.ndarray, digits: int = 9):
    return np.round(np.asarray(values, dtype=float), digits).tolist()
