"""Error and loss models of the consensus camera: range-and-bearing noise, wild readings, bursty loss, latency.

Pure numpy over edge arrays; every random draw comes from the caller's `numpy.random.Generator`, so the sensor
decides the streams and a world's bits follow from its seed.

- `range_bearing_noise`: a reading's range error grows with distance, sigma_r(d) = sigma0 + per_m * d (m),
  along the line of sight, and its bearing error has a fixed std (rad), as a camera's or a range-and-bearing
  board's does (the Cartesian noise of `[sensing] noise` is the same in every direction and at every distance).
- `outliers`: with a given probability a reading is replaced by a wild one, a point uniform over the area of
  the camera's field of view (range 0..R, bearing within the cone): a false detection of something else.
- `GilbertElliott`: loss that comes in bursts. Each (receiver, sender) pair has its own two-state Markov
  channel (Gilbert 1960, Elliott 1963): in the bad state every reading is lost, in the good one none is. The
  mean loss rate `loss` and mean burst length `burst` (control steps) fix the transition probabilities:
  bad -> good r = 1 / burst and good -> bad p = r loss / (1 - loss), so the stationary loss is p / (p + r) =
  loss and bursts are geometric with mean 1 / r = burst. Independent loss is the case p + r = 1
  (burst = 1 / (1 - loss)).
- `latencies`: each robot's latency (s) drawn uniformly from its group's [min, max] from a stream of its own,
  so drawing them moves no other draw of the world (placement, sensing, the law).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .world import ChannelSpec

__all__ = ["range_bearing_noise", "outliers", "GilbertElliott", "CameraChannel", "transitions", "latencies",
           "LATENCY_STREAM"]

LATENCY_STREAM = 0x1A7E  # the latency stream's tag beside the world seed: SeedSequence([seed, LATENCY_STREAM])


def range_bearing_noise(relative: np.ndarray, rng: np.random.Generator, sigma0: np.ndarray, per_m: np.ndarray,
                        bearing: np.ndarray) -> np.ndarray:
    """(E, 2) readings of the true relative positions `relative` (E, 2) m (receiver's frame) with a range error
    of std sigma0 + per_m * d (m; d the true distance) and a bearing error of std `bearing` (rad), each (E,).

    Draws E standard normals for the range (unless sigma0 and per_m are all zero), then E for the bearing
    (unless `bearing` is all zero), in edge order. A range reading below zero is reported as zero (a range is
    never negative); a reading at zero distance keeps the receiver's forward direction as its line of sight."""
    relative = np.ascontiguousarray(relative, dtype=float).reshape(-1, 2)
    count = len(relative)
    sigma0, per_m, bearing = (np.asarray(v, dtype=float) for v in (sigma0, per_m, bearing))
    ranged, turned = bool((sigma0 > 0).any() or (per_m > 0).any()), bool((bearing > 0).any())
    if count == 0 or not (ranged or turned):
        return relative.copy()
    # the reading is the true vector scaled to the measured range and turned by the bearing error (no
    # trigonometry of the bearing itself)
    out = relative.copy()
    x, y = out[:, 0], out[:, 1]  # views: scaled and turned in place
    if ranged:
        z = rng.standard_normal(count)
        distance = np.abs(relative.view(np.complex128)[:, 0])  # hypot, in one pass
        measured = np.maximum(distance + z * (sigma0 + per_m * distance), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = measured / distance
        x *= scale
        y *= scale
        here = (distance == 0).nonzero()[0]
        if len(here):  # no line of sight at zero distance: forward
            x[here], y[here] = measured[here], 0.0
    if turned:
        turn = rng.standard_normal(count) * bearing
        cos, sin = np.cos(turn), np.sin(turn)
        x0 = x.copy()
        x *= cos
        x -= y * sin
        y *= cos
        y += x0 * sin
    return out


def outliers(relative: np.ndarray, rng: np.random.Generator, rate: np.ndarray, range: np.ndarray,
             half_fov: np.ndarray) -> np.ndarray:
    """`relative` (E, 2) with each reading replaced, with probability `rate` (E,), by a wild one: a point
    uniform over the area of the camera's cone, distance up to `range` (E,) m (finite) and bearing within
    +-`half_fov` (E,) rad of the heading (pi: all round). Returns a new array (the input is not written).

    Draws E uniforms (which readings are wild, in edge order), then two per wild reading."""
    relative = np.array(relative, dtype=float).reshape(-1, 2)
    count = len(relative)
    if count == 0:
        return relative
    wild = (rng.random(count) < np.asarray(rate, dtype=float)).nonzero()[0]
    if len(wild):
        reach = np.broadcast_to(np.asarray(range, dtype=float), (count,))[wild]
        if not np.isfinite(reach).all():
            raise ValueError("wild readings need a finite camera range")
        half = np.broadcast_to(np.asarray(half_fov, dtype=float), (count,))[wild]
        u = rng.random((len(wild), 2))
        distance = reach * np.sqrt(u[:, 0])  # uniform over the area: P(d < s) = (s / R)^2
        angle = half * (2.0 * u[:, 1] - 1.0)
        relative[wild, 0] = distance * np.cos(angle)
        relative[wild, 1] = distance * np.sin(angle)
    return relative


def transitions(loss: np.ndarray, burst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Gilbert-Elliott transition probabilities per step (p good -> bad, r bad -> good) of mean loss rate
    `loss` in [0, 1) and mean burst length `burst` (control steps, >= 1 and >= loss / (1 - loss)); burst 0
    means independent loss (p = loss, r = 1 - loss)."""
    loss = np.asarray(loss, dtype=float)
    burst = np.asarray(burst, dtype=float)
    independent = burst <= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(independent, 1.0 - loss, 1.0 / np.where(independent, 1.0, burst))
        p = np.where(independent, loss, r * loss / (1.0 - loss))
    if (p > 1.0 + 1e-12).any() or (r > 1.0 + 1e-12).any() or not (np.isfinite(p).all() and np.isfinite(r).all()):
        raise ValueError("a bursty loss needs loss < 1, burst >= 1 and burst >= loss / (1 - loss)")
    return np.minimum(p, 1.0), np.minimum(r, 1.0)


class GilbertElliott:
    """Bursty loss of the graph readings: one two-state Markov channel per (receiver, sender) pair.

    `loss` (N,) and `burst` (N,) are each receiver's mean loss rate and mean burst length in control steps
    (0: independent loss), as its camera declares them. The state of a pair is kept under the key
    receiver * N + sender: a dense table while N^2 <= DENSE_LIMIT, else sorted arrays searched with
    searchsorted (no per-pair Python either way; both give the same draws). A pair seen for
    the first time starts from the stationary distribution (lost with probability `loss`); a pair last seen
    k steps ago moves by the k-step transition in closed form, P(bad | s) = pi + (s - pi) lambda^k with
    lambda = 1 - p - r, so a pair that left the view for a while and came back is as likely to be in a burst
    as the chain says. Pairs whose memory has faded below rounding are forgotten (the same probability, in
    floating point, as a first sighting), so the table holds only the pairs seen lately.

    Each `lost` call draws one uniform per edge, in edge order: with every burst 0 this is the independent
    dropout draw exactly (lost when u < loss).
    """

    PRUNE_EVERY = 64  # calls between sweeps for faded pairs
    DENSE_LIMIT = 1 << 22  # up to this many possible pairs N^2 (N <= 2048) the states are a dense table (5 B each)

    def __init__(self, loss: np.ndarray, burst: np.ndarray) -> None:
        self._calls = 0
        self._step = -1
        self.set_parameters(loss, burst)

    def set_parameters(self, loss: np.ndarray, burst: np.ndarray) -> None:
        """Each receiver's mean loss rate and mean burst length (N,) from now on; the pairs' memory starts
        again (a changed chain has another past)."""
        loss = np.array(loss, dtype=float).reshape(-1)
        burst = np.broadcast_to(np.asarray(burst, dtype=float), loss.shape).copy()
        p, r = transitions(loss, burst)
        self.loss, self.burst = loss, burst
        self._p, self._r = p, r
        with np.errstate(invalid="ignore", divide="ignore"):
            self._stationary = np.where(p + r > 0, p / (p + r), 0.0)  # pi, the long-run loss rate
        self._lambda = 1.0 - p - r  # the chain's second eigenvalue: memory fades as lambda^k
        # one camera for all (the usual world): scalars, no gather per edge
        self._uniform = bool(len(loss)) and bool((self._stationary == self._stationary[0]).all()
                                                 and (self._lambda == self._lambda[0]).all())
        self._forget()

    @property
    def count(self) -> int:
        """The number of robots N the parameters are for."""
        return len(self.loss)

    @property
    def pairs(self) -> int:
        """The number of (receiver, sender) pairs whose state is kept (seen lately, or ever with the dense
        table)."""
        if self._dense_seen is not None:
            return int(np.count_nonzero(self._dense_seen >= 0))
        return len(self._keys)

    def _forget(self) -> None:
        self._keys = np.zeros(0, dtype=np.int64)  # receiver * N + sender, sorted
        self._bad = np.zeros(0, dtype=bool)  # each pair's state at its last sighting
        self._seen = np.zeros(0, dtype=np.int64)  # the control step of that sighting
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # the last call's keys and their slots
        # up to DENSE_LIMIT pairs: every pair's state and last sighting by key (-1: never), no search at all
        dense = 0 < self.count * self.count <= self.DENSE_LIMIT
        self._dense_bad = np.zeros(self.count * self.count, dtype=bool) if dense else None
        self._dense_seen = np.full(self.count * self.count, -1, dtype=np.int32) if dense else None

    def robots_changed(self, count: int, loss: np.ndarray | None = None, burst: np.ndarray | None = None) -> None:
        """Robots were added or removed (`count` now, renumbered): the pairs' memory is void. `loss` and
        `burst` (count,) are the new table's parameters; without them the rows kept are the first ones and a
        new row copies the last robot's (RobotState.add appends)."""
        if loss is None or burst is None:
            keep = min(count, self.count)
            pad = count - keep
            loss = np.concatenate((self.loss[:keep], np.repeat(self.loss[-1:], pad) if keep else np.zeros(pad)))
            burst = np.concatenate((self.burst[:keep], np.repeat(self.burst[-1:], pad) if keep else np.zeros(pad)))
        self.set_parameters(loss, burst)

    def lost(self, receiver: np.ndarray, sender: np.ndarray, rng: np.random.Generator, *,
             step: int | None = None) -> np.ndarray:
        """(E,) bool: which readings receiver[e] <- sender[e] are lost at control step `step` (None: the step
        after the last call's). Pairs are distinct within a call; a second call at the same step reads the
        same states."""
        receiver = np.asarray(receiver, dtype=np.int64)
        sender = np.asarray(sender, dtype=np.int64)
        step = self._step + 1 if step is None else int(step)
        if step < self._step:  # time went back (a restart): the memory is of another run
            self._forget()
        self._step = step
        count = len(receiver)
        if count == 0:
            return np.zeros(0, dtype=bool)
        u = rng.random(count)
        keys = receiver * self.count + sender
        dense_bad, dense_seen = self._dense_bad, self._dense_seen
        if dense_bad is not None and dense_seen is not None:
            seen = dense_seen[keys]
            known = seen >= 0
            everyone = bool(known.all())
            k = step - (seen if everyone else seen[known])
            again = dense_bad[keys] if everyone else dense_bad[keys[known]]
            bad = u < self._chance(receiver, known, everyone, k, again)
            dense_bad[keys] = bad
            dense_seen[keys] = step
            return bad
        slot, known = self._slots(keys)
        everyone = bool(known.all())
        old = slot if everyone else slot[known]
        k = step - self._seen[old]
        again = self._bad[old]
        bad = u < self._chance(receiver, known, everyone, k, again)
        self._store(keys, slot, known, everyone, bad, step)
        return bad

    def _chance(self, receiver: np.ndarray, known: np.ndarray, everyone: bool, k: np.ndarray,
                again: np.ndarray) -> np.ndarray:
        """(E,) P(bad now): pi for a first sighting, pi + (s - pi) lambda^k for a pair last seen k steps ago in
        state s (`again`, with `k`, for the known pairs in edge order), s itself when k = 0."""
        uniform = self._uniform
        pi = self._stationary[0] if uniform else self._stationary[receiver]
        if not len(k):
            return np.full(len(receiver), pi) if uniform else pi
        lam = self._lambda[0] if uniform else self._lambda[receiver]
        pi_old = pi if uniform or everyone else pi[known]
        fade = np.full(len(k), lam) if uniform else (lam if everyone else lam[known]).copy()
        later = (k != 1).nonzero()[0]  # most pairs were seen the step before: lambda^1 needs no power
        if len(later):
            fade[later] = fade[later] ** k[later]
        chance_old = pi_old + (again - pi_old) * fade
        if len(later):
            same = later[k[later] == 0]  # read again within the step: the state it has
            chance_old[same] = again[same]
        if everyone:
            return chance_old
        chance = np.full(len(receiver), pi) if uniform else pi.copy()
        chance[known] = chance_old
        return chance

    def _slots(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each key's place in the sorted table (its insertion point when new) and whether it is there."""
        last = self._last
        if last is not None and len(last[0]) == len(keys) and np.array_equal(last[0], keys):
            return last[1], np.ones(len(keys), dtype=bool)  # the last call's pairs (a fixed graph): no search
        slot = np.searchsorted(self._keys, keys)
        known = slot < len(self._keys)
        known[known] = self._keys[slot[known]] == keys[known]
        return slot, known

    def _store(self, keys: np.ndarray, slot: np.ndarray, known: np.ndarray, everyone: bool, bad: np.ndarray,
               step: int) -> None:
        """Write this step's states into the sorted table, inserting the pairs seen for the first time."""
        old = slot if everyone else slot[known]
        self._bad[old] = bad if everyone else bad[known]
        self._seen[old] = step
        if not everyone:
            new = (~known).nonzero()[0]
            order = new[np.argsort(keys[new], kind="stable")]
            at = slot[order]  # their places in the table (non-decreasing: sorted keys)
            self._keys = np.insert(self._keys, at, keys[order])
            self._bad = np.insert(self._bad, at, bad[order])
            self._seen = np.insert(self._seen, at, step)
            # the slots in the grown table: a kept pair moves up by the insertions at or before it, the j-th
            # inserted pair lands j places after its insertion point
            slot = slot + np.searchsorted(at, slot, side="right")
            slot[order] = at + np.arange(len(order))
        self._last = (keys, slot)
        self._calls += 1
        if self._calls % self.PRUNE_EVERY == 0:
            self._prune(step)

    def _prune(self, step: int) -> None:
        """Forget the pairs whose k-step transition no longer differs from the stationary one in floating
        point (lambda^k below rounding of pi): their next sighting is then a first one, with the same odds."""
        if not len(self._keys):
            return
        receiver = self._keys // max(self.count, 1)
        pi = self._stationary[receiver]
        fade = self._lambda[receiver] ** (step - self._seen)
        faded = (pi + (1.0 - pi) * fade == pi) & (pi - pi * fade == pi)
        if faded.any():
            keep = ~faded
            self._keys, self._bad, self._seen = self._keys[keep], self._bad[keep], self._seen[keep]
            self._last = None


def latencies(low: np.ndarray, high: np.ndarray, seed: int) -> np.ndarray:
    """(N,) each robot's latency (s), uniform in [low, high] (N,) from the latency stream of the world seed
    (SeedSequence([seed, LATENCY_STREAM])): one draw per robot in file order whatever its range, so robot i's
    latency depends only on the seed, i and its own range (a robot with low == high gets exactly low)."""
    low = np.asarray(low, dtype=float).reshape(-1)
    high = np.asarray(high, dtype=float).reshape(-1)
    if low.shape != high.shape:
        raise ValueError("latency bounds must have one low and one high per robot")
    if (high < low).any() or not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise ValueError("latency ranges must be finite with min <= max")
    u = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), LATENCY_STREAM]))).random(len(low))
    return np.where(high > low, np.minimum(low + (high - low) * u, high), low)



class CameraChannel:
    """The errors and loss of one world's consensus readings, per receiver, as the sensor applies them.

    Per receiver (N,): `loss` and `burst` choose which readings are lost (`lost`); `noise` (m, Cartesian std
    per axis), `range_noise`, `range_noise_per_m` (m), `bearing_noise` (rad) and `outliers` what the kept
    ones read (`readings`), within each receiver's `camera_range` (m) and `fov` (rad, total). Streams: the
    Cartesian noise draws from `rng` itself (the sensing stream, as `[sensing] noise` always has), the others
    from children of its SeedSequence by fixed keys, so switching one model on moves no other draw: child 0 is
    the loss's (the stream the independent dropout has always drawn from), 1 the range-and-bearing noise's, 2
    the wild readings'. Without bursts the loss is the independent draw (one uniform per edge, lost when
    u < loss), and one noise for all is the `[sensing] noise` draw, bit for bit.
    """

    LOSS, ERRORS, WILD = 0, 1, 2  # the streams' child keys
    PARAMETERS = ("noise", "range_noise", "range_noise_per_m", "bearing_noise", "outliers", "loss", "burst",
                  "camera_range", "fov")

    def __init__(self, rng: np.random.Generator, **parameters: np.ndarray) -> None:
        self.rng = rng
        self._streams = {key: _child(rng, key) for key in (self.LOSS, self.ERRORS, self.WILD)}
        self.set_parameters(**parameters)

    @classmethod
    def of(cls, rng: np.random.Generator, channel: ChannelSpec, camera_range: np.ndarray,
           fov: np.ndarray) -> CameraChannel:
        """The channel of a world's robots (RobotSpec.channel, camera_range, fov)."""
        return cls(rng, noise=channel.noise, range_noise=channel.range_noise,
                   range_noise_per_m=channel.range_noise_per_m, bearing_noise=channel.bearing_noise,
                   outliers=channel.outliers, loss=channel.loss, burst=channel.burst, camera_range=camera_range,
                   fov=fov)

    def set_parameters(self, **parameters: np.ndarray) -> None:
        """Each receiver's parameters (N,) from now on (every one of PARAMETERS); the bursts' memory starts
        again."""
        missing = sorted(set(self.PARAMETERS) - set(parameters)) + sorted(set(parameters) - set(self.PARAMETERS))
        if missing:
            raise TypeError(f"CameraChannel parameters: missing or unknown {', '.join(missing)}")
        values = {name: np.array(value, dtype=float).reshape(-1) for name, value in parameters.items()}
        self.noise, self.loss, self.burst = values["noise"], values["loss"], values["burst"]
        self.range_noise, self.range_noise_per_m = values["range_noise"], values["range_noise_per_m"]
        self.bearing_noise, self.outliers = values["bearing_noise"], values["outliers"]
        self.camera_range, self.fov = values["camera_range"], values["fov"]
        self.half_fov = np.minimum(0.5 * self.fov, np.pi)
        self._ones = {name: _one(getattr(self, name)) for name in (*self.PARAMETERS, "half_fov")}
        self.bursty = bool((self.burst > 0).any())
        self._bursts = GilbertElliott(self.loss, self.burst) if self.bursty else None
        self._one_loss = _one(self.loss)
        self._one_noise = _one(self.noise)
        self.has_loss = bool((self.loss > 0).any())
        self.has_noise = bool((self.noise > 0).any())
        self.has_errors = bool((self.range_noise > 0).any() or (self.range_noise_per_m > 0).any()
                               or (self.bearing_noise > 0).any())
        self.has_outliers = bool((self.outliers > 0).any())

    @property
    def count(self) -> int:
        return len(self.loss)

    def robots_changed(self, count: int) -> None:
        """Robots were added or removed (the robot table's hook): the bursts' memory starts again. The rows
        follow `robot_added` / `robot_removed`, called before the table changes; a table resized without them
        keeps the first rows and copies the last robot's into new ones."""
        if count != self.count:
            keep = min(count, self.count)

            def resized(values: np.ndarray) -> np.ndarray:
                return np.concatenate((values[:keep], np.repeat(values[-1:] if keep else np.zeros(1), count - keep)))

            self.set_parameters(**{name: resized(getattr(self, name)) for name in self.PARAMETERS})
        else:
            self.set_parameters(**{name: getattr(self, name) for name in self.PARAMETERS})

    # the camera of a robot added with no other robot to copy: all round, unlimited, exact, lossless
    NEW_ROW = {"noise": 0.0, "range_noise": 0.0, "range_noise_per_m": 0.0, "bearing_noise": 0.0, "outliers": 0.0,
               "loss": 0.0, "burst": 0.0, "camera_range": np.inf, "fov": 2 * np.pi}

    def robot_added(self, template: int | None) -> None:
        """A robot is appended to the table with the camera of robot `template` (None: NEW_ROW)."""
        self.set_parameters(**{name: np.append(getattr(self, name), getattr(self, name)[template]
                                               if template is not None else self.NEW_ROW[name])
                               for name in self.PARAMETERS})

    def robot_removed(self, index: int) -> None:
        """Robot `index` leaves the table (later rows move down by one)."""
        self.set_parameters(**{name: np.delete(getattr(self, name), index) for name in self.PARAMETERS})

    def lost(self, receiver: np.ndarray, sender: np.ndarray, step: int | None = None) -> np.ndarray | None:
        """(E,) bool, the readings lost at control step `step` (None: nothing can be lost, and nothing is
        drawn)."""
        if not self.has_loss or not len(receiver):
            return None
        rng = self._streams[self.LOSS]
        if self._bursts is not None:
            return self._bursts.lost(receiver, sender, rng, step=step)
        u = rng.random(len(receiver))
        return u < (self._one_loss if self._one_loss is not None else self.loss[receiver])

    def readings(self, receiver: np.ndarray, relative: np.ndarray) -> np.ndarray:
        """What receivers `receiver` (E,) read of the true relative positions `relative` (E, 2) m: the
        range-and-bearing error, then the Cartesian noise, then the wild readings (a wild reading replaces
        the reading whatever its errors). The input itself when no error is declared."""
        if not len(receiver):
            return relative
        if self.has_errors:
            per_edge = self._per_edge
            relative = range_bearing_noise(relative, self._streams[self.ERRORS], per_edge("range_noise", receiver),
                                           per_edge("range_noise_per_m", receiver), per_edge("bearing_noise", receiver))
        if self.has_noise:
            if self._one_noise is not None:
                relative = relative + self.rng.normal(0.0, self._one_noise, size=relative.shape)
            else:
                relative = relative + self.rng.normal(0.0, self.noise[receiver][:, None], size=relative.shape)
        if self.has_outliers:
            relative = outliers(relative, self._streams[self.WILD], self._per_edge("outliers", receiver),
                                self._per_edge("camera_range", receiver), self._per_edge("half_fov", receiver))
        return relative

    def _per_edge(self, name: str, receiver: np.ndarray) -> np.ndarray:
        """Parameter `name` of each edge's receiver: one value (0-d) when every robot has the same."""
        one = self._ones[name]
        return np.asarray(one) if one is not None else getattr(self, name)[receiver]


def _one(values: np.ndarray) -> float | None:
    """The value every entry of `values` has, else None."""
    return float(values[0]) if len(values) and bool((values == values[0]).all()) else None


def _child(rng: np.random.Generator, key: int) -> np.random.Generator:
    """The generator of child `key` of `rng`'s SeedSequence (what seed_seq.spawn(key + 1)[key] gives, whatever
    was spawned before); `rng` itself when it has no SeedSequence (as the sensor's dropout has it)."""
    seed_seq = getattr(rng.bit_generator, "seed_seq", None)
    if not isinstance(seed_seq, np.random.SeedSequence):
        return rng
    child = np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, key),
                                   pool_size=seed_seq.pool_size)
    return np.random.Generator(np.random.PCG64(child))
