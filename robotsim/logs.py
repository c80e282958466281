"""Run logs: the recorder's arrays plus the world and the summary, as .npz (numpy) or .csv (pandas, spreadsheets).

npz keys: time (T,) s, poses (T, N, 3) x m, y m, heading rad, commands (T, N, 2) v m/s, omega rad/s,
edges (T,), disagreement (T,) (m, or rad for heading laws), min_clearance (T,) m (smallest so far), and
`world` and `summary`, JSON text (read with json.loads(str(data["world"]))).
csv: one row per recorded step, columns time, edges, disagreement, min_clearance, then x_i, y_i, heading_i,
v_i, omega_i per robot i; the world and summary are JSON on leading '# world: ' and '# summary: ' lines
(pandas.read_csv(path, comment="#") skips them).
Both are written to a temporary name and renamed, so a failed run never leaves half a file.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from .fileio import write_atomic
from .world import World

__all__ = ["RunLog", "world_dict", "save", "load", "SUFFIXES"]

SUFFIXES = (".npz", ".csv")
ARRAYS = ("time", "poses", "commands", "edges", "disagreement", "min_clearance")


@dataclass
class RunLog:
    """A recorded run: the arrays (see module docstring), the world as a dict and the summary."""

    arrays: dict[str, np.ndarray]
    world: dict
    summary: dict

    @property
    def count(self) -> int:
        return int(self.arrays["poses"].shape[1])


def _plain(value):
    if isinstance(value, np.ndarray):  # inf entries (an unlimited camera range) as "inf", like scalars
        finite = value.dtype.kind != "f" or bool(np.isfinite(value).all())
        return value.tolist() if finite else _plain(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None if np.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def world_dict(world: World) -> dict:
    """The validated world as JSON-able data (arrays as lists, inf as "inf")."""
    out = {}
    for f in dataclasses.fields(world):
        value = getattr(world, f.name)
        is_instance = dataclasses.is_dataclass(value) and not isinstance(value, type)
        out[f.name] = _plain(dataclasses.asdict(value) if is_instance else value)
    return out


def save(path: str | os.PathLike, arrays: dict[str, np.ndarray], world: World | dict, summary: dict) -> Path:
    """Write a run log; the format follows the suffix (.npz or .csv)."""
    path = Path(path)
    meta_world = world if isinstance(world, dict) else world_dict(world)
    world_json = json.dumps(meta_world)
    summary_json = json.dumps(_plain(summary))
    suffix = path.suffix.lower()
    if suffix == ".npz":
        payload: dict[str, Any] = {k: np.asarray(arrays[k]) for k in ARRAYS}

        def write(out: IO[bytes]) -> None:
            np.savez_compressed(out, **payload, world=np.array(world_json), summary=np.array(summary_json))
    elif suffix == ".csv":
        def write(out: IO[bytes]) -> None:
            text = io.StringIO()
            text.write(f"# world: {world_json}\n# summary: {summary_json}\n")
            n = arrays["poses"].shape[1]
            header = ["time", "edges", "disagreement", "min_clearance"]
            for i in range(n):
                header += [f"x_{i}", f"y_{i}", f"heading_{i}", f"v_{i}", f"omega_{i}"]
            writer = csv.writer(text, lineterminator="\n")
            writer.writerow(header)
            rows = len(arrays["time"])
            per_robot = np.concatenate((arrays["poses"], arrays["commands"]), axis=2).reshape(rows, -1)
            table = np.column_stack((arrays["time"], arrays["edges"], arrays["disagreement"],
                                     arrays["min_clearance"], per_robot))
            for k in range(rows):
                row = [repr(float(v)) if np.isfinite(v) else "" for v in table[k]]
                row[1] = str(int(arrays["edges"][k]))
                writer.writerow(row)
            out.write(text.getvalue().encode("utf-8"))
    else:
        raise ValueError(f"{path}: a run log must end in .npz or .csv")
    write_atomic(path, write)
    return path


_UNREADABLE = (OSError, EOFError, ValueError, KeyError, IndexError, TypeError, UnicodeDecodeError,
               zipfile.BadZipFile, zlib.error)  # what a truncated, corrupt or foreign file raises while parsed


def load(path: str | os.PathLike) -> RunLog:
    """Read a run log written by `save` (.npz or .csv). Raises ValueError with a one-line reason naming the file.

    A truncated, corrupt or foreign file (another program's .npz, one holding Python objects, arrays of the wrong
    shape, metadata that is not robotsim's JSON) is refused with that reason. Pickled data is never loaded: it could
    run code from the file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ValueError(f"{path}: file not found")
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: a run log must end in .npz or .csv")
    try:
        run = _load_npz(path) if suffix == ".npz" else _load_csv(path)
    except _UNREADABLE as exc:
        if isinstance(exc, ValueError) and str(exc).startswith(f"{path}: "):
            raise
        raise ValueError(f"{path}: not a readable robotsim run log ({_reason(exc)})") from None
    _check_shapes(path, run)
    return run


def _reason(exc: BaseException) -> str:
    """A short, safe wording of why parsing failed (never numpy's advice to load pickles)."""
    text = str(exc)
    if "pickle" in text:
        return "it holds Python objects, which robotsim never loads"
    if isinstance(exc, (zipfile.BadZipFile, EOFError, zlib.error)):
        return f"truncated or corrupt archive: {text}" if text else "truncated or corrupt archive"
    return f"{exc.__class__.__name__}: {text}" if text else exc.__class__.__name__


def _load_npz(path: Path) -> RunLog:
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a robotsim run log (not an .npz archive; truncated or another format)")
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in ARRAYS + ("world", "summary") if k not in data.files]
        if missing:
            raise ValueError(f"{path}: not a robotsim run log (missing {', '.join(missing)})")
        arrays = {k: np.array(data[k]) for k in ARRAYS}
        meta = {}
        for key in ("world", "summary"):
            value = data[key]
            if value.shape != () or value.dtype.kind != "U":
                raise ValueError(f"{path}: not a robotsim run log ({key} is not JSON text)")
            meta[key] = json.loads(str(value))
    return RunLog(arrays, meta["world"], meta["summary"])


def _check_shapes(path: Path, run: RunLog) -> None:
    """Refuse arrays a robotsim run could not have written, before a plot trips over them."""
    if not isinstance(run.world, dict) or not isinstance(run.summary, dict):
        raise ValueError(f"{path}: not a robotsim run log (world and summary must be JSON objects)")
    a = run.arrays
    poses, commands = a["poses"], a["commands"]
    if poses.ndim != 3 or poses.shape[2] != 3:
        raise ValueError(f"{path}: not a robotsim run log (poses must be (T, N, 3), got {poses.shape})")
    steps, count = poses.shape[:2]
    if commands.shape != (steps, count, 2):
        raise ValueError(f"{path}: not a robotsim run log (commands must be ({steps}, {count}, 2), "
                         f"got {commands.shape})")
    for key in ("time", "edges", "disagreement", "min_clearance"):
        if a[key].shape != (steps,):
            raise ValueError(f"{path}: not a robotsim run log ({key} must be ({steps},), got {a[key].shape})")
    for key in ARRAYS:
        if a[key].dtype.kind not in "fiub":
            raise ValueError(f"{path}: not a robotsim run log ({key} is not numeric: {a[key].dtype})")
    # A file cut at a row boundary still parses: the recorder's last row is the run's last instant, so a log that
    # ends more than one recording interval before the summary's sim_time has lost rows.
    ran = run.summary.get("sim_time")
    time = a["time"]
    if isinstance(ran, (int, float)) and len(time):
        spacing = float(np.max(np.diff(time))) if len(time) > 1 else 0.0
        if float(time[-1]) + 1.01 * spacing + 1e-9 < float(ran):
            raise ValueError(f"{path}: not a readable robotsim run log (truncated: rows end at t = "
                             f"{float(time[-1]):g} s of a {float(ran):g} s run)")


def _load_csv(path: Path) -> RunLog:
    with open(path, encoding="utf-8") as handle:
        world_line = handle.readline()
        summary_line = handle.readline()
        if not world_line.startswith("# world: ") or not summary_line.startswith("# summary: "):
            raise ValueError(f"{path}: not a robotsim run log (no '# world:' and '# summary:' lines)")
        header = next(csv.reader([handle.readline()]))
        rows = [[float(v) if v != "" else np.nan for v in row] for row in csv.reader(handle)]
    table = np.array(rows, dtype=float).reshape(-1, len(header))
    n = (len(header) - 4) // 5
    per_robot = table[:, 4:].reshape(len(table), n, 5)
    arrays = {"time": table[:, 0], "edges": table[:, 1].astype(np.int64), "disagreement": table[:, 2],
              "min_clearance": table[:, 3], "poses": per_robot[:, :, :3], "commands": per_robot[:, :, 3:]}
    return RunLog(arrays, json.loads(world_line[len("# world: "):]), json.loads(summary_line[len("# summary: "):]))
