"""Streaming H.264 MP4 writer over imageio-ffmpeg: frames are piped to one ffmpeg process, never to image files.

The video is written under a hidden temporary name in the destination directory (robotsim.fileio.PendingFile) and
renamed into place only when encoding finished cleanly, so an interrupted or failed run never leaves a truncated
file under the final name, nor the temporary.
"""

from __future__ import annotations

import contextlib
import os
import queue
import subprocess
import threading
from pathlib import Path
from types import TracebackType
from typing import Any

import imageio_ffmpeg
import numpy as np

from .errors import OutputError
from .fileio import PendingFile

__all__ = ["VideoWriter", "even_size", "probe", "read_frame", "MACRO_BLOCK"]

MACRO_BLOCK = 16  # px; H.264 codes 16 x 16 macroblocks, and imageio-ffmpeg rescales other sizes
_QUEUE_FRAMES = 4  # frames buffered between the drawing thread and the ffmpeg pipe
_STOP = object()
_POLL_SECONDS = 0.1  # s; how often an idle writer thread looks whether the writer was aborted
_ABORT_JOIN_SECONDS = 5.0  # s; abort() waits this long for the writer thread (a daemon) to finish


def even_size(width: int, height: int) -> tuple[int, int]:
    """Nearest multiples of 16 px (at least 16) to width x height, so frames reach the encoder unscaled."""
    def snap(v: int) -> int:
        return max(MACRO_BLOCK, int((int(v) + MACRO_BLOCK // 2) // MACRO_BLOCK) * MACRO_BLOCK)

    return snap(width), snap(height)


def _pump(frames: queue.Queue[Any], gen: Any, state: dict[str, Any]) -> None:
    """Writer thread: send queued frames to ffmpeg in order; remember the first error and keep draining."""
    while True:
        try:
            # A timeout, not a bare get(): an interrupt (SIGINT/SIGTERM) raised in the main thread in the middle
            # of a queue operation can lose the wake-up for the stop marker; the aborting flag still ends us.
            item = frames.get(timeout=_POLL_SECONDS)
        except queue.Empty:
            if state["aborting"]:
                return
            continue
        if item is _STOP:
            return
        if state["error"] is not None or state["aborting"]:
            continue
        try:
            gen.send(item)
        except BaseException as err:  # handed to the caller on its next write/close
            state["error"] = err


class VideoWriter:
    """Context manager that encodes (height, width, 3) uint8 RGB frames to an MP4 at `fps` frames per second."""

    frames_written: int  # frames accepted by write(); all of them are in the file once close() returns

    def __init__(
        self,
        path: str | os.PathLike[str],
        width: int,
        height: int,
        fps: float,
        *,
        preset: str = "veryfast",
        crf: int = 23,
    ) -> None:
        """Start ffmpeg on a temporary file next to `path` (parent directories are created)."""
        self._finished = True  # until fully started, so __del__/abort have nothing to undo
        width, height = int(width), int(height)
        if width % MACRO_BLOCK or height % MACRO_BLOCK or width <= 0 or height <= 0:
            w16, h16 = even_size(width, height)
            raise ValueError(
                f"video size must be positive multiples of {MACRO_BLOCK} px, got {width} x {height}; "
                f"use even_size() -> {w16} x {h16}"
            )
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if not 0 <= int(crf) <= 51:
            raise ValueError(f"crf must be in 0..51, got {crf}")
        self.path = Path(path)
        self.width, self.height, self.fps = width, height, float(fps)
        self.frames_written = 0
        self._pending = PendingFile(self.path)  # ffmpeg overwrites the empty temporary (-y); suffix picks MP4
        self._tmp = self._pending.path
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp),
            (width, height),
            fps=self.fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            quality=None,  # rate control comes from -crf below
            macro_block_size=MACRO_BLOCK,
            ffmpeg_log_level="quiet",  # a failure is robotsim's one line (close(): the status and what it found)
            output_params=["-preset", str(preset), "-crf", str(int(crf)), "-movflags", "+faststart"],
        )
        try:
            self._gen.send(None)  # runs the generator up to its first yield: ffmpeg is now running
        except BaseException:
            self._pending.discard()
            raise
        # The ffmpeg process, so abort can stop it at once and close can check its exit status. It is a local
        # of the imageio-ffmpeg generator; without it we fall back to the generator's own shutdown.
        frame = self._gen.gi_frame
        proc = frame.f_locals.get("p") if frame is not None else None
        self._proc: subprocess.Popen[bytes] | None = proc if isinstance(proc, subprocess.Popen) else None
        self._state: dict[str, Any] = {"error": None, "aborting": False}
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=_QUEUE_FRAMES)
        self._thread = threading.Thread(
            target=_pump, args=(self._queue, self._gen, self._state), name="robotsim-video", daemon=True
        )
        self._thread.start()
        self._finished = False

    @property
    def process(self) -> subprocess.Popen[bytes] | None:
        """The ffmpeg process (None if imageio-ffmpeg did not expose it): what abort() kills and close() checks."""
        return self._proc

    # ------------------------------------------------------------------ streaming

    def write(self, frame: np.ndarray) -> None:
        """Queue one (height, width, 3) uint8 RGB frame; raises here if the encoder failed earlier."""
        if self._finished:
            raise ValueError(f"write to a finished VideoWriter ({self.path})")
        self._raise_if_failed()
        frame = np.asarray(frame)
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(
                f"frame must be ({self.height}, {self.width}, 3) uint8, got {frame.shape} {frame.dtype}"
            )
        # The writer thread reads the frame later, so take a private copy unless nobody can change it.
        if not frame.flags.c_contiguous or frame.flags.writeable:
            frame = np.array(frame, order="C", copy=True)
        self._queue.put(frame)
        self.frames_written += 1

    def close(self) -> None:
        """Flush queued frames, let ffmpeg finish the file, then rename it to `path` atomically."""
        if self._finished:
            return
        self._finished = True
        self._queue.put(_STOP)
        self._thread.join()
        try:
            self._raise_if_failed()
            if self.frames_written == 0:
                raise RuntimeError(f"no frames were written to {self.path}")
            self._gen.close()  # closes ffmpeg's stdin and waits for it to finish the file
            code = self._proc.wait() if self._proc is not None else 0
            if code != 0:
                gone = "" if self._tmp.parent.is_dir() else f" (its folder {self._tmp.parent} is gone)"
                raise OutputError(f"ffmpeg exited with status {code} while writing {self.path}{gone}")
            if not self._tmp.is_file() or self._tmp.stat().st_size == 0:
                raise OutputError(f"ffmpeg produced no output for {self.path}")
            self._pending.commit()
        except BaseException:
            self._kill()
            self._pending.discard()
            raise

    def abort(self) -> None:
        """Stop ffmpeg and delete the temporary file; `path` is left as it was."""
        if self._finished:
            return
        self._finished = True
        self._state["aborting"] = True
        self._kill()
        while True:  # drop queued frames so the stop marker fits
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        with contextlib.suppress(queue.Full):
            self._queue.put_nowait(_STOP)
        self._thread.join(_ABORT_JOIN_SECONDS)  # ffmpeg is dead, so its pipe write fails at once; bounded anyway
        try:
            if self._proc is None:
                # imageio-ffmpeg kills (rather than waits for) ffmpeg when interrupted.
                self._gen.throw(KeyboardInterrupt())
            else:
                self._gen.close()
        except (KeyboardInterrupt, StopIteration, Exception):
            pass
        self._pending.discard()

    def _kill(self) -> None:
        """Kill ffmpeg if it is still running and reap it."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()

    def _raise_if_failed(self) -> None:
        """Re-raise (wrapped) the first error the writer thread met."""
        err = self._state["error"]
        if err is not None:
            raise OutputError(f"video encoding to {self.path} failed: {err}") from err

    # ------------------------------------------------------------------ context manager

    def __enter__(self) -> VideoWriter:
        """Return self."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close on success; abort (no file left behind) when the block raised."""
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:
        """A writer dropped without close() is aborted, so it leaves no temporary file."""
        if not getattr(self, "_finished", True):
            with contextlib.suppress(Exception):
                self.abort()


def probe(path: str | os.PathLike[str]) -> tuple[int, float]:
    """(frame count, duration in seconds) of a video, by decoding it with ffmpeg."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no video at {path}")
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    return int(frames), float(seconds)


def read_frame(path: str | os.PathLike[str], index: int = 0) -> np.ndarray:
    """Decode frame `index` (negative counts from the end) as (height, width, 3) uint8 RGB."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no video at {path}")
    if index < 0:
        index += probe(path)[0]
        if index < 0:
            raise IndexError(f"frame index out of range for {path}")
    gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        meta = next(gen)
        width, height = meta["size"]
        for k, raw in enumerate(gen):
            if k == index:
                return np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3).copy()
    finally:
        gen.close()
    raise IndexError(f"frame {index} out of range for {path}")
