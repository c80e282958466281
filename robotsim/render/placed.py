"""A Scene checked and converted to pixels once per frame: what every layer draws from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import Scene
from .style import PIXEL_LIMIT
from .viewport import Viewport

__all__ = ["Placed", "place"]


@dataclass
class Placed:
    """The robots of one frame in pixels (rows of robots with finite state only) and the scene's marks.

    `centres` (N, 2) px, clamped to +-PIXEL_LIMIT; `radii` drawn radius px (at least the viewport's
    min_robot_px); `true_radii` px; `visible` rows within reach of the surface; `edges` (E, 2) rows or None;
    `fov` (N,) rad and `cone_radii` (N,) px the cameras to draw, or None; `occluded` (K, 2) rows or None.
    """

    scene: Scene
    time: float
    centres: np.ndarray
    radii: np.ndarray
    true_radii: np.ndarray
    headings: np.ndarray
    ids: np.ndarray
    leader_mask: np.ndarray | None
    edges: np.ndarray | None
    selected: int | None
    points: np.ndarray | None
    visible: np.ndarray
    fov: np.ndarray | None = None
    cone_radii: np.ndarray | None = None
    occluded: np.ndarray | None = None

    @property
    def count(self) -> int:
        """Robots with finite state on this frame."""
        return len(self.ids)


def _rows(name: str, value: np.ndarray, n: int) -> np.ndarray:
    if value.shape != (n,):
        raise ValueError(f"{name} must be (N,) = ({n},), got shape {value.shape}")
    return value


def _edges(edges: np.ndarray | None, n: int, name: str = "edges") -> np.ndarray | None:
    """(E, 2) integer rows of poses, or None when there are none; bad shapes and indices raise."""
    if edges is None:
        return None
    edges = np.asarray(edges)
    if edges.size == 0:
        return None
    if edges.ndim != 2 or edges.shape[1] != 2:
        raise ValueError(f"{name} must be (E, 2) [sender, receiver], got shape {edges.shape}")
    edges = edges.astype(np.intp, copy=False)
    if edges.min() < 0 or edges.max() >= n:
        raise ValueError(f"{name} must index rows of poses (0..{n - 1}), got range {edges.min()}..{edges.max()}")
    return edges


def place(scene: Scene, view: Viewport, *, graph: bool, cones: bool = True, occluded: bool = True) -> Placed:
    """Check `scene` and convert it to pixels; robots with non-finite state are left out (a diverging
    simulation must not hang or crash the drawing). `graph` False drops the edges, `cones` False the cameras,
    `occluded` False the blocked lines of sight."""
    poses = np.asarray(scene.poses, dtype=float)
    if poses.size == 0:
        poses = poses.reshape(0, 3)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must be (N, 3) x, y, heading, got shape {poses.shape}")
    n = poses.shape[0]
    radii = np.broadcast_to(np.asarray(scene.radii, dtype=float), (n,))
    ids = np.arange(n) if scene.ids is None else _rows("ids", np.asarray(scene.ids, dtype=np.int64).reshape(-1), n)
    leader_mask = None if scene.leader_mask is None else _rows(
        "leader_mask", np.asarray(scene.leader_mask, dtype=bool).reshape(-1), n)
    edges = _edges(scene.edges, n) if graph else None
    selected = scene.selected
    selected = None if selected is None or not 0 <= int(selected) < n else int(selected)
    points = None if scene.points is None else np.asarray(scene.points, dtype=float).reshape(-1, 2)
    fov = reach_m = None
    if cones and scene.fov is not None:
        fov = _rows("fov", np.broadcast_to(np.asarray(scene.fov, dtype=float), (n,)), n)
        reach_m = np.broadcast_to(np.asarray(np.inf if scene.camera_range is None else scene.camera_range,
                                             dtype=float), (n,))
    blocked = _edges(scene.occluded, n, "occluded") if occluded else None

    finite = np.isfinite(poses).all(axis=1) & np.isfinite(radii)
    if not finite.all():
        keep = np.cumsum(finite) - 1  # old row -> new row
        if edges is not None:
            edges = keep[edges[finite[edges].all(axis=1)]]
        if blocked is not None:
            blocked = keep[blocked[finite[blocked].all(axis=1)]]
        if fov is not None and reach_m is not None:
            fov, reach_m = fov[finite], reach_m[finite]
        selected = int(keep[selected]) if selected is not None and finite[selected] else None
        poses, radii, ids = poses[finite], radii[finite], ids[finite]
        leader_mask = None if leader_mask is None else leader_mask[finite]
        if points is not None and len(points) == len(finite):
            points = points[finite]

    raw = view.world_to_pixel(poses[:, :2])
    true_px = radii * view.scale
    rpx = np.maximum(true_px, view.min_robot_px)
    reach = rpx + 8.0  # rings around the disc
    visible = ((raw[:, 0] + reach > 0) & (raw[:, 0] - reach < view.width)
               & (raw[:, 1] + reach > 0) & (raw[:, 1] - reach < view.height))
    cone_radii = None
    if fov is not None and reach_m is not None:
        # a camera without a range reaches across the arena; none is drawn past the surface's diagonal
        diagonal = float(np.hypot(view.width, view.height))
        cone_radii = np.minimum(np.where(np.isfinite(reach_m), reach_m * view.scale, diagonal), diagonal)
    return Placed(scene=scene, time=float(scene.time), centres=np.clip(raw, -PIXEL_LIMIT, PIXEL_LIMIT),
                  radii=np.minimum(rpx, PIXEL_LIMIT), true_radii=true_px, headings=poses[:, 2], ids=ids,
                  leader_mask=leader_mask, edges=edges, selected=selected, points=points, visible=visible,
                  fov=fov, cone_radii=cone_radii, occluded=blocked)
