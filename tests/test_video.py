"""Tests for robotsim.video: streaming MP4 writing, read-back, sizes, and leaving no partial files behind."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from robotsim.video import VideoWriter, even_size, probe, read_frame

COLOR = (200, 60, 30)


def solid(width: int = 320, height: int = 240, color: tuple[int, int, int] = COLOR) -> np.ndarray:
    """A frame of one colour."""
    frame = np.empty((height, width, 3), np.uint8)
    frame[:] = color
    return frame


def write_video(path: Path, n: int = 30, fps: float = 30.0) -> None:
    """n frames of 320 x 240: solid colour with a bar that grows, so frames differ."""
    with VideoWriter(path, 320, 240, fps) as video:
        for i in range(n):
            frame = solid()
            frame[:, : 10 * i] = (20, 120, 220)
            video.write(frame)
        assert video.frames_written == n


def test_write_probe_and_read_back(tmp_path: Path) -> None:
    path = tmp_path / "out" / "run.mp4"  # parent created on demand
    write_video(path)
    frames, seconds = probe(path)
    assert frames == 30
    assert seconds == pytest.approx(1.0, abs=0.05)
    first = read_frame(path, 0)
    assert first.shape == (240, 320, 3) and first.dtype == np.uint8
    assert np.abs(first[120, 160].astype(int) - COLOR).max() <= 12
    last = read_frame(path, -1)
    assert np.abs(last[120, 100].astype(int) - (20, 120, 220)).max() <= 12
    with pytest.raises(IndexError):
        read_frame(path, 30)
    assert sorted(os.listdir(path.parent)) == ["run.mp4"]


def test_even_size_rounds_to_macroblocks() -> None:
    assert even_size(1280, 720) == (1280, 720)
    assert even_size(1000, 563) == (1008, 560)
    assert even_size(1920, 1080) == (1920, 1088)
    assert even_size(3, 9) == (16, 16)
    w, h = even_size(321, 239)
    assert w % 16 == 0 and h % 16 == 0


def test_size_not_multiple_of_16_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="even_size"):
        VideoWriter(tmp_path / "x.mp4", 321, 240, 30)
    assert os.listdir(tmp_path) == []


def test_exception_inside_with_leaves_no_files(tmp_path: Path) -> None:
    path = tmp_path / "run.mp4"
    with pytest.raises(KeyboardInterrupt):
        with VideoWriter(path, 320, 240, 30) as video:
            for _ in range(10):
                video.write(solid())
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_final_file_appears_only_on_close(tmp_path: Path) -> None:
    path = tmp_path / "run.mp4"
    video = VideoWriter(path, 320, 240, 30)
    for _ in range(5):
        video.write(solid())
        assert not path.exists()
    video.close()
    assert path.is_file() and sorted(os.listdir(tmp_path)) == ["run.mp4"]
    video.close()  # idempotent
    with pytest.raises(ValueError):
        video.write(solid())


def test_abort_keeps_an_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "run.mp4"
    path.write_bytes(b"previous result")
    video = VideoWriter(path, 320, 240, 30)
    video.write(solid())
    video.abort()
    assert path.read_bytes() == b"previous result"
    assert sorted(os.listdir(tmp_path)) == ["run.mp4"]


def test_abort_without_process_handle_still_cleans_up(tmp_path: Path) -> None:
    video = VideoWriter(tmp_path / "run.mp4", 320, 240, 30)
    video.write(solid())
    video._proc = None  # noqa: SLF001 - the path taken if imageio-ffmpeg ever hides its process
    video.abort()
    assert os.listdir(tmp_path) == []


def test_encoder_failure_is_raised_and_cleaned_up(tmp_path: Path) -> None:
    path = tmp_path / "run.mp4"
    with pytest.raises(RuntimeError):
        with VideoWriter(path, 320, 240, 30) as video:
            assert video.process is not None
            video.process.kill()
            video.process.wait()
            for _ in range(200):
                video.write(solid())
    assert os.listdir(tmp_path) == []


def test_bad_frames_and_empty_videos_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="frame must be"):
        with VideoWriter(tmp_path / "a.mp4", 320, 240, 30) as video:
            video.write(np.zeros((240, 320, 3), np.float32))
    with pytest.raises(RuntimeError, match="no frames"):
        with VideoWriter(tmp_path / "b.mp4", 320, 240, 30):
            pass
    assert os.listdir(tmp_path) == []


def test_frames_are_copied_so_callers_may_reuse_buffers(tmp_path: Path) -> None:
    path = tmp_path / "run.mp4"
    buffer = solid()
    with VideoWriter(path, 320, 240, 30) as video:
        for _ in range(3):
            video.write(buffer)
            buffer[:] = 0  # overwritten straight after write(): the video must still show COLOR
            buffer[:] = COLOR
        video.write(buffer)
        buffer[:] = 0
    for i in range(4):
        assert np.abs(read_frame(path, i)[10, 10].astype(int) - COLOR).max() <= 12


def test_renderer_frames_encode(tmp_path: Path) -> None:
    from robotsim.render import Renderer, Scene

    path = tmp_path / "scene.mp4"
    renderer = Renderer(4.0, 3.0, width=320, height=240, title="scene")
    poses = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 1.0]])
    with VideoWriter(path, 320, 240, 10) as video:
        for k in range(5):
            video.write(renderer.frame(Scene(poses + [0.1 * k, 0, 0], np.array([0.2, 0.2]), time=0.1 * k,
                                             edges=np.array([[0, 1]]))))
    assert probe(path)[0] == 5


def test_render_keys_for_cameras_default_from_the_fields_of_view_and_are_validated() -> None:
    from robotsim.config import ConfigError, loads
    from robotsim.scene import cones_on

    from conftest import world_text

    plain = loads(world_text(), source="w.toml")
    assert not cones_on(plain) and plain.render.occluded is False
    narrow = loads(world_text() + "\n[robot.camera]\nfov = 90.0\n", source="w.toml")
    assert cones_on(narrow)
    off = loads(world_text(render="cones = false\noccluded = true") + "\n[robot.camera]\nfov = 90.0\n",
                source="w.toml")
    assert not cones_on(off) and off.render.occluded is True
    assert cones_on(loads(world_text(render="cones = true"), source="w.toml"))
    for body, key in (("cones = 1", "render.cones"), ("occluded = \"yes\"", "render.occluded"),
                      ("cone = true", "render")):
        with pytest.raises(ConfigError) as info:
            loads(world_text(render=body), source="w.toml")
        message = str(info.value)
        assert message.startswith("w.toml: ") and key in message and "\n" not in message
