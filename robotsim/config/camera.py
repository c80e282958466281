"""`[robot.camera]` defaults and each `[[robots]]` group's `[robots.camera]`: every robot's consensus camera.

A group's camera is `[robot.camera]` overridden key by key by the group's own table; a key given nowhere takes
today's all-round sensor: the `[sensing]` range, noise and dropout, a 360-degree view through every body, no
range or bearing error, no outliers, independent loss. Angles are degrees in the file, radians in the specs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..world import ChannelSpec, SensingSpec, frozen_array
from .reader import Table, fmt

__all__ = ["CAMERA_KEYS", "CHANNEL_KEYS", "camera_defaults", "read_camera", "camera_arrays"]

CHANNEL_KEYS = ("noise", "range_noise", "range_noise_per_m", "bearing_noise", "outliers", "loss", "burst")
CAMERA_KEYS = ("range", "fov", "line_of_sight", *CHANNEL_KEYS)


def camera_defaults(sensing: SensingSpec | None) -> dict[str, Any]:
    """The camera of a world whose file gives none: the all-round sensor of `[sensing]` (file units)."""
    sensing = sensing if sensing is not None else SensingSpec()
    return {"range": sensing.range, "fov": 360.0, "line_of_sight": False, "noise": sensing.noise,
            "range_noise": 0.0, "range_noise_per_m": 0.0, "bearing_noise": 0.0, "outliers": 0.0,
            "loss": sensing.dropout, "burst": 0.0}


def read_camera(owner: Table, inherited: dict[str, Any], *, defaults: Table | None = None) -> dict[str, Any]:
    """`owner`'s `camera` table over `inherited` (file units), each key validated. `defaults`: the `[robot]`
    table `inherited` came from, when `owner` is a group: the keys' combinations are then checked too, and a
    wrong combination names the table that set the key (the group's camera, else `robot.camera`)."""
    table = owner.table("camera", CAMERA_KEYS)
    camera = {
        "range": table.number("range", inherited["range"], minimum=0.0, strict_min=True),
        "fov": table.number("fov", inherited["fov"], minimum=0.0, strict_min=True, maximum=360.0),
        "line_of_sight": table.boolean("line_of_sight", inherited["line_of_sight"]),
        "noise": table.number("noise", inherited["noise"], minimum=0.0, maximum=1e3),
        "range_noise": table.number("range_noise", inherited["range_noise"], minimum=0.0, maximum=1e3),
        "range_noise_per_m": table.number("range_noise_per_m", inherited["range_noise_per_m"], minimum=0.0,
                                          maximum=10.0),
        "bearing_noise": table.number("bearing_noise", inherited["bearing_noise"], minimum=0.0, maximum=180.0),
        "outliers": table.number("outliers", inherited["outliers"], minimum=0.0, maximum=1.0),
        "loss": table.number("loss", inherited["loss"], minimum=0.0, maximum=1.0, strict_max=True),
        "burst": table.number("burst", inherited["burst"], minimum=1.0, maximum=1e6) if table.has("burst")
        else inherited["burst"],
    }
    if defaults is not None:
        _check_combination(table, defaults.table("camera", CAMERA_KEYS), camera)
    return camera


def _check_combination(table: Table, defaults: Table, camera: dict[str, Any]) -> None:
    """Refuse the combinations no channel can have: wild readings over an unbounded range, bursts of
    nothing, a mean loss that bursts of the given mean length cannot make."""
    def error(key: str, message: str) -> ConfigError:
        return (table if table.has(key) or not defaults.has(key) else defaults).error(key, message)

    if camera["outliers"] > 0 and not math.isfinite(camera["range"]):
        raise error("outliers", "needs a finite camera range (a wild reading is uniform over the range): "
                                      "set camera.range or [sensing] range")
    burst, loss = camera["burst"], camera["loss"]
    if burst > 0:
        if not loss > 0:
            raise error("burst", "makes bursts of a loss of 0: set camera.loss (or [sensing] dropout) > 0, "
                                       "or remove burst")
        most = burst / (burst + 1.0)  # a lost reading starts a burst at most every step after a burst
        if loss > most:
            raise error("loss", f"{fmt(loss)} cannot be made of bursts of mean length {fmt(burst)} steps "
                                      f"(at most {most:.3g}): lengthen camera.burst or lower the loss")


def camera_arrays(cameras: list[dict[str, Any]]) -> dict[str, Any]:
    """The RobotSpec camera fields of one camera per robot (file units -> SI): fov, line_of_sight,
    camera_range and channel."""
    def column(key: str, scale: float = 1.0) -> np.ndarray:
        return frozen_array([camera[key] * scale for camera in cameras], float)

    degrees = math.pi / 180.0
    channel = ChannelSpec(noise=column("noise"), range_noise=column("range_noise"),
                          range_noise_per_m=column("range_noise_per_m"),
                          bearing_noise=column("bearing_noise", degrees), outliers=column("outliers"),
                          loss=column("loss"), burst=column("burst"))
    # 360 degrees is exactly 2 pi (not 360 * (pi / 180), one ulp off), so all-round cameras compare equal to it
    fov = frozen_array([2 * math.pi if camera["fov"] == 360.0 else camera["fov"] * degrees for camera in cameras],
                       float)
    return {"fov": fov, "line_of_sight": frozen_array([camera["line_of_sight"] for camera in cameras], bool),
            "camera_range": column("range"), "channel": channel}
