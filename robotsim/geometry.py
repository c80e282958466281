"""Angles and frames: wrapping, rotations, world <-> body frame transforms (SI units, radians)."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_angle", "dot2", "unit_complex", "as_complex", "rotate", "rotate_unit", "to_body_frame",
           "to_world_frame", "hex_packing_radius"]


_TWO_PI = 2 * np.pi


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to (-pi, pi].

    Subtracting the nearest multiple of 2 pi is a few times cheaper than np.mod on the per-edge arrays of
    the hot loop; the two fix-ups put the ends (exactly -pi, rounding at the half way) where (-pi, pi] says.
    """
    a = np.asarray(angle, dtype=float)
    wrapped = a - _TWO_PI * np.rint(a * (1.0 / _TWO_PI))
    if wrapped.ndim == 0:
        w = float(wrapped)
        return w + _TWO_PI if w <= -np.pi else (w - _TWO_PI if w > np.pi else w)
    wrapped[wrapped <= -np.pi] += _TWO_PI
    wrapped[wrapped > np.pi] -= _TWO_PI
    return wrapped


def dot2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of 2-vectors: a (..., 2) . b (..., 2), broadcast over the leading axes.

    (Twice as fast as einsum("ij,ij->i") on the (E, 2) arrays of the hot loop: einsum's set-up dominates
    an inner axis of two.)
    """
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def unit_complex(angles: np.ndarray) -> np.ndarray:
    """(N,) complex exp(1j angle), from one cosine and one sine per angle (a compass reading)."""
    unit = np.empty(len(angles), dtype=np.complex128)
    unit.real = np.cos(angles)
    unit.imag = np.sin(angles)
    return unit


def as_complex(vectors: np.ndarray) -> np.ndarray:
    """(K, 2) float vectors as (K,) complex x + iy (a view when they are contiguous float64, else a copy)."""
    return np.ascontiguousarray(vectors, dtype=np.float64).reshape(-1, 2).view(np.complex128)[:, 0]


def rotate(vectors: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rotate (K, 2) vectors counter-clockwise by `angle` (scalar or (K,))."""
    c, s = np.cos(angle), np.sin(angle)
    x, y = vectors[..., 0], vectors[..., 1]
    rx = c * x - s * y
    out = np.empty(np.shape(rx) + (2,))  # (np.broadcast_shapes costs more than the rotation here)
    out[..., 0] = rx
    out[..., 1] = s * x + c * y
    return out


def rotate_unit(vectors: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """Rotate (K, 2) vectors by unit complex numbers exp(1j angle) (K,): one complex product per vector."""
    return (as_complex(vectors) * unit).view(np.float64).reshape(-1, 2)


def to_body_frame(vectors: np.ndarray, heading: np.ndarray | float) -> np.ndarray:
    """Express world-frame vectors in a body frame whose x axis points along `heading`."""
    return rotate(vectors, -np.asarray(heading))


def to_world_frame(vectors: np.ndarray, heading: np.ndarray | float) -> np.ndarray:
    """Express body-frame vectors in the world frame."""
    return rotate(vectors, heading)


_HEX_CACHE: dict[int, float] = {}


def hex_packing_radius(count: int, radius: float) -> float:
    """Radius of the circle around N discs of `radius` packed on a hexagonal lattice (m).

    The N lattice sites nearest a site (spacing 2 r) are taken, re-centred on their centroid, and the
    enclosing radius is the farthest centre plus r: 1 disc -> r, 2 -> 2 r, 7 -> 3 r.
    """
    if count <= 0:
        return 0.0
    if count not in _HEX_CACHE:
        k = int(np.ceil(np.sqrt(count))) + 2
        i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
        sites = np.stack((i + 0.5 * j, j * np.sqrt(3) / 2), axis=-1).reshape(-1, 2) * 2.0
        order = np.lexsort((sites[:, 1], sites[:, 0], np.round(np.hypot(sites[:, 0], sites[:, 1]), 9)))
        chosen = sites[order[:count]]
        centred = chosen - chosen.mean(axis=0)
        _HEX_CACHE[count] = float(np.hypot(centred[:, 0], centred[:, 1]).max()) + 1.0
    return _HEX_CACHE[count] * radius
