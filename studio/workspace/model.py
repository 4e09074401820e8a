"""The workspace: the support plane, and a bin or a region of interest, in the camera frame.

Camera frame = OpenCV (x right, y down, z forward), metres. The support plane is ``n . p + d = 0``
with the unit normal ``n`` pointing towards the camera (``d > 0``); the height of a point above
it is ``n . p + d``. A box (a bin's inner volume or a region of interest) has its own frame
``T_camera_box`` (box -> camera): origin at the centre of its floor, z up (along the support
normal), x along its length. A bin is such a box whose four side faces are walls of a given
thickness; a region of interest has no walls. An image polygon (pixels) restricts the view
instead of, or as well as, a box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..errors import StudioError

__all__ = ["Plane", "Box", "Workspace", "WorkspaceParams", "support_height"]

#: Largest size of a bin or box side (m): anything larger is a unit mistake.
MAX_SIDE_M = 20.0


@dataclass(frozen=True)
class Plane:
    """A plane n . p + d = 0 in the camera frame; n a unit vector towards the camera (d > 0)."""

    normal: tuple[float, float, float]
    d: float

    def height(self, points_m: np.ndarray) -> np.ndarray:
        """Signed height of points (..., 3) above the plane (m; > 0 on the camera's side)."""
        return points_m @ np.asarray(self.normal, points_m.dtype if points_m.dtype.kind == "f"
                                     else np.float64) + self.d

    @staticmethod
    def make(normal: np.ndarray, d: float) -> "Plane":
        """A plane from any normal and offset: normalised and turned towards the camera."""
        n = np.asarray(normal, np.float64)
        s = float(np.linalg.norm(n))
        if not (math.isfinite(s) and s > 1e-9 and math.isfinite(d)):
            raise StudioError("plane normal must be a finite non-zero vector", field="normal",
                              actual=[float(x) for x in n])
        n, d = n / s, float(d) / s
        if d < 0:
            n, d = -n, -d
        return Plane((float(n[0]), float(n[1]), float(n[2])), d)


@dataclass(frozen=True)
class Box:
    """An oriented box standing on its floor: pose (box -> camera) and inner size (m)."""

    T_camera_box: np.ndarray = field(repr=False)
    """4x4 rigid transform; box frame: origin at the floor centre, z up, x along the length."""
    size_m: tuple[float, float, float]
    """Inner length (x), width (y) and height (z) in metres."""
    wall_thickness_m: float = 0.0
    """Thickness of the four side walls (m); 0 = a region of interest without walls."""

    @property
    def is_bin(self) -> bool:
        """True if the box has walls (a bin), False for a region of interest."""
        return self.wall_thickness_m > 0

    def to_box(self, points_m: np.ndarray) -> np.ndarray:
        """Points (..., 3) in the camera frame expressed in the box frame (m)."""
        T = np.linalg.inv(self.T_camera_box)
        return points_m @ T[:3, :3].T.astype(points_m.dtype) + T[:3, 3].astype(points_m.dtype)

    def contains(self, points_m: np.ndarray, margin_m: float = 0.0,
                 open_top: bool = True) -> np.ndarray:
        """Points (..., 3, camera frame) inside the box shrunk by ``margin_m`` at the sides; with
        ``open_top`` anything above the box counts as inside (objects stick out of bins)."""
        q = self.to_box(points_m)
        hx, hy = 0.5 * self.size_m[0] - margin_m, 0.5 * self.size_m[1] - margin_m
        inside = (np.abs(q[..., 0]) <= hx) & (np.abs(q[..., 1]) <= hy) & (q[..., 2] >= -margin_m)
        return inside if open_top else inside & (q[..., 2] <= self.size_m[2])

    def walls(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The four walls as boxes (T_camera_wall 4x4, half extents (3,) m), centred frames."""
        if not self.is_bin:
            return []
        L, W, H = self.size_m
        t = self.wall_thickness_m
        out = []
        for cx, cy, hx, hy in ((0.5 * (L + t), 0.0, 0.5 * t, 0.5 * W + t),
                               (-0.5 * (L + t), 0.0, 0.5 * t, 0.5 * W + t),
                               (0.0, 0.5 * (W + t), 0.5 * L, 0.5 * t),
                               (0.0, -0.5 * (W + t), 0.5 * L, 0.5 * t)):
            T = np.eye(4)
            T[:3, 3] = (cx, cy, 0.5 * H)
            out.append((self.T_camera_box @ T, np.array([hx, hy, 0.5 * H])))
        return out


def support_height(plane: Plane, points_m: np.ndarray, normals: np.ndarray, valid: np.ndarray,
                   band_m: float = 0.03, max_samples: int = 20000) -> np.ndarray:
    """Height (m) of points (H, W, 3) above the support surface: the plane refined by a smooth
    quadratic correction fitted to the visible support (points within ``band_m`` of the plane
    whose normal agrees within 20 degrees), so that a warped floor or a depth bias of the
    sensor does not read as objects. Without enough support points: the plane's height."""
    h = plane.height(points_m).astype(np.float64)
    n = np.asarray(plane.normal, np.float64)
    near = valid & (np.abs(h) < band_m) & (np.abs(normals @ n.astype(normals.dtype)) > 0.94)
    idx = np.flatnonzero(near.ravel())
    if len(idx) < 500:
        return h
    if len(idx) > max_samples:
        idx = idx[:: len(idx) // max_samples + 1]
    e1 = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    flat = points_m.reshape(-1, 3).astype(np.float64)

    def design(p: np.ndarray) -> np.ndarray:
        a, b = p @ e1, p @ e2
        return np.stack([np.ones_like(a), a, b, a * a, a * b, b * b], 1)

    A, y = design(flat[idx]), h.ravel()[idx]
    keep = np.ones(len(y), bool)
    coef = np.zeros(6)
    for _ in range(3):  # robust refit: drop points far from the surface (objects on it)
        coef = np.linalg.lstsq(A[keep], y[keep], rcond=None)[0]
        r = y - A @ coef
        sigma = 1.4826 * float(np.median(np.abs(r[keep]))) + 1e-4
        keep = np.abs(r) < 2.5 * sigma
        if keep.sum() < 100:
            return h
    corr = design(flat) @ coef
    return h - np.clip(corr, -band_m, band_m).reshape(h.shape)


@dataclass(frozen=True)
class WorkspaceParams:
    """How the workspace restricts Q (metres)."""

    support_margin_m: float = 0.006
    """Points less than this above the support plane are on the support surface (Q = 0)."""
    wall_margin_m: float = 0.01
    """Points less than this inside a bin's walls count as the wall (Q = 0)."""

    def validate(self) -> None:
        """Raise StudioError on out-of-range values."""
        for name in ("support_margin_m", "wall_margin_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 0.2):
                raise StudioError("out of range", field=name, expected="0..0.2 m", actual=v)


@dataclass(frozen=True)
class Workspace:
    """Where objects can be: above the support plane, inside the bin / box and the polygon."""

    plane: Plane | None = None
    box: Box | None = None
    polygon_px: tuple[tuple[float, float], ...] | None = None
    """Image polygon (u, v) in pixels of the scene's captured resolution."""
    source: str = "none"
    """Where it came from: a file path, "auto" (estimated) or "none"."""
    notes: tuple[str, ...] = ()
    """What the estimate decided, for the user (e.g. which plane is the support)."""

    @property
    def empty(self) -> bool:
        """True if nothing restricts the scene."""
        return self.plane is None and self.box is None and self.polygon_px is None

    def with_source(self, source: str) -> "Workspace":
        """A copy with another ``source``."""
        return replace(self, source=source)

    def mask(self, points_m: np.ndarray, normals: np.ndarray, valid: np.ndarray,
             params: WorkspaceParams = WorkspaceParams(), scale_uv: float = 1.0) -> np.ndarray:
        """Pixels (H, W) bool whose points lie in the workspace and not on the support surface.

        ``points_m`` is the ordered cloud (H, W, 3, camera frame) and ``normals`` its unit
        normals; invalid pixels are False; the support surface is the plane refined by
        :func:`support_height`;
        ``scale_uv`` maps the polygon's captured pixels to this image (working / captured).
        """
        keep = valid.copy()
        if self.plane is not None:
            keep &= support_height(self.plane, points_m, normals, valid) > params.support_margin_m
        if self.box is not None:
            margin = params.wall_margin_m if self.box.is_bin else 0.0
            keep &= self.box.contains(points_m, margin)
        if self.polygon_px is not None:
            poly = np.round(np.asarray(self.polygon_px, np.float64) * scale_uv).astype(np.int32)
            m = np.zeros(valid.shape, np.uint8)
            cv2.fillPoly(m, [poly], 1)
            keep &= m.astype(bool)
        return keep
