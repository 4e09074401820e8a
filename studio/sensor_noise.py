"""Depth noise of a scene, and geometry scales that follow it.

The paper's camera (a Zivid-class structured-light sensor) measures sub-millimetre noise, and
the default normal and S_Std scales (:class:`GeometryParams`) are set for that. A short-baseline
stereo or time-of-flight camera at a metre has millimetres to centimetres of axial noise: at the
default scales its flat surfaces read as rough (S_Std near 1, Q near 0) and the same object gets
a different Q on another camera. So the scales grow with the measured noise: the Gaussian
smoothing to at least 1x, the tangent half-baseline to 2x and the S_Std window to 3x its robust
standard deviation (never below the defaults, so a low-noise camera is unchanged), and a depth
step splits a graspable area only above 4.5 times it.

The noise is the robust standard deviation (1.4826 x MAD / sqrt(6)) of second differences of the
measured depth along rows and columns at steps of 1, 2 and 4 pixels (the largest of the three:
stereo noise is correlated over a few pixels); flat or gently curved surfaces contribute ~0, and
depth edges are outliers the median ignores.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .params.stages import GeometryParams, PoseParams

__all__ = ["NOISE_SCALES", "STEP_NOISE_SCALE", "depth_noise_m", "noise_adapted",
           "noise_adapted_poses"]

#: Multiples of the depth noise below which (smoothing sigma, tangent half-baseline, S_Std
#: window) do not go (each also stays at or above its default).
NOISE_SCALES = (1.0, 2.0, 3.0)
#: A depth step between neighbouring pixels splits a graspable area only when it exceeds this
#: many times the noise (the difference of two noisy pixels has sigma sqrt(2) x the noise).
STEP_NOISE_SCALE = 4.5


def depth_noise_m(depth_m: np.ndarray, measured: np.ndarray, stride: int | None = None) -> float:
    """Robust axial noise (m) of the measured pixels of a depth image (H, W); 0 if too few.

    Every ``stride``-th row and column is used (default: about 100 of each, at least every
    second; the estimate needs no more)."""
    z = np.asarray(depth_m, np.float32)
    if stride is None:
        stride = max(2, min(z.shape[:2]) // 100)
    m = np.asarray(measured, bool)
    # only these rows and columns are used (columns transposed into contiguous rows)
    rows, cols = z[::stride], np.ascontiguousarray(z[:, ::stride].T)
    m_rows = m[::stride] & np.isfinite(rows) & (rows > 0)
    m_cols = np.ascontiguousarray(m[:, ::stride].T) & np.isfinite(cols) & (cols > 0)
    best = 0.0
    for step in (1, 2, 4):
        parts = []
        for a, ok in ((rows, m_rows), (cols, m_cols)):
            if a.shape[1] <= 2 * step:
                continue
            d2 = a[:, 2 * step:] - 2 * a[:, step:-step] + a[:, :-2 * step]
            sel = ok[:, 2 * step:] & ok[:, step:-step] & ok[:, :-2 * step]
            parts.append(np.abs(d2[sel]))
        v = np.concatenate(parts) if parts else np.zeros(0)
        if len(v) >= 200:
            best = max(best, 1.4826 * float(np.median(v)) / math.sqrt(6.0))
    return best


def noise_adapted(params: GeometryParams, noise_m: float) -> GeometryParams:
    """``params`` with its scales raised to :data:`NOISE_SCALES` times the noise (mm); the
    same object if nothing changes (or ``params.adapt_to_noise`` is off)."""
    if not params.adapt_to_noise or not math.isfinite(noise_m) or noise_m <= 0:
        return params
    s = noise_m * 1e3
    a, b, c = NOISE_SCALES
    new = {"smooth_mm": max(params.smooth_mm, a * s),
           "normal_step_mm": max(params.normal_step_mm, b * s),
           "std_window_mm": max(params.std_window_mm, c * s)}
    if all(new[k] == getattr(params, k) for k in new):
        return params
    return dataclasses.replace(params, **{k: min(v, 49.0) for k, v in new.items()})


def noise_adapted_poses(params: PoseParams, noise_m: float) -> PoseParams:
    """``params`` whose ``depth_step_mm`` is at least :data:`STEP_NOISE_SCALE` times the noise,
    so that noise alone does not cut the graspable areas into specks."""
    if not math.isfinite(noise_m) or noise_m <= 0:
        return params
    step = STEP_NOISE_SCALE * noise_m * 1e3
    if step <= params.depth_step_mm:
        return params
    return dataclasses.replace(params, depth_step_mm=min(step, 1000.0))
