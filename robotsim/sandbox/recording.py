"""The sandbox's outputs: PNG screenshots and MP4 recordings of the window, paced by wall time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pygame

from ..fileio import replacing
from ..render.primitives import surface_to_array

if TYPE_CHECKING:
    from ..video import VideoWriter

__all__ = ["Recorder", "free_path", "RECORD_FPS", "RECORD_PRESET"]

RECORD_FPS = 30  # frames per second of V recordings, paced by wall time
RECORD_PRESET = "ultrafast"  # x264: ~12 ms per 1280x720 frame against ~21 for veryfast (2 cores, Xvfb), bigger file


def free_path(directory: Path, stem: str, suffix: str) -> Path:
    """directory/stem-001.suffix, or the first number not taken."""
    for k in range(1, 10000):
        path = directory / f"{stem}-{k:03d}{suffix}"
        if not path.exists():
            return path
    raise RuntimeError(f"no free file name for {stem}*{suffix} in {directory}")


class Recorder:
    """Screenshots and one recording at a time of a window, numbered files `stem-001.png` / `.mp4` in a folder."""

    def __init__(self, window: pygame.Surface, directory: Path, stem: str) -> None:
        self.window = window
        self.directory = Path(directory)
        self.stem = stem
        self.writer: VideoWriter | None = None  # a VideoWriter while recording
        self.path: Path | None = None  # the recording's file (running or last finished)
        self.frames = 0
        self._due = 0.0  # frames owed to the recording (RECORD_FPS x wall time)
        self.last_screenshot: Path | None = None

    @property
    def seconds(self) -> float | None:
        """Seconds recorded so far, or None when not recording."""
        return None if self.writer is None else self.frames / RECORD_FPS

    def screenshot(self, path: str | Path | None = None) -> Path:
        """Save the window as a PNG (default: the next numbered file); returns its path."""
        path = Path(path) if path is not None else free_path(self.directory, self.stem, ".png")
        with replacing(path) as temporary:  # a hidden .png beside it, renamed when pygame has written it all
            pygame.image.save(self.window, str(temporary))
        self.last_screenshot = path
        return path

    def start(self) -> Path:
        """Start recording to the next numbered MP4; returns its path."""
        from ..video import VideoWriter

        width, height = self.window.get_size()
        self.path = free_path(self.directory, self.stem, ".mp4")
        self.writer = VideoWriter(self.path, width, height, RECORD_FPS, preset=RECORD_PRESET)
        self.frames = 0
        self._due = 0.5  # the frame recording started on is the first one
        return self.path

    def stop(self) -> Path | None:
        """Finish the recording; its path, or None when it had no frames (then no file is left)."""
        writer, self.writer = self.writer, None
        if writer is None:
            return None
        if writer.frames_written == 0:
            writer.abort()
            return None
        writer.close()
        return self.path

    def capture(self, dt: float) -> None:
        """After a frame of `dt` s wall time: write the window RECORD_FPS x dt times (plays back at the speed
        you saw); a stalled frame is held for at most two frames, the rest dropped."""
        if self.writer is None:
            return
        self._due += dt * RECORD_FPS
        due = int(self._due + 1e-9)
        self._due = max(0.0, self._due - due)
        copies = min(due, 2)
        if copies:
            frame = surface_to_array(self.window)
            for _ in range(copies):
                self.writer.write(frame)
            self.frames += copies
