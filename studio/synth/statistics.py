"""Sensor statistics of depth images: holes, noise on planar regions (fine and coarse), spikes.

Noise is the median residual of local plane fits, in 7 x 7 windows (``noise_mm``) and in
25 x 25 windows (``coarse_noise_mm``). White noise gives both alike (ratio about 1); noise that
is smooth over several pixels (the ripple of real structured-light and stereo cameras after
their own filtering) hides from the small window, which fits it as part of the plane, and shows
in the large one: the ratio ``coarse_noise_mm / noise_mm`` measures how spatially correlated the
noise is.

The same measurement runs on synthetic and on real scenes so that the sensor model of
:mod:`studio.synth.sensor` can be compared with real cameras side by side
(:func:`statistics_table`). Depth is in metres (0 = no measurement), pixel coordinates in pixels.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = [
    "DepthStatistics",
    "depth_statistics",
    "local_plane_residual_mm",
    "scene_statistics",
    "statistics_table",
    "mean_statistics",
]

#: Side of the window (pixels) of the local plane fit.
PLANE_WINDOW_PX = 7
#: Side of the coarse window (pixels): noise correlated over a few pixels shows here.
COARSE_WINDOW_PX = 25
#: A window is used when at least this fraction of its pixels hold a measurement.
MIN_VALID_FRACTION = 0.5
#: A valid pixel is a spike if it departs from its 5x5 median by more than this (metres).
SPIKE_JUMP_M = 0.2


@dataclass(frozen=True)
class DepthStatistics:
    """Statistics of one depth image; noise in mm, depth in metres, fractions in [0, 1]."""

    name: str
    camera: str
    width: int
    height: int
    median_depth_m: float
    hole_fraction: float
    noise_mm: float
    noise_mm_per_m2: float
    spike_fraction: float
    background_hole_fraction: float | None = None
    background_noise_mm: float | None = None
    coarse_noise_mm: float | None = None
    background_coarse_noise_mm: float | None = None

    @property
    def noise_ratio(self) -> float | None:
        """Coarse / fine noise of the scene (about 1 for white noise)."""
        return _ratio(self.coarse_noise_mm, self.noise_mm)

    @property
    def background_noise_ratio(self) -> float | None:
        """Coarse / fine noise of the empty-bin image, if any."""
        return _ratio(self.background_coarse_noise_mm, self.background_noise_mm)


def _ratio(a: float | None, b: float | None) -> float | None:
    """a / b, None when either is missing or b is not positive."""
    if a is None or b is None or not np.isfinite(a) or not np.isfinite(b) or b <= 0:
        return None
    return float(a / b)


def local_plane_residual_mm(depth_m: np.ndarray, window_px: int = PLANE_WINDOW_PX) -> np.ndarray:
    """Std (mm) of the residual of a least-squares plane z(u, v) in each window, (H, W) float32.

    The plane ``z = a + b du + c dv`` is fitted to the valid pixels of each ``window_px`` square
    (moments by ``cv2.filter2D``, a closed-form 3x3 solve per pixel). Pixels whose window holds
    fewer than ``MIN_VALID_FRACTION`` valid pixels are NaN.
    """
    if window_px < 3 or window_px % 2 == 0:
        raise ValueError(f"window_px must be odd and >= 3, got {window_px}")
    z = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0).astype(np.float64) * 1000.0
    w = (z > 0).astype(np.float64)
    r = window_px // 2
    du, dv = np.meshgrid(np.arange(-r, r + 1, dtype=np.float64), np.arange(-r, r + 1, dtype=np.float64))

    def corr(img: np.ndarray, kernel: np.ndarray) -> np.ndarray:
        """Correlation with ``kernel`` (zero outside the image)."""
        return cv2.filter2D(img, cv2.CV_64F, kernel, borderType=cv2.BORDER_CONSTANT)

    # Centre each window's depth on its own mean to keep the sums well conditioned.
    ones = np.ones_like(du)
    n = corr(w, ones)
    ok = n >= MIN_VALID_FRACTION * window_px * window_px
    z_mean = np.where(n > 0, corr(z, ones) / np.maximum(n, 1.0), 0.0)
    # Sums over the window of w, w*du, ... for the normal equations.
    su, sv = corr(w, du), corr(w, dv)
    suu, svv, suv = corr(w, du * du), corr(w, dv * dv), corr(w, du * dv)
    sz, szu, szv = corr(z, ones), corr(z, du), corr(z, dv)
    szz = corr(z * z, ones)
    # Shift z by the window mean m: sums of (z - m) follow from the raw sums.
    m = z_mean
    tz = sz - m * n
    tzu = szu - m * su
    tzv = szv - m * sv
    tzz = szz - 2.0 * m * sz + m * m * n
    A = np.stack(
        [np.stack([n, su, sv], -1), np.stack([su, suu, suv], -1), np.stack([sv, suv, svv], -1)], -2
    )
    b = np.stack([tz, tzu, tzv], -1)
    out = np.full(z.shape, np.nan, dtype=np.float32)
    idx = np.nonzero(ok)
    if idx[0].size == 0:
        return out
    A_ok, b_ok = A[idx], b[idx]
    det = np.linalg.det(A_ok)
    good = np.abs(det) > 1e-9
    beta = np.zeros_like(b_ok)
    beta[good] = np.linalg.solve(A_ok[good], b_ok[good][..., None])[..., 0]
    ss = tzz[idx] - np.einsum("ij,ij->i", beta, b_ok)
    dof = np.maximum(n[idx] - 3.0, 1.0)
    sigma = np.sqrt(np.maximum(ss, 0.0) / dof)
    sigma[~good] = np.nan
    out[idx] = sigma.astype(np.float32)
    return out


def _spike_fraction(depth_m: np.ndarray) -> float:
    """Fraction of valid pixels departing from their 5x5 median by more than SPIKE_JUMP_M."""
    valid = np.isfinite(depth_m) & (depth_m > 0)
    if not valid.any():
        return 0.0
    mm = np.clip(np.where(valid, depth_m, 0.0) * 1000.0, 0, 65535).astype(np.uint16)
    med = cv2.medianBlur(mm, 5).astype(np.float64) / 1000.0
    spikes = valid & (med > 0) & (np.abs(depth_m - med) > SPIKE_JUMP_M)
    return float(spikes.sum() / valid.sum())


def _noise_summary(depth_m: np.ndarray, window_px: int = PLANE_WINDOW_PX) -> tuple[float, float]:
    """(median local plane residual in mm, the same divided by z^2 in mm/m^2)."""
    sigma = local_plane_residual_mm(depth_m, window_px)
    finite = np.isfinite(sigma) & np.isfinite(depth_m) & (depth_m > 0)
    if not finite.any():
        return float("nan"), float("nan")
    z2 = np.square(depth_m.astype(np.float64))
    return float(np.median(sigma[finite])), float(np.median(sigma[finite] / z2[finite]))


def depth_statistics(
    depth_m: np.ndarray,
    *,
    name: str = "",
    camera: str = "",
    background_depth_m: np.ndarray | None = None,
) -> DepthStatistics:
    """Hole fraction, median local-plane noise (mm) and spike fraction of a depth image (H, W)."""
    depth_m = np.asarray(depth_m, dtype=np.float32)
    valid = np.isfinite(depth_m) & (depth_m > 0)
    median = float(np.median(depth_m[valid])) if valid.any() else float("nan")
    noise, noise_z2 = _noise_summary(depth_m)
    coarse = _noise_summary(depth_m, COARSE_WINDOW_PX)[0]
    bg_holes = bg_noise = bg_coarse = None
    if background_depth_m is not None:
        bg = np.asarray(background_depth_m, dtype=np.float32)
        bg_holes = float(1.0 - (np.isfinite(bg) & (bg > 0)).mean())
        bg_noise = _noise_summary(bg)[0]
        bg_coarse = _noise_summary(bg, COARSE_WINDOW_PX)[0]
    return DepthStatistics(
        name=name,
        camera=camera,
        width=int(depth_m.shape[1]),
        height=int(depth_m.shape[0]),
        median_depth_m=median,
        hole_fraction=float(1.0 - valid.mean()),
        noise_mm=noise,
        noise_mm_per_m2=noise_z2,
        spike_fraction=_spike_fraction(depth_m),
        background_hole_fraction=bg_holes,
        background_noise_mm=bg_noise,
        coarse_noise_mm=coarse,
        background_coarse_noise_mm=bg_coarse,
    )


def scene_statistics(path: str | os.PathLike[str]) -> DepthStatistics:
    """:func:`depth_statistics` of a scene folder (depth and, if present, background depth)."""
    from ..scene_io import load_scene

    scene = load_scene(path)
    return depth_statistics(
        scene.depth_m,
        name=Path(path).name,
        camera=str(scene.meta.get("camera", "")),
        background_depth_m=scene.background_depth_m,
    )


def mean_statistics(rows: list[DepthStatistics], name: str) -> DepthStatistics:
    """The mean of several scenes' statistics as one row (size and camera of the first)."""
    if not rows:
        raise ValueError("no statistics to average")

    def mean(values: list[float | None]) -> float | None:
        vals = [v for v in values if v is not None and np.isfinite(v)]
        return float(np.mean(vals)) if vals else None

    first = rows[0]
    return DepthStatistics(
        name=name,
        camera=first.camera,
        width=first.width,
        height=first.height,
        median_depth_m=mean([r.median_depth_m for r in rows]) or float("nan"),
        hole_fraction=mean([r.hole_fraction for r in rows]) or 0.0,
        noise_mm=mean([r.noise_mm for r in rows]) or float("nan"),
        noise_mm_per_m2=mean([r.noise_mm_per_m2 for r in rows]) or float("nan"),
        spike_fraction=mean([r.spike_fraction for r in rows]) or 0.0,
        background_hole_fraction=mean([r.background_hole_fraction for r in rows]),
        background_noise_mm=mean([r.background_noise_mm for r in rows]),
        coarse_noise_mm=mean([r.coarse_noise_mm for r in rows]),
        background_coarse_noise_mm=mean([r.background_coarse_noise_mm for r in rows]),
    )


def _fmt(value: float | None, spec: str, scale: float = 1.0) -> str:
    """Format an optional number for the table ('-' when absent)."""
    if value is None or not np.isfinite(value):
        return "-"
    return format(value * scale, spec)


def statistics_table(rows: list[DepthStatistics]) -> str:
    """A Markdown table of the statistics, one row per scene."""
    head = (
        "| scene | camera | size | median z (m) | holes | noise (mm) | noise/z^2 (mm/m^2) "
        "| coarse/fine | spikes | bg holes | bg noise (mm) | bg coarse/fine |\n"
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for s in rows:
        bg_holes = "-"
        if s.background_hole_fraction is not None:
            bg_holes = _fmt(s.background_hole_fraction, ".1f", 100) + " %"
        lines.append(
            f"| {s.name} | {s.camera} | {s.width}x{s.height} | {_fmt(s.median_depth_m, '.3f')} "
            f"| {_fmt(s.hole_fraction, '.1f', 100)} % | {_fmt(s.noise_mm, '.2f')} "
            f"| {_fmt(s.noise_mm_per_m2, '.2f')} | {_fmt(s.noise_ratio, '.2f')} "
            f"| {_fmt(s.spike_fraction, '.3f', 100)} % | {bg_holes} "
            f"| {_fmt(s.background_noise_mm, '.2f')} | {_fmt(s.background_noise_ratio, '.2f')} |"
        )
    return head + "\n".join(lines) + "\n"
