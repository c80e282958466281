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
from .margins import (
    Margin,
    continuous_delay_margin,
    continuous_period_margin,
    delay_scale_margin,
    delay_scale_margin_sampled,
    sampled_delay_margin,
    sampled_period_margin,
    sampled_rate,
)
from .placement import ALL_PAIRS_UP_TO
from .world import World

__all__ = ["parameter_warnings", "Bounds", "bounds", "predicted_rate", "measured_rate", "fiedler_vector",
           "analyze_world", "predicted_noise_disagreement", "rate_window", "run_predictions", "is_symmetric",
           "consensus_gain", "delay_steps", "period_steps"]

SHRINK = 100.0  # the "time to shrink disagreement by 100x"
NOISE_LIMIT = 400  # robots; the noise floor's Lyapunov equation is dense


def delay_steps(world: World) -> int:
    """The sensing delay in whole control steps (nearest; at least 1 when a delay is set): `[sensing] delay`,
    or with `[[robots]] delay` the largest robot's (the sensor keeps that much history)."""
    steps = world.robot_delay_steps
    return int(steps.max()) if len(steps) else world.delay_steps


def robot_delays(world: World) -> np.ndarray | None:
    """(N,) each robot's delay as it runs (s, whole control steps), or None when all robots share one."""
    steps = world.robot_delay_steps
    if len(steps) == 0 or len(set(steps.tolist())) <= 1:
        return None
    return steps * world.sim.control_dt


def period_steps(world: World) -> int:
    """`[controller] period` in control steps (1: the controller runs every control step)."""
    period = world.controller.period
    if period is None:
        return 1
    return max(1, int(round(period / world.sim.control_dt)))


def consensus_gain(world: World) -> float | None:
    """The g in x' = -g L x for the world's law, or None when the law is not of that form (formation mode)."""
    return make_law(world).consensus_gain()


def declared_gain(law: Law) -> float | None:
    """The law's g in x' = -g L x when it declares one (Law.consensus_gain), else None (and no linear
    prediction anywhere)."""
    return law.consensus_gain()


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
    gain = declared_gain(law)
    if (not law.quantity.points or gain is None or world.sensing.noise <= 0 or p_steps > 1 or d_steps
            or topology.count > NOISE_LIMIT):
        return None
    return predicted_noise_disagreement(topology, gain, world.sim.control_dt, world.sensing.noise)


def run_predictions(law: Law, report: GraphReport, topology: Topology, group: Group, world: World, *,
                    gain: float | None, d_steps: int, p_steps: int) -> dict[str, Any]:
    """What linear consensus theory predicts for a run from its graph at the start (the summary's keys).

    `gain` is the law's consensus gain now (the sandbox scales it live); the law turns the consensus weights
    into a prediction of the quantity it drives (a meeting point, a heading). A law that declares no gain
    (`declared_gain`) gets no prediction.
    """
    if declared_gain(law) is None:
        gain = None
    b = bounds(report, gain)
    # without a spanning tree there is no one consensus to converge to: no rate, no convergence time
    spectrum = report.spectrum if report.has_spanning_tree else None
    rate = predicted_rate(spectrum, gain, world.sim.control_dt, delay_steps=d_steps, period_steps=p_steps,
                          latency=loop_latency(world))
    floor = _noise_floor(law, topology, world, d_steps, p_steps)
    margins = world_margins(report, gain, world, d_steps, p_steps, topology)
    if robot_delays(world) is not None:
        rate = None  # the discrete model has one delay; per-robot delays get their margin only
    margins.pop("margin_eigenvalues")
    out: dict[str, Any] = {
        "predicted_rate": None if rate is None else round(rate, 9),
        "predicted_convergence_time": (round(math.log(SHRINK) / -rate, 9) if rate is not None and rate < 0
                                       else None),
        "time_constant": None if b.time_constant is None else round(b.time_constant, 9),
        **margins,
        "predicted_noise_disagreement": None if floor is None else round(floor, 9),
    }
    if report.consensus_weights is not None and group.count and gain is not None:
        out.update(law.quantity.predict(report.consensus_weights, group))
    return out


@dataclass(frozen=True)
class Bounds:
    """Rates and continuous-time stability bounds of x' = -g L x (s, 1/s); None where they do not apply."""

    lambda_max: float | None  # largest |lambda|
    time_constant: float | None  # 1 / (g Re lambda_2), s
    shrink_time: float | None  # time to shrink the disagreement by SHRINK, s
    delay_bound: float | None  # tau* = min (pi/2 - |arg lambda|) / (g |lambda|), s
    period_bound: float | None  # T* = min 2 Re(lambda) / (g |lambda|^2), s
    notes: list[str] = field(default_factory=list)


def bounds(report: GraphReport, gain: float | None) -> Bounds:
    """Time constant and continuous-time stability bounds from a graph report and the law's gain."""
    eig = report.spectrum
    if gain is None:
        return Bounds(None, None, None, None, None, ["this law declares no gain g of the form x' = -g L x: "
                                                     "no rates or bounds"])
    if eig is None or len(eig) < 2:
        return Bounds(None, None, None, None, None, ["no spectrum (one robot, or too many for dense eigenvalues)"])
    notes = []
    lambda_max = float(np.abs(eig).max())
    lam2 = report.algebraic_connectivity
    time_constant = shrink = delay = period = None
    if report.has_spanning_tree and lam2 is not None and lam2 > 1e-12:
        time_constant = 1.0 / (gain * lam2)
        shrink = math.log(SHRINK) * time_constant
        tau, sampled = continuous_delay_margin(eig, gain), continuous_period_margin(eig, gain)
        delay = None if tau is None else tau.value
        period = None if sampled is None else sampled.value
    else:
        notes.append("no directed spanning tree: the group does not reach one consensus, and has no margins")
    return Bounds(lambda_max, time_constant, shrink, delay, period, notes)


def loop_latency(world: World) -> float:
    """The loop's own latency (s): one physics step between a command and the body's motion (pymunk moves a
    body with the velocity its joints solved in the step before)."""
    return float(world.sim.dt)


DELAY_MODEL = "both ends delayed: u_i = g sum_j a_ij (x_j(t - tau) - x_i(t - tau))"


def _eigen(margin: Margin | None) -> list[float] | None:
    return None if margin is None else [round(margin.eigenvalue.real, 9), round(margin.eigenvalue.imag, 9)]


def world_margins(report: GraphReport, gain: float | None, world: World, d_steps: int, p_steps: int,
                  topology: Topology | None = None) -> dict[str, Any]:
    """The delay and period margins, continuous and as the world runs (sampled, with its latency, its delay
    for the period margin and its period for the delay margin), each with the eigenvalue that sets it."""
    keys = ("delay_bound", "delay_bound_continuous", "period_bound", "period_bound_continuous")
    out: dict[str, Any] = dict.fromkeys(keys)
    out["margin_eigenvalues"] = dict.fromkeys(keys)
    out["delay_model"] = DELAY_MODEL
    out["delay_scale_bound"] = out["delay_scale_bound_continuous"] = None
    eig = report.spectrum
    if gain is None or eig is None or len(eig) < 2 or not report.has_spanning_tree:
        return out
    delays = robot_delays(world)
    if delays is not None and topology is not None and topology.count == len(delays) \
            and topology.count <= DENSE_LIMIT:
        out["delay_model"] = ("each receiver's own delay, both ends: u_i = g sum_j a_ij (x_j(t - tau_i) - "
                              "x_i(t - tau_i))")
        # the uniform-delay margins do not describe these delays: only the scale factor is given
        lap = dense_laplacian(topology)
        continuous = delay_scale_margin(lap, gain, delays)
        # as it runs: the latency and half a control step of hold on every robot's delay
        scale = delay_scale_margin_sampled(lap, gain, delays, loop_latency(world) + 0.5 * world.sim.control_dt)
        out["delay_scale_bound"] = None if scale is None else round(scale.value, 9)
        out["delay_scale_bound_continuous"] = None if continuous is None else round(continuous.value, 9)
        out["margin_eigenvalues"]["delay_scale_bound"] = None if scale is None else [0.0, round(scale.eigenvalue.imag,
                                                                                                 9)]
        return out
    h, latency = world.sim.control_dt, loop_latency(world)
    found = {
        "delay_bound": sampled_delay_margin(eig, gain, h, latency, p_steps),
        "delay_bound_continuous": continuous_delay_margin(eig, gain),
        "period_bound": sampled_period_margin(eig, gain, h, latency, d_steps),
        "period_bound_continuous": continuous_period_margin(eig, gain),
    }
    for key, margin in found.items():
        out[key] = None if margin is None else round(float(margin.value), 9)
        out["margin_eigenvalues"][key] = _eigen(margin)
    return out


def predicted_rate(eigenvalues: np.ndarray | None, gain: float | None, control_dt: float, *, delay_steps: int = 0,
                   period_steps: int = 1, latency: float = 0.0) -> float | None:
    """Slope of ln(disagreement) (1/s) the linear discrete-time system settles to: its slowest nonzero mode.

    The model is robotsim.margins': control step h = control_dt, delay d steps, period P steps and the loop's
    latency (s, one physics step as the world runs; 0 for the ideal law x[k+1] = x[k] - h g L x[k - d]). No
    delay, no latency: ln|1 - T g lambda| / T with T = P h; otherwise the largest root of the model's
    characteristic polynomial (P = 1) or the spectral radius of a period's transition matrix.
    """
    if eigenvalues is None or gain is None:
        return None
    return sampled_rate(eigenvalues, gain, control_dt, latency, max(0, int(delay_steps)), max(1, int(period_steps)))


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
    robots = world.robots
    topology = _topology_at_start(world)
    report = analyze(topology)
    law = make_law(world)
    gain = declared_gain(law)
    b = bounds(report, gain)
    values = _driven_at_start(world, law)
    predicted = report.predicted(values) if gain is not None else None
    d_steps, p_steps = delay_steps(world), period_steps(world)
    margins = world_margins(report, gain, world, d_steps, p_steps, topology)
    rate = _analyze_rate(world, report, gain, d_steps, p_steps)
    warnings = _warnings(world, law, report, margins, rate, d_steps, p_steps)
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
        **_graph_entries(topology, report, b),
        "consensus_quantity": f"{law.quantity.name} ({law.quantity.unit})",
        "predicted_consensus": None if predicted is None else np.round(np.atleast_1d(predicted), 9).tolist(),
        "average": np.round(np.atleast_1d(values.mean(axis=0)), 9).tolist() if robots.count else None,
        "time_constant": b.time_constant,
        "shrink_100x_time": b.shrink_time,
        "predicted_rate": rate,
        "noise": world.sensing.noise,
        "predicted_noise_disagreement": _noise_floor(law, topology, world, d_steps, p_steps),
        "delay": world.sensing.delay,
        "delay_effective": d_steps * world.sim.control_dt,
        "period": c.period,
        **margins,
        "latency": loop_latency(world),
        "control_dt": world.sim.control_dt,
        "leader": law.leader if law.has_leader else None,
        "leader_is_root": (law.leader in report.roots) if law.has_leader else None,
        "notes": b.notes,
        "warnings": warnings,
        "theory_caveats": _analyze_caveats(world, law, gain, margins, d_steps, p_steps)
        + _start_saturation(world, law, gain, topology, values),
    }
    out["theory_applies"] = not out["theory_caveats"]
    if world.graph.kind == "proximity":
        out["notes"] = out["notes"] + ["proximity graph: this is the graph at t = 0; it switches as robots move"]
    return out


def _topology_at_start(world: World) -> Topology:
    """The world's graph at t = 0: the static one, or the proximity graph of the starting positions."""
    from .graph import proximity_topology, static_topology
    from .sensing import NeighbourSearch

    robots = world.robots
    topology = static_topology(world.graph, robots.count, world.seed)
    if topology is None:  # proximity graph: the one at t = 0
        if world.graph.radius is None:  # config.load sets it for proximity graphs
            raise ValueError(f"{world.source}: graph.radius: a proximity graph needs one")
        topology = proximity_topology(robots.count, NeighbourSearch(robots.positions).pairs(world.graph.radius))
    return topology


def _driven_at_start(world: World, law: Law) -> np.ndarray:
    """The law's driven quantity of each robot at t = 0 (angles unwrapped around their circular mean)."""
    robots = world.robots
    poses = np.column_stack((robots.positions, robots.headings)) if robots.count else np.zeros((0, 3))
    group = Group(poses=poses, velocities=np.zeros_like(poses), radius=robots.radius, max_speed=robots.max_speed,
                  lookahead=world.lookahead, cluster_radius=0.0)
    values = law.quantity.driven(group)
    if law.quantity.unit == "rad" and len(values):
        reference = circular_mean(values)
        values = reference + np.asarray(wrap_angle(values - reference)).reshape(-1)
    return values


def _analyze_rate(world: World, report: GraphReport, gain: float | None, d_steps: int,
                  p_steps: int) -> float | None:
    """The predicted convergence rate of the discrete loop, or None where the model does not hold."""
    if robot_delays(world) is not None:
        return None  # the discrete model has one delay; per-robot delays get their margin only
    # without a spanning tree there is no one consensus to converge to: no rate
    spectrum = report.spectrum if report.has_spanning_tree else None
    return predicted_rate(spectrum, gain, world.sim.control_dt, delay_steps=d_steps, period_steps=p_steps,
                          latency=loop_latency(world))


def _graph_entries(topology: Topology, report: GraphReport, b: Bounds) -> dict[str, Any]:
    """analyze's entries on the graph at t = 0: its Laplacian, spectrum, connectivity and consensus weights."""
    from .graph import components

    fiedler = fiedler_vector(topology)
    return {
        "laplacian": np.round(laplacian(topology, dense=False).toarray(), 9).tolist()
        if topology.count <= DENSE_LIMIT else None,
        "eigenvalues": report.as_dict()["laplacian_eigenvalues"],
        "algebraic_connectivity": report.algebraic_connectivity,
        "lambda_max": b.lambda_max,
        "fiedler_vector": None if fiedler is None else (np.round(fiedler, 9) + 0.0).tolist(),
        "connected": report.connected,
        "strongly_connected": report.strongly_connected,
        "has_spanning_tree": report.has_spanning_tree,
        "components": components(topology, "weak"),
        "roots": report.roots,
        "balanced": report.balanced,
        "consensus_weights": None if report.consensus_weights is None
        else np.round(report.consensus_weights, 9).tolist(),
    }


def _analyze_caveats(world: World, law: Law, gain: float | None, margins: dict[str, Any], d_steps: int,
                     p_steps: int) -> list[str]:
    """What the world breaks of the linear theory before it runs (a run adds saturation and the filter)."""
    if gain is None:
        return [f"law '{law.name}' declares no gain g of x' = -g L x (consensus_gain): no linear prediction"]
    out = []
    h = world.sim.control_dt
    if margins.get("delay_scale_bound") is not None:
        if margins["delay_scale_bound"] <= 1.0:
            out.append(f"the robots' delays are at or beyond their margin (scale {margins['delay_scale_bound']:.4g})")
    elif d_steps and margins["delay_bound"] is not None and d_steps * h >= margins["delay_bound"]:
        out.append(f"delay {d_steps * h:g} s is at or beyond its margin {margins['delay_bound']:.4g} s")
    if margins["period_bound"] is not None and p_steps * h >= margins["period_bound"]:
        out.append(f"period {p_steps * h:g} s is at or beyond its margin {margins['period_bound']:.4g} s")
    if world.safety.enabled:
        out.append("the safety filter is on: where it changes commands the linear prediction does not apply")
    if world.graph.kind == "proximity" or world.link_loss[0] > 0:
        out.append("the graph switches (proximity or dropout): the predictions are for the graph at t = 0")
    return out


def _start_saturation(world: World, law: Law, gain: float | None, topology: Topology, values: np.ndarray) \
        -> list[str]:
    """A caveat when the point law asks for more than max_speed at t = 0 (its sum or, for rendezvous, an edge
    term beyond its cap max_speed / degree)."""
    if gain is None or not law.quantity.points or topology.edge_count == 0 or len(values) != topology.count:
        return []
    z = values[topology.sender] - values[topology.receiver]
    terms = gain * topology.weight * np.hypot(z[:, 0], z[:, 1])
    speed = np.bincount(topology.receiver, weights=terms, minlength=topology.count)
    degree = np.bincount(topology.receiver, weights=topology.weight, minlength=topology.count)
    budget = np.divide(world.robots.max_speed, degree, out=np.full(topology.count, np.inf), where=degree > 0)
    cap = np.minimum(budget[topology.receiver], budget[topology.sender])
    if np.any(speed >= world.robots.max_speed) or (world.controller.kind == "rendezvous" and np.any(terms >= cap)):
        return [f"at t = 0 the law asks for up to {float(speed.max()):.3g} m/s (max_speed "
                f"{float(world.robots.max_speed.min()):.3g} m/s, or an edge's share of it): the speeds saturate"]
    return []


def _warnings(world: World, law: Law, report: GraphReport, margins: dict[str, Any], rate: float | None,
              d_steps: int, p_steps: int) -> list[str]:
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
    tau, delay_bound, period_bound = d_steps * dt, margins["delay_bound"], margins["period_bound"]
    if d_steps and delay_bound is not None and tau >= delay_bound:
        out.append(f"delay {tau:g} s is at or above the stability margin {delay_bound:.4g} s of the world as it "
                   f"runs (continuous tau* {margins['delay_bound_continuous']:.4g} s): the linear law oscillates "
                   f"with growing amplitude")
    period = p_steps * dt
    if out and tau >= (delay_bound or 0.0):
        pass  # the delay alone is beyond its margin: every period is, too
    elif p_steps > 1 and period_bound is not None and period >= period_bound:
        out.append(f"controller period {period:g} s is at or above the stability margin {period_bound:.4g} s "
                   f"(continuous T* {margins['period_bound_continuous']:.4g} s): the sampled law overshoots and "
                   f"diverges")
    elif p_steps <= 1 and period_bound is not None and dt >= period_bound:
        out.append(f"control step {dt:g} s is at or above the period margin {period_bound:.4g} s: the discrete "
                   f"law diverges")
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
    gain = declared_gain(make_law(world))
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
    spectrum: np.ndarray | None
    if n <= DENSE_LIMIT:  # the dense spectrum with numpy alone: `robotsim check` loads no scipy for it
        spectrum = dense_spectrum(dense_laplacian(topology), topology.directed)
    else:
        spectrum = analyze(topology).spectrum
    out = []
    c, sim = world.controller, world.sim
    d_steps, p_steps = delay_steps(world), period_steps(world)
    h, latency = sim.control_dt, loop_latency(world)
    delays = robot_delays(world)
    if delays is not None and n <= DENSE_LIMIT:  # each robot its own delay: the uniform bounds do not describe it
        scale = delay_scale_margin_sampled(dense_laplacian(topology), gain, delays, latency + 0.5 * h)
        if scale is not None and scale.value <= 1.0:
            out.append(f"warning: the robots' delays (up to {float(delays.max()):g} s) are at or beyond their "
                       f"margin as the world runs (stable while scaled by less than {scale.value:.4g}): the linear "
                       f"law oscillates with growing amplitude")
        return out
    step = c.period if c.period is not None else sim.control_dt
    name = "controller.period" if c.period is not None else "sim.control_dt"
    period = sampled_period_margin(spectrum, gain, h, latency, d_steps)
    if period is not None and step >= period.value:
        out.append(f"warning: {name} = {step:g} s is at or above the discrete-time bound T* = 2 / (gain lambda_max) "
                   f"(min 2 Re lambda / (gain |lambda|^2) on directed graphs): {period.value:.4g} s as the world runs "
                   f"(gain {gain:g}, set by lambda = {_complex(period.eigenvalue)}, latency counted): the sampled "
                   f"law overshoots; only saturation keeps it bounded")
    delay = d_steps * h
    margin = sampled_delay_margin(spectrum, gain, h, latency, p_steps) if delay > 0 else None
    if margin is not None and delay >= margin.value:
        out.append(f"warning: sensing.delay = {delay:g} s is at or above the delay margin {margin.value:.4g} s of "
                   f"the world as it runs (set by lambda = {_complex(margin.eigenvalue)}): the linear law "
                   f"oscillates with growing amplitude")
    return out


def _complex(value: complex) -> str:
    """An eigenvalue in a sentence: 5.303, or 0.691+0.951i."""
    if abs(value.imag) < 1e-9:
        return f"{value.real:.4g}"
    return f"{value.real:.4g}{value.imag:+.4g}i"


def margin_lines(data: dict[str, Any]) -> list[str]:
    """`robotsim analyze`'s margin table: each bound continuous and as the world runs, with the world's own
    value and the Laplacian eigenvalue whose mode sets it."""
    eigen = data.get("margin_eigenvalues") or {}
    world_period = data["period"] if data.get("period") is not None else data["control_dt"]

    def cell(value: float | None) -> str:
        return "-" if value is None else f"{value:.4g} s"

    def lam(key: str) -> str:
        value = eigen.get(key)
        return "-" if value is None else _complex(complex(value[0], value[1]))

    lines = [f"  margins (delay model: {data.get('delay_model', DELAY_MODEL)}; loop latency "
             f"{data.get('latency', data['control_dt']):g} s, one physics step):",
             f"    {'bound':<12}{'continuous':>12}{'as it runs':>12}{'world':>10}   set by lambda (cont. / run)"]
    rows = (("delay tau*", "delay_bound", data.get("delay_effective")),
            ("period T*", "period_bound", world_period))
    for name, key, used in rows:
        lines.append(f"    {name:<12}{cell(data.get(key + '_continuous')):>12}{cell(data.get(key)):>12}"
                     f"{cell(used):>10}   {lam(key + '_continuous')} / {lam(key)}")
    if data.get("delay_scale_bound") is not None:
        lines.append(f"    per-robot delays: stable while scaled by less than {data['delay_scale_bound']:.4g} as it "
                     f"runs ({data.get('delay_scale_bound_continuous') or float('nan'):.4g} continuous) "
                     f"(det(s I + g diag(e^(-s tau_i)) L) = 0 reaches s = i omega, omega = "
                     f"{(eigen.get('delay_scale_bound') or [0, float('nan')])[1]:.4g} rad/s)")
    if data.get("has_spanning_tree") is False and data.get("gain") is not None:
        lines.append("    (no margins: the graph has no directed spanning tree)")
    lines.append("    continuous: tau* = min (pi/2 - |arg lambda|) / (g |lambda|), T* = min 2 Re lambda / "
                 "(g |lambda|^2); as it runs: the sampled model with its delay, period and latency")
    for caveat in data.get("theory_caveats") or []:
        lines.append(f"  theory may not apply: {caveat}")
    return lines
