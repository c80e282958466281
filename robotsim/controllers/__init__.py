"""Consensus controllers: pure numpy functions of `Measurements`, registered by world-file kind.

A controller is built once per simulation by `make_controller(world, lookahead)` and then called as
`controller(measurements, time) -> u`, the (N, 2) body-frame velocity of each robot's look-ahead point
(see robotsim.actuation). It never sees the world's state, the physics space or absolute poses.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from ..config import World
from ..sensing import Measurements

__all__ = ["Controller", "make_controller", "REGISTRY", "register"]


class Controller(Protocol):
    def __call__(self, measurements: Measurements, time: float) -> np.ndarray: ...


REGISTRY: dict[str, Callable[[World, float], Controller]] = {}


def register(kind: str):
    """Decorator: make a controller factory available under a world-file `controller.kind`."""

    def wrap(factory):
        REGISTRY[kind] = factory
        return factory

    return wrap


def make_controller(world: World, lookahead: float) -> Controller:
    """The controller a world asks for."""
    from . import flocking, leader_follower, rendezvous  # noqa: F401  (registration)

    try:
        factory = REGISTRY[world.controller.kind]
    except KeyError:
        raise ValueError(f"no controller registered for kind {world.controller.kind!r}") from None
    return factory(world, lookahead)
