"""The safety campaign's world generator (tools/campaign.py) and the soak tool (tools/soak.py): designs
checked here, the campaign itself run under the slow marker (60 worlds) and by hand (docs/safety.md)."""

from __future__ import annotations

import importlib.util
import io
import math
import os

import pytest

TOOLS = os.path.join(os.path.dirname(__file__), "..", "tools")


def _tool(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(TOOLS, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


campaign = _tool("campaign")


def test_generator_is_seeded_per_world_and_covers_the_design():
    assert campaign.generate(5) == campaign.generate(5)
    assert campaign.generate(5) != campaign.generate(6)
    worlds = [campaign.generate(k) for k in range(300)]
    counts = [sum(g["count"] for g in w["robots"]) for w in worlds]
    assert min(counts) >= 2 and max(counts) <= 200 and max(counts) > 100 and min(counts) <= 3
    radii = [g["radius"] for w in worlds for g in w["robots"]]
    assert 0.05 <= min(radii) < 0.07 and 0.28 < max(radii) <= 0.3
    assert len({g["max_speed"] for w in worlds for g in w["robots"]}) > 100  # heterogeneous speeds
    assert {w["controller"]["kind"] for w in worlds} == {"rendezvous", "leader_follower", "flocking"}
    kinds = {(w["graph"]["kind"], w["graph"].get("directed", False)) for w in worlds}
    assert {("random", False), ("proximity", False), ("tree", False), ("ring", True), ("random", True)} <= kinds
    assert any("obstacles" in w for w in worlds) and any(not w["arena"]["walls"] for w in worlds)
    assert max(w["sensing"]["noise"] for w in worlds) <= 0.02 and max(w["sensing"]["dropout"] for w in worlds) <= 0.5
    assert all(w["sensing"]["faults"] == "all" and w["safety"]["enabled"] for w in worlds)


def test_delay_stays_within_half_the_stability_bound():
    from robotsim.theory import bounds, consensus_gain
    from robotsim.graph import analyze

    for k in range(12):
        world, topology = campaign.finish(campaign.generate(k))
        b = bounds(analyze(topology), consensus_gain(world))
        if b.lambda_max:
            tau_star = math.pi / (2 * world.controller.gain * b.lambda_max)
            assert world.sensing.delay <= tau_star / 2 + 1e-12


def test_one_world_runs_and_is_judged():
    row = campaign.run_world(6, duration=1.0)
    assert set(campaign.COLUMNS) >= set(row)
    assert row["nonfinite"] == 0 and row["robot_contacts"] == 0 and row["passed"], row
    assert "| all | all | 1 | 1 |" in campaign.table([row])
    assert row["cluster"] in ("pass", "fail", "n/a") or row["cluster"].startswith("n/a")


@pytest.mark.slow
def test_sixty_campaign_worlds_pass():
    rows = [campaign.run_world(k, duration=15.0) for k in range(60)]
    failed = [(r["world"], r["why"]) for r in rows if not r["passed"]]
    assert not failed, failed


def test_soak_smoke():
    soak = _tool("soak")
    out = io.StringIO()
    rows = soak.soak(robots=20, duration=1.0, every=10, window=0.5, out=out)
    assert len(rows) == 2 and all(r["rss"] > 0 and r["steps_per_second"] > 0 for r in rows)
    ok, line = soak.verdict(rows, max_growth=1e9, max_slowdown=1e9)
    assert ok and "RSS growth" in line
    assert not soak.verdict(rows[:1] + [dict(rows[1], rss=rows[0]["rss"] + 2e6)], 1e6, 1e9)[0]
    assert all(r["steps_per_cpu_second"] > 0 and r["steps_per_second"] > 0 for r in rows)
    assert "steps/s CPU" in out.getvalue() and "steps/s wall" in out.getvalue()


def test_soak_judges_speed_on_cpu_time_not_wall_time():
    """A window that the machine's load slowed in wall time only (the same CPU time) passes; one slower in CPU
    time fails."""
    soak = _tool("soak")
    steady = {"t": 0.0, "rss": 100e6, "steps_per_cpu_second": 100.0, "steps_per_second": 100.0}
    rows = [dict(steady, t=60.0 * k) for k in range(5)]
    loaded = rows[:4] + [dict(rows[4], steps_per_second=20.0)]  # neighbours took 80 % of the core
    ok, line = soak.verdict(loaded, max_growth=1e6, max_slowdown=1.5)
    assert ok and "wall steps/s median 100.0, slowest 20.0" in line
    slower = rows[:4] + [dict(rows[4], steps_per_cpu_second=50.0)]
    assert not soak.verdict(slower, max_growth=1e6, max_slowdown=1.5)[0]


def test_sweep_file_lists_each_world_as_zipped_tables():
    import tomllib

    data = tomllib.loads(campaign.sweep_text(4))
    assert data["mode"] == "zip" and data["world"] == "worlds/campaign_world.toml"
    axes = {axis["key"]: axis["values"] for axis in data["axes"]}
    assert set(axes) == set(campaign.SWEEP_AXES) and all(len(v) == 4 for v in axes.values())
    for k in range(4):
        world, _ = campaign.finish(campaign.generate(k))
        assert axes["graph"][k] == campaign.generate(k)["graph"]
        assert axes["sensing"][k]["delay"] == world.sensing.delay


def test_shipped_sweep_file_is_the_generator_s():
    """sweeps/campaign.toml is generated: its first worlds must be what the generator draws today (regenerate
    with `python tools/campaign.py --write-sweep sweeps/campaign.toml` after changing the design)."""
    import tomllib

    path = os.path.join(os.path.dirname(__file__), "..", "sweeps", "campaign.toml")
    with open(path, "rb") as handle:
        shipped = {axis["key"]: axis["values"] for axis in tomllib.load(handle)["axes"]}
    assert all(len(values) == 1000 for values in shipped.values())
    fresh = {axis["key"]: axis["values"] for axis in tomllib.loads(campaign.sweep_text(15))["axes"]}
    for key, values in fresh.items():
        assert shipped[key][:15] == values, key


@pytest.mark.slow
def test_sixty_campaign_worlds_pass_through_robotsim_sweep(tmp_path):
    """The first 60 worlds of the campaign, 15 s each, through `robotsim sweep` (serial), judged from runs.csv."""
    import shutil

    from robotsim import cli

    (tmp_path / "worlds").mkdir()
    shutil.copy(os.path.join(os.path.dirname(__file__), "..", "sweeps", "worlds", "campaign_world.toml"),
                tmp_path / "worlds")
    (tmp_path / "campaign.toml").write_text(campaign.sweep_text(60, duration=15.0), encoding="utf-8")
    assert cli.main(["sweep", str(tmp_path / "campaign.toml"), "-o", str(tmp_path / "out"), "--serial",
                     "--quiet"]) == 0
    rows = campaign.judge(str(tmp_path / "out" / "runs.csv"))
    assert len(rows) == 60
    # the cluster criterion is applied to the sweep's runs too (the worlds rebuilt from sweep.json): two of
    # these 60 can meet within 15 s with no obstacle across a robot's way (cluster_verdict)
    assert sum(r.get("cluster") in ("pass", "fail") for r in rows) >= 2
    failed = [(r["world"], r["why"]) for r in rows if not r["passed"]]
    assert not failed, failed


def test_world_230_keeps_its_margin_from_the_start():
    """Campaign world 230 (the sweep's seed): robot 10 never received robot 23, 7.8 cm away at the start, in
    its first nine control steps (dropout 37.5 %), drove at it blind and came within 2.3 cm against the 5 cm
    margin at 0.2 s. Listening before moving (robotsim.safety.listen_steps) keeps the margin."""
    from robotsim.simulation import Simulation

    data = campaign.generate(230)
    data["seed"] = 541850471  # the seed sweeps/campaign.toml runs it with
    data["sim"] = dict(data["sim"], duration=1.0)
    world, _ = campaign.finish(data)
    sim = Simulation(world, record=False)
    for _ in range(world.sim.control_steps):
        sim.step()
    summary = sim.summary()
    assert summary["start_clearance"] >= world.safety.margin
    assert summary["min_clearance_after_start"] >= world.safety.margin


def test_a_world_with_an_obstacle_across_a_robot_s_way_is_not_judged_on_its_cluster():
    """Sweep run 287 (the sweep's seed): robot 10 starts between the arena's wall and an obstacle that lies
    on its straight way to the meeting point, and stays behind it (the filter slides robots round robots,
    not round obstacles): 5.1 packing radii. cluster_verdict does not judge such a world; a world with the
    way clear (run 180) is judged."""
    import numpy as np

    from robotsim.simulation import Simulation

    assert campaign.segment_distance(np.array([[0.0, 0.0], [0.0, 1.0]]), (2.0, 0.0), (1.0, 1.0)) \
        == pytest.approx([1.0, math.sqrt(0.2)])
    verdicts = {}
    for k in (287, 180):
        data = campaign.generate(k)
        data["seed"] = 541850471
        world, topology = campaign.finish(data)
        theory = Simulation(world, record=False).theory
        summary = {"predicted_convergence_time": theory.get("predicted_convergence_time"),
                   "predicted_meeting_point": theory.get("predicted_meeting_point")}
        verdicts[k] = campaign.cluster_verdict(world, topology, summary, 1.0)[1]
    assert verdicts[287] == "n/a: obstacle between a robot and the meeting point"
    assert verdicts[180] in ("pass", "fail")


def test_judge_rebuilds_the_sweep_s_world_and_judges_cpu_step_times(tmp_path):
    """--judge on a sweep's runs.csv: the world comes from sweep.json (its count, not the summary's column), and
    a step whose CPU time is 50 medians fails the step criterion (wall times are not judged)."""
    import csv
    import shutil

    from robotsim.sweep import loads_sweep, run_sweep

    (tmp_path / "worlds").mkdir()
    shutil.copy(os.path.join(os.path.dirname(__file__), "..", "sweeps", "worlds", "campaign_world.toml"),
                tmp_path / "worlds")
    sweep = loads_sweep(campaign.sweep_text(1, duration=0.3), source=str(tmp_path / "campaign.toml"))
    assert run_sweep(sweep, tmp_path / "out", serial=True, progress=False).ok == 1
    runs = tmp_path / "out" / "runs.csv"
    (row,) = campaign.judge(str(runs))
    assert row["passed"], row["why"]
    assert row["robots"] == sum(g["count"] for g in campaign.generate(0)["robots"])
    with open(runs, newline="", encoding="utf-8") as handle:
        records = list(csv.DictReader(handle))

    def rewrite(rows):
        with open(runs, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    records[0]["step_time_max"] = str(1000 * float(records[0]["step_time_median"]))  # a wall stall: not judged
    rewrite(records)
    assert campaign.judge(str(runs))[0]["passed"]
    records[0]["step_cpu_max"] = str(60 * float(records[0]["step_cpu_median"]))
    rewrite(records)
    (row,) = campaign.judge(str(runs))
    assert not row["passed"] and "slow step" in row["why"]
