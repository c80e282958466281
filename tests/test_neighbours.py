"""The Verlet neighbour list returns exactly the pairs a fresh KD-tree would, while robots move."""

import numpy as np

from robotsim.sensing import NeighbourList, NeighbourSearch


def _tree_pairs(positions, radius):
    return {tuple(p) for p in NeighbourSearch(positions).pairs(radius)}


def test_verlet_list_matches_a_fresh_tree_every_step_and_rebuilds_rarely():
    rng = np.random.default_rng(3)
    positions = rng.uniform(0, 20, size=(400, 2))
    velocity = rng.normal(0, 0.5, size=(400, 2))
    verlet = NeighbourList(cutoff=2.0, skin=0.4)
    for step in range(120):
        search = verlet.search(positions)
        for radius in (0.3, 1.0, 2.0):
            got = {tuple(p) for p in search.pairs(radius)}
            assert got == _tree_pairs(positions, radius), (step, radius)
        receiver, sender, offset = search.neighbours(1.0)
        np.testing.assert_allclose(offset, positions[sender] - positions[receiver])
        assert np.all(np.diff(receiver * 400 + sender) > 0)  # sorted by receiver, then sender
        positions = positions + velocity * 0.01
    assert 1 < verlet.rebuilds < 30  # rebuilt when someone moved half the skin, not every step


def test_queries_beyond_the_cutoff_fall_back_to_the_tree():
    rng = np.random.default_rng(4)
    positions = rng.uniform(0, 10, size=(100, 2))
    search = NeighbourList(cutoff=1.0, skin=0.2).search(positions)
    assert {tuple(p) for p in search.pairs(3.0)} == _tree_pairs(positions, 3.0)


def test_a_moved_robot_forces_a_rebuild():
    positions = np.array([[0.0, 0.0], [5.0, 0.0]])
    verlet = NeighbourList(cutoff=1.0, skin=0.4)
    assert len(verlet.search(positions).pairs(1.0)) == 0
    positions = np.array([[0.0, 0.0], [0.5, 0.0]])  # a jump far beyond half the skin
    assert [tuple(p) for p in verlet.search(positions).pairs(1.0)] == [(0, 1)]
    assert verlet.rebuilds == 2
