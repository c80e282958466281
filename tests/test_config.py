"""World-file validation: every key checked, one clear line per problem."""

import math
import os

import numpy as np
import pytest
import robotsim
from robotsim.config import ConfigError, loads

from conftest import error_of, world_text


def test_minimal_world_loads_with_defaults():
    world = loads(world_text(), source="w.toml")
    assert world.robots.count == 3
    assert world.sim.control_dt == world.sim.dt
    assert world.graph.kind == "complete"
    np.testing.assert_allclose(world.robots.positions[1], [3.0, 2.0])
    assert world.robots.headings[2] == -2.0


def test_world_is_immutable():
    world = loads(world_text(), source="w.toml")
    with pytest.raises(AttributeError):
        world.seed = 4  # type: ignore[misc]
    with pytest.raises(ValueError):
        world.robots.positions[0, 0] = 9.0


@pytest.mark.parametrize("tables, expected", [
    ({"robot": "radius = -0.1"}, "robot.radius: must be > 0, got -0.1"),
    ({"sim": "dt = 0"}, "sim.dt: must be > 0"),
    ({"sim": "dt = 0.01\ncontrol_dt = 0.015"}, "sim.control_dt: must be a whole multiple of sim.dt"),
    ({"sim": "dt = 0.01\ndurration = 3"}, "sim.durration: unknown key; did you mean 'duration'?"),
    ({"graph": 'kind = "rnig"'}, "graph.kind: unknown value 'rnig'"),
    ({"graph": 'kind = "explicit"\nedges = [[0, 7]]'}, "graph.edges[0]: names robot 7, but robots are numbered 0..2"),
    ({"graph": 'kind = "explicit"\nedges = [[0, 1]]\nweights = [-1.0]'}, "graph.weights[0]: must be a positive number"),
    ({"graph": 'kind = "proximity"'}, "graph.radius: is required"),
    ({"controller": 'kind = "rendezvous"\ngain = "fast"'}, "controller.gain: must be a number, got a string 'fast'"),
    ({"arena": "width = 6.0\nheight = 4.0\nwalls = 1"}, "arena.walls: must be true or false"),
    ({"render": "widht = 640"}, "render.widht: unknown key; did you mean 'width'?"),
])
def test_bad_values_name_the_key(tables, expected):
    assert expected in error_of(world_text(**tables))


def test_unknown_top_level_table():
    assert "sensnig: unknown key; did you mean 'sensing'?" in error_of(world_text() + "\n[sensnig]\nnoise = 0.1\n")


def test_robot_outside_arena():
    text = world_text(robots="\n[[robots]]\nposition = [9.0, 1.0]\n")
    assert "robots[0].position: robot 0 at (9, 1) with radius 0.1 m is not inside the arena" in error_of(text)


def test_overlapping_robots():
    text = world_text(robots="\n[[robots]]\nposition = [1.0, 1.0]\n[[robots]]\nposition = [1.15, 1.0]\n")
    assert "robots[1].position: robots 0 and 1 overlap" in error_of(text)


def test_invalid_toml():
    assert "invalid TOML" in error_of("name = \n")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.toml: file not found"):
        robotsim.load_world(tmp_path / "nope.toml")


def test_groups_expand_in_order_and_placements():
    robots = """
[[robots]]
position = [0.5, 0.5]
[[robots]]
count = 4
placement = { kind = "line", start = [1.0, 3.0], end = [4.0, 3.0] }
heading = 1.5
[[robots]]
count = 6
placement = { kind = "circle", center = [3.0, 1.5], radius = 0.8 }
[[robots]]
count = 4
placement = { kind = "grid", origin = [5.0, 0.5], spacing = 0.3, columns = 2 }
[[robots]]
count = 5
placement = { kind = "random", region = [0.2, 0.2, 2.0, 2.0] }
heading = "random"
radius = 0.05
"""
    world = loads(world_text(robots=robots), source="w.toml")
    pos = world.robots.positions
    assert world.robots.count == 1 + 4 + 6 + 4 + 5
    np.testing.assert_allclose(pos[1], [1.0, 3.0])
    np.testing.assert_allclose(pos[4], [4.0, 3.0])
    assert np.all(world.robots.headings[1:5] == 1.5)
    np.testing.assert_allclose(np.hypot(*(pos[5:11] - [3.0, 1.5]).T), 0.8)
    np.testing.assert_allclose(pos[11:15], [[5.0, 0.5], [5.3, 0.5], [5.0, 0.8], [5.3, 0.8]])
    random_part = pos[15:]
    assert np.all((random_part >= 0.2) & (random_part <= 2.0))
    assert np.all(world.robots.radius[15:] == 0.05)
    gaps = [np.hypot(*(pos[a] - pos[b])) - world.robots.radius[a] - world.robots.radius[b]
            for a in range(len(pos)) for b in range(a)]
    assert min(gaps) >= 0


def test_random_placement_is_seeded():
    robots = '\n[[robots]]\ncount = 20\nplacement = { kind = "random" }\nheading = "random"\n'
    a = loads(world_text(robots=robots), source="w.toml")
    b = loads(world_text(robots=robots), source="w.toml")
    c = loads(world_text(robots=robots).replace("seed = 3", "seed = 4"), source="w.toml")
    np.testing.assert_array_equal(a.robots.positions, b.robots.positions)
    np.testing.assert_array_equal(a.robots.headings, b.robots.headings)
    assert not np.allclose(a.robots.positions, c.robots.positions)


def test_random_region_too_small():
    robots = '\n[[robots]]\ncount = 500\nplacement = { kind = "random", region = [0, 0, 1, 1] }\n'
    assert "robots[0].placement.region: too small for 500 robots" in error_of(world_text(robots=robots))


def test_leader_follower_keys():
    text = world_text(controller='kind = "leader_follower"\nleader = 0\nmode = "formation"\noffsets = [[-0.5, 0.5]]')
    assert "controller.offsets: needs one [dx, dy] per follower (2), got 1" in error_of(text)
    text = world_text(controller='kind = "rendezvous"') + '\n[leader]\ntrajectory = { kind = "line" }\n'
    assert "leader: is only used with controller.kind = 'leader_follower'" in error_of(text)
    text = world_text(controller='kind = "leader_follower"') + \
        '\n[leader]\ntrajectory = { kind = "circle", radius = 1.0 }\n'
    assert "leader.trajectory.center: is required" in error_of(text)


def test_sensing_defaults_unbounded():
    world = loads(world_text(), source="w.toml")
    assert math.isinf(world.sensing.range)


def test_heading_inward_and_outward_face_the_group_centre():
    circle = '\n[[robots]]\ncount = 8\nplacement = { kind = "circle", center = [3.0, 2.0], radius = 1.5 }\nheading = "%s"\n'
    for word, sign in (("inward", 1.0), ("outward", -1.0)):
        w = loads(world_text(robots=circle % word), source="t")
        towards = np.asarray(w.robots.positions) - (3.0, 2.0)
        facing = np.column_stack((np.cos(w.robots.headings), np.sin(w.robots.headings)))
        np.testing.assert_allclose(np.einsum("ij,ij->i", facing, towards) / 1.5, -sign, atol=1e-9)
    line = '\n[[robots]]\ncount = 3\nplacement = { kind = "line", start = [1.0, 1.0], end = [5.0, 1.0] }\nheading = "inward"\n'
    w = loads(world_text(robots=line), source="t")
    np.testing.assert_allclose(w.robots.headings, [0.0, 0.0, math.pi], atol=1e-9)  # the middle one: atan2(0, 0)
    with pytest.raises(ConfigError, match=r"^t: robots\[0\]\.heading: must be a number \(rad\), 'random', 'inward'"):
        loads(world_text(robots=circle % "sideways"), source="t")


def test_a_robots_group_sets_its_own_sensing_delay():
    robots = ("\n[[robots]]\nposition = [1.0, 1.0]\ndelay = 0.1\n"
              "[[robots]]\ncount = 2\nplacement = { kind = \"line\", start = [3.0, 2.0], end = [5.0, 2.0] }\n"
              "[[robots]]\nposition = [5.0, 3.5]\ndelay = 0\n")
    world = loads(world_text(robots=robots, sensing="delay = 0.05"), source="w.toml")
    np.testing.assert_array_equal(world.robots.delay, [0.1, 0.05, 0.05, 0.0])
    np.testing.assert_array_equal(world.robot_delay_steps, [10, 5, 5, 0])
    assert world.delay_steps == 5  # [sensing] delay itself is unchanged
    assert not world.robots.delay.flags.writeable
    plain = loads(world_text(), source="w.toml")
    np.testing.assert_array_equal(plain.robots.delay, [0.0, 0.0, 0.0])


@pytest.mark.parametrize("value, expected", [
    ("-0.1", "robots[0].delay: must be >= 0, got -0.1"),
    ('"slow"', "robots[0].delay: must be a number, got a string 'slow'"),
    ("nan", "robots[0].delay: must be finite, got nan"),
    ("2e3", "robots[0].delay: must be <= 1000, got 2000"),
])
def test_a_robots_group_delay_is_checked_like_every_key(value, expected):
    robots = f"\n[[robots]]\nposition = [1.0, 1.0]\ndelay = {value}\n"
    assert error_of(world_text(robots=robots)) == f"w.toml: {expected}"


def test_world_specs_import_nothing_else_of_robotsim():
    import subprocess
    import sys

    code = "import sys, robotsim.world; print(sorted(m for m in sys.modules if m.startswith('robotsim')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['robotsim', 'robotsim.world']"


# --------------------------------------------------------------------------- files that are not world files


def _check(path, *, timeout: float = 20.0):
    """`robotsim check PATH` in a subprocess limited to 2 GiB of memory: (exit status, stderr)."""
    import resource
    import subprocess
    import sys

    def limit_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (2**31, 2**31))

    proc = subprocess.run([sys.executable, "-m", "robotsim", "check", str(path)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit_memory)
    return proc.returncode, proc.stderr


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_a_device_is_refused_before_it_is_read():
    code, err = _check("/dev/zero")
    assert code == 2 and err == "/dev/zero: is a character device, not a world file (a regular file)\n"


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "w.toml"
    os.mkfifo(fifo)
    code, err = _check(fifo)  # without the check, opening it blocks until the timeout
    assert code == 2 and err == f"{fifo}: is a FIFO, not a world file (a regular file)\n"


def test_a_file_over_the_size_limit_is_refused(tmp_path):
    from robotsim.config import MAX_FILE_BYTES, load

    path = tmp_path / "big.toml"
    text = world_text()
    path.write_text(text + "#" * (MAX_FILE_BYTES - len(text) - 1) + "\n")  # exactly at the limit: read
    assert load(path).robots.count == 3
    with path.open("a") as handle:
        handle.write("#")
    with pytest.raises(ConfigError) as info:
        load(path)
    assert str(info.value) == f"{path}: is over 1 MiB, the limit for a world file"


def test_symbolic_links_that_lead_nowhere_say_so(tmp_path):
    from robotsim.config import load

    (tmp_path / "a.toml").symlink_to(tmp_path / "b.toml")
    (tmp_path / "b.toml").symlink_to(tmp_path / "a.toml")
    with pytest.raises(ConfigError) as info:
        load(tmp_path / "a.toml")
    assert str(info.value) == f"{tmp_path / 'a.toml'}: a loop of symbolic links, not a world file"
    (tmp_path / "gone.toml").symlink_to("missing.toml")
    with pytest.raises(ConfigError) as info:
        load(tmp_path / "gone.toml")
    assert str(info.value) == f"{tmp_path / 'gone.toml'}: a symbolic link to missing.toml, which does not exist"


@pytest.mark.parametrize("text, expected", [
    ('seed = 1\nseed = 2\n', "seed: invalid TOML: the key is given twice (line 2)"),
    ('[sim]\ndt = 0.01\n"dt" = 0.02\n', "sim.dt: invalid TOML: the key is given twice (line 3)"),
    ('[[robots]]\nposition = [1, 1]\n[[robots]]\nposition = [2, 2]\nposition = [3,\n  3]\n',
     "robots[1].position: invalid TOML: the key is given twice (line 6)"),
    ('[sim]\ndt = 0.01\n\n[sim]\nduration = 2\n', "sim: invalid TOML: the table is declared twice (line 4)"),
])
def test_a_key_or_table_given_twice_is_named(text, expected):
    assert error_of(text).startswith(f"w.toml: {expected}")


def test_a_sweep_file_given_as_a_world_says_to_use_sweep():
    sweep = 'world = "fig9.toml"\n[[axes]]\nkey = "controller.gain"\nvalues = [1, 2]\n'
    assert error_of(sweep) == ("w.toml: world: unknown key; this looks like a sweep file (it names a world to "
                               "vary): run it with robotsim sweep w.toml")
