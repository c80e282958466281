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

__all__ = ["load_world", "loads_world", "Simulation", "Result", "World", "ConfigError", "run", "show", "__version__"]


def run(path: str) -> Result:
    """Load a world file and run it to its duration (no video)."""
    return Simulation(load_world(path)).run()


def show(world, *, duration: float | None = None, width: int = 640, height: int = 368):
    """Run a world (World, path or shipped name) and return a clip that plays inline in Jupyter.

    The returned object's `_repr_html_` embeds the MP4 as a data URI beside the run's key numbers; `.save(path)`
    writes the MP4. See robotsim.notebook.show.
    """
    from .notebook import show as _show

    return _show(world, duration=duration, width=width, height=height)
