"""The sweep file: its axes, modes and seeds resolved into runs, every run's world validated before any starts."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError, apply_overrides, from_dict, parse_toml, read_text_file
from ..config import Table as _Table
from .modules import LawModule, law_modules
from .table import _cell

__all__ = ["Axis", "MODES", "Run", "Sweep", "load_sweep", "loads_sweep"]

MODES = ("grid", "zip", "random")
MAX_RUNS = 1_000_000
SEED_BITS = 31  # run seeds are in [0, 2**31): valid in every world file
DEFAULT_METRICS = ("converged", "convergence_time", "measured_rate", "final_spread")


@dataclass(frozen=True)
class Axis:
    """One varied key: `values` for grid and zip modes; `draw` for random mode."""

    key: str
    values: tuple[Any, ...] | None  # grid / zip (and random mode's `values = [...]`, drawn from uniformly)
    spec: dict[str, Any]  # the axis as written (for sweep.json)
    kind: str = "values"  # values | range | logspace
    start: float | None = None
    stop: float | None = None
    integer: bool = False

    def draw(self, rng: np.random.Generator) -> Any:
        """One random-mode value: uniform from the list, uniform in [start, stop], or log-uniform."""
        if self.kind == "values":
            assert self.values is not None
            return self.values[int(rng.integers(len(self.values)))]
        assert self.start is not None and self.stop is not None
        if self.kind == "range" and self.integer:
            return int(rng.integers(int(self.start), int(self.stop) + 1))
        if self.kind == "range":
            return _tidy(float(rng.uniform(self.start, self.stop)))
        return _tidy(float(math.exp(rng.uniform(math.log(self.start), math.log(self.stop)))))


@dataclass(frozen=True)
class Run:
    """One resolved run: its axis values, seed and the overrides that make its world."""

    index: int
    point: int  # which grid point / zip row / random sample
    replicate: int
    values: dict[str, Any]  # axis key -> value
    seed: int
    overrides: dict[str, Any]  # fixed `[set]` keys, then axis values, then seed
    world_hash: str  # sha256 (16 hex) of the resolved world data: the resume key

    def describe(self) -> str:
        parts = [f"{key} = {_cell(value)}" for key, value in self.values.items()]
        return ", ".join(parts + [f"seed = {self.seed}"])


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the world text, the axes and every resolved run."""

    source: str  # the sweep file
    world_path: str  # the world file (as opened: relative to the sweep file's folder)
    world_text: str
    seed: int
    seeds: int
    mode: str
    samples: int | None
    axes: tuple[Axis, ...]
    fixed: dict[str, Any]
    metrics: tuple[str, ...]
    runs: tuple[Run, ...]
    modules: tuple[LawModule, ...] = ()  # `MODULE:NAME` laws' modules beside the world: they travel with the tasks

    @property
    def axis_keys(self) -> list[str]:
        return [axis.key for axis in self.axes]

    @property
    def stem(self) -> str:
        return Path(self.source).stem or "sweep"

    def describe(self) -> dict[str, Any]:
        """The resolved sweep as JSON-able data (for sweep.json)."""
        return {
            "file": self.source, "world": self.world_path, "seed": self.seed, "seeds": self.seeds,
            "mode": self.mode, "samples": self.samples, "set": self.fixed, "metrics": list(self.metrics),
            "axes": [axis.spec for axis in self.axes], "total_runs": len(self.runs),
            "law_modules": [{"module": m.name, "path": m.path, "sha256": m.digest} for m in self.modules],
            "runs": [{"run": r.index, "point": r.point, "replicate": r.replicate, "values": r.values,
                      "seed": r.seed, "world_hash": r.world_hash} for r in self.runs],
        }


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read a sweep file and resolve and validate every run; ConfigError (one line naming the file) on a problem."""
    source = os.fspath(path)
    return loads_sweep(read_text_file(source, "a sweep file"), source=source)


_SWEEP_KEYS = ("world", "seed", "seeds", "mode", "samples", "metrics", "set", "axes")


def loads_sweep(text: str, *, source: str = "<string>", world_text: str | None = None) -> Sweep:
    """Validate a sweep given as TOML text; `world` is read relative to `source`'s folder unless `world_text`."""
    data = parse_toml(text, source)  # a byte-order mark allowed, as in world files
    top = _Table(source, "", data, _SWEEP_KEYS)
    world_rel = top.string("world", required=True)
    assert world_rel is not None
    world_path = os.path.normpath(os.path.join(os.path.dirname(source), world_rel))
    if world_text is None:
        try:
            world_text = read_text_file(world_path, "a world file")
        except ConfigError as exc:
            raise top.error("world", str(exc)) from None
    try:
        world_data = parse_toml(world_text, world_path)
    except ConfigError as exc:
        raise top.error("world", str(exc)) from None
    seed = top.integer("seed", 0, minimum=0)
    seeds = top.integer("seeds", 1, minimum=1)
    mode = top.string("mode", "grid", choices=MODES)
    assert seed is not None and seeds is not None and mode is not None
    samples = None
    if mode == "random":
        samples = top.integer("samples", required=True, minimum=1)
    elif top.has("samples"):
        raise top.error("samples", f"is only used with mode = 'random' (this sweep is '{mode}')")
    metrics = tuple(_string_list(top, "metrics", DEFAULT_METRICS))
    fixed = _flatten(top, "set", top.data.get("set", {}))
    for key in fixed:
        if key == "seed":
            raise top.error_at("set.seed", "the sweep sets each run's seed: use seed = S (the sweep's) and seeds = K")
    axes = _load_axes(top, mode)
    runs = _resolve(top, world_data, world_path, seed, seeds, mode, samples, axes, fixed)
    modules = law_modules(world_path, world_data, [run.overrides for run in runs])
    return Sweep(source=source, world_path=world_path, world_text=world_text, seed=seed, seeds=seeds, mode=mode,
                 samples=samples, axes=axes, fixed=fixed, metrics=metrics, runs=runs, modules=modules)


def _string_list(top: _Table, name: str, default: Sequence[str]) -> list[str]:
    if not top.has(name):
        return list(default)
    value = top.data[name]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise top.error(name, "must be a list of summary names, e.g. [\"converged\", \"convergence_time\"]")
    return list(value)


def _flatten(top: _Table, name: str, value: Any, prefix: str = "") -> dict[str, Any]:
    """`[set]` as key paths: nested tables merge (`sim.duration = 5` sets one key, it does not replace [sim])."""
    if not isinstance(value, dict):
        raise top.error(name, "must be a table of key paths and values, e.g. \"sim.duration\" = 5")
    out: dict[str, Any] = {}
    for key, item in value.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(item, dict):
            out.update(_flatten(top, name, item, path))
        else:
            out[path] = item
    return out


def _tidy(value: float) -> float:
    """12 significant digits: linspace's 0.30000000000000004 becomes the 0.3 a user wrote."""
    return float(f"{value:.12g}")


def _load_axes(top: _Table, mode: str) -> tuple[Axis, ...]:
    """The [[axes]] tables as Axis objects, each key once (never `seed`: the sweep sets it), checked for `mode`."""
    raw = top.data.get("axes")
    if raw is None:
        raise top.error("axes", "is required: add at least one [[axes]] table with key and values | range | logspace")
    if not isinstance(raw, list) or not raw:
        raise top.error("axes", "must be a non-empty array of tables ([[axes]])")
    axes = []
    seen: set[str] = set()
    for k, item in enumerate(raw):
        table = _Table(top.source, f"axes[{k}]", item, ("key", "values", "range", "logspace"))
        key = table.string("key", required=True)
        assert key is not None
        if key == "seed":
            raise table.error("key", "the sweep sets each run's seed: use seed = S (the sweep's) and seeds = K")
        if key in seen:
            raise table.error("key", f"'{key}' is already an axis")
        seen.add(key)
        axes.append(_load_axis(table, key, mode))
    if mode == "zip":
        _check_zip(top, axes)
    return tuple(axes)


def _load_axis(table: _Table, key: str, mode: str) -> Axis:
    """One [[axes]] table: its listed values, or a range / logspace (drawn from in random mode, else spaced)."""
    given = [name for name in ("values", "range", "logspace") if table.has(name)]
    if len(given) != 1:
        raise table.error_at(table.path, "needs exactly one of values, range, logspace"
                             + (f" (got {', '.join(given)})" if given else ""))
    kind = given[0]
    spec = {"key": key, kind: table.data[kind]}
    if kind == "values":
        values = table.data["values"]
        if not isinstance(values, list) or not values:
            raise table.error("values", "must be a non-empty list")
        return Axis(key=key, values=tuple(values), spec=spec)
    allowed = ("start", "stop", "num", "step") if kind == "range" else ("start", "stop", "num")
    sub = table.table(kind, allowed)
    start = sub.number("start", required=True)
    stop = sub.number("stop", required=True)
    assert start is not None and stop is not None
    # a range whose start, stop and step are all integers gives integers
    integer = kind == "range" and all(isinstance(sub.data.get(n), int) and not isinstance(sub.data.get(n), bool)
                                      for n in ("start", "stop") + (("step",) if sub.has("step") else ()))
    if kind == "logspace" and not (start > 0 and stop > 0):
        raise sub.error("start" if not start > 0 else "stop", "must be > 0 (logspace start and stop are the "
                                                              "values themselves, not exponents)")
    if mode == "random":
        for name in ("num", "step"):
            if sub.has(name):
                raise sub.error(name, "is for grid and zip modes; random mode draws uniformly in [start, stop]")
        if not stop >= start:
            raise sub.error("stop", f"must be >= start ({start:g}), got {stop:g}")
        return Axis(key=key, values=None, spec=spec, kind=kind, start=start, stop=stop, integer=integer)
    values = _spaced_values(sub, kind, start, stop, integer)
    return Axis(key=key, values=values, spec=spec, kind=kind, start=start, stop=stop, integer=integer)


def _spaced_values(sub: _Table, kind: str, start: float, stop: float, integer: bool) -> tuple[Any, ...]:
    """A grid axis's values from start to stop: `num` of them (linear for range, geometric for logspace, both
    ends included) or every `step` (range only); at most MAX_RUNS, tidied of float noise."""
    if sub.has("num") == sub.has("step"):
        raise sub.error_at(sub.path, "needs num (evenly spaced, both ends included)" +
                           (" or step" if kind == "range" else ""))
    if sub.has("num"):
        num = sub.integer("num", minimum=1)
        assert num is not None
        if num > MAX_RUNS:
            raise sub.error("num", f"must be <= {MAX_RUNS}, got {num}")
        if kind == "range":
            points = np.linspace(start, stop, num)
        else:
            points = np.geomspace(start, stop, num)
        if integer and np.allclose(points, np.round(points), rtol=0, atol=1e-9):
            return tuple(round(v) for v in points)
        return tuple(_tidy(float(v)) for v in points)
    step = sub.number("step", minimum=0.0, strict_min=True)
    assert step is not None
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count < 1:
        raise sub.error("stop", f"must be >= start ({start:g}) with a positive step, got {stop:g}")
    if count > MAX_RUNS:
        raise sub.error("step", f"gives {count} values; at most {MAX_RUNS}")
    return tuple(round(start + i * step) if integer else _tidy(start + i * step) for i in range(count))


def _check_zip(top: _Table, axes: Sequence[Axis]) -> None:
    """Zip mode pairs the axes' values one to one: every axis needs as many values as the first."""
    lengths = {len(axis.values or ()) for axis in axes}
    if len(lengths) > 1:
        first = len(axes[0].values or ())
        bad = next(k for k, axis in enumerate(axes) if len(axis.values or ()) != first)
        raise top.error_at(f"axes[{bad}]", f"has {len(axes[bad].values or ())} values, but axes[0] has {first}: "
                                           f"mode = 'zip' pairs the axes' values one to one")


def _seed_of(sequence: np.random.SeedSequence) -> int:
    return int(sequence.generate_state(1, np.uint64)[0] >> np.uint64(64 - SEED_BITS))


def _world_hash(data: dict[str, Any]) -> str:
    """A stable digest of a resolved world's data (key order and float spelling do not matter)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _resolve(top: _Table, world_data: dict[str, Any], world_path: str, seed: int, seeds: int, mode: str,
             samples: int | None, axes: tuple[Axis, ...], fixed: dict[str, Any]) -> tuple[Run, ...]:
    """Every run in order (point-major, replicate-minor), each world validated: seeds from SeedSequence(seed).

    grid and zip: replicate r has the same seed at every point (common random numbers: two points differ by
    their parameters, not by their draws); random: every run is a new world with a seed of its own.
    """
    sample_sequence, seed_sequence = np.random.SeedSequence(seed).spawn(2)
    if mode == "grid":
        total_points = math.prod(len(axis.values or ()) for axis in axes)
        if total_points * seeds > MAX_RUNS:
            raise top.error("axes", f"the grid has {total_points * seeds} runs; at most {MAX_RUNS}")
        points: Iterable[tuple[Any, ...]] = itertools.product(*(axis.values or () for axis in axes))
    elif mode == "zip":
        points = zip(*(axis.values or () for axis in axes), strict=False)
    else:
        assert samples is not None
        if samples * seeds > MAX_RUNS:
            raise top.error("samples", f"samples x seeds = {samples * seeds} runs; at most {MAX_RUNS}")
        rng = np.random.Generator(np.random.PCG64(sample_sequence))
        points = [tuple(axis.draw(rng) for axis in axes) for _ in range(samples)]
    points = list(points)
    if mode == "random":
        run_seeds = [_seed_of(s) for s in seed_sequence.spawn(len(points) * seeds)]
    else:
        replicate_seeds = [_seed_of(s) for s in seed_sequence.spawn(seeds)]
        run_seeds = replicate_seeds * len(points)
    runs = []
    for p, point in enumerate(points):
        values = {axis.key: value for axis, value in zip(axes, point, strict=False)}
        for r in range(seeds):
            index = p * seeds + r
            overrides = {**fixed, **values, "seed": run_seeds[index]}
            run_label = Run(index, p, r, values, run_seeds[index], overrides, "").describe()
            try:
                data = apply_overrides(world_data, overrides, source=world_path)
                from_dict(data, source=world_path)
            except ConfigError as exc:
                raise ConfigError(f"{top.source}: run {index} ({run_label}): {exc}") from None
            runs.append(Run(index=index, point=p, replicate=r, values=values, seed=run_seeds[index],
                            overrides=overrides, world_hash=_world_hash(data)))
    return tuple(runs)
