"""What consensus theory predicts for a world, and how to measure the same numbers from a run.

For the linear law x' = -g L x (gain g, in-degree Laplacian L, see robotsim.graph):
- the group meets at c = sum_i p_i x_i(0), p the normalised left null vector of L;
- the disagreement shrinks like exp(-g Re(lambda_2) t): time constant 1 / (g Re lambda_2), and
  ln(100) / (g Re lambda_2) to shrink it 100x;
- with every measurement tau seconds old on both ends of the edge, x_i' = g sum_j a_ij (x_j(t - tau) -
  x_i(t - tau)) stays stable on an undirected graph iff tau < tau* = pi / (2 g lambda_max) (Olfati-Saber and
  Murray 2004, Theorem 10);
- sampled and held with period T, x[k+1] = (I - T g L) x[k] is stable iff |1 - T g lambda| < 1 for every
  nonzero eigenvalue, i.e. T < T* = min 2 Re(lambda) / (g |lambda|^2) (= 2 / (g lambda_max) when undirected).
`predicted_rate` gives the exact slope of ln(disagreement) for the discrete system the simulator runs
(control step h, delay d steps, period P steps), `measured_rate` fits the same slope to a recorded run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import wrap_angle
from .graph import (
    DENSE_LIMIT,
    GraphReport,
    Topology,
    analyze,
    dense_laplacian,
    dense_spectrum,
    has_spanning_tree,
    laplacian,
)
from .laws import Group, Law, circular_mean, make_law
from .placement import ALL_PAIRS_UP_TO
from .world import World

__all__ = ["parameter_warnings", "Bounds", "bounds", "predicted_rate", "measured_rate", "fiedler_vector",
           "analyze_world", "predicted_noise_disagreement", "rate_window", "run_predictions", "is_symmetric",
           "consensus_gain", "delay_steps", "period_steps"]

SHRINK = 100.0  # the "time to shrink disagreement by 100x"
NOISE_LIMIT = 400  # robots; the noise floor's Lyapunov equation is dense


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


def consensus_gain(world: World) -> float | None:
    """The g in x' = -g L x for the world's law, or None when the law is not of that form (formation mode)."""
    return make_law(world).consensus_gain()


def is_symmetric(topology: Topology) -> bool:
    """The graph's Laplacian equals its transpose (to 1e-8): undirected in fact, however the file wrote it.

    The delay bound is proven for symmetric Laplacians, so `directed = true` with both directions of every
    edge at equal weights gets one too (in `analyze` and in the run summary alike).
    """
    lap = laplacian(topology, dense=False)
    asymmetry = abs(lap - lap.T)
    return bool(asymmetry.nnz == 0 or float(asymmetry.max()) <= 1e-8)


def _noise_floor(law: Law, topology: Topology, world: World, d_steps: int, p_steps: int) -> float | None:
    """The predicted steady-state disagreement under sensing noise, for a linear point law run every step."""
    gain = law.consensus_gain()
    if (not law.quantity.points or gain is None or world.sensing.noise <= 0 or p_steps > 1 or d_steps
            or topology.count > NOISE_LIMIT):
        return None
    return predicted_noise_disagreement(topology, gain, world.sim.control_dt, world.sensing.noise)


def run_predictions(law: Law, report: GraphReport, topology: Topology, group: Group, world: World, *,
                    gain: float | None, d_steps: int, p_steps: int) -> dict[str, Any]:
    """What linear consensus theory predicts for a run from its graph at the start (the summary's keys).

    `gain` is the law's consensus gain now (the sandbox scales it live); the law turns the consensus weights
    into a prediction of the quantity it drives (a meeting point, a heading).
    """
    b = bounds(report, gain, is_symmetric(topology))
    # without a spanning tree there is no one consensus to converge to: no rate, no convergence time
    spectrum = report.spectrum if report.has_spanning_tree else None
    rate = predicted_rate(spectrum, gain, world.sim.control_dt, delay_steps=d_steps, period_steps=p_steps)
    floor = _noise_floor(law, topology, world, d_steps, p_steps)
    out: dict[str, Any] = {
        "predicted_rate": None if rate is None else round(rate, 9),
        "predicted_convergence_time": (round(math.log(SHRINK) / -rate, 9) if rate is not None and rate < 0
                                       else None),
        "time_constant": None if b.time_constant is None else round(b.time_constant, 9),
        "delay_bound": None if b.delay_bound is None else round(b.delay_bound, 9),
        "period_bound": None if b.period_bound is None else round(b.period_bound, 9),
        "predicted_noise_disagreement": None if floor is None else round(floor, 9),
    }
    if report.consensus_weights is not None and group.count:
        out.update(law.predict(report.consensus_weights, group))
    return out


@dataclass(frozen=True)
class Bounds:
    """Rates and stability bounds of x' = -g L x (s, 1/s); None where they do not apply."""

    lambda_max: float | None  # largest |lambda|
    time_constant: float | None  # 1 / (g Re lambda_2), s
    shrink_time: float | None  # time to shrink the disagreement by SHRINK, s
    delay_bound: float | None  # tau* = pi / (2 g lambda_max), s (undirected graphs only)
    period_bound: float | None  # T* = min 2 Re(lambda) / (g |lambda|^2), s
    notes: list[str] = field(default_factory=list)


def _nonzero(eigenvalues: np.ndarray) -> np.ndarray:
    return eigenvalues[np.abs(eigenvalues) > 1e-9]


def bounds(report: GraphReport, gain: float | None, symmetric: bool) -> Bounds:
    """Time constant and stability bounds from a graph report and the law's gain."""
    eig = report.spectrum
    if gain is None:
        return Bounds(None, None, None, None, None, ["this law is not of the form x' = -gain L x (formation mode "
                                                     "normalises by the in-degree): no rates or bounds"])
    if eig is None or len(eig) < 2:
        return Bounds(None, None, None, None, None, ["no spectrum (one robot, or too many for dense eigenvalues)"])
    nz = _nonzero(eig)
    notes = []
    lambda_max = float(np.abs(eig).max())
    lam2 = report.algebraic_connectivity
    time_constant = shrink = None
    if report.has_spanning_tree and lam2 is not None and lam2 > 1e-12:
        time_constant = 1.0 / (gain * lam2)
        shrink = math.log(SHRINK) * time_constant
    else:
        notes.append("no directed spanning tree: the group does not reach one consensus")
    delay = None
    if symmetric and lambda_max > 0:
        delay = math.pi / (2.0 * gain * lambda_max)
    elif not symmetric:
        notes.append("delay bound pi / (2 g lambda_max) is proven for undirected graphs only; not given")
    period = None
    if nz.size:
        period = float(np.min(2.0 * nz.real / (gain * np.abs(nz) ** 2)))
    return Bounds(lambda_max, time_constant, shrink, delay, period, notes)


def predicted_rate(eigenvalues: np.ndarray | None, gain: float | None, control_dt: float, *, delay_steps: int = 0,
                   period_steps: int = 1) -> float | None:
    """Slope of ln(disagreement) (1/s) the linear discrete-time system settles to: its slowest nonzero mode.

    No delay: x[k+1] = (I - T g L) x[k] with T = period_steps * control_dt, rate ln|1 - T g lambda| / T.
    Delay d steps (and period 1): x[k+1] = x[k] - h g L x[k - d], each mode's rate ln max|z| / h over the roots
    of z^(d+1) - z^d + h g lambda. Delay with a period: the same with the delay counted in whole periods
    (an approximation when d is not a multiple of the period).
    """
    if eigenvalues is None or gain is None:
        return None
    nz = _nonzero(np.asarray(eigenvalues, dtype=complex))
    if nz.size == 0:
        return None
    period = max(1, int(period_steps))
    T = period * control_dt
    if delay_steps <= 0:
        growth = np.abs(1.0 - T * gain * nz)
        return float(np.max(np.log(np.maximum(growth, 1e-300))) / T)
    d = max(1, int(round(delay_steps / period)))
    rates = []
    for lam in nz:
        coefficients = np.zeros(d + 2, dtype=complex)
        coefficients[0], coefficients[1], coefficients[-1] = 1.0, -1.0, T * gain * lam
        rates.append(math.log(max(float(np.abs(np.roots(coefficients)).max()), 1e-300)) / T)
    return float(max(rates))


def rate_window(time: np.ndarray, disagreement: np.ndarray) -> np.ndarray:
    """Boolean mask of the samples `measured_rate` fits: the middle of the run's decay (or of its time span).

    Converging runs: the samples before the minimum whose log lies in the middle 60 % of the decay (skips the
    start-up and the floor set by bodies, noise or round-off). Otherwise the middle 60 % of the time span.
    """
    time = np.asarray(time, dtype=float)
    values = np.asarray(disagreement, dtype=float)
    ok = np.isfinite(time) & np.isfinite(values) & (values > 0)
    mask = np.zeros(time.shape, dtype=bool)
    index = np.flatnonzero(ok)
    if index.size < 5:
        return mask
    t, log_d = time[index], np.log(values[index])
    start = float(log_d[: max(1, t.size // 50)].max())
    k_min = int(np.argmin(log_d))
    span = start - float(log_d[k_min])
    window = np.zeros(t.size, dtype=bool)
    if span > 2.0:  # more than e^2 of decay
        k = np.arange(t.size)
        window = (k <= k_min) & (log_d <= start - 0.2 * span) & (log_d >= start - 0.8 * span)
    if window.sum() < 3:
        t0, t1 = float(t[0]), float(t[-1])
        window = (t >= t0 + 0.2 * (t1 - t0)) & (t <= t0 + 0.8 * (t1 - t0))
    mask[index[window]] = True
    return mask


def measured_rate(time: np.ndarray, disagreement: np.ndarray) -> float | None:
    """Least-squares slope of ln(disagreement) against time (1/s) over `rate_window`.

    Negative when the group converges, positive when it drifts apart; compare with `predicted_rate`.
    """
    mask = rate_window(time, disagreement)
    if mask.sum() < 3:
        return None
    t = np.asarray(time, dtype=float)[mask]
    return float(np.polyfit(t, np.log(np.asarray(disagreement, dtype=float)[mask]), 1)[0])


def predicted_noise_disagreement(topology: Topology, gain: float | None, control_dt: float, noise: float,
                                 dimensions: int = 2) -> float | None:
    """Steady-state RMS disagreement (m) of x[k+1] = (I - h g L) x[k] + h g B n[k] with edge noise n ~ N(0, sigma^2).

    Each measurement z_ij carries independent noise per coordinate; B sums a_ij n_ij into receiver i. Projected
    onto the disagreement subspace by P = I - 11^T / N, the covariance solves S = (PAP) S (PAP)^T + P Q P with
    Q = (h g sigma)^2 diag(sum_j a_ij^2), and the RMS disagreement is sqrt(dimensions * trace(S) / N).
    """
    n = topology.count
    if gain is None or noise <= 0 or n < 2 or n > 400 or not has_spanning_tree(topology):
        return None if noise > 0 or gain is None else 0.0
    from scipy.linalg import solve_discrete_lyapunov

    lap = laplacian(topology)
    step = np.eye(n) - control_dt * gain * lap
    projector = np.eye(n) - np.ones((n, n)) / n
    squared = np.bincount(topology.receiver, weights=topology.weight ** 2, minlength=n)
    q = (control_dt * gain * noise) ** 2 * np.diag(squared)
    reduced = projector @ step @ projector
    if np.max(np.abs(np.linalg.eigvals(reduced))) >= 1.0:
        return None  # the discrete law is unstable: no steady state
    covariance = solve_discrete_lyapunov(reduced, projector @ q @ projector)
    return float(np.sqrt(dimensions * np.trace(covariance) / n))


def fiedler_vector(topology: Topology) -> np.ndarray | None:
    """Eigenvector of the symmetrised Laplacian (L + L^T) / 2 for its second smallest eigenvalue, unit norm.

    Its signs split the graph into the two groups that agree last (spectral bisection).
    """
    n = topology.count
    if n < 2 or n > 1500:
        return None
    lap = laplacian(topology)
    values, vectors = np.linalg.eigh(0.5 * (lap + lap.T))
    vector = vectors[:, 1]
    k = int(np.argmax(np.abs(vector)))
    return vector * (1.0 if vector[k] >= 0 else -1.0)  # a fixed sign, so output is reproducible


def analyze_world(world: World) -> dict:
    """Everything `robotsim analyze` reports, JSON-able: the graph at t = 0, predictions, bounds, warnings."""
    from .graph import components, proximity_topology, static_topology
    from .sensing import NeighbourSearch

    robots = world.robots
    topology = static_topology(world.graph, robots.count, world.seed)
    if topology is None:  # proximity graph: the one at t = 0
        if world.graph.radius is None:  # config.load sets it for proximity graphs
            raise ValueError(f"{world.source}: graph.radius: a proximity graph needs one")
        topology = proximity_topology(robots.count, NeighbourSearch(robots.positions).pairs(world.graph.radius))
    report = analyze(topology)
    lap = laplacian(topology, dense=False)
    symmetric = is_symmetric(topology)
    law = make_law(world)
    gain = law.consensus_gain()
    b = bounds(report, gain, symmetric)
    poses = np.column_stack((robots.positions, robots.headings)) if robots.count else np.zeros((0, 3))
    group = Group(poses=poses, velocities=np.zeros_like(poses), radius=robots.radius, max_speed=robots.max_speed,
                  lookahead=world.lookahead, cluster_radius=0.0)
    values = law.driven(group)
    if law.quantity.unit == "rad" and len(values):  # unwrapped around their circular mean
        reference = circular_mean(values)
        values = reference + np.asarray(wrap_angle(values - reference)).reshape(-1)
    name = f"{law.quantity.name} ({law.quantity.unit})"
    predicted = report.predicted(values)
    d_steps, p_steps = delay_steps(world), period_steps(world)
    # without a spanning tree there is no one consensus to converge to: no rate
    spectrum = report.spectrum if report.has_spanning_tree else None
    rate = predicted_rate(spectrum, gain, world.sim.control_dt, delay_steps=d_steps, period_steps=p_steps)
    fiedler = fiedler_vector(topology)
    groups = components(topology, "weak")
    warnings = _warnings(world, law, report, b, rate, d_steps, p_steps)
    c = world.controller
    out = {
        "world": world.name,
        "source": world.source,
        "robots": robots.count,
        "graph_kind": world.graph.kind,
        "directed": bool(topology.directed),
        "edges": topology.edge_count,
        "controller": c.kind,
        "law": law.name,
        "law_doc": law.doc(),
        "gain": gain,
        "laplacian": np.round(lap.toarray(), 9).tolist() if robots.count <= DENSE_LIMIT else None,
        "eigenvalues": report.as_dict()["laplacian_eigenvalues"],
        "algebraic_connectivity": report.algebraic_connectivity,
        "lambda_max": b.lambda_max,
        "fiedler_vector": None if fiedler is None else (np.round(fiedler, 9) + 0.0).tolist(),
        "connected": report.connected,
        "strongly_connected": report.strongly_connected,
        "has_spanning_tree": report.has_spanning_tree,
        "components": groups,
        "roots": report.roots,
        "balanced": report.balanced,
        "consensus_weights": None if report.consensus_weights is None
        else np.round(report.consensus_weights, 9).tolist(),
        "consensus_quantity": name,
        "predicted_consensus": None if predicted is None else np.round(np.atleast_1d(predicted), 9).tolist(),
        "average": np.round(np.atleast_1d(values.mean(axis=0)), 9).tolist() if robots.count else None,
        "time_constant": b.time_constant,
        "shrink_100x_time": b.shrink_time,
        "predicted_rate": rate,
        "noise": world.sensing.noise,
        "predicted_noise_disagreement": _noise_floor(law, topology, world, d_steps, p_steps),
        "delay": world.sensing.delay,
        "delay_effective": d_steps * world.sim.control_dt,
        "delay_bound": b.delay_bound,
        "period": c.period,
        "period_bound": b.period_bound,
        "control_dt": world.sim.control_dt,
        "leader": law.leader if law.has_leader else None,
        "leader_is_root": (law.leader in report.roots) if law.has_leader else None,
        "notes": b.notes,
        "warnings": warnings,
    }
    if world.graph.kind == "proximity":
        out["notes"] = out["notes"] + ["proximity graph: this is the graph at t = 0; it switches as robots move"]
    return out


def _warnings(world: World, law: Law, report: GraphReport, b: Bounds, rate: float | None, d_steps: int,
              p_steps: int) -> list[str]:
    out = []
    dt = world.sim.control_dt
    if not report.has_spanning_tree:
        if report.connected:
            out.append("no robot's information reaches every robot (no directed spanning tree): "
                       "the group will not agree on one value")
        else:
            out.append("the graph is split into separate groups at t = 0: each group agrees on its own value"
                       + (" (a proximity graph may join them later)" if world.graph.kind == "proximity" else ""))
    leader = law.leader
    if law.has_leader and leader not in report.roots:
        out.append(f"the leader (robot {leader}) is not a root of the graph: its heading does not reach every "
                   f"follower, so not everyone can follow it")
    if law.has_leader and len(report.roots) > 1:
        out.append(f"the leader shares the root with robots {[r for r in report.roots if r != leader]}: "
                   f"it listens to them, yet ignores what it hears (it follows its trajectory)")
    tau = d_steps * dt
    if d_steps and b.delay_bound is not None and tau >= b.delay_bound:
        out.append(f"delay {tau:g} s is at or above the stability bound tau* = {b.delay_bound:.3g} s "
                   f"(pi / (2 gain lambda_max)): the linear law oscillates with growing amplitude")
    period = p_steps * dt
    if p_steps > 1 and b.period_bound is not None and period >= b.period_bound:
        out.append(f"controller period {period:g} s is at or above the stability bound T* = {b.period_bound:.3g} s "
                   f"(2 / (gain lambda_max)): the sampled law overshoots and diverges")
    elif p_steps <= 1 and b.period_bound is not None and dt >= b.period_bound:
        out.append(f"control step {dt:g} s is at or above T* = {b.period_bound:.3g} s: the discrete law diverges")
    if rate is not None and rate > 0 and not out:
        out.append(f"the discrete-time model predicts growth (rate {rate:.3g} 1/s): expect no convergence")
    return out


SPECTRUM_LIMIT = 2000  # robots: beyond this parameter_warnings skips the dense spectrum (seconds of work)


def parameter_warnings(world: World) -> list[str]:
    """One-line warnings where the world's parameters break the linear theory's bounds, for `check` and
    `run` (robotsim.advice): the control step or controller period at or beyond T* = 2 / (gain lambda_max),
    the delay at or beyond tau* = pi / (2 gain lambda_max). From the graph at t = 0; skipped beyond
    SPECTRUM_LIMIT robots and for laws not of the form x' = -g L x."""
    from .graph import proximity_topology, static_topology

    n = world.robots.count
    if n < 2 or n > SPECTRUM_LIMIT:
        return []
    gain = consensus_gain(world)
    if gain is None:
        return []
    topology = static_topology(world.graph, n, world.seed)
    if topology is None:  # a proximity graph: the one at t = 0
        positions, radius = world.robots.positions, world.graph.radius
        if radius is None:  # config.load sets it for proximity graphs
            raise ValueError(f"{world.source}: graph.radius: a proximity graph needs one")
        if n <= ALL_PAIRS_UP_TO:  # all pairs (as the KD-tree: distance <= radius), as config's overlap check
            i, j = np.triu_indices(n, k=1)
            offsets = positions[j] - positions[i]
            near = np.einsum("ij,ij->i", offsets, offsets) <= radius ** 2
            pairs = np.stack((i[near], j[near]), axis=1)
        else:
            from scipy.spatial import cKDTree

            pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
        topology = proximity_topology(n, pairs)
    if n <= DENSE_LIMIT:  # the dense spectrum with numpy alone: `robotsim check` loads no scipy for it
        lap = dense_laplacian(topology)
        symmetric = float(np.abs(lap - lap.T).max(initial=0.0)) <= 1e-8  # as is_symmetric, densely
        b = bounds(GraphReport(dense_spectrum(lap, topology.directed), None, True, True, False, False, None, []),
                   gain, symmetric)
    else:
        b = bounds(analyze(topology), gain, is_symmetric(topology))
    out = []
    c, sim = world.controller, world.sim
    step = c.period if c.period is not None else sim.control_dt
    name = "controller.period" if c.period is not None else "sim.control_dt"
    if b.period_bound is not None and step >= b.period_bound:
        out.append(f"warning: {name} = {step:g} s is at or above the discrete-time bound T* = 2 / (gain lambda_max) "
                   f"= {b.period_bound:.3g} s (gain {gain:g}, lambda_max {b.lambda_max:.3g}): the sampled law "
                   f"overshoots; only saturation keeps it bounded")
    delay = delay_steps(world) * sim.control_dt
    if delay > 0 and b.delay_bound is not None and delay >= b.delay_bound:
        out.append(f"warning: sensing.delay = {delay:g} s is at or above tau* = pi / (2 gain lambda_max) = "
                   f"{b.delay_bound:.3g} s: the linear law oscillates with growing amplitude")
    return out
