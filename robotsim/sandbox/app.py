"""The sandbox window: a world running live, driven and disturbed from keyboard and mouse.

It draws with the same renderer as the videos (through robotsim.scene) onto the upper part of the window and
adds the HUD strip below it (robotsim.sandbox.hud), so a screenshot or a recording (robotsim.sandbox.recording)
looks like the videos plus the controls. Keys do what robotsim.sandbox.keys says. Robots are known by their
number everywhere: the number drawn beside a robot is the one the strip names and the digit keys select.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time as _time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pygame

from ..render.sdl import display_present
from ..scene import make_renderer, mentions_safety, scene_of, title_of
from ..simulation import Simulation
from ..world import World
from .hand import Hand
from .hud import Hud
from .keys import DOWN, LEFT, RIGHT, UP, dispatch
from .recording import Recorder

__all__ = ["Sandbox", "NoDisplayError", "NO_DISPLAY", "display_available"]

NO_DISPLAY = "no display available; use `robotsim run` for video, or set SDL_VIDEODRIVER=dummy"

FPS = 60  # window frames per second (and, under the dummy driver, 1 / FPS s of wall time per frame)
MAX_FRAME_TIME = 0.1  # s; a longer stall (window dragged, debugger) is not made up for afterwards
STEP_BUDGET = 0.7  # share of a frame's wall time the simulation may use before it falls behind real time
TIME_SCALES = (1 / 16, 16.0)  # [ and ] halve and double the time scale within these bounds
GAIN_SCALES = (1 / 32, 32.0)
SPEED_TAP = 0.1  # share of max_speed one press of up or down adds
SPEED_RAMP = 1.0  # share of max_speed per second added while up or down is held
TURN_SHARE = 0.6  # share of max_turn_rate while left or right is held
MESSAGE_SECONDS = 2.5  # s a HUD message stays
DIGIT_SECONDS = 0.8  # s within which a second digit key makes a two-digit robot number


class NoDisplayError(RuntimeError):
    """No window can be opened (no display server and no dummy driver)."""

    def __init__(self) -> None:
        super().__init__(NO_DISPLAY)


def display_available(environ: Mapping[str, str] | None = None) -> bool:
    """False when a window certainly cannot open: on Linux, no DISPLAY or WAYLAND_DISPLAY and no SDL driver set."""
    environ = os.environ if environ is None else environ
    return bool(environ.get("SDL_VIDEODRIVER")) or display_present(environ)


def _fit_window(width: int, height: int, limit: tuple[int, int] | None) -> tuple[int, int]:
    """The world's render size, shrunk to fit `limit` (90 % of the desktop), in multiples of 16 px (for MP4)."""
    if limit is not None and limit[0] > 0 and limit[1] > 0:
        shrink = min(1.0, 0.9 * limit[0] / width, 0.9 * limit[1] / height)
        width, height = int(width * shrink), int(height * shrink)
    return max(320, width // 16 * 16), max(240, height // 16 * 16)


def caption_of(name: str, safety_enabled: bool) -> str:
    """The window's title: the world and the safety filter's state now (in the name's own words when it has
    them), and the help key."""
    title = title_of(name, safety_enabled)
    if not mentions_safety(name):
        title += f" \u2014 safety {'on' if safety_enabled else 'OFF'}"
    return f"robotsim sandbox: {title}  (H for help)"


class Sandbox:
    """A live world in a window. `run(max_frames)` processes events and draws; `sim` is the live Simulation.

    `selected` is the row (in `sim`'s arrays) of the robot the keys drive, or None; its number is
    `sim.ids[selected]`.
    """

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
        if size is None:
            desktop = pygame.display.get_desktop_sizes()[0] if self.realtime else None
            size = _fit_window(world.render.width, world.render.height, desktop)
        width, height = int(size[0]), int(size[1])
        self.window = pygame.display.set_mode((width, height))
        self.width, self.height = width, height
        self._caption = ""
        self.hud = Hud(width, height)
        scene_height = height - self.hud.height
        # Trails and graph are built in so that T and G can switch them on even when the world has them off.
        always = dataclasses.replace(world, render=dataclasses.replace(
            world.render, trails=True, graph=True, trail_seconds=world.render.trail_seconds or 4.0))
        self.renderer = make_renderer(always, width, scene_height)
        self.renderer.trails = world.render.trails
        self.renderer.draw_graph = world.render.graph
        self._scene = self.window.subsurface((0, 0, width, scene_height))
        self.recorder = Recorder(self.window, Path(output_dir), f"sandbox-{world.stem}")

        self.sim = Simulation(world, record=False)
        self.paused = False
        self.time_scale: float = 1.0
        self.gain_scale: float = 1.0
        self.safety_enabled = self.sim.safety_enabled
        self.show_help = False
        self.held: set[int] = set()  # keys down now (key.get_pressed ignores posted events)
        self.mouse: tuple[float, float] = (width / 2, scene_height / 2)  # last known mouse position, px
        self.hand = Hand(self.sim, self.renderer, world.arena)  # the mouse's grip on a robot
        self.selected: int | None = self._default_selection()
        self.driving = False  # the selected robot takes its command from the keys
        self.drive_speed = 0.0  # m/s
        self.drive_turn = 0.0  # rad/s
        self.lagging = False  # the simulation could not keep up with real time in the last frame
        self.frames = 0
        self.quitting = False
        self.closed = False
        self._message = ""
        self._message_until = 0
        self._typed, self._typed_at = "", -1_000_000  # digits typed so far, and the frame of the last one
        self._accumulator = 0.0  # s of sim time owed to the clock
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
        self.hand.follow(self.mouse)
        if not self.paused:
            self._advance(dt * self.time_scale)
        self.draw()
        pygame.display.flip()
        self.recorder.capture(dt)
        self.frames += 1
        return True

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

    def handle(self, event: pygame.event.Event) -> None:
        """React to one pygame event (keys through the key table, robotsim.sandbox.keys)."""
        kind = event.type
        if kind == pygame.QUIT:
            self.quitting = True
        elif kind == pygame.KEYDOWN:
            self.held.add(event.key)
            dispatch(self, event.key, getattr(event, "mod", 0))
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

    # ------------------------------------------------------------------ messages and knobs

    def say(self, message: str) -> None:
        """Show a message in the HUD for a few seconds."""
        self._message = message
        self._message_until = self.frames + int(MESSAGE_SECONDS * self.fps)

    @property
    def message(self) -> str:
        """The HUD's message now ('' once it has been shown long enough)."""
        return self._message if self.frames < self._message_until else ""

    def set_time_scale(self, scale: float) -> None:
        """Sim seconds per wall second, within TIME_SCALES."""
        self.time_scale = float(np.clip(scale, *TIME_SCALES))

    def set_gain_scale(self, scale: float) -> None:
        """Scale the world's consensus gain (HUD shows the gain in use)."""
        self.gain_scale = float(np.clip(scale, *GAIN_SCALES))
        self.sim.set_gain_scale(self.gain_scale)

    def toggle_edges(self) -> None:
        """Show or hide the graph's edges (the robots sense each other either way)."""
        self.renderer.draw_graph = not self.renderer.draw_graph
        self.say("edges shown" if self.renderer.draw_graph else "edges hidden (sensing goes on)")

    def toggle_cones(self) -> None:
        """Show or hide each robot's camera cone (its field of view out to its range)."""
        self.renderer.cones = not self.renderer.cones
        self.say("camera cones shown" if self.renderer.cones else "camera cones hidden")

    def toggle_occluded(self) -> None:
        """Show or hide the lines of sight a body blocked (dashed), beside the edges the cameras measured."""
        self.renderer.occluded = not self.renderer.occluded
        self.say("blocked lines of sight shown (dashed)" if self.renderer.occluded
                 else "blocked lines of sight hidden")

    def toggle_trails(self) -> None:
        """Show or hide the trails (starting afresh either way)."""
        self.renderer.trails = not self.renderer.trails
        self.renderer.reset_trails()

    def toggle_safety(self) -> None:
        """Switch the safety filter (and a law's estimator that goes with it) on or off."""
        self.safety_enabled = not self.safety_enabled
        self.sim.set_safety(self.safety_enabled)
        self.say(f"safety filter {'on' if self.safety_enabled else 'OFF'}")

    def step_once(self) -> None:
        """Pause, then advance one control step."""
        self.paused = True
        self.sim.step()

    def reset(self) -> None:
        """The world's initial state again; the gain, time scale and toggles you set are kept."""
        self.hand.row = None
        self.driving = False
        self.sim.reset()
        self.sim.set_gain_scale(self.gain_scale)
        self.sim.set_safety(self.safety_enabled)
        self.selected = self._default_selection()
        self.renderer.reset_trails()
        self._accumulator = 0.0
        self.say("reset")

    # ------------------------------------------------------------------ selecting and driving

    def select(self, index: int | None) -> None:
        """Make row `index` the robot the keys drive; the one driven before goes back to its controller."""
        if index == self.selected:
            return
        self.hand_back(quiet=True)
        self.selected = index

    def select_next(self, step: int = 1) -> None:
        """Tab (step 1) / Shift+Tab (step -1): the next robot in creation order."""
        if self.sim.count:
            start = self.selected if self.selected is not None else (0 if step > 0 else 1)
            self.select((start + step) % self.sim.count)

    def row_of(self, number: int) -> int | None:
        """The row of the robot numbered `number` (the number drawn beside it), or None if there is none."""
        rows = np.flatnonzero(self.sim.ids == number)
        return int(rows[0]) if len(rows) else None

    def select_number(self, number: int) -> None:
        """Select the robot whose drawn number is `number`; a digit typed within DIGIT_SECONDS of the last one
        extends it (1 then 2 selects robot 12, when there is one)."""
        typed = f"{self._typed}{number}" if self.frames - self._typed_at <= DIGIT_SECONDS * self.fps else ""
        self._typed_at = self.frames
        if typed and self.row_of(int(typed)) is not None:
            self._typed = typed
            self.select(self.row_of(int(typed)))
            return
        self._typed = str(number)
        row = self.row_of(number)
        if row is None:
            numbers = ", ".join(str(int(i)) for i in self.sim.ids[:12])
            more = ", ..." if self.sim.count > 12 else ""
            self.say(f"no robot {number} (robots {numbers}{more})")
        else:
            self.select(row)

    def _default_selection(self) -> int | None:
        if self.sim.count == 0:
            return None
        return self.sim.leader if 0 <= self.sim.leader < self.sim.count else 0

    def take_over(self) -> None:
        """The first arrow key takes the selected robot over, at the speed its controller last commanded."""
        i = self.selected
        if i is None or self.driving:
            return
        self.driving = True
        self.drive_turn = 0.0
        self._set_speed(float(self.sim.speed_command[i]))

    def tap_speed(self, sign: float) -> None:
        """One press of Up (sign 1) or Down (-1): SPEED_TAP of max_speed more or less."""
        if self.selected is not None:
            self._set_speed(self.drive_speed + sign * SPEED_TAP * float(self.sim.max_speed[self.selected]))

    def hand_back(self, quiet: bool = False) -> None:
        """The selected robot takes its command from its controller again."""
        was = self.driving
        if self.selected is not None:
            self.sim.overrides.pop(self.selected, None)
        self.driving = False
        self.drive_speed = 0.0
        self.drive_turn = 0.0
        if was and not quiet:
            self.say("back on its controller")

    def _set_speed(self, speed: float) -> None:
        limit = float(self.sim.max_speed[self.selected])
        self.drive_speed = float(np.clip(speed, -limit, limit))

    def _drive(self, dt: float) -> None:
        """Held arrow keys ramp the commanded speed and set the turn rate; the command goes to sim.overrides."""
        i = self.selected
        if not self.driving or i is None or i >= self.sim.count:
            return
        ramp = SPEED_RAMP * float(self.sim.max_speed[i]) * dt
        if UP in self.held and DOWN not in self.held:
            self._set_speed(self.drive_speed + ramp)
        elif DOWN in self.held and UP not in self.held:
            self._set_speed(self.drive_speed - ramp)
        turn = TURN_SHARE * float(self.sim.max_turn_rate[i])
        self.drive_turn = turn * ((LEFT in self.held) - (RIGHT in self.held))
        if i != self.dragging:
            self.sim.overrides[i] = (self.drive_speed, self.drive_turn)

    # ------------------------------------------------------------------ the mouse

    @property
    def dragging(self) -> int | None:
        """The row of the robot in the hand (the mouse holds it), or None."""
        return self.hand.row

    def world_at(self, pixel: tuple[float, float]) -> np.ndarray:
        """World point (m) under a window pixel."""
        return self.hand.world_at(pixel)

    def robot_at(self, pixel: tuple[float, float]) -> int | None:
        """The row of the robot drawn under a window pixel (with a few px of slack), nearest first, or None."""
        return self.hand.robot_at(pixel)

    def _press(self, pixel: tuple[float, float]) -> None:
        k = self.hand.grab(pixel)
        if k is not None:
            self.select(k)

    def _release_drag(self) -> None:
        k = self.hand.let_go(self.mouse)
        if k is not None and not (self.driving and k == self.selected):
            self.sim.overrides.pop(k, None)

    def add_robot_at(self, pixel: tuple[float, float]) -> int:
        """Add a robot at a window pixel (inside the arena), facing the group's centre; returns its row."""
        sim = self.sim
        radius = float(np.median(sim.radius)) if sim.count else 0.1
        point = self.hand.inside(self.world_at(pixel), radius)
        heading = 0.0
        if sim.count:
            to_centre = sim.poses[:, :2].mean(axis=0) - point
            if np.hypot(*to_centre) > 1e-9:
                heading = math.atan2(to_centre[1], to_centre[0])
        index = sim.add_robot(point, heading)
        self.say(f"added robot {int(sim.ids[index])}: N = {sim.count}")
        return index

    def remove_selected(self) -> None:
        """Remove the selected robot (the last one stays); the others keep their numbers."""
        sim = self.sim
        i = self.selected
        if i is None:
            return
        if sim.count <= 1:
            self.say("the last robot stays")
            return
        number = int(sim.ids[i])
        self.hand_back(quiet=True)
        self.hand.row = None
        sim.remove_robot(i)
        self.selected = min(i, sim.count - 1)
        self.say(f"removed robot {number}: N = {sim.count}")

    # ------------------------------------------------------------------ outputs and drawing

    @property
    def last_screenshot(self) -> Path | None:
        """The last PNG saved."""
        return self.recorder.last_screenshot

    def save_screenshot(self, path: str | Path | None = None) -> Path:
        """Save the window as a PNG (default: a numbered file in the output folder); returns its path."""
        return self.recorder.screenshot(path)

    def toggle_recording(self) -> Path | None:
        """Start an MP4 of the window, or finish the one running; returns the finished file's path."""
        if self.recorder.writer is None:
            self.say(f"recording {self.recorder.start()}")
            return None
        path = self.recorder.stop()
        self.say("recording stopped (no frames)" if path is None else f"saved {path}")
        return path

    def close(self) -> None:
        """Finish a running recording and close the window."""
        if self.closed:
            return
        if self.recorder.writer is not None:
            self.toggle_recording()
        self.closed = True
        pygame.display.quit()

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def draw(self) -> pygame.Surface:
        """The scene (the video renderer), the HUD strip and, with H, the help overlay; the window's title
        follows the safety filter."""
        sim = self.sim
        caption = caption_of(self.world.name, sim.safety_enabled)
        if caption != self._caption:
            pygame.display.set_caption(caption)
            self._caption = caption
        scene = scene_of(sim.view)
        selected = self.selected if self.selected is not None and self.selected < sim.count else None
        held = () if self.dragging is None or self.dragging >= sim.count else (int(sim.ids[self.dragging]),)
        edges = scene.edges
        if self.renderer.draw_graph and edges is None:
            edges = sim.topology.undirected_pairs()
        self.renderer.draw(dataclasses.replace(scene, selected=selected, edges=edges, trail_breaks=held),
                           self._scene)
        self.hud.draw(self.window, self)
        if self.show_help:
            self.hud.draw_help(self.window)
        return self.window
