"""The sensing worlds (worlds/sensing_*.toml) show what their comments claim, in numbers, and the rendezvous
law's search turn (`search_turn_rate`) copes with a robot that measures no one."""

import numpy as np
import pytest
from robotsim.config import load, loads
from robotsim.laws import check_law, find
from robotsim.simulation import Simulation

from conftest import WORLDS, world_text

# Robots 0 and 1 within sensing range of each other, robot 2 beyond it: robot 2 measures no one.
ISOLATED = dict(
    robot="radius = 0.05\nmax_speed = 0.5\nmax_turn_rate = 4.0",
    sim="dt = 0.01\nduration = 2.0",
    sensing="range = 1.5",
    robots="\n[[robots]]\nposition = [1.0, 1.0]\n[[robots]]\nposition = [2.0, 1.5]\nheading = 1.0\n"
           "[[robots]]\nposition = [5.0, 3.0]\nheading = -2.0\n",
)


def isolated_run(search: float, safety: bool, seconds: float = 1.0) -> np.ndarray:
    """Poses (N, 3) after `seconds` of the ISOLATED world with `search_turn_rate = search` rad/s."""
    controller = f'kind = "rendezvous"\ngain = 1.0\nsearch_turn_rate = {search}'
    world = loads(world_text(controller=controller, safety=f"enabled = {str(safety).lower()}", **ISOLATED))
    sim = Simulation(world, record=False)
    sim.run(duration=seconds)
    return np.array(sim.poses)


@pytest.mark.parametrize("safety", [False, True])
def test_a_robot_that_measures_no_one_turns_in_place_at_the_declared_rate(safety):
    still = isolated_run(0.0, safety)
    turning = isolated_run(1.5, safety)
    assert still[2] == pytest.approx([5.0, 3.0, -2.0], abs=1e-9)  # without the search it waits
    assert turning[2, :2] == pytest.approx([5.0, 3.0], abs=2e-3)  # in place
    turned = np.angle(np.exp(1j * (turning[2, 2] - (-2.0))))
    assert turned == pytest.approx(1.5 * 1.0, abs=0.05)  # 1.5 rad/s for 1 s, counter-clockwise
    # robots that measure a neighbour run rendezvous exactly as without the search
    np.testing.assert_array_equal(turning[:2], still[:2])
    assert np.hypot(*(turning[0, :2] - [1.0, 1.0])) > 0.05  # and they did move


def test_the_search_turn_is_capped_by_the_robots_turn_rate():
    turning = isolated_run(10.0, False, seconds=0.5)  # max_turn_rate = 4 rad/s
    turned = np.angle(np.exp(1j * (turning[2, 2] - (-2.0))))
    assert turned == pytest.approx(4.0 * 0.5, abs=0.05)


def test_the_search_turn_is_a_validated_parameter_with_a_unit():
    law = find("rendezvous")
    (parameter,) = [p for p in law.parameters if p.name == "search_turn_rate"]
    assert (parameter.unit, parameter.default) == ("rad/s", 0.0)
    with pytest.raises(Exception, match="controller.search_turn_rate"):
        loads(world_text(controller='kind = "rendezvous"\nsearch_turn_rate = -1.0'))


@pytest.mark.parametrize("name", ["paper_fig9_rendezvous", "crowd_rendezvous"])  # safety off, on
def test_the_search_law_keeps_the_law_contract(name):
    text = (WORLDS / f"{name}.toml").read_text()
    world = loads(text.replace('kind = "rendezvous"', 'kind = "rendezvous"\nsearch_turn_rate = 2.0', 1))
    assert world.controller.params["search_turn_rate"] == 2.0
    assert check_law(find(world.controller.kind, world.source), world) == []


def test_the_search_world_law_keeps_the_law_contract():
    world = load(WORLDS / "sensing_fov_search.toml")
    assert world.controller.params["search_turn_rate"] == 1.0
    assert check_law(find(world.controller.kind, world.source), world) == []


def summary_of(name: str, **overrides) -> dict:
    """The run summary (a dict) of the shipped world NAME with key-path `overrides` (as `--set` gives them)."""
    return Simulation(load(WORLDS / f"{name}.toml", overrides=overrides)).run().summary.to_dict()


def test_per_robot_latency_under_its_margin_meets_and_past_it_oscillates():
    world = load(WORLDS / "sensing_latency_margin.toml")
    delays = np.asarray(world.robots.delay)
    assert len(set(np.round(delays, 6))) == world.robots.count  # each robot its own latency
    assert delays.min() >= 0.05 and delays.max() <= 0.35
    under = summary_of("sensing_latency_margin")
    kappa = under["delay_scale_bound"]
    assert 1.2 < kappa < 2.0  # under the margin, not far under it
    assert under["converged"] and under["measured_rate_late"] < -0.5  # 1/s: ln(disagreement) falls
    scale = 1.1 * kappa  # every latency 10 % past the margin (both bounds scaled: each draw scales with them)
    over = summary_of("sensing_latency_margin", **{"robots[0].delay": [0.05 * scale, 0.35 * scale]})
    assert over["delay_scale_bound"] == pytest.approx(1 / 1.1, abs=0.03)
    assert not over["converged"]
    assert over["measured_rate_late"] > 0.0  # the disagreement grows


def test_check_warns_of_per_robot_latencies_past_their_margin_and_not_under_it():
    from robotsim.theory import parameter_warnings

    assert parameter_warnings(load(WORLDS / "sensing_latency_margin.toml")) == []  # no uniform-delay bound misread
    (warning,) = parameter_warnings(load(WORLDS / "sensing_latency_margin.toml",
                                         overrides={"robots[0].delay": [0.1, 0.7]}))
    assert "the robots' delays (up to" in warning and "stable while scaled by less than 0.7" in warning


class Watch:
    """An observer: which robots measured someone over the run, and the measured and occluded edge counts
    per control step (StateView.sight: the edges measured after cone, occlusion and loss, and the in-range,
    in-cone edges a body blocked)."""

    def __init__(self, count: int) -> None:
        self.measured_someone = np.zeros(count, dtype=bool)
        self.edges: list[int] = []
        self.occluded: list[int] = []

    def __call__(self, view) -> None:
        sight = view.sight
        if sight is None or not view.steps:  # before the first step nothing was measured yet
            return
        self.measured_someone[sight.receiver] = True
        self.poses = np.array(view.poses)
        self.edges.append(len(sight.receiver))
        self.occluded.append(len(sight.occluded_receiver))


def watched_run(name: str, **overrides):
    """(summary dict, Watch) of the shipped world NAME run to its duration with `overrides`."""
    world = load(WORLDS / f"{name}.toml", overrides=overrides)
    watch = Watch(world.robots.count)
    summary = Simulation(world).run(observers=[watch]).summary.to_dict()
    return summary, watch


def test_a_120_degree_camera_leaves_the_robots_facing_away_blind_and_the_group_apart():
    world = load(WORLDS / "sensing_fov_fails.toml")
    start = np.array(world.robots.positions)
    summary, watch = watched_run("sensing_fov_fails")
    assert not summary["converged"]
    never = set(np.flatnonzero(~watch.measured_someone).tolist())
    assert never <= {5, 6, 7} and len(never) >= 2  # outer robots that never measured anyone in 30 s
    assert watch.measured_someone[:5].all()  # the inner five see each other
    assert summary["measured_graph"]["spanning_tree_fraction"] == 0.0  # no robot's information reaches all
    assert summary["measured_graph"]["blind_fraction"] > 0.3  # of robots measured no one, on average
    final = np.array(watch.poses)
    assert np.hypot(*(final[5:, :2] - start[5:]).T).max() < 0.05  # the outer three never moved: stubborn roots
    assert summary["robot_contacts"] == 0  # the ring keeps them apart whatever the camera sees


def test_the_search_turn_copes_with_the_120_degree_camera():
    summary, watch = watched_run("sensing_fov_search")
    assert summary["converged"], summary["convergence"]
    assert summary["convergence_time"] < 15.0  # s, of 30
    assert watch.measured_someone.all()
    assert summary["measured_graph"]["spanning_tree_fraction"] > 0.8  # 0.947
    assert summary["measured_graph"]["blind_fraction"] < 0.05
    assert np.hypot(*np.subtract(summary["final_meeting_point"], [4.0, 4.0])) < 0.2  # m, around the centre
    assert summary["robot_contacts"] == 0


def strongly_connected(count: int, receiver: np.ndarray, sender: np.ndarray) -> bool:
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import connected_components

    graph = coo_array((np.ones(len(receiver)), (sender, receiver)), shape=(count, count))
    return connected_components(graph, directed=True, connection="strong")[0] == 1


def test_occlusion_in_a_crowd_hides_most_edges_and_the_crowd_still_meets():
    runs = {}
    for line_of_sight in (True, False):
        world = load(WORLDS / "sensing_occlusion_crowd.toml", overrides={"robot.camera.line_of_sight": line_of_sight})
        watch, connected = Watch(world.robots.count), []

        def observe(view, watch=watch, connected=connected):
            watch(view)
            if view.steps and view.steps % 25 == 0 and view.sight is not None:  # after a measured step
                connected.append(strongly_connected(view.count, view.sight.receiver, view.sight.sender))

        summary = Simulation(world).run(observers=[observe]).summary.to_dict()
        runs[line_of_sight] = (summary, np.mean(watch.edges), np.mean(watch.occluded), all(connected))
    (hidden, seen_edges, occluded, connected), (open_, all_edges, none_occluded, _) = runs[True], runs[False]
    assert all_edges == pytest.approx(36 * 35, rel=0.1)  # without line of sight: (nearly) the complete graph
    assert seen_edges < 0.35 * all_edges  # with it, bodies hide about three quarters of the edges
    assert occluded > 2 * seen_edges and none_occluded == 0
    assert connected  # the nearest robots are never hidden: the measured graph stays strongly connected
    for summary in (hidden, open_):
        assert summary["converged"] and summary["robot_contacts"] == 0
    # so the crowd meets as fast and at the same point: the drive in, not the graph, sets the time
    assert hidden["convergence_time"] == pytest.approx(open_["convergence_time"], rel=0.15)
    assert np.hypot(*np.subtract(hidden["final_meeting_point"], open_["final_meeting_point"])) < 0.05


def loss_run(name: str, **overrides) -> tuple[dict, float]:
    """(summary dict, share of the ring's 16 directed readings that arrived per control step) of a loss world."""
    summary, watch = watched_run(name, **overrides)
    return summary, float(np.mean(watch.edges)) / 16


def test_bursty_loss_slows_consensus_more_than_independent_loss_at_the_same_mean_rate():
    independent, kept_independent = loss_run("sensing_independent_loss")
    bursty, kept_bursty = loss_run("sensing_bursty_loss")
    assert kept_independent == pytest.approx(0.5, abs=0.02)  # the same mean loss
    assert kept_bursty == pytest.approx(0.5, abs=0.05)  # (bursts make the run's share vary more)
    assert independent["converged"] and bursty["converged"]
    assert bursty["convergence_time"] > 1.25 * independent["convergence_time"]  # 11.5 s against 7.9 s
    assert bursty["measured_rate"] > independent["measured_rate"] + 0.03  # 1/s: a slower decay


def test_bursts_of_two_steps_at_half_loss_are_independent_loss():
    """The Gilbert-Elliott chain with p + r = 1 forgets its state every step: the same draws, the same run."""
    independent, _ = loss_run("sensing_independent_loss")
    two, _ = loss_run("sensing_bursty_loss", **{"robot.camera.burst": 2.0})
    assert two["convergence_time"] == independent["convergence_time"]
    assert two["disagreement_final"] == independent["disagreement_final"]


@pytest.mark.slow
def test_bursty_loss_is_slower_over_seeds():
    """Five seeds each (sweeps/sensing_burst.toml sweeps the burst length the same way)."""
    times = {name: [loss_run(name, seed=seed)[0]["convergence_time"] for seed in range(1, 6)]
             for name in ("sensing_independent_loss", "sensing_bursty_loss")}
    independent, bursty = (np.array(times[name], dtype=float)
                           for name in ("sensing_independent_loss", "sensing_bursty_loss"))
    assert np.isfinite(independent).all() and np.isfinite(bursty).all()  # every run meets
    assert independent.max() - independent.min() < 0.5  # s: independent loss averages out within a run
    assert bursty.min() > independent.max()  # every bursty run is slower than every independent one
    assert np.median(bursty) > 1.3 * np.median(independent)  # 11.7 s against 7.9 s
