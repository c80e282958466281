"""The law contract: everything robotsim needs to know about a consensus law, in one object.

A law is a subclass of `Law`. Its class declares
- `name` and a docstring whose first line is the one-line doc `robotsim laws` prints;
- `parameters`: the world file's `[controller]` keys it reads beyond the common ones (kind, gain, lookahead,
  period), each a `Parameter` with a type, default, unit, check and doc; `robotsim.config` validates them with
  the same `FILE: controller.KEY: message` errors as every other key;
- `state`: the names of its per-robot arrays (one row per robot), which live edits resize without the
  simulation knowing what they mean;
- `quantity`: what it drives to agreement (look-ahead points in m, headings in rad, formation errors in m),
  from which the disagreement, the convergence test and the theory's prediction follow.
An instance is built once per simulation, `Law(context)`, and its `step(measurements, time)` returns the
(N, 2) body-frame velocity of each robot's look-ahead point (robotsim.actuation maps it to v, omega). `step`
sees `Measurements` (relative, body-frame) and its own state only, never absolute poses.

The observer side (`driven`, `disagreement`, `condition`, `predict`) judges the run from a `Group` of absolute
poses: that is for the summary and the pictures, never for control.

This module imports numpy only, so world files can be validated without the simulator's heavy dependencies.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._lazy import kernels as _kernels
from ..geometry import wrap_angle

if TYPE_CHECKING:
    from ..sensing import Measurements
    from ..world import World

__all__ = ["Law", "Parameter", "Quantity", "Group", "LawContext", "Condition", "POINTS", "HEADINGS",
           "FORMATION", "lookahead_points", "circular_mean", "HOLD_TIME"]

HOLD_TIME = 1.0  # s, how long a law's condition must hold to count as converged
SETTLED_SPEED_FRACTION = 0.02  # a group is at rest when its mean speed is below 2 % of max_speed
POINT_TOLERANCE = 0.01  # m, look-ahead points closer than this (RMS) to their mean have met
HEADING_TOLERANCE = 0.05  # rad
FORMATION_TOLERANCE = 0.05  # m
NOISE_FLOOR_FACTOR = 2.0  # with sensing noise, met = disagreement within this factor of the predicted floor


def lookahead_points(poses: np.ndarray, lookahead: float, compass: np.ndarray | None = None) -> np.ndarray:
    """(..., 2) the points `lookahead` m ahead of each pose's centre along its heading: (..., 3) poses.

    `compass`, for (N, 3) poses, is their exp(1j heading) (N,) when the caller has it already (the
    simulation computes it once per state): its real and imaginary parts are the cosine and sine this
    would take, so the points are the same bits without the trigonometry."""
    if compass is not None and poses.ndim == 2:
        return poses[:, :2] + np.ascontiguousarray(compass, dtype=np.complex128).view(np.float64).reshape(-1, 2) \
            * lookahead
    h = poses[..., 2]
    ahead = np.empty((*h.shape, 2))  # filled in place: np.stack costs more than the rest at small N
    np.cos(h, out=ahead[..., 0])
    np.sin(h, out=ahead[..., 1])
    ahead *= lookahead
    return poses[..., :2] + ahead


def circular_mean(angles: np.ndarray) -> float:
    """The mean direction of `angles` (rad), atan2 of the mean sine and cosine; 0 for no angles."""
    angles = np.asarray(angles, dtype=float)
    if angles.size == 0:
        return 0.0
    return math.atan2(float(np.mean(np.sin(angles))), float(np.mean(np.cos(angles))))


@dataclass(frozen=True)
class Parameter:
    """One `[controller]` key a law reads: its type, default, unit, bounds, an optional check, one line of doc.

    `kind` is float, int, bool, str or "vectors" (a list of [x, y] pairs, e.g. formation offsets). `check`
    takes the value and returns an error message (or None when it is fine).
    """

    name: str
    kind: type | str
    default: Any
    unit: str = ""
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    strict_min: bool = False
    choices: tuple[str, ...] | None = None
    check: Callable[[Any], str | None] | None = None

    def describe(self) -> str:
        """`name = default unit: doc` for `robotsim laws`."""
        kind = self.kind if isinstance(self.kind, str) else self.kind.__name__
        default = "none" if self.default is None else repr(self.default)
        bounds = []
        if self.minimum is not None:
            bounds.append(f"{'>' if self.strict_min else '>='} {self.minimum:g}")
        if self.maximum is not None:
            bounds.append(f"<= {self.maximum:g}")
        if self.choices:
            bounds.append(" | ".join(self.choices))
        extra = f" [{', '.join(bounds)}]" if bounds else ""
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.name} ({kind}{extra}) = {default}{unit}: {self.doc}"


@dataclass(frozen=True)
class Quantity:
    """What a law drives to agreement: its name, unit and whether it is a point in the plane (drawn as one)."""

    name: str
    unit: str  # "m" or "rad"
    points: bool  # (N, 2) points in the plane; else (N,) values (headings: circular)


POINTS = Quantity("look-ahead point", "m", points=True)
HEADINGS = Quantity("heading", "rad", points=False)
FORMATION = Quantity("formation error", "m", points=False)


@dataclass(frozen=True)
class LawContext:
    """What a law is built from: the validated world, its look-ahead (m), its own parameters' values, and its
    own random stream (seeded from the world's seed, apart from sensing's: a law that draws keeps runs
    reproducible and leaves every other stream as it was)."""

    world: World
    lookahead: float
    params: Mapping[str, Any]
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    @property
    def count(self) -> int:
        return self.world.robots.count


@dataclass
class Group:
    """The robots as an observer sees them (absolute, for metrics and pictures; never for control)."""

    poses: np.ndarray  # (N, 3) x, y, heading
    velocities: np.ndarray  # (N, 3) vx, vy, omega
    radius: np.ndarray  # (N,) m
    max_speed: np.ndarray  # (N,) m/s
    lookahead: float  # m
    cluster_radius: float  # m, how far from their centroid packed bodies may sit (1.5 hexagonal-packing radii)
    noise_floor: float | None = None  # predicted steady-state disagreement under sensing noise (law's unit)
    compass: np.ndarray | None = None  # (N,) complex exp(1j heading) of poses, when the simulation has it

    @property
    def count(self) -> int:
        return len(self.poses)

    def at_rest(self) -> bool:
        """The group's mean speed is below SETTLED_SPEED_FRACTION of the fastest robot's max_speed."""
        if self.count == 0:
            return True
        return self._spread_and_speed()[1]

    def _spread_and_speed(self) -> tuple[float, bool]:
        """(largest centre distance from the centroid (m), at rest) of a non-empty group: one compiled pass
        (robotsim.kernels.spread_and_speed)."""
        # the arrays as they are laid out (the physics' read leaves them by columns): no copies
        spread, mean_speed, fastest = _kernels().spread_and_speed(
            np.asarray(self.poses, dtype=np.float64), np.asarray(self.velocities, dtype=np.float64),
            _floats(self.max_speed))
        return spread, bool(mean_speed < SETTLED_SPEED_FRACTION * max(fastest, 1e-9))


_FUSES_POINT_CONDITION: dict[type, bool] = {}  # law class -> _fuses_point_condition(class)


def _fuses_point_condition(cls: type[Law]) -> bool:
    """Whether law class `cls` tests convergence as Law does, by the fused look-ahead points' pass
    (condition, driven, disagreement and the pass itself not overridden): Law.observed_condition's check,
    worked out once per class."""
    known = _FUSES_POINT_CONDITION.get(cls)
    if known is None:
        known = _FUSES_POINT_CONDITION[cls] = (
            cls.condition is Law.condition and cls._point_numbers is Law._point_numbers
            and cls._points_verdict is Law._points_verdict and cls.driven is Law.driven
            and cls.disagreement is Law.disagreement)
    return known


def _floats(values: np.ndarray) -> np.ndarray:
    """`values` as a C-contiguous float64 array (itself when it is one), as the compiled helpers take them."""
    return np.ascontiguousarray(values, dtype=np.float64)


class Condition:
    """Whether a law's convergence condition holds now, and how it was met, in words and numbers.

    `how` is the sentence the summary prints (e.g. "look-ahead points agree: RMS 3e-07 m < 0.01 m"). The
    condition is tested after every control step but its sentence is read only when a summary is asked for,
    so a law may pass `explain`, a function that formats it on first use, instead of the text itself:
    formatting a few floats costs more than the test.
    """

    __slots__ = ("holds", "numbers", "_how", "_explain")

    def __init__(self, holds: bool, how: str = "", numbers: dict[str, float] | None = None, *,
                 explain: Callable[[], str] | None = None) -> None:
        self.holds = bool(holds)
        self.numbers: dict[str, float] = {} if numbers is None else numbers
        self._how: str | None = None if explain is not None and not how else how
        self._explain = explain

    @property
    def how(self) -> str:
        """The sentence saying how the condition was met, or why not (formatted once, when first read)."""
        if self._how is None:
            self._how = self._explain() if self._explain is not None else ""
        return self._how

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Condition):
            return NotImplemented
        return (self.holds, self.how, self.numbers) == (other.holds, other.how, other.numbers)

    __hash__ = None  # type: ignore[assignment]  # mutable numbers, as the dataclass it replaced

    def __repr__(self) -> str:
        return f"Condition(holds={self.holds!r}, how={self.how!r}, numbers={self.numbers!r})"


class Law:
    """Base class of a consensus law (see the module docstring); by default it drives look-ahead points."""

    name: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    state: ClassVar[tuple[str, ...]] = ()  # names of per-robot arrays, first axis = robots (None until used)
    quantity: Quantity = POINTS  # a class attribute; a law may choose per instance (e.g. by mode)
    drives: ClassVar[str] = ""  # what `robotsim laws` says it drives, when `quantity` depends on parameters
    # with [controller] period: hold the look-ahead point's world velocity (position laws) or (v, omega)
    hold_in_world_frame: ClassVar[bool] = True
    has_leader: ClassVar[bool] = False  # the law reads [controller] leader and [leader] trajectory

    def __init__(self, context: LawContext) -> None:
        self.context = context
        self.gain = float(context.world.controller.gain)  # 1/s; the sandbox scales it live
        self.lookahead = float(context.lookahead)  # m
        self.leader = -1  # the leader's robot number (it shifts when robots are removed), -1 for none
        self.targets: np.ndarray | None = None  # (N, 2) body-frame centre targets for the safety filter, or None

    # ------------------------------------------------------------------ the step

    def step(self, measurements: Measurements, time: float) -> np.ndarray:
        """(N, 2) body-frame velocity of each robot's look-ahead point (m/s) from what it sensed at `time` s."""
        raise NotImplementedError(f"law {self.name!r} has no step()")

    # ------------------------------------------------------------------ live edits

    def restart(self, count: int) -> None:
        """Start internal estimates again (after robots were moved, added or removed); `count` robots now."""

    def robot_added(self, position: np.ndarray, poses: np.ndarray) -> None:  # noqa: ARG002 - the hook's signature
        """A robot was appended at `position` (m; `poses` are everyone's before): one zero row per state array."""
        for name in self.state:
            array = getattr(self, name, None)
            if isinstance(array, np.ndarray) and len(array) == len(poses):
                setattr(self, name, np.concatenate((array, np.zeros((1, *array.shape[1:])))))

    def robot_removed(self, index: int) -> None:
        """Robot `index` was removed (later ones renumbered down): its rows go; the leader's number follows."""
        for name in self.state:
            array = getattr(self, name, None)
            if isinstance(array, np.ndarray) and index < len(array):
                setattr(self, name, np.delete(array, index, axis=0))
        if index == self.leader:
            self.leader = -1
        elif index < self.leader:
            self.leader -= 1

    def safety_changed(self, enabled: bool) -> None:
        """The safety filter was switched on or off live (a law may switch its own estimator mode with it)."""

    # ------------------------------------------------------------------ what it drives (observer side)

    def consensus_gain(self) -> float | None:
        """The g in x' = -g L x this law runs, or None when it is not of that form (no rates or bounds)."""
        return self.gain

    def driven(self, group: Group) -> np.ndarray:
        """The quantity the law drives, now: (N, 2) look-ahead points in m, or (N,) headings in rad."""
        if self.quantity is HEADINGS:
            return group.poses[:, 2].copy()
        return lookahead_points(group.poses, group.lookahead, group.compass)

    def disagreement(self, group: Group) -> float:
        """How far the group is from agreement on the driven quantity (RMS over robots, the quantity's unit)."""
        if group.count == 0:
            return 0.0
        values = self.driven(group)
        if self.quantity is HEADINGS:
            return float(np.sqrt(np.mean(wrap_angle(values - circular_mean(values)) ** 2)))
        # sqrt(mean(|v - mean(v)|^2)) in one compiled pass
        rows = _floats(values).reshape(group.count, -1)
        if rows.shape[1] >= 8:
            raise ValueError(f"law {self.name!r}: driven() gave {values.shape} values; it gives (N, 2) points "
                             f"or (N,) values")
        return float(_kernels().rms_disagreement(rows))

    def condition(self, group: Group) -> Condition:
        """Whether the group has met now. Points: they agree (RMS below POINT_TOLERANCE, or within twice the
        predicted noise floor), or, where bodies keep them apart, the group is at rest packed within the
        cluster radius. Values: the disagreement is below the tolerance of the quantity."""
        if group.count <= 1:
            return Condition(True, "one robot or none")
        fused = self._point_numbers(group)  # the look-ahead points' test in one compiled pass, where it is one
        d = self.disagreement(group) if fused is None else fused[0]
        unit = self.quantity.unit
        name = self.quantity.name
        if not self.quantity.points:
            tolerance = HEADING_TOLERANCE if unit == "rad" else FORMATION_TOLERANCE
            floor = group.noise_floor
            if floor is not None and floor * NOISE_FLOOR_FACTOR > tolerance:
                tolerance = floor * NOISE_FLOOR_FACTOR
            holds = d < tolerance
            return Condition(holds, numbers={"disagreement": d, "tolerance": tolerance},
                             explain=lambda: f"{name} RMS {d:.3g} {unit} {'<' if holds else 'not <'} "
                                             f"{tolerance:.3g} {unit}")
        return self._points_verdict(d, group.noise_floor, group.cluster_radius,
                                    group._spread_and_speed if fused is None else fused[1:])  # and at_rest()

    def _points_verdict(self, d: float, floor: float | None, cluster: float,
                        spread_and_rest: tuple[float, bool] | Callable[[], tuple[float, bool]]) -> Condition:
        """condition()'s verdict on look-ahead points from their numbers: the RMS disagreement d (m), the
        predicted noise floor, the cluster radius (m), and (the centres' spread (m), at rest), or a function
        that gives them (asked only when the points do not agree)."""
        name = self.quantity.name
        if floor is not None and floor > 0:
            if d < max(POINT_TOLERANCE, NOISE_FLOOR_FACTOR * floor):
                return Condition(True, numbers={"disagreement": d, "noise_floor": floor},
                                 explain=lambda: f"at the noise floor: {name}s RMS {d:.3g} m, predicted floor "
                                                 f"{floor:.3g} m")
        elif d < POINT_TOLERANCE:
            return Condition(True, numbers={"disagreement": d, "tolerance": POINT_TOLERANCE},
                             explain=lambda: f"{name}s agree: RMS {d:.3g} m < {POINT_TOLERANCE:g} m")
        spread, resting = spread_and_rest() if callable(spread_and_rest) else spread_and_rest
        numbers = {"disagreement": d, "spread": spread, "cluster_radius": cluster}
        if spread <= cluster and resting:
            return Condition(True, numbers=numbers,
                             explain=lambda: f"bodies keep the points apart: centres packed within {spread:.3g} m "
                                             f"of their centroid (cluster radius {cluster:.3g} m), at rest")
        return Condition(False, numbers=numbers,
                         explain=lambda: f"{name}s RMS {d:.3g} m"
                                         f"{f', predicted noise floor {floor:.3g} m' if floor else ''}; centres "
                                         f"within {spread:.3g} m of their centroid (packed: <= {cluster:.3g} m)"
                                         f"{'' if resting else ', still moving'}")

    def observed_condition(self, poses: np.ndarray, velocities: np.ndarray, compass: np.ndarray, lookahead: float,
                           max_speed: np.ndarray, noise_floor: float | None, cluster_radius: float
                           ) -> Condition | None:
        """condition() of the Group these would make (two robots or more), in one compiled pass and without
        building the Group, when condition() is this class's own test of look-ahead points as Law defines
        them (the fused path); None otherwise, and the caller asks condition(). The observer (robotsim.metrics)
        calls it after every control step: the same Condition, the Group's construction saved."""
        cls = type(self)
        if not (self.quantity.points and _fuses_point_condition(cls)):
            return None
        d, spread, mean_speed, fastest = _kernels().point_condition(
            poses, compass, float(lookahead), velocities, max_speed)
        return self._points_verdict(d, noise_floor, cluster_radius,
                                    (spread, bool(mean_speed < SETTLED_SPEED_FRACTION * max(fastest, 1e-9))))

    def _point_numbers(self, group: Group) -> tuple[float, float, bool] | None:
        """(disagreement, centres' spread (m), at rest) of a group of two or more, in one compiled pass, when
        the law drives the look-ahead points as this class defines them (driven and disagreement not
        overridden) and the group carries its compass: the same bits as disagreement() and
        Group._spread_and_speed(). None otherwise: the condition then asks those."""
        cls = type(self)
        if (group.compass is None or not self.quantity.points or cls.driven is not Law.driven
                or cls.disagreement is not Law.disagreement):
            return None
        d, spread, mean_speed, fastest = _kernels().point_condition(
            np.asarray(group.poses, dtype=np.float64), np.ascontiguousarray(group.compass, dtype=np.complex128),
            float(group.lookahead), np.asarray(group.velocities, dtype=np.float64),
            _floats(group.max_speed))
        return d, spread, bool(mean_speed < SETTLED_SPEED_FRACTION * max(fastest, 1e-9))

    def predict(self, weights: np.ndarray, group: Group) -> dict[str, Any]:
        """What linear consensus predicts the driven quantity meets at, from consensus weights p (sum p_i = 1):
        c = sum_i p_i z_i(0). Keys go into the summary beside the measured values."""
        values = self.driven(group)
        if self.quantity is HEADINGS:
            reference = circular_mean(values)
            heading = wrap_angle(reference + weights @ wrap_angle(values - reference))
            return {"predicted_heading": round(float(heading), 9)}
        if self.quantity.points:
            return {"predicted_meeting_point": np.round(weights @ values, 9).tolist()}
        return {}

    def measured(self, group: Group) -> dict[str, Any]:
        """The measured counterpart of `predict` (summary keys), e.g. the final mean of the driven points."""
        values = self.driven(group)
        if self.quantity is HEADINGS:
            return {"final_heading": round(circular_mean(values), 9)}
        if self.quantity.points and group.count:
            return {"final_meeting_point": np.round(values.mean(axis=0), 9).tolist()}
        return {}

    @classmethod
    def configure(cls, params: dict[str, Any], table: Any, robots: Any) -> dict[str, Any]:  # noqa: ARG003 - hook
        """Cross-checks between parameters, and with the robots, after each was validated on its own.

        `table.error(key, message)` returns the ConfigError to raise (`FILE: controller.KEY: message`).
        Returns the parameters to keep (a law may add derived ones).
        """
        return params

    @classmethod
    def doc(cls) -> str:
        """The first line of the law's docstring."""
        text = (cls.__doc__ or "").strip()
        return text.splitlines()[0] if text else ""
