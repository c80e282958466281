"""Stability margins of delayed and sampled consensus, continuous and as the simulator runs it.

Continuous time, x' = -g L x(t - tau) with every measurement tau old on both ends of the edge: each mode
s = -g lambda e^(-s tau) crosses the imaginary axis first at tau = (pi/2 - |arg lambda|) / (g |lambda|), so
tau* = min of that over the nonzero eigenvalues (Olfati-Saber and Murray 2004, Thm. 10, for real lambda;
the same crossing argument for complex ones). Sampled and held with period T and no delay, x[k+1] = (I - T g L)
x[k]: T* = min 2 Re(lambda) / (g |lambda|^2).

As the simulator runs it, with control step h, a delay of d control steps, a controller period of P steps and
the loop's own latency delta (one physics step: pymunk moves a body with the velocity its joints solved in the
step before, so a command set before a physics step moves the body from the next one on), each mode a = g lambda
of the look-ahead points follows
    x[k+1] = x[k] + (h - delta) c[k] + delta c[k-1],   c[k] = -a x[P floor(k / P) - d]
(the command is held for P steps). With P = 1 its characteristic polynomial is
    z^(d+2) - z^(d+1) + a (h - delta) z + a delta,
and for P > 1 its growth over a period is the spectral radius of the period's transition matrix.
Heterogeneous delays tau_i (each receiver's measurements tau_i old): the characteristic equation
det(s I + g diag(e^(-s tau_i)) L) = 0; `delay_scale_margin` gives the largest common factor on the tau_i that
keeps every root but s = 0 in the left half plane.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Margin", "nonzero_modes", "continuous_delay_margin", "continuous_period_margin", "sampled_radius",
           "sampled_rate", "sampled_delay_margin", "sampled_period_margin", "delay_scale_margin",
           "transition_matrix"]

ZERO = 1e-9  # |lambda| below this is the consensus mode
MAX_STATE = 4000  # history length (steps) beyond which the sampled model is not built


@dataclass(frozen=True)
class Margin:
    """A stability margin (s, or a factor) and the Laplacian eigenvalue whose mode sets it."""

    value: float
    eigenvalue: complex


def nonzero_modes(eigenvalues: np.ndarray | None) -> np.ndarray:
    """The distinct nonzero eigenvalues up to conjugation (Im >= 0): one mode of each conjugate pair."""
    if eigenvalues is None:
        return np.zeros(0, dtype=complex)
    eig = np.asarray(eigenvalues, dtype=complex)
    eig = eig[np.abs(eig) > ZERO]
    eig = np.where(eig.imag < 0, eig.conj(), eig)
    # sorted and deduplicated as np.unique does, which for complex input imports numpy.ma (a tenth of
    # numpy's own import time, in `robotsim check`)
    modes = np.sort(np.round(eig, 12))
    return modes[np.concatenate(([True], modes[1:] != modes[:-1]))] if modes.size else modes


def continuous_delay_margin(eigenvalues: np.ndarray | None, gain: float) -> Margin | None:
    """tau* = min over nonzero lambda of (pi/2 - |arg lambda|) / (g |lambda|) (s), for x' = -g L x(t - tau)."""
    modes = nonzero_modes(eigenvalues)
    if modes.size == 0 or not gain > 0:
        return None
    values = (math.pi / 2 - np.abs(np.angle(modes))) / (gain * np.abs(modes))
    k = int(np.argmin(values))
    return Margin(float(max(values[k], 0.0)), complex(modes[k]))


def continuous_period_margin(eigenvalues: np.ndarray | None, gain: float) -> Margin | None:
    """T* = min over nonzero lambda of 2 Re(lambda) / (g |lambda|^2) (s), for x[k+1] = (I - T g L) x[k]."""
    modes = nonzero_modes(eigenvalues)
    if modes.size == 0 or not gain > 0:
        return None
    values = 2.0 * modes.real / (gain * np.abs(modes) ** 2)
    k = int(np.argmin(values))
    return Margin(float(max(values[k], 0.0)), complex(modes[k]))


def transition_matrix(a: complex, h: float, delta: float, d: int, p: int) -> np.ndarray:
    """The map of one controller period (p control steps) on the history (x[k], x[k-1], ..., x[k-d-p]).

    From the period's start k (a multiple of p): c = -a x[k-d] for the period, c_prev = -a x[k-p-d] the
    command held before, and x[k+i] = x[k] + (i h - delta) c + delta c_prev for i = 1..p.
    """
    m = d + p + 1
    out = np.zeros((m, m), dtype=complex)
    for j in range(p):  # new entries x[k+p-j], i = p - j steps into the period
        i = p - j
        out[j, 0] = 1.0
        out[j, d] += -a * (i * h - delta)
        out[j, d + p] += -a * delta
    for j in range(p, m):  # x[k+p-j] = old entry j - p
        out[j, j - p] = 1.0
    return out


def sampled_radius(a: complex, h: float, delta: float, d: int, p: int) -> float:
    """Growth factor per controller period of mode a = g lambda in the sampled, delayed model (< 1: stable)."""
    d, p = max(0, int(d)), max(1, int(p))
    if p == 1:
        coefficients = np.zeros(d + 3, dtype=complex)
        coefficients[0], coefficients[1] = 1.0, -1.0
        coefficients[-2] += a * (h - delta)
        coefficients[-1] += a * delta
        roots = np.roots(coefficients)
    else:
        roots = np.linalg.eigvals(transition_matrix(a, h, delta, d, p))
    return float(np.abs(roots).max())


def sampled_rate(eigenvalues: np.ndarray | None, gain: float, h: float, delta: float, d: int, p: int) \
        -> float | None:
    """Slope of ln(disagreement) (1/s) of the slowest mode of the sampled model: ln(radius) / (p h)."""
    modes = nonzero_modes(eigenvalues)
    if modes.size == 0 or d + p > MAX_STATE:
        return None
    p = max(1, int(p))
    radius = max(sampled_radius(gain * lam, h, delta, d, p) for lam in modes)
    return math.log(max(radius, 1e-300)) / (p * h)


def _stable(modes: np.ndarray, gain: float, h: float, delta: float, d: int, p: int) -> complex | None:
    """None when every mode decays; else the eigenvalue of the fastest-growing mode."""
    radii = [sampled_radius(gain * lam, h, delta, d, p) for lam in modes]
    k = int(np.argmax(radii))
    return None if radii[k] < 1.0 else complex(modes[k])


def _first_unstable(modes: np.ndarray, gain: float, h: float, delta: float, steps: int, vary: str,
                    fixed: int) -> tuple[int, complex] | None:
    """The smallest step count (of the delay or the period, `vary`) at which the model grows, by bisection
    from a bracket that grows from `steps`; None if none up to MAX_STATE."""

    def unstable(n: int) -> complex | None:
        return _stable(modes, gain, h, delta, n, fixed) if vary == "delay" else \
            _stable(modes, gain, h, delta, fixed, n)

    low = 0 if vary == "delay" else 1
    if unstable(low) is not None:
        return low, unstable(low)  # type: ignore[return-value]
    high = max(steps, low + 1)
    while unstable(high) is None:
        low, high = high, 2 * high
        if high > MAX_STATE:
            return None
    while high - low > 1:
        mid = (low + high) // 2
        if unstable(mid) is None:
            low = mid
        else:
            high = mid
    return high, unstable(high)  # type: ignore[return-value]


def sampled_delay_margin(eigenvalues: np.ndarray | None, gain: float, h: float, delta: float, p: int = 1) \
        -> Margin | None:
    """The sampled model's delay margin (s): delay steps d below value / h decay, d at or above it grow.

    With p = 1 the crossing of the unit circle is solved for a real d (`_crossing_delay`), so the value is not
    rounded to whole steps; with a period, the first unstable whole step count times h.
    """
    modes = nonzero_modes(eigenvalues)
    if modes.size == 0 or not gain > 0:
        return None
    guess = continuous_delay_margin(eigenvalues, gain)
    if p <= 1:
        found = [(_crossing_delay(gain * lam, h, delta), lam) for lam in modes]
        value, lam = min(found, key=lambda item: item[0])
        return None if not math.isfinite(value) else Margin(value * h, complex(lam))
    start = int(guess.value / h) if guess else 1
    first = _first_unstable(modes, gain, h, delta, max(1, start), "delay", p)
    return None if first is None else Margin(first[0] * h, first[1])


def sampled_period_margin(eigenvalues: np.ndarray | None, gain: float, h: float, delta: float, d: int = 0) \
        -> Margin | None:
    """The sampled model's period margin (s): periods of p control steps with p h below it decay.

    Without a delay the period's map is scalar, x[n+1] = x[n] - a (T - delta) x[n] - a delta x[n-1], and T is
    solved for as a real number (bisection on the largest root of z^2 - (1 - a (T - delta)) z + a delta);
    with a delay, the first unstable whole period times h.
    """
    modes = nonzero_modes(eigenvalues)
    if modes.size == 0 or not gain > 0:
        return None
    guess = continuous_period_margin(eigenvalues, gain)
    if d <= 0:
        found = [(_crossing_period(gain * lam, h, delta), lam) for lam in modes]
        value, lam = min(found, key=lambda item: item[0])
        return None if not math.isfinite(value) else Margin(value, complex(lam))
    start = max(1, int((guess.value if guess else h) / h))
    first = _first_unstable(modes, gain, h, delta, start, "period", d)
    if first is None:
        return None
    # unstable at every period, the control step's own included: the delay alone is beyond its margin
    return Margin(0.0 if first[0] <= 1 else first[0] * h, first[1])


def _crossing_delay(a: complex, h: float, delta: float) -> float:
    """The real d at which a root of z^(d+1) (z - 1) + a ((h - delta) z + delta) first reaches |z| = 1.

    On the circle z = e^(i theta): the moduli give 2 sin(|theta| / 2) = |a| |(h - delta) e^(i theta) + delta|
    (one theta in (0, pi]); the phases give (d + 1) theta = pi + arg a + arg((h - delta) z + delta) -
    arg(z - 1) mod 2 pi, for theta and -theta. 0 if the mode grows without delay, inf if it never crosses.
    """
    if sampled_radius(a, h, delta, 0, 1) >= 1.0:
        return 0.0

    def gap(theta: float) -> float:
        return 2 * math.sin(theta / 2) - abs(a) * abs((h - delta) * complex(math.cos(theta), math.sin(theta))
                                                     + delta)

    if gap(math.pi) < 0:
        return math.inf
    low, high = 0.0, math.pi  # gap rises from below 0 to above it: bisection (numpy only, no scipy import)
    for _ in range(100):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if gap(mid) < 0 else (low, mid)
    theta0 = 0.5 * (low + high)
    best = math.inf
    for theta in (theta0, -theta0):
        z = complex(math.cos(theta), math.sin(theta))
        phase = math.pi + np.angle(a) + np.angle((h - delta) * z + delta) - np.angle(z - 1)
        # (d + 1) theta = phase + 2 pi m: the smallest d >= 0 over the integers m
        total = (phase / theta) - 1.0
        step = 2 * math.pi / abs(theta)
        d = total - math.floor(total / step) * step  # total mod step, in [0, step)
        best = min(best, d)
    return best


def _crossing_period(a: complex, h: float, delta: float) -> float:
    """The real T at which a root of z^2 - (1 - a (T - delta)) z + a delta first reaches |z| = 1."""

    def radius(T: float) -> float:  # z^2 - b z + a delta = 0: roots (b +- sqrt(b^2 - 4 a delta)) / 2
        b = 1.0 - a * (T - delta)
        root = cmath.sqrt(b * b - 4.0 * a * delta)
        return max(abs(b + root), abs(b - root)) / 2.0

    low = max(h, delta)
    if radius(low) >= 1.0:
        return low
    high = 2 * low
    while radius(high) < 1.0:
        low, high = high, 2 * high
        if high > 1e6:
            return math.inf
    for _ in range(80):
        mid = 0.5 * (low + high)
        if radius(mid) < 1.0:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def delay_scale_margin(lap: np.ndarray, gain: float, delays: np.ndarray) -> Margin | None:
    """The largest kappa with every root of det(s I + g diag(e^(-s kappa tau_i)) L) = 0 but s = 0 stable.

    For phi = omega kappa, s = i omega is a root iff i omega is an eigenvalue mu of -g diag(e^(-i phi tau_i)) L:
    scan phi, find where an eigenvalue other than the consensus one crosses Re mu = 0 with Im mu > 0 (refined
    by bisection) and return the smallest kappa = phi / Im mu. Its `eigenvalue` is the crossing's i omega.
    """
    delays = np.asarray(delays, dtype=float)
    lap = np.asarray(lap, dtype=float)
    n = len(lap)
    if n < 2 or not gain > 0 or not np.any(delays > 0):
        return None
    omega_max = gain * float(np.abs(lap).sum(axis=1).max()) * 2  # Gershgorin: |mu| <= g max row sum of |L|

    def crossings(phi: float) -> np.ndarray:
        mu = np.linalg.eigvals(-gain * np.exp(-1j * phi * delays)[:, None] * lap)
        return mu[np.abs(mu) > 1e-7]

    def right(phi: float) -> int:  # eigenvalues with Im mu > 0 on the right of the imaginary axis
        mu = crossings(phi)
        return int(np.count_nonzero((mu.imag > 1e-9) & (mu.real > 0)))

    best: Margin | None = None
    tau_max = float(delays.max())
    phi_step = min(0.01, 0.02 / tau_max)
    phi, previous = phi_step, right(phi_step)
    while best is None or phi / omega_max < best.value:
        nxt = phi + phi_step
        current = right(nxt)
        if current != previous:  # an eigenvalue crossed the axis in (phi, nxt): locate it
            low, high = phi, nxt
            for _ in range(60):
                mid = 0.5 * (low + high)
                if right(mid) == previous:
                    low = mid
                else:
                    high = mid
            mu = crossings(high)
            mu = mu[mu.imag > 1e-9]
            # every eigenvalue on the axis here (equal delays cross together): the fastest gives the least kappa;
            # none on it: the count changed because a right-half-plane eigenvalue crossed the real axis, which
            # is no crossing of the imaginary axis
            near = np.abs(mu.real) <= 1e-6 * float(np.abs(mu).max()) + 1e-12 if len(mu) else np.zeros(0, bool)
            if near.any():
                omega = float(mu.imag[near].max())
                kappa = high / omega
                if best is None or kappa < best.value:
                    best = Margin(kappa, complex(0.0, omega))
        phi, previous = nxt, current
        if phi > 1e4 / tau_max:
            break
    return best


def delay_scale_margin_sampled(lap: np.ndarray, gain: float, delays: np.ndarray, extra: float) -> Margin | None:
    """The largest kappa with the delays kappa tau_i + extra stable (extra s on every robot: the sampled loop's
    latency and half a control step of hold), by secant steps on `delay_scale_margin`: kappa solves
    delay_scale_margin(kappa tau + extra) = 1."""
    delays = np.asarray(delays, dtype=float)
    first = delay_scale_margin(lap, gain, delays)
    if first is None or not extra > 0:
        return first

    def excess(kappa: float) -> tuple[float, Margin | None]:
        found = delay_scale_margin(lap, gain, kappa * delays + extra)
        return (math.inf if found is None else found.value - 1.0), found

    a, (fa, _) = first.value, excess(first.value)
    b = a * (1.0 + fa) if math.isfinite(fa) else a
    fb, found = excess(b)
    for _ in range(8):
        if not math.isfinite(fb) or abs(fb) < 1e-9 or fb == fa:
            break
        a, fa, b = b, fb, b - fb * (b - a) / (fb - fa)
        fb, found = excess(b)
    return None if found is None else Margin(b, found.eigenvalue)
