"""SDL set-up for drawing without a display: an explicit call, never a side effect of importing robotsim.

pygame reads these variables when it is imported (the support prompt) and when a subsystem starts (the video and
audio drivers), so call `headless()` or `quiet()` before the first `import pygame` where you can. This module
imports nothing of pygame.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping

__all__ = ["headless", "quiet", "display_present"]


def display_present(environ: Mapping[str, str] | None = None) -> bool:
    """Whether a window system may be reachable: DISPLAY or WAYLAND_DISPLAY on Linux, always elsewhere."""
    environ = os.environ if environ is None else environ
    if not sys.platform.startswith("linux"):
        return True  # macOS and Windows have a window system without these variables
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def quiet() -> None:
    """No pygame support prompt on stdout and no audio device (robotsim plays no sound); a user's own values win."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


def headless() -> None:
    """`quiet()`, and SDL's dummy video driver unless one is chosen: frames, fonts and fake windows, no display.

    The video writer's callers (the command line, notebooks, tools) and the tests call this; the sandbox, which
    wants a real window, calls `quiet()` instead.
    """
    quiet()
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
