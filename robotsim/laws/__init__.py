"""Consensus laws: the contract (`Law`, `Parameter`), the judges (`Quantity`), the shipped laws and the registry.

Write a law by subclassing `Law` and declaring its parameters and state; make it available by `register`,
by naming it in a world file as `[controller] kind = "MODULE:NAME"`, or through the entry-point group
`robotsim.laws`. See docs/laws.md ("Write your own law"). `make_law(world)` builds the law a world asks for;
`check_law(LawClass, world)` checks a law against the contract's rules.
This package imports numpy only (the shipped laws' step code needs nothing more).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import COMMON_KEYS, ControllerTable, Law, LawContext, Parameter, Trajectory
from .check import check_law
from .common import bounded_edge_terms, edge_sum, relative_points
from .quantity import (
    HEADINGS,
    HOLD_TIME,
    POINTS,
    Condition,
    Group,
    Headings,
    LookaheadPoints,
    Quantity,
    circular_mean,
    lookahead_points,
)
from .registry import ENTRY_POINT_GROUP, LawError, available, find, register, unavailable, user_frame

if TYPE_CHECKING:
    from ..sensing import Measurements
    from ..world import World

LAW_STREAM = 1  # the law's child of the world's SeedSequence (0 is sensing's)
_SET_BY_LAW_INIT = ("context", "gain", "lookahead", "leader", "targets")  # what Law.__init__ sets

__all__ = ["Law", "Parameter", "Quantity", "LookaheadPoints", "Headings", "Group", "LawContext", "Condition",
           "ControllerTable", "Trajectory", "POINTS", "HEADINGS", "HOLD_TIME", "COMMON_KEYS", "register", "find",
           "available", "unavailable", "make_law", "build_law", "checked_step", "check_law", "LawError",
           "ENTRY_POINT_GROUP", "lookahead_points", "circular_mean", "relative_points", "edge_sum",
           "bounded_edge_terms"]


def checked_step(law: Law, measurements: Measurements, time: float, where: str) -> np.ndarray:
    """`law.step(...)`, checked cheaply: an (N, 2) array of finite values, else a one-line LawError that
    starts with `where` (the world file and the law). A step that raises becomes one too, naming the line of
    the law's code that raised; the law's own exception is its cause (the full traceback, for the API)."""
    count = measurements.count
    try:
        u = np.asarray(law.step(measurements, time), dtype=float)
    except Exception as exc:
        at = user_frame(exc, type(law))
        raise LawError(f"{where}: step raised {type(exc).__name__}: {exc} ({at + ', ' if at else ''}"
                       f"t = {time:g} s)") from exc
    if u.shape != (count, 2):
        raise LawError(f"{where}: step must return an (N, 2) = ({count}, 2) array, got shape {u.shape}")
    if not np.isfinite(u).all():
        raise LawError(f"{where}: step returned non-finite values (t = {time:g} s)")
    return u


def build_law(law_class: type[Law], context: LawContext, where: str | None = None) -> Law:
    """`law_class(context)`, with a user's mistakes as one-line LawErrors that start with `where`: building it
    raised (the line named; the exception is the cause), or its __init__ skipped Law.__init__."""
    prefix = f"{where}: " if where else ""
    try:
        law = law_class(context)
    except Exception as exc:
        if law_class.__module__.startswith("robotsim.laws."):
            raise
        at = user_frame(exc, law_class)
        raise LawError(f"{prefix}building it failed: {type(exc).__name__}: {exc}{f' ({at})' if at else ''}") \
            from exc
    missing = [name for name in _SET_BY_LAW_INIT if not hasattr(law, name)]
    if missing:
        raise LawError(f"{prefix}{law_class.__name__}.__init__ does not call super().__init__(context) "
                       f"(Law's own set-up: {', '.join(missing)} are not set)")
    return law


def make_law(world: World, lookahead: float | None = None) -> Law:
    """The law a world asks for, built for its robots (`lookahead` m, default the world's)."""
    law_class = find(world.controller.kind, world.source)
    law_seed = np.random.SeedSequence(world.seed).spawn(LAW_STREAM + 1)[LAW_STREAM]
    context = LawContext(world=world, lookahead=world.lookahead if lookahead is None else lookahead,
                         params=world.controller.params, rng=np.random.Generator(np.random.PCG64(law_seed)))
    return build_law(law_class, context, f"{world.source}: controller.kind: law '{world.controller.kind}'")
