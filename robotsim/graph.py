"""Communication graphs: who senses whom, the Laplacian L = D - A, and what consensus theory predicts.

Edges are directed index arrays: `sender[e] -> receiver[e]` with weight a_ij (i = receiver, j = sender), so
row i of L holds robot i's in-neighbours: L[i, i] = sum_j a_ij, L[i, j] = -a_ij. An undirected edge is two
directed ones. networkx is used for generators (always seeded) and for graph connectivity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, overload

import numpy as np

from .world import GraphSpec

if TYPE_CHECKING:  # scipy is imported where a graph is analysed, not by `robotsim check` (start-up)
    from scipy import sparse

__all__ = [
    "Topology",
    "static_topology",
    "proximity_topology",
    "laplacian",
    "analyze",
    "consensus_weights",
    "GraphReport",
    "with_robot",
    "without_robot",
]

DENSE_LIMIT = 500  # robots; above this the spectrum is not computed densely (an N x N matrix: 2 MB at 500)


@dataclass(frozen=True)
class Topology:
    """A directed weighted graph over N robots as index arrays: sender (E,), receiver (E,), weight (E,)."""

    count: int
    sender: np.ndarray
    receiver: np.ndarray
    weight: np.ndarray
    directed: bool

    @property
    def edge_count(self) -> int:
        """Edges as the user counts them (an undirected edge once)."""
        return int(self.sender.size if self.directed else self.sender.size // 2)

    def in_degree(self) -> np.ndarray:
        """Weighted in-degree d_i = sum_j a_ij (N,)."""
        return np.bincount(self.receiver, weights=self.weight, minlength=self.count)

    def out_degree(self) -> np.ndarray:
        """Weighted out-degree (N,)."""
        return np.bincount(self.sender, weights=self.weight, minlength=self.count)

    def undirected_pairs(self) -> np.ndarray:
        """(K, 2) unique unordered pairs, for drawing."""
        if self.sender.size == 0:
            return np.zeros((0, 2), dtype=np.int64)
        pairs = np.stack((self.sender, self.receiver), axis=1)
        if self.directed:
            return pairs
        pairs = np.sort(pairs, axis=1)
        return np.unique(pairs, axis=0)


def _from_pairs(count: int, pairs: np.ndarray, weights: np.ndarray | None, directed: bool) -> Topology:
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    weights = np.ones(len(pairs)) if weights is None else np.asarray(weights, dtype=float)
    if directed:
        sender, receiver, weight = pairs[:, 0], pairs[:, 1], weights
    else:
        sender = np.concatenate((pairs[:, 0], pairs[:, 1]))
        receiver = np.concatenate((pairs[:, 1], pairs[:, 0]))
        weight = np.concatenate((weights, weights))
    order = np.lexsort((sender, receiver))
    return Topology(count, sender[order].copy(), receiver[order].copy(), weight[order].copy(), directed)


def static_topology(spec: GraphSpec, count: int, seed: int) -> Topology | None:
    """The fixed graph a world asks for, or None for proximity graphs (which switch with positions)."""
    kind = spec.kind
    n = count
    if kind == "proximity":
        return None
    if kind == "explicit":
        if spec.edges is None:  # config.load always sets them for this kind
            raise ValueError("an explicit graph needs its edges")
        return _from_pairs(n, spec.edges, spec.weights, spec.directed)
    if kind == "complete":
        i, j = np.triu_indices(n, k=1)
        pairs = np.stack((i, j), axis=1)
        if spec.directed:
            pairs = np.concatenate((pairs, pairs[:, ::-1]))
        return _from_pairs(n, pairs, None, spec.directed)
    if kind in ("ring", "path"):
        k = np.arange(n - 1)
        pairs = np.stack((k, k + 1), axis=1)
        if kind == "ring" and n >= 3:
            pairs = np.concatenate((pairs, [[n - 1, 0]]))
        return _from_pairs(n, pairs, None, spec.directed)
    if kind == "star":
        k = np.arange(1, n)
        return _from_pairs(n, np.stack((np.zeros_like(k), k), axis=1), None, spec.directed)
    if kind == "tree":
        child = np.arange(1, n)
        parent = (child - 1) // spec.branching
        return _from_pairs(n, np.stack((parent, child), axis=1), None, True)
    if kind == "random":
        import networkx as nx

        graph_seed = int(np.random.SeedSequence([seed, 0x6EA9]).generate_state(1)[0])
        graph = nx.gnp_random_graph(n, spec.p, seed=graph_seed, directed=spec.directed)
        pairs = np.array(sorted(graph.edges()), dtype=np.int64).reshape(-1, 2)
        return _from_pairs(n, pairs, None, spec.directed)
    raise ValueError(f"unknown graph kind {kind!r}")


def _sorted_topology(count: int, sender: np.ndarray, receiver: np.ndarray, weight: np.ndarray,
                     directed: bool) -> Topology:
    order = np.lexsort((sender, receiver))
    return Topology(count, sender[order].astype(np.int64), receiver[order].astype(np.int64),
                    weight[order].astype(float), directed)


def with_robot(topology: Topology, neighbour: int | None, weight: float = 1.0) -> Topology:
    """The graph with one more robot (numbered `count`) that senses `neighbour` (and is sensed by it if undirected).

    This is how a robot added live joins a fixed graph: by one edge to the robot nearest to it.
    """
    n = topology.count
    sender, receiver, weights = topology.sender, topology.receiver, topology.weight
    if neighbour is not None:
        if not 0 <= neighbour < n:
            raise ValueError(f"neighbour must be a robot 0..{n - 1}, got {neighbour}")
        new_sender, new_receiver = [neighbour], [n]
        if not topology.directed:
            new_sender, new_receiver = [neighbour, n], [n, neighbour]
        sender = np.concatenate((sender, new_sender))
        receiver = np.concatenate((receiver, new_receiver))
        weights = np.concatenate((weights, np.full(len(new_sender), float(weight))))
    return _sorted_topology(n + 1, sender, receiver, weights, topology.directed)


def without_robot(topology: Topology, index: int) -> Topology:
    """The graph with robot `index` and its edges removed; later robots are renumbered down by one."""
    n = topology.count
    if not 0 <= index < n:
        raise ValueError(f"index must be a robot 0..{n - 1}, got {index}")
    keep = (topology.sender != index) & (topology.receiver != index)
    sender, receiver = topology.sender[keep], topology.receiver[keep]
    sender = sender - (sender > index)
    receiver = receiver - (receiver > index)
    return _sorted_topology(n - 1, sender, receiver, topology.weight[keep], topology.directed)


def proximity_topology(count: int, pairs: np.ndarray) -> Topology:
    """An undirected unit-weight graph from (K, 2) pairs of robots closer than the graph radius."""
    return _from_pairs(count, pairs, None, False)


@overload
def laplacian(topology: Topology, *, dense: Literal[True] = ...) -> np.ndarray: ...
@overload
def laplacian(topology: Topology, *, dense: Literal[False]) -> sparse.csr_matrix: ...
@overload
def laplacian(topology: Topology, *, dense: bool) -> np.ndarray | sparse.csr_matrix: ...


def laplacian(topology: Topology, *, dense: bool = True) -> np.ndarray | sparse.csr_matrix:
    """The in-degree Laplacian L = D - A (row i: robot i's in-neighbours)."""
    n = topology.count
    from scipy import sparse

    adjacency = sparse.csr_matrix((topology.weight, (topology.receiver, topology.sender)), shape=(n, n))
    lap = sparse.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency
    return lap.toarray() if dense else lap.tocsr()


def dense_laplacian(topology: Topology) -> np.ndarray:
    """L = D - A as a dense (N, N) array with numpy alone (for small graphs where scipy need not load)."""
    n = topology.count
    lap = np.zeros((n, n))
    np.add.at(lap, (topology.receiver, topology.sender), -topology.weight)
    lap[np.diag_indices(n)] -= lap.sum(axis=1)
    return lap


def dense_spectrum(lap: np.ndarray, directed: bool) -> np.ndarray:
    """All eigenvalues of a dense Laplacian, complex, sorted by real part then imaginary, tiny ones set to 0."""
    if not directed or np.allclose(lap, lap.T):
        eigenvalues = np.linalg.eigvalsh(lap).astype(complex)
    else:
        eigenvalues = np.linalg.eigvals(lap)
    eigenvalues = eigenvalues[np.lexsort((eigenvalues.imag, np.round(eigenvalues.real, 9)))]
    return np.where(np.abs(eigenvalues) < 1e-10, 0.0, eigenvalues)


def consensus_weights(topology: Topology, *, spanning: bool | None = None,
                      balanced: bool | None = None) -> np.ndarray | None:
    """p with p^T L = 0, sum(p) = 1: x' = -L x meets at c = sum_i p_i x_i(0). None without a spanning tree.

    `spanning` and `balanced`, if the caller knows them already, spare working them out again."""
    n = topology.count
    if n <= 1:
        return np.ones(n)  # one robot meets at itself; no robots, no weights
    if not (has_spanning_tree(topology) if spanning is None else spanning):
        return None
    if _balanced(topology) if balanced is None else balanced:
        return np.full(n, 1.0 / n)
    lap = laplacian(topology, dense=False).T.tolil()
    lap[0, :] = np.ones(n)  # replace one (redundant) equation with the normalisation
    rhs = np.zeros(n)
    rhs[0] = 1.0
    from scipy.sparse.linalg import spsolve

    p = spsolve(lap.tocsc(), rhs)
    p[np.abs(p) < 1e-12] = 0.0
    return p


def _adjacency(topology: Topology) -> sparse.csr_matrix:
    """Sparse adjacency with an entry (sender, receiver) per edge: information flows along it."""
    n = topology.count
    from scipy import sparse

    return sparse.csr_matrix((np.ones(topology.sender.size), (topology.sender, topology.receiver)), shape=(n, n))


def _source_components(topology: Topology,
                       adjacency: sparse.csr_matrix | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Strongly connected component of each robot (N,) and the components no other one feeds (sources).

    The condensation of the graph is a DAG; its sources are the components with no edge coming in from
    another component. Sparse index arrays throughout (no Python object per robot or per edge)."""
    adjacency = _adjacency(topology) if adjacency is None else adjacency
    from scipy.sparse import csgraph

    _, label = csgraph.connected_components(adjacency, directed=True, connection="strong")
    across = label[topology.sender] != label[topology.receiver]
    fed = np.zeros(int(label.max(initial=-1)) + 1, dtype=bool)
    fed[label[topology.receiver[across]]] = True
    return label, np.flatnonzero(~fed)


def has_spanning_tree(topology: Topology) -> bool:
    """True when some robot's information reaches every robot along edge directions."""
    if topology.count <= 1:
        return True
    return len(_source_components(topology)[1]) == 1


def _roots(label: np.ndarray, sources: np.ndarray) -> list[int]:
    return np.flatnonzero(label == sources[0]).tolist() if len(sources) == 1 else []


def components(topology: Topology, connection: str = "weak") -> list[list[int]]:
    """The (weakly or strongly) connected components as sorted lists of robots, ordered by first robot."""
    if topology.count == 0:
        return []
    from scipy.sparse import csgraph

    _, label = csgraph.connected_components(_adjacency(topology), directed=True, connection=connection)
    order = np.argsort(label, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(label[order])) + 1)
    return sorted((g.tolist() for g in groups), key=lambda g: g[0])


def _balanced(topology: Topology) -> bool:
    return bool(np.allclose(topology.in_degree(), topology.out_degree(), atol=1e-12))


@dataclass(frozen=True)
class GraphReport:
    """What the graph predicts: spectrum, connectivity, balance, consensus weights."""

    eigenvalues: np.ndarray | None  # complex in general, sorted by real part; None above DENSE_LIMIT
    algebraic_connectivity: float | None  # Re(lambda_2)
    connected: bool  # weakly connected
    strongly_connected: bool
    has_spanning_tree: bool
    balanced: bool
    consensus_weights: np.ndarray | None
    roots: list[int]
    extremes: np.ndarray | None = None  # above DENSE_LIMIT, undirected: 0, lambda_2 and lambda_max (sparse)

    @property
    def spectrum(self) -> np.ndarray | None:
        """The eigenvalues rates and bounds are computed from: all of them, or (large undirected graphs) the
        extremes 0, lambda_2, lambda_max. For x[k+1] = (I - T g L) x[k] the slowest mode and the stability
        bounds sit at those two ends, so the prediction is the same; with delays it is an approximation."""
        return self.eigenvalues if self.eigenvalues is not None else self.extremes

    def predicted(self, values: np.ndarray) -> np.ndarray | None:
        """c = sum_i p_i x_i(0) for (N,) or (N, d) initial values, or None without a spanning tree (or robots)."""
        if self.consensus_weights is None or len(self.consensus_weights) == 0:
            return None
        return self.consensus_weights @ values

    def as_dict(self) -> dict:
        eig = None
        if self.eigenvalues is not None:
            eig = [round(float(v.real), 6) if abs(v.imag) < 1e-9
                   else [round(float(v.real), 6), round(float(v.imag), 6)] for v in self.eigenvalues]
        return {
            "laplacian_eigenvalues": eig,
            "algebraic_connectivity": None if self.algebraic_connectivity is None
            else round(self.algebraic_connectivity, 9),
            "connected": self.connected,
            "strongly_connected": self.strongly_connected,
            "has_spanning_tree": self.has_spanning_tree,
            "balanced": self.balanced,
        }


def _arpack_start(n: int) -> np.ndarray:
    """A fixed start vector (n,) for ARPACK, the same for every call: uniform in [-1, 1) from a constant seed
    (not a draw from the world's streams; almost surely not orthogonal to any eigenvector)."""
    return np.random.Generator(np.random.PCG64(0x5EED)).uniform(-1.0, 1.0, n)


def analyze(topology: Topology) -> GraphReport:
    """Spectrum, connectivity and consensus weights of a topology."""
    n = topology.count
    adjacency = _adjacency(topology)
    from scipy.sparse import csgraph

    connected = n <= 1 or csgraph.connected_components(adjacency, directed=True, connection="weak")[0] == 1
    label, sources = _source_components(topology, adjacency)  # one strong-component pass serves three answers
    strongly = n <= 1 or int(label.max(initial=0)) == 0
    spanning = n <= 1 or len(sources) == 1
    balanced = _balanced(topology)
    eigenvalues = None
    extremes = None
    lambda2 = None
    if n <= DENSE_LIMIT:
        eigenvalues = dense_spectrum(laplacian(topology), topology.directed)
        if n >= 2:
            lambda2 = float(eigenvalues[1].real)
    elif not topology.directed:
        from scipy.sparse.linalg import eigsh

        lap = laplacian(topology, dense=False).astype(float)
        # ARPACK's own start vector comes from a generator whose state persists across calls in a process, so
        # the last bits of the extremes depended on what the process had solved before (a reset, a sweep
        # worker's earlier runs): a fixed start vector makes them a function of the graph alone
        start = _arpack_start(n)
        if connected:
            values = eigsh(lap, k=2, sigma=-1e-3, which="LM", v0=start, return_eigenvectors=False)
            lambda2 = float(np.sort(values)[1])
            lambda2 = 0.0 if abs(lambda2) < 1e-10 else lambda2
        else:
            # A split graph's Laplacian has the eigenvalue 0 once per component, so lambda_2 = 0 exactly: no
            # shift-invert solve (its sparse LU is the start-up's peak: 11.6 MB at N = 10000, 0.2 s of CPU)
            lambda2 = 0.0
        lambda_max = float(eigsh(lap, k=1, which="LA", v0=start, return_eigenvectors=False)[0])
        extremes = np.array([0.0, lambda2, lambda_max], dtype=complex)
    return GraphReport(
        eigenvalues=eigenvalues,
        algebraic_connectivity=lambda2,
        connected=bool(connected),
        strongly_connected=bool(strongly),
        has_spanning_tree=bool(spanning),
        balanced=balanced,
        consensus_weights=consensus_weights(topology, spanning=spanning, balanced=balanced),
        roots=_roots(label, sources) if n > 1 else list(range(n)),
        extremes=extremes,
    )
