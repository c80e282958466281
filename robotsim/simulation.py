"""The simulation loop: sense -> control -> safety -> actuate -> physics, on one seeded clock, then observers.

`Simulation` owns the clock, the random streams, the pymunk world and the step pipeline. The law
(robotsim.laws) and the safety filter only ever receive `Measurements`; `poses` is for users, observers and
renderers. Metrics and the summary are an observer (robotsim.metrics), the theory's predictions come from
robotsim.theory, and live edits for the sandbox live in robotsim.live.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernels
from .faults import ProximityFaults, faulty_proximity
from .geometry import rotate, unit_complex, wrap_angle
from .graph import GraphReport, Topology, analyze, static_topology
from .heap import keep_freed_arrays
from .laws import Group, checked_step, make_law
from .live import Live
from .metrics import Clearance, Metrics, Summary, contact_reach
from .physics import Physics
from .recorder import Recorder
from .safety import SafetyFilter, default_safety_range, safety_range_warning
from .sensing import Measurements, NeighbourList, Sensor
from .theory import delay_steps, period_steps, run_predictions
from .world import World

__all__ = ["Simulation", "Result", "delay_steps", "period_steps", "STAGES"]

NEIGHBOUR_SKIN = 0.4  # m, Verlet skin: the neighbour list is rebuilt once some robot has moved half of it
STAGES = ("sense", "control", "safety", "actuate", "physics", "record")  # Simulation.stage_seconds order


@dataclass
class Result:
    """What `Simulation.run()` returns: the summary (`result.summary["key"]`) and the recorder's arrays."""

    summary: Summary
    recorder: Recorder | None = None

    def _repr_html_(self) -> str:
        """The run's key numbers (with units) as a small table: what Jupyter shows for a result."""
        from .notebook import summary_dict, summary_html

        return summary_html(self.summary, title=str(summary_dict(self.summary).get("world", "")))


class Simulation:
    """A running world. `step()` advances one control step; `run()` runs to world.sim.duration."""

    def __init__(self, world: World, *, record: bool = True) -> None:
        keep_freed_arrays()  # once per process: each step's fresh arrays reuse the last step's memory (robotsim.heap)
        self.world = world
        self._record = record
        self.law = make_law(world)  # before any state: a bad plugin fails here, with nothing built
        self._user_law = not type(self.law).__module__.startswith("robotsim.laws.")
        self.live = Live(self)
        self._start()

    def _start(self) -> None:
        """Everything that `reset()` puts back: the world's initial state, its seed and graph."""
        world = self.world
        robots = world.robots
        sensing_seed = np.random.SeedSequence(world.seed).spawn(1)[0]  # child 1 is the law's (LawContext.rng)
        self.radius, self.max_speed = robots.radius.copy(), robots.max_speed.copy()
        self.max_turn_rate, self.mass = robots.max_turn_rate.copy(), robots.mass.copy()
        self.leader_mask = robots.leader_mask.copy()
        self.ids = np.arange(robots.count)
        self._next_id = robots.count
        self.physics = Physics(world.arena, robots.positions, robots.headings, self.radius, self.mass)
        self.static_topology = static_topology(world.graph, robots.count, world.seed)
        self.lookahead = world.lookahead  # m
        self.safety_range = default_safety_range(world)
        # None, or a one-line warning that the proximity range is too short to brake in time (cli prints it)
        self.safety_range_warning = safety_range_warning(world, self.safety_range)
        arena = world.arena
        self.delay_steps, self.period_steps = delay_steps(world), period_steps(world)
        self._substeps = world.sim.substeps  # physics steps per control step (fixed by the world)
        self.sensor = Sensor(
            sensing_range=world.sensing.range, noise=world.sensing.noise, safety_range=self.safety_range,
            graph_radius=world.graph.radius, arena_size=(arena.width, arena.height) if arena.walls else None,
            obstacles=arena.obstacles, rng=np.random.Generator(np.random.PCG64(sensing_seed)),
            delay_steps=self.delay_steps, dropout=world.sensing.dropout, robot_delay_steps=world.robot_delay_steps)
        # `[sensing] faults = "all"`: the collision channel is noisy, delayed and lossy too (robotsim.faults)
        self.proximity_faults = ProximityFaults(world, self.delay_steps) if faulty_proximity(world) else None
        self._held: tuple[np.ndarray, np.ndarray] | None = None  # sample and hold: (u, own headings at the sample)
        self.safety = SafetyFilter(world, self.lookahead) if world.safety.enabled else None
        self.safety_enabled = world.safety.enabled
        self._base_gain = self.law.gain
        self._gain_scale = 1.0  # multiplies the law's gain live (sandbox + / -)
        self._recording = self._record  # stops for good once robots are added or removed
        self.time = 0.0  # s
        self.steps = 0  # control steps taken
        self.overrides: dict[int, tuple[float, float]] = {}  # robot -> (v, omega), e.g. keyboard driving
        self._poses, self._velocities = self.physics.read()
        self._views: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # name -> (state array, read-only view)
        self._compasses: list[tuple[np.ndarray, np.ndarray]] = []  # (poses, their compass), newest first
        # poses at the last control step, for odometry (the array itself, never edited: the same layout every
        # step, so the compiled odometry sees one argument type from the first step on)
        self._odometry_poses = self._poses
        self.initial_poses = self._poses.copy()  # the prediction's start: t = 0, or the last live change
        self.speed_command = np.zeros(robots.count)
        self.turn_command = np.zeros(robots.count)
        self.safety_active_steps = 0.0
        # one Verlet neighbour list feeds the proximity graph, safety sensing and clearance accounting
        self._neighbours = self.neighbour_list()
        self._search = self._neighbours.search(self._poses[:, :2])
        self.topology: Topology = self.sensor.topology(self._search, self.static_topology)
        self.initial_report: GraphReport = analyze(self.topology)
        self.metrics = Metrics(self)
        self.theory = self.predictions()
        self.clearance = Clearance(self)  # geometric clearance accounting, every physics step
        self.clearance.update(self.clearance.candidate_pairs())
        self.wall_time = 0.0
        self.stage_seconds = np.zeros(len(STAGES))  # the last step's time per stage (s)
        self.recorder = Recorder(world, robots.count) if self._record else None
        if self.recorder is not None:
            self.recorder.record(self)

    # ------------------------------------------------------------------ state for users

    @property
    def count(self) -> int:
        return self.physics.count

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) x, y, heading of every robot: read-only, for users and observers, never for laws."""
        return self._read_only("_poses")

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) vx, vy, omega of every robot (read-only)."""
        return self._read_only("_velocities")

    def _read_only(self, name: str) -> np.ndarray:
        """A read-only view of the state array `name`, made once per array (the physics read replaces the
        arrays, never edits them, and the metrics, the recorder and users ask for them several times a step)."""
        array = getattr(self, name)
        kept = self._views.get(name)
        if kept is not None and kept[0] is array:
            return kept[1]
        view = array.view()
        view.setflags(write=False)
        self._views[name] = (array, view)
        return view

    @property
    def speeds(self) -> np.ndarray:
        """(N,) forward speed of every robot along its heading (m/s)."""
        compass = self._compass(self._poses)
        return self._velocities[:, 0] * compass.real + self._velocities[:, 1] * compass.imag

    @property
    def leader(self) -> int:
        """The leader's robot number for laws with a leader (it shifts when robots are removed), else -1."""
        return self.law.leader

    @property
    def contacts(self) -> int:
        return self.physics.contacts_begun

    @property
    def converged(self) -> bool:
        return self.metrics.converged

    def disagreement(self) -> float:
        """How far the group is from agreement on what the law drives (its unit: m or rad; RMS over robots)."""
        return self.metrics.disagreement()

    def driven(self) -> np.ndarray:
        """What the law drives now: (N, 2) points (m) or (N,) values, e.g. the look-ahead points."""
        return self.law.driven(self.metrics.group())

    def summary(self) -> Summary:
        """The summary of the run so far (robotsim.metrics.Summary; `to_dict()` for JSON)."""
        return self.metrics.summary()

    def predictions(self) -> dict[str, Any]:
        """What linear consensus theory predicts from the graph at t = 0 (or the last live change)."""
        group = Group(poses=self._poses, velocities=self._velocities, radius=self.radius, max_speed=self.max_speed,
                      lookahead=self.lookahead, cluster_radius=0.0)
        gain = self.law.consensus_gain()
        return run_predictions(self.law, self.initial_report, self.topology, group, self.world, gain=gain,
                               d_steps=self.delay_steps, p_steps=self.period_steps)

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
        """Odometry counts from here: the current poses (the array itself: poses arrays are replaced by each
        physics read and live change, never edited, so a reference keeps them, and their compass with them)."""
        self._odometry_poses = self._poses

    # ------------------------------------------------------------------ the loop

    def _neighbour_cutoff(self) -> float:
        """The farthest any neighbour query reaches (m): graph radius, safety range, contact reach."""
        graph = self.world.graph.radius if self.static_topology is None and self.world.graph.radius else 0.0
        return max(graph, self.safety_range, contact_reach(self.radius, self.max_speed, self.world.sim.control_dt))

    def neighbour_list(self) -> NeighbourList:
        """A Verlet neighbour list for the current robots' reach, told the radii every step asks (the
        proximity graph's and the safety range as neighbours, the contact reach as pairs): one pass answers
        them all."""
        graph = self.world.graph.radius if self.static_topology is None and self.world.graph.radius else 0.0
        # m, the clearance accounting's query (robots' radii and speeds change only with the population,
        # which builds a new list)
        self.contact_reach = contact_reach(self.radius, self.max_speed, self.world.sim.control_dt)
        return NeighbourList(self._neighbour_cutoff(), NEIGHBOUR_SKIN, radii=(graph, self.safety_range),
                             pair_radii=(self.contact_reach,))

    @property
    def min_clearance(self) -> float:
        """The smallest gap between two robots so far (m; negative: they overlapped; inf: never close)."""
        return self.clearance.smallest

    def measure(self) -> Measurements:
        """Measurements for the current state (what every robot senses now)."""
        leader: int | None = self.law.leader
        if not (leader is not None and 0 <= leader < self.count and self.leader_mask[leader]):
            leader = None
        poses = self._poses
        compass = self._compass(poses)
        turn_rates = self._velocities[:, 2]
        motion = None
        if self.sensor.delay_steps > 0:  # the delay ring buffer needs the speeds before the sensor measures
            speeds, odometry, turn = self._own_motion(compass)
            self.sensor.remember(self.steps, poses, speeds, turn_rates)
        else:  # the sensor fills the own-motion arrays in its own compiled call
            speeds, odometry, turn, motion = self._own_motion_arrays()
        measured = self.sensor.measure(
            poses, speeds, self.topology, self._search, turn_rates=turn_rates,
            radius=self.radius, max_speed=self.max_speed,
            max_turn_rate=self.max_turn_rate, leader=leader, odometry=odometry, odometry_turn=turn,
            compass=compass, own_motion=motion)
        if self.proximity_faults is not None:
            measured = self.proximity_faults.apply(measured, self.steps, poses[:, :2], compass, self._search,
                                                   self.sensor)
        return measured

    def _own_motion_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
        """_own_motion's arrays, empty, and what kernels.own_motion needs to fill them (Sensor.measure's
        `own_motion`: poses before, their compass, velocities, whether the robots are the same as then)."""
        before, n = self._odometry_poses, self.count
        speeds = np.empty(n)
        if before.shape != self._poses.shape:  # robots came or went since: no motion to tell, speeds only
            compass = self._compass(self._poses)
            return speeds, np.zeros((n, 3)), np.ones(n, dtype=np.complex128), (self._poses, compass,
                                                                                self._velocities, False)
        return speeds, np.empty((n, 3)), np.empty(n, dtype=np.complex128), (before, self._compass(before),
                                                                             self._velocities, True)

    def _own_motion(self, compass: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What each robot senses of its own motion, in one compiled pass (`compass`: of the current poses):
        (N,) forward speeds (m/s); and since the last control step, (N, 3) dx, dy in its previous frame and
        dtheta, and (N,) exp(1j dtheta) (a product of the two compass readings: no trigonometry)."""
        speeds, odometry, turn, (before, compass_before, velocities, moved) = self._own_motion_arrays()
        kernels.own_motion(before, self._poses, compass_before, compass, velocities, moved, odometry, turn, speeds)
        return speeds, odometry, turn

    def step(self) -> None:
        """One control step: sense -> control -> safety -> actuate -> physics (control_dt / dt substeps)."""
        clock = _time.perf_counter
        started = clock()
        stage = self.stage_seconds  # seconds spent in each of STAGES this step (tools/bench.py reads it)
        sim = self.world.sim
        measurements = self.measure()
        t1 = clock()
        u = self._control(measurements)
        if self.overrides:
            for index, (v, omega) in self.overrides.items():
                if 0 <= index < self.count:
                    u[index] = (v, omega * self.lookahead)
        t2 = clock()
        if self.safety is not None and self.safety_enabled:
            u = self.safety(measurements, u, self.law.targets)
            self.safety_active_steps += self.safety.active_fraction
        t3 = clock()
        pairs = self.clearance.candidate_pairs()
        t4 = clock()
        actuate, physics, record = 0.0, 0.0, t4 - t3
        for substep in range(self._substeps):
            a = clock()
            if substep == 0:  # the unicycle mapping and saturation, then the velocity write, in one go
                self.speed_command, self.turn_command = self.physics.command_point(
                    u, self.lookahead, self.max_speed, self.max_turn_rate, sim.dt)
            else:  # the same commands, aimed from this physics step's state
                self.physics.command(self.speed_command, self.turn_command, sim.dt)
            b = clock()
            self.physics.step(sim.dt)
            self._poses, self._velocities = self.physics.read()
            c = clock()
            self.clearance.update(pairs)
            actuate += b - a
            physics += c - b
            record += clock() - c
        self.steps += 1
        self.time = self.steps * sim.control_dt
        t5 = clock()
        # This step's measurements and command are done with (a law or observer that keeps them holds its own
        # reference): let them go before the next step's neighbour search allocates, so that the two are not
        # alive together at the step's memory peak (about 0.4-0.5 KB per robot of resident peak).
        del measurements, u
        self._search = self._neighbours.search(self._poses[:, :2])
        self.topology = self.sensor.topology(self._search, self.static_topology)
        t6 = clock()
        self.metrics(self)
        if self.recorder is not None and self._recording:
            self.recorder.record(self)
        t7 = clock()
        stage[0] = (t1 - started) + (t6 - t5)  # sense: measurements and the next step's neighbour search
        stage[1] = t2 - t1  # control
        stage[2] = t3 - t2  # safety
        stage[3] = actuate  # actuate: unicycle mapping, saturation, batched command write
        stage[4] = physics  # physics: pymunk steps and the batched state read
        stage[5] = record + (t7 - t6)  # record: clearance accounting, convergence, recorder
        self.wall_time += t7 - started

    def _call_law(self, measurements: Measurements) -> np.ndarray:
        """The law's step; a user's law is checked (robotsim.laws.checked_step), a shipped one trusted."""
        if not self._user_law:
            return self.law.step(measurements, self.time)
        return checked_step(self.law, measurements, self.time, f"{self.world.source}: controller.kind: law "
                                                               f"'{self.world.controller.kind}'")

    def _control(self, measurements: Measurements) -> np.ndarray:
        """The law's output; with `[controller] period = T`, sampled every T and held in between.

        Position laws (`hold_in_world_frame`) hold the look-ahead point's world velocity, turned into the
        current body frame by the robot's own rotation since the sample, so x[k+1] = x[k] + T u[k] exactly as
        in discrete-time consensus; heading laws hold (v, omega).
        """
        if self.period_steps <= 1:
            self._keep_odometry_poses()  # odometry counts from each law call
            return self._call_law(measurements)
        held = self._held
        if held is None or self.steps % self.period_steps == 0 or len(held[0]) != self.count:
            u = np.array(self._call_law(measurements), dtype=float)
            self._keep_odometry_poses()
            self._held = (u.copy(), self._poses[:, 2].copy())
            return u
        u, headings = held
        if self.law.hold_in_world_frame:
            return rotate(u, wrap_angle(headings - self._poses[:, 2]))
        return u.copy()

    def run(self, duration: float | None = None, *, observers: Iterable[Callable[[Simulation], None]] = (),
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

    def reset(self) -> None:
        """Back to the world's initial state: the same as a fresh Simulation(world) (same seed and graph)."""
        self.law = make_law(self.world)
        self._start()

    # ------------------------------------------------------------------ live changes: robotsim.live (sim.live)

    @property
    def gain_scale(self) -> float:
        """Factor on the world's consensus gain (set it live with `sim.live.set_gain_scale`)."""
        return self._gain_scale

    @property
    def gain(self) -> float:
        """The consensus gain in use now: the world's gain times gain_scale (1/s)."""
        return self._base_gain * self._gain_scale
