"""One-line warnings for worlds whose parameters break an assumption the guarantees rest on.

`robotsim check` and `robotsim run` print each on stderr and go on (the run is still valid; the promise is
not): a safety range too short to brake, a control step or controller period beyond the discrete-time
stability bound T* = 2 / (gain lambda_max), a delay at or beyond tau* = pi / (2 gain lambda_max), a barrier
rate gamma beyond 1 / control_dt (the sampled barrier then overshoots: the sampling margin grows without
bound), and notes on what load decided for the user (the recorder's automatic decimation).
"""

from __future__ import annotations

from .config import MAX_RECORD_BYTES, World

__all__ = ["world_warnings", "SPECTRUM_LIMIT"]

SPECTRUM_LIMIT = 2000  # robots: beyond this the dense spectrum costs seconds, and the bound checks are skipped


def world_warnings(world: World) -> list[str]:
    """Every warning for `world`, one line each, worded for the user (without the file name)."""
    from .safety import default_safety_range, safety_range_warning

    out = []
    range_warning = safety_range_warning(world, default_safety_range(world))
    if range_warning:
        out.append(range_warning)
    out += _discrete_bound_warnings(world)
    s = world.safety
    if s.enabled and world.robots.count > 1 and s.gamma * world.sim.control_dt > 1.0:
        out.append(f"warning: safety.gamma = {s.gamma:g} /s exceeds 1 / control_dt = {1 / world.sim.control_dt:g} /s: "
                   f"a sampled barrier may then overshoot its boundary within one step (the guarantee assumes "
                   f"gamma control_dt <= 1)")
    if world.record.chosen:
        out.append(f"note: recording every {world.record.every}th control step, to keep the recording within "
                   f"{MAX_RECORD_BYTES // 2**20} MiB (set [record] every to choose)")
    return out


def _discrete_bound_warnings(world: World) -> list[str]:
    """The sampled consensus law's bounds: T* for the control step or period, tau* for the delay."""
    from .analysis import bounds, consensus_gain
    from .graph import analyze, proximity_topology, static_topology

    n = world.robots.count
    gain = consensus_gain(world)
    if n < 2 or n > SPECTRUM_LIMIT or gain is None:
        return []
    topology = static_topology(world.graph, n, world.seed)
    if topology is None:  # a proximity graph: the one at t = 0
        from scipy.spatial import cKDTree

        pairs = cKDTree(world.robots.positions).query_pairs(world.graph.radius, output_type="ndarray")
        topology = proximity_topology(n, pairs)
    report = analyze(topology)
    b = bounds(report, gain, not topology.directed)
    out = []
    c, sim = world.controller, world.sim
    step = c.period if c.period is not None else sim.control_dt
    name = "controller.period" if c.period is not None else "sim.control_dt"
    if b.period_bound is not None and step >= b.period_bound:
        out.append(f"warning: {name} = {step:g} s is at or above the discrete-time bound T* = 2 / (gain lambda_max) "
                   f"= {b.period_bound:.3g} s (gain {gain:g}, lambda_max {b.lambda_max:.3g}): the sampled law "
                   f"overshoots; only saturation keeps it bounded")
    if world.sensing.delay > 0 and b.delay_bound is not None and world.sensing.delay >= b.delay_bound:
        out.append(f"warning: sensing.delay = {world.sensing.delay:g} s is at or above tau* = pi / (2 gain "
                   f"lambda_max) = {b.delay_bound:.3g} s: the linear law oscillates with growing amplitude")
    return out
