"""Graphs: the paper's Laplacian (eq. 16), generators, spanning trees, balance and consensus weights."""

import numpy as np
import pytest

from robotsim.config import GraphSpec, loads
from robotsim.graph import DENSE_LIMIT, analyze, components, laplacian, static_topology

from conftest import world_text

FIG4 = np.array([[0, 1], [0, 2], [1, 2], [1, 3], [1, 5], [2, 4], [3, 5], [4, 5]])
EQ16 = np.array([
    [2, -1, -1, 0, 0, 0],
    [-1, 4, -1, -1, 0, -1],
    [-1, -1, 3, 0, -1, 0],
    [0, -1, 0, 2, 0, -1],
    [0, 0, -1, 0, 2, -1],
    [0, -1, 0, -1, -1, 3],
])


def topology(kind, n, **kw):
    return static_topology(GraphSpec(kind=kind, **kw), n, seed=7)


def test_paper_eq16_laplacian_and_spectrum():
    top = topology("explicit", 6, edges=FIG4, weights=np.ones(8))
    np.testing.assert_array_equal(laplacian(top), EQ16)
    report = analyze(top)
    np.testing.assert_allclose(report.eigenvalues.real, [0, 1.382, 1.697, 3.618, 4, 5.303], atol=5e-4)
    assert report.connected and report.balanced and report.has_spanning_tree
    np.testing.assert_allclose(report.predicted(np.arange(1.0, 7.0)), 3.5)


def test_generators():
    assert topology("complete", 5).edge_count == 10
    assert topology("ring", 6).edge_count == 6
    assert topology("path", 6).edge_count == 5
    star = topology("star", 5)
    assert set(star.sender[star.receiver != 0].tolist()) == {0}
    tree = topology("tree", 7, branching=2)
    assert tree.directed
    assert sorted(zip(tree.sender.tolist(), tree.receiver.tolist())) == [(0, 1), (0, 2), (1, 3), (1, 4), (2, 5), (2, 6)]
    report = analyze(tree)
    assert report.has_spanning_tree and report.roots == [0]
    np.testing.assert_allclose(report.consensus_weights, [1, 0, 0, 0, 0, 0, 0])


def test_random_graph_is_seeded_and_not_global():
    a = static_topology(GraphSpec(kind="random", p=0.3), 30, seed=1)
    np.random.seed(123)
    b = static_topology(GraphSpec(kind="random", p=0.3), 30, seed=1)
    c = static_topology(GraphSpec(kind="random", p=0.3), 30, seed=2)
    np.testing.assert_array_equal(a.sender, b.sender)
    assert a.sender.size != c.sender.size or not np.array_equal(a.sender, c.sender)


def test_directed_two_robot_consensus_weights():
    # edge [0, 1]: robot 1 senses robot 0, so robot 0 never moves: they meet at x_0(0)
    top = topology("explicit", 2, edges=np.array([[0, 1]]), weights=np.ones(1), directed=True)
    report = analyze(top)
    np.testing.assert_allclose(report.consensus_weights, [1.0, 0.0])
    assert not report.balanced and report.has_spanning_tree


def test_unbalanced_weighted_directed_graph():
    edges = np.array([[0, 1], [1, 2], [2, 0], [0, 2]])
    top = topology("explicit", 3, edges=edges, weights=np.array([1.0, 2.0, 1.0, 3.0]), directed=True)
    report = analyze(top)
    p = report.consensus_weights
    np.testing.assert_allclose(p @ laplacian(top), 0, atol=1e-12)
    assert p.sum() == pytest.approx(1.0)
    assert not report.balanced


def test_no_spanning_tree():
    top = topology("explicit", 4, edges=np.array([[0, 1], [2, 3]]), weights=np.ones(2))
    report = analyze(top)
    assert not report.connected and not report.has_spanning_tree
    assert report.consensus_weights is None and report.predicted(np.zeros(4)) is None


def test_a_graph_of_no_robots_or_one_robot():
    # the sandbox can be left with few robots; an empty group has no meeting point, a single robot meets at itself
    from robotsim.graph import Topology

    empty = analyze(Topology(0, np.zeros(0, int), np.zeros(0, int), np.zeros(0), False))
    assert len(empty.consensus_weights) == 0 and empty.roots == []
    assert empty.predicted(np.zeros((0, 2))) is None
    single = analyze(Topology(1, np.zeros(0, int), np.zeros(0, int), np.zeros(0), False))
    np.testing.assert_allclose(single.predicted(np.array([[1.5, -2.0]])), [1.5, -2.0])
    assert single.roots == [0]


def test_world_graph_round_trip():
    world = loads(world_text(graph='kind = "explicit"\nedges = [[0, 1], [1, 2]]\ndirected = true'), source="w")
    top = static_topology(world.graph, world.robots.count, world.seed)
    assert top.directed and top.edge_count == 2


def test_roots_and_components_of_a_directed_graph():
    # 0 <-> 1 is the root component; it feeds 2, which feeds 3; 4 and 5 form a separate pair
    edges = np.array([[0, 1], [1, 0], [1, 2], [2, 3], [4, 5]])
    top = topology("explicit", 6, edges=edges, weights=np.ones(5), directed=True)
    report = analyze(top)
    assert not report.has_spanning_tree and report.roots == []
    assert components(top, "weak") == [[0, 1, 2, 3], [4, 5]]
    assert components(top, "strong") == [[0, 1], [2], [3], [4], [5]]
    tree = topology("explicit", 4, edges=edges[:4], weights=np.ones(4), directed=True)
    assert analyze(tree).has_spanning_tree and analyze(tree).roots == [0, 1]
    np.testing.assert_allclose(analyze(tree).consensus_weights, [0.5, 0.5, 0, 0], atol=1e-12)


def test_a_large_ring_keeps_its_rate_and_bounds_from_the_sparse_extremes():
    from robotsim.theory import predicted_rate

    n = DENSE_LIMIT + 100
    report = analyze(topology("ring", n))
    assert report.eigenvalues is None  # no dense N x N matrix above the limit
    ring = 2 - 2 * np.cos(2 * np.pi * np.arange(n) / n)  # the ring's Laplacian spectrum
    np.testing.assert_allclose(report.spectrum.real, [0.0, np.sort(ring)[1], ring.max()], rtol=1e-7, atol=1e-9)
    for gain, dt in ((1.0, 0.01), (40.0, 0.01)):  # slow mode at lambda_2; near instability at lambda_max
        assert predicted_rate(report.spectrum, gain, dt) == pytest.approx(predicted_rate(ring, gain, dt), rel=1e-6)


def test_a_large_split_graph_reports_lambda_2_as_zero():
    half = (DENSE_LIMIT + 100) // 2
    ring = np.array([[i, (i + 1) % half] for i in range(half)])
    edges = np.vstack((ring, ring + half))  # two separate rings
    report = analyze(topology("explicit", 2 * half, edges=edges, weights=np.ones(len(edges))))
    assert report.eigenvalues is None and not report.connected
    assert report.algebraic_connectivity == 0.0
