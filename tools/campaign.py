"""The safety campaign: seeded random worlds under faulty sensing, each checked against the pass criteria.

    python tools/campaign.py --count 1000 --csv campaign.csv     # the full campaign (hours on 2 cores)
    python tools/campaign.py --count 20 --start 100              # worlds 100..119 only

World k is drawn from its own seed (CAMPAIGN_SEED, k), so any world can be rerun alone, and the worlds do
not depend on how many are run. Each world:

- N from 2 to 200 (log-uniform), one to three robot groups with radii 0.05-0.3 m and max speeds 0.2-1 m/s;
- an arena sized for the robots (6 to 20 times their area), walls or not, up to three disc obstacles;
- a random (Erdos-Renyi), proximity, directed (directed random or directed ring) or tree graph;
- rendezvous, leader-follower (heading) or flocking, safety on with its default margin;
- noise up to 2 cm, a delay up to half the stability bound tau* = pi / (2 gain lambda_max) (capped at 0.2 s),
  dropout up to 50 %, on the collision channel too (`[sensing] faults = "all"`).

The camera trust campaign (`--fov 90`, ...): the same worlds with every robot's consensus sensor a camera of
that field of view with line of sight (`[robot.camera]`), the safety filter on its own all-round ring
(`[safety] sensor = "ring"`, its faults [sensing]'s): the ring keeps the robots apart whatever the cameras see.
The graph then follows the view (directed, changing), so clusters are not judged.

Pass: 0 robot and 0 wall contacts, no non-finite pose or command, no exception, no control step slower than
50 times the run's median step (CPU time of the process, after WARM_UP steps: on a shared machine wall time
measures the neighbours), and, for rendezvous worlds that could meet within the run, a final cluster within
1.5 times the hexagonal packing of discs of radius sqrt(mean r^2) + margin/2 + E/2, where E is the world's
sensing error bound for a robot at rest without dropout (robotsim.faults: 4 sigma + max_speed delay): the filter
keeps resting centres r_i + r_j + margin + E apart, so that is the tightest cluster it allows (`cluster_verdict`
says which worlds are judged, and why not: among others, none with an obstacle across a robot's way to the
meeting point, since the filter does not plan round obstacles).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
import traceback

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from robotsim.config import from_dict  # noqa: E402

CAMPAIGN_SEED = 20261216
DURATION = 30.0  # s of simulated time per world
STEP_SLOWDOWN = 50.0  # no step slower than this many median steps
CLUSTER_FACTOR = 1.5
WARM_UP = 2  # first control steps left out of the step times (first neighbour lists, lazy imports)
GRAPHS = ("random", "proximity", "directed", "tree")
LAWS = ("rendezvous", "leader_follower", "flocking")
COLUMNS = ("world", "robots", "graph", "law", "noise", "delay", "dropout", "walls", "obstacles", "robot_contacts",
           "wall_contacts", "min_clearance", "nonfinite", "step_time_median", "step_time_max", "cluster_ratio", "cluster",
           "passed", "why", "wall_seconds", "fov", "steps", "min_clearance_after_start")


def with_camera(data: dict, fov: float, line_of_sight: bool = True) -> dict:
    """World data with every robot's consensus sensor a camera of `fov` degrees (line of sight by default),
    the safety filter on its ring: the camera trust campaign."""
    data = dict(data)
    data["robot"] = {"camera": {"fov": float(fov), "line_of_sight": bool(line_of_sight)}}
    data["safety"] = dict(data["safety"], sensor="ring")
    return data


def generate(k: int) -> dict:
    """World k of the campaign, as the dict a world file parses to (delay still relative: see `finish`)."""
    rng = np.random.default_rng([CAMPAIGN_SEED, k])
    n = int(round(math.exp(rng.uniform(math.log(2), math.log(200)))))
    groups = int(rng.integers(1, 4)) if n >= 3 else 1
    sizes = np.diff(np.sort(np.concatenate(([0, n], rng.choice(np.arange(1, n), size=groups - 1, replace=False)))))
    radii = rng.uniform(0.05, 0.3, size=groups)
    speeds = rng.uniform(0.2, 1.0, size=groups)
    area = float(np.sum(sizes * math.pi * (radii + 0.05) ** 2)) * rng.uniform(6.0, 20.0)
    side = max(3.0, math.sqrt(area))
    aspect = rng.uniform(0.7, 1.4)
    width, height = round(side * aspect, 2), round(side / aspect, 2)
    walls = bool(rng.random() < 0.7)
    obstacles = []
    for _ in range(int(rng.integers(0, 4))):
        r = float(rng.uniform(0.2, 0.8))
        obstacles.append({"center": [round(float(rng.uniform(r, width - r)), 3),
                                     round(float(rng.uniform(r, height - r)), 3)], "radius": round(r, 3)})
    graph_kind = GRAPHS[int(rng.integers(len(GRAPHS)))]
    if graph_kind == "random":
        graph = {"kind": "random", "p": round(min(1.0, 3 * math.log(max(n, 2)) / n + 0.05), 4)}
    elif graph_kind == "proximity":
        graph = {"kind": "proximity", "radius": round(float(rng.uniform(1.5, 3.0)), 3)}
    elif graph_kind == "directed":
        graph = ({"kind": "ring", "directed": True} if rng.random() < 0.5 else
                 {"kind": "random", "directed": True, "p": round(min(1.0, 4 * math.log(max(n, 2)) / n + 0.05), 4)})
    else:
        graph = {"kind": "tree", "branching": int(rng.integers(2, 4))}
    law = LAWS[int(rng.integers(len(LAWS)))]
    controller: dict = {"kind": law, "gain": round(float(rng.uniform(0.5, 2.0)), 3)}
    if law != "rendezvous":
        controller["speed"] = round(float(min(speeds)) * 0.5, 3)
    world = {
        "name": f"campaign {k}", "seed": int(rng.integers(0, 2**32)),
        "sim": {"dt": 0.01, "control_dt": 0.02, "duration": DURATION},
        "arena": {"width": width, "height": height, "walls": walls},
        "robots": [{"count": int(c), "placement": {"kind": "random"}, "heading": "random",
                    "radius": round(float(r), 3), "max_speed": round(float(v), 3)} for c, r, v in
                   zip(sizes, radii, speeds)],
        "obstacles": obstacles,
        "graph": graph,
        "controller": controller,
        "safety": {"enabled": True},
        "sensing": {"noise": round(float(rng.uniform(0.0, 0.02)), 4), "dropout": round(float(rng.uniform(0.0, 0.5)), 3),
                    "faults": "all"},
        "record": {"every": 10},
        "_delay_fraction": float(rng.uniform(0.0, 0.5)),  # of tau*, resolved by `finish`
    }
    if not obstacles:
        del world["obstacles"]
    return world


def finish(data: dict):
    """The World for a generated dict: the delay set to its fraction of tau* (from the graph at t = 0)."""
    from robotsim.theory import bounds, consensus_gain
    from robotsim.graph import analyze, proximity_topology, static_topology

    data = dict(data)
    fraction = data.pop("_delay_fraction")
    world = from_dict(data, source=f"<{data['name']}>")
    n = world.robots.count
    topology = static_topology(world.graph, n, world.seed)
    if topology is None:
        from scipy.spatial import cKDTree

        topology = proximity_topology(n, cKDTree(world.robots.positions).query_pairs(
            world.graph.radius, output_type="ndarray"))
    b = bounds(analyze(topology), consensus_gain(world))
    lam = b.lambda_max or 0.0
    tau_star = math.pi / (2 * world.controller.gain * lam) if lam > 0 else math.inf
    delay = min(0.2, fraction * tau_star)
    delay = math.floor(delay / world.sim.control_dt) * world.sim.control_dt  # whole steps, never above
    data["sensing"] = dict(data["sensing"], delay=round(delay, 6))
    return from_dict(data, source=f"<{data['name']}>"), topology


def segment_distance(starts: np.ndarray, end, point) -> np.ndarray:
    """(N,) distance (m) from `point` to each segment from starts[i] (N, 2) to `end`."""
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    direction = np.asarray(end, dtype=float) - starts
    length2 = np.einsum("ij,ij->i", direction, direction)
    along = np.einsum("ij,ij->i", np.asarray(point, dtype=float) - starts, direction)
    t = np.clip(np.divide(along, length2, out=np.zeros(len(starts)), where=length2 > 0), 0.0, 1.0)
    closest = starts + t[:, None] * direction
    return np.hypot(*(closest - np.asarray(point, dtype=float)).T)


def cluster_verdict(world, topology, summary: dict, spread: float) -> tuple[float | None, str]:
    """(cluster ratio, "pass" | "fail" | why it is not judged) for a rendezvous world.

    The ratio is the final spread over the hexagonal-packing radius of N discs of the robots' area-equivalent
    radius sqrt(mean r^2) plus margin/2 plus E/2 (what the filter keeps between robots at rest: E is the
    sensing error bound of a measurement of a neighbour by a robot standing still, without dropout,
    NOISE_SIGMAS sigma + max_speed delay, robotsim.faults). It is judged where it means something: rendezvous
    on a fixed graph with a spanning tree, whose predicted convergence time (linear theory, robotsim.theory)
    plus the slowest robot's travel to the meeting point at its max_speed (plus the start's listening time,
    robotsim.safety.listen_steps) is within half the run, no obstacle
    within 1.5 packing radii of the predicted meeting point (robots cannot pack on top of an obstacle), and no
    obstacle across any robot's straight way to it: the filter is reactive, not a planner, and its deadlock
    rule slides robots round robots, not round obstacles, so a robot whose goal lies behind an obstacle may
    stay there (docs/safety.md, "The 1000-world campaign")."""
    from robotsim.faults import NOISE_SIGMAS
    from robotsim.geometry import hex_packing_radius
    from robotsim.graph import analyze

    if world.controller.kind != "rendezvous":
        return None, "n/a"
    E = NOISE_SIGMAS * world.sensing.noise + float(world.robots.max_speed.max()) * world.sensing.delay
    radius = math.sqrt(float(np.mean(world.robots.radius ** 2))) + world.safety.margin / 2 + E / 2
    packing = hex_packing_radius(world.robots.count, radius)
    ratio = round(spread / packing, 3)
    spanning = summary.get("graph.has_spanning_tree")
    if spanning is None:
        spanning = analyze(topology).has_spanning_tree
    if world.graph.kind == "proximity" or not spanning:
        return ratio, "n/a: switching or split graph"
    meets = summary.get("predicted_convergence_time")
    point = summary.get("predicted_meeting_point")
    # travel at max_speed to the meeting point (saturation, which the linear prediction leaves out); without
    # the point, half the arena's diagonal at the slowest robot's speed bounds it
    speed = np.maximum(world.robots.max_speed, 1e-9)
    if point is not None:
        travel = float(np.max(np.hypot(*(world.robots.positions - np.asarray(point)).T) / speed))
    else:
        travel = 0.5 * math.hypot(world.arena.width, world.arena.height) / float(speed.min())
    from robotsim.safety import listen_steps

    waits = listen_steps(world) * world.sim.control_dt  # s the robots hold still at the start (dropout)
    if meets is None or meets + travel + waits > world.sim.duration / 2:
        return ratio, "n/a: too slow to meet in the run"
    if point is None and world.arena.obstacles:
        return ratio, "n/a: obstacles, meeting point unknown"
    if point is not None:
        for cx, cy, r in world.arena.obstacles:
            if math.hypot(point[0] - cx, point[1] - cy) < r + CLUSTER_FACTOR * packing:
                return ratio, "n/a: obstacle at the meeting point"
        # the filter keeps r_i + margin/2 (+ the noise bound) from an obstacle's surface
        keep = world.robots.radius + world.safety.margin / 2 + NOISE_SIGMAS * world.sensing.noise
        for cx, cy, r in world.arena.obstacles:
            if np.any(segment_distance(world.robots.positions, point, (cx, cy)) < r + keep):
                return ratio, "n/a: obstacle between a robot and the meeting point"
    return ratio, "pass" if ratio <= CLUSTER_FACTOR else "fail"


def run_world(k: int, duration: float | None = None, fov: float | None = None, line_of_sight: bool = True) -> dict:
    """Run world k (for `duration` s, default DURATION) and judge it: one row of COLUMNS. `fov` (degrees): the
    camera trust campaign's world k (`with_camera`), not judged on its cluster."""
    from robotsim.simulation import Simulation

    data = generate(k)
    if fov is not None:
        data = with_camera(data, fov, line_of_sight)
    if duration is not None:
        data["sim"] = dict(data["sim"], duration=duration)
    row: dict = {"world": k, "robots": sum(g["count"] for g in data["robots"]),
                 "graph": data["graph"]["kind"] + ("(directed)" if data["graph"].get("directed") else ""),
                 "law": data["controller"]["kind"], "noise": data["sensing"]["noise"],
                 "dropout": data["sensing"]["dropout"], "walls": data["arena"]["walls"],
                 "obstacles": len(data.get("obstacles", ())), "delay": None, "fov": fov}
    started = time.perf_counter()
    why = []
    try:
        world, topology = finish(data)
        row["delay"] = world.sensing.delay
        sim = Simulation(world)
        times = np.empty(world.sim.control_steps)
        nonfinite = 0
        for s in range(world.sim.control_steps):
            t0 = time.process_time()  # CPU time: a shared machine's scheduler does not make a step slow
            sim.step()
            times[s] = time.process_time() - t0
            if not (np.isfinite(sim.poses).all() and np.isfinite(sim.speed_command).all()
                    and np.isfinite(sim.turn_command).all()):
                nonfinite += 1
        summary = sim.summary()
        times = times[WARM_UP:] if len(times) > 2 * WARM_UP else times
        median = float(np.median(times))
        row.update(robot_contacts=summary["robot_contacts"], wall_contacts=summary["wall_contacts"],
                   min_clearance=summary["min_clearance"], nonfinite=nonfinite,
                   step_time_median=round(median, 6), step_time_max=round(float(times.max()), 6),
                   steps=sim.steps, min_clearance_after_start=summary["min_clearance_after_start"])
        if summary["robot_contacts"]:
            why.append("robot contacts")
        if summary["wall_contacts"]:
            why.append("wall contacts")
        if nonfinite:
            why.append("non-finite")
        if times.max() > STEP_SLOWDOWN * median:
            why.append("slow step")
        if fov is None:
            row["cluster_ratio"], verdict = cluster_verdict(world, topology, summary, summary["final_spread"])
        else:
            row["cluster_ratio"], verdict = None, "n/a: the cameras' graph follows their view"
        row["cluster"] = verdict
        if verdict == "fail":
            why.append("cluster")
    except Exception as exc:  # noqa: BLE001  (an exception is a failed world, reported, not a crash)
        why.append(f"exception {type(exc).__name__}: {exc}".replace("\n", " ")[:200])
        traceback.print_exc(file=sys.stderr)
    row["passed"] = not why
    row["why"] = "; ".join(why)
    row["wall_seconds"] = round(time.perf_counter() - started, 2)
    return row


def table(rows: list[dict]) -> str:
    """A Markdown summary: worlds, passes and failures by cause, by law and graph."""
    lines = ["| law | graph | worlds | passed | robot contacts | wall contacts | non-finite | slow step | cluster judged | cluster failed | exception |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(r["law"], r["graph"]) for r in rows})
    for law, graph in keys + [("all", "all")]:
        sel = [r for r in rows if (law == "all" or (r["law"], r["graph"]) == (law, graph))]
        count = lambda word: sum(word in r["why"] for r in sel)  # noqa: E731
        lines.append(f"| {law} | {graph} | {len(sel)} | {sum(r['passed'] in (True, 'True') for r in sel)} | {count('robot contacts')} "
                     f"| {count('wall contacts')} | {count('non-finite')} | {count('slow step')} "
                     f"| {sum(r.get('cluster') in ('pass', 'fail') for r in sel)} | {count('cluster')} "
                     f"| {count('exception')} |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the sweep file

SWEEP_AXES = ("robots", "arena", "obstacles", "graph", "controller", "sensing")  # whole tables, zipped
SWEEP_HEADER = """# The 1000-world safety campaign (docs/safety.md), generated by `python tools/campaign.py --write-sweep`:
# do not edit by hand. Its worlds need dependent draws (N split over robot groups, an arena sized for them,
# a delay below half of the graph's tau*), which a sweep's independent random axes cannot express, so each
# world's tables are listed and zipped, run k being world k of tools/campaign.py (the world seed comes from
# the sweep's seed instead). Run it, and judge the result against the campaign's pass criteria:
#
#   robotsim sweep sweeps/campaign.toml -o out/campaign
#   python tools/campaign.py --judge out/campaign/runs.csv
"""


def _toml(value) -> str:
    """A TOML value (inline) for the plain data a world dict holds."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def sweep_text(count: int, duration: float | None = None, world: str = "worlds/campaign_world.toml") -> str:
    """sweeps/campaign.toml for worlds 0 .. count - 1: zip mode over whole tables (`duration`: a shorter run
    for every world, as a [set] override; `world`: the base world's path from the sweep file)."""
    worlds = []
    for k in range(count):
        resolved, _ = finish(generate(k))  # the delay resolved against tau*
        data = generate(k)
        data.pop("_delay_fraction")
        data["sensing"] = dict(data["sensing"], delay=resolved.sensing.delay)
        data.setdefault("obstacles", [])
        worlds.append(data)
    lines = [SWEEP_HEADER, f"world = {_toml(world)}", "seed = 1", "seeds = 1", 'mode = "zip"',
             'metrics = ["robot_contacts", "wall_contacts", "min_clearance", "cluster_ratio"]', ""]
    if duration is not None:
        lines += ["[set]", f'"sim.duration" = {float(duration)!r}', ""]
    for key in SWEEP_AXES:
        lines.append("[[axes]]")
        lines.append(f'key = "{key}"')
        lines.append("values = [")
        lines += [f"  {_toml(w[key])}," for w in worlds]
        lines.append("]")
    return "\n".join(lines) + "\n"


BASE_WORLD = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "sweeps", "worlds", "campaign_world.toml")


def sweep_world(values: dict, seed: int, fixed: dict | None = None):
    """The exact World a sweep ran: the base world with the run's zipped tables, its run seed and the sweep's
    [set] overrides (all three as sweep.json records them), resolved as `robotsim sweep` resolves them."""
    from robotsim.config import loads

    with open(BASE_WORLD, encoding="utf-8") as handle:
        text = handle.read()
    return loads(text, source=BASE_WORLD, overrides={**(fixed or {}), **values, "seed": int(seed)})


def judge(path: str) -> list[dict]:
    """Rows of COLUMNS for a sweep's runs.csv (run k is world k): the campaign's criteria, applied to what
    the sweep recorded (the step-time one on the task thread's CPU time per step, step_cpu_*). Each run's world is rebuilt exactly as the sweep ran it (its tables, its run
    seed and the sweep's [set], from the sweep.json beside runs.csv), and the theory's predictions for the cluster
    verdict (meeting point, convergence time) come from that world at t = 0."""
    import json

    from robotsim.simulation import Simulation

    meta = os.path.join(os.path.dirname(os.path.abspath(path)), "sweep.json")
    with open(meta, encoding="utf-8") as handle:
        resolved = json.load(handle)["sweep"]
    fixed = dict(resolved.get("set") or {})
    runs = {int(run["run"]): run for run in resolved["runs"]}
    rows = []
    with open(path, newline="", encoding="utf-8") as handle:
        for record in csv.DictReader(handle):
            k = int(record["run"])
            data = generate(k)
            world = sweep_world(runs[k]["values"], runs[k]["seed"], fixed)
            number = lambda key: float(record[key]) if record.get(key) not in (None, "", "None") else None  # noqa: E731
            why = []
            if record.get("status") != "ok":
                why.append(f"exception {record.get('error', '')}"[:200])
            contacts, walls = number("robot_contacts"), number("wall_contacts")
            if contacts:
                why.append("robot contacts")
            if walls:
                why.append("wall contacts")
            if str(record.get("nonfinite")).lower() == "true":
                why.append("non-finite")
            # the criterion's measure is CPU time after the first steps (step_cpu_*: the task thread's, after
            # two steps, as the plain loop's after WARM_UP); wall times (step_time_*) also measure the machine's
            # other processes and are not judged. A runs.csv without the CPU columns is not judged on it.
            median, worst = number("step_cpu_median"), number("step_cpu_max")
            if median is not None and worst is not None and worst > STEP_SLOWDOWN * median:
                why.append("slow step")
            row = {"world": k, "robots": world.robots.count, "graph": data["graph"]["kind"]
                   + ("(directed)" if data["graph"].get("directed") else ""), "law": world.controller.kind,
                   "noise": world.sensing.noise, "delay": world.sensing.delay, "dropout": world.sensing.dropout,
                   "walls": world.arena.walls, "obstacles": len(world.arena.obstacles), "robot_contacts": contacts,
                   "wall_contacts": walls, "min_clearance": number("min_clearance"),
                   "nonfinite": record.get("nonfinite"), "step_time_median": median, "step_time_max": worst}
            spread = number("final_spread")
            if spread is not None and world.controller.kind == "rendezvous":
                spanning = str(record.get("graph.has_spanning_tree", "")).lower()
                sim = Simulation(world)  # the run's theory and graph at t = 0, as the sweep's run had them
                summary = {"predicted_convergence_time": sim.theory.get("predicted_convergence_time"),
                           "predicted_meeting_point": sim.theory.get("predicted_meeting_point"),
                           "graph.has_spanning_tree": {"true": True, "false": False}.get(spanning)}
                row["cluster_ratio"], row["cluster"] = cluster_verdict(world, sim.topology, summary, spread)
                if row["cluster"] == "fail":
                    why.append("cluster")
            row["passed"] = not why
            row["why"] = "; ".join(why)
            rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--start", type=int, default=0)
    parser.add_argument("--csv", help="append one row per world here (a partial run keeps what it did)")
    parser.add_argument("--write-sweep", metavar="FILE", help="write the sweep file for --count worlds and exit")
    parser.add_argument("--judge", metavar="RUNS_CSV", help="judge a finished sweep's runs.csv and exit")
    parser.add_argument("--table", metavar="CSV", nargs="+", help="print the table of --csv files (a later row "
                                                                   "of the same world replaces an earlier one)")
    parser.add_argument("--fov", type=float, metavar="DEGREES",
                        help="the camera trust campaign: every robot's camera this wide, the filter on its ring")
    parser.add_argument("--no-line-of-sight", action="store_true", help="with --fov: cameras see through bodies")
    args = parser.parse_args(argv)
    if args.table:
        by_world: dict = {}
        for path in args.table:
            with open(path, newline="", encoding="utf-8") as handle:
                for record in csv.DictReader(handle):
                    by_world[int(record["world"])] = record
        rows = [by_world[k] for k in sorted(by_world)]
        print(f"{len(rows)} worlds: {min(by_world)}..{max(by_world)}")
        print(table(rows))
        return 0
    if args.write_sweep:
        with open(args.write_sweep, "w", encoding="utf-8") as handle:
            handle.write(sweep_text(args.count))
        return 0
    if args.judge:
        rows = judge(args.judge)
        print(table(rows))
        return 0 if all(r["passed"] for r in rows) else 1
    rows = []
    handle = None
    if args.csv:
        fresh = not os.path.exists(args.csv)
        handle = open(args.csv, "a", newline="", encoding="utf-8")
        writer = csv.DictWriter(handle, COLUMNS)
        if fresh:
            writer.writeheader()
    try:
        for k in range(args.start, args.start + args.count):
            row = run_world(k, fov=args.fov, line_of_sight=not args.no_line_of_sight)
            rows.append(row)
            print(f"world {k}: N {row['robots']} {row['law']} {row['graph']} -> "
                  f"{'pass' if row['passed'] else 'FAIL ' + row['why']} ({row['wall_seconds']} s)", flush=True)
            if handle is not None:
                writer.writerow(row)
                handle.flush()
    except KeyboardInterrupt:
        print(f"interrupted after {len(rows)} worlds", file=sys.stderr)
    finally:
        if handle is not None:
            handle.close()
    print(table(rows))
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
