"""The interactive sandbox: a pygame window that runs a world live, driven and disturbed from keyboard and mouse.

| module | what it holds |
|---|---|
| app | `Sandbox`: the loop, events, selecting, driving, dragging, adding and removing robots |
| keys | the key table: what every key does and the help text, from one source |
| controls | `Controls`: what the keys and the HUD read and call on the sandbox (a Protocol app satisfies) |
| hand | the mouse: which robot is under a pixel, and holding one while it is dragged |
| hud | the strip under the scene and the help overlay |
| recording | PNG screenshots and MP4 recordings of the window |

`Sandbox(world).run(max_frames)` consumes pygame events, so it is tested headless by posting events under
SDL_VIDEODRIVER=dummy, where it also runs without waiting for real time. Call `robotsim.render.quiet()` before
importing this package to keep pygame's support prompt off stdout.
"""

from __future__ import annotations

from .app import NO_DISPLAY, NoDisplayError, Sandbox, caption_of, display_available
from .keys import CONTROLS, KEY_TABLE

__all__ = ["Sandbox", "NoDisplayError", "NO_DISPLAY", "display_available", "CONTROLS", "KEY_TABLE", "caption_of"]
