"""The measured sensing graph over a run: who actually measured whom, control step by control step.

The consensus sensor's graph is directed: edge e is "receiver[e] measured sender[e]" this step, after range,
field of view, occlusion and loss (robotsim.vision.Sight). Information flows from sender to receiver,
so consensus on such a graph can reach one value only if some robot (a root) reaches every other along
sender -> receiver edges: the graph has a directed spanning tree. That holds exactly when the condensation of
the graph (its strongly connected components, each shrunk to a node) has one source component; its robots
are the roots.

`MeasuredGraph` watches a run by sampling: every `every`-th control step (`sample_every`: the smallest multiple
of the recorder's `[record] every` that is at least SAMPLE_EVERY, so samples fall on recorded rows) it
accounts for the graph of that step: whether it has a directed spanning tree, its mean in- and out-degree
(equal by construction: every edge has one receiver and one sender, so both are edges / robots), the share of
robots that measured no one and of robots no one measured. Other steps cost nothing. A sampled step whose edge
set is the last sample's (a fixed graph, or a proximity graph between switches) reuses its numbers after one
O(E) comparison (none for the very arrays of a fixed graph); a changed edge set is analysed in one compiled
O(N + E) pass (kernels.graph_counts: the counts, and whether some robot reaches every other). The graph at the
start and at the run's last step is kept in full: counts, roots (found with scipy.sparse.csgraph's strong
components, once each), and the edge list while the world has at most LIST_LIMIT robots.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._lazy import kernels as _kernels

__all__ = ["MeasuredGraph", "GraphAt", "spanning_tree_roots", "has_spanning_tree", "sample_every", "graph_line",
           "LIST_LIMIT", "SAMPLE_EVERY"]

LIST_LIMIT = 60  # robots: up to this many, the start and end graphs are listed edge by edge in the summary
SAMPLE_EVERY = 10  # control steps: the least stride between sampled graphs (sample_every)


def spanning_tree_roots(count: int, receiver: np.ndarray, sender: np.ndarray,
                        in_degree: np.ndarray | None = None) -> np.ndarray:
    """The robots from which every robot is reached along sender -> receiver edges (sorted); empty when the
    graph of `count` robots and edges "receiver[e] measured sender[e]" has no directed spanning tree.
    `in_degree`: np.bincount(receiver, minlength=count), when the caller has it."""
    if count <= 1:
        return np.arange(count, dtype=np.int64)
    receiver, sender = np.asarray(receiver, dtype=np.int64), np.asarray(sender, dtype=np.int64)
    if receiver.size < count - 1:  # a spanning tree has count - 1 edges
        return np.zeros(0, dtype=np.int64)
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    # The reversed graph (receiver -> sender) has the same strongly connected components, and its rows are
    # the receivers, in which order (then by sender) the sensor keeps its edges: its compressed rows need no sort.
    # Its compressed rows must hold each column once (scipy's strong components do not finish on repeated
    # entries): a graph with an edge listed twice is made simple first.
    key = receiver * count + sender
    if not np.all(key[1:] > key[:-1]):
        key = np.unique(key)
        receiver, sender = key // count, key % count
        in_degree = None
    if in_degree is None:
        in_degree = np.bincount(receiver, minlength=count)
    rows = np.zeros(count + 1, dtype=np.int32)
    np.cumsum(in_degree, out=rows[1:])
    reverse = csr_array((np.ones(receiver.size), sender.astype(np.int32), rows), shape=(count, count))
    components, label = connected_components(reverse, directed=True, connection="strong")
    if components == 1:
        return np.arange(count, dtype=np.int64)
    across = label[sender] != label[receiver]
    entered = np.zeros(components, dtype=bool)  # a component some edge from another component enters
    entered[label[receiver[across]]] = True
    sources = np.flatnonzero(~entered)
    if sources.size != 1:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(label == sources[0]).astype(np.int64)


def has_spanning_tree(count: int, receiver: np.ndarray, sender: np.ndarray) -> bool:
    """Whether some robot reaches every robot along sender -> receiver edges (a directed spanning tree)."""
    return spanning_tree_roots(count, receiver, sender).size > 0


@dataclass(frozen=True)
class GraphAt:
    """The measured graph of one control step, analysed (its counts and `spanning_tree` in one compiled pass,
    kernels.graph_counts); `roots` is worked out on first use."""

    step: int
    robots: int
    receiver: np.ndarray  # (E,) int
    sender: np.ndarray  # (E,) int
    blind: int  # robots that measured no one (in-degree 0)
    unseen: int  # robots no one measured (out-degree 0)
    spanning_tree: bool  # some robot reaches every robot along sender -> receiver edges

    @classmethod
    def of(cls, step: int, count: int, receiver: np.ndarray, sender: np.ndarray) -> GraphAt:
        receiver = np.ascontiguousarray(receiver, dtype=np.int64)
        sender = np.ascontiguousarray(sender, dtype=np.int64)
        blind, unseen, spanning_tree = _kernels().graph_counts(count, receiver, sender)
        return cls(step, count, receiver, sender, int(blind), int(unseen), bool(spanning_tree))

    @functools.cached_property
    def roots(self) -> np.ndarray:
        """The robots that reach every robot (sorted); empty: no directed spanning tree."""
        return spanning_tree_roots(self.robots, self.receiver, self.sender)

    @property
    def edges(self) -> int:
        return int(self.receiver.size)

    def same_edges(self, count: int, receiver: np.ndarray, sender: np.ndarray) -> bool:
        """Whether (count, receiver, sender) is this graph's edge set. The sensor keeps one order for one edge
        set (sorted by receiver, then sender), so the same arrays (a fixed graph: the sensor passes its
        topology's own) or equal ones are the quick answer; arrays of the same size that differ are compared
        as sets."""
        if count != self.robots or receiver.size != self.receiver.size:
            return False
        if receiver is self.receiver and sender is self.sender:
            return True
        if bool((receiver == self.receiver).all()) and bool((sender == self.sender).all()):
            return True
        mine = np.sort(self.receiver * count + self.sender)
        return bool(np.array_equal(mine, np.sort(np.asarray(receiver, dtype=np.int64) * count + sender)))

    def as_dict(self, control_dt: float) -> dict[str, Any]:
        """JSON form: counts, roots and, up to LIST_LIMIT robots, the edges as [sender, receiver] pairs."""
        small = self.robots <= LIST_LIMIT
        return {
            "time": round(self.step * control_dt, 9), "robots": self.robots, "edges": self.edges,
            "spanning_tree": self.spanning_tree, "roots": int(self.roots.size),
            "blind": self.blind, "unseen": self.unseen,
            "root_list": self.roots.tolist() if small else None,
            "edge_list": np.stack((self.sender, self.receiver), axis=1).tolist() if small else None,
        }


def sample_every(record_every: int) -> int:
    """The control steps between sampled graphs: the smallest multiple of the recorder's `every` that is at
    least SAMPLE_EVERY (so that samples fall on recorded rows)."""
    record_every = max(1, int(record_every))
    return record_every * -(-SAMPLE_EVERY // record_every)


class MeasuredGraph:
    """The measured graph over a run, sampled every `every` control steps (see the module's docstring):
    `due(step)` says whether a step is sampled, `update` accounts for one, `latest` names the run's last step."""

    def __init__(self, every: int = 1) -> None:
        self.every = max(1, int(every))
        self.samples = 0  # sampled control steps
        self.with_tree = 0  # of them, those whose graph had a directed spanning tree
        self.changes = 0  # sampled steps whose edge set differed from the previous sample's
        self.degree_sum = 0.0  # sum over samples of edges / robots (the mean in-degree = mean out-degree)
        self.blind_sum = self.unseen_sum = 0.0  # sums over samples of the blind and unseen shares
        self.first_without_tree: int | None = None  # the first sampled step without a directed spanning tree
        self.start: GraphAt | None = None
        self._sampled: GraphAt | None = None  # the last sampled step's graph
        self._latest: tuple[int, int, np.ndarray, np.ndarray] | None = None  # the run's last step, not analysed

    def due(self, step: int) -> bool:
        """Whether control step `step` is sampled (the first one always is)."""
        return self.start is None or step % self.every == 0

    def update(self, step: int, count: int, receiver: np.ndarray, sender: np.ndarray) -> None:
        """Account for sampled control step `step`'s measured edges (the arrays are kept, never written into)."""
        self._latest = (step, count, receiver, sender)
        graph = self._sampled
        if graph is None or not graph.same_edges(count, receiver, sender):
            if graph is not None:
                self.changes += 1
            graph = GraphAt.of(step, count, receiver, sender)
            self._sampled = graph
        if self.start is None:
            self.start = graph
        self.samples += 1
        if graph.spanning_tree:
            self.with_tree += 1
        elif self.first_without_tree is None:
            self.first_without_tree = step
        if count:
            self.degree_sum += graph.edges / count
            self.blind_sum += graph.blind / count
            self.unseen_sum += graph.unseen / count

    def latest(self, step: int, count: int, receiver: np.ndarray, sender: np.ndarray) -> None:
        """The run's last control step and its edges (sampled or not): the end graph, and a change after the
        last sample."""
        self._latest = (step, count, receiver, sender)

    @property
    def changed(self) -> bool:
        """Whether the edge set changed between sampled steps or after the last sample (by the last step)."""
        if self.changes:
            return True
        latest, sampled = self._latest, self._sampled
        return latest is not None and sampled is not None and not sampled.same_edges(*latest[1:])

    @property
    def spanning_tree_fraction(self) -> float | None:
        """The share of sampled control steps whose measured graph had a directed spanning tree."""
        return None if not self.samples else self.with_tree / self.samples

    def end(self) -> GraphAt | None:
        """The graph of the run's last step (analysed now, unless it is the last sample's edge set)."""
        latest, sampled = self._latest, self._sampled
        if latest is None:
            return None
        if sampled is not None and sampled.same_edges(*latest[1:]):
            return sampled if sampled.step == latest[0] else GraphAt(latest[0], *_fields(sampled))
        return GraphAt.of(*latest)

    def as_dict(self, control_dt: float) -> dict[str, Any]:
        """The summary's `measured_graph`: the sampling, the shares and means over samples, start and end."""
        samples = max(self.samples, 1)
        fraction = self.spanning_tree_fraction
        end = self.end()
        mean_degree = round(self.degree_sum / samples, 6)
        lost = self.first_without_tree
        return {
            "sampled_every": self.every, "samples": self.samples,
            "spanning_tree_fraction": None if fraction is None else round(fraction, 6),
            "first_without_spanning_tree": None if lost is None else round(lost * control_dt, 9),
            "changed": self.changed, "changes": self.changes,
            "mean_in_degree": mean_degree, "mean_out_degree": mean_degree,
            "blind_fraction": round(self.blind_sum / samples, 6),
            "unseen_fraction": round(self.unseen_sum / samples, 6),
            "start": None if self.start is None else self.start.as_dict(control_dt),
            "end": None if end is None else end.as_dict(control_dt),
        }


def graph_line(measured: dict[str, Any]) -> str | None:
    """The summary's `measured_graph` in one line (what `robotsim run` prints); None before any sample."""
    fraction = measured.get("spanning_tree_fraction")
    if fraction is None:
        return None
    every = measured.get("sampled_every", 1)
    sampled = "" if every == 1 else f", every {every}th sampled"
    start, end = measured.get("start") or {}, measured.get("end") or {}
    text = f"measured graph: directed spanning tree in {100.0 * fraction:.3g} % of control steps{sampled}, " \
           f"mean in/out-degree {measured.get('mean_in_degree', 0.0):.3g}"
    blind = measured.get("blind_fraction") or 0.0
    if blind:
        text += f", {100.0 * blind:.3g} % of robots measured no one"
    how = "changed" if measured.get("changed") else "fixed"
    return text + f", {start.get('edges', 0)} edges at the start, {end.get('edges', 0)} at the end ({how})"


def _fields(graph: GraphAt) -> tuple[Any, ...]:
    return graph.robots, graph.receiver, graph.sender, graph.blind, graph.unseen, graph.spanning_tree
