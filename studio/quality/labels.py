"""Automatic training labels for the quality network (paper Sec. IV-B, Eq. 1).

    L_Std  = 1 - S_Std
    M      = object pixels: instances.png > 0 where present, else depth background subtraction
             against background_depth.png (the paper's M_bg > 0); never inside large depth holes.
             With instances, two rules beyond the paper leave out objects that cannot be picked
             freely: objects lying partly under a neighbour (a synthetic scene's own record of
             its stack, else a nearer instance across the mask border) and objects whose
             depth is mostly unmeasured (transparent, black); their pixels get L = 0 and
             count as background in the loss
    C_k    = clusters of graspable surface: connected parts of {M and L_Std >= graspable_l_std},
             split at instance borders (instances) or at depth steps (background subtraction)
    L_Dist = 1 - d / d_max(k) on cluster k, d = 3-D distance (mm) of the pixel's point from the
             cluster's mean point, d_max(k) the largest such distance in the cluster; 0 elsewhere
    L      = w_Std * L_Std + w_Dist * L_Dist  on M,  0 elsewhere           (Eq. 1)

Optionally (``truth_weight`` w > 0, synthetic scenes, beyond the paper) L = max(L, w * GT) on
M, GT the scene's exact-geometry quality_gt.png: a flat surface that the sensor's noise
roughens in S_Std keeps a high label.

The paper calls its L_Dist "unnormalised" in contrast to the plane-fitting residual of Jiang et
al.; it leaves open how a distance becomes a score. Here it is scaled per cluster so that every
cluster scores 1 at its centre and 0 at its farthest pixel (an object's size does not change the
label range), which keeps L in [0, 1] with the paper's equal weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import cv2
import numpy as np

from ..errors import StudioError
from ..geometry import Geometry
from ..params.labels import LabelParams
from ..preprocessing import Preprocessed
from ..scene_io import Scene
from .analytic import foreground_from_background

__all__ = ["LabelParams", "Labels", "object_mask", "occluded_instances", "buried_instances",
           "graspable_clusters", "distance_score", "make_labels"]


@dataclass(frozen=True)
class Labels:
    """Labels of one scene; every array (H, W)."""

    label: np.ndarray
    """L of Eq. 1, float32 in [0, max(w)] (0 off objects)."""
    object_mask: np.ndarray
    """M: object pixels (bool), the loss's foreground."""
    l_std: np.ndarray
    """1 - S_Std (float32)."""
    l_dist: np.ndarray
    """Closeness to the cluster centre in [0, 1] (float32, 0 outside clusters)."""
    clusters: np.ndarray
    """Cluster id per pixel (int32, 0 = none)."""
    mask_source: str
    """"instances" or "background"."""


def occluded_instances(ids: np.ndarray, depth_m: np.ndarray, step_mm: float,
                       border_fraction: float, reach_px: int = 2) -> np.ndarray:
    """Bool per instance id (index = id): the object lies partly under a neighbour.

    A border pixel of instance i is covered when, within ``reach_px`` along a row or column, a
    pixel of another instance is nearer by more than ``step_mm``; i is occluded when more than
    ``border_fraction`` of its border pixels are covered. (A taller object standing beside a
    lower one looks the same from above: both count, erring on the side of the top layer.)
    """
    n = int(ids.max(initial=0)) + 1
    z = depth_m.astype(np.float32) * 1000.0
    border = np.zeros(ids.shape, bool)
    covered = np.zeros(ids.shape, bool)
    h, w = ids.shape
    for dy, dx in [(d * sy, d * sx) for d in range(1, reach_px + 1)
                   for sy, sx in ((0, 1), (0, -1), (1, 0), (-1, 0))]:
        ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
        xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
        a, b = ids[ys, xs], ids[yd, xd]
        other = (a > 0) & (b != a)
        border[ys, xs] |= other
        covered[ys, xs] |= other & (b > 0) & (z[yd, xd] < z[ys, xs] - step_mm)
    n_border = np.bincount(ids[border], minlength=n)
    n_covered = np.bincount(ids[covered], minlength=n)
    out = n_covered > border_fraction * np.maximum(n_border, 1)
    out[0] = False
    return out


def buried_instances(meta: Mapping[str, Any], n: int) -> np.ndarray | None:
    """Bool per instance id (index = id, ``n`` ids) from scene.json ``objects[].buried``.

    None unless every id 1..n-1 has a boolean flag: a synthetic scene records which objects lie
    partly under others (its generator knows the physical stack), which no depth image shows
    reliably; real or converted scenes have no such record and use the border rule instead.
    """
    flags: dict[int, bool] = {}
    for obj in meta.get("objects") or ():
        if isinstance(obj, Mapping) and isinstance(obj.get("id"), int) \
                and isinstance(obj.get("buried"), bool):
            flags[obj["id"]] = obj["buried"]
    if n <= 1 or any(i not in flags for i in range(1, n)):
        return None
    out = np.zeros(n, bool)
    out[1:] = [flags[i] for i in range(1, n)]
    return out


def object_mask(scene: Scene, prep: Preprocessed, params: LabelParams = LabelParams()) -> tuple[np.ndarray, str]:
    """M (H, W) bool: object pixels from instances.png (> 0), else background subtraction.

    With instances, objects lying partly under others (``exclude_occluded``) and objects whose
    depth is mostly unmeasured (``max_unmeasured_fraction``) are left out: they are not pickable.
    """
    if scene.instances is not None:
        ids = np.asarray(scene.instances)
        n = int(ids.max(initial=0)) + 1
        bad = np.zeros(n, bool)
        if params.max_unmeasured_fraction < 1:
            total = np.bincount(ids.ravel(), minlength=n)
            unmeasured = np.bincount(ids[~prep.measured], minlength=n)
            bad |= unmeasured > params.max_unmeasured_fraction * np.maximum(total, 1)
        if params.exclude_occluded:
            recorded = (buried_instances(scene.meta, n) if params.occlusion_truth == "scene"
                        else None)
            bad |= recorded if recorded is not None else occluded_instances(
                ids, prep.depth_m, params.occlusion_step_mm, params.occluded_border_fraction)
        bad[0] = True
        m = ~bad[ids]
        source = "instances"
    elif scene.background_depth_m is not None:
        m = foreground_from_background(prep.depth_m, scene.background_depth_m,
                                       params.background_threshold_m, params.background_margin_px)
        source = "background"
    else:
        raise StudioError("labels need instances.png or background_depth.png to tell objects "
                          "from the bin", file=scene.path, field="instances/background_depth",
                          expected="instances.png or background_depth.png", actual="neither")
    return m & ~prep.large_holes, source


def _instance_borders(ids: np.ndarray) -> np.ndarray:
    """Pixels with a 4-neighbour of another id (H, W) bool."""
    out = np.zeros(ids.shape, bool)
    dv = ids[1:, :] != ids[:-1, :]
    dh = ids[:, 1:] != ids[:, :-1]
    out[1:, :] |= dv
    out[:-1, :] |= dv
    out[:, 1:] |= dh
    out[:, :-1] |= dh
    return out


def _depth_step_pixels(depth_m: np.ndarray, step_mm: float) -> np.ndarray:
    """Pixels with a 4-neighbour whose depth differs by more than ``step_mm`` (H, W) bool."""
    z = depth_m.astype(np.float32) * 1000.0
    out = np.zeros(z.shape, bool)
    dv = np.abs(z[1:, :] - z[:-1, :]) > step_mm
    dh = np.abs(z[:, 1:] - z[:, :-1]) > step_mm
    out[1:, :] |= dv
    out[:-1, :] |= dv
    out[:, 1:] |= dh
    out[:, :-1] |= dh
    return out


def graspable_clusters(graspable: np.ndarray, cut: np.ndarray, min_px: int) -> np.ndarray:
    """Connected (4-neighbour) parts of ``graspable & ~cut`` with >= ``min_px`` pixels: ids (H, W) int32."""
    mask = (graspable & ~cut).astype(np.uint8)
    n, ids, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    keep = stats[:, cv2.CC_STAT_AREA] >= max(1, min_px)
    keep[0] = False
    remap = np.where(keep, np.cumsum(keep), 0).astype(np.int32)
    return remap[ids]


def distance_score(clusters: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """L_Dist (H, W) float32: 1 - d / d_max per cluster, d = |p - mean p| in mm; 0 off clusters."""
    if points_m.shape[:2] != clusters.shape or points_m.shape[-1] != 3:
        raise StudioError("points and clusters disagree in shape", field="points_m",
                          expected=clusters.shape + (3,), actual=points_m.shape)
    n = int(clusters.max(initial=0)) + 1
    out = np.zeros(clusters.shape, np.float32)
    if n == 1:
        return out
    sel = clusters > 0
    ids = clusters[sel]
    pts = points_m[sel].astype(np.float64) * 1000.0
    count = np.bincount(ids, minlength=n).astype(np.float64)
    centre = np.stack([np.bincount(ids, pts[:, i], minlength=n) for i in range(3)], 1)
    centre /= np.maximum(count, 1)[:, None]
    d = np.linalg.norm(pts - centre[ids], axis=1)
    d_max = np.zeros(n)
    np.maximum.at(d_max, ids, d)
    score = np.where(d_max[ids] > 0, 1.0 - d / np.maximum(d_max[ids], 1e-12), 1.0)
    out[sel] = score.astype(np.float32)
    return out


def make_labels(scene: Scene, prep: Preprocessed, geometry: Geometry,
                params: LabelParams = LabelParams()) -> Labels:
    """The labels L of Eq. 1 for a scene with its pre-processed depth and geometry."""
    params.validate()
    if geometry.s_std.shape != scene.shape:
        raise StudioError("geometry and scene sizes differ", field="s_std",
                          expected=scene.shape, actual=geometry.s_std.shape)
    m, source = object_mask(scene, prep, params)
    l_std = (1.0 - geometry.s_std).astype(np.float32)
    graspable = m & (l_std >= params.graspable_l_std)
    if source == "instances":
        ids = np.where(m, scene.instances, 0)
        cut = _instance_borders(ids)
    else:
        cut = _depth_step_pixels(prep.depth_m, params.depth_step_mm)
    clusters = graspable_clusters(graspable, cut, params.min_cluster_px)
    l_dist = distance_score(clusters, geometry.points_m)
    label = np.where(m, params.w_std * l_std + params.w_dist * l_dist, 0.0).astype(np.float32)
    if params.truth_weight > 0:
        label = _with_truth(label, m, scene, params.truth_weight)
    return Labels(label, m, l_std, l_dist, clusters, source)


def _with_truth(label: np.ndarray, m: np.ndarray, scene: Scene, w: float) -> np.ndarray:
    """max(L, w * GT) on the object mask ``m`` (0 elsewhere); GT is the scene's
    ``quality_gt.png`` (exact-geometry quality in [0, 1], synthetic scenes only)."""
    if scene.quality_gt is None:
        raise StudioError("labels with truth_weight > 0 need the scene's quality_gt.png "
                          "(synthetic scenes from `studio synth`)",
                          file=None if scene.path is None else scene.path / "quality_gt.png",
                          field="truth_weight", actual=w)
    gt = np.clip(np.nan_to_num(scene.quality_gt.astype(np.float32)), 0.0, 1.0)
    return np.where(m, np.maximum(label, w * gt), 0.0).astype(np.float32)
