"""tools/bench.py runs end to end on tiny N (so it cannot rot); nothing here is timed."""

import json
import os
import subprocess
import sys

from conftest import ROOT, bench_module

BENCH = ROOT / "tools" / "bench.py"


def test_bench_runs_on_tiny_n_and_writes_json_and_markdown(tmp_path, monkeypatch):
    out = tmp_path / "bench.json"
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, str(BENCH), "--robots", "3,8", "--steps", "3", "--warmup", "1",
                           "--video", "4", "--frames", "3", "--repeat", "2", "--packed", "5", "--packed-after", "0.05", "--growth-steps", "4",
                           "--whole", "paper_fig6_robot2_moves", "--no-startup", "--json", str(out), "--markdown"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    results = json.loads(out.read_text())
    assert [r["robots"] for r in results["robots"]] == [3, 8]
    for r in results["robots"]:
        assert set(r["stages"]) == {"sense", "control", "safety", "actuate", "physics", "record"}
        assert r["total"]["median_ms"] > 0 and r["physics_floor"]["median_ms"] > 0
        assert r["ratio"] > 0 and r["bytes_per_robot"] is not None
        assert len(r["repeat_medians_ms"]) == 2 and r["total"]["median_ms"] == min(r["repeat_medians_ms"])
        # memory split: beyond the recorder = pymunk's own objects + ours
        assert r["pymunk_bytes_per_robot"] >= 0 and r["recorder_bytes"] > 0
        assert r["pipeline_bytes_per_robot"] == r["bytes_per_robot"] - r["pymunk_bytes_per_robot"]
    packed = results["packed"][0]
    assert packed["robots"] == 5 and packed["warmup"] == 5 and packed["after_s"] == 0.05
    assert packed["growth_steps"] == 3 + 4
    assert packed["pipeline_bytes_per_robot"] == packed["bytes_per_robot"] - packed["pymunk_bytes_per_robot"]
    assert packed["malloc_growth_bytes_per_step"] is None or isinstance(packed["malloc_growth_bytes_per_step"], float)
    assert "Late in the run" in done.stdout
    [whole] = results["whole"]
    assert whole["world"] == "paper_fig6_robot2_moves" and whole["wall_s"] > 0
    assert whole["wall_per_simulated_s"] == whole["wall_s"] / whole["simulated_s"]
    assert "| paper_fig6_robot2_moves |" in done.stdout
    assert "| 5 packed (0.05 s) |" in done.stdout  # the packed timing is a row of the main table
    video = results["video"][0]
    assert video["robots"] == 4 and video["end_to_end_fps"] > 0
    assert "| N | edges | total ms" in done.stdout and "end to end" in done.stdout
    assert "KB/robot: total | pymunk | ours | recorder" in done.stdout

    # the docs tables are regenerated from saved results by one command, between the markers
    doc = tmp_path / "doc.md"
    doc.write_text("before\n<!-- bench:begin -->\nold\n<!-- bench:end -->\nafter\n")
    bench = bench_module()
    assert bench.update_block(doc, bench.markdown(results))
    text = doc.read_text()
    assert "old" not in text and "| N | edges" in text and text.startswith("before") and text.endswith("after\n")
    # --update-docs rewrites docs/performance.md's block alone: the README keeps its own words, markers or not
    root = tmp_path / "root"
    (root / "docs").mkdir(parents=True)
    block = "before\n<!-- bench:begin -->\nold\n<!-- bench:end -->\nafter\n"
    for name in ("README.md", "docs/performance.md"):
        (root / name).write_text(block)
    monkeypatch.setattr(bench, "ROOT", root)
    assert bench.main(["--from-json", str(out), "--update-docs"]) == 0
    assert (root / "docs/performance.md").read_text() == text and (root / "README.md").read_text() == block
    (root / "docs/performance.md").write_text("no markers\n")  # nothing to rewrite: an error, not silence
    assert bench.main(["--from-json", str(out), "--update-docs"]) == 1
    monkeypatch.undo()
    # per-robot memory of a handful of robots is page-size noise (it can read below zero): shown as "-",
    # from MEMORY_FROM robots on as KB
    row = next(line for line in text.splitlines() if line.startswith("| 3 | "))
    assert row.split(" | ")[8:11] == ["-", "-", "-"]
    big = dict(results["robots"][0], robots=bench.MEMORY_FROM, peak_bytes=-4096)
    assert "-0.04" in bench._memory(big)
    # saved runs merge: per N the quickest run, its repeats counted with the others', the lowest floor
    import copy

    other = copy.deepcopy(results)
    other["robots"][0]["total"]["median_ms"] = results["robots"][0]["total"]["median_ms"] / 2
    other["robots"][1]["total"]["median_ms"] = results["robots"][1]["total"]["median_ms"] * 2
    other["robots"][1]["physics_floor"]["median_ms"] = results["robots"][1]["physics_floor"]["median_ms"] / 4
    merged = bench.merge([results, other])
    assert [r["total"]["median_ms"] for r in merged["robots"]] == [other["robots"][0]["total"]["median_ms"],
                                                                   results["robots"][1]["total"]["median_ms"]]
    assert merged["robots"][1]["physics_floor"]["median_ms"] == other["robots"][1]["physics_floor"]["median_ms"]
    assert merged["robots"][0]["repeats"] == 4 and len(merged["robots"][0]["repeat_medians_ms"]) == 4
    assert merged["packed"] == results["packed"] and merged["video"] == results["video"]
    assert "best of 4 runs per N" in bench.markdown(merged) and "2 runs of `python tools/bench.py`" in bench.markdown(merged)
    assert "merged" not in bench.markdown(results)
    # with the leanest pymunk robots measured (from MEMORY_FROM robots on), the memory note gives them
    assert "leanest robots pymunk" not in text
    results["robots"][1]["pymunk_least_bytes_per_robot"] = 2200.0
    assert "take 2.15 KB per robot at N = 8" in bench.markdown(results)


def test_bench_world_is_the_stated_scenario():
    bench = bench_module()
    from robotsim.config import loads

    world = loads(bench.world_text(50), source="bench.toml")
    assert world.robots.count == 50
    assert world.sim.control_dt == world.sim.dt == 0.01
    assert world.graph.kind == "proximity" and world.graph.radius == 2.0
    assert world.safety.enabled and world.controller.kind == "rendezvous"
    area = world.arena.width * world.arena.height
    assert abs(area / 50 - 1.6) < 1e-6


def test_bench_measures_the_leanest_pymunk_robots_below_the_tank_pattern():
    # the floor under the memory target: one body and one circle per robot hold less than the simulation's
    # own pymunk robots (a control body and two joints more each), each measured in a fresh process
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", PYTHONPATH=str(ROOT))

    def held(kind: str) -> int:
        done = subprocess.run([sys.executable, str(BENCH), f"--one-{kind}", "400"], capture_output=True, text=True,
                              env=env, timeout=120)
        assert done.returncode == 0, done.stderr
        return next(iter(json.loads(done.stdout.strip().splitlines()[-1]).values()))

    least, tank = held("least"), held("physics")
    assert 0 < least < tank


def test_bench_growth_check_catches_a_leak_of_bytes_per_step_at_any_n():
    # per robot-step, 160 bytes a step at N = 1000 is 0.16 B: resident memory alone let such a leak pass
    bench = bench_module()
    packed = {"robots": 1000, "after_s": 20.0, "steps": 200, "growth_steps": 2200, "growth_bytes_per_step": 160.0}
    [(name, met, measured)] = bench.check_targets({"packed": [dict(packed, malloc_growth_bytes_per_step=160.0)]})
    assert not met and "malloc'd" in name and measured == "0.160 B, 160.0 B" and "over the last 2200" in name
    [(_, met, _)] = bench.check_targets({"packed": [dict(packed, malloc_growth_bytes_per_step=3.0)]})
    assert met
    [(name, met, _)] = bench.check_targets({"packed": [dict(packed, malloc_growth_bytes_per_step=None)]})
    assert met and "malloc" not in name  # no mallinfo2 (not glibc): resident memory alone


def test_bench_reports_start_up_and_the_kernels_compile_time():
    bench = bench_module()
    results = {"startup": {"check": {"command": "robotsim check w.toml", "best_s": 0.25, "walls_s": [0.25, 0.3]},
                           "run": {"command": "robotsim run w.toml --no-video", "best_s": 1.7, "walls_s": [1.7]}},
               "jit": {"compile_s": 9.0, "cold_first_step_s": 9.001, "cold_next_step_s": 0.001,
                       "cached_first_step_s": 0.04, "cached_next_step_s": 0.001, "cold_run_s": 11.0, "cached_run_s": 1.2}}
    targets = {name: (met, measured) for name, met, measured in bench.check_targets(results)}
    assert targets["start-up: `robotsim check w.toml` <= 0.3 s wall (fresh process)"] == (True, "0.25 s")
    assert targets["start-up: `robotsim run w.toml --no-video` <= 1.5 s wall (fresh process)"] == (False, "1.70 s")
    [(jit_met, jit_measured)] = [v for k, v in targets.items() if k.startswith("JIT")]
    assert jit_met and jit_measured == "40.0 ms"
    results["jit"]["cached_first_step_s"] = 5.0  # a second process that compiles again
    assert not [met for name, met, _ in bench.check_targets(results) if name.startswith("JIT")][0]
    text = bench.markdown(dict(results, machine=bench.machine(), robots=[], video=[]))
    assert "compiles the kernels (9.0 s)" in text and "then 1.20 s in a second process" in text


def test_jit_child_times_import_and_first_steps():
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, str(BENCH), "--one-jit", "5"], capture_output=True, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    step = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(step) == {"first_step_s", "next_step_s"} and all(v > 0 for v in step.values())


def test_bench_compares_two_builds_pair_by_pair(tmp_path, capsys):
    bench = bench_module()

    def run(total: float, floor_ratio: float, sense: float, *, packed: bool = True, check: float = 0.1) -> dict:
        def row(n: int, **extra) -> dict:
            stages = {name: {"median_ms": 0.01} for name in bench.STAGES}
            stages["sense"] = {"median_ms": sense}
            return dict(robots=n, total={"median_ms": total}, ratio=floor_ratio, stages=stages, **extra)

        return {"robots": [row(10)], "packed": [row(1000, after_s=20.0)] if packed else [],
                "startup": {"check": {"best_s": check}}}

    # three pairs measured in turn: the machine slowed between them, the new build is 0.8 of the base in each
    bases = [run(1.0, 2.0, 0.5), run(2.0, 2.0, 1.0), run(4.0, 2.0, 2.0, packed=False)]
    news = [run(0.8, 1.6, 0.25), run(1.6, 1.6, 0.5), run(3.2, 1.6, 1.0, packed=False, check=0.2)]
    for k, (b, n) in enumerate(zip(bases, news, strict=True)):
        (tmp_path / f"base-{k}.json").write_text(json.dumps(b))
        (tmp_path / f"new-{k}.json").write_text(json.dumps(n))
    paths = [",".join(str(tmp_path / f"{side}-{k}.json") for k in range(3)) for side in ("base", "new")]
    assert bench.main(["--compare", *paths]) == 0
    rows = {line.split(" | ")[0].lstrip("| "): line for line in capsys.readouterr().out.splitlines()}
    assert rows["N = 10: total ms"] == "| N = 10: total ms | 2 | 1.6 | 0.8 (0.8-0.8) |"  # medians over runs
    assert rows["N = 10: total / floor"].endswith("| 0.8 (0.8-0.8) |")
    assert rows["N = 10: sense ms"].endswith("| 0.5 (0.5-0.5) |")
    assert rows["start-up, check: wall s"].endswith("| 1 (1-2) |")  # the median of the ratios, not of the runs
    assert not any(name.startswith("N = 1000 packed") for name in rows)  # a figure one run lacks is left out
    assert bench.main(["--compare", paths[0], str(tmp_path / "new-0.json")]) == 2  # pairs need both sides


def test_two_builds_stepped_in_turn_give_every_stages_ratio():
    """tools/alternate.py with this checkout as both builds: a row per figure (total and each stage), spread
    and packed, each with both builds' medians and the blocks' new / base ratio and spread."""
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "alternate.py"), str(ROOT), "--robots", "4",
                           "--packed", "5", "--packed-after", "0.05", "--blocks", "2", "--block-steps", "2"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = [line.split("|")[1:-1] for line in done.stdout.splitlines() if line.startswith(("| 4 |", "| 5 packed"))]
    figures = ["total", "sense", "control", "safety", "actuate", "physics", "record"]
    assert [row[1].strip() for row in rows] == figures * 2
    for row in rows:
        base, new, ratio = (float(row[k]) for k in (2, 3, 4))
        assert base > 0 and new > 0 and ratio > 0
        low, high = (float(x) for x in row[6].split("-"))
        assert low <= ratio <= high
