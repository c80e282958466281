"""World files: TOML in, a validated, immutable `World` out.

Every key is checked. A problem raises `ConfigError` whose text is one line, ``FILE: key.path: what is wrong``,
with a "did you mean" for misspelt keys. The parts:
- `files`: `load` (a path or a shipped world's name) and `loads` (TOML text), and the file checks;
- `overrides`: key-path overrides (`--set`, a sweep's axes) applied before validation;
- `loaders`: `from_dict`, table by table (`robots` and `controller` in their own modules);
- `reader`: `Table`, which reads one table's keys with their bounds and words the errors;
- `limits`: the limits that protect the machine.
The specs themselves are in robotsim.world; world generation (placement) in robotsim.placement. This package
imports neither pymunk nor pygame.
"""

from __future__ import annotations

from ..errors import ConfigError
from ..placement import ALL_PAIRS_UP_TO, RANDOM_GAP
from ..world import (
    COMMON_CONTROLLER_KEYS,
    FAULT_CHANNELS,
    GRAPH_KINDS,
    PLACEMENT_KINDS,
    TRAJECTORY_KINDS,
    ArenaSpec,
    ControllerSpec,
    GraphSpec,
    RecordSpec,
    RenderSpec,
    RobotSpec,
    SafetySpec,
    SensingSpec,
    SimSpec,
    TrajectorySpec,
    World,
)
from .files import load, loads, parse_toml, read_text_file
from .limits import (
    MAX_FILE_BYTES,
    MAX_FRAMES,
    MAX_PHYSICS_STEPS,
    MAX_RECORD_BYTES,
    MAX_ROBOTS,
    MAX_SEED,
    RECORD_BYTES_PER_ROBOT,
    RECORD_BYTES_PER_ROW,
)
from .loaders import from_dict
from .overrides import apply_overrides
from .reader import Table

__all__ = [
    "ConfigError",
    "World",
    "SimSpec",
    "ArenaSpec",
    "RobotSpec",
    "GraphSpec",
    "ControllerSpec",
    "TrajectorySpec",
    "SafetySpec",
    "SensingSpec",
    "RenderSpec",
    "RecordSpec",
    "Table",
    "load",
    "loads",
    "from_dict",
    "read_text_file",
    "parse_toml",
    "apply_overrides",
    "GRAPH_KINDS",
    "TRAJECTORY_KINDS",
    "PLACEMENT_KINDS",
    "FAULT_CHANNELS",
    "COMMON_CONTROLLER_KEYS",
    "ALL_PAIRS_UP_TO",
    "RANDOM_GAP",
    "MAX_FILE_BYTES",
    "MAX_FRAMES",
    "MAX_PHYSICS_STEPS",
    "MAX_RECORD_BYTES",
    "MAX_ROBOTS",
    "MAX_SEED",
    "RECORD_BYTES_PER_ROBOT",
    "RECORD_BYTES_PER_ROW",
]
