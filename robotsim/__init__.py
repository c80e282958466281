"""robotsim: a 2D physics-based multi-robot consensus simulator.

    import robotsim
    world = robotsim.load_world("worlds/paper_fig9_rendezvous.toml")
    sim = robotsim.Simulation(world)
    result = sim.run()
"""

from __future__ import annotations

__version__ = "0.1.0"

from .config import ConfigError, World, load as load_world, loads as loads_world
from .simulation import Result, Simulation

__all__ = ["load_world", "loads_world", "Simulation", "Result", "World", "ConfigError", "run", "__version__"]


def run(path: str) -> Result:
    """Load a world file and run it to its duration (no video)."""
    return Simulation(load_world(path)).run()
