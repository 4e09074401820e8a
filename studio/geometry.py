"""Geometry (paper Sec. IV-A): ordered point cloud, surface normals and their local spread S_Std.

Frame: OpenCV camera frame (x right, y down, z forward), metres. Normals are unit vectors
oriented towards the camera (n . p < 0). Images are (H, W[, 3]) float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import StudioError
from .params.stages import GeometryParams
from .scene_io import Intrinsics

__all__ = [
    "GeometryParams",
    "Geometry",
    "px_per_mm_at",
    "depth_to_points",
    "estimate_normals",
    "normal_spread",
    "normal_std",
    "compute_geometry",
]

#: Plausible image scales at the working depth (pixels per mm), as accepted by the matching.
SCALE_RANGE_PX_PER_MM = (0.01, 100.0)


@dataclass(frozen=True)
class Geometry:
    """Per-pixel geometry of a scene. Shapes (H, W, 3) or (H, W)."""

    points_m: np.ndarray
    """Ordered point cloud in the camera frame (metres)."""
    normals: np.ndarray
    """Unit surface normals towards the camera."""
    s_std: np.ndarray
    """Normalised spread of normals S_Std in [0, 1] (0 = planar)."""
    px_per_mm: float
    """Image scale at the working depth (pixels per millimetre)."""


def px_per_mm_at(intrinsics: Intrinsics, depth_m: float) -> float:
    """Pixels per millimetre of a fronto-parallel surface at ``depth_m`` metres: f / z."""
    if not np.isfinite(depth_m) or depth_m <= 0:
        raise StudioError("working depth must be positive", field="depth_m", actual=depth_m)
    return 0.5 * (intrinsics.fx + intrinsics.fy) / (depth_m * 1000.0)


def depth_to_points(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project depth (H, W) metres to points K^-1 (z [u, v, 1]) of shape (H, W, 3)."""
    if depth_m.ndim != 2:
        raise StudioError("depth must be (H, W)", actual=f"shape {depth_m.shape}")
    h, w = depth_m.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(intrinsics.cx)) / np.float32(intrinsics.fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(intrinsics.cy)) / np.float32(intrinsics.fy)
    z = depth_m.astype(np.float32)
    return np.stack([z * u[None, :], z * v[:, None], z], axis=-1)


def _shift_diff(a: np.ndarray, step: int, axis: int) -> np.ndarray:
    """Central difference a[i + step] - a[i - step] along ``axis`` with edge replication."""
    pad = [(0, 0)] * a.ndim
    pad[axis] = (step, step)
    p = np.pad(a, pad, mode="edge")
    n = a.shape[axis]
    hi = np.take(p, np.arange(2 * step, 2 * step + n), axis=axis)
    lo = np.take(p, np.arange(0, n), axis=axis)
    return hi - lo


def estimate_normals(
    depth_m: np.ndarray, intrinsics: Intrinsics, *, smooth_px: float, step_px: int
) -> np.ndarray:
    """Unit normals (H, W, 3) from the cross product of image-space tangents, towards the camera."""
    d = depth_m.astype(np.float32)
    if smooth_px > 0:
        d = cv2.GaussianBlur(d, (0, 0), sigmaX=float(smooth_px), borderType=cv2.BORDER_REPLICATE)
    pts = depth_to_points(d, intrinsics)
    step = max(1, int(step_px))
    du = _shift_diff(pts, step, axis=1)
    dv = _shift_diff(pts, step, axis=0)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok = norm[..., 0] > 1e-12
    n = np.where(ok[..., None], n / np.maximum(norm, 1e-12), np.array([0, 0, -1], np.float32))
    flip = np.sum(n * pts, axis=-1) > 0
    n[flip] *= -1
    return n.astype(np.float32)


def normal_spread(normals: np.ndarray, window_px: int) -> np.ndarray:
    """Std of unit normals over a square window: sqrt(max(0, 1 - |mean n|^2)), in [0, 1]."""
    k = max(1, int(window_px))
    mean = cv2.blur(normals.astype(np.float32), (k, k), borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.clip(1.0 - np.sum(mean * mean, axis=-1), 0.0, 1.0)).astype(np.float32)


def normal_std(normals: np.ndarray, window_px: int, saturation: float) -> np.ndarray:
    """S_Std: the spread of normals normalised to [0, 1] by ``saturation``."""
    if not 0 < saturation <= 1:
        raise StudioError("must be in (0, 1]", field="std_saturation", actual=saturation)
    return np.minimum(normal_spread(normals, window_px) / np.float32(saturation), 1.0).astype(np.float32)


def compute_geometry(
    depth_m: np.ndarray,
    intrinsics: Intrinsics,
    working_depth_m: float,
    params: GeometryParams = GeometryParams(),
) -> Geometry:
    """Point cloud, normals and S_Std of a filled depth image, at mm scales set by the depth."""
    params.validate()
    scale = px_per_mm_at(intrinsics, working_depth_m)
    lo, hi = SCALE_RANGE_PX_PER_MM
    if not lo <= scale <= hi:  # filter sizes follow the scale: refuse before allocating them
        raise StudioError("image scale fx / working depth out of range: check the focal length "
                          "and the depth units", field="px_per_mm",
                          expected=f"{lo:g}..{hi:g} px/mm",
                          actual=f"{scale:.4g} px/mm (fx {intrinsics.fx:g} px at "
                                 f"{working_depth_m:.4g} m)")
    normals = estimate_normals(
        depth_m,
        intrinsics,
        smooth_px=params.smooth_mm * scale,
        step_px=max(1, round(params.normal_step_mm * scale)),
    )
    window = max(3, round(params.std_window_mm * scale) | 1)
    return Geometry(
        points_m=depth_to_points(depth_m, intrinsics),
        normals=normals,
        s_std=normal_std(normals, window, params.std_saturation),
        px_per_mm=scale,
    )
