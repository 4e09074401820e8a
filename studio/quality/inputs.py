"""Network inputs (paper Sec. IV-A): what inference and training both feed the U-Net.

The input image I = (S_Gray, S_Depth, S_Std), (3, H, W) float32, each channel scaled to about
[-1, 1] (the model does no normalisation of its own):

- gray:  2 * gray - 1 (gray in [0, 1]); depth-only scenes get 0, i.e. a constant mid-gray 0.5.
  Training drops the gray channel to 0 for a fraction of samples so that the network learns to
  work without colour.
- depth: (z_ref - z) / ``DEPTH_SCALE_M``, clipped to +-``DEPTH_CLIP``; z the pre-processed (hole
  filled) depth in metres, z_ref the depth of a reference plane along each pixel's ray. Nearer
  than the plane is positive. The plane removes the camera's distance *and tilt*: in an oblique
  view (the ARC totes) the depth of the floor itself changes by tens of cm across the image,
  which a median offset would leave in and the network would read as height. The fixed scale
  keeps metric heights (10 cm = 1). Which plane (``INPUT_VERSION``, recorded in checkpoints):

  - version 2: the image's dominant plane (:func:`reference_plane_depth`; where no plane holds
    enough pixels, the median measured depth). It fails where the largest plane is not the
    support: a packed layer of boxes becomes the floor (every box at height 0), and a tabletop
    seen with more of the room's floor than of the table puts every object 70 cm up, clipped;
  - version 3: the support plane (:func:`plane_depth`) of the scene's workspace (its
    workspace.json or the automatic estimate), else the dominant plane of the empty-bin image,
    else, as in version 2, the scene's dominant plane. Training uses the automatic estimate,
    as a scene without an empty-bin image or workspace file gets at inference.
- S_Std: 2 * S_Std - 1.

This module needs numpy only: inference imports it without the training code
(:mod:`studio.quality.dataset` and the labels).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import StudioError

if TYPE_CHECKING:  # annotations only: this module stays numpy-only at run time
    from ..scene_io import Intrinsics
    from ..workspace.model import Plane

__all__ = ["DEPTH_SCALE_M", "DEPTH_CLIP", "INPUT_VERSION", "INPUT_VERSIONS",
           "reference_plane_depth", "plane_depth", "support_reference_depth", "network_input",
           "pad32_channels_last"]

#: Depth channel: metres per unit.
DEPTH_SCALE_M = 0.1
#: Depth channel: clip to +- this (units), i.e. +-30 cm around the reference plane.
DEPTH_CLIP = 3.0


#: Version of the input encoding that training writes; stored in checkpoints.
INPUT_VERSION = 3
#: Encodings inference can still build (a checkpoint records the one it was trained on).
INPUT_VERSIONS = (2, 3)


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


def plane_depth(normal: tuple[float, float, float], d: float, fx: float, fy: float, cx: float,
                cy: float, shape_hw: tuple[int, int]) -> np.ndarray:
    """Depth (H, W) float32 metres at which each pixel's ray meets the plane n . X + d = 0
    (camera frame, n towards the camera); +inf where the ray runs parallel to it or away."""
    h, w = shape_hw
    nx, ny, nz = (float(c) for c in normal)
    u = (np.arange(w, dtype=np.float32) - cx) / fx
    v = (np.arange(h, dtype=np.float32) - cy) / fy
    # n . r for r = (u, v, 1), in float32 as (nx u + ny v) + nz, written into the output
    denom = np.add((nx * u)[None, :], (ny * v)[:, None])
    denom += np.float32(nz)
    ahead = denom < -1e-4
    z = np.full((h, w), np.inf, np.float32)
    np.divide(np.float32(-float(d)), denom, out=z, where=ahead)
    return z


def support_reference_depth(plane: "Plane | None", intrinsics: "Intrinsics",
                            shape_hw: tuple[int, int],
                            background_depth_m: np.ndarray | None = None) -> np.ndarray | None:
    """Version 3's reference (H, W; m): the support plane's depth along each ray, else the
    dominant plane of the empty-bin depth (m, 0 = unmeasured), else None (the scene's own
    dominant plane, as in version 2)."""
    if plane is not None:
        k = intrinsics
        return plane_depth(plane.normal, plane.d, k.fx, k.fy, k.cx, k.cy, shape_hw)
    if background_depth_m is not None and background_depth_m.shape == tuple(shape_hw):
        bg = background_depth_m.astype(np.float32)
        return reference_plane_depth(bg, np.isfinite(bg) & (bg > 0))
    return None


def network_input(gray: np.ndarray | None, depth_m: np.ndarray, measured: np.ndarray,
                  s_std: np.ndarray, reference_depth_m: np.ndarray | None = None) -> np.ndarray:
    """I (3, H, W) float32 from gray (H, W) in [0, 1] or None, filled depth (m), measured mask,
    S_Std and the reference plane's depth (H, W; m; None: the dominant plane, version 2)."""
    if depth_m.ndim != 2 or s_std.shape != depth_m.shape or measured.shape != depth_m.shape:
        raise StudioError("input maps must share one (H, W) shape", field="network_input",
                          expected=depth_m.shape, actual=(s_std.shape, measured.shape))
    if gray is not None and gray.shape != depth_m.shape:
        raise StudioError("gray image and depth differ in size", field="gray",
                          expected=depth_m.shape, actual=gray.shape)
    if reference_depth_m is not None and reference_depth_m.shape != depth_m.shape:
        raise StudioError("reference plane depth and depth differ in size", field="reference",
                          expected=depth_m.shape, actual=reference_depth_m.shape)
    z = np.asarray(depth_m, np.float32)
    z_ref = reference_plane_depth(z, measured) if reference_depth_m is None else reference_depth_m
    out = np.empty((3,) + z.shape, np.float32)
    g, d, s = out  # written in place: the same float32 operations, no temporaries
    if z_ref.dtype == np.float32:
        np.subtract(z_ref, z, out=d)
        np.divide(d, DEPTH_SCALE_M, out=d)
        np.clip(d, -DEPTH_CLIP, DEPTH_CLIP, out=d)
    else:  # a float64 reference: computed in float64 and rounded, as always
        d[...] = np.clip((z_ref - z) / DEPTH_SCALE_M, -DEPTH_CLIP, DEPTH_CLIP)
    if gray is None:
        g.fill(0.0)
    else:
        _twice_minus_one(gray, g)
    _twice_minus_one(s_std, s)
    return out


def _twice_minus_one(a: np.ndarray, out: np.ndarray) -> None:
    """``out = 2 * float32(a) - 1`` (float32, two in-place passes)."""
    np.multiply(np.asarray(a, np.float32), 2.0, out=out)
    np.subtract(out, 1.0, out=out)


def pad32_channels_last(image: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """An image (C, H, W) as one (H', W', C) float32 array (channels last, the layout the
    network reads), padded on the bottom and right by replicating the last row and column to
    multiples of 32 (as torch's ``F.pad(mode="replicate")``), and (H, W)."""
    c, h, w = image.shape
    hwc = image.transpose(1, 2, 0)
    ph, pw = (-h) % 32, (-w) % 32
    if not (ph or pw):
        return np.ascontiguousarray(hwc, np.float32), (h, w)
    out = np.empty((h + ph, w + pw, c), np.float32)
    out[:h, :w] = hwc
    out[:h, w:] = out[:h, w - 1:w]
    out[h:] = out[h - 1:h]
    return out, (h, w)
