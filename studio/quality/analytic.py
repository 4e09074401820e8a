"""Analytic grasp quality: Q = (1 - S_Std) on the foreground, 0 on the bin and in large holes.

The foreground comes from depth background subtraction against ``background_depth.png`` when the
scene has one, otherwise from the workspace (``studio.workspace``: above the support surface,
inside the bin or region of interest), or, without one, from removing the dominant bin floor
plane and the bin walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import sequential_planes
from ..params.spec import Params, param
from ..preprocessing import fill_holes, large_hole_mask, same_depth_image, valid_depth_mask
from .interface import QualityInputs

__all__ = [
    "ForegroundParams",
    "AnalyticQuality",
    "foreground_from_background",
    "foreground_from_planes",
    "foreground_mask",
    "transfer_check",
    "transfer_note",
]


@dataclass(frozen=True)
class ForegroundParams(Params):
    """How objects are told apart from the bin."""

    background_threshold_m: float = param(
        0.015, "a pixel is foreground if it is this much nearer than the empty bin (metres)",
        lo=0.0, hi=1.0, unit="m")
    background_margin_px: int = param(
        5, "the empty-bin depth is min-filtered over this radius (pixels) against small shifts",
        lo=0, hi=100, unit="px")
    plane_distance_m: float = param(0.008, "RANSAC inlier distance for the floor and wall planes "
                                           "(metres)", above=0.0, hi=1.0, unit="m")
    min_plane_fraction: float = param(0.04, "planes with fewer inliers than this fraction of "
                                            "measured points are not bin parts", lo=0.0, hi=1.0)
    wall_angle_deg: float = param(50.0, "a plane tilted more than this from the floor is a wall "
                                        "candidate (degrees)", lo=0.0, hi=90.0, unit="deg")
    max_floor_fraction: float = param(0.7, "if the 'floor' holds more than this fraction of "
                                           "points it is a layer of objects", lo=0.0, hi=1.0)
    erode_px: int = param(2, "erosion of the foreground (pixels): keeps cups off the rims of the "
                             "mask", lo=0, hi=100, unit="px")
    min_blob_px: int = param(30, "foreground blobs smaller than this are dropped (pixels)",
                             lo=0, hi=10**7, unit="px")


def foreground_from_background(
    depth_m: np.ndarray, background_m: np.ndarray, threshold_m: float, margin_px: int
) -> np.ndarray:
    """Pixels nearer than the empty bin by more than ``threshold_m`` (bool, H x W).

    The empty-bin depth is hole-filled, then min-filtered over a disc of ``margin_px``: a small
    shift between the two recordings (handles, rims) then never looks like an object. Where the
    empty bin has a large hole there is nothing to compare with: no foreground.
    """
    prepared = _prepared_background(background_m, margin_px)
    if prepared is None:
        return np.zeros(depth_m.shape, bool)
    bg, comparable = prepared
    fg = np.greater(np.subtract(bg, depth_m), threshold_m)
    fg &= comparable
    return fg


_last_background: list = []  # [(margin, background copy, result)]: the last one prepared


def _prepared_background(background_m: np.ndarray, margin_px: int
                         ) -> tuple[np.ndarray, np.ndarray] | None:
    """The empty-bin depth hole-filled and min-filtered over ``margin_px`` (m), and the pixels
    outside its large holes; None if it holds no valid depth.

    A cell compares every frame with one empty-bin image: the last one prepared is kept and
    reused while the same values come again (a 640x480 comparison costs 0.1 ms, the
    preparation 4 ms).
    """
    bg_in = np.asarray(background_m)
    last = _last_background[0] if _last_background else None
    if last is not None and last[0] == margin_px and last[1].shape == bg_in.shape \
            and same_depth_image(last[1], bg_in):
        return last[2]
    bg_valid = valid_depth_mask(bg_in)
    result = None
    if bg_valid.any():
        bg = fill_holes(np.where(bg_valid, bg_in, 0).astype(np.float32), bg_valid)
        if margin_px > 0:
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE,
                                          (2 * margin_px + 1, 2 * margin_px + 1))
            bg = cv2.erode(bg, k, borderType=cv2.BORDER_REPLICATE)
        result = (bg, ~large_hole_mask(bg_valid, 3))
        for a in result:
            a.flags.writeable = False  # shared by every later call
    _last_background[:] = [(margin_px, bg_in.copy(), result)]
    return result


def _fit_planes(points: np.ndarray, params: ForegroundParams, rng_seed: int = 0):
    """Up to four dominant planes of an (N, 3) cloud by sequential RANSAC
    (:func:`~studio.geometry.sequential_planes`): [(n towards the camera, d > 0, inlier idx)]."""
    return sequential_planes(points, params.plane_distance_m, 4, params.min_plane_fraction,
                             seed=rng_seed)


def _plane_pixels(points_m: np.ndarray, normals: np.ndarray, n: np.ndarray, d: float,
                  tol_m: float, max_angle_deg: float = 25.0) -> np.ndarray:
    """Pixels on a plane (n . p + d = 0): within ``tol_m`` and with a normal within the angle."""
    dist = np.abs(points_m @ n + d)
    agree = np.abs(normals @ n) > np.cos(np.radians(max_angle_deg))
    return (dist < tol_m) & agree


def _border_components(mask: np.ndarray, min_px: int) -> np.ndarray:
    """Connected parts of ``mask`` that touch the image border and have at least ``min_px``."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    h, w = mask.shape
    x0, y0 = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    x1, y1 = x0 + stats[:, cv2.CC_STAT_WIDTH], y0 + stats[:, cv2.CC_STAT_HEIGHT]
    m = max(2, int(0.02 * min(h, w)))
    touches = (x0 <= m) | (y0 <= m) | (x1 >= w - m) | (y1 >= h - m)
    keep = touches & (stats[:, cv2.CC_STAT_AREA] >= min_px)
    keep[0] = False
    return keep[labels]


def foreground_from_planes(
    points_m: np.ndarray, normals: np.ndarray, trusted: np.ndarray, params: ForegroundParams
) -> np.ndarray:
    """Foreground without an empty-bin image: everything but the bin floor and the bin walls.

    Planes come from sequential RANSAC. The floor is the largest plane with almost no points
    behind it (unless it covers more than ``max_floor_fraction`` of the view: then it is a packed
    layer of objects); walls are planes tilted by more than ``wall_angle_deg`` from the floor
    whose pixels form a large region touching the image border. A pixel belongs to a plane if
    it is near it and its normal agrees, so objects merely coplanar elsewhere are kept.
    ``trusted`` marks pixels whose (hole-filled) depth is usable: outside large holes.
    """
    h, w = trusted.shape
    idx = np.flatnonzero(trusted)
    rng = np.random.default_rng(0)
    sample = idx if len(idx) <= 40000 else rng.choice(idx, 40000, replace=False)
    pts = points_m.reshape(-1, 3)[sample]
    planes = _fit_planes(pts, params)
    fg = trusted.copy()
    floor = next(((n, d, inl) for n, d, inl in planes
                  if ((pts @ n + d) < -3 * params.plane_distance_m).mean() < 0.02), None)
    if floor is None:
        return fg
    n_f, d_f, inl_f = floor
    tol = 2 * params.plane_distance_m
    on_floor = _plane_pixels(points_m, normals, n_f, d_f, tol)
    if (on_floor & trusted).sum() > params.max_floor_fraction * trusted.sum():
        return fg  # a packed layer of objects, not an empty floor
    fg &= ~on_floor & ((points_m @ n_f + d_f) > -tol)
    cos_wall = np.cos(np.radians(params.wall_angle_deg))
    min_px = int(params.min_plane_fraction * trusted.sum())
    for n, d, _ in planes:
        if n is n_f or abs(float(n @ n_f)) > cos_wall:
            continue
        fg &= ~_border_components(_plane_pixels(points_m, normals, n, d, tol) & trusted, min_px)
    return fg


def _clean_mask(mask: np.ndarray, erode_px: int, min_blob_px: int) -> np.ndarray:
    """Erode a mask and drop blobs smaller than ``min_blob_px`` pixels."""
    m = mask.astype(np.uint8)
    if erode_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode_px + 1, 2 * erode_px + 1))
        m = cv2.erode(m, k)
    # the labels alone and their areas by counting: a fifth of connectedComponentsWithStats
    n, labels = cv2.connectedComponents(m, connectivity=4)
    keep = np.bincount(labels.reshape(-1), minlength=n) >= min_blob_px
    keep[0] = False
    if keep[1:].all():  # no blob too small: every marked pixel stays
        return m != 0
    return np.take(keep, labels)


def foreground_mask(inputs: QualityInputs, params: ForegroundParams = ForegroundParams()) -> tuple[np.ndarray, str]:
    """Object pixels (H, W) bool and the method used ("background", "workspace" or "planes").

    Background subtraction when the scene has an empty-bin image; else the workspace (above the
    support surface, inside the bin or region of interest) when one is known; else planes.
    """
    scene, prep = inputs.scene, inputs.prep
    if scene.background_depth_m is not None:
        raw = foreground_from_background(prep.depth_m, scene.background_depth_m,
                                         params.background_threshold_m, params.background_margin_px)
        method = "background"
        if inputs.workspace_mask is not None:  # the bin of the empty-bin image: not outside it
            raw &= inputs.workspace_mask
    elif inputs.workspace_mask is not None:
        raw, method = inputs.workspace_mask & ~prep.large_holes, "workspace"
    else:
        raw = foreground_from_planes(inputs.geometry.points_m, inputs.geometry.normals,
                                     ~prep.large_holes, params)
        method = "planes"
    return _clean_mask(raw, params.erode_px, params.min_blob_px), method


@dataclass
class AnalyticQuality:
    """Q = (1 - S_Std) * foreground, 0 in large holes (no learning)."""

    params: ForegroundParams = ForegroundParams()
    name: str = "analytic"

    def __post_init__(self) -> None:
        """Refuse invalid foreground parameters before any scene is seen."""
        self.params.validate()

    def predict(self, inputs: QualityInputs) -> np.ndarray:
        """Q (H, W) float32 in [0, 1]."""
        fg, _ = foreground_mask(inputs, self.params)
        s_std = inputs.geometry.s_std
        if s_std.dtype != np.float32:
            q = (1.0 - s_std) * fg * ~inputs.prep.large_holes
            return q.astype(np.float32)
        # in place, the same float32 values: q * fg * ~holes = q * (fg & ~holes), as 0 * 0 = 0
        fg &= ~inputs.prep.large_holes
        q = np.subtract(np.float32(1.0), s_std)
        np.multiply(q, fg, out=q)
        return q


#: A note when the learnt Q marks less than this fraction of the area the analytic Q marks ...
TRANSFER_RATIO = 0.2
#: ... and the analytic Q marks at least this many graspable areas' worth (each
#: ``min_cluster_area_mm2`` at the scene's working scale): an empty bin says nothing.
TRANSFER_MIN_AREAS = 3.0


def transfer_check(q: np.ndarray, inputs: QualityInputs, threshold: float,
                   min_area_mm2: float = 150.0) -> tuple[str | None, np.ndarray | None]:
    """Does a learnt Q (H, W) mark far less graspable area (Q >= ``threshold``) than the
    analytic Q on the same inputs, both inside the workspace mask: a camera or cell unlike the
    network's training data?

    Areas are compared as pixel counts inside the workspace (the whole view without one), so
    the check does not depend on how much of the view the bin fills; the analytic Q must mark
    at least :data:`TRANSFER_MIN_AREAS` times ``min_area_mm2`` (mm², at the working scale).
    Returns the note for the user (None when the learnt Q marks enough, or both mark little)
    and the analytic Q it compared with (None when it was not computed: the learnt Q marks at
    least :data:`TRANSFER_RATIO` of the workspace, so it cannot mark less than that share of
    what the analytic Q marks)."""
    ws = inputs.workspace_mask
    ws_px = float(q.size if ws is None else np.count_nonzero(ws))
    net = float(np.count_nonzero(q >= threshold))
    if net >= TRANSFER_RATIO * ws_px:
        return None, None
    qa = AnalyticQuality().predict(inputs)
    if ws is not None:
        np.multiply(qa, ws, out=qa)  # qa is this call's own
    ana = float(np.count_nonzero(qa >= threshold))
    min_px = TRANSFER_MIN_AREAS * min_area_mm2 * inputs.geometry.px_per_mm ** 2
    if ana < min_px or net >= TRANSFER_RATIO * ana:
        return None, qa
    where = "the view" if ws is None else "the workspace"
    return (f"quality: the network marks {net / ws_px:.1%} of {where} graspable, the analytic Q "
            f"{ana / ws_px:.1%}: this camera or cell may be unlike the network's training data"), qa


def transfer_note(q: np.ndarray, inputs: QualityInputs, threshold: float,
                  min_area_mm2: float = 150.0) -> str | None:
    """The note of :func:`transfer_check` with the way out (None when the learnt Q marks
    enough, or both mark little)."""
    note, _ = transfer_check(q, inputs, threshold, min_area_mm2)
    return None if note is None else note + TRANSFER_HINT


#: The way out that :func:`transfer_note` names.
TRANSFER_HINT = ("; compare with --quality analytic or --adapt-norm, or leave --quality auto, "
                 "which fuses both on such a frame (docs: Real scenes)")
