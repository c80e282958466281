"""`check_law(LawClass, world)`: a law checked against the contract's rules, each broken rule in one line.

It builds the law for the world's robots and steps it on generated measurements: random neighbour sets that
change every step (robots with no neighbours, and a step with no edges at all), robots added and removed,
a restart. Beside it, it builds the same law twice more: once alike (the commands must be the same bits:
deterministic) and once from the world with every robot's start moved and turned (the commands must not
change: a law sees relative measurements only, and the leader alone may use its own pose). A law that
keeps every rule gets an empty list:

    >>> from robotsim.laws import check_law
    >>> check_law(FiniteTime, "examples/finite_time.toml")
    []

The measurements are built from their public fields (robotsim.sensing.Measurements), imported when a
check runs: this module imports numpy only.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from collections.abc import Callable, Iterator
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from .base import Law, LawContext
from .quantity import Quantity

if TYPE_CHECKING:
    from ..errors import ConfigError
    from ..sensing import Measurements
    from ..world import World

__all__ = ["check_law"]

STEPS = 8  # control steps in each phase of the check
TOLERANCE = 1e-9  # m/s, commands that must agree (moved world, restart) agree to this
NEIGHBOURS = 6  # each robot senses up to this many others in a generated step


def check_law(law_class: type[Law], world: World | str | os.PathLike[str], *, seed: int = 0) -> list[str]:
    """Every rule of the law contract `law_class` breaks, one line each, for the robots of `world` (a World or
    a world file); an empty list when it keeps them all. `seed` draws the generated measurements."""
    from ..config import load

    if isinstance(world, (str, os.PathLike)):
        world = load(world)
    label = getattr(law_class, "__qualname__", repr(law_class))
    given: Any = law_class
    if not (isinstance(given, type) and issubclass(given, Law)):
        return [f"{label}: not a subclass of robotsim.laws.Law"]
    problems = _Problems(label)
    if not law_class.doc():
        problems.add("doc", "no docstring: `robotsim laws` prints its first line as the law's doc")
    params = _parameters(law_class, world, problems)
    if params is None:
        return problems.lines
    make = _maker(law_class, world, params, problems)
    law = make(world)
    if law is None:
        return problems.lines
    _check_declared(law, world.robots.count, problems)
    twin, moved = make(world), make(_moved(world, seed))
    if twin is None or moved is None:
        return problems.lines
    stepper = _Stepper(law, world, seed, problems)
    stepper.run([law, twin, moved], STEPS)
    if not problems.broke("deterministic"):  # a law that is not cannot be compared with a new one
        stepper.restart_matches_a_new_law(make)
    stepper.add_and_remove()
    return problems.lines


class _Problems:
    """The lines found, one per rule (the first time it is broken)."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.lines: list[str] = []
        self._rules: set[str] = set()

    def broke(self, rule: str) -> bool:
        return rule in self._rules

    def add(self, rule: str, message: str) -> None:
        if rule not in self._rules:
            self._rules.add(rule)
            self.lines.append(f"{self.label}: {message}")


class _Table:
    """The `[controller]` table as Law.configure sees it, for a law the world file does not name."""

    def __init__(self, source: str, given: set[str]) -> None:
        self.source, self.given = source, given

    def has(self, name: str) -> bool:
        return name in self.given

    def error(self, name: str, message: str) -> ConfigError:
        return self.error_at(f"controller.{name}", message)

    def error_at(self, keypath: str, message: str) -> ConfigError:
        from ..errors import ConfigError

        return ConfigError(f"{self.source}: {keypath}: {message}")


def _parameters(law_class: type[Law], world: World, problems: _Problems) -> dict[str, Any] | None:
    """The law's parameter values: the world's when its [controller] names this law, else the defaults through
    the law's own configure; each within its declared bounds."""
    from .registry import find

    try:
        named = find(world.controller.kind, world.source) is law_class
    except Exception:
        named = False
    if named:
        params = dict(world.controller.params)
    else:
        params = {p.name: p.default for p in law_class.parameters}
        try:
            params = law_class.configure(params, _Table(world.source, set()), world.robots)
        except Exception as exc:
            problems.add("configure", f"configure raised {type(exc).__name__}: {exc}")
            return None
    for p in law_class.parameters:
        value = params.get(p.name, p.default)
        wrong = p.problem(value)
        if wrong is None and p.check is not None and value is not None:
            wrong = p.check(value)
        if wrong is not None:
            problems.add(f"bounds {p.name}", f"parameter {p.name} = {value!r} {wrong}")
    return params


def _maker(law_class: type[Law], world: World, params: dict[str, Any],
           problems: _Problems) -> Callable[..., Law | None]:
    """A function that builds the law from a world (and a random generator), or notes why it cannot."""
    from . import build_law
    from .registry import LawError

    def make(on: World, rng: np.random.Generator | None = None) -> Law | None:
        context = LawContext(world=on, lookahead=on.lookahead, params=MappingProxyType(dict(params)),
                             rng=rng if rng is not None else np.random.default_rng(world.seed))
        try:
            return build_law(law_class, context)
        except LawError as exc:
            problems.add("build", str(exc))
        except Exception as exc:
            problems.add("build", f"building it failed: {type(exc).__name__}: {exc}")
        return None

    return make


def _check_declared(law: Law, count: int, problems: _Problems) -> None:
    """What the loop reads of a built law has its declared type."""
    declared: dict[str, Any] = {name: getattr(law, name) for name in ("quantity", "reference")}
    if not isinstance(declared["quantity"], Quantity):
        problems.add("quantity", f"quantity is {declared['quantity']!r}, not a robotsim.laws.Quantity")
    if not (isinstance(law.gain, (int, float)) and math.isfinite(law.gain)):
        problems.add("gain", f"gain is {law.gain!r}, not a finite number")
    if not (isinstance(law.leader, (int, np.integer)) and -1 <= law.leader < count):
        problems.add("leader", f"leader is {law.leader!r}, not a robot number or -1")
    if declared["reference"] is not None and not callable(declared["reference"]):
        problems.add("reference", f"reference is {declared['reference']!r}: a function of time, or None")
    _check_targets(law, count, problems)
    for name in law.state:
        if not hasattr(law, name):
            problems.add(f"state {name}", f"declares state {name!r} but has no attribute {name!r} after __init__")


def _check_targets(law: Law, count: int, problems: _Problems) -> None:
    targets = law.targets
    if targets is not None and not (isinstance(targets, np.ndarray) and targets.shape == (count, 2)
                                    and np.isfinite(targets).all()):
        shape = getattr(targets, "shape", type(targets).__name__)
        problems.add("targets", f"targets must be None or a finite (N, 2) = ({count}, 2) array, got {shape}")


def _moved(world: World, seed: int) -> World:
    """`world` with every robot's start moved and turned (the same robots, the same parameters)."""
    rng = np.random.default_rng(seed + 1)
    robots = world.robots
    angle = float(rng.uniform(0.5, 2.5))
    turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    positions = np.asarray(robots.positions, dtype=float) @ turn.T + rng.uniform(1.0, 3.0, 2)
    positions += rng.normal(0.0, 0.2, positions.shape)
    headings = np.asarray(robots.headings, dtype=float) + angle + rng.normal(0.0, 0.3, robots.count)
    for array in (positions, headings):
        array.setflags(write=False)
    return dataclasses.replace(world, robots=dataclasses.replace(robots, positions=positions, headings=headings))


class _Stepper:
    """Generated measurements for the law's robots, stepped through the checks."""

    def __init__(self, law: Law, world: World, seed: int, problems: _Problems) -> None:
        self.law, self.problems = law, problems
        self.rng = np.random.default_rng(seed)
        self.dt = float(world.sim.control_dt)
        self.time = 0.0
        robots = world.robots
        self.radius = np.array(robots.radius, dtype=float)
        self.max_speed = np.array(robots.max_speed, dtype=float)
        self.max_turn_rate = np.array(robots.max_turn_rate, dtype=float)
        n = robots.count
        self.size = max(1.0, math.sqrt(n) * 0.5)  # m, the side of the square the generated robots sit in
        self.poses = np.column_stack((self.rng.uniform(0, self.size, (n, 2)), self.rng.uniform(-math.pi, math.pi, n)))
        self.previous: np.ndarray | None = None
        self.phase = ""  # where in the check a step is, for the lines: e.g. "after robot_added, "

    @property
    def count(self) -> int:
        return len(self.poses)

    def measurements(self, edges: str = "random") -> Measurements:
        """One step's measurements of the current poses (odometry since the last call), `edges` random (with
        a robot that senses no one) or none."""
        from ..geometry import to_body_frame
        from ..sensing import Measurements, NotGathered

        n, rng, poses = self.count, self.rng, self.poses
        degree = rng.integers(0, min(NEIGHBOURS, n - 1) + 1, n) if edges == "random" and n > 1 else np.zeros(n, int)
        if n:
            degree[rng.integers(n)] = 0  # a robot that senses no one this step
        receiver = np.repeat(np.arange(n, dtype=np.intp), degree)
        sender = (receiver + rng.integers(1, max(n, 2), receiver.size)) % max(n, 1)  # anyone but itself
        receiver, sender = receiver.astype(np.intp), sender.astype(np.intp)
        weight = rng.uniform(0.5, 2.0, receiver.size)
        in_degree = np.bincount(receiver, weights=weight, minlength=n).astype(float)
        difference = poses[sender, :2] - poses[receiver, :2]
        relative = to_body_frame(difference, poses[receiver, 2])
        heading_unit = np.exp(1j * (poses[sender, 2] - poses[receiver, 2]))
        speed = rng.uniform(0.0, 1.0, n) * self.max_speed
        turn_rate = rng.uniform(-1.0, 1.0, n) * np.minimum(self.max_turn_rate, 2.0)
        budget = np.divide(self.max_speed, in_degree, out=np.full(n, np.inf), where=in_degree > 0)
        near_receiver, near_sender = receiver, sender  # the robots it senses for safety: its neighbours here
        odometry = None
        if self.previous is not None and len(self.previous) == n:
            moved = to_body_frame(poses[:, :2] - self.previous[:, :2], self.previous[:, 2])
            odometry = np.column_stack((moved, np.angle(np.exp(1j * (poses[:, 2] - self.previous[:, 2])))))
        leader = self.law.leader if 0 <= self.law.leader < n else None
        # what the neighbours report, for the fields the law declares (the others are not gathered, as in a run)
        reports: dict[str, Any] = {"sender_speed": speed[sender], "sender_turn_rate": turn_rate[sender],
                                   "sender_budget": budget[sender], "near_radius": self.radius[near_sender],
                                   "near_max_speed": self.max_speed[near_sender]}
        for name in reports:
            if name not in type(self.law).reports:
                reports[name] = NotGathered(name, f"law {type(self.law).__qualname__}")
        return Measurements(
            count=n, receiver=receiver, sender=sender, weight=weight, relative_position=relative,
            relative_heading_unit=heading_unit, in_degree=in_degree, near_receiver=near_receiver.copy(),
            near_relative_position=relative.copy(), near_relative_heading_unit=np.exp(
                1j * (poses[near_sender, 2] - poses[near_receiver, 2])),
            wall_receiver=np.zeros(0, np.intp),
            wall_relative_position=np.zeros((0, 2)), radius=self.radius.copy(), max_speed=self.max_speed.copy(),
            max_turn_rate=self.max_turn_rate.copy(), speed=speed, turn_rate=turn_rate, leader=leader,
            leader_pose=None if leader is None else poses[leader].copy(), odometry=odometry,
            odometry_turn=None if odometry is None else np.exp(1j * odometry[:, 2]), **reports)

    def advance(self) -> None:
        """The robots move a little (what the odometry of the next measurements reports)."""
        self.previous = self.poses.copy()
        step = self.rng.normal(0.0, 0.02, self.poses.shape)
        self.poses = self.poses + step
        self.time += self.dt

    def step(self, law: Law, m: Measurements) -> np.ndarray | None:
        """law.step on its own copy of `m`, its output checked; None when it raised or broke a rule."""
        kept = copy.deepcopy(m)
        mine = copy.deepcopy(m)
        u: Any
        try:
            u = law.step(mine, self.time)
        except Exception as exc:
            from ..sensing import UndeclaredReport
            from .registry import user_frame

            at = user_frame(exc, type(law))
            if isinstance(exc, UndeclaredReport):
                self.problems.add("reports", f"step reads m.{exc.field} but does not declare it: add "
                                             f"{exc.field!r} to its reports ({at or 'its step'})")
                return None
            self.problems.add("raises", f"step raised {type(exc).__name__}: {exc} ({at + ', ' if at else ''}"
                                        f"{self.phase}{m.count} robots, {m.edge_count} edges, t = {self.time:g} s)")
            return None
        changed = [name for name, before in _fields(kept) if not _same(before, getattr(mine, name))]
        if changed:
            self.problems.add("mutates", f"step writes into its measurements ({', '.join(changed)}): copy an "
                                         f"array before editing it")
        if not isinstance(u, np.ndarray):
            self.problems.add("type", f"step returned a {type(u).__name__}, not a numpy array")
            return None
        if u.shape != (m.count, 2):
            self.problems.add("shape", f"step returned shape {u.shape}, not (N, 2) = ({m.count}, 2) "
                                       f"({self.phase}{m.edge_count} edges)")
            return None
        if not np.issubdtype(u.dtype, np.floating):
            self.problems.add("dtype", f"step returned dtype {u.dtype}, not a float array")
        if not np.isfinite(u).all():
            self.problems.add("finite", f"step returned NaN or infinity ({self.phase}{m.count} robots, "
                                        f"{m.edge_count} edges, t = {self.time:g} s)")
            return None
        if any(np.shares_memory(u, array) for _, array in _fields(mine) if isinstance(array, np.ndarray)):
            self.problems.add("aliases", "step returned an array of its measurements: return a new array")
        _check_targets(law, m.count, self.problems)
        return np.asarray(u, dtype=float)

    def run(self, laws: list[Law], steps: int) -> None:
        """`steps` control steps of `laws` (the law, a twin built alike, one built in the moved world) on the same
        measurements: the twin's commands must be the same bits, the moved one's the same but for the leader."""
        law, twin, moved = laws
        for k in range(steps):
            m = self.measurements("none" if k == steps - 1 else "random")
            outputs = [self.step(each, m) for each in laws]
            self.advance()
            u, u_twin, u_moved = outputs
            if u is None or u_twin is None or u_moved is None:
                continue
            if not np.array_equal(u, u_twin):
                self.problems.add("deterministic", "two laws built alike gave different commands on the same "
                                                   "measurements: draw random numbers from self.context.rng")
                continue
            rows = np.arange(m.count) != law.leader
            if not np.allclose(u[rows], u_moved[rows], rtol=0.0, atol=TOLERANCE):
                self.problems.add("absolute", "reads absolute state: moving every robot's start in the world "
                                              "changed its commands on the same relative measurements")

    def restart_matches_a_new_law(self, make: Callable[..., Law | None]) -> None:
        """After restart(N) the law commands as a new one does, from the same random state."""
        law = self.law
        law.restart(self.count)
        rng = copy.deepcopy(law.context.rng)
        fresh = make(law.context.world, rng)
        if fresh is None:
            return
        for _ in range(STEPS // 2):
            m = self.measurements()
            u, u_fresh = self.step(law, m), self.step(fresh, m)
            self.advance()
            if u is not None and u_fresh is not None and not np.allclose(u, u_fresh, rtol=0.0, atol=TOLERANCE):
                self.problems.add("restart", "ignores restart: after restart(N) its commands differ from a new "
                                             "law's on the same measurements (reset its estimates there)")
                return

    def add_and_remove(self) -> None:
        """A robot added (state arrays grow by a row), stepped, one removed (rows go, the leader renumbered)."""
        law, n = self.law, self.count
        position = self.rng.uniform(0, self.size, 2)
        law.robot_added(position, self.poses.copy())
        self._check_rows(n + 1, "robot_added")
        self.poses = np.vstack((self.poses, [*position, self.rng.uniform(-math.pi, math.pi)]))
        self.radius, self.max_speed, self.max_turn_rate = (np.append(a, a[-1] if a.size else 0.1) for a in
                                                           (self.radius, self.max_speed, self.max_turn_rate))
        self.previous = None
        self.phase = "after robot_added, "
        law.restart(n + 1)
        for _ in range(2):
            self.step(law, self.measurements())
            self.advance()
        for index in (0, n):  # the first robot (often the leader), then the added one (now the last)
            if self.count == 0:
                break
            leader = law.leader
            law.robot_removed(index)
            expected = -1 if index == leader else leader - (index < leader)
            if leader >= 0 and law.leader != expected:
                self.problems.add("leader", f"robot_removed({index}) left leader = {law.leader}, not {expected}")
            keep = np.arange(self.count) != index
            self.poses, self.radius, self.max_speed, self.max_turn_rate = (
                a[keep] for a in (self.poses, self.radius, self.max_speed, self.max_turn_rate))
            self.previous = None
            self.phase = "after robot_removed, "
            self._check_rows(self.count, "robot_removed")
            law.restart(self.count)
            self.step(law, self.measurements())
            self.advance()

    def _check_rows(self, count: int, hook: str) -> None:
        for name in self.law.state:
            array = getattr(self.law, name, None)
            if isinstance(array, np.ndarray) and len(array) != count:
                self.problems.add(f"rows {name}", f"after {hook} its state {name!r} has {len(array)} rows for "
                                                  f"{count} robots")


def _fields(m: Measurements) -> Iterator[tuple[str, Any]]:
    """(name, value) of every dataclass field of `m`."""
    for f in dataclasses.fields(m):
        yield f.name, getattr(m, f.name)


def _same(a: Any, b: Any) -> bool:
    if a is b:  # (a field not gathered is the same placeholder in every copy)
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and \
            bool(np.array_equal(a, b, equal_nan=True))
    return bool(a == b)
