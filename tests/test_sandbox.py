"""The interactive sandbox, headless: posted pygame events under SDL_VIDEODRIVER=dummy (see conftest)."""

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pygame
import pytest
from robotsim.config import loads
from robotsim.sandbox import NO_DISPLAY, Sandbox, display_available

from conftest import ROOT, WORLDS, world_text

SIZE = (480, 288)  # px: small windows keep the tests fast


def key(k, mod=0):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=mod))


def unkey(k):
    pygame.event.post(pygame.event.Event(pygame.KEYUP, key=k, mod=0))


def tap(k, mod=0):
    key(k, mod)
    unkey(k)


def mouse(kind, pos, button=1):
    if kind == pygame.MOUSEMOTION:
        pygame.event.post(pygame.event.Event(kind, pos=pos, rel=(0, 0), buttons=(1, 0, 0)))
    else:
        pygame.event.post(pygame.event.Event(kind, pos=pos, button=button))


def world(**tables):
    return loads(world_text(**tables), source="sandbox-test.toml")


@pytest.fixture
def box(tmp_path):
    boxes = []

    def make(w=None, **kwargs):
        sandbox = Sandbox(w if w is not None else world(), size=SIZE, output_dir=tmp_path, **kwargs)
        boxes.append(sandbox)
        return sandbox

    yield make
    for sandbox in boxes:
        sandbox.close()


def pixel(sandbox, i):
    return tuple(sandbox.renderer.world_to_pixel(sandbox.sim.poses[i, :2]).round().astype(int).tolist())


def test_dummy_driver_runs_without_waiting_and_keeps_the_window_open(box):
    sandbox = box()
    assert not sandbox.realtime
    assert sandbox.run(60) == 60
    assert sandbox.sim.time == pytest.approx(1.0)  # 60 frames of 1/60 s at time scale 1
    assert sandbox.run(30) == 30  # run() again continues the same window
    assert sandbox.sim.time == pytest.approx(1.5)
    assert pygame.display.get_surface() is not None


def test_driving_forward_moves_the_selected_robot_along_its_heading(box):
    sandbox = box()
    assert sandbox.selected == 0  # no leader: robot 0
    start = sandbox.sim.poses[0].copy()
    key(pygame.K_UP)  # held
    sandbox.run(60)
    moved = sandbox.sim.poses[0, :2] - start[:2]
    along = moved @ [math.cos(start[2]), math.sin(start[2])]
    across = moved @ [-math.sin(start[2]), math.cos(start[2])]
    assert along > 0.15  # m, speed ramps to max_speed 0.5 m/s within a second
    assert abs(across) < 0.01
    assert sandbox.driving and sandbox.drive_speed == pytest.approx(0.5)
    unkey(pygame.K_UP)
    sandbox.run(30)  # released: it keeps the commanded speed (cruise control)
    assert sandbox.drive_speed == pytest.approx(0.5)
    assert sandbox.sim.overrides[0] == (pytest.approx(0.5), 0.0)


def test_turning_changes_the_heading(box):
    sandbox = box()
    heading = sandbox.sim.poses[0, 2]
    key(pygame.K_LEFT)
    sandbox.run(30)
    turned = sandbox.sim.poses[0, 2] - heading
    assert turned == pytest.approx(0.6 * 4.0 * 0.5, abs=0.1)  # TURN_SHARE x max_turn_rate x 0.5 s, to the left
    unkey(pygame.K_LEFT)
    key(pygame.K_RIGHT)
    sandbox.run(30)
    assert abs(sandbox.sim.poses[0, 2] - heading) < 0.1  # and back


def test_pause_freezes_poses_and_single_step_advances_exactly_one_step(box):
    sandbox = box()
    sandbox.run(10)
    tap(pygame.K_SPACE)
    sandbox.run(1)
    poses, steps = sandbox.sim.poses.copy(), sandbox.sim.steps
    sandbox.run(20)
    assert sandbox.paused
    np.testing.assert_array_equal(sandbox.sim.poses, poses)
    assert sandbox.sim.steps == steps
    tap(pygame.K_PERIOD)
    sandbox.run(5)
    assert sandbox.sim.steps == steps + 1
    assert not np.array_equal(sandbox.sim.poses, poses)
    tap(pygame.K_SPACE)
    sandbox.run(1)
    assert not sandbox.paused and sandbox.sim.steps > steps + 1


def test_reset_restores_the_initial_poses_and_keeps_the_gain(box):
    w = world()
    sandbox = box(w)
    tap(pygame.K_EQUALS)  # + (unshifted = on most keyboards)
    key(pygame.K_UP)
    sandbox.run(40)
    assert not np.allclose(sandbox.sim.poses[:, :2], w.robots.positions)
    sim = sandbox.sim
    tap(pygame.K_SPACE)
    tap(pygame.K_r)
    sandbox.run(1)
    assert sandbox.sim is sim  # the same live object, rebuilt
    assert sim.steps == 0 and sim.time == 0
    np.testing.assert_allclose(sim.poses[:, :2], w.robots.positions, atol=1e-12)
    np.testing.assert_allclose(sim.poses[:, 2], w.robots.headings, atol=1e-12)
    assert sim.overrides == {} and not sandbox.driving
    assert sim.gain == pytest.approx(1.25)


def test_selecting_another_robot_changes_which_one_the_keys_drive(box):
    sandbox = box()
    tap(pygame.K_TAB)
    key(pygame.K_UP)
    sandbox.run(1)
    assert sandbox.selected == 1
    assert set(sandbox.sim.overrides) == {1}
    sandbox.run(40)
    tap(pygame.K_2)  # the number key hands robot 1 back and selects robot 2
    sandbox.run(1)
    assert sandbox.selected == 2 and not sandbox.driving and sandbox.sim.overrides == {}
    tap(pygame.K_TAB, pygame.KMOD_LSHIFT)
    sandbox.run(1)
    assert sandbox.selected == 1
    mouse(pygame.MOUSEBUTTONDOWN, pixel(sandbox, 0))
    mouse(pygame.MOUSEBUTTONUP, pixel(sandbox, 0))
    sandbox.run(1)
    assert sandbox.selected == 0


def test_dragging_moves_a_robot_and_the_others_react(box):
    sandbox = box()
    target_world = np.array([2.0, 3.0])
    target = tuple(sandbox.renderer.world_to_pixel(target_world).round().astype(int).tolist())
    others = sandbox.sim.poses[1:, :2].copy()
    mouse(pygame.MOUSEBUTTONDOWN, pixel(sandbox, 2))
    mouse(pygame.MOUSEMOTION, target)
    sandbox.run(10)  # held: it stays where the hand is
    assert sandbox.dragging == 2 and sandbox.selected == 2
    grab = sandbox.renderer.pixel_to_world(np.array(target, dtype=float))
    np.testing.assert_allclose(sandbox.sim.poses[2, :2], grab, atol=0.01)
    mouse(pygame.MOUSEBUTTONUP, target)
    sandbox.run(1)
    assert sandbox.dragging is None and sandbox.sim.overrides == {}
    np.testing.assert_allclose(sandbox.sim.poses[2, :2], grab, atol=0.02)
    assert np.hypot(*(sandbox.sim.poses[1, :2] - others[0])) > 0.01  # robot 1 keeps moving


def test_add_and_remove_change_n_and_the_graph(box):
    sandbox = box()
    sim = sandbox.sim
    assert sim.count == 3 and sim.topology.edge_count == 3  # complete graph
    spot = np.array([1.0, 2.0])  # nearest to robot 0
    mouse(pygame.MOUSEMOTION, tuple(sandbox.renderer.world_to_pixel(spot).round().astype(int).tolist()))
    tap(pygame.K_a)
    sandbox.run(1)
    assert sim.count == 4
    assert sim.topology.edge_count == 4  # joined to its nearest robot by one edge
    assert sim.ids.tolist() == [0, 1, 2, 3]
    np.testing.assert_allclose(sim.poses[3, :2], spot, atol=0.05)
    sandbox.run(20)  # and the new robot takes part: it moves towards its neighbour
    assert np.hypot(*(sim.poses[3, :2] - spot)) > 0.01
    tap(pygame.K_1)
    tap(pygame.K_DELETE)
    sandbox.run(1)
    assert sim.count == 3 and sim.ids.tolist() == [0, 2, 3]
    assert sim.topology.edge_count == 2  # robot 1's edges went with it; robot 3 hung from robot 0
    assert sim.topology.sender.max() == 2
    assert sandbox.selected == 1
    sandbox.run(1)
    assert sandbox.hud.graph_words(sandbox).startswith("graph \u03bb2")  # the HUD shows the new Laplacian's lambda_2
    tap(pygame.K_0)
    tap(pygame.K_DELETE)  # robot 0 held the graph together
    sandbox.run(20)
    assert sandbox.hud.graph_words(sandbox) == "graph disconnected"


def test_add_joins_a_proximity_graph_by_its_rule(box):
    sandbox = box(world(graph='kind = "proximity"\nradius = 1.5'))
    sim = sandbox.sim
    before = sim.topology.edge_count
    near = sim.poses[1, :2] + [0.5, 0.0]
    sandbox.add_robot_at(sandbox.renderer.world_to_pixel(near))
    assert sim.count == 4 and sim.topology.edge_count >= before + 1


def test_gain_keys_change_the_gain(box):
    sandbox = box()
    sim = sandbox.sim
    assert sim.gain == pytest.approx(1.0)
    tap(pygame.K_PLUS)
    sandbox.run(1)
    assert sim.gain == pytest.approx(1.25) and sim.law.gain == pytest.approx(1.25)
    tap(pygame.K_MINUS)
    tap(pygame.K_KP_MINUS)
    sandbox.run(1)
    assert sim.gain == pytest.approx(0.8) and sim.law.gain == pytest.approx(0.8)


def test_time_scale_and_toggles(box):
    sandbox = box()
    tap(pygame.K_RIGHTBRACKET)
    sandbox.run(30)
    assert sandbox.time_scale == 2 and sandbox.sim.time == pytest.approx(1.0)
    tap(pygame.K_LEFTBRACKET)
    tap(pygame.K_LEFTBRACKET)
    sandbox.run(30)
    assert sandbox.time_scale == 0.5 and sandbox.sim.time == pytest.approx(1.25)
    graph, trails, safety = sandbox.renderer.draw_graph, sandbox.renderer.trails, sandbox.sim.safety_enabled
    for k in (pygame.K_g, pygame.K_t, pygame.K_s, pygame.K_h):
        tap(k)
    sandbox.run(1)
    assert sandbox.renderer.draw_graph is not graph and sandbox.renderer.trails is not trails
    assert sandbox.sim.safety_enabled is not safety and sandbox.show_help


def test_safety_filter_still_protects_the_driven_robot(box):
    two = "\n[[robots]]\nposition = [1.0, 2.0]\n[[robots]]\nposition = [2.0, 2.0]\n"
    alone = world(robots=two, graph='kind = "explicit"\nedges = []')  # robot 1 stands still
    guarded = box(alone)
    key(pygame.K_UP)  # straight at robot 1
    guarded.run(180)
    assert guarded.sim.contacts == 0 and guarded.sim.min_clearance > 0.0
    guarded.close()  # one window at a time
    unguarded = box(alone)
    tap(pygame.K_s)  # safety off: the driven robot runs into it
    key(pygame.K_UP)
    unguarded.run(180)
    assert not unguarded.sim.safety_enabled and unguarded.sim.contacts >= 1


def test_screenshot_and_mp4_recording_produce_readable_files(box, tmp_path):
    from robotsim.video import probe, read_frame

    sandbox = box()
    sandbox.run(5)
    tap(pygame.K_p)
    tap(pygame.K_v)
    sandbox.run(20)
    tap(pygame.K_v)
    sandbox.run(1)
    shot = tmp_path / "sandbox-sandbox-test-001.png"
    image = pygame.image.load(str(shot))
    assert image.get_size() == SIZE
    video = tmp_path / "sandbox-sandbox-test-001.mp4"
    frames, seconds = probe(video)
    assert frames == 10  # 20 window frames at 60 fps -> 30 fps
    assert seconds == pytest.approx(10 / 30, abs=0.05)
    first = read_frame(video, 0)
    assert first.shape == (SIZE[1], SIZE[0], 3)
    assert first.std() > 10  # a picture, not a blank frame
    assert not list(tmp_path.glob(".*partial*"))


def test_events_posted_before_run_are_processed_and_quit_keeps_close_safe(box):
    sandbox = box()
    tap(pygame.K_SPACE)
    tap(pygame.K_ESCAPE)
    assert sandbox.run(100) == 0  # the first frame saw both: paused, then quit
    assert sandbox.paused and sandbox.quitting
    sandbox.close()
    sandbox.close()


def test_leader_is_selected_and_driven_in_a_leader_follower_world(box):
    from robotsim.config import load

    sandbox = box(load(WORLDS / "paper_fig5_leader_follower.toml"))
    assert sandbox.selected == 0 and sandbox.sim.leader_mask[0]
    key(pygame.K_LEFT)
    sandbox.run(30)
    assert sandbox.sim.poses[0, 2] > 0.3 + 0.3  # the leader turns left of its reference heading 0.3 rad


def test_display_available_rules():
    assert display_available({"SDL_VIDEODRIVER": "dummy"})
    if sys.platform.startswith("linux"):
        assert not display_available({})
        assert display_available({"DISPLAY": ":0"})
        assert display_available({"WAYLAND_DISPLAY": "wayland-0"})


def _cli(*args, drop=("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"), **extra):
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(extra)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "robotsim", "sandbox", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY rules are for X11 / Wayland")
def test_cli_without_a_display_is_one_line_and_exit_2():
    done = _cli("worlds/paper_fig9_rendezvous.toml")
    assert done.returncode == 2
    assert done.stderr == NO_DISPLAY + "\n"
    assert done.stdout == ""


def test_cli_default_world_frames_and_screenshot_under_the_dummy_driver(tmp_path):
    shot = tmp_path / "default.png"
    done = _cli("--frames", "2", "--screenshot", str(shot), SDL_VIDEODRIVER="dummy")
    assert done.returncode == 0, done.stderr
    assert "30 robots" in done.stderr
    assert pygame.image.load(str(shot)).get_size()[0] >= 320


def test_cli_user_errors_are_one_line_and_exit_2(tmp_path, capsys):
    from robotsim.cli import main

    fig9 = str(WORLDS / "paper_fig9_rendezvous.toml")
    cases = [([fig9, "--frames", "3", "--screenshot", str(tmp_path / "x.jpg")], "must end in .png"),
             ([str(WORLDS / "nope.toml")], "nope.toml"),
             ([fig9, "--frames", "0"], "--frames"),
             ([fig9], "--frames")]  # the dummy driver has no end without --frames
    for argv, words in cases:
        assert main(["sandbox", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, err


def test_s_key_switches_the_laws_estimator_with_the_filter_and_the_title_follows(box):
    w = loads(world_text(safety="enabled = true"), source="sandbox-test.toml")
    w = dataclasses.replace(w, name="Three robots, safety on")
    sandbox = box(w)
    assert sandbox.sim.law.estimator and sandbox.sim.safety_enabled
    sandbox.run(2)
    assert sandbox.renderer.title == "Three robots, safety on"
    tap(pygame.K_s)
    sandbox.run(2)
    assert not sandbox.sim.safety_enabled and not sandbox.sim.law.estimator
    assert sandbox.renderer.title == "Three robots, safety OFF"
    tap(pygame.K_s)
    sandbox.run(2)
    assert sandbox.sim.safety_enabled and sandbox.sim.law.estimator
    assert sandbox.renderer.title == "Three robots, safety on"


# ---------------------------------------------------------------------- one numbering, a truthful strip and title


def seven():
    rows = "".join(f"\n[[robots]]\nposition = [{0.7 + 0.7 * k:.1f}, {1.0 + 0.3 * (k % 2):.1f}]\n" for k in range(7))
    return world(robots=rows, arena="width = 6.0\nheight = 3.0")


def test_after_delete_labels_strip_and_digit_keys_use_the_same_numbers(box):
    sandbox = box(seven())
    tap(pygame.K_1)
    tap(pygame.K_DELETE)  # robot 1 leaves: the others keep their numbers
    sandbox.run(1)
    assert sandbox.sim.ids.tolist() == [0, 2, 3, 4, 5, 6]
    drawn = sandbox.renderer.numbers.shown  # number -> where it was drawn
    assert set(drawn) == {0, 2, 3, 4, 5, 6}
    tap(pygame.K_6)  # the robot labelled 6 (row 5 now) can be selected ...
    sandbox.run(1)
    row = sandbox.selected
    assert row is not None and int(sandbox.sim.ids[row]) == 6
    # ... and it is the robot under that label, and the strip names it by that number
    centre = sandbox.renderer.world_to_pixel(sandbox.sim.poses[row, :2])
    assert np.hypot(*(np.array(drawn[6].center) - centre)) < 4 * sandbox.sim.radius[row] * sandbox.renderer.scale
    assert sandbox.hud.robot_words(sandbox)[0] == "robot 6"
    tap(pygame.K_2)
    sandbox.run(1)
    assert sandbox.hud.robot_words(sandbox)[0] == "robot 2" and int(sandbox.sim.ids[sandbox.selected]) == 2
    tap(pygame.K_1)  # gone: nothing else is selected in its place
    sandbox.run(1)
    assert int(sandbox.sim.ids[sandbox.selected]) == 2 and sandbox.message.startswith("no robot 1")


def test_the_window_title_follows_the_safety_filter_in_every_world(box):
    w = loads(world_text(safety="enabled = true"), source="sandbox-test.toml")
    sandbox = box(dataclasses.replace(w, name="Three robots"))  # a name that says nothing about safety
    sandbox.run(1)
    assert "safety on" in pygame.display.get_caption()[0]
    tap(pygame.K_s)
    sandbox.run(1)
    caption = pygame.display.get_caption()[0]
    assert "safety OFF" in caption and "safety on" not in caption and "Three robots" in caption
    tap(pygame.K_s)
    sandbox.run(1)
    assert "safety on" in pygame.display.get_caption()[0]


def test_hiding_the_edges_says_so_and_not_that_sensing_is_off(box):
    sandbox = box()
    tap(pygame.K_g)
    sandbox.run(1)
    assert not sandbox.renderer.draw_graph
    assert sandbox.hud.graph_words(sandbox) == "edges hidden"
    assert "sensing goes on" in sandbox.message
    assert sandbox.sim.topology.edge_count == 3  # the robots still sense each other


def test_the_strip_never_shows_minus_zero(box):
    from robotsim.sandbox.hud import signed

    assert signed(-0.004) == "+0.00" and signed(-0.0) == "+0.00" and signed(-0.006) == "-0.01"
    sandbox = box()
    key(pygame.K_UP)
    sandbox.run(1)
    sandbox.drive_speed, sandbox.drive_turn = -1e-4, -2e-3
    assert "v +0.00 m/s, turn +0.00 rad/s" in sandbox.hud.robot_words(sandbox)[1]


def test_a_dragged_robots_trail_does_not_jump_across_the_arena(box):
    sandbox = box()
    tap(pygame.K_g)  # no edges, so only trails could cross the arena between the two places
    sandbox.run(40)  # trails behind every robot
    start = sandbox.sim.poses[0, :2].copy()
    goal = np.array([5.0, 0.6])
    mouse(pygame.MOUSEBUTTONDOWN, pixel(sandbox, 0))
    mouse(pygame.MOUSEMOTION, tuple(sandbox.renderer.world_to_pixel(goal).round().astype(int).tolist()))
    sandbox.run(3)
    mouse(pygame.MOUSEBUTTONUP, tuple(sandbox.renderer.world_to_pixel(goal).round().astype(int).tolist()))
    sandbox.run(12)  # let go: a new trail grows from where it was dropped
    assert np.hypot(*(sandbox.sim.poses[0, :2] - goal)) < 0.3
    img = pygame.surfarray.array3d(sandbox.window).transpose(1, 0, 2).astype(int)
    from robotsim.render.style import ARENA, GRID

    for share in (0.3, 0.5, 0.7):  # along the straight line from where it was to where it went
        x, y = sandbox.renderer.world_to_pixel(start + share * (goal - start)).round().astype(int)
        patch = {tuple(p) for p in img[y - 2:y + 3, x - 2:x + 3].reshape(-1, 3).tolist()}
        assert patch <= {ARENA, GRID}, (share, patch)  # the floor and its grid only


def test_the_key_table_is_the_one_source_of_dispatch_and_help():
    from robotsim.sandbox import CONTROLS, KEY_TABLE
    from robotsim.sandbox.hud import Hud

    codes = [code for row in KEY_TABLE for group, _ in row.bindings for code in group]
    assert len(codes) == len(set(codes))  # no key does two things
    assert CONTROLS == tuple((row.keys, row.words) for row in KEY_TABLE)
    assert all(row.bindings for row in KEY_TABLE if row.keys != "Mouse drag")
    pygame.font.init()
    panel = pygame.Surface((900, 700))
    Hud(900, 700).draw_help(panel)  # drawn from the same table
    assert pygame.transform.average_color(panel)[:3] != (0, 0, 0)


def test_two_digits_typed_quickly_select_robots_above_nine(box):
    rows = "".join(f"\n[[robots]]\nposition = [{0.5 + 0.4 * k:.1f}, {1.0 + 0.5 * (k % 3):.1f}]\n" for k in range(14))
    sandbox = box(world(robots=rows, arena="width = 6.5\nheight = 3.0"))
    tap(pygame.K_1)
    tap(pygame.K_2)
    sandbox.run(1)
    assert int(sandbox.sim.ids[sandbox.selected]) == 12
    tap(pygame.K_3)  # 123 is no robot: a new number starts
    sandbox.run(1)
    assert int(sandbox.sim.ids[sandbox.selected]) == 3
    sandbox.run(60)  # a second later a digit starts afresh
    tap(pygame.K_1)
    sandbox.run(1)
    assert int(sandbox.sim.ids[sandbox.selected]) == 1


def test_sandbox_imports_run_one_way_even_for_type_annotations():
    """keys and hud name what they use of the sandbox through the Controls protocol, never app itself: no
    import circle in the package, counting the imports under TYPE_CHECKING too."""
    import ast

    import networkx as nx

    package = ROOT / "robotsim" / "sandbox"
    imports = nx.DiGraph()
    for path in package.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
                imports.add_edge(path.stem, node.module.split(".")[0])
    assert list(nx.simple_cycles(imports)) == []
    assert imports.has_edge("app", "keys") and imports.has_edge("keys", "controls")


def test_c_and_o_switch_the_camera_marks_and_the_strip_says_what_the_cameras_saw(box):
    camera = loads(world_text() + "\n[robot.camera]\nfov = 120.0\n", source="camera.toml")
    sandbox = box(camera)
    assert sandbox.renderer.cones and not sandbox.renderer.occluded  # a 120-degree camera: cones by default
    tap(pygame.K_c)
    tap(pygame.K_o)
    sandbox.run(1)
    assert not sandbox.renderer.cones and sandbox.renderer.occluded
    assert "blocked lines of sight shown" in sandbox.message
    tap(pygame.K_c)
    sandbox.run(1)
    assert sandbox.renderer.cones and "camera cones shown" in sandbox.message
    sandbox.run(20)
    words = sandbox.hud.graph_words(sandbox)
    edges = sandbox.sim.view.sight.edge_count
    assert words.startswith(f"seen: {edges} edges, ") and "spanning tree" in words
    plain = box()
    assert not plain.renderer.cones
    plain.run(2)
    assert plain.hud.graph_words(plain).startswith("graph")
