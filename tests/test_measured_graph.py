"""The measured sensing graph over a run (robotsim.sensed_graph): directed spanning trees against brute force,
the sampling, and what the summary, the printed result and the theory's caveats say of it."""

import json

import numpy as np
import pytest
import robotsim
from hypothesis import given, settings
from hypothesis import strategies as st
from robotsim.config import loads
from robotsim.keynumbers import summary_html
from robotsim.sensed_graph import (
    SAMPLE_EVERY,
    GraphAt,
    MeasuredGraph,
    graph_line,
    has_spanning_tree,
    sample_every,
    spanning_tree_roots,
)

from conftest import world_text


def brute_roots(count, receiver, sender):
    """Robots from which a walk along sender -> receiver edges reaches every robot (plain search)."""
    out = {i: set() for i in range(count)}
    for r, s in zip(receiver, sender, strict=True):
        out[int(s)].add(int(r))
    roots = []
    for root in range(count):
        seen, todo = {root}, [root]
        while todo:
            for j in out[todo.pop()] - seen:
                seen.add(j)
                todo.append(j)
        if len(seen) == count:
            roots.append(root)
    return roots


@st.composite
def digraphs(draw):
    count = draw(st.integers(0, 8))
    pairs = [(r, s) for r in range(count) for s in range(count) if r != s]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs))) if pairs else []
    receiver = np.array([r for r, _ in chosen], dtype=np.int64)
    sender = np.array([s for _, s in chosen], dtype=np.int64)
    return count, receiver, sender


@settings(max_examples=400, deadline=None)
@given(digraphs())
def test_spanning_tree_roots_agree_with_brute_force_on_small_graphs(graph):
    count, receiver, sender = graph
    roots = spanning_tree_roots(count, receiver, sender)
    assert roots.tolist() == brute_roots(count, receiver, sender)
    assert has_spanning_tree(count, receiver, sender) == bool(brute_roots(count, receiver, sender))
    # the sensor's order (by receiver, then sender) or any other gives the same answer
    order = np.lexsort((sender, receiver))
    assert spanning_tree_roots(count, receiver[order], sender[order]).tolist() == roots.tolist()
    # a sampled step's compiled pass: its counts and spanning tree, in any order and with edges listed twice
    analysed = GraphAt.of(0, count, receiver, sender)
    assert analysed.spanning_tree == bool(roots.size)
    assert analysed.blind == count - len(set(receiver.tolist()))
    assert analysed.unseen == count - len(set(sender.tolist()))
    twice = np.concatenate((np.arange(receiver.size)[::-1], np.arange(receiver.size)))
    assert GraphAt.of(0, count, receiver[twice], sender[twice]).spanning_tree == bool(roots.size)


def test_graph_at_agrees_with_brute_force_with_and_without_a_robot_everyone_measured():
    rng = np.random.default_rng(3)
    for _ in range(300):
        count = int(rng.integers(0, 8))
        pairs = [(r, s) for r in range(count) for s in range(count) if r != s]
        chosen = [pairs[k] for k in np.flatnonzero(rng.random(len(pairs)) < rng.random())]
        receiver = np.array([r for r, _ in chosen], dtype=np.int64)
        sender = np.array([s for _, s in chosen], dtype=np.int64)
        hub = int(rng.integers(0, max(count, 1)))
        # the same graph plus every other robot measuring the hub (the sensor's edges are distinct)
        others = np.array([i for i in range(count) if i != hub and (i, hub) not in chosen], dtype=np.int64)
        starred = (np.concatenate((receiver, others)), np.concatenate((sender, np.full(others.size, hub))))
        for r, s in ((receiver, sender), starred):
            analysed = GraphAt.of(0, count, r, s)
            roots = brute_roots(count, r, s)
            assert analysed.spanning_tree == bool(roots)
            assert analysed.roots.tolist() == roots


def test_information_flows_from_sender_to_receiver():
    # 1 measures 0 and 2 measures 1: 0's position reaches everyone, so 0 is the only root
    receiver, sender = np.array([1, 2]), np.array([0, 1])
    assert spanning_tree_roots(3, receiver, sender).tolist() == [0]
    # reversed (0 measures 1, 1 measures 2): only 2 is a root
    assert spanning_tree_roots(3, sender, receiver).tolist() == [2]
    # two robots that both measure a third, which measures no one: 2 is the root
    assert spanning_tree_roots(3, np.array([0, 1]), np.array([2, 2])).tolist() == [2]
    # two robots measured by a third: two sources, no spanning tree
    assert spanning_tree_roots(3, np.array([2, 2]), np.array([0, 1])).tolist() == []


def test_a_large_ring_and_a_broken_ring():
    count = 10_000
    receiver = np.arange(count)
    sender = (receiver + 1) % count  # i measures i + 1: one cycle through everyone
    graph = GraphAt.of(0, count, receiver, sender)
    assert graph.spanning_tree and graph.roots.size == count and graph.blind == graph.unseen == 0
    # robot 0 no longer measures robot 1: 0 is blind (a leader no one moves), 1 unseen, and 0 is the only robot
    # whose information reaches all (0 -> 9999 -> ... -> 1)
    cut = receiver != 0
    broken = GraphAt.of(0, count, receiver[cut], sender[cut])
    assert broken.roots.tolist() == [0] and broken.blind == 1 and broken.unseen == 1
    assert broken.as_dict(0.01)["edge_list"] is None  # too many robots to list


def test_sampling_counts_shares_and_reuses_an_unchanged_edge_set():
    graph = MeasuredGraph(every=2)
    chain = (np.array([1, 2]), np.array([0, 1]))  # spanning tree, robot 0 blind, robot 2 unseen
    split = (np.array([2, 2]), np.array([0, 1]))  # no spanning tree, robots 0 and 1 blind
    for step, edges in enumerate([chain, split, chain, chain, split, split, split]):
        if graph.due(step):
            graph.update(step, 3, *edges)
        graph.latest(step, 3, *edges)
    # steps 0, 2, 4, 6 sampled: chain, chain, split, split
    assert graph.samples == 4 and graph.with_tree == 2 and graph.spanning_tree_fraction == 0.5
    assert graph.changes == 1 and graph.changed and graph.first_without_tree == 4
    out = graph.as_dict(0.1)
    assert out["mean_in_degree"] == out["mean_out_degree"] == pytest.approx(2 / 3, abs=1e-6)
    assert out["blind_fraction"] == pytest.approx(0.5 * (1 / 3) + 0.5 * (2 / 3), abs=1e-6)
    assert out["start"]["edge_list"] == [[0, 1], [1, 2]] and out["start"]["root_list"] == [0]
    assert out["end"]["time"] == pytest.approx(0.6) and out["end"]["spanning_tree"] is False
    assert out["first_without_spanning_tree"] == pytest.approx(0.4)


def test_a_change_after_the_last_sample_still_counts_as_changed():
    graph = MeasuredGraph(every=10)
    graph.update(0, 3, np.array([1, 2]), np.array([0, 1]))
    graph.latest(5, 3, np.array([1, 2, 0]), np.array([0, 1, 2]))
    assert graph.changes == 0 and graph.changed
    assert graph.as_dict(1.0)["end"]["edges"] == 3


def test_samples_fall_on_recorded_rows():
    assert sample_every(1) == SAMPLE_EVERY
    for every in (1, 3, 7, 10, 25):
        stride = sample_every(every)
        assert stride % every == 0 and stride >= SAMPLE_EVERY and stride - every < SAMPLE_EVERY


def dropout_world(dropout, duration="2.0"):
    return loads(world_text(sim=f"dt = 0.01\nduration = {duration}", graph='kind = "ring"',
                            sensing=f"dropout = {dropout}"), source="dropout.toml")


def test_the_summary_reports_the_graph_each_sampled_step_actually_measured():
    world = dropout_world(0.6)
    sim = robotsim.Simulation(world)
    seen = []  # every step's measured edges, as an observer sees them
    result = sim.run(observers=[lambda view: seen.append((view.sight.receiver.copy(), view.sight.sender.copy()))
                                if view.steps else None])
    measured = result.summary["measured_graph"]
    every = sample_every(world.record.every)
    sampled = [edges for step, edges in enumerate(seen) if step % every == 0]
    trees = [bool(brute_roots(3, r, s)) for r, s in sampled]
    assert 0 < sum(trees) < len(trees)  # a ring of 3 that loses 60 % of its links: sometimes, not always
    assert measured["samples"] == len(sampled) == -(-sim.steps // every)
    assert measured["spanning_tree_fraction"] == pytest.approx(sum(trees) / len(trees), abs=1e-6)
    assert measured["mean_in_degree"] == pytest.approx(np.mean([r.size / 3 for r, _ in sampled]), abs=1e-6)
    assert measured["changed"] is True
    assert measured["start"]["edge_list"] == sorted([int(s), int(r)] for r, s in zip(*seen[0], strict=True))
    assert measured["end"]["edge_list"] == sorted([int(s), int(r)] for r, s in zip(*seen[-1], strict=True))
    json.dumps(result.summary.to_dict())  # JSON-able
    # the theory's caveat for the switching graph names the same share
    caveat = next(line for line in result.summary["theory_caveats"] if "drop out" in line)
    assert "assume a fixed graph" in caveat
    assert f"{100 * measured['spanning_tree_fraction']:.3g} % of control steps" in caveat
    assert "directed spanning tree" in summary_html(result.summary)
    from robotsim.report import render_report

    page = render_report(world, result, plot_png=b"")
    assert f"<td>measured graph</td><td class=\"words\">directed spanning tree in " \
           f"{100 * measured['spanning_tree_fraction']:.3g} %" in page


def test_a_fixed_graph_is_analysed_once_and_gets_no_switching_caveat():
    result = robotsim.Simulation(dropout_world(0.0)).run()
    measured = result.summary["measured_graph"]
    assert measured["changed"] is False and measured["changes"] == 0
    assert measured["spanning_tree_fraction"] == 1.0 and measured["start"]["edges"] == 6
    assert measured["start"]["root_list"] == [0, 1, 2]
    assert not any("fixed graph" in line for line in result.summary["theory_caveats"])
    line = graph_line(measured)
    assert line is not None and "100 % of control steps" in line and "(fixed)" in line


def test_robotsim_run_prints_the_measured_graph(tmp_path, capsys):
    from robotsim.cli import main

    path = tmp_path / "dropout.toml"
    path.write_text(world_text(sim="dt = 0.01\nduration = 1.0", graph='kind = "ring"', sensing="dropout = 0.6"))
    assert main(["run", str(path), "--no-video", "--summary", str(tmp_path / "s.json")]) == 0
    err = capsys.readouterr().err
    summary = json.loads((tmp_path / "s.json").read_text())
    fraction = summary["measured_graph"]["spanning_tree_fraction"]
    assert f"measured graph: directed spanning tree in {100 * fraction:.3g} % of control steps" in err


def test_a_world_with_cameras_is_told_its_predictions_assume_a_fixed_graph():
    text = world_text(sim="dt = 0.01\nduration = 0.5") + "\n[robot.camera]\nfov = 120.0\n"
    result = robotsim.Simulation(loads(text, source="camera.toml")).run()
    caveat = next(line for line in result.summary["theory_caveats"] if "camera" in line)
    assert "assume a fixed graph" in caveat and "directed spanning tree in" in caveat
    assert result.summary["theory_applies"] is False


def test_an_edge_listed_twice_or_out_of_order_gives_the_roots_of_the_simple_graph():
    # (scipy's strong components do not finish on a compressed row that holds a column twice)
    from robotsim.sensed_graph import spanning_tree_roots

    assert spanning_tree_roots(3, np.array([0, 0, 1, 2]), np.array([1, 1, 2, 0])).tolist() == [0, 1, 2]
    assert spanning_tree_roots(4, np.array([1, 1, 2, 3, 3]), np.array([0, 0, 1, 2, 2])).tolist() == [0]
    assert spanning_tree_roots(3, np.array([1, 1]), np.array([0, 0])).tolist() == []
    assert spanning_tree_roots(3, np.array([2, 1]), np.array([1, 0])).tolist() == [0]
