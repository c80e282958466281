"""Angles and frames: wrapping, rotations, world <-> body frame transforms (SI units, radians)."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_angle", "rotate", "to_body_frame", "to_world_frame", "hex_packing_radius"]


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def rotate(vectors: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rotate (K, 2) vectors counter-clockwise by `angle` (scalar or (K,))."""
    c, s = np.cos(angle), np.sin(angle)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack((c * x - s * y, s * x + c * y), axis=-1)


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
