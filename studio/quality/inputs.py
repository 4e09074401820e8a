"""Network inputs (paper Sec. IV-A): what inference and training both feed the U-Net.

The input image I = (S_Gray, S_Depth, S_Std), (3, H, W) float32, each channel scaled to about
[-1, 1] (the model does no normalisation of its own):

- gray:  2 * gray - 1 (gray in [0, 1]); depth-only scenes get 0, i.e. a constant mid-gray 0.5.
  Training drops the gray channel to 0 for a fraction of samples so that the network learns to
  work without colour.
- depth: (z_ref - z) / ``DEPTH_SCALE_M``, clipped to +-``DEPTH_CLIP``; z the pre-processed (hole
  filled) depth in metres, z_ref the depth of the image's dominant plane (the bin floor or the
  ground around the bin; :func:`reference_plane_depth`). Nearer than the plane is positive. The
  plane removes the camera's distance *and tilt*: in an oblique view (the ARC totes) the depth
  of the floor itself changes by tens of cm across the image, which a median offset would
  leave in and the network would read as height. Where no plane holds enough pixels, z_ref is
  the median measured depth. The fixed scale keeps metric heights (10 cm = 1).
- S_Std: 2 * S_Std - 1.

This module needs numpy only: inference imports it without the training code
(:mod:`studio.quality.dataset` and the labels).
"""

from __future__ import annotations

import numpy as np

from ..errors import StudioError

__all__ = ["DEPTH_SCALE_M", "DEPTH_CLIP", "INPUT_VERSION", "reference_plane_depth", "network_input"]

#: Depth channel: metres per unit.
DEPTH_SCALE_M = 0.1
#: Depth channel: clip to +- this (units), i.e. +-30 cm around the reference plane.
DEPTH_CLIP = 3.0


#: Version of the input encoding; stored in checkpoints, which must match it.
INPUT_VERSION = 2


def reference_plane_depth(depth_m: np.ndarray, measured: np.ndarray, tol_m: float = 0.01,
                          iterations: int = 200, n_points: int = 4000,
                          min_fraction: float = 0.1, seed: int = 0) -> np.ndarray:
    """Depth (H, W) metres of the dominant plane: RANSAC on 1/z = a u + b v + c (a 3-D plane).

    A plane n . X = d seen through a pinhole camera has 1/z affine in the pixel (u, v), so the
    fit needs no intrinsics. Inliers are within ``tol_m`` in depth; the best of ``iterations``
    three-pixel hypotheses on ``n_points`` sampled measured pixels is refined by least squares.
    With fewer than ``min_fraction`` inliers the median measured depth is returned (flat).
    """
    h, w = depth_m.shape
    z = depth_m.astype(np.float64)
    valid = measured & np.isfinite(z) & (z > 0)
    if not valid.any():
        return np.full((h, w), float(np.median(z)), np.float32)
    z_med = float(np.median(z[valid]))
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(valid)
    pts = idx if idx.size <= n_points else rng.choice(idx, n_points, replace=False)
    v, u = np.divmod(pts, w)
    uu, vv = u / max(w, 1), v / max(h, 1)  # scaled to ~[0, 1]: well-conditioned systems
    A = np.stack([uu, vv, np.ones_like(uu)], 1)
    inv = 1.0 / z.ravel()[pts]
    zs = z.ravel()[pts]
    if pts.size < 3:
        return np.full((h, w), z_med, np.float32)
    pick = rng.integers(0, pts.size, (iterations, 3))
    M, y = A[pick], inv[pick]
    ok = np.abs(np.linalg.det(M)) > 1e-9
    best, best_count = None, 0
    if ok.any():
        coef = np.linalg.solve(M[ok], y[ok][..., None])[..., 0]  # (k, 3)
        counts = _inlier_counts(coef, A, zs, tol_m)
        k = int(np.argmax(counts))
        best_count = int(counts[k])
        best = np.abs(1.0 / np.clip(A @ coef[k], 1e-3, None) - zs) < tol_m
    if best is None or best_count < min_fraction * pts.size:
        return np.full((h, w), z_med, np.float32)
    coef, *_ = np.linalg.lstsq(A[best], inv[best], rcond=None)
    gu, gv = np.arange(w) / max(w, 1), np.arange(h) / max(h, 1)
    plane_inv = (coef[0] * gu)[None, :] + (coef[1] * gv)[:, None]  # as a meshgrid, no grid
    plane_inv += coef[2]
    np.clip(plane_inv, 1.0 / (10.0 * z_med), None, out=plane_inv)
    return np.divide(1.0, plane_inv, out=plane_inv).astype(np.float32)


def _inlier_counts(coef: np.ndarray, A: np.ndarray, z: np.ndarray, tol_m: float,
                   chunk: int = 32) -> np.ndarray:
    """Per plane hypothesis (rows of ``coef``, 1/z = A @ coef): sample points within ``tol_m``
    of it in depth (m); in blocks of ``chunk`` hypotheses that stay in the cache (3x faster
    than one (k, N) product, same figures)."""
    counts = np.empty(len(coef), np.int64)
    buf = np.empty((min(chunk, len(coef)), len(A)))
    for i in range(0, len(coef), chunk):
        p = buf[: len(coef[i:i + chunk])]
        np.matmul(coef[i:i + chunk], A.T, out=p)  # 1/z of each hypothesis at the sample points
        np.clip(p, 1e-3, None, out=p)
        np.divide(1.0, p, out=p)
        p -= z
        np.abs(p, out=p)
        counts[i:i + chunk] = (p < tol_m).sum(1)
    return counts


def network_input(gray: np.ndarray | None, depth_m: np.ndarray, measured: np.ndarray,
                  s_std: np.ndarray) -> np.ndarray:
    """I (3, H, W) float32 from gray (H, W) in [0, 1] or None, filled depth (m), measured mask, S_Std."""
    if depth_m.ndim != 2 or s_std.shape != depth_m.shape or measured.shape != depth_m.shape:
        raise StudioError("input maps must share one (H, W) shape", field="network_input",
                          expected=depth_m.shape, actual=(s_std.shape, measured.shape))
    if gray is not None and gray.shape != depth_m.shape:
        raise StudioError("gray image and depth differ in size", field="gray",
                          expected=depth_m.shape, actual=gray.shape)
    z = depth_m.astype(np.float32)
    z_ref = reference_plane_depth(z, measured)
    d = np.clip((z_ref - z) / DEPTH_SCALE_M, -DEPTH_CLIP, DEPTH_CLIP)
    g = np.zeros_like(z) if gray is None else 2.0 * gray.astype(np.float32) - 1.0
    s = 2.0 * s_std.astype(np.float32) - 1.0
    return np.stack([g, d, s]).astype(np.float32)
