"""The camera keys of world files (`[robot.camera]`, `[robots.camera]`): defaults, overrides, validation."""

import json
import math

import numpy as np
import pytest
from robotsim.config import loads
from robotsim.logs import world_dict

from conftest import error_of, world_text

TWO = "\n[[robots]]\nposition = [1.0, 1.0]\n%s\n[[robots]]\nposition = [3.0, 2.0]\n%s\n"


def two(first: str = "", second: str = "") -> str:
    """Two one-robot groups with the given `[robots.camera]` bodies (empty: none)."""
    return TWO % (f"[robots.camera]\n{first}" if first else "", f"[robots.camera]\n{second}" if second else "")



def test_without_a_camera_table_every_robot_has_the_all_round_sensor_of_sensing():
    world = loads(world_text(sensing="range = 2.5\nnoise = 0.02\ndropout = 0.1"), source="w.toml")
    robots = world.robots
    np.testing.assert_array_equal(robots.fov, [2 * math.pi] * 3)
    np.testing.assert_array_equal(robots.line_of_sight, [False] * 3)
    np.testing.assert_array_equal(robots.camera_range, [2.5] * 3)
    np.testing.assert_array_equal(robots.channel.noise, [0.02] * 3)
    np.testing.assert_array_equal(robots.channel.loss, [0.1] * 3)
    for name in ("range_noise", "range_noise_per_m", "bearing_noise", "outliers", "burst"):
        np.testing.assert_array_equal(getattr(robots.channel, name), [0.0] * 3)
    assert not world.has_camera
    assert not robots.fov.flags.writeable and not robots.channel.loss.flags.writeable
    plain = loads(world_text(), source="w.toml")
    assert np.isinf(plain.robots.camera_range).all() and not plain.has_camera


def test_a_groups_camera_overrides_the_default_camera_key_by_key_in_si_units():
    text = world_text(robot="radius = 0.1\n[robot.camera]\nfov = 120.0\nbearing_noise = 2.0\nrange = 3.0",
                      robots=two("fov = 90.0\nline_of_sight = true\nloss = 0.2\nburst = 5.0"))
    robots = loads(text, source="w.toml").robots
    np.testing.assert_allclose(robots.fov, np.radians([90.0, 120.0]))
    np.testing.assert_array_equal(robots.line_of_sight, [True, False])
    np.testing.assert_array_equal(robots.camera_range, [3.0, 3.0])
    np.testing.assert_allclose(robots.channel.bearing_noise, np.radians([2.0, 2.0]))
    np.testing.assert_array_equal(robots.channel.loss, [0.2, 0.0])
    np.testing.assert_array_equal(robots.channel.burst, [5.0, 0.0])


def test_every_key_of_the_schema_is_read():
    body = ("range = 4.0\nfov = 120.0\nline_of_sight = true\nnoise = 0.03\nrange_noise = 0.01\n"
            "range_noise_per_m = 0.02\nbearing_noise = 2.0\noutliers = 0.01\nloss = 0.1\nburst = 5.0")
    robots = loads(world_text(robots=two(body)), source="w.toml").robots
    channel = robots.channel
    got = (robots.camera_range[0], robots.fov[0], robots.line_of_sight[0], channel.noise[0], channel.range_noise[0],
           channel.range_noise_per_m[0], channel.bearing_noise[0], channel.outliers[0], channel.loss[0],
           channel.burst[0])
    assert got == pytest.approx((4.0, math.radians(120.0), True, 0.03, 0.01, 0.02, math.radians(2.0), 0.01, 0.1,
                                 5.0))


@pytest.mark.parametrize("body, when", [
    ("fov = 300.0", "a field of view"), ("line_of_sight = true", "line of sight"), ("range = 1.0", "a shorter range"),
])
def test_has_camera_says_when_some_camera_sees_less_than_all_round(body, when):
    world = loads(world_text(sensing="range = 2.0", robots=two(second=body)), source="w.toml")
    assert world.has_camera, when
    longer = loads(world_text(sensing="range = 2.0", robots=two(second="range = 5.0\nnoise = 0.1")), source="w")
    assert not longer.has_camera


@pytest.mark.parametrize("body, expected", [
    ("fov = 0", "robots[0].camera.fov: must be > 0, got 0"),
    ("fov = 361", "robots[0].camera.fov: must be <= 360, got 361"),
    ("range = 0", "robots[0].camera.range: must be > 0, got 0"),
    ("fvo = 90", "robots[0].camera.fvo: unknown key; did you mean 'fov'?"),
    ("line_of_sight = 1", "robots[0].camera.line_of_sight: must be true or false, got an integer 1"),
    ("noise = -0.1", "robots[0].camera.noise: must be >= 0, got -0.1"),
    ("range_noise = -1", "robots[0].camera.range_noise: must be >= 0"),
    ("range_noise_per_m = \"big\"", "robots[0].camera.range_noise_per_m: must be a number, got a string 'big'"),
    ("bearing_noise = 200", "robots[0].camera.bearing_noise: must be <= 180"),
    ("outliers = 1.5", "robots[0].camera.outliers: must be <= 1, got 1.5"),
    ("loss = 1.0", "robots[0].camera.loss: must be < 1, got 1"),
    ("loss = 0.1\nburst = 0.5", "robots[0].camera.burst: must be >= 1, got 0.5"),
    ("burst = 3.0", "robots[0].camera.burst: makes bursts of a loss of 0"),
    ("loss = 0.7\nburst = 1.0", "robots[0].camera.loss: 0.7 cannot be made of bursts of mean length 1 steps"),
    ("outliers = 0.1", "robots[0].camera.outliers: needs a finite camera range"),
])
def test_bad_camera_keys_name_the_file_and_key(body, expected):
    assert expected in error_of(world_text(robots=two(body)))


def test_a_bad_default_camera_names_robot_camera():
    assert "robot.camera.fov: must be > 0" in error_of(world_text(robot="[robot.camera]\nfov = -5"))
    assert "robot.camera: must be a table, got an integer 3" in error_of(world_text(robot="camera = 3"))
    # a combination wrong in the default camera names the table that set the key
    assert "robot.camera.burst: makes bursts of a loss of 0" in error_of(
        world_text(robot="[robot.camera]\nburst = 2.0", robots=two()))
    assert "robots[1].camera.loss: 0.9 cannot" in error_of(
        world_text(robot="[robot.camera]\nburst = 2.0\nloss = 0.1", robots=two(second="loss = 0.9")))


def test_a_camera_range_of_infinity_is_saved_as_inf_in_the_world_json():
    world = loads(world_text(), source="w.toml")
    text = json.dumps(world_dict(world), allow_nan=False)  # no bare Infinity in the file
    assert json.loads(text)["robots"]["camera_range"] == ["inf", "inf", "inf"]
