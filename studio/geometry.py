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
    "normal_planes",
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


def _near_planes(p: np.ndarray, normals: np.ndarray, d: np.ndarray, tol_m: float) -> np.ndarray:
    """(N, K) bool: point of ``p`` (N, 3) within ``tol_m`` of plane k (normals (K, 3), offsets
    (K,)), by element-wise products (no BLAS: the same result on any number of threads)."""
    dist = p[:, 0:1] * normals[:, 0] + p[:, 1:2] * normals[:, 1] + p[:, 2:3] * normals[:, 2] + d
    return np.abs(dist) < tol_m


def _plane_inliers(p: np.ndarray, n: np.ndarray, d: float, tol_m: float) -> np.ndarray:
    """Indices of the points of ``p`` (N, 3) within ``tol_m`` of the plane n . p + d = 0."""
    return np.flatnonzero(_near_planes(p, n[None], np.array([d]), tol_m)[:, 0])


def ransac_plane(points_m: np.ndarray, tol_m: float, iterations: int, rng: np.random.Generator,
                 score_points: int = 4096) -> tuple[np.ndarray, float, np.ndarray] | None:
    """The plane n . p + d = 0 holding the most points of an (N, 3) cloud (m) within ``tol_m``.

    RANSAC over ``iterations`` random point triples, each scored on the same random subset
    of at most ``score_points`` points, then a least-squares refit on the best triple's inliers
    among all points (kept when it holds at least as many). Returns (unit n, d >= 0, inlier
    indices), or None when no triple spans a plane. The result depends only on the points and
    the generator's state, not on the machine's thread count.
    """
    p = np.asarray(points_m, np.float64)
    if len(p) < 3:
        return None
    tri = p[rng.integers(0, len(p), size=(iterations, 3))]
    probe = p if len(p) <= score_points else p[rng.choice(len(p), score_points, replace=False)]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.sqrt((nrm * nrm).sum(1))
    ok = length > 1e-12
    if not ok.any():
        return None
    nrm = nrm[ok] / length[ok, None]
    d = -(nrm * tri[ok, 0]).sum(1)
    counts = np.concatenate([np.count_nonzero(_near_planes(probe, nrm[i:i + 64], d[i:i + 64],
                                                           tol_m), axis=0)
                             for i in range(0, len(nrm), 64)])
    k = int(np.argmax(counts))
    n_best, d_best = nrm[k], float(d[k])
    inl = _plane_inliers(p, n_best, d_best, tol_m)
    if len(inl) >= 3:  # least-squares refit: the normal of least spread of the inliers
        centre = p[inl].mean(0)
        q = p[inl] - centre
        n_fit = np.linalg.eigh(np.einsum("ij,ik->jk", q, q, optimize=False))[1][:, 0]
        d_fit = -float((n_fit * centre).sum())
        refit = _plane_inliers(p, n_fit, d_fit, tol_m)
        if len(refit) >= len(inl):
            n_best, d_best, inl = n_fit, d_fit, refit
    if d_best < 0:
        n_best, d_best = -n_best, -d_best
    return n_best, d_best, inl


def sequential_planes(points_m: np.ndarray, tol_m: float, max_planes: int, min_fraction: float,
                      iterations: int = 1000, seed: int = 0
                      ) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Up to ``max_planes`` dominant planes of an (N, 3) cloud (m), largest first: each
    :func:`ransac_plane` on the points the earlier ones left, until one holds fewer than
    ``min_fraction`` of all points. Returns [(unit n, d >= 0, inlier indices into points_m)]."""
    rng = np.random.default_rng(seed)
    remaining = np.arange(len(points_m))
    planes: list[tuple[np.ndarray, float, np.ndarray]] = []
    for _ in range(max_planes):
        if len(remaining) < 100:
            break
        found = ransac_plane(points_m[remaining], tol_m, iterations, rng)
        if found is None or len(found[2]) < min_fraction * len(points_m):
            break
        planes.append((found[0], found[1], remaining[found[2]]))
        remaining = np.delete(remaining, found[2])
    return planes


def depth_to_points(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project depth (H, W) metres to points K^-1 (z [u, v, 1]) of shape (H, W, 3)."""
    if depth_m.ndim != 2:
        raise StudioError("depth must be (H, W)", actual=f"shape {depth_m.shape}")
    u, v = _planes(depth_m, intrinsics)
    z = np.ascontiguousarray(depth_m, dtype=np.float32)
    return cv2.merge((z * u, z * v, z))


def _planes(depth_m: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Per-column x / z and per-row y / z factors of the back-projection (1, W) and (H, 1)."""
    h, w = depth_m.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(intrinsics.cx)) / np.float32(intrinsics.fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(intrinsics.cy)) / np.float32(intrinsics.fy)
    return u[None, :], v[:, None]


def _central_diff(a: np.ndarray, step: int, axis: int) -> np.ndarray:
    """Central difference a[i + step] - a[i - step] of a 2-D plane along ``axis``, edges replicated."""
    out = np.empty_like(a)
    b, o = (a, out) if axis == 0 else (a.T, out.T)  # views: difference along their first axis
    n = b.shape[0]
    if n > 2 * step:
        np.subtract(b[2 * step:], b[:n - 2 * step], out=o[step:n - step])
    i = np.arange(n)
    edge = np.flatnonzero((i < step) | (i >= n - step))
    o[edge] = b[np.minimum(edge + step, n - 1)] - b[np.maximum(edge - step, 0)]
    return out


def _cross_into(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...],
                out: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Cross product a x b of two vector fields given as (x, y, z) planes (as np.cross), written
    into the planes ``out``."""
    x, y, z = out
    np.multiply(a[1], b[2], out=x)
    x -= a[2] * b[1]
    np.multiply(a[2], b[0], out=y)
    y -= a[0] * b[2]
    np.multiply(a[0], b[1], out=z)
    z -= a[1] * b[0]
    return out


def _row_diff(c: np.ndarray, r0: int, r1: int, step: int) -> np.ndarray:
    """c[i + step] - c[i - step] for the rows i in [r0, r1) of a plane, edge rows replicated."""
    h = c.shape[0]
    if r0 - step >= 0 and r1 + step <= h:  # inside: two slices, no gathered copies
        return c[r0 + step:r1 + step] - c[r0 - step:r1 - step]
    rows = np.arange(r0, r1)
    return c[np.minimum(rows + step, h - 1)] - c[np.maximum(rows - step, 0)]


#: Rows per band of the normal computation: a band's dozen temporaries stay in the L2 cache.
BAND_ROWS = 32


def normal_planes(
    depth_m: np.ndarray, intrinsics: Intrinsics, *, smooth_px: float, step_px: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals as three (H, W) float32 planes (x, y, z), towards the camera."""
    d = np.ascontiguousarray(depth_m, dtype=np.float32)
    if smooth_px > 0:
        d = cv2.GaussianBlur(d, (0, 0), sigmaX=float(smooth_px), borderType=cv2.BORDER_REPLICATE)
    u, v = _planes(d, intrinsics)
    p = (d * u, d * v, d)
    step = max(1, int(step_px))
    h = d.shape[0]
    out = (np.empty_like(d), np.empty_like(d), np.empty_like(d))
    for r0 in range(0, h, BAND_ROWS):
        r1 = min(h, r0 + BAND_ROWS)
        n = _cross_into(tuple(_central_diff(c[r0:r1], step, 1) for c in p),
                        tuple(_row_diff(c, r0, r1, step) for c in p),
                        tuple(o[r0:r1] for o in out))
        _unit_towards_camera(n, tuple(c[r0:r1] for c in p))
    return out


def _unit_towards_camera(n: tuple[np.ndarray, ...], p: tuple[np.ndarray, ...]) -> None:
    """Normalise the vectors n (planes, in place) and orient them against the points p (n . p
    < 0); a zero vector (no tangent plane) becomes (0, 0, -1), facing the camera."""
    norm = n[0] * n[0]
    norm += n[1] * n[1]
    norm += n[2] * n[2]
    np.sqrt(norm, out=norm)
    degenerate = norm <= 1e-12
    np.maximum(norm, 1e-12, out=norm)
    for c in n:
        c /= norm
    dot = n[0] * p[0]
    dot += n[1] * p[1]
    dot += n[2] * p[2]
    away = dot > 0
    for c, fallback in zip(n, (0.0, 0.0, -1.0)):
        np.negative(c, out=c, where=away)
        if degenerate.any():
            c[degenerate] = fallback


def estimate_normals(
    depth_m: np.ndarray, intrinsics: Intrinsics, *, smooth_px: float, step_px: int
) -> np.ndarray:
    """Unit normals (H, W, 3) from the cross product of image-space tangents, towards the camera."""
    return cv2.merge(normal_planes(depth_m, intrinsics, smooth_px=smooth_px, step_px=step_px))


def normal_spread(normals: np.ndarray, window_px: int) -> np.ndarray:
    """Std of unit normals over a square window: sqrt(max(0, 1 - |mean n|^2)), in [0, 1]."""
    k = max(1, int(window_px))
    mean = cv2.blur(np.ascontiguousarray(normals, dtype=np.float32), (k, k),
                    borderType=cv2.BORDER_REFLECT)
    sq = cv2.transform(cv2.multiply(mean, mean), np.ones((1, 3), np.float32))  # |mean|^2
    np.subtract(1.0, sq, out=sq)
    np.clip(sq, 0.0, 1.0, out=sq)
    return np.sqrt(sq, out=sq)


def normal_std(normals: np.ndarray, window_px: int, saturation: float) -> np.ndarray:
    """S_Std: the spread of normals normalised to [0, 1] by ``saturation``."""
    if not 0 < saturation <= 1:
        raise StudioError("must be in (0, 1]", field="std_saturation", actual=saturation)
    s = normal_spread(normals, window_px)
    s /= np.float32(saturation)
    return np.minimum(s, np.float32(1.0), out=s)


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
