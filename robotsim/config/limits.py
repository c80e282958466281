"""Limits that protect the machine. `check` and `run` both go through `robotsim.config.load`, so a world that
passes check cannot fail on them later; each message names the limit. The loaders read them from this module
at call time."""

from __future__ import annotations

MAX_SEED = 2**64 - 1  # numpy's SeedSequence takes any size; 64 bits is what a user can write down and repeat
MAX_ROBOTS = 200_000  # robots in a world, all groups together
MAX_PHYSICS_STEPS = 10**8  # duration / dt: about a day of wall time even for a handful of robots
MAX_RECORD_BYTES = 2**30  # what the recorder may preallocate (poses and commands of every kept row)
RECORD_BYTES_PER_ROBOT = 5 * 8  # x, y, heading, v, omega as float64, per robot per kept row
RECORD_BYTES_PER_ROW = 4 * 8  # time, edges, disagreement, min_clearance per kept row
MAX_FRAMES = 10**6  # video frames (about nine hours at 30 fps, several hours of encoding)
MAX_FILE_BYTES = 2**20  # a world or sweep file (1 MiB; the largest shipped one is a few KB)
