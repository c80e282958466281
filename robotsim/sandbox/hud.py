"""The sandbox's HUD strip under the scene (run state, knobs, the selected robot) and its help overlay."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import pygame

from ..graph import analyze
from ..palette import Color, robot_color
from ..render.style import SELECTED_RING, TEXT, TEXT_DIM
from ..sensed_graph import has_spanning_tree
from .keys import CONTROLS

if TYPE_CHECKING:
    from ..graph import Topology
    from .controls import Controls

__all__ = ["Hud", "signed", "GRAPH_REPORT_LIMIT"]

GRAPH_REPORT_LIMIT = 400  # robots; above this the HUD skips the Laplacian spectrum (dense eigenvalues)
HUD_BACK = (229, 232, 237)
HUD_RULE = (200, 204, 210)
PAUSED = (214, 120, 0)
RUNNING = (44, 140, 64)
RECORDING = (210, 30, 45)
CHIP_TEXT = (255, 255, 255)


def signed(value: float, digits: int = 2) -> str:
    """`value` with its sign and `digits` decimals, never "-0.00" (a value that rounds to zero is "+0.00")."""
    rounded = round(float(value), digits) + 0.0  # adding 0.0 turns -0.0 into 0.0
    return f"{rounded:+.{digits}f}"


class Hud:
    """Draws the two-line strip at the bottom of the window and, on request, the help panel."""

    def __init__(self, width: int, height: int) -> None:
        short = min(width, height)
        self.font = pygame.font.Font(None, max(14, round(0.034 * short)))
        self.bold = pygame.font.Font(None, max(14, round(0.034 * short)))
        self.bold.bold = True
        self.help_font = pygame.font.Font(None, max(14, round(0.036 * short)))
        self.pad = max(4, round(0.012 * short))
        self.height = 2 * self.font.get_linesize() + 3 * self.pad
        self._graph_seen: Topology | None = None  # the topology the graph words describe
        self._graph_next = 0
        self._graph_text = "graph on"

    # ------------------------------------------------------------------ words

    def graph_words(self, sandbox: Controls) -> str:
        """'graph λ2 0.38' (algebraic connectivity of the graph now), refreshed at most 4 times a second;
        'edges hidden' while G hides the edges (the robots still sense each other); with cameras, what the
        last step measured ('seen: 12 edges, a spanning tree')."""
        if not sandbox.renderer.draw_graph:
            return "edges hidden"
        if sandbox.sim.world.has_camera:
            return self._seen_words(sandbox)
        topology = sandbox.sim.topology
        if topology is not self._graph_seen and sandbox.frames >= self._graph_next:
            self._graph_seen = topology
            self._graph_next = sandbox.frames + sandbox.fps // 4
            self._graph_text = "graph on"
            if topology.count <= GRAPH_REPORT_LIMIT:
                report = analyze(topology)
                if not report.connected:
                    self._graph_text = "graph disconnected"
                elif not report.has_spanning_tree:
                    self._graph_text = "graph: no spanning tree"
                elif report.algebraic_connectivity is not None:
                    self._graph_text = f"graph \u03bb2 {report.algebraic_connectivity:.3g}"
        return self._graph_text

    def _seen_words(self, sandbox: Controls) -> str:
        """With cameras: whether the graph measured in the last step has a directed spanning tree (some robot's
        information reaches every robot), refreshed at most 4 times a second."""
        if sandbox.frames >= self._graph_next:
            self._graph_next = sandbox.frames + sandbox.fps // 4
            view = sandbox.sim.view
            if not view.steps:
                self._graph_text = "seen: not yet"
            else:
                sight = view.sight
                tree = has_spanning_tree(view.count, sight.receiver, sight.sender)
                self._graph_text = f"seen: {sight.edge_count} edges, {'a' if tree else 'no'} spanning tree"
        return self._graph_text

    def robot_words(self, sandbox: Controls) -> tuple[str, str] | None:
        """(who, how) for the selected robot: its number and what drives it; None when none is selected."""
        sim, i = sandbox.sim, sandbox.selected
        if i is None or i >= sim.count:
            return None
        who = f"robot {int(sim.ids[i])}" + (" (leader)" if sim.leader_mask[i] else "")
        if i == sandbox.dragging:
            how = "held by the mouse"
        elif sandbox.driving:
            how = f"keys: v {signed(sandbox.drive_speed)} m/s, turn {signed(sandbox.drive_turn)} rad/s"
        else:
            how = (f"controller: v {signed(sim.speed_command[i])} m/s, turn {signed(sim.turn_command[i])} rad/s"
                   "   (arrows take over)")
        return who, how

    # ------------------------------------------------------------------ drawing

    def _text(self, text: str, color: Color, font: pygame.font.Font | None = None) -> pygame.Surface:
        return (font or self.font).render(text, True, color)

    def _chip(self, surf: pygame.Surface, text: str, color: Color, x: int, y: int) -> int:
        """A filled rounded label at (x, y); returns the x after it."""
        img = self._text(text, CHIP_TEXT, self.bold)
        rect = pygame.Rect(x, y, img.get_width() + 2 * self.pad, self.font.get_linesize())
        pygame.draw.rect(surf, color, rect, border_radius=rect.height // 3)
        surf.blit(img, img.get_rect(center=rect.center))
        return rect.right + self.pad * 2

    def _row(self, surf: pygame.Surface, items: Sequence[tuple[str, Color]], x: int, y: int) -> int:
        gap = 3 * self.pad
        for text, color in items:
            img = self._text(text, color)
            surf.blit(img, (x, y + (self.font.get_linesize() - img.get_height()) // 2 + 1))
            x += img.get_width() + gap
        return x

    def draw(self, surf: pygame.Surface, sandbox: Controls) -> None:
        """The strip: row 1 run state, clock and knobs; row 2 the selected robot, messages and REC."""
        sim, pad = sandbox.sim, self.pad
        width, height = surf.get_size()
        top = height - self.height
        surf.fill(HUD_BACK, (0, top, width, self.height))
        pygame.draw.line(surf, HUD_RULE, (0, top), (width, top))
        line = self.font.get_linesize()
        y1, y2 = top + pad, top + 2 * pad + line
        x = self._chip(surf, "PAUSED" if sandbox.paused else "RUNNING", PAUSED if sandbox.paused else RUNNING,
                       pad * 2, y1)
        scale = sandbox.time_scale
        scale_text = f"{scale:g}" if scale >= 1 else f"1/{round(1 / scale)}"
        gain = f"gain {sim.gain:.3g}" + (f" (\u00d7{sandbox.gain_scale:.3g})" if sandbox.gain_scale != 1 else "")
        knobs = [(f"time \u00d7{scale_text}" + ("  (behind real time)" if sandbox.lagging else ""), TEXT),
                 (gain, TEXT),
                 (f"safety {'on' if sim.safety_enabled else 'OFF'}", TEXT if sim.safety_enabled else RECORDING),
                 (self.graph_words(sandbox), TEXT_DIM),
                 (f"trails {'on' if sandbox.renderer.trails else 'off'}", TEXT_DIM)]
        self._row(surf, knobs, x, y1)
        hint = self._text("H  help", TEXT_DIM)
        surf.blit(hint, (width - hint.get_width() - 2 * pad, y1 + 1))

        x = pad * 2
        words = self.robot_words(sandbox)
        if words is not None:
            i = sandbox.selected
            assert i is not None
            r = line // 2 - 2
            pygame.draw.circle(surf, robot_color(int(sim.ids[i])), (x + r, y2 + line // 2), r)
            pygame.draw.circle(surf, SELECTED_RING, (x + r, y2 + line // 2), r + 2, 2)
            x += 2 * r + 2 * pad
            x = self._row(surf, [(words[0], TEXT), (words[1], TEXT if sandbox.driving else TEXT_DIM)], x, y2)
        else:
            x = self._row(surf, [("no robot selected (Tab)", TEXT_DIM)], x, y2)
        right = width - 2 * pad
        seconds = sandbox.recorder.seconds
        if seconds is not None:
            rec = self._text(f"REC {seconds:4.1f} s", RECORDING, self.bold)
            surf.blit(rec, (right - rec.get_width(), y2 + 1))
            pygame.draw.circle(surf, RECORDING, (right - rec.get_width() - pad - line // 4, y2 + line // 2),
                               line // 4)
            right -= rec.get_width() + 2 * pad + line // 2
        message = sandbox.message
        if message:
            msg = self._text(message, TEXT_DIM)
            if right - msg.get_width() > x:
                surf.blit(msg, (right - msg.get_width(), y2 + 1))

    def draw_help(self, surf: pygame.Surface) -> None:
        """The key table's help as a dark panel centred on the scene."""
        font = self.help_font
        line = font.get_linesize()
        keys = [font.render(k, True, (255, 255, 255)) for k, _ in CONTROLS]
        words = [font.render(w, True, (215, 220, 228)) for _, w in CONTROLS]
        title = font.render("Sandbox controls", True, SELECTED_RING)
        key_w = max(img.get_width() for img in keys)
        pad = 2 * self.pad
        w = key_w + 2 * pad + max(img.get_width() for img in words) + 2 * pad
        h = (len(CONTROLS) + 1) * line + 3 * pad
        width, height = surf.get_size()
        scene_h = height - self.height
        panel = pygame.Surface((w, h), pygame.SRCALPHA)
        pygame.draw.rect(panel, (24, 27, 33, 240), panel.get_rect(), border_radius=2 * self.pad)
        panel.blit(title, (pad, pad))
        for n, (key, word) in enumerate(zip(keys, words, strict=True)):
            y = pad * 2 + (n + 1) * line
            panel.blit(key, (pad, y))
            panel.blit(word, (pad + key_w + 2 * pad, y))
        surf.blit(panel, ((width - w) // 2, max(0, (scene_h - h) // 2)))
