"""The interactive sandbox: a pygame window that runs a world live, driven and disturbed from keyboard and mouse.

The only windowed loop in robotsim. It draws with the same `Renderer` as the videos (through `scene.scene_of`) onto
the upper part of the window and adds a two-line HUD strip below it, so a screenshot or an MP4 recording of the
window looks like the videos plus the controls. `Sandbox(world).run(max_frames)` consumes pygame events, so it is
tested headless by posting events under SDL_VIDEODRIVER=dummy, where it also runs without waiting for real time.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time as _time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

# render.py may default SDL_VIDEODRIVER to "dummy" for off-screen video; the sandbox wants the real display,
# so remember what the user had before it is imported and undo a default it set.
_DRIVER_BEFORE = os.environ.get("SDL_VIDEODRIVER")
_RENDER_FRESH = "robotsim.render" not in sys.modules
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402
import pygame  # noqa: E402

from . import render  # noqa: E402
from .fileio import replacing  # noqa: E402
from .graph import analyze  # noqa: E402
from .scene import make_renderer, scene_of, title_of  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .world import World  # noqa: E402

if TYPE_CHECKING:
    from .graph import Topology
    from .render import Color
    from .video import VideoWriter

if _RENDER_FRESH and _DRIVER_BEFORE is None:
    os.environ.pop("SDL_VIDEODRIVER", None)

__all__ = ["Sandbox", "NoDisplayError", "NO_DISPLAY", "display_available", "CONTROLS"]

NO_DISPLAY = "no display available; use `robotsim run` for video, or set SDL_VIDEODRIVER=dummy"

FPS = 60  # window frames per second (and, under the dummy driver, 1 / FPS s of wall time per frame)
RECORD_FPS = 30  # frames per second of V recordings, paced by wall time
RECORD_PRESET = "ultrafast"  # x264: ~12 ms per 1280x720 frame against ~21 for veryfast (2 cores, Xvfb), bigger file
MAX_FRAME_TIME = 0.1  # s; a longer stall (window dragged, debugger) is not made up for afterwards
STEP_BUDGET = 0.7  # share of a frame's wall time the simulation may use before it falls behind real time
TIME_SCALES = (1 / 16, 16.0)  # [ and ] halve and double the time scale within these bounds
GAIN_STEP = 1.25  # + and - multiply or divide the consensus gain by this
GAIN_SCALES = (1 / 32, 32.0)
SPEED_TAP = 0.1  # share of max_speed one press of up or down adds
SPEED_RAMP = 1.0  # share of max_speed per second added while up or down is held
TURN_SHARE = 0.6  # share of max_turn_rate while left or right is held
PICK_SLACK = 6  # px beyond a robot's rim that still picks it with the mouse
MESSAGE_SECONDS = 2.5  # s a HUD message stays
GRAPH_REPORT_LIMIT = 400  # robots; above this the HUD skips the Laplacian spectrum (dense eigenvalues)

HUD_BACK = (229, 232, 237)
HUD_RULE = (200, 204, 210)
PAUSED = (214, 120, 0)
RUNNING = (44, 140, 64)
RECORDING = (210, 30, 45)
CHIP_TEXT = (255, 255, 255)

CONTROLS: tuple[tuple[str, str], ...] = (
    ("Up / Down", "raise / lower the selected robot's speed"),
    ("Left / Right", "turn the selected robot"),
    ("Enter", "hand the robot back to its controller"),
    ("Tab / Shift+Tab, 0-9", "select a robot (or click it)"),
    ("Mouse drag", "move a robot; the others react"),
    ("A / Delete", "add a robot at the mouse / remove the selected"),
    ("Space / .", "pause / one control step"),
    ("R", "reset to the world's initial state"),
    ("[ / ]", "halve / double the time scale"),
    ("+ / -", "raise / lower the consensus gain"),
    ("G / T / S", "graph edges / trails / safety filter"),
    ("P / V", "PNG screenshot / start-stop MP4 recording"),
    ("H", "this help"),
    ("Esc / Q", "quit"),
)

_UP, _DOWN, _LEFT, _RIGHT = pygame.K_UP, pygame.K_DOWN, pygame.K_LEFT, pygame.K_RIGHT
_DRIVE_KEYS = (_UP, _DOWN, _LEFT, _RIGHT)
_PLUS = (pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS)
_MINUS = (pygame.K_MINUS, pygame.K_KP_MINUS, pygame.K_UNDERSCORE)
_DIGITS = {getattr(pygame, f"K_{k}"): k for k in range(10)} | {getattr(pygame, f"K_KP{k}"): k for k in range(10)}


class NoDisplayError(RuntimeError):
    """No window can be opened (no display server and no dummy driver)."""

    def __init__(self) -> None:
        super().__init__(NO_DISPLAY)


def display_available(environ: Mapping[str, str] | None = None) -> bool:
    """False when a window certainly cannot open: on Linux, no DISPLAY or WAYLAND_DISPLAY and no SDL driver set."""
    environ = os.environ if environ is None else environ
    driver = environ.get("SDL_VIDEODRIVER", _DRIVER_BEFORE if environ is os.environ else None)
    if driver:
        return True
    if not sys.platform.startswith("linux"):
        return True  # macOS and Windows have a window system without these variables
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def _fit_window(width: int, height: int, limit: tuple[int, int] | None) -> tuple[int, int]:
    """The world's render size, shrunk to fit `limit` (90 % of the desktop), in multiples of 16 px (for MP4)."""
    if limit is not None and limit[0] > 0 and limit[1] > 0:
        shrink = min(1.0, 0.9 * limit[0] / width, 0.9 * limit[1] / height)
        width, height = int(width * shrink), int(height * shrink)
    return max(320, width // 16 * 16), max(240, height // 16 * 16)


def _free_path(directory: Path, stem: str, suffix: str) -> Path:
    """directory/stem-001.suffix, or the first number not taken."""
    for k in range(1, 10000):
        path = directory / f"{stem}-{k:03d}{suffix}"
        if not path.exists():
            return path
    raise RuntimeError(f"no free file name for {stem}*{suffix} in {directory}")


class Sandbox:
    """A live world in a window. `run(max_frames)` processes events and draws; `sim` is the live Simulation."""

    def __init__(self, world: World, *, size: tuple[int, int] | None = None, output_dir: str | Path = ".",
                 fps: int = FPS) -> None:
        if not display_available():
            raise NoDisplayError()
        try:
            pygame.display.init()
        except pygame.error as exc:
            raise NoDisplayError() from exc
        pygame.font.init()
        self.realtime = pygame.display.get_driver() not in ("dummy", "offscreen")
        self.world = world
        self.fps = int(fps)
        self.output_dir = Path(output_dir)
        if size is None:
            desktop = pygame.display.get_desktop_sizes()[0] if self.realtime else None
            size = _fit_window(world.render.width, world.render.height, desktop)
        width, height = int(size[0]), int(size[1])
        self.window = pygame.display.set_mode((width, height))
        pygame.display.set_caption(f"robotsim sandbox: {world.name}  (H for help)")
        self.width, self.height = width, height

        short = min(width, height)
        self._font = pygame.font.Font(None, max(14, round(0.034 * short)))
        self._bold = pygame.font.Font(None, max(14, round(0.034 * short)))
        self._bold.bold = True
        self._help_font = pygame.font.Font(None, max(14, round(0.036 * short)))
        self._pad = max(4, round(0.012 * short))
        line = self._font.get_linesize()
        self.hud_height = 2 * line + 3 * self._pad
        scene_height = height - self.hud_height
        # Trails and graph are built in so that T and G can switch them on even when the world has them off.
        always = dataclasses.replace(world, render=dataclasses.replace(
            world.render, trails=True, graph=True, trail_seconds=world.render.trail_seconds or 4.0))
        self.renderer = make_renderer(always, width, scene_height)
        self.renderer.trails = world.render.trails
        self.renderer.draw_graph = world.render.graph
        self._scene = self.window.subsurface((0, 0, width, scene_height))

        self.sim = Simulation(world, record=False)
        self.paused = False
        self.time_scale = 1.0
        self.gain_scale = 1.0
        self.safety_enabled = self.sim.safety_enabled
        self.show_help = False
        self.held: set[int] = set()  # keys down now (key.get_pressed ignores posted events)
        self.mouse = (width / 2, scene_height / 2)  # last known mouse position, px
        self.dragging: int | None = None
        self._drag_offset = np.zeros(2)
        self.selected: int | None = self._default_selection()
        self.driving = False  # the selected robot takes its command from the keys
        self.drive_speed = 0.0  # m/s
        self.drive_turn = 0.0  # rad/s
        self.lagging = False  # the simulation could not keep up with real time in the last frame
        self.frames = 0
        self.quitting = False
        self.closed = False
        self.recording: VideoWriter | None = None  # a VideoWriter while V is on
        self.recording_path: Path | None = None
        self._recorded_frames = 0
        self._record_due = 0.0  # frames owed to the recording (RECORD_FPS x wall time)
        self.last_screenshot: Path | None = None
        self._message = ""
        self._message_until = 0
        self._accumulator = 0.0  # s of sim time owed to the clock
        self._graph_seen: Topology | None = None  # the topology the HUD's graph words describe
        self._graph_next = 0
        self._graph_text = "graph on"
        self._clock = pygame.time.Clock()

    # ------------------------------------------------------------------ the loop

    def run(self, max_frames: int | None = None) -> int:
        """Process events, step and draw until Esc / Q / the window closes, or `max_frames` frames; returns frames run.

        The window stays open afterwards (call `run` again to continue, `close` to finish). Events posted
        before the call are processed by its first frame.
        """
        if self.closed:
            raise RuntimeError("the sandbox window is closed")
        done = 0
        self._clock.tick()  # time spent outside run() is not simulated
        while not self.quitting and (max_frames is None or done < max_frames):
            if self.frame():
                done += 1
        return done

    def frame(self) -> bool:
        """One frame: events, keyboard driving, simulation time, drawing, recording; False if it quit instead."""
        for event in pygame.event.get():
            self.handle(event)
            if self.quitting:
                return False
        if self.realtime:
            dt = min(self._clock.tick(self.fps) / 1000.0, MAX_FRAME_TIME)
        else:
            self._clock.tick(0)
            dt = 1.0 / self.fps
        self._drive(dt)
        if self.dragging is not None:
            self._drag_to(self.mouse)
        if not self.paused:
            self._advance(dt * self.time_scale)
        self.draw()
        pygame.display.flip()
        if self.recording is not None:
            self._record(dt)
        self.frames += 1
        return True

    def _record(self, dt: float) -> None:
        """Write the window to the MP4 at RECORD_FPS of wall time (so it plays back at the speed you saw)."""
        self._record_due += dt * RECORD_FPS
        due = int(self._record_due + 1e-9)
        self._record_due = max(0.0, self._record_due - due)
        copies = min(due, 2)  # a stalled frame is held, but not for long (the rest is dropped)
        if copies and self.recording is not None:
            frame = render.surface_to_array(self.window)
            for _ in range(copies):
                self.recording.write(frame)
            self._recorded_frames += copies

    def _advance(self, seconds: float) -> None:
        """Run the control steps that `seconds` of sim time hold (the remainder carries to the next frame)."""
        control_dt = self.world.sim.control_dt
        self._accumulator += seconds
        steps = int(self._accumulator / control_dt + 1e-9)
        self._accumulator -= steps * control_dt
        started = _time.perf_counter()
        budget = STEP_BUDGET / self.fps
        self.lagging = False
        for k in range(steps):
            self.sim.step()
            if self.realtime and _time.perf_counter() - started > budget and k + 1 < steps:
                self.lagging = True  # drop the rest: better slower than real time than a frozen window
                self._accumulator = 0.0
                break

    # ------------------------------------------------------------------ events

    def handle(self, event: pygame.event.Event) -> None:
        """React to one pygame event."""
        kind = event.type
        if kind == pygame.QUIT:
            self.quitting = True
        elif kind == pygame.KEYDOWN:
            self.held.add(event.key)
            self._key(event.key, getattr(event, "mod", 0))
        elif kind == pygame.KEYUP:
            self.held.discard(event.key)
        elif kind == pygame.WINDOWFOCUSLOST:
            self.held.clear()  # a key released in another window never sends KEYUP here
        elif kind == pygame.MOUSEMOTION:
            self.mouse = tuple(event.pos)
        elif kind == pygame.MOUSEBUTTONDOWN and getattr(event, "button", 1) == 1:
            self.mouse = tuple(event.pos)
            self._press(self.mouse)
        elif kind == pygame.MOUSEBUTTONUP and getattr(event, "button", 1) == 1:
            self.mouse = tuple(event.pos)
            self._release_drag()

    def _key(self, key: int, mod: int) -> None:
        sim = self.sim
        if key in (pygame.K_ESCAPE, pygame.K_q):
            self.quitting = True
        elif key in _DRIVE_KEYS:
            self._engage()
            if key in (_UP, _DOWN) and self.selected is not None:
                sign = 1.0 if key == _UP else -1.0
                self._set_speed(self.drive_speed + sign * SPEED_TAP * sim.max_speed[self.selected])
        elif key in (pygame.K_RETURN, pygame.K_KP_ENTER):
            if self.driving:
                self._disengage()
                self.say("back on its controller")
        elif key == pygame.K_TAB:
            if sim.count:
                step = -1 if mod & pygame.KMOD_SHIFT else 1
                start = self.selected if self.selected is not None else (0 if step > 0 else 1)
                self.select((start + step) % sim.count)
        elif key in _DIGITS:
            k = _DIGITS[key]
            if k < sim.count:
                self.select(k)
            else:
                self.say(f"no robot {k} (robots 0-{sim.count - 1})")
        elif key == pygame.K_SPACE:
            self.paused = not self.paused
        elif key == pygame.K_PERIOD or key == pygame.K_KP_PERIOD:
            self.paused = True
            self.sim.step()
        elif key == pygame.K_r:
            self.reset()
        elif key == pygame.K_LEFTBRACKET:
            self.time_scale = max(TIME_SCALES[0], self.time_scale / 2)
        elif key == pygame.K_RIGHTBRACKET:
            self.time_scale = min(TIME_SCALES[1], self.time_scale * 2)
        elif key in _PLUS:
            self.set_gain_scale(self.gain_scale * GAIN_STEP)
        elif key in _MINUS:
            self.set_gain_scale(self.gain_scale / GAIN_STEP)
        elif key == pygame.K_g:
            self.renderer.draw_graph = not self.renderer.draw_graph
        elif key == pygame.K_t:
            self.renderer.trails = not self.renderer.trails
            self.renderer.reset_trails()
        elif key == pygame.K_s:
            self.safety_enabled = not self.safety_enabled
            sim.live.set_safety(self.safety_enabled)
            self.say(f"safety filter {'on' if self.safety_enabled else 'OFF'}")
        elif key == pygame.K_a:
            self.add_robot_at(self.mouse)
        elif key in (pygame.K_DELETE, pygame.K_BACKSPACE):
            self.remove_selected()
        elif key == pygame.K_p:
            path = self.save_screenshot()
            self.say(f"saved {path}")
        elif key == pygame.K_v:
            self.toggle_recording()
        elif key in (pygame.K_h, pygame.K_QUESTION, pygame.K_F1) or (key == pygame.K_SLASH and mod & pygame.KMOD_SHIFT):
            self.show_help = not self.show_help

    # ------------------------------------------------------------------ actions

    def say(self, message: str) -> None:
        """Show a message in the HUD for a few seconds."""
        self._message = message
        self._message_until = self.frames + int(MESSAGE_SECONDS * self.fps)

    def select(self, index: int | None) -> None:
        """Make `index` the robot the keys drive; the one driven before goes back to its controller."""
        if index == self.selected:
            return
        self._disengage()
        self.selected = index

    def _default_selection(self) -> int | None:
        if self.sim.count == 0:
            return None
        return self.sim.leader if 0 <= self.sim.leader < self.sim.count else 0

    def _engage(self) -> None:
        """The first arrow key takes the selected robot over, at the speed its controller last commanded."""
        i = self.selected
        if i is None or self.driving:
            return
        self.driving = True
        self.drive_turn = 0.0
        self._set_speed(float(self.sim.speed_command[i]))

    def _disengage(self) -> None:
        if self.selected is not None:
            self.sim.overrides.pop(self.selected, None)
        self.driving = False
        self.drive_speed = 0.0
        self.drive_turn = 0.0

    def _set_speed(self, speed: float) -> None:
        limit = float(self.sim.max_speed[self.selected])
        self.drive_speed = float(np.clip(speed, -limit, limit))

    def _drive(self, dt: float) -> None:
        """Held arrow keys ramp the commanded speed and set the turn rate; the command goes to sim.overrides."""
        i = self.selected
        if not self.driving or i is None or i >= self.sim.count:
            return
        ramp = SPEED_RAMP * float(self.sim.max_speed[i]) * dt
        if _UP in self.held and _DOWN not in self.held:
            self._set_speed(self.drive_speed + ramp)
        elif _DOWN in self.held and _UP not in self.held:
            self._set_speed(self.drive_speed - ramp)
        turn = TURN_SHARE * float(self.sim.max_turn_rate[i])
        self.drive_turn = turn * ((_LEFT in self.held) - (_RIGHT in self.held))
        if i != self.dragging:
            self.sim.overrides[i] = (self.drive_speed, self.drive_turn)

    def set_gain_scale(self, scale: float) -> None:
        """Scale the world's consensus gain (HUD shows the gain in use)."""
        self.gain_scale = float(np.clip(scale, *GAIN_SCALES))
        self.sim.live.set_gain_scale(self.gain_scale)

    def reset(self) -> None:
        """The world's initial state again; the gain, time scale and toggles you set are kept."""
        self.dragging = None
        self.driving = False
        self.sim.reset()
        self.sim.live.set_gain_scale(self.gain_scale)
        self.sim.live.set_safety(self.safety_enabled)
        self.selected = self._default_selection()
        self.renderer.reset_trails()
        self._accumulator = 0.0
        self.say("reset")

    def world_at(self, pixel: tuple[float, float]) -> np.ndarray:
        """World point (m) under a window pixel."""
        return self.renderer.pixel_to_world(np.asarray(pixel, dtype=float))

    def _inside(self, point: np.ndarray, radius: float) -> np.ndarray:
        """`point` moved inside the arena by at least `radius` from its edges (when it has walls)."""
        arena = self.world.arena
        if not arena.walls:
            return point
        return np.clip(point, radius * 1.05, [arena.width - radius * 1.05, arena.height - radius * 1.05])

    def robot_at(self, pixel: tuple[float, float]) -> int | None:
        """The robot drawn under a window pixel (with a few px of slack), nearest first, or None."""
        sim = self.sim
        if sim.count == 0:
            return None
        centres = self.renderer.world_to_pixel(sim.poses[:, :2])
        distance = np.hypot(*(centres - np.asarray(pixel, dtype=float)).T)
        reach = sim.radius * self.renderer.scale + PICK_SLACK
        k = int(np.argmin(distance - reach))
        return k if distance[k] <= reach[k] else None

    def _press(self, pixel: tuple[float, float]) -> None:
        k = self.robot_at(pixel)
        if k is None:
            return
        self.select(k)
        self.dragging = k
        self._drag_offset = self.sim.poses[k, :2] - self.world_at(pixel)

    def _drag_to(self, pixel: tuple[float, float]) -> None:
        k = self.dragging
        if k is None or k >= self.sim.count:
            self.dragging = None
            return
        target = self._inside(self.world_at(pixel) + self._drag_offset, float(self.sim.radius[k]))
        self.sim.overrides[k] = (0.0, 0.0)  # held in the hand, not driving away
        self.sim.live.teleport(k, target)

    def _release_drag(self) -> None:
        k = self.dragging
        if k is None:
            return
        self._drag_to(self.mouse)
        self.dragging = None
        if not (self.driving and k == self.selected):
            self.sim.overrides.pop(k, None)

    def add_robot_at(self, pixel: tuple[float, float]) -> int:
        """Add a robot at a window pixel (inside the arena), facing the group's centre; returns its number."""
        sim = self.sim
        radius = float(np.median(sim.radius)) if sim.count else 0.1
        point = self._inside(self.world_at(pixel), radius)
        heading = 0.0
        if sim.count:
            to_centre = sim.poses[:, :2].mean(axis=0) - point
            if np.hypot(*to_centre) > 1e-9:
                heading = math.atan2(to_centre[1], to_centre[0])
        index = sim.live.add_robot(point, heading)
        self.say(f"added robot {index}: N = {sim.count}")
        return index

    def remove_selected(self) -> None:
        """Remove the selected robot (the last one stays)."""
        sim = self.sim
        i = self.selected
        if i is None:
            return
        if sim.count <= 1:
            self.say("the last robot stays")
            return
        self._disengage()
        if self.dragging is not None:
            self.dragging = None
        sim.live.remove_robot(i)
        self.selected = min(i, sim.count - 1)
        self.say(f"removed robot {i}: N = {sim.count}")

    def save_screenshot(self, path: str | Path | None = None) -> Path:
        """Save the window as a PNG (default: a numbered file in output_dir); returns its path."""
        path = Path(path) if path is not None else _free_path(self.output_dir, f"sandbox-{self.world.stem}", ".png")
        with replacing(path) as temporary:  # a hidden .png beside it, renamed when pygame has written it all
            pygame.image.save(self.window, str(temporary))
        self.last_screenshot = path
        return path

    def toggle_recording(self) -> Path | None:
        """Start an MP4 of the window, or finish the one running; returns the finished file's path."""
        from .video import VideoWriter

        if self.recording is None:
            self.recording_path = _free_path(self.output_dir, f"sandbox-{self.world.stem}", ".mp4")
            self.recording = VideoWriter(self.recording_path, self.width, self.height, RECORD_FPS,
                                         preset=RECORD_PRESET)
            self._recorded_frames = 0
            self._record_due = 0.5  # the frame V was pressed on is the first one
            self.say(f"recording {self.recording_path}")
            return None
        writer, self.recording = self.recording, None
        if writer.frames_written == 0:
            writer.abort()
            self.say("recording stopped (no frames)")
            return None
        writer.close()
        self.say(f"saved {self.recording_path}")
        return self.recording_path

    def close(self) -> None:
        """Finish a running recording and close the window."""
        if self.closed:
            return
        if self.recording is not None:
            self.toggle_recording()
        self.closed = True
        pygame.display.quit()

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ drawing

    def draw(self) -> pygame.Surface:
        """The scene (the video renderer), the HUD strip and, with H, the help overlay."""
        sim = self.sim
        scene = scene_of(sim.view)
        self.renderer.title = title_of(self.world.name, sim.safety_enabled)
        if self.renderer.draw_graph and scene["edges"] is None:
            scene["edges"] = sim.topology.undirected_pairs()
        selected = self.selected if self.selected is not None and self.selected < sim.count else None
        self.renderer.draw(sim.poses, sim.radius, selected=selected, surface=self._scene, **scene)
        self._draw_hud()
        if self.show_help:
            self._draw_help()
        return self.window

    def _text(self, text: str, color: Color, font: pygame.font.Font | None = None) -> pygame.Surface:
        return (font or self._font).render(text, True, color)

    def _chip(self, text: str, color: Color, x: int, y: int) -> int:
        """A filled rounded label at (x, y); returns the x after it."""
        img = self._text(text, CHIP_TEXT, self._bold)
        rect = pygame.Rect(x, y, img.get_width() + 2 * self._pad, self._font.get_linesize())
        pygame.draw.rect(self.window, color, rect, border_radius=rect.height // 3)
        self.window.blit(img, img.get_rect(center=rect.center))
        return rect.right + self._pad * 2

    def _row(self, items: Sequence[tuple[str, Color]], x: int, y: int) -> int:
        gap = 3 * self._pad
        for text, color in items:
            img = self._text(text, color)
            self.window.blit(img, (x, y + (self._font.get_linesize() - img.get_height()) // 2 + 1))
            x += img.get_width() + gap
        return x

    def _draw_hud(self) -> None:
        sim, pad, surf = self.sim, self._pad, self.window
        top = self.height - self.hud_height
        surf.fill(HUD_BACK, (0, top, self.width, self.hud_height))
        pygame.draw.line(surf, HUD_RULE, (0, top), (self.width, top))
        line = self._font.get_linesize()
        y1, y2 = top + pad, top + 2 * pad + line
        x = pad * 2

        # Row 1: run state, clock, knobs.
        x = self._chip("PAUSED" if self.paused else "RUNNING", PAUSED if self.paused else RUNNING, x, y1)
        scale = f"{self.time_scale:g}" if self.time_scale >= 1 else f"1/{round(1 / self.time_scale)}"
        knobs = [(f"time \u00d7{scale}" + ("  (behind real time)" if self.lagging else ""), render.TEXT),
                 (f"gain {sim.gain:.3g}" + (f" (\u00d7{self.gain_scale:.3g})" if self.gain_scale != 1 else ""),
                  render.TEXT),
                 (f"safety {'on' if sim.safety_enabled else 'OFF'}",
                  render.TEXT if sim.safety_enabled else RECORDING),
                 (self._graph_words(), render.TEXT_DIM),
                 (f"trails {'on' if self.renderer.trails else 'off'}", render.TEXT_DIM)]
        self._row(knobs, x, y1)
        hint = self._text("H  help", render.TEXT_DIM)
        surf.blit(hint, (self.width - hint.get_width() - 2 * pad, y1 + 1))

        # Row 2: the selected robot and its command; messages and recording on the right.
        x = pad * 2
        i = self.selected
        if i is not None and i < sim.count:
            r = line // 2 - 2
            colour = render.robot_color(int(sim.ids[i]))
            pygame.draw.circle(surf, colour, (x + r, y2 + line // 2), r)
            pygame.draw.circle(surf, render.SELECTED_RING, (x + r, y2 + line // 2), r + 2, 2)
            x += 2 * r + 2 * pad
            who = f"robot {i}" + (" (leader)" if sim.leader_mask[i] else "")
            if i == self.dragging:
                how = "held by the mouse"
            elif self.driving:
                how = f"keys: v {self.drive_speed:+.2f} m/s, turn {self.drive_turn:+.2f} rad/s"
            else:
                how = (f"controller: v {sim.speed_command[i]:+.2f} m/s, turn {sim.turn_command[i]:+.2f} rad/s"
                       "   (arrows take over)")
            x = self._row([(who, render.TEXT), (how, render.TEXT if self.driving else render.TEXT_DIM)], x, y2)
        else:
            x = self._row([("no robot selected (Tab)", render.TEXT_DIM)], x, y2)
        right = self.width - 2 * pad
        if self.recording is not None:
            seconds = self._recorded_frames / RECORD_FPS
            rec = self._text(f"REC {seconds:4.1f} s", RECORDING, self._bold)
            surf.blit(rec, (right - rec.get_width(), y2 + 1))
            pygame.draw.circle(surf, RECORDING, (right - rec.get_width() - pad - line // 4, y2 + line // 2),
                               line // 4)
            right -= rec.get_width() + 2 * pad + line // 2
        if self._message and self.frames < self._message_until:
            msg = self._text(self._message, render.TEXT_DIM)
            if right - msg.get_width() > x:
                surf.blit(msg, (right - msg.get_width(), y2 + 1))

    def _graph_words(self) -> str:
        """'graph λ2 0.38' (algebraic connectivity of the graph now), refreshed at most 4 times a second."""
        if not self.renderer.draw_graph:
            return "graph off"
        topology = self.sim.topology
        if topology is not self._graph_seen and self.frames >= self._graph_next:
            self._graph_seen = topology
            self._graph_next = self.frames + self.fps // 4
            if topology.count > GRAPH_REPORT_LIMIT:
                self._graph_text = "graph on"
            else:
                report = analyze(topology)
                lambda2 = report.algebraic_connectivity
                if not report.connected:
                    self._graph_text = "graph disconnected"
                elif not report.has_spanning_tree:
                    self._graph_text = "graph: no spanning tree"
                elif lambda2 is not None:
                    self._graph_text = f"graph \u03bb2 {lambda2:.3g}"
                else:
                    self._graph_text = "graph on"
        return self._graph_text

    def _draw_help(self) -> None:
        font = self._help_font
        line = font.get_linesize()
        keys = [font.render(k, True, (255, 255, 255)) for k, _ in CONTROLS]
        words = [font.render(w, True, (215, 220, 228)) for _, w in CONTROLS]
        title = font.render("Sandbox controls", True, render.SELECTED_RING)
        key_w = max(img.get_width() for img in keys)
        pad = 2 * self._pad
        w = key_w + 2 * pad + max(img.get_width() for img in words) + 2 * pad
        h = (len(CONTROLS) + 1) * line + 3 * pad
        scene_h = self.height - self.hud_height
        panel = pygame.Surface((w, h), pygame.SRCALPHA)
        pygame.draw.rect(panel, (24, 27, 33, 240), panel.get_rect(), border_radius=2 * self._pad)
        panel.blit(title, (pad, pad))
        for n, (key, word) in enumerate(zip(keys, words, strict=True)):
            y = pad * 2 + (n + 1) * line
            panel.blit(key, (pad, y))
            panel.blit(word, (pad + key_w + 2 * pad, y))
        self.window.blit(panel, ((self.width - w) // 2, max(0, (scene_h - h) // 2)))
