"""Whether the linear theory's predictions apply to a run, and why not where they do not.

The predictions (robotsim.theory) are for the linear law x' = -g L x on points: they hold when the law declares
such a gain, no robot's speed or turn rate is saturated, the safety filter leaves every command alone, the delay
and period are inside their margins and the graph does not change. `Validity` watches a run step by step for
the first three; the graph the sensor measured comes from robotsim.sensed_graph.MeasuredGraph, and the rest is
known from the world and the predictions. `judge` turns that into the summary's `theory_applies`,
`theory_caveats` (one line each; a switching graph's line names the share of control steps whose measured
graph had a directed spanning tree) and, where the assumptions held for a stretch of the run, `theory_window`
(s) and `measured_rate_window`, the rate fitted over that stretch alone; and `measured_rate_late`, the slope
over the run's second half, by which the sweeps measure stability boundaries.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .sensed_graph import MeasuredGraph
    from .state import StateView

__all__ = ["Validity", "judge", "MIN_WINDOW_STEPS", "SATURATION"]

SATURATION = 1.0 - 1e-6  # a command at this fraction of its limit or above is saturated
TURN_PER_STEP = 0.2  # rad: beyond this turn under one held (v, omega) the look-ahead point's step is not h u
MIN_WINDOW_STEPS = 20  # control steps: a shorter clean stretch has no rate of its own


class Validity:
    """Per control step: was any robot's speed or turn rate at its limit, did the safety filter act."""

    def __init__(self, view: StateView) -> None:
        self.speed_steps = self.turn_steps = self.filter_steps = self.steps = 0
        self.first: dict[str, float] = {}  # "speed", "turn", "filter" -> time (s) of the first such step
        self.clean = bytearray()  # one byte per step: 1 while every assumption watched here held
        self.edges = view.topology.edge_count  # the graph's edge count at the start
        self._active_steps = view.safety_active_steps  # the filter's running count, to tell this step's
        self.graph_changed = False
        self.turn_per_step = 0.0  # rad, the most any robot turned under one held command (|omega| control_dt)
        self.control_dt = view.world.sim.control_dt  # s (fixed by the world)

    def update(self, sim: StateView) -> None:
        """Account for the step just taken (called after it, with its commands and filter activity)."""
        self.steps += 1
        # the look-ahead point's speed sqrt(v^2 + (l omega)^2) at the limit, or a term the law clipped
        # (Law.saturated: the rendezvous law's edge terms at their caps)
        at_limit, turn, turning = sim.command_saturation(SATURATION)
        speed = at_limit or sim.law.saturated
        turned = turning * self.control_dt
        if turned > self.turn_per_step:
            self.turn_per_step = turned
        active_steps = sim.safety_active_steps
        active = active_steps > self._active_steps and sim.safety_enabled
        self._active_steps = active_steps
        if speed or turn or active:
            first = self.first
            if (speed and "speed" not in first) or (turn and "turn" not in first) or (active and "filter" not in first):
                for name, flag in (("speed", speed), ("turn", turn), ("filter", active)):
                    if flag and name not in first:
                        first[name] = sim.time - self.control_dt  # the step's start
            self.speed_steps += speed
            self.turn_steps += turn
            self.filter_steps += active
            self.clean.append(0)
        else:
            self.clean.append(1)
        if not self.graph_changed and sim.topology.edge_count != self.edges:
            self.graph_changed = True

    def window(self, control_dt: float) -> tuple[float, float] | None:
        """The longest stretch of clean steps (start, end in s), if at least MIN_WINDOW_STEPS long."""
        if not self.clean:
            return None
        flags = np.frombuffer(bytes(self.clean), dtype=np.uint8).astype(np.int8)
        edges = np.diff(np.concatenate(([0], flags, [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        if starts.size == 0:
            return None
        k = int(np.argmax(ends - starts))
        if ends[k] - starts[k] < MIN_WINDOW_STEPS:
            return None
        return float(starts[k] * control_dt), float(ends[k] * control_dt)


def _share(steps: int, total: int) -> str:
    return f"{100.0 * steps / max(total, 1):.3g} % of steps"


def _step_caveats(validity: Validity) -> list[str]:
    """One line for each assumption a step broke: saturation, the safety filter."""
    out: list[str] = []
    total = validity.steps
    first = validity.first
    if validity.speed_steps:
        out.append(f"speed saturated ({_share(validity.speed_steps, total)}, first at t = {first['speed']:.4g} s): "
                   f"the law asked for more than max_speed")
    if validity.turn_steps:
        out.append(f"turn rate saturated ({_share(validity.turn_steps, total)}, first at t = {first['turn']:.4g} s)"
                   f": the law asked for more than max_turn_rate")
    if validity.filter_steps:
        out.append(f"safety filter active ({_share(validity.filter_steps, total)}, first at "
                   f"t = {first['filter']:.4g} s): it changed commands the law gave")
    return out


def _world_caveats(sim: StateView, validity: Validity, predictions: dict[str, Any],
                   measured: MeasuredGraph | None = None) -> list[str]:
    """One line for each assumption the world or the law broke for the whole run."""
    from .theory import declared_gain

    world = sim.world
    if declared_gain(sim.law) is None:
        return [f"law '{sim.law.name}' declares no gain g of x' = -g L x (consensus_gain): no linear prediction"]
    out: list[str] = []
    delay, bound = sim.delay_steps * world.sim.control_dt, predictions.get("delay_bound")
    scale = predictions.get("delay_scale_bound")
    if scale is not None:  # per-robot delays: their common scale factor's margin
        if scale <= 1.0:
            out.append(f"the robots' delays are at or beyond their margin (scale factor {scale:.4g} <= 1): "
                       f"the linear law grows")
    elif sim.delay_steps and bound is not None and delay >= bound:
        out.append(f"delay {delay:g} s is at or beyond its margin {bound:.4g} s: the linear law grows; "
                   f"what the bodies do then is bounded by their limits")
    period, period_bound = sim.period_steps * world.sim.control_dt, predictions.get("period_bound")
    if period_bound is not None and period >= period_bound:
        out.append(f"period {period:g} s is at or beyond its margin {period_bound:.4g} s: the sampled law grows")
    if validity.turn_per_step > TURN_PER_STEP:
        out.append(f"a robot turned {validity.turn_per_step:.3g} rad under one held command (control_dt "
                   f"{world.sim.control_dt:g} s): its look-ahead point does not move by control_dt times the command "
                   f"the sampled model assumes (keep |u| control_dt well below the look-ahead {sim.lookahead:g} m)")
    switching = _switching_caveat(sim, validity, measured)
    if switching:
        out.append(switching)
    return out


def _switching_caveat(sim: StateView, validity: Validity, measured: MeasuredGraph | None) -> str | None:
    """The line for a graph that is not fixed: why it switches, and in what share of control steps the
    measured graph had a directed spanning tree (what consensus on a switching directed graph needs often
    enough); None while the graph is fixed."""
    world = sim.world
    if world.has_camera:
        why = ("the robots' cameras (a field of view, line of sight or a shorter range) make the measured graph "
               "directed and dependent on where the robots are and face")
    elif world.link_loss[0] > 0:
        loss, bursty = world.link_loss
        why = f"links drop out (mean loss {loss:g}{', in bursts' if bursty else ''}), so the measured graph " \
              f"switches every step"
    elif measured is not None and measured.changed:
        why = "the measured graph changed during the run (a proximity graph switches as robots move)"
    elif validity.graph_changed:
        why = "the graph changed during the run (a proximity graph switches as robots move)"
    else:
        return None
    text = f"{why}: the rate and margin predictions assume a fixed graph (the sensing graph at the start)"
    fraction = None if measured is None else measured.spanning_tree_fraction
    if measured is not None and fraction is not None:
        every = "" if measured.every == 1 else f", every {measured.every}th sampled"
        text += f"; the measured graph had a directed spanning tree in {100.0 * fraction:.3g} % of control " \
                f"steps{every}"
    return text


def late_rate(sim: StateView) -> float | None:
    """Least-squares slope of ln(disagreement) over the second half of the recorded run (1/s): the slowest
    mode's growth or decay, once the faster ones have gone (what a stability boundary is measured by)."""
    recorded = sim.recorded
    if recorded is None or len(recorded[0]) < 10:
        return None
    time, values = recorded
    late = (time >= 0.5 * time[-1]) & np.isfinite(values) & (values > 0)
    if late.sum() < 5:
        return None
    return round(float(np.polyfit(time[late], np.log(values[late]), 1)[0]), 9)


def judge(sim: StateView, validity: Validity, predictions: dict[str, Any],
          measured: MeasuredGraph | None = None) -> dict[str, Any]:
    """The summary's theory_applies, theory_caveats, theory_window and measured_rate_window for a run
    (`measured`: the graph the sensor measured over the run, for the switching-graph caveat)."""
    from .theory import measured_rate

    whole, steps = _world_caveats(sim, validity, predictions, measured), _step_caveats(validity)
    caveats = whole + steps
    out: dict[str, Any] = {"theory_applies": not caveats, "theory_caveats": caveats, "theory_window": None,
                           "measured_rate_window": None, "measured_rate_late": late_rate(sim)}
    if whole or not steps or predictions.get("predicted_rate") is None:
        return out
    window = validity.window(sim.world.sim.control_dt)
    recorded = sim.recorded
    if window is None or recorded is None or len(recorded[0]) < 5:
        return out
    time, values = recorded
    inside = (time >= window[0] - 1e-9) & (time <= window[1] + 1e-9)
    if inside.sum() < 5:
        return out
    rate = measured_rate(time[inside], values[inside])
    out["theory_window"] = [round(window[0], 9), round(window[1], 9)]
    out["measured_rate_window"] = None if rate is None else round(rate, 9)
    return out
