"""The simulation loop: sense -> control -> safety -> actuate -> physics, on one seeded clock, then observers.

`Simulation` owns the clock, the random streams, the pymunk world and the step pipeline; the per-robot arrays
live in one table, `sim.robots` (robotsim.state.RobotState). The law (robotsim.laws) and the safety filter only
ever receive `Measurements`; observers (metrics, the recorder, the renderer's scene, `run`'s observers) receive
`sim.view`, a read-only robotsim.state.StateView. Live edits (the sandbox's) are public methods here:
`add_robot`, `remove_robot`, `teleport`, `set_gain_scale`, `set_safety`.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .actuation import point_to_unicycle
from .channel import CameraChannel
from .faults import CameraProximity, ProximityFaults, faulty_proximity
from .geometry import rotate, wrap_angle
from .graph import GraphReport, Topology, analyze, static_topology, with_robot, without_robot
from .laws import Group, checked_step, make_law
from .live import new_robot_row, template_robot
from .metrics import Clearance, Metrics, Summary, contact_reach
from .physics import Physics
from .readout import Readout
from .recorder import Recorder
from .safety import SafetyFilter, default_safety_range, safety_range_warning
from .sensing import Measurements, NeighbourList, NeighbourSearch, Sensor, own_motion
from .state import Observer, RobotState, StateView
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
        return self.summary.html()


class Simulation(Readout):
    """A running world. `step()` advances one control step; `run()` runs to world.sim.duration."""

    def __init__(self, world: World, *, record: bool = True) -> None:
        self.world = world
        self._record = record
        self.law = make_law(world)  # before any state: a bad plugin fails here, with nothing built
        self._user_law = not type(self.law).__module__.startswith("robotsim.laws.")
        self.view = StateView(self)  # what observers get: read-only
        self._start()

    def _start(self) -> None:
        """Everything that `reset()` puts back: the world's initial state, its seed and graph."""
        world = self.world
        spec = world.robots
        sensing_seed = np.random.SeedSequence(world.seed).spawn(1)[0]  # child 1 is the law's (LawContext.rng)
        self.physics = Physics(world.arena, spec.positions, spec.headings, spec.radius, spec.mass)
        self.robots = RobotState(spec, *self.physics.read())
        self.static_topology = static_topology(world.graph, spec.count, world.seed)
        self.lookahead = world.lookahead  # m
        self.safety_range = default_safety_range(world)
        # None, or a one-line warning that the proximity range is too short to brake in time (cli prints it)
        self.safety_range_warning = safety_range_warning(world, self.safety_range)
        arena = world.arena
        self.delay_steps, self.period_steps = delay_steps(world), period_steps(world)
        self._substeps = world.sim.substeps  # physics steps per control step (fixed by the world)
        sensing_rng = np.random.Generator(np.random.PCG64(sensing_seed))
        self.sensor = Sensor(
            sensing_range=world.sensing.range, noise=world.sensing.noise, safety_range=self.safety_range,
            graph_radius=world.graph.radius, arena_size=(arena.width, arena.height) if arena.walls else None,
            obstacles=arena.obstacles, rng=sensing_rng,
            delay_steps=self.delay_steps, dropout=world.sensing.dropout, robot_delay_steps=world.robot_delay_steps,
            cameras=world.per_robot_camera,
            channel=CameraChannel.of(sensing_rng, world.robots.channel, world.robots.camera_range, world.robots.fov))
        # the collision channel's faults ([safety.ring], or [sensing]'s with faults = "all": robotsim.faults)
        self.proximity_faults = ProximityFaults(world) if faulty_proximity(world) else None
        # `[safety] sensor = "camera"`: the filter senses only the robots the cameras see (robotsim.faults)
        self.safety_camera = CameraProximity(world, self.robots) if world.safety.sensor == "camera" else None
        self.safety = SafetyFilter(world, self.lookahead) if world.safety.enabled else None
        self.robots.parts = [part for part in (self.sensor, self.proximity_faults, self.safety) if part is not None]
        self.safety_enabled = world.safety.enabled
        self._declare_reports()
        self._held: tuple[np.ndarray, np.ndarray] | None = None  # sample and hold: (u, own headings at the sample)
        self._base_gain = self.law.gain
        self._gain_scale = 1.0  # multiplies the law's gain live (set_gain_scale)
        self._recording = self._record  # stops for good once robots are added or removed
        self.time = 0.0  # s
        self.steps = 0  # control steps taken
        self.overrides: dict[int, tuple[float, float]] = {}  # robot -> (v, omega), e.g. keyboard driving
        self._keep_odometry_anchor()
        self.initial_poses = self.robots.poses.copy()  # the prediction's start: t = 0, or the last live change
        self.safety_active_steps = 0.0
        # one Verlet neighbour list feeds the proximity graph, safety sensing and clearance accounting
        self._neighbours = self.neighbour_list()
        self.search: NeighbourSearch = self._neighbours.search(self.robots.poses[:, :2])
        self.topology: Topology = self.sensor.topology(self.search, self.static_topology)
        self.initial_report: GraphReport = analyze(self.topology)
        self.metrics = Metrics(self.view)
        self.theory = self.predictions()
        self.clearance = Clearance()  # geometric clearance accounting, every physics step
        self._account_clearance(self._candidate_pairs())
        self.wall_time = 0.0
        self.stage_seconds = np.zeros(len(STAGES))  # the last step's time per stage (s)
        self.recorder = Recorder(world, spec.count) if self._record else None
        if self.recorder is not None:
            self.recorder.record(self.view)

    def summary(self) -> Summary:
        """The summary of the run so far (robotsim.metrics.Summary; `to_dict()` for JSON)."""
        return self.metrics.summary()

    def predictions(self) -> dict[str, Any]:
        """What linear consensus theory predicts from the graph at t = 0 (or the last live change)."""
        robots = self.robots
        group = Group(poses=robots.poses, velocities=robots.velocities, radius=robots.radius,
                      max_speed=robots.max_speed, lookahead=self.lookahead, cluster_radius=0.0)
        return run_predictions(self.law, self.initial_report, self.topology, group, self.world,
                               gain=self.law.consensus_gain(), d_steps=self.delay_steps, p_steps=self.period_steps)

    # ------------------------------------------------------------------ the loop

    def neighbour_list(self) -> NeighbourList:
        """A Verlet neighbour list for the current robots' reach, told the radii every step asks (the
        proximity graph's and the safety range as neighbours, the contact reach as pairs): one pass answers
        them all."""
        graph = self.world.graph.radius if self.static_topology is None and self.world.graph.radius else 0.0
        robots = self.robots
        # m, the clearance accounting's query (radii and speeds change only with the population, which
        # builds a new list)
        self.contact_reach = contact_reach(robots.radius, robots.max_speed, self.world.sim.control_dt)
        # the bodies that may block a camera's line of sight come from the list too, when their reach is finite
        blocking = self.sensor.blocker_reach(robots.radius, robots.line_of_sight, robots.camera_range)
        cutoff = max(graph, self.safety_range, self.contact_reach, blocking if math.isfinite(blocking) else 0.0)
        return NeighbourList(cutoff, NEIGHBOUR_SKIN, radii=(graph, self.safety_range),
                             pair_radii=(self.contact_reach,))

    def _keep_odometry_anchor(self) -> None:
        """Odometry counts from here: the current poses and their compass (the arrays themselves: the table
        replaces them on every change and never writes into them, RobotState.set_motion)."""
        self._odometry_anchor = (self.robots.poses, self.robots.compass())

    def measure(self) -> Measurements:
        """Measurements for the current state (what every robot senses now)."""
        robots = self.robots
        leader: int | None = self.law.leader
        if not (leader is not None and 0 <= leader < robots.count and robots.leader_mask[leader]):
            leader = None
        poses, compass, turn_rates = robots.poses, robots.compass(), robots.velocities[:, 2]
        before, compass_before = self._odometry_anchor
        speeds, odometry, turn = own_motion(before, compass_before, poses, compass, robots.velocities)
        self.sensor.remember(self.steps, poses, speeds, turn_rates)  # the delay's ring buffer (none: no-op)
        measured = self.sensor.measure(
            poses, speeds, self.topology, self.search, turn_rates=turn_rates, radius=robots.radius,
            max_speed=robots.max_speed, max_turn_rate=robots.max_turn_rate, leader=leader, odometry=odometry,
            odometry_turn=turn, compass=compass, graph_of_search=self.static_topology is None, fov=robots.fov,
            line_of_sight=robots.line_of_sight, camera_range=robots.camera_range)
        if self.proximity_faults is not None:
            measured = self.proximity_faults.apply(measured, self.steps, poses[:, :2], compass, self.search,
                                                   self.sensor, self.safety_camera)
        elif self.safety_camera is not None:
            measured = self.safety_camera.apply(measured, poses[:, :2], compass, self.search, self.safety_range)
        return measured

    def _candidate_pairs(self) -> np.ndarray:
        """Pairs that could touch before the next control step (from this step's neighbour search)."""
        return self.search.pairs(self.contact_reach)

    def _account_clearance(self, pairs: np.ndarray) -> None:
        self.clearance.update(pairs, self.robots.poses[:, :2], self.robots.radius, self.search)

    def step(self) -> None:
        """One control step: sense -> control -> safety -> actuate -> physics (control_dt / dt substeps)."""
        clock = _time.perf_counter
        started = clock()
        stage = self.stage_seconds  # seconds spent in each of STAGES this step (tools/bench.py reads it)
        sim = self.world.sim
        robots = self.robots
        measurements = self.measure()
        t1 = clock()
        u = self._control(measurements)
        if self.overrides:
            for index, (v, omega) in self.overrides.items():
                if 0 <= index < robots.count:
                    u[index] = (v, omega * self.lookahead)
        t2 = clock()
        if self.safety is not None and self.safety_enabled:
            u = self.safety(measurements, u, self.law.targets)
            self.safety_active_steps += self.safety.active_fraction
        t3 = clock()
        pairs = self._candidate_pairs()
        robots.set_commands(*point_to_unicycle(u, self.lookahead, robots.max_speed, robots.max_turn_rate))
        t4 = clock()
        actuate, physics, record = t4 - t3, 0.0, 0.0
        for _ in range(self._substeps):
            a = clock()
            self.physics.command(robots.speed_command, robots.turn_command, sim.dt)  # aimed from this state
            b = clock()
            self.physics.step(sim.dt)
            robots.set_motion(*self.physics.read())
            c = clock()
            self._account_clearance(pairs)
            actuate += b - a
            physics += c - b
            record += clock() - c
        self.steps += 1
        self.time = self.steps * sim.control_dt
        t5 = clock()
        # This step's measurements and command are done with (a law or observer that keeps them holds its own
        # reference): let them go before the next step's neighbour search allocates, so that the two are not
        # alive together at the step's memory peak.
        del measurements, u
        self.search = self._neighbours.search(robots.poses[:, :2])
        self.topology = self.sensor.topology(self.search, self.static_topology)
        t6 = clock()
        self.metrics(self.view)
        if self.recorder is not None and self._recording:
            self.recorder.record(self.view)
        t7 = clock()
        stage[0] = (t1 - started) + (t6 - t5)  # sense: measurements and the next step's neighbour search
        stage[1] = t2 - t1  # control
        stage[2] = t3 - t2  # safety
        stage[3] = actuate  # actuate: unicycle mapping, saturation, batched command writes
        stage[4] = physics  # physics: pymunk steps and the batched state reads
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
        headings = self.robots.poses[:, 2]
        if self.period_steps <= 1:
            self._keep_odometry_anchor()  # odometry counts from each law call
            return self._call_law(measurements)
        held = self._held
        if held is None or self.steps % self.period_steps == 0:
            u = np.array(self._call_law(measurements), dtype=float)
            self._keep_odometry_anchor()
            self._held = (u.copy(), headings.copy())
            return u
        u, held_headings = held
        if self.law.hold_in_world_frame:
            return rotate(u, wrap_angle(held_headings - headings))
        return u.copy()

    def run(self, until: float | None = None, *, duration: float | None = None,
            observers: Iterable[Observer] = (),
            progress: Callable[[int, int], None] | None = None) -> Result:
        """Run TO sim time `until` s (default world.sim.duration), or FOR `duration` more seconds from now.

        `run()` after 100 steps of a 30 s world ends at t = 30 s; `run(duration=30)` at t = 31 s. An `until` at or
        before the current time takes no step. Observers get `self.view` once before the first step and after every
        control step; `progress(done, total)` after every step.
        """
        control_dt = self.world.sim.control_dt
        if until is not None and duration is not None:
            raise ValueError("run: give until (a sim time to run to) or duration (seconds to run for), not both")
        if duration is not None:
            if not duration >= 0:
                raise ValueError(f"run: duration must be >= 0 s, got {duration}")
            total = int(round(duration / control_dt))
        else:
            end = self.world.sim.duration if until is None else until
            total = max(0, int(round((end - self.time) / control_dt)))
        observers = list(observers)
        for observer in observers:
            observer(self.view)
        for k in range(total):
            self.step()
            for observer in observers:
                observer(self.view)
            if progress is not None:
                progress(k + 1, total)
        return Result(summary=self.summary(), recorder=self.recorder)

    def reset(self) -> None:
        """Back to the world's initial state: the same as a fresh Simulation(world) (same seed and graph)."""
        self.law = make_law(self.world)
        self._start()

    # ------------------------------------------------------------------ live edits (the sandbox's)

    @property
    def live(self) -> Simulation:
        """The live edits, `sim.live.add_robot(...)`: the simulation's own methods of that name."""
        return self

    @property
    def gain_scale(self) -> float:
        """Factor on the world's consensus gain (set it live with `set_gain_scale`)."""
        return self._gain_scale

    @property
    def gain(self) -> float:
        """The consensus gain in use now: the world's gain times gain_scale (1/s)."""
        return self._base_gain * self._gain_scale

    def set_gain_scale(self, value: float) -> None:
        """Scale the world's consensus gain by `value` (> 0); predictions follow the live gain."""
        if not value > 0:
            raise ValueError(f"gain_scale must be > 0, got {value}")
        self._gain_scale = float(value)
        self.law.gain = self._base_gain * self._gain_scale
        self.theory = self.predictions()

    def set_safety(self, enabled: bool) -> None:
        """Switch the safety filter on or off (built on first use if the world had it off); the law may
        switch its own mode with it (the rendezvous estimator does)."""
        if enabled and self.safety is None:
            self.safety = SafetyFilter(self.world, self.lookahead, count=self.count)
            self.robots.parts.append(self.safety)
        changed = bool(enabled) != self.safety_enabled
        self.safety_enabled = bool(enabled)
        self._declare_reports()
        self.robots.cache.limits_changed()  # the cluster radius allows for the margin only with the filter on
        if changed:
            self.law.safety_changed(self.safety_enabled)

    def _declare_reports(self) -> None:
        """Tell the sensor which neighbour-report fields to gather: the law's `reports`, and those the safety
        filter reads of these robots while it is on (SafetyFilter.reads: the others are not gathered, and
        raise on use naming the law); again whenever robots are added or removed."""
        reports = frozenset(self.law.reports)
        if self.safety is not None and self.safety_enabled:
            reports |= self.safety.reads(self.robots.radius, self.robots.max_speed)
        self.sensor.declare(reports, f"law {type(self.law).__qualname__}")

    def teleport(self, index: int, position: Any, heading: float | None = None) -> None:
        """Move robot `index` to `position` (m), e.g. dragged with the mouse; the others react from here."""
        self.physics.teleport(index, position, heading)
        self._restart_from_here(population_changed=False)

    def add_robot(self, position: Any, heading: float = 0.0) -> int:
        """Add a robot like its nearest follower at `position` (m); returns its number (the last one).

        It joins proximity graphs by their rule; on a fixed graph it senses (and, if undirected, is sensed
        by) its nearest robot. The law gives it its state rows (a formation slot where it was put).
        """
        position = np.asarray(position, dtype=float).reshape(2)
        row, nearest = new_robot_row(self.robots, position)
        poses_before = self.robots.poses.copy()
        index = self.physics.add_robot(position, float(heading), float(row["radius"]), float(row["mass"]))
        if self.sensor.channel is not None:  # its camera's errors and loss are its template's too
            self.sensor.channel.robot_added(template_robot(self.robots, position))
        self.robots.add(**row)
        if self.static_topology is not None:
            self.static_topology = with_robot(self.static_topology, nearest)
        self.law.robot_added(position, poses_before)
        self._restart_from_here(population_changed=True)
        return index

    def remove_robot(self, index: int) -> None:
        """Remove robot `index`; later robots are renumbered down by one (their ids stay)."""
        if not 0 <= index < self.count:
            raise IndexError(f"no robot {index} (there are {self.count})")
        self.physics.remove_robot(index)
        if self.sensor.channel is not None:
            self.sensor.channel.robot_removed(index)
        self.robots.remove(index)
        if self.static_topology is not None:
            self.static_topology = without_robot(self.static_topology, index)
        self.law.robot_removed(index)
        self.overrides = {k - (k > index): v for k, v in self.overrides.items() if k != index}
        self._restart_from_here(population_changed=True)

    def _restart_from_here(self, *, population_changed: bool) -> None:
        """Re-read the state after a live edit; estimates, the prediction and convergence restart here."""
        robots = self.robots
        robots.set_motion(*self.physics.read())
        if population_changed:  # new radii and speeds may reach farther; rows are renumbered
            self._declare_reports()  # the filter reads the neighbours' radii and speeds if the robots now differ
            self._neighbours = self.neighbour_list()
            self._recording = False  # the recorder's arrays have a fixed robot count
            self._held = None
        self.search = self._neighbours.search(robots.poses[:, :2])
        self.topology = self.sensor.topology(self.search, self.static_topology)
        self.initial_poses = robots.poses.copy()
        self._keep_odometry_anchor()
        self.metrics.restart()
        self.law.restart(robots.count)  # consensus estimates start again from here, like the prediction
        if population_changed:  # a move keeps a fixed graph (and its spectrum); adding or removing does not
            self.initial_report = analyze(self.topology)
        self.theory = self.predictions()
