"""The scene against an empty-bin image: which pixels are nearer than the empty bin.

A cell that records its bin empty compares every frame with that image. The difference is
averaged over a small window, its slow drift (the camera's scale, a shifted bin) is fitted away,
and pixels clearly nearer than the empty bin seed objects that grow down to the noise
(hysteresis), so thin objects stay whole and the floor's correlated noise stays out.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..params.stages import WorkspaceParams

__all__ = ["above_empty", "empty_drift", "grow_from_seeds"]


#: Side (px) of the window over which the difference to the empty bin is averaged.
EMPTY_DIFF_WINDOW_PX = 7


def above_empty(depth_m: np.ndarray, background_m: np.ndarray, valid: np.ndarray,
                params: WorkspaceParams) -> np.ndarray:
    """Pixels (H, W bool) nearer than the empty bin's depth (both m) by more than
    ``params.background_margin_m`` or :data:`EMPTY_SEED_SIGMAS` times the robust noise of the
    difference over the unchanged pixels, and the pixels connected to those that are nearer
    by :data:`EMPTY_GROW_SIGMAS` (hysteresis): the empty-bin image is the support's own
    surface, so objects a few millimetres high stay in the workspace. The difference is
    averaged over :data:`EMPTY_DIFF_WINDOW_PX` pixels and its slow drift removed first
    (:func:`empty_drift`)."""
    both = (valid & (background_m > 0)).astype(np.float32)
    diff = (background_m.astype(np.float32) - depth_m.astype(np.float32)) * both
    k = (EMPTY_DIFF_WINDOW_PX, EMPTY_DIFF_WINDOW_PX)  # a mean over the window: sigma / 7
    diff = cv2.blur(diff, k) / np.maximum(cv2.blur(both, k), 1e-6)
    near0 = (both > 0) & (np.abs(diff) < 0.02)
    diff = diff - empty_drift(diff, near0)
    near0 &= np.abs(diff) < 0.02
    noise = 1.4826 * float(np.median(np.abs(diff[near0]))) if near0.sum() >= 500 else 0.0
    seed = max(params.background_margin_m, EMPTY_SEED_SIGMAS * noise)
    grow = max(EMPTY_GROW_FACTOR * params.background_margin_m, EMPTY_GROW_SIGMAS * noise)
    return grow_from_seeds(diff > seed, diff > grow)


def empty_drift(diff: np.ndarray, unchanged: np.ndarray, stride: int = 4) -> np.ndarray:
    """The slow drift (H, W, m) of a scene-minus-empty-bin depth difference ``diff`` (m): a
    quadratic in the image coordinates fitted, with outliers trimmed twice, to the
    ``unchanged`` pixels (bool; every ``stride``-th row and column). A depth camera's scale
    drifts with temperature and a bin shifts between the two images: a millimetre or two,
    smooth over the view, which would otherwise count as noise. Zeros when fewer than 500
    pixels are unchanged."""
    h, w = diff.shape
    vv, uu = np.mgrid[0:h:stride, 0:w:stride]
    sel = unchanged[::stride, ::stride]
    if int(sel.sum()) < 500:
        return np.zeros_like(diff)
    u = (uu[sel].astype(np.float64) - 0.5 * w) / w
    v = (vv[sel].astype(np.float64) - 0.5 * h) / h
    a = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], 1)
    y = diff[::stride, ::stride][sel].astype(np.float64)
    keep = np.ones(len(y), bool)
    for _ in range(3):
        coef = np.linalg.lstsq(a[keep], y[keep], rcond=None)[0]
        r = y - a @ coef
        sigma = 1.4826 * float(np.median(np.abs(r[keep])))
        keep = np.abs(r) <= max(3.0 * sigma, 1e-4)
        if int(keep.sum()) < 500:
            return np.zeros_like(diff)
    un = ((np.arange(w, dtype=np.float32) - 0.5 * w) / w)[None, :]
    vn = ((np.arange(h, dtype=np.float32) - 0.5 * h) / h)[:, None]
    c = coef.astype(np.float32)
    return (c[0] + c[1] * un + c[2] * vn + c[3] * un * un + c[4] * un * vn
            + c[5] * vn * vn).astype(np.float32)


#: :func:`above_empty`: a pixel is clearly nearer than the empty bin (a seed) by this many robust
#: standard deviations of the difference. A camera's difference noise is spatially correlated
#: and heavy-tailed (ripples, multipath: blobs of several sigma over a room floor at 2 m), so
#: the seeds are strict ...
EMPTY_SEED_SIGMAS = 5.0
#: ... and the pixels connected to a seed stay objects down to this many (hysteresis: a thin
#: object's low parts, under the noise) ...
EMPTY_GROW_SIGMAS = 1.5
#: ... and, on a camera whose difference is nearly noiseless, down to this share of
#: ``background_margin_m``.
EMPTY_GROW_FACTOR = 0.8


def grow_from_seeds(seeds: np.ndarray, grow: np.ndarray) -> np.ndarray:
    """Pixels (H, W bool) of the 8-connected parts of ``grow`` that hold a ``seeds`` pixel
    (hysteresis thresholding: ``seeds`` is the strict test, ``grow`` the loose one)."""
    n, labels = cv2.connectedComponents((grow | seeds).astype(np.uint8), connectivity=8)
    seeded = np.zeros(n, bool)
    seeded[np.unique(labels[seeds])] = True
    seeded[0] = False
    return seeded[labels]
