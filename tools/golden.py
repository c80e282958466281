"""Golden summaries: every shipped world's key results, regenerated from the current code by one command.

    python tools/golden.py                     # run every shipped world, rewrite tests/golden/summaries.json
    python tools/golden.py --check             # run them and compare with the file (exit 1 on a difference)
    python tools/golden.py --check --worlds paper_fig9_rendezvous,head_on_ring

Bit identity with earlier code is not kept across refactors (the same build gives the same bits; see
tests/test_determinism.py). What a refactor must keep is what a user reads in a summary: whether and when the
group met, where, how close robots came and whether they touched. `compare` holds two summaries to the science
tolerances below; tests/test_golden.py calls it, and the file records the commit it was made from.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden" / "summaries.json"
WORLDS = ROOT / "worlds"
KEYS = ("converged", "convergence_time", "final_meeting_point", "robot_contacts", "wall_contacts", "min_clearance",
        "disagreement_final", "heading_error_final")

# The tolerances of the science tests (tests/test_paper.py, tests/test_science.py): a meeting point within 5 cm,
# a convergence time within 10 % or two control steps' worth of 0.1 s, the final disagreement within 25 % or 1 mm
# (it is a tail of an exponential), the clearance within 1 cm, and contacts where there were none are never allowed.
MEETING_POINT = 0.05  # m
CONVERGENCE_REL, CONVERGENCE_ABS = 0.10, 0.2  # -, s
DISAGREEMENT_REL, DISAGREEMENT_ABS = 0.25, 1e-3  # -, m or rad
CLEARANCE = 0.01  # m


def summarise(path: Path) -> dict[str, Any]:
    """Run one world to its duration without video and keep the keys a refactor must not move."""
    import robotsim

    summary = robotsim.Simulation(robotsim.load_world(path), record=False).run().summary.to_dict()
    return {key: summary[key] for key in KEYS if key in summary}


def _close(a: float | None, b: float | None, rel: float, abs_: float) -> bool:
    if a is None or b is None:
        return a is b
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= max(abs_, rel * abs(b))


def compare(new: dict[str, Any], golden: dict[str, Any]) -> list[str]:
    """The ways `new` differs from `golden` beyond the science tolerances, one line each ([] when it agrees)."""
    problems = []
    if new.get("converged") != golden.get("converged"):
        problems.append(f"converged {new.get('converged')} (golden {golden.get('converged')})")
    if not _close(new.get("convergence_time"), golden.get("convergence_time"), CONVERGENCE_REL, CONVERGENCE_ABS):
        problems.append(f"convergence_time {new.get('convergence_time')} s (golden {golden.get('convergence_time')})")
    a, b = new.get("final_meeting_point"), golden.get("final_meeting_point")
    if (a is None) != (b is None) or (a is not None and math.dist(a, b) > MEETING_POINT):
        problems.append(f"final_meeting_point {a} (golden {b}, tolerance {MEETING_POINT} m)")
    for key in ("robot_contacts", "wall_contacts"):
        if golden.get(key) == 0 and new.get(key, 0) != 0:
            problems.append(f"{key} {new.get(key)} (golden 0)")
    if not _close(new.get("min_clearance"), golden.get("min_clearance"), 0.0, CLEARANCE):
        problems.append(f"min_clearance {new.get('min_clearance')} m (golden {golden.get('min_clearance')})")
    for key in ("disagreement_final", "heading_error_final"):
        if not _close(new.get(key), golden.get(key), DISAGREEMENT_REL, DISAGREEMENT_ABS):
            problems.append(f"{key} {new.get(key)} (golden {golden.get(key)})")
    return problems


def load() -> dict[str, Any]:
    return json.loads(GOLDEN.read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the file instead of rewriting it")
    parser.add_argument("--worlds", help="comma-separated world names (default: every shipped world)")
    args = parser.parse_args(argv)
    names = args.worlds.split(",") if args.worlds else sorted(p.stem for p in WORLDS.glob("*.toml"))
    golden = load() if args.check else {"commit": "", "worlds": {}}
    failed = 0
    for name in names:
        summary = json.loads(json.dumps(summarise(WORLDS / f"{name}.toml")))  # floats as JSON keeps them
        if args.check:
            problems = compare(summary, golden["worlds"][name])
            failed += bool(problems)
            print(f"{name}: " + ("; ".join(problems) if problems else "agrees"), flush=True)
        else:
            golden["worlds"][name] = summary
            print(f"{name}: {summary}", flush=True)
    if not args.check:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        golden["commit"] = head.stdout.strip()
        GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
