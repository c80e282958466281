"""Judging a run: what a law drives to agreement, how far from agreement the group is, and whether it has met.

A `Quantity` is the judge a law declares (`Law.quantity`). It sees a `Group`, the robots as an observer sees
them (absolute poses: for the summary, the pictures and the theory, never for control), and answers:
- `driven(group)`: the quantity now, (N, 2) points in the plane or (N,) values;
- `disagreement(group)`: how far from agreement (RMS over robots, in the quantity's unit);
- `condition(group)`: whether the convergence condition holds now, as a `Condition` (numbers and a sentence);
- `predict(weights, group)` / `measured(group)`: the summary's prediction from consensus weights p
  (c = sum_i p_i z_i) and its measured counterpart.
The shipped judges are `POINTS` (look-ahead points, m) and `HEADINGS` (rad); a quantity that depends on a
law's own state (leader_follower's formation errors) is a subclass the law builds for itself.

This module imports numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, final

import numpy as np

from .._lazy import kernels as _kernels
from ..geometry import wrap_angle

__all__ = ["Quantity", "LookaheadPoints", "Headings", "Group", "Condition", "POINTS", "HEADINGS",
           "lookahead_points", "circular_mean", "HOLD_TIME", "POINT_TOLERANCE", "HEADING_TOLERANCE",
           "FORMATION_TOLERANCE", "NOISE_FLOOR_FACTOR", "SETTLED_SPEED_FRACTION"]

HOLD_TIME = 1.0  # s, how long a law's condition must hold to count as converged
SETTLED_SPEED_FRACTION = 0.02  # a group is at rest when its mean speed is below 2 % of max_speed
POINT_TOLERANCE = 0.01  # m, look-ahead points closer than this (RMS) to their mean have met
HEADING_TOLERANCE = 0.05  # rad
FORMATION_TOLERANCE = 0.05  # m
NOISE_FLOOR_FACTOR = 2.0  # with sensing noise, met = disagreement within this factor of the predicted floor


def lookahead_points(poses: np.ndarray, lookahead: float, compass: np.ndarray | None = None) -> np.ndarray:
    """(..., 2) the points `lookahead` m ahead of each pose's centre along its heading: (..., 3) poses.

    `compass`, for (N, 3) poses, is their exp(1j heading) (N,) when the caller has it already: its real and
    imaginary parts are the cosine and sine this would take."""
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


# the compiled helpers' array types, as dtype objects (numpy looks a Python type up on every call)
_FLOAT, _COMPLEX = np.dtype(np.float64), np.dtype(np.complex128)


def _floats(values: np.ndarray) -> np.ndarray:
    """`values` as a C-contiguous float64 array (itself when it is one), as the compiled helpers take them."""
    return np.ascontiguousarray(values, _FLOAT)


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
        return self.spread_and_rest()[1]

    def spread_and_rest(self) -> tuple[float, bool]:
        """(largest centre distance from the centroid (m), at rest) in one compiled pass; (0, True) for none."""
        if self.count == 0:
            return 0.0, True
        spread, mean_speed, fastest = _kernels().spread_and_speed(
            np.asarray(self.poses, dtype=np.float64), np.asarray(self.velocities, dtype=np.float64),
            _floats(self.max_speed))
        return spread, bool(mean_speed < SETTLED_SPEED_FRACTION * max(fastest, 1e-9))


class Condition:
    """Whether a law's convergence condition holds now, and how it was met, in words and numbers.

    `how` is the sentence the summary prints (e.g. "look-ahead points agree: RMS 3e-07 m < 0.01 m"). The
    condition is tested after every control step but its sentence is read only when a summary is asked for,
    so a judge may pass `explain`, a function that formats it on first use, instead of the text itself:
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

    @property
    def formatted(self) -> bool:
        """Whether `how` has been formatted yet (it is, at the latest, when first read)."""
        return self._how is not None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Condition):
            return NotImplemented
        return (self.holds, self.how, self.numbers) == (other.holds, other.how, other.numbers)

    __hash__ = None  # type: ignore[assignment]  # equality reads the mutable numbers

    def __repr__(self) -> str:
        return f"Condition(holds={self.holds!r}, how={self.how!r}, numbers={self.numbers!r})"


def points_verdict(name: str, d: float, floor: float | None, cluster: float,
                   spread_and_rest: tuple[float, bool] | Callable[[], tuple[float, bool]]) -> Condition:
    """The verdict on driven points from their numbers: the RMS disagreement d (m), the predicted noise floor,
    the cluster radius (m), and (the centres' spread (m), at rest), or a function that gives them (asked only
    when the points do not agree). Met: they agree (RMS below POINT_TOLERANCE, or within NOISE_FLOOR_FACTOR
    of the floor), or, where bodies keep them apart, the group rests packed within the cluster radius."""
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


def values_verdict(name: str, unit: str, d: float, tolerance: float, floor: float | None) -> Condition:
    """The verdict on driven values: their disagreement d below the tolerance (or NOISE_FLOOR_FACTOR times the
    predicted noise floor, when that is larger)."""
    if floor is not None and floor * NOISE_FLOOR_FACTOR > tolerance:
        tolerance = floor * NOISE_FLOOR_FACTOR
    holds = d < tolerance
    return Condition(holds, numbers={"disagreement": d, "tolerance": tolerance},
                     explain=lambda: f"{name} RMS {d:.3g} {unit} {'<' if holds else 'not <'} {tolerance:.3g} {unit}")


class Quantity:
    """What a law drives to agreement, and the judge of a run on it (see the module docstring).

    A subclass gives `driven`; the rest follows: the disagreement is the RMS distance of the driven values
    from their mean, the condition is `points_verdict` for points and a tolerance for values, and points get
    a predicted and a measured meeting point. Override any of them for a quantity of another kind.
    """

    def __init__(self, name: str, unit: str, points: bool, tolerance: float | None = None) -> None:
        self.name = name
        self.unit = unit  # "m" or "rad"
        self.points = points  # (N, 2) points in the plane (drawn as such); else (N,) values
        self.tolerance = (tolerance if tolerance is not None
                          else HEADING_TOLERANCE if unit == "rad" else FORMATION_TOLERANCE)  # values' tolerance

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.unit!r}, points={self.points})"

    def driven(self, group: Group) -> np.ndarray:
        """The quantity now: (N, 2) points in the plane or (N,) values, in `unit`."""
        raise NotImplementedError(f"{type(self).__name__} ({self.name}) does not say what it drives: give it "
                                  f"a driven(group) method")

    def disagreement(self, group: Group) -> float:
        """How far the group is from agreement (RMS over robots of the distance to the mean, in `unit`)."""
        if group.count == 0:
            return 0.0
        values = self.driven(group)
        rows = _floats(values).reshape(group.count, -1)
        if rows.shape[1] >= 8:
            raise ValueError(f"quantity {self.name!r}: driven() gave {values.shape} values; it gives (N, 2) "
                             f"points or (N,) values")
        return float(_kernels().rms_disagreement(rows))

    def condition(self, group: Group) -> Condition:
        """Whether the group has met now (see `points_verdict` and `values_verdict`)."""
        if group.count <= 1:
            return Condition(True, "one robot or none")
        d = self.disagreement(group)
        if self.points:
            return points_verdict(self.name, d, group.noise_floor, group.cluster_radius, group.spread_and_rest)
        return values_verdict(self.name, self.unit, d, self.tolerance, group.noise_floor)

    def predict(self, weights: np.ndarray, group: Group) -> dict[str, Any]:
        """What linear consensus predicts the driven quantity meets at, from consensus weights p (sum p_i = 1):
        c = sum_i p_i z_i(0). Keys go into the summary beside the measured values."""
        if self.points:
            return {"predicted_meeting_point": np.round(weights @ self.driven(group), 9).tolist()}
        return {}

    def measured(self, group: Group) -> dict[str, Any]:
        """The measured counterpart of `predict` (summary keys), e.g. the final mean of the driven points."""
        if self.points and group.count:
            return {"final_meeting_point": np.round(self.driven(group).mean(axis=0), 9).tolist()}
        return {}


@final
class LookaheadPoints(Quantity):
    """The robots' look-ahead points (m): the disagreement, spread and rest in one compiled pass over the poses.

    Its numbers come from the poses and the look-ahead alone, so it is not meant to be subclassed: a judge of
    other points subclasses `Quantity` and gives `driven`."""

    def __init__(self) -> None:
        super().__init__("look-ahead point", "m", points=True)

    def driven(self, group: Group) -> np.ndarray:
        return lookahead_points(group.poses, group.lookahead, group.compass)

    def _numbers(self, group: Group) -> tuple[float, float, bool]:
        """(disagreement (m), centres' spread (m), at rest) of a group of one robot or more."""
        poses = np.asarray(group.poses, _FLOAT)
        compass = np.exp(1j * poses[:, 2]) if group.compass is None else group.compass
        d, spread, mean_speed, fastest = _kernels().point_condition(
            poses, np.ascontiguousarray(compass, _COMPLEX), float(group.lookahead),
            np.asarray(group.velocities, _FLOAT), _floats(group.max_speed))
        return d, spread, bool(mean_speed < SETTLED_SPEED_FRACTION * max(fastest, 1e-9))

    def disagreement(self, group: Group) -> float:
        return 0.0 if group.count == 0 else self._numbers(group)[0]

    def condition(self, group: Group) -> Condition:
        if group.count <= 1:
            return Condition(True, "one robot or none")
        d, spread, resting = self._numbers(group)
        return points_verdict(self.name, d, group.noise_floor, group.cluster_radius, (spread, resting))


class Headings(Quantity):
    """The robots' headings (rad), agreed on as directions: the disagreement is circular."""

    def __init__(self, name: str = "heading") -> None:
        super().__init__(name, "rad", points=False, tolerance=HEADING_TOLERANCE)

    def driven(self, group: Group) -> np.ndarray:
        return np.array(group.poses[:, 2], dtype=float)

    def disagreement(self, group: Group) -> float:
        if group.count == 0:
            return 0.0
        values = self.driven(group)
        return float(np.sqrt(np.mean(wrap_angle(values - circular_mean(values)) ** 2)))

    def predict(self, weights: np.ndarray, group: Group) -> dict[str, Any]:
        values = self.driven(group)
        reference = circular_mean(values)
        heading = wrap_angle(reference + weights @ wrap_angle(values - reference))
        return {"predicted_heading": round(float(heading), 9)}

    def measured(self, group: Group) -> dict[str, Any]:
        return {"final_heading": round(circular_mean(self.driven(group)), 9)}


POINTS = LookaheadPoints()
HEADINGS = Headings()
