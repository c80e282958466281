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

import numpy as np

from .config import World
from .graph import DENSE_LIMIT, GraphReport, Topology, analyze, has_spanning_tree, laplacian

__all__ = ["Bounds", "bounds", "predicted_rate", "measured_rate", "fiedler_vector", "analyze_world",
           "predicted_noise_disagreement", "rate_window",
           "format_report", "consensus_gain"]

LAPLACIAN_PRINT_LIMIT = 12  # robots; larger Laplacians are left out of the text report
SHRINK = 100.0  # the "time to shrink disagreement by 100x"


def consensus_gain(world: World) -> float | None:
    """The g in x' = -g L x for the world's law, or None when the law is not of that form (formation mode)."""
    c = world.controller
    if c.kind == "leader_follower" and c.mode == "formation":
        return None
    return c.gain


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


def _consensus_values(world: World, topology: Topology, lookahead: float) -> tuple[str, np.ndarray]:
    """The quantity the law drives to agreement, at t = 0, and its name."""
    robots = world.robots
    if world.controller.kind in ("flocking",) or (world.controller.kind == "leader_follower"
                                                  and world.controller.mode == "heading"):
        headings = robots.headings
        reference = math.atan2(np.mean(np.sin(headings)), np.mean(np.cos(headings))) if len(headings) else 0.0
        from .geometry import wrap_angle

        return "heading (rad)", reference + np.asarray(wrap_angle(headings - reference)).reshape(-1)
    h = robots.headings
    return "look-ahead point (m)", robots.positions + lookahead * np.stack((np.cos(h), np.sin(h)), axis=1)


def analyze_world(world: World) -> dict:
    """Everything `robotsim analyze` reports, JSON-able: the graph at t = 0, predictions, bounds, warnings."""
    from .graph import components, proximity_topology, static_topology
    from .sensing import NeighbourSearch
    from .simulation import delay_steps, period_steps

    robots = world.robots
    topology = static_topology(world.graph, robots.count, world.seed)
    if topology is None:  # proximity graph: the one at t = 0
        topology = proximity_topology(robots.count, NeighbourSearch(robots.positions).pairs(world.graph.radius))
    report = analyze(topology)
    lap = laplacian(topology, dense=False)
    asymmetry = abs(lap - lap.T)
    symmetric = asymmetry.nnz == 0 or float(asymmetry.max()) <= 1e-8
    gain = consensus_gain(world)
    b = bounds(report, gain, symmetric)
    lookahead = world.controller.lookahead or 0.5 * float(robots.radius.min())
    name, values = _consensus_values(world, topology, lookahead)
    predicted = report.predicted(values)
    d_steps, p_steps = delay_steps(world), period_steps(world)
    # without a spanning tree there is no one consensus to converge to: no rate
    spectrum = report.spectrum if report.has_spanning_tree else None
    rate = predicted_rate(spectrum, gain, world.sim.control_dt, delay_steps=d_steps, period_steps=p_steps)
    fiedler = fiedler_vector(topology)
    groups = components(topology, "weak")
    warnings = _warnings(world, report, b, rate, d_steps, p_steps, symmetric)
    c = world.controller
    out = {
        "world": world.name,
        "source": world.source,
        "robots": robots.count,
        "graph_kind": world.graph.kind,
        "directed": bool(topology.directed),
        "edges": topology.edge_count,
        "controller": c.kind,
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
        "consensus_weights": None if report.consensus_weights is None else np.round(report.consensus_weights, 9).tolist(),
        "consensus_quantity": name,
        "predicted_consensus": None if predicted is None else np.round(np.atleast_1d(predicted), 9).tolist(),
        "average": np.round(np.atleast_1d(values.mean(axis=0)), 9).tolist() if robots.count else None,
        "time_constant": b.time_constant,
        "shrink_100x_time": b.shrink_time,
        "predicted_rate": rate,
        "noise": world.sensing.noise,
        "predicted_noise_disagreement": (predicted_noise_disagreement(topology, gain, world.sim.control_dt,
                                                                      world.sensing.noise)
                                         if c.kind == "rendezvous" and p_steps <= 1 and d_steps == 0 else None),
        "delay": world.sensing.delay,
        "delay_effective": d_steps * world.sim.control_dt,
        "delay_bound": b.delay_bound,
        "period": c.period,
        "period_bound": b.period_bound,
        "control_dt": world.sim.control_dt,
        "leader": c.leader if c.kind == "leader_follower" else None,
        "leader_is_root": (c.leader in report.roots) if c.kind == "leader_follower" else None,
        "notes": b.notes,
        "warnings": warnings,
    }
    if world.graph.kind == "proximity":
        out["notes"] = out["notes"] + ["proximity graph: this is the graph at t = 0; it switches as robots move"]
    return out


def _warnings(world: World, report: GraphReport, b: Bounds, rate: float | None, d_steps: int, p_steps: int,
              symmetric: bool) -> list[str]:
    c = world.controller
    out = []
    dt = world.sim.control_dt
    if not report.has_spanning_tree:
        if report.connected:
            out.append("no robot's information reaches every robot (no directed spanning tree): "
                       "the group will not agree on one value")
        else:
            out.append("the graph is split into separate groups at t = 0: each group agrees on its own value"
                       + (" (a proximity graph may join them later)" if world.graph.kind == "proximity" else ""))
    if c.kind == "leader_follower" and c.leader not in report.roots:
        out.append(f"the leader (robot {c.leader}) is not a root of the graph: its heading does not reach every "
                   f"follower, so not everyone can follow it")
    if c.kind == "leader_follower" and len(report.roots) > 1:
        out.append(f"the leader shares the root with robots {[r for r in report.roots if r != c.leader]}: "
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


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def format_report(data: dict) -> str:
    """The plain-text `robotsim analyze` report."""
    lines = [f"{data['world']} ({data['source']})",
             f"  {data['robots']} robots, {data['graph_kind']} graph ({'directed' if data['directed'] else 'undirected'}, "
             f"{data['edges']} edges), controller {data['controller']}, gain {_fmt(data['gain'])}"]
    if data["laplacian"] is not None and data["robots"] <= LAPLACIAN_PRINT_LIMIT:
        lines.append("  Laplacian L = D - A (row i: robot i's in-neighbours):")
        for row in data["laplacian"]:
            lines.append("    [" + " ".join(f"{v:6.3g}" for v in row) + " ]")
    eig = data["eigenvalues"]
    if eig is not None:
        shown = eig if len(eig) <= 16 else eig[:8] + ["..."] + eig[-4:]
        text = ", ".join(x if isinstance(x, str) else (f"{x[0]:.4g}{x[1]:+.4g}j" if isinstance(x, list) else f"{x:.4g}")
                         for x in shown)
        lines.append(f"  eigenvalues: {text}")
    lines.append(f"  algebraic connectivity lambda_2 = {_fmt(data['algebraic_connectivity'])}, "
                 f"lambda_max = {_fmt(data['lambda_max'])}")
    if data["fiedler_vector"] is not None and data["robots"] <= LAPLACIAN_PRINT_LIMIT:
        lines.append("  Fiedler vector: [" + ", ".join(f"{v:.3g}" for v in data["fiedler_vector"]) + "]")
    connectivity = ("strongly connected" if data["strongly_connected"] else
                    "has a directed spanning tree" if data["has_spanning_tree"] else
                    f"no spanning tree; {len(data['components'])} component(s)")
    roots = data["roots"]
    roots_text = ("every robot" if len(roots) == data["robots"] and len(roots) > 1 else
                  str(roots) if len(roots) <= 16 else f"{roots[:16]} ... ({len(roots)} robots)")
    lines.append(f"  connectivity: {connectivity}; roots: {roots_text}; "
                 f"{'balanced' if data['balanced'] else 'not balanced'}")
    if data["consensus_weights"] is not None:
        p = data["consensus_weights"]
        lines.append("  consensus weights p: [" + ", ".join(f"{v:.3g}" for v in p[:16])
                     + (", ..." if len(p) > 16 else "") + "]")
        lines.append(f"  predicted consensus ({data['consensus_quantity']}): c = sum p_i x_i(0) = "
                     f"{[round(v, 4) for v in data['predicted_consensus']]} (plain average {[round(v, 4) for v in data['average']]})")
    lines.append(f"  time constant 1 / (gain Re lambda_2) = {_fmt(data['time_constant'])} s; "
                 f"100x smaller disagreement after {_fmt(data['shrink_100x_time'])} s")
    lines.append(f"  predicted rate of ln(disagreement) for this world's discrete law: {_fmt(data['predicted_rate'])} 1/s")
    if data.get("predicted_noise_disagreement"):
        lines.append(f"  noise {data['noise']:g} m: predicted steady-state disagreement "
                     f"{data['predicted_noise_disagreement']:.3g} m (RMS)")
    lines.append(f"  delay bound tau* = pi / (2 gain lambda_max) = {_fmt(data['delay_bound'])} s "
                 f"(world: {_fmt(data['delay_effective'])} s)")
    lines.append(f"  period bound T* = {'2 / (gain lambda_max)' if not data['directed'] else 'min 2 Re(lambda) / (gain |lambda|^2)'} = {_fmt(data['period_bound'])} s "
                 f"(world: {_fmt(data['period'] if data['period'] is not None else data['control_dt'])} s)")
    if data["leader"] is not None:
        lines.append(f"  leader robot {data['leader']}: {'root of a spanning tree' if data['leader_is_root'] else 'NOT a root'}")
    for note in data["notes"]:
        lines.append(f"  note: {note}")
    for warning in data["warnings"]:
        lines.append(f"  WARNING: {warning}")
    return "\n".join(lines)
