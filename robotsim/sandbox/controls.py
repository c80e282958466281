"""What the key table and the HUD read and call on the sandbox: a Protocol, so that neither imports the window.

`robotsim.sandbox.app.Sandbox` satisfies `Controls` structurally (mypy checks it where app passes itself to
`dispatch` and `Hud.draw`); keys and hud depend on this leaf module only, never on app, so the package's
imports run one way: app -> hud, keys -> controls.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from ..render import Renderer
    from ..simulation import Simulation
    from .recording import Recorder

__all__ = ["Controls"]


class Controls(Protocol):
    """The sandbox as its keys and HUD see it: the live state they show and the actions they call."""

    sim: Simulation
    renderer: Renderer
    recorder: Recorder
    fps: int
    frames: int
    paused: bool
    quitting: bool
    show_help: bool
    selected: int | None
    driving: bool
    drive_speed: float  # m/s
    drive_turn: float  # rad/s
    lagging: bool
    time_scale: float
    gain_scale: float
    mouse: tuple[float, float]

    @property
    def dragging(self) -> int | None: ...

    @property
    def message(self) -> str: ...

    def say(self, message: str) -> None: ...

    def take_over(self) -> None: ...

    def tap_speed(self, sign: float) -> None: ...

    def hand_back(self, quiet: bool = False) -> None: ...

    def select_next(self, step: int = 1) -> None: ...

    def select_number(self, number: int) -> None: ...

    def add_robot_at(self, pixel: tuple[float, float]) -> int: ...

    def remove_selected(self) -> None: ...

    def step_once(self) -> None: ...

    def reset(self) -> None: ...

    def set_time_scale(self, scale: float) -> None: ...

    def set_gain_scale(self, scale: float) -> None: ...

    def toggle_edges(self) -> None: ...

    def toggle_trails(self) -> None: ...

    def toggle_cones(self) -> None: ...

    def toggle_occluded(self) -> None: ...

    def toggle_safety(self) -> None: ...

    def save_screenshot(self, path: str | Path | None = None) -> Path: ...

    def toggle_recording(self) -> Path | None: ...
