"""robotsim: a 2D physics-based multi-robot consensus simulator.

    import robotsim
    world = robotsim.load_world("worlds/paper_fig9_rendezvous.toml")
    sim = robotsim.Simulation(world)
    result = sim.run()

The names below are imported on first use (PEP 562), so `import robotsim` costs nothing until they are needed and
the command line can install its signal handlers before numpy, scipy and pymunk load (Ctrl-C in the first second
is then one line, not a traceback).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    from .config import ConfigError
    from .config import load as load_world
    from .config import loads as loads_world
    from .simulation import Result, Simulation
    from .world import World

__all__ = ["load_world", "loads_world", "Simulation", "Result", "World", "ConfigError", "run", "show", "__version__"]

_LAZY = {  # public name -> (module, attribute)
    "load_world": ("config", "load"),
    "loads_world": ("config", "loads"),
    "World": ("world", "World"),
    "ConfigError": ("config", "ConfigError"),
    "Simulation": ("simulation", "Simulation"),
    "Result": ("simulation", "Result"),
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first access and cache the name here."""
    if name not in _LAZY:
        raise AttributeError(f"module 'robotsim' has no attribute {name!r}")
    from importlib import import_module

    module, attribute = _LAZY[name]
    value = getattr(import_module(f".{module}", __name__), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, lazy ones included (for tab completion)."""
    return sorted(set(globals()) | set(__all__))


def run(path: str) -> Result:
    """Load a world file and run it to its duration (no video)."""
    from .config import load
    from .simulation import Simulation

    return Simulation(load(path)).run()


def show(world: Any, *, duration: float | None = None, width: int = 640, height: int = 368) -> Any:
    """Run a world (World, path or shipped name) and return a clip that plays inline in Jupyter.

    The returned object's `_repr_html_` embeds the MP4 as a data URI beside the run's key numbers; `.save(path)`
    writes the MP4. See robotsim.notebook.show.
    """
    from .notebook import show as _show

    return _show(world, duration=duration, width=width, height=height)
