"""Metrics of a run, as an observer: disagreement, convergence timing and the typed summary.

`Metrics(sim)` is called after every control step. What counts as agreement comes from the law
(robotsim.laws.Law.condition): the quantity it drives, look-ahead points, headings or formation errors. A
condition must hold for HOLD_TIME seconds; the summary then says when it began and how it was met, in numbers
(agreement, packed bodies around the point, or the predicted noise floor).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from .applies import Validity, judge
from .geometry import hex_packing_radius
from .kernels import nearest_centre_gap
from .laws import HOLD_TIME, Condition, Group
from .physics import clearance

if TYPE_CHECKING:
    from .simulation import Simulation

__all__ = ["Metrics", "Summary", "Clearance", "CLUSTER_FACTOR", "CONTACT_SLACK", "cluster_base_radius",
           "contact_reach"]

CLUSTER_FACTOR = 1.5  # cluster radius allowed, in hexagonal-packing radii
CONTACT_SLACK = 0.05  # m, added to the contact reach: pairs farther apart keep at least this gap for a step
NEAREST_BY_ALL_PAIRS = 64  # robots: up to this many, the nearest gap beyond the neighbour list is all pairs


def contact_reach(radius: np.ndarray, max_speed: np.ndarray, control_dt: float) -> float:
    """Centre distance (m) within which two robots could touch before the next control step."""
    return 2 * float(radius.max(initial=0.0)) + 2 * float(max_speed.max(initial=0.0)) * control_dt + CONTACT_SLACK


class Clearance:
    """The smallest gap between any two robots so far (m), checked after every physics step; and apart, the
    gap at the start (where the world put them) and the smallest gap reached after it (what the robots did):
    a start inside the safety margin is the world file's doing, not a breach of the filter."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.smallest = math.inf
        self.at_start = math.inf  # m, the gap at the first update (t = 0)
        self.after_start = math.inf  # m, the smallest gap over every later update
        self._started = False

    def candidate_pairs(self) -> np.ndarray:
        """Pairs that could touch before the next control step (from this step's neighbour search)."""
        sim = self.sim
        return sim._search.pairs(sim.contact_reach)  # contact_reach() of the robots, kept with the list

    def update(self, pairs: np.ndarray) -> None:
        """Account for the current poses: the smallest gap over `pairs` (or, with none, the nearest gap)."""
        now = self._now(pairs)
        if not self._started and len(pairs):
            # the nearest-gap pass's kernel loaded now, at t = 0, not mid-run at the first step without a pair
            # within contact reach (a kernel's first call loads or compiles it: a slow step)
            self.sim._search.smallest_gap_within_cutoff(self.sim._poses[:, :2], self.sim.radius)
        self.smallest = min(self.smallest, now)
        if self._started:
            self.after_start = min(self.after_start, now)
        else:
            self.at_start = now
            self._started = True

    def _now(self, pairs: np.ndarray) -> float:
        sim = self.sim
        poses = sim._poses
        if len(pairs) == 0 and sim.count > 1:
            # No pair was within contact reach at the step's start, and no two robots close more than
            # 2 max_speed control_dt in a step: every gap stays above CONTACT_SLACK. If the smallest gap so
            # far (after the start, which is never skipped) is already below that, this step cannot lower it:
            # skip the exact search.
            if self._started and self.after_start <= CONTACT_SLACK:
                return math.inf
            search = sim._search
            # any pair within the list's cutoff includes the nearest one (one pass over the list's candidates)
            near = search.smallest_gap_within_cutoff(poses[:, :2], sim.radius)
            if near is not None:
                return near
            if sim.count <= NEAREST_BY_ALL_PAIRS:  # a few robots: no KD-tree, so no scipy import
                return float(nearest_centre_gap(poses[:, :2], sim.radius))
            tree = search.tree
            if tree is None:  # no robots
                return math.inf
            distance, index = tree.query(poses[:, :2], k=2)
            return float(np.min(distance[:, 1] - sim.radius - sim.radius[index[:, 1]]))
        return clearance(poses[:, :2], sim.radius, pairs)


def cluster_base_radius(count: int, radius: np.ndarray, margin: float, safety_enabled: bool) -> float:
    """The hexagonal-packing radius (m) of `count` discs of the mean radius, each with half the safety margin
    when the filter is on: the one base of both the convergence test and `cluster_ratio`."""
    if count == 0:
        return 0.0
    r = float(np.mean(radius)) + (margin / 2 if safety_enabled else 0.0)
    return hex_packing_radius(count, r)


def _finite(value: float) -> float | None:
    """A clearance for the summary: rounded to the nanometre, None when no two robots were ever compared."""
    return round(value, 9) if math.isfinite(value) else None


def _significant(value: float, digits: int = 9) -> float:
    """`value` to `digits` significant digits: a quantity that decays towards 0 (a disagreement) keeps its
    size at 1e-12 as at 1, where rounding to the nanometre made every value below 5e-10 read 0."""
    return float(f"{value:.{digits}g}")


def _round(values: Any, digits: int = 9) -> Any:
    return np.round(np.asarray(values, dtype=float), digits).tolist()


@dataclass
class Summary(Mapping[str, Any]):
    """The summary of a run so far; `to_dict()` is its JSON form and `summary["key"]` reads one entry."""

    world: str
    source: str
    seed: int
    law: str
    quantity: str  # what the law drives, e.g. "look-ahead point"
    quantity_unit: str  # m or rad
    quantity_points: bool  # the driven quantity is a point in the plane (the pictures draw it)
    leader: int | None
    robots: int
    steps: int
    sim_time: float
    wall_time: float
    initial_positions: list[Any]
    final_positions: list[Any]
    final_headings: list[Any]
    initial_centroid: list[float] | None
    final_centroid: list[float] | None
    final_meeting_point: list[float] | None
    predicted_consensus: list[float] | None
    final_spread: float
    cluster_radius: float  # m, the allowed spread of packed bodies
    cluster_ratio: float | None
    robot_contacts: int
    wall_contacts: int
    min_clearance: float | None  # m, over the whole run, the start included
    start_clearance: float | None  # m, the gap where the world put the robots (t = 0)
    min_clearance_after_start: float | None  # m, the smallest gap the robots reached after the start
    safety_active_fraction: float
    disagreement_final: float
    predictions: dict[str, Any]  # theory: rates, bounds, predicted meeting point or heading, noise floor
    measured_rate: float | None
    delay_effective: float
    period_effective: float
    converged: bool
    convergence_time: float | None
    convergence: str  # how the condition was met (or why not), in numbers
    heading_error_final: float | None
    lookahead: float
    safety_range: float
    graph: dict[str, Any]
    measured: dict[str, Any] = field(default_factory=dict)  # the law's measured counterparts of predictions

    def to_dict(self) -> dict[str, Any]:
        """The JSON-able summary: every field, with `predictions` and `measured` merged in at the top level."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("predictions", "measured"):
                out.update(value)
            else:
                out[f.name] = value
        return out

    def __getitem__(self, key: str) -> Any:
        return self.to_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_dict())

    def __len__(self) -> int:
        return len(self.to_dict())

    def result_line(self) -> str:
        """The one-line result: converged when, on what, and how; or not, and how far."""
        unit = self.quantity_unit
        if self.converged and self.convergence_time is not None:
            return f"converged at t = {self.convergence_time:g} s ({self.convergence})"
        return f"not converged: {self.quantity} disagreement {self.disagreement_final:.3g} {unit} ({self.convergence})"


class Metrics:
    """Disagreement and convergence of the law's driven quantity, updated after every control step."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.since: float | None = None  # when the condition last became true (s)
        self.last = Condition(False, "not yet measured")
        self._measured: tuple[object, float] | None = None  # (poses array, its disagreement): once per step
        self._cluster: tuple[tuple[Any, ...], float] | None = None  # (what it depends on, cluster radius)
        self.validity = Validity(sim)  # saturation and filter activity per step: whether the theory applies

    def restart(self) -> None:
        """Convergence is timed again from now (after a live change)."""
        self.since = None

    def cluster_radius(self) -> float:
        """CLUSTER_FACTOR x the hexagonal-packing radius of the robots (m); recomputed only when the robots'
        radii (an array replaced, never edited, when robots come or go), the margin or the filter change."""
        sim = self.sim
        cached = self._cluster
        if cached is not None:
            radius, count, margin, enabled = cached[0]
            if radius is sim.radius and enabled == sim.safety_enabled and count == sim.count \
                    and margin == sim.world.safety.margin:
                return cached[1]
        value = CLUSTER_FACTOR * cluster_base_radius(sim.count, sim.radius, sim.world.safety.margin,
                                                     sim.safety_enabled)
        self._cluster = ((sim.radius, sim.count, sim.world.safety.margin, sim.safety_enabled), value)
        return value

    def group(self) -> Group:
        """The robots as the law's observer side sees them now."""
        sim = self.sim
        # (the fields in their order: positional arguments are the quicker call, once every step) the compass
        # of these poses serves the look-ahead points here and the next step's sensing
        return Group(sim._read_only("_poses"), sim._read_only("_velocities"), sim.radius, sim.max_speed,
                     sim.lookahead, self.cluster_radius(), sim.theory.get("predicted_noise_disagreement"),
                     sim._compass(sim._poses))

    def disagreement(self) -> float:
        """The law's disagreement now (computed once per state: the condition and the recorder share it)."""
        poses = self.sim._poses  # replaced, never edited, by every physics read and live change
        if self._measured is not None and self._measured[0] is poses:
            return self._measured[1]
        value = self.sim.law.disagreement(self.group())
        self._measured = (poses, value)
        return value

    def __call__(self, sim: Simulation) -> None:
        self.validity.update(sim)
        last = None
        if sim.count > 1:  # the law's own test of look-ahead points without building the Group, where it is one
            last = sim.law.observed_condition(
                sim._read_only("_poses"), sim._read_only("_velocities"), sim._compass(sim._poses), sim.lookahead,
                sim.max_speed, sim.theory.get("predicted_noise_disagreement"), self.cluster_radius())
        self.last = sim.law.condition(self.group()) if last is None else last
        if "disagreement" in self.last.numbers:
            self._measured = (sim._poses, self.last.numbers["disagreement"])
        if self.last.holds:
            if self.since is None:
                self.since = sim.time
        else:
            self.since = None

    @property
    def converged(self) -> bool:
        return self.since is not None and self.sim.time - self.since >= HOLD_TIME - 1e-9

    def measured_rate(self) -> float | None:
        """Fitted slope of ln(disagreement) over the middle of the recorded run (1/s); None without a recorder."""
        from .theory import measured_rate

        recorder = self.sim.recorder
        if recorder is None or recorder.rows < 5:
            return None
        arrays = recorder.arrays()
        rate = measured_rate(arrays["time"], arrays["disagreement"])
        return None if rate is None else round(rate, 9)

    def summary(self) -> Summary:
        """The summary of the run so far."""
        sim = self.sim
        world = sim.world
        law = sim.law
        poses = sim.poses
        initial = sim.initial_poses
        report = sim.initial_report
        count = sim.count
        group = self.group()
        predicted = report.predicted(initial[:, :2]) if len(initial) == count else None
        centred = poses[:, :2] - poses[:, :2].mean(axis=0) if count else np.zeros((0, 2))
        spread = float(np.hypot(centred[:, 0], centred[:, 1]).max()) if count else 0.0
        base = cluster_base_radius(count, sim.radius, world.safety.margin, sim.safety_enabled)
        measured = {"final_meeting_point": None, "heading_error_final": None, **law.measured(group)}
        converged = self.converged
        condition = self.last
        how = condition.how
        if condition.holds and not converged:
            how += f", held {sim.time - (self.since or 0.0):.3g} s of {HOLD_TIME:g} s"
        clearance = sim.min_clearance
        return Summary(
            world=world.name, source=world.source, seed=world.seed, law=law.name, quantity=law.quantity.name,
            quantity_unit=law.quantity.unit, quantity_points=law.quantity.points,
            leader=law.leader if 0 <= law.leader < count else None,
            robots=count, steps=sim.steps, sim_time=round(sim.time, 9), wall_time=round(sim.wall_time, 6),
            initial_positions=_round(initial[:, :2]), final_positions=_round(poses[:, :2]),
            final_headings=_round(poses[:, 2]),
            initial_centroid=_round(initial[:, :2].mean(axis=0)) if len(initial) else None,
            final_centroid=_round(poses[:, :2].mean(axis=0)) if count else None,
            final_meeting_point=measured.pop("final_meeting_point"),
            predicted_consensus=None if predicted is None else _round(predicted),
            final_spread=round(spread, 9), cluster_radius=round(CLUSTER_FACTOR * base, 9),
            cluster_ratio=round(spread / base, 6) if base > 0 else None,
            robot_contacts=int(sim.physics.contacts_begun), wall_contacts=int(sim.physics.wall_contacts_begun),
            min_clearance=None if not math.isfinite(clearance) else round(clearance, 9),
            start_clearance=_finite(sim.clearance.at_start),
            min_clearance_after_start=_finite(sim.clearance.after_start),
            safety_active_fraction=round(sim.safety_active_steps / max(sim.steps, 1), 6),
            disagreement_final=_significant(law.disagreement(group)),
            predictions={**sim.theory, **judge(sim, self.validity, sim.theory)}, measured_rate=self.measured_rate(),
            delay_effective=round(sim.delay_steps * world.sim.control_dt, 9),
            period_effective=round(sim.period_steps * world.sim.control_dt, 9),
            converged=converged,
            convergence_time=round(self.since, 9) if converged and self.since is not None else None,
            convergence=how, heading_error_final=measured.pop("heading_error_final"),
            lookahead=sim.lookahead, safety_range=sim.safety_range,
            graph={**report.as_dict(), "edges": sim.topology.edge_count}, measured=measured)
