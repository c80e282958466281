"""The sandbox's key table: the one source of what each key does and of the help the H key shows.

Each row of `KEY_TABLE` is a line of help (keys, words) and the bindings behind it (key codes -> action);
`dispatch` looks keys up in it and `CONTROLS` is its help text, so a key cannot do something the help does
not say. Actions call the sandbox's public methods, as `robotsim.sandbox.controls.Controls` declares them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pygame

if TYPE_CHECKING:
    from .controls import Controls

__all__ = ["KEY_TABLE", "CONTROLS", "DRIVE_KEYS", "Row", "dispatch"]

Action = Callable[["Controls", int, int], object]  # (sandbox, key, modifiers); what it returns is dropped

UP, DOWN, LEFT, RIGHT = pygame.K_UP, pygame.K_DOWN, pygame.K_LEFT, pygame.K_RIGHT
DRIVE_KEYS = (UP, DOWN, LEFT, RIGHT)  # held: the sandbox keeps its own set of held keys
DIGITS = {getattr(pygame, f"K_{k}"): k for k in range(10)} | {getattr(pygame, f"K_KP{k}"): k for k in range(10)}


@dataclass(frozen=True)
class Row:
    """One line of help and the keys behind it: `bindings` are (key codes, action) pairs."""

    keys: str
    words: str
    bindings: tuple[tuple[tuple[int, ...], Action], ...]


def _speed(sandbox: Controls, key: int, _mod: int) -> None:
    sandbox.take_over()
    if key in (UP, DOWN):
        sandbox.tap_speed(1.0 if key == UP else -1.0)


def _tab(sandbox: Controls, _key: int, mod: int) -> None:
    sandbox.select_next(-1 if mod & pygame.KMOD_SHIFT else 1)


def _help(sandbox: Controls, key: int, mod: int) -> None:
    if key != pygame.K_SLASH or mod & pygame.KMOD_SHIFT:  # "?" is Shift + / on most keyboards
        sandbox.show_help = not sandbox.show_help


def _pause(sandbox: Controls, _key: int, _mod: int) -> None:
    sandbox.paused = not sandbox.paused


def _quit(sandbox: Controls, _key: int, _mod: int) -> None:
    sandbox.quitting = True


GAIN_STEP = 1.25  # + and - multiply or divide the consensus gain by this

KEY_TABLE: tuple[Row, ...] = (
    Row("Up / Down", "raise / lower the selected robot's speed", (((UP, DOWN), _speed),)),
    Row("Left / Right", "turn the selected robot", (((LEFT, RIGHT), lambda s, _k, _m: s.take_over()),)),
    Row("Enter", "hand the robot back to its controller",
        (((pygame.K_RETURN, pygame.K_KP_ENTER), lambda s, _k, _m: s.hand_back()),)),
    Row("Tab / Shift+Tab, 0-9", "select a robot by its number (two digits for 10-99) or click it",
        (((pygame.K_TAB,), _tab), (tuple(DIGITS), lambda s, k, _m: s.select_number(DIGITS[k])))),
    Row("Mouse drag", "move a robot; the others react", ()),
    Row("A / Delete", "add a robot at the mouse / remove the selected",
        (((pygame.K_a,), lambda s, _k, _m: s.add_robot_at(s.mouse)),
         ((pygame.K_DELETE, pygame.K_BACKSPACE), lambda s, _k, _m: s.remove_selected()))),
    Row("Space / .", "pause / one control step",
        (((pygame.K_SPACE,), _pause), ((pygame.K_PERIOD, pygame.K_KP_PERIOD), lambda s, _k, _m: s.step_once()))),
    Row("R", "reset to the world's initial state", (((pygame.K_r,), lambda s, _k, _m: s.reset()),)),
    Row("[ / ]", "halve / double the time scale",
        (((pygame.K_LEFTBRACKET,), lambda s, _k, _m: s.set_time_scale(s.time_scale / 2)),
         ((pygame.K_RIGHTBRACKET,), lambda s, _k, _m: s.set_time_scale(s.time_scale * 2)))),
    Row("+ / -", "raise / lower the consensus gain",
        (((pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS),
          lambda s, _k, _m: s.set_gain_scale(s.gain_scale * GAIN_STEP)),
         ((pygame.K_MINUS, pygame.K_KP_MINUS, pygame.K_UNDERSCORE),
          lambda s, _k, _m: s.set_gain_scale(s.gain_scale / GAIN_STEP)))),
    Row("G / T / S", "show or hide graph edges / trails; safety filter on or off",
        (((pygame.K_g,), lambda s, _k, _m: s.toggle_edges()), ((pygame.K_t,), lambda s, _k, _m: s.toggle_trails()),
         ((pygame.K_s,), lambda s, _k, _m: s.toggle_safety()))),
    Row("C / O", "show or hide camera cones / blocked lines of sight (dashed)",
        (((pygame.K_c,), lambda s, _k, _m: s.toggle_cones()), ((pygame.K_o,), lambda s, _k, _m: s.toggle_occluded()))),
    Row("P / V", "PNG screenshot / start-stop MP4 recording",
        (((pygame.K_p,), lambda s, _k, _m: s.say(f"saved {s.save_screenshot()}")),
         ((pygame.K_v,), lambda s, _k, _m: s.toggle_recording()))),
    Row("H", "this help", (((pygame.K_h, pygame.K_QUESTION, pygame.K_F1, pygame.K_SLASH), _help),)),
    Row("Esc / Q", "quit", (((pygame.K_ESCAPE, pygame.K_q), _quit),)),
)

CONTROLS: tuple[tuple[str, str], ...] = tuple((row.keys, row.words) for row in KEY_TABLE)

_ACTIONS: dict[int, Action] = {code: action for row in KEY_TABLE for codes, action in row.bindings
                               for code in codes}


def dispatch(sandbox: Controls, key: int, mod: int = 0) -> bool:
    """Run the action bound to `key`; False when the key is not in the table."""
    action = _ACTIONS.get(key)
    if action is None:
        return False
    action(sandbox, key, mod)
    return True
