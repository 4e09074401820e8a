"""The geometry and hole filling as they were before vectorisation (per-pixel (H, W, 3) NumPy),
kept verbatim as the reference that the fast versions in studio/ are tested against."""

from __future__ import annotations

import cv2
import numpy as np

from studio.scene_io import Intrinsics


def depth_to_points(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project depth (H, W) metres to points K^-1 (z [u, v, 1]) of shape (H, W, 3)."""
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


def normal_std(normals: np.ndarray, window_px: int, saturation: float) -> np.ndarray:
    """S_Std: std of unit normals over a square window, normalised to [0, 1] by ``saturation``."""
    k = max(1, int(window_px))
    mean = cv2.blur(normals.astype(np.float32), (k, k), borderType=cv2.BORDER_REFLECT)
    spread = np.sqrt(np.clip(1.0 - np.sum(mean * mean, axis=-1), 0.0, 1.0)).astype(np.float32)
    return np.minimum(spread / np.float32(saturation), 1.0).astype(np.float32)


def fill_holes(depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill invalid pixels by pull-push interpolation over an image pyramid (metres, float32)."""
    w0 = valid.astype(np.float32)
    d0 = np.where(valid, depth_m, 0).astype(np.float32)
    sums, weights = [d0], [w0]
    while min(sums[-1].shape) > 1 and (weights[-1] <= 0).any():
        h, w = sums[-1].shape
        size = (max(1, (w + 1) // 2), max(1, (h + 1) // 2))
        sums.append(cv2.resize(sums[-1], size, interpolation=cv2.INTER_AREA))
        weights.append(cv2.resize(weights[-1], size, interpolation=cv2.INTER_AREA))
    value = np.where(weights[-1] > 0, sums[-1] / np.maximum(weights[-1], 1e-12), 0).astype(np.float32)
    if not (weights[-1] > 0).all():
        value[weights[-1] <= 0] = float(d0[valid].mean())
    for s, w in zip(reversed(sums[:-1]), reversed(weights[:-1])):
        up = cv2.resize(value, (s.shape[1], s.shape[0]), interpolation=cv2.INTER_LINEAR)
        value = np.where(w > 0, s / np.maximum(w, 1e-12), up).astype(np.float32)
    return np.where(valid, depth_m, value).astype(np.float32)
