"""One-line warnings for worlds whose parameters break an assumption the guarantees rest on.

`robotsim check` and `robotsim run` print each on stderr and go on (the run is still valid; the promise is
not): a safety range too short to brake, a safety filter that senses robots with a camera blind somewhere in its
range (`[safety] sensor = "camera"`), a control step or controller period beyond the discrete-time
stability bound T* = 2 / (gain lambda_max) or a delay at or beyond tau* = pi / (2 gain lambda_max)
(robotsim.theory.parameter_warnings), a barrier
rate gamma beyond 1 / control_dt (the sampled barrier then overshoots: the sampling margin grows without
bound), and notes on what load decided for the user (the recorder's automatic decimation).
"""

from __future__ import annotations

from .config import MAX_RECORD_BYTES
from .world import World

__all__ = ["world_warnings"]


def world_warnings(world: World) -> list[str]:
    """Every warning for `world`, one line each, worded for the user (without the file name)."""
    from .safety import default_safety_range, safety_range_warning, sensor_warning

    out = []
    safety_range = default_safety_range(world)
    for warning in (safety_range_warning(world, safety_range), sensor_warning(world, safety_range)):
        if warning:
            out.append(warning)
    from .theory import parameter_warnings

    out += parameter_warnings(world)
    s = world.safety
    if s.enabled and world.robots.count > 1 and s.gamma * world.sim.control_dt > 1.0:
        out.append(f"warning: safety.gamma = {s.gamma:g} /s exceeds 1 / control_dt = {1 / world.sim.control_dt:g} /s: "
                   f"a sampled barrier may then overshoot its boundary within one step (the guarantee assumes "
                   f"gamma control_dt <= 1)")
    if world.record.chosen:
        out.append(f"note: recording every {world.record.every}th control step, to keep the recording within "
                   f"{MAX_RECORD_BYTES // 2**20} MiB (set [record] every to choose)")
    return out
