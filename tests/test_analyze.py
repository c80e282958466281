"""robotsim analyze: the graph's spectrum, consensus value, rates and bounds, as text and JSON."""

import json
import math

import numpy as np
import pytest
from robotsim.cli import main
from robotsim.config import load, loads
from robotsim.graph import analyze, static_topology
from robotsim.theory import analyze_world, bounds, fiedler_vector, predicted_rate

from conftest import world_text

JSON_KEYS = ("laplacian", "eigenvalues", "algebraic_connectivity", "fiedler_vector", "connected",
             "has_spanning_tree", "balanced", "consensus_weights", "predicted_consensus", "time_constant",
             "delay_bound", "period_bound", "delay_bound_continuous", "period_bound_continuous",
             "margin_eigenvalues", "delay_model")


def test_fig4_numbers(worlds_dir):
    data = analyze_world(load(worlds_dir / "paper_fig9_rendezvous.toml"))
    assert np.array(data["laplacian"]) == pytest.approx(np.array(
        [[2, -1, -1, 0, 0, 0], [-1, 4, -1, -1, 0, -1], [-1, -1, 3, 0, -1, 0],
         [0, -1, 0, 2, 0, -1], [0, 0, -1, 0, 2, -1], [0, -1, 0, -1, -1, 3]]))  # the paper's eq. (16)
    assert data["algebraic_connectivity"] == pytest.approx((5 - math.sqrt(5)) / 2)  # 1.382
    assert data["time_constant"] == pytest.approx(1 / 1.381966, rel=1e-5)
    assert data["shrink_100x_time"] == pytest.approx(math.log(100) / 1.381966, rel=1e-5)
    assert data["delay_bound_continuous"] == pytest.approx(0.29622, abs=1e-5)
    assert data["period_bound_continuous"] == pytest.approx(0.37716, abs=1e-5)
    # as it runs: h = dt = 10 ms, so the latency is a whole control step (T* + 2 latency, tau* - latency - ...)
    assert data["period_bound"] == pytest.approx(0.37716 + 2 * 0.01, abs=1e-5)
    assert data["margin_eigenvalues"]["delay_bound"] == pytest.approx([5.302776, 0.0], abs=1e-5)
    assert data["balanced"] and data["strongly_connected"]
    assert data["consensus_weights"] == pytest.approx([1 / 6] * 6)
    # the paper's x(0) = 1..6 meet at 3.5 (the look-ahead points sit one look-ahead further on)
    lookahead = 0.05
    assert data["predicted_consensus"][0] == pytest.approx(3.5 + lookahead)
    assert data["warnings"] == []


def test_fiedler_vector_is_the_second_eigenvector(worlds_dir):
    world = load(worlds_dir / "paper_fig9_rendezvous.toml")
    topology = static_topology(world.graph, world.robots.count, world.seed)
    v = fiedler_vector(topology)
    lap = np.array(analyze_world(world)["laplacian"])
    assert np.linalg.norm(v) == pytest.approx(1.0)
    assert lap @ v == pytest.approx(1.381966 * v, abs=1e-5)
    assert abs(v.sum()) < 1e-9


def test_json_output_has_the_promised_keys(worlds_dir, capsys):
    assert main(["analyze", str(worlds_dir / "future_unbalanced.toml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in JSON_KEYS:
        assert key in data, key
    assert data["balanced"] is False
    # a directed graph with a spanning tree has a delay margin: (pi/2 - |arg lambda|) / (g |lambda|), least
    eig = np.array([complex(*e) if isinstance(e, list) else e for e in data["eigenvalues"]])
    eig = eig[np.abs(eig) > 1e-9]
    expected = np.min((math.pi / 2 - np.abs(np.angle(eig))) / np.abs(eig))
    assert data["delay_bound_continuous"] == pytest.approx(expected, rel=1e-6)
    assert data["consensus_weights"] == pytest.approx([5 / 9, 1 / 9, 1 / 9, 1 / 9, 1 / 9])


def test_text_output_and_warnings(worlds_dir, capsys):
    assert main(["analyze", str(worlds_dir / "future_delay.toml")]) == 0
    out = capsys.readouterr().out
    assert "lambda_2 = 1.382" in out
    row = next(line for line in out.splitlines() if line.strip().startswith("delay tau*"))
    assert row.split()[2:8] == ["0.2962", "s", "0.2812", "s", "0.2", "s"] and row.endswith("5.303 / 5.303")
    assert "WARNING" not in out
    text = (worlds_dir / "future_delay.toml").read_text().replace("delay = 0.2 ", "delay = 0.4 ")
    data = analyze_world(loads(text, source="w"))
    assert len(data["warnings"]) == 1 and "0.4 s is at or above the stability margin" in data["warnings"][0]
    assert data["theory_applies"] is False and "beyond its margin" in data["theory_caveats"][0]


def test_split_graph_and_leader_not_root_are_warned():
    split = loads(world_text(graph='kind = "explicit"\nedges = [[0, 1]]'), source="w")
    data = analyze_world(split)
    assert not data["connected"] and data["components"] == [[0, 1], [2]]
    assert any("split" in w for w in data["warnings"])
    leader = loads(world_text(graph='kind = "explicit"\ndirected = true\nedges = [[1, 0], [1, 2]]',
                              controller='kind = "leader_follower"\nleader = 0\nspeed = 0.2'), source="w")
    data = analyze_world(leader)
    assert data["leader_is_root"] is False
    assert any("leader (robot 0) is not a root" in w for w in data["warnings"])


def test_period_bound_for_complex_eigenvalues():
    # directed 3-cycle: eigenvalues 0, 1.5 +- 0.866j; |1 - T lambda| < 1 iff T < 2 Re / |lambda|^2 = 1
    w = loads(world_text(graph='kind = "ring"\ndirected = true'), source="w")
    topology = static_topology(w.graph, 3, w.seed)
    b = bounds(analyze(topology), 1.0)
    assert b.period_bound == pytest.approx(1.0)
    # the delay margin of the complex pair: (pi/2 - arg lambda) / |lambda| with lambda = 1.5 + 0.866j
    assert b.delay_bound == pytest.approx((math.pi / 2 - math.atan2(math.sqrt(3) / 2, 1.5)) / math.sqrt(3))
    eig = analyze(topology).eigenvalues
    assert predicted_rate(eig, 1.0, 0.99) < 0 < predicted_rate(eig, 1.0, 1.01)


def test_analyze_user_errors_are_one_line(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "file not found" in err


def test_a_cameras_loss_alone_makes_the_graph_switch_in_the_caveats():
    # no [sensing] dropout: the loss is a camera's own, in bursts; the theory still says the graph switches
    plain = analyze_world(loads(world_text(graph='kind = "ring"'), source="w"))
    assert not any("graph switches" in w for w in plain["theory_caveats"])
    text = world_text(graph='kind = "ring"') + "\n[robot.camera]\nloss = 0.2\nburst = 5.0\n"
    lossy = loads(text, source="w")
    assert lossy.link_loss == (pytest.approx(0.2), True)
    assert any("graph switches" in w for w in analyze_world(lossy)["theory_caveats"])
