"""Metrics of a run, as an observer: disagreement, convergence timing and the typed summary.

`Metrics(sim)` is called after every control step. What counts as agreement comes from the law's judge
(robotsim.laws.Quantity.condition): the quantity it drives, look-ahead points, headings or formation errors. A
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
from .kernels import nearest_centre_gap
from .keynumbers import summary_html
from .laws import HOLD_TIME, Condition, Group
from .physics import clearance
from .sensed_graph import MeasuredGraph, sample_every
from .state import CLUSTER_FACTOR, StateView, cluster_base_radius

if TYPE_CHECKING:
    from .sensing import NeighbourSearch

__all__ = ["Metrics", "Summary", "Clearance", "CLUSTER_FACTOR", "CONTACT_SLACK", "cluster_base_radius",
           "contact_reach"]

CONTACT_SLACK = 0.05  # m, added to the contact reach: pairs farther apart keep at least this gap for a step
NEAREST_BY_ALL_PAIRS = 64  # robots: up to this many, the nearest gap beyond the neighbour list is all pairs


def contact_reach(radius: np.ndarray, max_speed: np.ndarray, control_dt: float) -> float:
    """Centre distance (m) within which two robots could touch before the next control step."""
    return 2 * float(radius.max(initial=0.0)) + 2 * float(max_speed.max(initial=0.0)) * control_dt + CONTACT_SLACK


class Clearance:
    """The smallest gap between any two robots so far (m), checked after every physics step; and apart, the
    gap at the start (where the world put them) and the smallest gap reached after it (what the robots did):
    a start inside the safety margin is the world file's doing, not a breach of the filter."""

    def __init__(self) -> None:
        self.smallest = math.inf
        self.at_start = math.inf  # m, the gap at the first update (t = 0)
        self.after_start = math.inf  # m, the smallest gap over every later update
        self._started = False

    def update(self, pairs: np.ndarray, positions: np.ndarray, radius: np.ndarray, search: NeighbourSearch) -> None:
        """Account for `positions` (N, 2) of robots of `radius` (N,): the smallest gap over `pairs` (those
        that could touch since `search`, this control step's neighbour search), or with none the nearest gap."""
        now = self._now(pairs, positions, radius, search)
        self.smallest = min(self.smallest, now)
        if self._started:
            self.after_start = min(self.after_start, now)
        else:
            self.at_start = now
            self._started = True

    def _now(self, pairs: np.ndarray, positions: np.ndarray, radius: np.ndarray, search: NeighbourSearch) -> float:
        count = len(positions)
        if len(pairs) == 0 and count > 1:
            # No pair was within contact reach at the step's start, and no two robots close more than
            # 2 max_speed control_dt in a step: every gap stays above CONTACT_SLACK. If the smallest gap so
            # far (after the start, which is never skipped) is already below that, this step cannot lower it:
            # skip the exact search.
            if self._started and self.after_start <= CONTACT_SLACK:
                return math.inf
            # any pair within the list's cutoff includes the nearest one (one pass over the list's candidates)
            near = search.smallest_gap_within_cutoff(positions, radius)
            if near is not None:
                return near
            if count <= NEAREST_BY_ALL_PAIRS:  # a few robots: no KD-tree, so no scipy import
                return float(nearest_centre_gap(positions, radius))
            tree = search.tree
            if tree is None:  # no robots
                return math.inf
            distance, index = tree.query(positions, k=2)
            return float(np.min(distance[:, 1] - radius - radius[index[:, 1]]))
        return clearance(positions, radius, pairs)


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
    # the mean of the law's driven points (look-ahead points) at the end: where they met when `converged`, only
    # their centroid when not (None for a law that drives headings)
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
    # the graph the consensus sensor actually measured, over the run (robotsim.sensed_graph.MeasuredGraph)
    measured_graph: dict[str, Any] = field(default_factory=dict)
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

    def __repr__(self) -> str:
        """Short: the world, the law and the result line (`to_dict()` or `summary["key"]` for every number)."""
        return f"<Summary {self.world!r}, {self.law or '?'} law, {self.robots} robots, t = {self.sim_time:g} s: " \
               f"{self.result_line()}>"

    def html(self) -> str:
        """The key numbers (with units) as a small HTML table: what Jupyter shows for a result."""
        return summary_html(self, title=self.world)

    def result_line(self) -> str:
        """The one-line result: converged when, on what, and how; or not, and how far."""
        unit = self.quantity_unit
        if self.converged and self.convergence_time is not None:
            return f"converged at t = {self.convergence_time:g} s ({self.convergence})"
        return f"not converged: {self.quantity} disagreement {self.disagreement_final:.3g} {unit} ({self.convergence})"


class Metrics:
    """Disagreement and convergence of the law's driven quantity, updated after every control step."""

    def __init__(self, view: StateView) -> None:
        self.view = view
        self.since: float | None = None  # when the condition last became true (s)
        self.last = Condition(False, "not yet measured")
        self.validity = Validity(view)  # saturation and filter activity per step: whether the theory applies
        # the graph the sensor measured, sampled on recorded rows (robotsim.sensed_graph.sample_every)
        self.measured_graph = MeasuredGraph(sample_every(view.world.record.every))

    def restart(self) -> None:
        """Convergence is timed again from now (after a live change)."""
        self.since = None

    def cluster_radius(self) -> float:
        """CLUSTER_FACTOR x the hexagonal-packing radius of the robots (m)."""
        return self.view.cluster_radius()

    def group(self) -> Group:
        """The robots as the law's observer side sees them now."""
        return self.view.group()

    def disagreement(self) -> float:
        """The law's disagreement now (computed once per state: the condition and the recorder share it)."""
        return self.view.disagreement()

    def __call__(self, view: StateView) -> None:
        step = view.steps - 1  # the step just taken measured at its start
        if self.measured_graph.due(step):
            sight = view.sight
            self.measured_graph.update(step, view.count, sight.receiver, sight.sender)
        self.validity.update(view)
        self.last = view.law.quantity.condition(view.group())
        if "disagreement" in self.last.numbers:
            view.keep_disagreement(self.last.numbers["disagreement"])
        if self.last.holds:
            if self.since is None:
                self.since = view.time
        else:
            self.since = None

    @property
    def converged(self) -> bool:
        return self.since is not None and self.view.time - self.since >= HOLD_TIME - 1e-9

    def measured_rate(self) -> float | None:
        """Fitted slope of ln(disagreement) over the middle of the recorded run (1/s); None without a recorder."""
        from .theory import measured_rate

        recorded = self.view.recorded
        if recorded is None or len(recorded[0]) < 5:
            return None
        rate = measured_rate(*recorded)
        return None if rate is None else round(rate, 9)

    def summary(self) -> Summary:
        """The summary of the run so far."""
        sim = self.view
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
        measured = {"final_meeting_point": None, "heading_error_final": None, **law.quantity.measured(group)}
        converged = self.converged
        condition = self.last
        how = condition.how
        if condition.holds and not converged:
            how += f", held {sim.time - (self.since or 0.0):.3g} s of {HOLD_TIME:g} s"
        clearance = sim.min_clearance
        if sim.steps:
            sight = sim.sight
            self.measured_graph.latest(sim.steps - 1, count, sight.receiver, sight.sender)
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
            robot_contacts=int(sim.contacts), wall_contacts=int(sim.wall_contacts),
            min_clearance=None if not math.isfinite(clearance) else round(clearance, 9),
            start_clearance=_finite(sim.start_clearance),
            min_clearance_after_start=_finite(sim.clearance_after_start),
            safety_active_fraction=round(sim.safety_active_steps / max(sim.steps, 1), 6),
            disagreement_final=_significant(law.quantity.disagreement(group)),
            predictions={**sim.theory, **judge(sim, self.validity, sim.theory, self.measured_graph)},
            measured_rate=self.measured_rate(),
            delay_effective=round(sim.delay_steps * world.sim.control_dt, 9),
            period_effective=round(sim.period_steps * world.sim.control_dt, 9),
            converged=converged,
            convergence_time=round(self.since, 9) if converged and self.since is not None else None,
            convergence=how, heading_error_final=measured.pop("heading_error_final"),
            lookahead=sim.lookahead, safety_range=sim.safety_range,
            graph={**report.as_dict(), "edges": sim.topology.edge_count},
            measured_graph=self.measured_graph.as_dict(world.sim.control_dt), measured=measured)
