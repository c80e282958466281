"""The Verlet neighbour list returns exactly the pairs a fresh KD-tree would, while robots move."""

import numpy as np
import pytest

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


@pytest.mark.parametrize("build", ["pairs_within_radius", "pairs_by_grid", "pairs_by_scan"])
def test_both_builds_give_a_kd_trees_pairs_in_the_lists_order(build):
    """The cell grid and the scan of every pair (and the choice between them by size) give the same arrays:
    a kd-tree's pairs, both ways, sorted by receiver then sender."""
    from scipy.spatial import cKDTree

    import robotsim.kernels
    from robotsim.sensing import both_ways

    pairs_within_radius = getattr(robotsim.kernels, build)

    rng = np.random.default_rng(11)
    for trial in range(24):
        n = int(rng.integers(2, 300))
        if trial % 3 == 0:
            positions = rng.uniform(0, 20, (n, 2))
        elif trial % 3 == 1:  # a packed cluster on a coarse lattice: ties, coincident robots
            positions = np.round(rng.normal(0, 1, (n, 2)), 1)
        else:  # a far-flung group: the cells widen so that their numbers fit, the answer stays exact
            positions = rng.uniform(-1e9, 1e9, (n, 2))
            positions[: n // 2] = rng.uniform(0, 3, (n // 2, 2))
        radius = float(rng.uniform(0.1, 3.0))
        want = both_ways(cKDTree(positions).query_pairs(radius, output_type="ndarray").astype(np.int64), n)
        receiver, sender = pairs_within_radius(positions, radius)
        np.testing.assert_array_equal(receiver, want[0])
        np.testing.assert_array_equal(sender, want[1])


def test_a_non_finite_position_is_refused_as_a_kd_tree_refuses_it():
    positions = np.array([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(ValueError, match="finite"):
        NeighbourList(cutoff=1.0, skin=0.4).search(positions)


def test_the_nearest_gap_of_a_few_robots_is_a_kd_trees():
    from scipy.spatial import cKDTree

    from robotsim.kernels import nearest_centre_gap

    rng = np.random.default_rng(12)
    for _ in range(20):
        n = int(rng.integers(2, 64))
        positions, radii = rng.uniform(0, 30, (n, 2)), rng.uniform(0.05, 0.3, n)
        distance, index = cKDTree(positions).query(positions, k=2)
        assert nearest_centre_gap(positions, radii) == np.min(distance[:, 1] - radii - radii[index[:, 1]])


def test_stepping_a_world_with_given_positions_loads_no_kd_tree():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = ("import sys, robotsim; from robotsim.simulation import Simulation; "
            f"sim = Simulation(robotsim.load_world({str(root / 'worlds' / 'paper_fig9_rendezvous.toml')!r})); "
            "[sim.step() for _ in range(30)]; print('scipy.spatial' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=root)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"  # the Verlet list and the clearance accounting built without scipy


SMALL_RUN = """
import json, sys
import robotsim, robotsim.kernels
from robotsim._jit import signatures
robotsim.Simulation(robotsim.load_world(sys.argv[1]), record=False).run(0.5)
print(json.dumps({name: len(signatures(getattr(robotsim.kernels, name))) for name in ("pairs_by_grid",
                                                                                     "pairs_by_scan")}))
"""


def test_a_small_world_never_compiles_the_cell_grid():
    """Fig. 9's six robots are searched by the scan alone: the grid's kernels are not compiled for its run."""
    import json
    import subprocess
    import sys

    from conftest import WORLDS

    done = subprocess.run([sys.executable, "-c", SMALL_RUN, str(WORLDS / "paper_fig9_rendezvous.toml")],
                          capture_output=True, text=True, timeout=600, check=True)
    assert json.loads(done.stdout) == {"pairs_by_grid": 0, "pairs_by_scan": 1}
