"""Consensus laws: the contract (`Law`, `Parameter`), the shipped laws and the registry of users' laws.

Write a law by subclassing `Law` and declaring its parameters and state; make it available by `register`,
by naming it in a world file as `[controller] kind = "MODULE:NAME"`, or through the entry-point group
`robotsim.laws`. See docs/laws.md ("Write your own law"). `make_law(world)` builds the law a world asks for.
This package imports numpy only (the shipped laws' step code needs nothing more).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import (
    FORMATION,
    HEADINGS,
    HOLD_TIME,
    POINTS,
    Condition,
    Group,
    Law,
    LawContext,
    Parameter,
    Quantity,
    circular_mean,
    lookahead_points,
)
from .common import bounded_edge_terms, edge_sum, relative_points
from .registry import ENTRY_POINT_GROUP, LawError, available, find, register

if TYPE_CHECKING:
    from ..sensing import Measurements
    from ..world import World

LAW_STREAM = 1  # the law's child of the world's SeedSequence (0 is sensing's)

__all__ = ["Law", "Parameter", "Quantity", "Group", "LawContext", "Condition", "POINTS", "HEADINGS", "FORMATION",
           "HOLD_TIME", "register", "find", "available", "make_law", "checked_step", "LawError", "ENTRY_POINT_GROUP",
           "lookahead_points", "circular_mean", "relative_points", "edge_sum",
           "bounded_edge_terms"]


def checked_step(law: Law, measurements: Measurements, time: float, where: str) -> np.ndarray:
    """`law.step(...)`, checked cheaply: an (N, 2) array of finite values, else a one-line LawError that
    starts with `where` (the world file and the law). A step that raises becomes one too (no traceback)."""
    count = measurements.count
    try:
        u = np.asarray(law.step(measurements, time), dtype=float)
    except Exception as exc:
        raise LawError(f"{where}: step raised {type(exc).__name__}: {exc} (t = {time:g} s)") from None
    if u.shape != (count, 2):
        raise LawError(f"{where}: step must return an (N, 2) = ({count}, 2) array, got shape {u.shape}")
    if not np.isfinite(u).all():
        raise LawError(f"{where}: step returned non-finite values (t = {time:g} s)")
    return u


def make_law(world: World, lookahead: float | None = None) -> Law:
    """The law a world asks for, built for its robots (`lookahead` m, default the world's)."""
    law_class = find(world.controller.kind, world.source)
    law_seed = np.random.SeedSequence(world.seed).spawn(LAW_STREAM + 1)[LAW_STREAM]
    context = LawContext(world=world, lookahead=world.lookahead if lookahead is None else lookahead,
                         params=world.controller.params, rng=np.random.Generator(np.random.PCG64(law_seed)))
    try:
        return law_class(context)
    except Exception as exc:
        if law_class.__module__.startswith("robotsim.laws."):
            raise
        raise LawError(f"{world.source}: controller.kind: law '{world.controller.kind}': building it failed: "
                       f"{type(exc).__name__}: {exc}") from None
