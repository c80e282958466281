"""Tests for robotsim.render: layout, transform, robots, trails, graph and markers, all headless."""

from __future__ import annotations

import robotsim.render

robotsim.render.headless()

import numpy as np  # noqa: E402
import pygame  # noqa: E402
import pytest  # noqa: E402
from robotsim.render import (  # noqa: E402
    ARENA,
    OBSTACLE,
    PAGE,
    PALETTE,
    WALL,
    Renderer,
    Scene,
    robot_color,
    scale_bar_length,
    surface_to_array,
)

W, H = 10.0, 8.0  # arena, m


def make(**kw: object) -> Renderer:
    """A small renderer (fast to draw) unless the test asks otherwise."""
    kw.setdefault("width", 640)
    kw.setdefault("height", 480)
    return Renderer(W, H, **kw)  # type: ignore[arg-type]


def frame(r: Renderer, poses: object, radii: object, **kw: object) -> np.ndarray:
    """One frame of a scene given as keywords."""
    return r.frame(Scene(np.asarray(poses), radii, **kw))  # type: ignore[arg-type]


def draw(r: Renderer, poses: object, radii: object, surface: pygame.Surface | None = None,
         **kw: object) -> pygame.Surface:
    """Draw a scene given as keywords onto `surface` (default: the renderer's own)."""
    return r.draw(Scene(np.asarray(poses), radii, **kw), surface)  # type: ignore[arg-type]


def pixel(img: np.ndarray, r: Renderer, xy: tuple[float, float]) -> np.ndarray:
    """The RGB value at a world point."""
    px, py = np.floor(r.world_to_pixel(np.array(xy))).astype(int)
    return img[py, px].astype(int)


def marked(img: np.ndarray, bg: np.ndarray, r: Renderer, xy: tuple[float, float], tol: int = 1) -> bool:
    """Whether anything was drawn within `tol` pixels of a world point (lines land on either pixel row)."""
    px, py = np.floor(r.world_to_pixel(np.array(xy))).astype(int)
    window = np.s_[py - tol:py + tol + 1, px - tol:px + tol + 1]
    return not np.array_equal(img[window], bg[window])


def empty(r: Renderer, time: float = 0.0) -> np.ndarray:
    """A frame with no robots: the background to compare against."""
    return frame(r, np.zeros((0, 3)), np.zeros(0), time=time)


def test_frame_shape_dtype_and_bytes_match_pygame() -> None:
    r = Renderer(W, H)  # default 1280 x 720
    img = frame(r, np.array([[5.0, 4.0, 0.3]]), np.array([0.2]), time=1.0, lines=["disagreement 0.1 m"])
    assert img.shape == (720, 1280, 3) and img.dtype == np.uint8 and img.flags.c_contiguous
    surf = draw(r, np.array([[5.0, 4.0, 0.3]]), np.array([0.2]), time=1.0, lines=["disagreement 0.1 m"])
    ref = np.frombuffer(pygame.image.tobytes(surf, "RGB"), np.uint8).reshape(720, 1280, 3)
    assert np.array_equal(surface_to_array(surf), ref)


def test_robot_colour_at_its_world_position() -> None:
    r = make()
    ids = np.array([3, 7])
    poses = np.array([[2.5, 3.3, 0.0], [7.1, 5.2, 0.0]])
    img = frame(r, poses, np.array([0.3, 0.3]), time=0.0, ids=ids, edges=None)
    # Just below the centre (the heading mark runs along +x from the centre).
    assert tuple(pixel(img, r, (2.5, 3.3 - 0.12))) == robot_color(3)
    assert tuple(pixel(img, r, (7.1, 5.2 - 0.12))) == robot_color(7)
    assert robot_color(3) != robot_color(7)


def test_world_pixel_round_trip_and_fit() -> None:
    r = make(width=800, height=300)
    pts = np.random.default_rng(0).uniform([0, 0], [W, H], size=(50, 2))
    assert np.allclose(r.pixel_to_world(r.world_to_pixel(pts)), pts)
    corners = r.world_to_pixel(np.array([[0.0, 0.0], [W, H]]))
    assert (corners >= 0).all() and (corners[:, 0] <= 800).all() and (corners[:, 1] <= 300).all()
    # Aspect preserved: one metre is the same number of pixels both ways.
    d = r.world_to_pixel(np.array([[1.0, 1.0]])) - r.world_to_pixel(np.array([[0.0, 0.0]]))
    assert np.isclose(d[0, 0], -d[0, 1])


def test_y_up_orientation() -> None:
    r = make()
    bg = empty(r)
    img = frame(r, np.array([[5.0, H - 0.5, 0.0]]), np.array([0.3]), time=0.0)
    rows = np.flatnonzero((img != bg).any(axis=2).any(axis=1))
    assert rows.size and rows.mean() < 480 * 0.35  # near the top of the surface
    img = frame(r, np.array([[5.0, 0.5, 0.0]]), np.array([0.3]), time=0.0)
    rows = np.flatnonzero((img != bg).any(axis=2).any(axis=1))
    assert rows.mean() > 480 * 0.65


@pytest.mark.parametrize("heading, toward", [(0.0, (1, 0)), (np.pi / 2, (0, 1)), (np.pi, (-1, 0))])
def test_heading_mark_points_along_heading(heading: float, toward: tuple[int, int]) -> None:
    r = make()
    c, rad = np.array([5.0, 4.0]), 1.0
    img = frame(r, np.array([[*c, heading]]), np.array([rad]), time=0.0, ids=np.array([0]))
    fill = np.array(robot_color(0))
    ahead = pixel(img, r, tuple(c + 0.6 * rad * np.array(toward)))
    behind = pixel(img, r, tuple(c - 0.6 * rad * np.array(toward)))
    assert np.array_equal(behind, fill)
    assert ahead.sum() < fill.sum() - 60  # the dark mark


def test_trails_appear_fade_and_reset_when_time_goes_back() -> None:
    r = make(trail_seconds=4.0)
    bg = empty(r)
    radius = np.array([0.15])
    for k in range(40):  # 0.1 s steps, moving +x at 0.2 m/s from x = 1
        t = 0.1 * k
        img = frame(r, np.array([[1.0 + 0.2 * t, 2.0, 0.0]]), radius, time=t)
    old, recent = (1.1, 2.0), (1.0 + 0.2 * 3.3, 2.0)
    assert marked(img, bg, r, old)  # trail behind the robot

    def darkest(xy: tuple[float, float]) -> int:
        px, py = np.floor(r.world_to_pixel(np.array(xy))).astype(int)
        return int(img[py - 2:py + 3, px - 2:px + 3].sum(axis=2).min())

    assert darkest(old) > darkest(recent)  # older part is lighter
    img = frame(r, np.array([[8.0, 6.0, 0.0]]), radius, time=0.5)  # time went backwards
    assert not marked(img, bg, r, old, tol=3)
    frame(r, np.array([[1.0, 2.0, 0.0]]), radius, time=1.0)
    r.reset_trails()
    img = frame(r, np.array([[3.0, 2.0, 0.0]]), radius, time=1.1)
    assert not marked(img, bg, r, (2.0, 2.0), tol=3)


def test_trails_follow_ids_across_reordering_and_removal() -> None:
    r = make()
    radius = np.array([0.15, 0.15])
    for k in range(20):
        t = 0.1 * k
        img = frame(r, np.array([[1.0 + 0.3 * t, 2.0, 0], [1.0 + 0.3 * t, 6.0, 0]]), radius, time=t,
                      ids=np.array([4, 9]))
    # Same robots, rows swapped: each id keeps its own trail (no long jump lines between the two paths).
    t = 2.0
    img = frame(r, np.array([[1.6, 6.0, 0], [1.6, 2.0, 0]]), radius, time=t, ids=np.array([9, 4]))
    bg = empty(make(), time=t)
    assert not marked(img, bg, r, (1.3, 4.0), tol=3)
    assert marked(img, bg, r, (1.2, 2.0)) and marked(img, bg, r, (1.2, 6.0))
    # Tinted with id 4's colour: the darkest trail pixel has the palette colour's weakest channel.
    px, py = np.floor(r.world_to_pixel(np.array([1.2, 2.0]))).astype(int)
    window = img[py - 2:py + 3, px - 2:px + 3].reshape(-1, 3).astype(int)
    trail4 = window[window.sum(axis=1).argmin()]
    assert np.argmin(trail4) == np.argmin(robot_color(4))
    # Robot 9 removed: its trail goes with it.
    img = frame(r, np.array([[1.6, 2.0, 0]]), radius[:1], time=2.1, ids=np.array([4]))
    assert not marked(img, bg, r, (1.2, 6.0), tol=3)
    assert marked(img, bg, r, (1.2, 2.0))


def test_edges_are_drawn_between_robots() -> None:
    r = make(trails=False)
    poses = np.array([[2.0, 4.0, 0.0], [8.0, 4.0, 0.0]])
    radii = np.array([0.2, 0.2])
    bg = empty(r)
    mid = (5.0, 4.0)
    img = frame(r, poses, radii, time=0.0, edges=np.array([[0, 1]]))
    assert marked(img, bg, r, mid)
    img = frame(r, poses, radii, time=0.0, edges=None)
    assert not marked(img, bg, r, mid, tol=3)
    off = make(trails=False, draw_graph=False)
    img = frame(off, poses, radii, time=0.0, edges=np.array([[0, 1]]))
    assert not marked(img, bg, off, mid, tol=3)
    with pytest.raises(ValueError, match="edges"):
        frame(r, poses, radii, time=0.0, edges=np.array([[0, 2]]))


def test_directed_edges_get_arrowheads_at_the_receiver() -> None:
    r = make(trails=False)
    poses = np.array([[2.0, 4.0, 0.0], [8.0, 4.0, 0.0]])
    radii = np.array([0.2, 0.2])
    plain = frame(r, poses, radii, time=0.0, edges=np.array([[0, 1]]), directed=False)
    arrow = frame(r, poses, radii, time=0.0, edges=np.array([[0, 1]]), directed=True)
    top, bottom = r.arena_rect.top, r.arena_rect.bottom  # the legend below the arena names the arrow too
    cols = np.flatnonzero((plain != arrow)[top:bottom].any(axis=2).any(axis=0))
    assert cols.size
    x_recv = r.world_to_pixel(np.array([8.0, 4.0]))[0]
    x_send = r.world_to_pixel(np.array([2.0, 4.0]))[0]
    assert np.all(np.abs(cols - x_recv) < np.abs(cols - x_send))
    assert cols.max() < x_recv  # outside the receiver's disc, on the sender's side


def test_leader_selected_and_target_are_distinct() -> None:
    r = make(trails=False)
    poses = np.array([[3.0, 4.0, 0.0], [7.0, 4.0, 0.0]])
    radii = np.array([0.3, 0.3])
    base = frame(r, poses, radii, time=0.0)
    leader = frame(r, poses, radii, time=0.0, leader_mask=np.array([True, False]))
    inside = np.s_[r.arena_rect.top:r.arena_rect.bottom]  # the legend below the arena changes too
    changed = (base != leader)[inside].any(axis=2)
    cx = r.world_to_pixel(np.array([5.0, 4.0]))[0]
    xs = np.flatnonzero(changed.any(axis=0))
    assert xs.size and (xs < cx).all()  # only robot 0 changed
    sel = frame(r, poses, radii, time=0.0, selected=1)
    xs = np.flatnonzero((base != sel)[inside].any(axis=2).any(axis=0))
    assert xs.size and (xs > cx).all()
    tgt = frame(r, poses, radii, time=0.0, target=(5.0, 6.0))
    assert not np.array_equal(pixel(tgt, r, (5.0, 6.0)), pixel(base, r, (5.0, 6.0)))


def test_arena_walls_obstacles_and_text() -> None:
    r = make(obstacles=[(5.0, 4.0, 1.0)], title="demo")
    img = empty(r)
    assert tuple(pixel(img, r, (5.0, 4.0))) == OBSTACLE
    rect = r.arena_rect
    assert tuple(img[rect.centery, rect.left - 1]) == WALL
    assert tuple(img[rect.centery, rect.left + 5]) in (ARENA,) or img[rect.centery, rect.left + 5].min() > 200
    no_walls = make(walls=False)
    img2 = empty(no_walls)
    assert tuple(img2[no_walls.arena_rect.centery, no_walls.arena_rect.left - 3]) == PAGE
    # Text band: lines change pixels above the arena only.
    a = frame(r, np.zeros((0, 3)), np.zeros(0), time=0.0)
    b = frame(r, np.zeros((0, 3)), np.zeros(0), time=0.0, lines=["collisions 3"])
    rows = np.flatnonzero((a != b).any(axis=2).any(axis=1))
    assert rows.size and rows.max() < rect.top


def test_zero_robots_and_many_robots() -> None:
    r = make()
    img = frame(r, np.zeros((0, 3)), np.zeros(0), time=0.0, edges=np.zeros((0, 2), int), directed=True,
                  leader_mask=np.zeros(0, bool))
    assert img.shape == (480, 640, 3)
    big = Renderer(60.0, 40.0)
    rng = np.random.default_rng(1)
    n = 2000
    poses = np.c_[rng.uniform(0, 60, n), rng.uniform(0, 40, n), rng.uniform(-np.pi, np.pi, n)]
    edges = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    for k in range(3):
        img = frame(big, poses, np.full(n, 0.1), time=0.1 * k, edges=edges, directed=True,
                        leader_mask=np.arange(n) < 5)
        poses[:, :2] += 0.05
    assert img.shape == (720, 1280, 3)


def test_draw_onto_given_surface_and_input_checks() -> None:
    r = make()
    surf = pygame.Surface((640, 480))
    out = draw(r, np.array([[5.0, 4.0, 0.0]]), np.array([0.3]), time=0.0, surface=surf)
    assert out is surf
    assert tuple(surf.get_at(tuple(np.floor(r.world_to_pixel(np.array([5.0, 3.9]))).astype(int))))[:3] \
        == robot_color(0)
    scalar = frame(r, np.array([[5.0, 4.0, 0.0]]), 0.3, time=0.0)  # one radius for everybody
    assert np.array_equal(scalar, frame(r, np.array([[5.0, 4.0, 0.0]]), np.array([0.3]), time=0.0))
    with pytest.raises(ValueError, match="surface"):
        draw(r, np.zeros((0, 3)), np.zeros(0), time=0.0, surface=pygame.Surface((100, 100)))
    with pytest.raises(ValueError, match="poses"):
        frame(r, np.zeros((2, 2)), np.zeros(2), time=0.0)
    with pytest.raises(ValueError, match="ids"):
        frame(r, np.zeros((2, 3)), np.zeros(2), time=0.0, ids=np.array([1, 1]))


def test_palette_and_scale_bar() -> None:
    # identities do not repeat every ten robots: the first 256 colours are distinct, and neighbours far apart
    colors = [robot_color(i) for i in range(256)]
    assert len(set(colors)) == 256 and robot_color(0) == robot_color(256)
    assert colors[: len(PALETTE)] == list(PALETTE)
    gaps = [sum(abs(a - b) for a, b in zip(colors[i], colors[i + 1])) for i in range(255)]
    assert min(gaps) > 60
    assert min(sum(abs(a - b) for a, b in zip(colors[i], colors[i + 10])) for i in range(200)) > 20
    assert all(isinstance(v, int) and 0 <= v <= 255 for v in robot_color(np.int64(5)))
    assert len(set(PALETTE)) == len(PALETTE)
    assert scale_bar_length(10.0) == 2.0
    assert scale_bar_length(1.0) == pytest.approx(0.2)
    assert scale_bar_length(3.0) == pytest.approx(0.5)
    assert scale_bar_length(100.0) == pytest.approx(20.0)
    assert scale_bar_length(4.0) == pytest.approx(1.0)


def test_diverged_states_are_skipped_not_fatal() -> None:
    r = make()
    poses = np.array([[np.nan, 1, 0], [1, np.inf, 0], [2, 2, np.nan], [1e12, -1e12, 0], [3, 3, 0], [1e9, 3, 0]])
    radii = np.array([0.2, 0.2, 0.2, 0.2, 0.2, 1e3])
    edges = np.array([[0, 1], [2, 3], [3, 4], [4, 0], [4, 5]])
    for k in range(3):
        img = frame(r, poses, radii, time=0.1 * k, edges=edges, directed=True, selected=4,
                      target=(np.nan, 1.0), leader_mask=np.ones(6, bool), ids=np.arange(6) + 10)
    assert tuple(pixel(img, r, (3.0, 3.0 - 0.1))) == robot_color(14)


def test_trails_can_be_switched_on_later_and_subsurfaces_convert() -> None:
    r = make(trails=False)
    bg = empty(make())
    r.trails = True  # the sandbox's T key
    for k in range(10):
        img = frame(r, np.array([[1.0 + 0.2 * k, 2.0, 0.0]]), np.array([0.15]), time=0.1 * k)
    assert marked(img, bg, r, (1.3, 2.0))
    surf = draw(r, np.zeros((0, 3)), np.zeros(0), time=2.0)
    sub = surf.subsurface((13, 7, 100, 50))
    ref = np.frombuffer(pygame.image.tobytes(sub, "RGB"), np.uint8).reshape(50, 100, 3)
    assert np.array_equal(surface_to_array(sub), ref)


# ---------------------------------------------------------------------- labels, legend, ticks, text band, tiny


def test_font_is_dejavu_from_matplotlib_without_importing_it() -> None:
    import subprocess
    import sys

    from robotsim.render import font_path

    assert font_path().endswith("DejaVuSans.ttf") and font_path(mono=True).endswith("DejaVuSansMono.ttf")
    probe = ("import sys, robotsim.render as r; r.Renderer(4, 3, width=320, height=240); "
             "print(r.font_path() is not None, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.split()[-2:] == ["True", "False"]  # found by find_spec; matplotlib itself never imported
    pygame.font.init()
    mono = pygame.font.Font(font_path(mono=True), 20)
    assert len({mono.size(d)[0] for d in "0123456789.-"}) == 1  # tabular digits


def test_robot_numbers_are_drawn_by_default_for_few_robots_and_switchable() -> None:
    poses = np.array([[3.0, 4.0, 0.0], [7.0, 4.0, 0.0]])
    radii = np.array([0.3, 0.3])
    ids = np.array([4, 17])
    auto, off = make(trails=False), make(trails=False, labels=False)
    a = frame(auto, poses, radii, time=0.0, ids=ids)
    b = frame(off, poses, radii, time=0.0, ids=ids)
    for xy, i in zip(poses[:, :2], ids):
        box = auto.label_rect(xy, 0.3, int(i))
        patch_a, patch_b = a[box.top:box.bottom, box.left:box.right], b[box.top:box.bottom, box.left:box.right]
        assert not np.array_equal(patch_a, patch_b)
        assert (patch_a.astype(int).sum(axis=2) < 450).sum() >= 6  # dark glyph pixels where the number goes
    # different numbers draw different glyphs at the same place
    c = frame(auto, poses, radii, time=0.0, ids=np.array([4, 18]))
    box = auto.label_rect(poses[1, :2], 0.3, 17)
    assert not np.array_equal(a[box.top:box.bottom, box.left:box.right], c[box.top:box.bottom, box.left:box.right])
    # beyond LABELS_AUTO_MAX robots they are off unless asked for
    from robotsim.render import LABELS_AUTO_MAX

    n = LABELS_AUTO_MAX + 1
    many = np.c_[np.linspace(1, 9, n), np.full(n, 4.0), np.zeros(n)]
    plain = frame(make(trails=False, labels=False), many, np.full(n, 0.05), time=0.0)
    assert np.array_equal(frame(make(trails=False), many, np.full(n, 0.05), time=0.0), plain)
    forced = frame(make(trails=False, labels=True), many, np.full(n, 0.05), time=0.0)
    assert not np.array_equal(forced, plain)


def _footer(img: np.ndarray, r: Renderer) -> np.ndarray:
    return img[r.view.footer_y:r.view.footer_y + r.view.small_h, : r.view.legend_right]  # left of the scale bar


def test_legend_names_each_mark_drawn() -> None:
    r = make()
    poses = np.array([[3.0, 4.0, 0.0], [7.0, 4.0, 0.0]])
    radii = np.array([0.3, 0.3])
    ink = lambda img: int((_footer(img, r).astype(int).sum(axis=2) < 500).sum())  # noqa: E731
    none = frame(r, np.zeros((0, 3)), np.zeros(0), time=0.0)
    assert ink(none) == 0 and r.legend_shown == ()
    robots = frame(r, poses, radii, time=0.0)
    assert ink(robots) > 0 and r.legend_shown == ("robot",)
    frame(r, poses, radii, time=0.0, edges=np.array([[0, 1]]), directed=True)
    assert r.legend_shown == ("robot", "directed edge")
    path = np.c_[np.linspace(1, 9, 20), np.full(20, 2.0)]
    every = frame(r, poses + [0.1, 0, 0], np.array([0.3, 0.002]), time=0.5, edges=np.array([[0, 1]]),
                    leader_mask=np.array([True, False]), selected=1, target=(5.0, 2.0), reference=path,
                    reference_now=8)
    # every mark on the frame is named, even at 640 px wide (the legend's font shrinks to fit)
    assert set(r.legend_shown) == {"robot", "tiny", "leader", "selected", "trail", "edge", "reference", "target"}
    assert ink(every) > ink(robots)
    assert marked(every, robots, r, (1.0 + 8 * 8 / 19, 2.0))  # the present reference point


def test_target_is_drawn_on_top_with_its_coordinates() -> None:
    r = make(trails=False)
    covering = np.array([[5.0, 4.0, 0.0]])
    img = frame(r, covering, np.array([0.4]), time=0.0, target=(5.0, 4.0))
    assert tuple(pixel(img, r, (5.0, 4.0))) != robot_color(0)  # not hidden by the robot on it
    bare = frame(r, covering, np.array([0.4]), time=0.0)
    diff = (img != bare).any(axis=2)
    rows = np.flatnonzero(diff.any(axis=1))
    below = r.world_to_pixel(np.array([5.0, 4.0]))[1] + 0.4 * r.scale
    assert rows.max() > below  # the coordinate label, clear of the robot sitting on the point


def test_target_label_covers_no_robot_nor_robot_number_in_a_tight_cluster() -> None:
    """In a packed cluster around the predicted point its coordinates move out until they cover no robot and
    no robot's number (drawn right below the cross they covered the robot sitting below it)."""
    r = make(trails=False)
    centre = np.array([5.0, 4.0])
    ring = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    poses = np.c_[centre[0] + 0.62 * np.cos(ring), centre[1] + 0.62 * np.sin(ring), ring]
    radii = np.full(len(poses), 0.3)
    ids = np.arange(len(poses)) + 10
    img = frame(r, poses, radii, time=0.0, target=centre, ids=ids)
    boxes = list(r.numbers.shown.values())  # where this frame put the robots' numbers
    assert len(boxes) + r.numbers.hidden == len(poses)
    bare = frame(r, poses, radii, time=0.0, ids=ids)
    changed = (img != bare).any(axis=2)
    cx, cy = r.world_to_pixel(centre)
    cross = max(5.0, 0.011 * min(r.width, r.height)) + 4
    ys, xs = np.nonzero(changed)
    far = np.hypot(xs - cx, ys - cy) > cross
    assert far.sum() > 30  # the coordinates are drawn somewhere
    for (px, py), rad in zip(r.world_to_pixel(poses[:, :2]), radii * r.scale):
        disc = np.hypot(xs - px, ys - py) < rad - 1
        # only the thin line from the cross to its label may cross a robot
        assert (disc & far).sum() <= 2 * rad
    discs = [pygame.Rect(round(px - rad), round(py - rad), round(2 * rad), round(2 * rad))
             for (px, py), rad in zip(r.world_to_pixel(poses[:, :2]), radii * r.scale)]
    label = r.target_label_rect(centre, boxes + discs)
    assert label.collidelist(boxes + discs) == -1
    ys_in = (ys >= label.top) & (ys < label.bottom) & (xs >= label.left) & (xs < label.right)
    assert ys_in.sum() > 30  # ... and it is where the frame drew the coordinates


def test_ticks_in_metres_on_the_arena_edges() -> None:
    from robotsim.render.viewport import tick_texts

    r = make()
    img = empty(r)
    rect = r.arena_rect
    under = img[rect.bottom + r.view.wall_px + 1: rect.bottom + r.view.wall_px + r.view.tick_px + r.view.small_h, rect.left:rect.right]
    left_of = img[rect.top:rect.bottom, : rect.left - r.view.wall_px - 1]
    assert (under.sum(axis=2) < 500).sum() > 20 and (left_of.sum(axis=2) < 500).sum() > 20
    assert tick_texts([0.0, 2.0, 4.0]) == ["0", "2", "4 m"]
    # the scale bar is beside the arena (in the footer right under it), not in the title band
    bar_rows = np.flatnonzero((img[:, rect.right - 3].astype(int).sum(axis=1) < 500))
    assert bar_rows.size and (bar_rows >= rect.top - r.view.wall_px).all()  # nothing above the arena
    assert bar_rows.max() > rect.bottom + r.view.wall_px + r.view.tick_px


def test_text_band_slots_never_move_whatever_the_numbers() -> None:
    from robotsim.render import Slot, format_quantity

    r = make(title="demo")
    def band(t: float, values: tuple[str, str, str]) -> np.ndarray:
        img = frame(r, np.zeros((0, 3)), np.zeros(0), time=t,
                      metrics=[Slot("N", values[0], 6), Slot("disagreement", values[1], 10),
                               Slot("edges", values[2], 7)])
        top = r.view.band_top
        return img[top:top + r.view.info_h]

    a = band(1.0, ("6", format_quantity(0.5, "m"), "8"))
    b = band(123.45, ("10000", format_quantity(1.2345e-7, "m"), "62680"))
    # every slot's label is at the same pixel columns, and each value ends at the same right edge
    font, places = r.band.layout([Slot("t", "", 9), Slot("N", "", 6), Slot("disagreement", "", 10),
                                   Slot("edges", "", 7)])
    for x, right, width in places:
        label = np.s_[:, x:right - width]
        assert np.array_equal(a[label], b[label])
        ink_a = np.flatnonzero((a[:, right - width:right].sum(axis=2) < 500).any(axis=0))
        ink_b = np.flatnonzero((b[:, right - width:right].sum(axis=2) < 500).any(axis=0))
        assert ink_a.max() == ink_b.max() or abs(int(ink_a.max()) - int(ink_b.max())) <= 1
    assert len(format_quantity(-1.2345e-12, "rad")) <= 13 and format_quantity(None) == "-"
    assert b.shape[0] == r.view.info_h  # still one row: nothing dropped onto the arena
    # an overlong value widens its slot once and for good: the next short value does not move things back
    long = band(2.0, ("6", "123456789012 m", "8"))
    after = band(3.0, ("6", format_quantity(0.5, "m"), "8"))
    assert r.band.widest["disagreement"] == 14
    edges_label = lambda img: np.flatnonzero((img.sum(axis=2) < 500).any(axis=0)).max()  # noqa: E731
    assert edges_label(long) == edges_label(after)
    assert r.arena_rect.top > r.view.band_top + r.view.info_h


def test_tiny_robots_get_a_minimum_size_with_their_true_size_inside() -> None:
    r = make(trails=False)
    assert 0.005 * r.scale < r.view.min_robot_px  # 5 mm robots are below a pixel or two here
    img = frame(r, np.array([[5.0, 4.0, 0.0]]), np.array([0.005]), time=0.0)
    bg = empty(r)
    cx, cy = r.world_to_pixel(np.array([5.0, 4.0]))
    inside = np.s_[r.arena_rect.top:r.arena_rect.bottom, r.arena_rect.left:r.arena_rect.right]
    changed = (img != bg)[inside].any(axis=2)
    # the marker covers most of a disc of min_robot_px, far more than the 5 mm body would
    assert changed.sum() >= 0.6 * np.pi * r.view.min_robot_px**2
    centre = img[int(cy), int(cx)].astype(int)
    rim = img[int(cy), int(cx + r.view.min_robot_px - 1.5)].astype(int)
    assert centre.sum() < rim.sum()  # the true-size body is the darker dot in the middle


def test_scene_gives_units_and_the_leaders_reference_path() -> None:
    from robotsim.config import load
    from robotsim.scene import scene_of
    from robotsim.simulation import Simulation

    sim = Simulation(load("showcase_figure_eight"), record=False)
    for _ in range(100):
        sim.step()
    scene = scene_of(sim)
    reference, now = scene.reference, scene.reference_now
    assert reference.ndim == 2 and reference.shape[1] == 2 and 0 < now < len(reference) - 1
    track = sim.law.reference
    assert np.allclose(reference[now], track(sim.time)[0], atol=0.1)
    span = max(5.0, sim.world.render.trail_seconds)
    assert np.allclose(reference[-1], track(sim.time + span)[0])  # drawn ahead ...
    assert np.allclose(reference[0], track(0.0)[0])  # ... and behind, from t = 0 at the start
    values = {slot.label: slot.value for slot in scene.metrics}
    assert values["disagreement"].endswith(" m") and values["min clearance"].endswith("cm")
    heading = Simulation(load("paper_fig5_leader_follower"), record=False)
    assert scene_of(heading).metrics[1].value.endswith(" rad")  # the law's quantity is an angle
    rendezvous = scene_of(Simulation(load("paper_fig9_rendezvous"), record=False))
    assert rendezvous.reference is None and rendezvous.target is not None


# ---------------------------------------------------------------------- frames a talk can use


def test_numbers_in_a_packed_cluster_cover_no_robot_nor_each_other_and_the_legend_says_when_some_are_hidden() -> None:
    r = make(trails=False)
    centre = np.array([5.0, 4.0])
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.c_[centre + (12 * 0.25 / (2 * np.pi)) * np.c_[np.cos(angles), np.sin(angles)], angles]
    grid = np.array([(4.0 + 0.25 * i + 0.125 * (j % 2), 3.4 + 0.22 * j, 0.0) for j in range(5) for i in range(6)])
    for ring in (ring, grid):  # a ring of touching robots, then a packed crowd
        count = len(ring)
        frame(r, ring, 0.12, time=0.0, ids=np.arange(count) + 3)
        shown = r.numbers.shown
        assert len(shown) + r.numbers.hidden == count and len(shown) >= count // 3
        boxes = list(shown.values())
        assert all(a.collidelist([b for b in boxes if b is not a]) == -1 for a in boxes)  # no two overlap
        centres = r.world_to_pixel(ring[:, :2])
        rad = 0.12 * r.scale
        for box in boxes:  # and none covers a robot: the box's nearest point is outside every disc
            nx = np.clip(centres[:, 0], box.left, box.right)
            ny = np.clip(centres[:, 1], box.top, box.bottom)
            assert (np.hypot(nx - centres[:, 0], ny - centres[:, 1]) >= rad - 0.5).all()
        assert ("crowded" in r.legend_shown) == (r.numbers.hidden > 0)
    assert r.numbers.hidden > 0  # the tight crowd has more robots than room for numbers
    # two robots nearly touching (future_delay's 0 and 1): both numbers drawn, apart
    pair = np.array([[5.0, 4.0, 0.0], [5.18, 4.02, 0.0]])
    frame(r, pair, 0.08, time=0.0)
    assert set(r.numbers.shown) == {0, 1} and not r.numbers.shown[0].colliderect(r.numbers.shown[1])


def test_driven_points_that_meet_at_the_predicted_point_stay_visible_on_its_cross() -> None:
    r = make(trails=False)
    poses = np.array([[4.0, 4.0, 0.0], [6.0, 4.0, np.pi], [5.0, 5.0, -np.pi / 2]])
    meet = (5.0, 4.0)
    points = np.array([meet] * 3)
    img = frame(r, poses, 0.2, time=0.0, points=points, target=meet)
    at = tuple(pixel(img, r, meet))
    assert at in {robot_color(i) for i in range(3)} or at == (28, 31, 36)  # a driven point (or its rim), not the cross
    cross_only = frame(r, poses, 0.2, time=0.0, target=meet)
    assert tuple(pixel(cross_only, r, meet)) != at
    # each body is joined to its driven point by a thin line in its colour
    between = (4.5, 4.0)
    assert not np.array_equal(pixel(img, r, between), pixel(cross_only, r, between))


def test_edges_of_robots_in_a_row_bow_into_arcs_and_neighbours_stay_straight() -> None:
    r = make(trails=False)
    row = np.c_[np.arange(1.0, 7.0), np.full(6, 4.0), np.zeros(6)]
    bare = frame(r, row, 0.1, time=0.0)
    chain = np.array([[0, 1], [1, 2]])
    both = frame(r, row, 0.1, time=0.0, edges=np.r_[chain, [[0, 2]]])  # 0-2 would lie on top of 0-1 and 1-2
    only = frame(r, row, 0.1, time=0.0, edges=chain)
    above = (2.0, 4.0 + 0.22 * 2.0)  # the arc's top, over robot 1 (the arena's centre is above the row)
    assert marked(both, bare, r, above, tol=3) and not marked(only, bare, r, above, tol=3)
    assert marked(only, bare, r, (1.5, 4.0)) and not marked(only, bare, r, (1.5, 4.0 + 0.22), tol=3)
    # an edge that crosses a robot but lies along no other edge stays straight
    alone = frame(r, row, 0.1, time=0.0, edges=np.array([[0, 2]]))
    assert marked(alone, bare, r, (1.5, 4.0)) and not marked(alone, bare, r, above, tol=3)


def test_the_text_band_does_not_move_when_a_number_widens() -> None:
    """Fig. 5's disagreement falls to 1.46e-09 rad: the fields after it keep their pixels."""
    import dataclasses

    from robotsim.config import load
    from robotsim.scene import make_renderer, scene_of
    from robotsim.simulation import Simulation

    sim = Simulation(load("paper_fig5_leader_follower"), record=False)
    r = make_renderer(sim.world, 640, 368)
    scene = scene_of(sim)
    wide = [s._replace(value="1.46e-09 rad") if s.label == "disagreement" else s for s in scene.metrics]
    a = r.frame(scene)
    b = r.frame(dataclasses.replace(scene, metrics=wide))
    font, places = r.band.layout(r.band.slots(scene.time, scene.metrics))
    edges_label = places[3][0]  # the slot after the disagreement
    band = np.s_[r.view.band_top:r.view.band_top + r.view.info_h, edges_label:]
    assert np.array_equal(a[band], b[band])
    from robotsim.render import format_quantity

    for slot in scene.metrics:  # every slot reserves its widest value
        unit = slot.value.split(" ")[-1] if " " in slot.value else ""
        assert len(format_quantity(-1.23e-12, unit)) <= slot.chars or not unit


def test_importing_the_drawing_code_sets_nothing_and_headless_is_explicit() -> None:
    import os
    import subprocess
    import sys

    probe = ("import os, robotsim.render, robotsim.scene, robotsim.sandbox, robotsim.render.compositor; "
             "print(sorted(k for k in os.environ if k.startswith(('SDL_', 'PYGAME_')))); "
             "robotsim.render.headless(); "
             "print(sorted(k for k in os.environ if k.startswith(('SDL_', 'PYGAME_'))))")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SDL_", "PYGAME_"))}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=env)
    lines = out.stdout.strip().splitlines()
    assert lines[-2] == "[]"
    assert lines[-1] == "['PYGAME_HIDE_SUPPORT_PROMPT', 'SDL_AUDIODRIVER', 'SDL_VIDEODRIVER']"


def test_the_legend_keeps_its_compact_words_once_a_frame_needed_them() -> None:
    """Marks that come and go (numbers hidden in a crowd) must not make the legend's words flicker."""
    r = make(trails=False)
    poses = np.array([[3.0, 4.0, 0.0], [7.0, 4.0, 0.0]])
    path = np.c_[np.linspace(1, 9, 20), np.full(20, 2.0)]
    legend = np.s_[r.view.footer_y:r.view.footer_y + r.view.small_h, :]
    plain = frame(r, poses, 0.3, time=0.0, edges=np.array([[0, 1]]))[legend]
    frame(r, poses + [0.1, 0, 0], np.array([0.3, 0.002]), time=0.5, edges=np.array([[0, 1]]),
          leader_mask=np.array([True, False]), selected=1, target=(5.0, 2.0), reference=path, reference_now=8)
    again = frame(r, poses, 0.3, time=1.0, edges=np.array([[0, 1]]))[legend]
    assert r.legend_shown == ("robot", "edge")
    assert not np.array_equal(plain, again)  # the short words the busy frame needed, not the long ones again
    assert np.array_equal(again, frame(r, poses, 0.3, time=1.5, edges=np.array([[0, 1]]))[legend])


def test_a_camera_cone_tints_what_lies_ahead_inside_its_opening_and_range() -> None:
    r = make(trails=False, labels=False)
    poses = np.array([[5.0, 4.0, 0.0]])  # facing +x
    radii = np.array([0.2])
    bg = frame(r, poses, radii)
    img = frame(r, poses, radii, fov=np.array([np.radians(90.0)]), camera_range=np.array([3.0]))
    assert set(r.legend_shown) == {"cone", "robot"}
    ahead, edge_in, beyond = (7.0, 4.0), (7.0, 5.6), (8.5, 4.0)  # 2 m ahead; 38.7 deg off axis; 3.5 m ahead
    behind, outside = (3.0, 4.0), (6.0, 5.5)  # 2 m behind; 56 deg off the heading, within range
    for point in (ahead, edge_in):
        assert marked(img, bg, r, point, tol=0), point
        tint = pixel(img, r, point)
        assert (tint < 255).any() and (tint > 200).all(), tint  # a pale tint, not paint
    for point in (behind, outside, beyond):
        assert not marked(img, bg, r, point, tol=1), point
    # the cone turns with the heading
    turned = frame(r, poses + [0.0, 0.0, np.pi], radii, fov=np.array([np.radians(90.0)]),
                   camera_range=np.array([3.0]))
    assert marked(turned, bg, r, behind, tol=0) and not marked(turned, bg, r, ahead, tol=1)
    # switched off, or an all-round camera with no range: nothing drawn
    r.cones = False
    assert np.array_equal(frame(r, poses, radii, fov=np.array([1.0]), camera_range=np.array([3.0])), bg)
    r.cones = True
    assert np.array_equal(frame(r, poses, radii, fov=np.array([2 * np.pi]), camera_range=np.array([np.inf])), bg)
    # an all-round camera with a range is a disc of that range
    disc = frame(r, poses, radii, fov=np.array([2 * np.pi]), camera_range=np.array([3.0]))
    assert marked(disc, bg, r, behind, tol=0) and not marked(disc, bg, r, beyond, tol=1)


def test_a_camera_without_a_range_reaches_the_arena_edge_and_no_further() -> None:
    r = make(trails=False, labels=False)
    poses, radii = np.array([[1.0, 4.0, 0.0]]), np.array([0.2])
    bg = frame(r, poses, radii)
    img = frame(r, poses, radii, fov=np.array([0.6]), camera_range=None)
    assert marked(img, bg, r, (9.8, 4.0), tol=0)
    right = int(r.arena_rect.right)
    assert np.array_equal(img[:, right + 2:], bg[:, right + 2:])  # clipped at the arena


def test_blocked_lines_of_sight_are_dashed_on_request_and_seen_edges_get_arrows() -> None:
    r = make(trails=False, labels=False, occluded=True)
    poses = np.array([[2.0, 4.0, 0.0], [5.0, 4.0, 0.0], [8.0, 4.0, np.pi]])
    radii = np.full(3, 0.3)
    bg = frame(r, poses, radii)
    # 0 sees 1 (an arrow into 0); 0's line of sight to 2 is blocked by 1: dashed 0 .. 2 on the far side of 1
    img = frame(r, poses, radii, edges=np.array([[1, 0]]), directed=True, occluded=np.array([[2, 0]]))
    assert set(r.legend_shown) == {"robot", "occluded", "directed edge"}
    y = int(round(r.world_to_pixel(np.array([6.5, 4.0]))[1]))
    x0, x1 = (int(round(v)) for v in (r.world_to_pixel(np.array([5.4, 4.0]))[0],
                                       r.world_to_pixel(np.array([7.6, 4.0]))[0]))
    row = (img[y - 1:y + 2, x0:x1] != bg[y - 1:y + 2, x0:x1]).any(axis=(0, 2))
    assert 0.3 < row.mean() < 0.8  # dashes and gaps, not a solid line
    from robotsim.render.style import OCCLUDED

    assert any(tuple(img[yy, xx]) == OCCLUDED for yy in range(y - 1, y + 2) for xx in range(x0, x1))
    # off by default
    plain = make(trails=False, labels=False)
    off = frame(plain, poses, radii, occluded=np.array([[2, 0]]))
    assert np.array_equal(off, frame(plain, poses, radii)) and plain.legend_shown == ("robot",)
    with pytest.raises(ValueError, match="occluded"):
        frame(r, poses, radii, occluded=np.array([[0, 3]]))


def test_many_cones_draw_quickly_enough_to_be_drawn_at_all() -> None:
    r = make(trails=False, labels=False)
    rng = np.random.default_rng(0)
    n = 2000
    poses = np.c_[rng.uniform(0.5, 9.5, n), rng.uniform(0.5, 7.5, n), rng.uniform(-np.pi, np.pi, n)]
    img = frame(r, poses, np.full(n, 0.03), fov=np.full(n, 2.0), camera_range=np.full(n, 0.5))
    assert "cone" in r.legend_shown and img.shape == (480, 640, 3)


def test_a_camera_worlds_frame_shows_the_cones_and_only_the_edges_the_cameras_saw() -> None:
    from robotsim.config import loads
    from robotsim.scene import make_renderer, scene_of
    from robotsim.simulation import Simulation

    from conftest import world_text

    # three robots in a row facing +x, 120-degree cameras with line of sight, on a complete graph: 0 sees 1,
    # 1 sees 2, 2 sees no one (both behind it), and 0's view of 2 is blocked by 1
    robots = "".join(f"\n[[robots]]\nposition = [{x}, 2.0]\nheading = 0.0\n" for x in (1.0, 3.0, 5.0))
    text = world_text(robots=robots, safety="enabled = false", render="width = 640\nheight = 480\noccluded = true")
    world = loads(text + "\n[robot.camera]\nfov = 120.0\nline_of_sight = true\n", source="cameras.toml")
    sim = Simulation(world, record=False)
    assert scene_of(sim.view).edges is None  # nothing measured before the first step
    sim.step()
    scene = scene_of(sim.view)
    assert scene.directed and sorted(map(tuple, scene.edges.tolist())) == [(1, 0), (2, 1)]
    assert scene.occluded.tolist() == [[2, 0]]
    np.testing.assert_allclose(scene.fov, np.radians(120.0))
    assert {slot.label: slot.value for slot in scene.metrics}["edges"] == "2"
    renderer = make_renderer(world, 640, 480)
    img = renderer.frame(scene)
    assert {"cone", "occluded", "directed edge"} <= set(renderer.legend_shown)
    # behind robot 0 (outside every cone) the floor is bare; ahead of robot 2 it is tinted
    from robotsim.render.style import GRID

    assert tuple(pixel(img, renderer, (0.4, 2.0))) in (ARENA, GRID)
    assert tuple(pixel(img, renderer, (5.8, 2.3))) not in (ARENA, GRID)
