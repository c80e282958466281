"""What a run allocates and keeps (memory per robot): the neighbour list's dtypes and size, the
step's measurements released before the next search, the ownership rule of `Measurements` (docs/laws.md),
and the benchmark's memory warm-up. No memory sizes that depend on the allocator are asserted here."""

import copy
import weakref

import numpy as np
import pytest
from conftest import bench_module

from robotsim.config import loads
from robotsim.graph import DENSE_LIMIT
from robotsim.sensing import Measurements, NeighbourList
from robotsim.simulation import Simulation


def _swarm(n: int = 60, extra: str = "") -> Simulation:
    """The benchmark's scenario (tools/bench.py: proximity graph, safety on, its density) with n robots and
    `extra` TOML tables."""
    text = bench_module().world_text(n, seed=3, duration=1.0) + extra
    return Simulation(loads(text, source="memory.toml"), record=False)


def test_neighbour_list_keeps_int32_pairs_of_exactly_the_pairs_within_cutoff_plus_skin():
    rng = np.random.default_rng(1)
    positions = rng.uniform(0.0, 12.0, size=(300, 2))
    neighbours = NeighbourList(2.0, 0.4)
    search = neighbours.search(positions)
    receiver, sender = neighbours.candidates
    assert receiver.dtype == np.int32 and sender.dtype == np.int32  # 8 bytes a kept pair, not 16
    offset = positions[sender] - positions[receiver]
    assert (np.hypot(offset[:, 0], offset[:, 1]) <= 2.4).all()
    i, j = np.triu_indices(len(positions), k=1)
    both_ways = 2 * int((np.hypot(*(positions[i] - positions[j]).T) <= 2.4).sum())
    assert receiver.size == both_ways  # no spare rows kept
    # the queries over the int32 candidates still give int64 directed pairs within the radius
    near_receiver, near_sender, _ = search.neighbours(2.0)
    assert near_receiver.dtype == np.int64 and near_sender.dtype == np.int64


def test_a_steps_measurements_are_released_before_the_next_neighbour_search(monkeypatch):
    sim = _swarm()
    kept: list[weakref.ref] = []
    alive_at_search: list[bool] = []
    measure, search = sim.measure, NeighbourList.search

    def measure_and_watch() -> Measurements:
        measured = measure()
        kept.append(weakref.ref(measured))
        return measured

    def search_and_check(self, positions):
        alive_at_search.append(kept[-1]() is not None)
        return search(self, positions)

    sim.measure = measure_and_watch
    monkeypatch.setattr(NeighbourList, "search", search_and_check)
    for _ in range(3):
        sim.step()
    assert alive_at_search == [False, False, False]  # the record's per-edge arrays and the search's not both alive


def _frozen(record: Measurements) -> dict:
    return {name: copy.deepcopy(getattr(record, name)) for name in Measurements.__dataclass_fields__}


@pytest.mark.parametrize("extra", [
    "",
    "[sensing]\nnoise = 0.01\ndelay = 0.05\ndropout = 0.1\n",
    "[sensing]\nnoise = 0.01\ndelay = 0.03\nfaults = \"all\"\n",
])
def test_a_kept_measurements_record_is_never_overwritten_by_later_steps(extra):
    """The ownership rule (docs/laws.md): a law or observer may keep a step's Measurements past the step, and
    every array in it stays as it was; the simulation never reuses a handed-out array as a buffer."""
    sim = _swarm(40, extra)
    records: list[tuple[Measurements, dict]] = []
    measure = sim.measure

    def measure_and_keep() -> Measurements:
        measured = measure()
        records.append((measured, _frozen(measured)))
        return measured

    sim.measure = measure_and_keep
    for _ in range(25):
        sim.step()
    assert len(records) == 25
    for measured, frozen in records:
        for name, value in frozen.items():
            now = getattr(measured, name)
            if isinstance(value, np.ndarray):
                assert np.array_equal(now, value, equal_nan=True), name
            else:  # (a report field no reader declared is one NotGathered placeholder throughout)
                assert now is value or now == value, name


REPORTED = ("sender_speed", "sender_turn_rate", "sender_budget", "near_radius", "near_max_speed")


@pytest.mark.parametrize("extra", [
    "",
    "[sensing]\nnoise = 0.01\ndelay = 0.05\ndropout = 0.1\n",
])
def test_what_neighbours_report_reads_the_same_steps_later(extra):
    """A record's reported fields (what each sender or sensed robot says of itself) read 25 steps later give
    what a twin run's records read at once gave: the arrays they come from are never written into (under
    delay, the ring buffer's rows are)."""
    eager, late = _swarm(40, extra), _swarm(40, extra)
    for sim in (eager, late):  # every report field gathered, as if a law declared them all
        sim.sensor.declare(frozenset(REPORTED), "test")
    read_now: list[dict] = []
    kept: list[Measurements] = []
    measure_eager, measure_late = eager.measure, late.measure

    def measure_and_read() -> Measurements:
        measured = measure_eager()
        read_now.append({name: getattr(measured, name).copy() for name in REPORTED})
        return measured

    def measure_and_keep() -> Measurements:
        measured = measure_late()
        kept.append(measured)
        return measured

    eager.measure, late.measure = measure_and_read, measure_and_keep
    for _ in range(25):
        eager.step()
        late.step()
    assert np.array_equal(eager.poses, late.poses)
    assert any(len(m.sender) and len(m.near_receiver) for m in kept)
    for measured, want in zip(kept, read_now, strict=True):
        for name in REPORTED:
            assert np.array_equal(getattr(measured, name), want[name]), name


def test_bench_warm_up_takes_the_sparse_graph_analysis_that_large_runs_take(monkeypatch):
    """The bench's memory baseline is taken after code that every N > DENSE_LIMIT run loads once (scipy's
    sparse eigensolver), so that it is not counted per robot."""
    import robotsim.graph

    bench = bench_module()
    analysed: list[int] = []
    analyze = robotsim.graph.analyze

    def watched(topology):
        analysed.append(topology.count)
        return analyze(topology)

    monkeypatch.setattr(robotsim.graph, "analyze", watched)
    bench.warm_up()
    assert max(analysed) > DENSE_LIMIT


def test_bench_ours_slope_cancels_what_a_process_pays_once():
    bench = bench_module()
    fixed, per_robot = 1.5e6, 2500.0  # bytes once, bytes per robot
    rows = [{"robots": n, "pipeline_bytes_per_robot": (fixed + per_robot * n) / n} for n in (10, 1000, 5000)]
    rows.append({"robots": 1000, "after_s": 20.0, "pipeline_bytes_per_robot": 1e9})  # a packed row: not a point
    [(a, b, slope)] = bench.ours_slopes(rows)
    assert (a, b) == (1000, 5000) and slope == pytest.approx(per_robot)


def test_bench_peak_reset_forgets_an_earlier_peak():
    import resource

    bench = bench_module()
    block = np.ones(40_000_000 // 8)  # 40 MB touched, then freed: the process's peak so far
    del block
    bench.release_free_heap()
    if not bench.reset_peak():
        pytest.skip("no /proc/self/clear_refs here")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    assert peak < bench._rss_bytes() + 20_000_000  # noqa: SLF001 - the bench reads its resident set so


def test_the_last_graphs_search_is_let_go_before_the_next_query(monkeypatch):
    """Nothing holds the last proximity graph's search when the next graph's query allocates, so the two
    queries' arrays are not alive together."""
    import robotsim.sensing

    sim = _swarm()
    sim.step()
    last = weakref.ref(sim.search)
    alive_at_query: list[bool] = []
    query, topology = robotsim.sensing.radius_queries_bounded, sim.sensor.topology
    building = [False]

    def watched(*args):
        if building[0]:  # the next graph's query (the clearance accounting may query the last search first)
            alive_at_query.append(last() is not None)
        return query(*args)

    def next_graph(*args):
        building[0] = True
        try:
            return topology(*args)
        finally:
            building[0] = False

    monkeypatch.setattr(robotsim.sensing, "radius_queries_bounded", watched)
    sim.sensor.topology = next_graph
    sim.step()
    assert alive_at_query == [False]


def test_a_large_split_graph_is_analysed_without_the_shift_invert_solve(monkeypatch):
    """A split graph's lambda_2 is 0 exactly: the analysis skips the shift-invert eigensolve, whose sparse LU
    was the start-up's memory peak (a random swarm's proximity graph at t = 0 is usually split)."""
    import scipy.sparse.linalg

    from robotsim.graph import Topology, analyze, dense_laplacian

    half = DENSE_LIMIT // 2 + 50
    k = np.arange(half)
    sender = np.concatenate((k, (k + 1) % half))
    receiver = np.concatenate(((k + 1) % half, k))
    sender, receiver = np.concatenate((sender, sender + half)), np.concatenate((receiver, receiver + half))
    order = np.lexsort((sender, receiver))
    split = Topology(2 * half, sender[order], receiver[order], np.ones(len(sender)), False)
    shifts: list[object] = []
    eigsh = scipy.sparse.linalg.eigsh

    def watched(*args, **kwargs):
        shifts.append(kwargs.get("sigma"))
        return eigsh(*args, **kwargs)

    monkeypatch.setattr(scipy.sparse.linalg, "eigsh", watched)
    report = analyze(split)
    assert shifts == [None]  # lambda_max only
    assert report.algebraic_connectivity == 0.0 and not report.connected
    dense = np.linalg.eigvalsh(dense_laplacian(split))
    assert report.spectrum is not None
    np.testing.assert_allclose(report.spectrum.real, [0.0, 0.0, dense.max()], rtol=1e-9, atol=1e-12)


def test_the_sparse_extremes_depend_on_the_graph_alone_not_on_earlier_solves():
    """ARPACK's default start vector comes from state that persists across calls in a process; analyze gives
    it a fixed one, so a reset or a sweep worker's later run predicts the very same bits."""
    from robotsim.graph import Topology, analyze

    rng = np.random.default_rng(4)
    positions = rng.uniform(0.0, 30.0, size=(DENSE_LIMIT + 200, 2))
    search = NeighbourList(2.5, 0.4, radii=(2.5,)).search(positions)
    receiver, sender, _ = search.neighbours(2.5)
    graph = Topology(len(positions), sender, receiver, np.ones(len(sender)), False)
    first = analyze(graph).spectrum
    analyze(Topology(len(positions), receiver, sender, np.full(len(sender), 2.0), False))  # another solve between
    again = analyze(graph).spectrum
    assert first is not None and again is not None
    assert first.tobytes() == again.tobytes()
