"""Pre-processing of raw depth (paper Sec. IV-A): range check, hole filling, outlier removal.

All depths are metres, float32, shape (H, W); 0, NaN and inf mean "no measurement".
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import StudioError
from .params.stages import PreprocessParams

__all__ = [
    "same_depth_image",
    "PreprocessParams",
    "Preprocessed",
    "SPARSE_DEPTH_SHARE",
    "coverage_note",
    "valid_depth_mask",
    "fill_holes",
    "find_outliers",
    "large_hole_mask",
    "preprocess_depth",
]


@dataclass(frozen=True)
class Preprocessed:
    """Result of :func:`preprocess_depth`. Shapes (H, W)."""

    depth_m: np.ndarray
    """Filled, outlier-free depth (metres, float32, > 0 everywhere)."""
    measured: np.ndarray
    """Pixels whose depth is a sensor measurement that passed the outlier test (bool)."""
    outliers: np.ndarray
    """Pixels that had a depth value but were removed as spikes or outliers (bool)."""
    large_holes: np.ndarray
    """Unmeasured pixels inside large holes (bool): no grasp quality there."""

    @property
    def trusted(self) -> np.ndarray:
        """Pixels whose depth is usable for fitting the workspace (bool): measured, or filled
        inside small holes."""
        return ~self.large_holes & (self.depth_m > 0)

    @property
    def working_depth_m(self) -> float:
        """Median measured depth (metres): sets the footprint scale px/mm = fx / z."""
        return float(np.median(self.depth_m[self.measured]))


#: Share of unmeasured pixels from which :func:`coverage_note` warns.
SPARSE_DEPTH_SHARE = 0.4


def coverage_note(prep: Preprocessed) -> str | None:
    """A warning when much of the depth image is unmeasured (at least ``SPARSE_DEPTH_SHARE``
    of the pixels), else None: the holes are filled for Q, but the collision check cannot see
    what lies in them."""
    missing = 1.0 - float(prep.measured.mean())
    if missing < SPARSE_DEPTH_SHARE:
        return None
    return (f"depth: {missing:.0%} of the pixels have no measurement "
            f"({float(prep.large_holes.mean()):.0%} in large holes, where Q is 0); the holes are "
            "filled from their borders, so a grasp beside them can hit what the camera did not "
            "see (a scene outside the camera's working range, dark, shiny or transparent "
            "surfaces, or depth registered to a larger colour image)")


def valid_depth_mask(depth_m: np.ndarray, params: PreprocessParams = PreprocessParams()) -> np.ndarray:
    """Pixels with a finite depth inside the plausible range (H, W) bool."""
    d = np.asarray(depth_m)
    finite = np.isfinite(d) & (d > 0)
    valid = finite & (d >= params.min_depth_m) & (d <= params.max_depth_m)
    if valid.any():
        median = float(np.median(d[valid]))
        valid &= d <= params.max_depth_over_median * median
    return valid


def fill_holes(depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill invalid pixels by pull-push interpolation over an image pyramid (metres, float32).

    Valid pixels keep their value exactly; each hole takes the weighted mean of the valid depth
    at the finest pyramid level where its neighbourhood holds any, bilinearly upsampled.
    """
    if depth_m.shape != valid.shape:
        raise StudioError("depth and mask shapes differ", expected=depth_m.shape, actual=valid.shape)
    if not valid.any():
        raise StudioError("depth has no valid measurement to fill holes from")
    d0 = np.zeros(depth_m.shape, np.float32)
    np.copyto(d0, depth_m, where=valid, casting="unsafe")
    levels = [(d0, valid.astype(np.float32))]  # (sum, weight) per pixel
    holes = not valid.all()
    while min(levels[-1][0].shape) > 1 and holes:
        h, w = levels[-1][0].shape
        size = (max(1, (w + 1) // 2), max(1, (h + 1) // 2))
        # INTER_AREA halves by averaging sums and weights alike: the factor cancels in d / w.
        levels.append(tuple(cv2.resize(a, size, interpolation=cv2.INTER_AREA)
                            for a in levels[-1]))
        holes = bool((levels[-1][1] <= 0).any())
    top_s, top_w = levels[-1]
    value = np.where(top_w > 0, top_s / np.maximum(top_w, 1e-12), 0).astype(np.float32)
    if not (top_w > 0).all():  # pyramid top still has holes: use the global mean there
        value[top_w <= 0] = float(d0[valid].mean())
    for s, w in reversed(levels[1:-1]):
        value = cv2.resize(value, s.shape[::-1], interpolation=cv2.INTER_LINEAR)
        np.divide(s, np.maximum(w, 1e-12), out=value, where=w > 0)
    if len(levels) > 1:  # finest level: the weight is 1 exactly where valid, so d / w = d
        value = cv2.resize(value, valid.shape[::-1], interpolation=cv2.INTER_LINEAR)
        np.copyto(value, d0, where=valid)
    return value


def find_outliers(
    depth_m: np.ndarray, filled_m: np.ndarray, valid: np.ndarray, params: PreprocessParams
) -> np.ndarray:
    """Valid pixels far from the median of their (hole-filled) neighbourhood (H, W) bool."""
    k = int(params.outlier_window_px)
    if k not in (3, 5):
        raise StudioError("median window must be 3 or 5 pixels", field="outlier_window_px",
                          expected="3 or 5", actual=k)
    med = cv2.medianBlur(filled_m.astype(np.float32), k)
    dev = np.subtract(depth_m, med, dtype=np.float32)
    np.abs(dev, out=dev)
    tol = np.multiply(med, np.float32(params.outlier_rel), out=med)  # med is not needed again
    np.maximum(tol, np.float32(params.outlier_abs_m), out=tol)
    return valid & (dev > tol)


def large_hole_mask(measured: np.ndarray, radius_px: int) -> np.ndarray:
    """Unmeasured pixels that belong to holes wider than a disc of ``radius_px`` (H, W) bool."""
    holes = (~measured).astype(np.uint8)
    if radius_px <= 0:
        return holes.astype(bool)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
    return cv2.morphologyEx(holes, cv2.MORPH_OPEN, k).astype(bool)


def _depth_summary(d: np.ndarray) -> str:
    """What a depth image holds, for error messages: its finite positive range, or why none."""
    finite = np.isfinite(d)
    positive = finite & (d > 0)
    if not positive.any():
        return "no finite positive value" if d.size else "an empty image"
    v = d[positive]
    return f"{positive.mean():.0%} of pixels in {float(v.min()):.4g}..{float(v.max()):.4g} m"


def preprocess_depth(depth_m: np.ndarray, params: PreprocessParams = PreprocessParams()) -> Preprocessed:
    """Range check, fill holes, remove outliers, refill: the depth every later stage uses."""
    params.validate()
    d = np.asarray(depth_m, dtype=np.float32)
    if d.ndim != 2:
        raise StudioError("depth must be a 2-D array (H, W)", actual=f"shape {d.shape}")
    in_range = valid_depth_mask(d, params)
    if not in_range.any():
        raise StudioError("depth has no valid measurement in range",
                          expected=f"{params.min_depth_m}..{params.max_depth_m} m",
                          actual=_depth_summary(d))
    d = np.where(in_range, d, np.float32(0))
    first = fill_holes(d, in_range)
    outliers = find_outliers(d, first, in_range, params)
    measured = in_range & ~outliers
    if not measured.any():
        raise StudioError("every depth pixel was rejected as an outlier")
    # without outliers the second fill would repeat the first on the same pixels
    filled = fill_holes(np.where(measured, d, np.float32(0)), measured) if outliers.any() \
        else first
    had_value = np.isfinite(depth_m) & (np.asarray(depth_m) > 0)
    return Preprocessed(
        depth_m=filled,
        measured=measured,
        outliers=had_value & ~measured,
        large_holes=large_hole_mask(measured, params.large_hole_px),
    )


def same_depth_image(a: np.ndarray, b: np.ndarray) -> bool | np.bool_:
    """Whether a cached depth image ``a`` (an empty-bin image a cell compares every frame with)
    still describes ``b``: byte for byte when both are contiguous arrays of one dtype (a tenth
    of ``array_equal(equal_nan=True)``'s time); a difference there is only a cache miss (the
    result is computed anew, the same: depth is read only where valid, and a valid depth's
    bytes are its value). Otherwise the values, NaN = NaN."""
    if a.dtype == b.dtype and a.flags.c_contiguous and b.flags.c_contiguous:
        for t in (np.uint64, np.uint32, np.uint16, np.uint8):
            if a.nbytes % np.dtype(t).itemsize == 0:
                return np.array_equal(a.reshape(-1).view(np.uint8).view(t),
                                      b.reshape(-1).view(np.uint8).view(t))
    return np.array_equal(a, b, equal_nan=True)
