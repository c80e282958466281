"""The law contract: a consensus law is control only (parameters, state, `step`, lifecycle hooks).

A law is a subclass of `Law`. Its class declares
- `name` and a docstring whose first line is the one-line doc `robotsim laws` prints;
- `parameters`: the world file's `[controller]` keys it reads beyond the common ones (kind, gain, lookahead,
  period), each a `Parameter` with a type, default, unit, bounds, check and doc; `robotsim.config` validates
  them with the same `FILE: controller.KEY: message` errors as every other key;
- `state`: the names of its per-robot arrays (one row per robot), which live edits resize without the
  simulation knowing what they mean;
- `quantity`: its judge (robotsim.laws.quantity): what it drives to agreement and how a run is judged on it
  (disagreement, convergence condition, prediction). The law itself never judges;
- `hold_in_world_frame` and `has_leader`, what the loop and the world file need to know of it;
- `reports`: which of the neighbour-report fields of `Measurements` (REPORTS) its `step` reads; the sensor
  gathers only declared ones, and an undeclared one raises on use, naming the field.
An instance is built once per simulation, `Law(context)`, and its `step(measurements, time)` returns the
(N, 2) body-frame velocity of each robot's look-ahead point (robotsim.actuation maps it to v, omega). `step`
sees `Measurements` (relative, body-frame) and its own state only, never absolute poses. What the loop reads
of an instance is declared on `Law` with its type and default: `gain`, `lookahead`, `leader`, `targets`,
`reference`, `quantity`, and the hooks below. The declarations are checked when the class is defined
(a `Parameter` whose default breaks its own bounds, a parameter named like a common key, a `state` that is
not names); `robotsim.laws.check_law` checks a class's behaviour.

This module imports numpy only, so world files can be validated without the simulator's heavy dependencies.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from ..reports import REPORTS
from .quantity import POINTS, Quantity

if TYPE_CHECKING:
    from ..errors import ConfigError
    from ..sensing import Measurements
    from ..world import RobotSpec, World

__all__ = ["Law", "Parameter", "LawContext", "ControllerTable", "Trajectory", "COMMON_KEYS", "PARAMETER_KINDS",
           "REPORTS"]

COMMON_KEYS = ("kind", "gain", "lookahead", "period")  # [controller] keys every law has
PARAMETER_KINDS = (float, int, bool, str, "vectors")
_KIND_NAMES = {"float": float, "int": int, "bool": bool, "str": str}


@dataclass(frozen=True)
class Parameter:
    """One `[controller]` key a law reads: its type, default, unit, bounds, an optional check, one line of doc.

    `kind` is float, int, bool, str (the types) or "vectors" (a list of [x, y] pairs, e.g. formation offsets).
    `check` takes the value and returns an error message (or None when it is fine). A default of another
    kind, or outside the bounds or choices, is refused here, where the law is defined.
    """

    name: str
    kind: type | str
    default: Any
    unit: str = ""
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    strict_min: bool = False
    choices: tuple[str, ...] | None = None
    check: Callable[[Any], str | None] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise TypeError(f"Parameter({self.name!r}): the name must be a word (a [controller] key)")
        if not any(self.kind is k or self.kind == k for k in PARAMETER_KINDS):
            hint = f"; did you mean {self.kind} (the type, without quotes)?" if self.kind in _KIND_NAMES else ""
            raise TypeError(f"Parameter({self.name!r}): kind {self.kind!r} is not one of float, int, bool, str "
                            f"or \"vectors\"{hint}")
        problem = self.problem(self.default)
        if problem is not None:
            raise ValueError(f"Parameter({self.name!r}): the default {self.default!r} {problem}")

    def problem(self, value: Any) -> str | None:
        """What is wrong with `value` for this parameter's kind, bounds and choices (None: nothing; None is
        always allowed, meaning unset). The `check` function is the world file's, asked by robotsim.config."""
        if value is None:
            return None
        kind = self.kind
        if kind is bool:
            return None if isinstance(value, (bool, np.bool_)) else "is not a bool"
        if kind is str:
            if not isinstance(value, str):
                return "is not a str"
            if self.choices and value not in self.choices:
                return f"is not one of {', '.join(self.choices)}"
            return None
        if kind == "vectors":
            rows = np.asarray(value, dtype=object)
            return None if rows.ndim == 2 and rows.shape[1] == 2 or rows.size == 0 else "is not a list of [x, y]"
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            return f"is not a number ({kind.__name__ if isinstance(kind, type) else kind})"
        if kind is int and not float(value).is_integer():
            return "is not a whole number"
        if self.minimum is not None and (value <= self.minimum if self.strict_min else value < self.minimum):
            return f"is not {'>' if self.strict_min else '>='} {self.minimum:g}"
        if self.maximum is not None and value > self.maximum:
            return f"is not <= {self.maximum:g}"
        return None

    def describe(self) -> str:
        """`name (kind [bounds]) = default unit: doc` for `robotsim laws`."""
        kind = self.kind if isinstance(self.kind, str) else self.kind.__name__
        default = "none" if self.default is None else repr(self.default)
        bounds = []
        if self.minimum is not None:
            bounds.append(f"{'>' if self.strict_min else '>='} {self.minimum:g}")
        if self.maximum is not None:
            bounds.append(f"<= {self.maximum:g}")
        if self.choices:
            bounds.append(" | ".join(self.choices))
        extra = f" [{', '.join(bounds)}]" if bounds else ""
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.name} ({kind}{extra}) = {default}{unit}: {self.doc}"


@dataclass(frozen=True)
class LawContext:
    """What a law is built from: the validated world, its look-ahead (m), its own parameters' values, and its
    own random stream (seeded from the world's seed, apart from sensing's: a law that draws keeps runs
    reproducible and leaves every other stream as it was)."""

    world: World
    lookahead: float
    params: Mapping[str, Any]
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    @property
    def count(self) -> int:
        return self.world.robots.count


class ControllerTable(Protocol):
    """The `[controller]` table as `Law.configure` sees it: which keys the file set, and errors worded for it."""

    def has(self, name: str) -> bool:
        """Whether the world file sets `[controller] name` (else the parameter has its default)."""
        ...

    def error(self, name: str, message: str) -> ConfigError:
        """The error to raise for `[controller] name`: `FILE: controller.NAME: message`."""
        ...

    def error_at(self, keypath: str, message: str) -> ConfigError:
        """The error to raise for another key of the file: `FILE: KEYPATH: message`."""
        ...


class Trajectory(Protocol):
    """A reference a law tracks: `reference(t)` is (point (2,) m, velocity (2,) m/s) in the world frame."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


class Law:
    """Base class of a consensus law (see the module docstring). Required: `step`. Everything else has a
    default: a law that drives look-ahead points (`quantity = POINTS`) with no state and no parameters."""

    # ------------------------------------------------------------------ declared by the class
    name: ClassVar[str] = ""  # the kind world files name it by (register() or the loader fills it in)
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    state: ClassVar[tuple[str, ...]] = ()  # names of per-robot arrays, first axis = robots (None until used)
    drives: ClassVar[str] = ""  # what `robotsim laws` says it drives, when `quantity` depends on parameters
    # with [controller] period: hold the look-ahead point's world velocity (position laws) or (v, omega)
    hold_in_world_frame: ClassVar[bool] = True
    has_leader: ClassVar[bool] = False  # the law reads [controller] leader and [leader] trajectory
    reports: ClassVar[frozenset[str]] = frozenset()  # the REPORTS fields its step reads (only those are gathered)
    # ------------------------------------------------------------------ read by the loop, per instance
    quantity: Quantity = POINTS  # the judge; a class attribute, or set per instance (e.g. by mode)
    reference: Trajectory | None = None  # the leader's reference, drawn in pictures; None: no reference
    gain: float  # 1/s, [controller] gain; the sandbox scales it live
    lookahead: float  # m
    leader: int  # the leader's robot number (it shifts when robots are removed), -1 for none
    targets: np.ndarray | None  # (N, 2) body-frame centre targets for the safety filter, or None
    # True when the last step clipped a term of its linear law (a speed cap): the theory's linear model did not
    # hold that step (robotsim.applies counts it); a law that never clips leaves it False
    saturated: bool = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """The class's declarations are checked where it is defined (one clear error, not a later one)."""
        super().__init_subclass__(**kwargs)
        where = f"law {cls.__qualname__}"
        if not isinstance(cls.name, str):
            raise TypeError(f"{where}: name must be a str, got {cls.name!r}")
        declared: Any = cls.parameters  # what the class wrote, whatever it is
        if isinstance(declared, list):
            cls.parameters = declared = tuple(declared)
        if not isinstance(declared, tuple) or not all(isinstance(p, Parameter) for p in declared):
            raise TypeError(f"{where}: parameters must be a tuple of robotsim.laws.Parameter, got {declared!r}")
        names = [p.name for p in cls.parameters]
        for name in names:
            if name in COMMON_KEYS:
                raise ValueError(f"{where}: parameter {name!r} is a common [controller] key (kind, gain, "
                                 f"lookahead, period), read by robotsim for every law, not one of its own")
            if names.count(name) > 1:
                raise ValueError(f"{where}: parameter {name!r} is declared twice")
        state: Any = cls.state
        if isinstance(state, list):
            cls.state = state = tuple(state)
        if not isinstance(state, tuple) or not all(isinstance(s, str) and s.isidentifier() for s in state):
            raise TypeError(f"{where}: state must be a tuple of attribute names, got {state!r}")
        quantity: Any = vars(cls).get("quantity", POINTS)
        if not isinstance(quantity, Quantity):
            raise TypeError(f"{where}: quantity must be a robotsim.laws.Quantity (POINTS, HEADINGS or your own), "
                            f"got {quantity!r}")
        reports: Any = cls.reports
        if isinstance(reports, (set, tuple, list)):
            cls.reports = reports = frozenset(reports)
        if not isinstance(reports, frozenset) or not reports <= set(REPORTS):
            raise TypeError(f"{where}: reports must be a frozenset of {', '.join(REPORTS)}, got {reports!r}")
        for flag in ("hold_in_world_frame", "has_leader"):
            if not isinstance(getattr(cls, flag), bool):
                raise TypeError(f"{where}: {flag} must be True or False, got {getattr(cls, flag)!r}")

    def __init__(self, context: LawContext) -> None:
        self.context = context
        self.gain = float(context.world.controller.gain)
        self.lookahead = float(context.lookahead)
        self.leader = -1
        self.targets = None

    # ------------------------------------------------------------------ the step (required)

    def step(self, measurements: Measurements, time: float) -> np.ndarray:
        """(N, 2) body-frame velocity of each robot's look-ahead point (m/s) from what it sensed at `time` s."""
        raise NotImplementedError(f"law {self.name!r} has no step()")

    # ------------------------------------------------------------------ lifecycle hooks (optional)

    def restart(self, count: int) -> None:
        """Start internal estimates again (after robots were moved, added or removed); `count` robots now."""

    def robot_added(self, position: np.ndarray, poses: np.ndarray) -> None:  # noqa: ARG002 - the hook's signature
        """A robot was appended at `position` (m; `poses` are everyone's before): one zero row per state array."""
        for name in self.state:
            array = getattr(self, name, None)
            if isinstance(array, np.ndarray) and len(array) == len(poses):
                setattr(self, name, np.concatenate((array, np.zeros((1, *array.shape[1:]), dtype=array.dtype))))

    def robot_removed(self, index: int) -> None:
        """Robot `index` was removed (later ones renumbered down): its rows go; the leader's number follows."""
        for name in self.state:
            array = getattr(self, name, None)
            if isinstance(array, np.ndarray) and index < len(array):
                setattr(self, name, np.delete(array, index, axis=0))
        if index == self.leader:
            self.leader = -1
        elif index < self.leader:
            self.leader -= 1

    def safety_changed(self, enabled: bool) -> None:
        """The safety filter was switched on or off live (a law may switch its own estimator mode with it)."""

    def consensus_gain(self) -> float | None:
        """The g in x' = -g L x this law runs on what it drives, declared by returning it (usually self.gain):
        the theory's rates, bounds and predicted meeting point follow from it. None (the default): the law
        declares no such g, and nothing linear is predicted for it."""
        return None

    @classmethod
    def configure(cls, params: dict[str, Any], table: ControllerTable, robots: RobotSpec) -> dict[str, Any]:  # noqa: ARG003 - hook
        """Cross-checks between parameters, and with the robots, after each was validated on its own.

        `raise table.error(key, message)` for a bad value (`FILE: controller.KEY: message`). Returns the
        parameters to keep (a law may add derived ones).
        """
        return params

    @classmethod
    def doc(cls) -> str:
        """The first line of the law's docstring."""
        text = (cls.__doc__ or "").strip()
        return text.splitlines()[0] if text else ""

    @classmethod
    def drives_text(cls) -> str:
        """What `robotsim laws` says the law drives: `drives`, else its quantity's name and unit."""
        return cls.drives or f"{cls.quantity.name} ({cls.quantity.unit})"

