"""robotsim: a 2D physics-based multi-robot consensus simulator.

    import robotsim
    world = robotsim.load_world("worlds/paper_fig9_rendezvous.toml")
    sim = robotsim.Simulation(world)
    result = sim.run()
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

from .config import ConfigError, World, load as load_world, loads as loads_world

if TYPE_CHECKING:
    from .simulation import Result, Simulation

__all__ = ["load_world", "loads_world", "Simulation", "Result", "World", "ConfigError", "run", "__version__"]

_LAZY = {"Simulation": "simulation", "Result": "simulation"}  # loaded on first use: pymunk, scipy, numba


def __getattr__(name: str) -> Any:
    """`robotsim.Simulation` and `robotsim.Result` import the simulation on first use, so that importing
    robotsim (and `robotsim check`, which only validates world files) loads numpy and the config alone."""
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def run(path: str) -> Result:
    """Load a world file and run it to its duration (no video)."""
    from .simulation import Simulation

    return Simulation(load_world(path)).run()
