"""Regenerate robotsim/kernels/signatures.py: the argument types each kernel is called with from Python, in the
order a run first calls them.

    python tools/signatures.py              # run the shipped worlds, rewrite robotsim/kernels/signatures.py
    python tools/signatures.py --check      # compare with the file instead (exit 1 on a difference)

Each shipped world runs for a few simulated seconds in a process of its own (on the compile cache this build
already has, or compiling into it), and that process lists every robotsim kernel Python called, with its
argument types, in the order of the first calls. The order kept is Fig. 9's (the paper's rendezvous, the world
a first run is timed on), with the kernels other worlds call placed after the kernel they follow in those
worlds, and the kernels few worlds call put first. robotsim.precompile compiles the table from its end while a
run compiles from its start, so its time goes to the kernels most runs need.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "robotsim" / "kernels" / "signatures.py"
WORLDS = ROOT / "worlds"
FIRST = "paper_fig9_rendezvous"
SECONDS = 3.0  # simulated seconds of each world: enough for every stage to have run (a large world: 3 steps)

# The child: run one world with every first call of a robotsim kernel from Python logged, print them as JSON.
CHILD = r"""
import json, sys
import numba.core.dispatcher
import robotsim, robotsim.kernels
from robotsim.precompile import spell

names = {id(value): name for name, value in vars(robotsim.kernels).items()
         if isinstance(value, numba.core.dispatcher.Dispatcher)}
kernels = {id(value): value for value in vars(robotsim.kernels).values()}
order = []
compile_for_args = numba.core.dispatcher.Dispatcher._compile_for_args

def logged(self, *args, **kws):
    result = compile_for_args(self, *args, **kws)
    if id(self) in names and names[id(self)] not in order:
        order.append(names[id(self)])
    return result

numba.core.dispatcher.Dispatcher._compile_for_args = logged
world, seconds = robotsim.load_world(sys.argv[1]), float(sys.argv[2])
sim = robotsim.Simulation(world)  # recording, as `robotsim run` does: the recorder calls kernels too
steps = max(3, min(int(round(seconds / world.sim.control_dt)), 20_000 // max(1, world.robots.count)))
for _ in range(steps):
    sim.step()
sim.summary().to_dict()
by_name = {name: kernels[key] for key, name in names.items()}
print(json.dumps([[name, [spell(t) for t in sig]] for name in order for sig in by_name[name].signatures]))
"""


def calls(world: Path) -> list[tuple[str, tuple[str, ...]]]:
    """The kernels a short run of `world` calls from Python, in first-call order, with their spelled types."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", CHILD, str(world), str(SECONDS)], capture_output=True, text=True,
                          env=env, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{world.name}: the run failed:\n{done.stderr}")
    return [(name, tuple(sig)) for name, sig in json.loads(done.stdout.splitlines()[-1])]


def merged(runs: dict[str, list[tuple[str, tuple[str, ...]]]]) -> list[tuple[str, tuple[str, ...]]]:
    """One order: FIRST's, then each other world's new entries after the entry they follow in that world; then
    the entries that fewer than a quarter of the worlds call moved to the front, where a run that calls them
    compiles them itself and the second process, which starts from the end, reaches them last."""
    order = list(runs[FIRST])
    for entries in runs.values():
        for position, entry in enumerate(entries):
            if entry in order:
                continue
            before = entries[position - 1] if position else None
            order.insert(order.index(before) + 1 if before in order else len(order), entry)
    callers = {entry: sum(entry in entries for entries in runs.values()) for entry in order}
    rare = [entry for entry in order if callers[entry] < len(runs) / 4]
    return rare + [entry for entry in order if entry not in rare]


def table_text(order: list[tuple[str, tuple[str, ...]]]) -> str:
    lines = [
        '"""The argument types each kernel is compiled for when Python calls it, in the order a run first calls',
        "them (the kernels few worlds call first): what robotsim.precompile compiles on a second core, from the",
        "end, while a first run compiles the kernels it reaches. Written by tools/signatures.py from runs of the",
        "shipped worlds (do not edit by hand; a test checks it against what they call). Each type is spelled as",
        "robotsim.precompile.spell writes it.",
        '"""',
        "",
        '__all__ = ["SIGNATURES"]',
        "",
        "# (kernel name, the spelled type of each argument), in first-call order",
        "SIGNATURES: tuple[tuple[str, tuple[str, ...]], ...] = (",
    ]
    for name, sig in order:
        lines.append(f'    ("{name}", (')
        lines.extend(f'        "{text}",' for text in sig)
        lines.append("    )),")
    lines.append(")")
    return "\n".join(lines) + "\n"




def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the file instead of rewriting it")
    args = parser.parse_args(argv)
    worlds = sorted(WORLDS.glob("*.toml"), key=lambda path: (path.stem != FIRST, path.stem))
    runs = {}
    for world in worlds:
        runs[world.stem] = calls(world)
        print(f"{world.stem}: {len(runs[world.stem])} kernels", file=sys.stderr)
    text = table_text(merged(runs))
    if args.check:
        if TABLE.read_text() != text:
            print(f"{TABLE.relative_to(ROOT)} is out of date: run python tools/signatures.py", file=sys.stderr)
            return 1
        print(f"{TABLE.relative_to(ROOT)} is current", file=sys.stderr)
        return 0
    TABLE.write_text(text)
    print(f"wrote {TABLE.relative_to(ROOT)} ({len(merged(runs))} entries)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
