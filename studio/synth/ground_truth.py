"""Ground-truth suction grasp quality from exact geometry (never from the noisy depth).

A pixel is graspable by a single suction cup of radius ``cup_radius_mm`` if the cup-sized disc
around it (radius fx * r / z pixels) lies on ONE visible, opaque, unburied object whose surface
is not too steep, and the exact normals inside the disc are nearly parallel (the cup seals):

    S = sqrt(max(0, 1 - |mean of n over the disc|^2))   (std of unit normals)
    planarity = 1 - (S / max_normal_std)^2              (graspable while S < max_normal_std)
    closeness = 1 - min(1, d / d_max)                   (d = horizontal distance to the COM)
    q = planarity * ((1 - centre_weight) + centre_weight * closeness)   in (0, 1]

d is measured perpendicular to gravity from the object's true centre of mass (the lever arm of
its weight), d_max is the object's largest horizontal extent from it; ``centre_weight`` puts the
emphasis on the distance to the centre, as the paper's evaluation ground truth does. Everything
else scores 0: bin and floor, transparent surfaces, objects lying partly under others (they
cannot be lifted freely), discs that cross an instance border, a depth step or the image border.
Disc tests use a distance transform (any radius per pixel), disc means use ``cv2.filter2D``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..scene_io import Intrinsics

__all__ = ["GraspQualityParams", "ObjectTruth", "QualityTerms", "grasp_quality", "disc_kernel",
           "pixel_points"]


@dataclass(frozen=True)
class GraspQualityParams:
    """Parameters of the ground truth; lengths in mm, angles in degrees."""

    cup_radius_mm: float = 10.0
    max_normal_std: float = 0.25  # normal spread in the disc where a cup stops sealing
    max_tilt_deg: float = 60.0  # steepest surface (normal vs. up) a top-down picker can use
    centre_weight: float = 0.75  # share of the quality that rewards closeness to the COM
    max_covered_fraction: float = 0.01  # objects more covered than this by others score 0
    depth_jump_mm: float = 3.0  # same-object depth step (plus 3 pixel widths) that breaks a seal


@dataclass(frozen=True)
class ObjectTruth:
    """What the ground truth needs to know about one object instance."""

    com_camera_m: np.ndarray  # (3,) centre of mass in the camera frame
    extent_mm: float  # largest horizontal distance of the object's surface from its COM
    excluded: bool = False  # buried (partly under another object) or otherwise not pickable


@dataclass
class QualityTerms:
    """The ground truth and its parts, all (H, W)."""

    quality: np.ndarray  # float32 in [0, 1]
    sealable: np.ndarray  # bool: the disc lies on one candidate surface
    normal_std: np.ndarray  # float32 S over the disc (NaN where not computed)
    distance_mm: np.ndarray  # float32 horizontal distance to the COM (NaN off objects)
    radius_px: np.ndarray  # float32 cup radius in pixels


def disc_kernel(radius_px: float) -> np.ndarray:
    """Normalised disc kernel float32: the pixels whose centre is within ``radius_px``."""
    r = int(math.floor(radius_px))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    k = ((x * x + y * y) <= radius_px * radius_px + 1e-9).astype(np.float32)
    return k / k.sum()


def pixel_points(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points (H, W, 3) float32 of a depth image (metres; NaN where no depth)."""
    H, W = depth_m.shape
    u = (np.arange(W, dtype=np.float32) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(H, dtype=np.float32) - intrinsics.cy) / intrinsics.fy
    z = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, np.nan).astype(np.float32)
    return np.stack([u[None, :] * z, v[:, None] * z, z], -1)


def _borders(ids: np.ndarray, depth_mm: np.ndarray, jump_mm: np.ndarray) -> np.ndarray:
    """Pixels next to a different id or across a depth step larger than ``jump_mm`` (H, W)."""
    out = np.zeros(ids.shape, bool)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        step = (ids[a] != ids[b]) | (np.abs(depth_mm[a] - depth_mm[b]) > np.minimum(jump_mm[a], jump_mm[b]))
        out[a] |= step
        out[b] |= step
    return out


#: Disc radii are quantised to this step (pixels) so that one filter serves many pixels.
RADIUS_STEP_PX = 0.5


def _disc_normal_std(normals: np.ndarray, radius_px: np.ndarray, where: np.ndarray) -> np.ndarray:
    """S = sqrt(1 - |disc mean of n|^2) at pixels ``where`` (radius rounded to RADIUS_STEP_PX)."""
    out = np.full(where.shape, np.nan, np.float32)
    if not where.any():
        return out
    H, W = where.shape
    steps = np.rint(radius_px / RADIUS_STEP_PX).astype(np.int32)
    for step in np.unique(steps[where]):
        r = float(step) * RADIUS_STEP_PX
        sel = where & (steps == step)
        ys, xs = np.nonzero(sel)
        pad = int(math.ceil(r))
        y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, H)
        x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, W)
        crop = np.ascontiguousarray(normals[y0:y1, x0:x1])
        mean = cv2.filter2D(crop, cv2.CV_32F, disc_kernel(r), borderType=cv2.BORDER_REPLICATE)
        s = np.sqrt(np.clip(1.0 - np.einsum("hwc,hwc->hw", mean, mean), 0.0, None))
        local = sel[y0:y1, x0:x1]
        out[y0:y1, x0:x1][local] = s[local]
    return out


def _check_shapes(depth_m: np.ndarray, normals: np.ndarray, instances: np.ndarray,
                  transparent: np.ndarray) -> None:
    """Raise ValueError naming the array, the expected and the actual shape."""
    if depth_m.ndim != 2:
        raise ValueError(f"depth_m: expected shape (H, W), got {depth_m.shape}")
    H, W = depth_m.shape
    for name, arr, shape in (("normals_camera", normals, (H, W, 3)), ("instances", instances, (H, W)),
                             ("transparent", transparent, (H, W))):
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")


def grasp_quality(depth_m: np.ndarray, normals_camera: np.ndarray, instances: np.ndarray,
                  transparent: np.ndarray, intrinsics: Intrinsics, objects: dict[int, ObjectTruth],
                  up_camera: np.ndarray, params: GraspQualityParams | None = None) -> QualityTerms:
    """Ground-truth grasp quality (H, W) from exact depth (m), unit normals facing the camera
    (H, W, 3, camera frame), instance ids (0 = background), a transparency mask, per-object
    truths and the up direction (against gravity) in the camera frame. Instance ids without
    an entry in ``objects`` are not pickable."""
    p = params or GraspQualityParams()
    _check_shapes(depth_m, normals_camera, instances, transparent)
    H, W = depth_m.shape
    finite = np.isfinite(depth_m) & (depth_m > 0)
    depth_mm = np.where(finite, depth_m * 1000.0, 0.0).astype(np.float32)
    f_px = math.sqrt(intrinsics.fx * intrinsics.fy)
    radius_px = np.where(finite, f_px * p.cup_radius_mm / np.maximum(depth_mm, 1e-3), 0.0).astype(np.float32)
    ids = np.where(finite, instances, 0).astype(np.int32)
    n_ids = int(max(ids.max(initial=0), max(objects, default=0))) + 1
    usable = np.zeros(n_ids, bool)
    for i, obj in objects.items():
        usable[i] = not obj.excluded
    up = np.asarray(up_camera, np.float32) / float(np.linalg.norm(up_camera))
    cos_tilt = np.einsum("hwc,c->hw", normals_camera, up)
    candidate = (ids > 0) & usable[ids] & ~transparent & (cos_tilt >= math.cos(math.radians(p.max_tilt_deg)))
    # A disc seals only within one candidate region: no border, no depth step, not off-image.
    jump_mm = p.depth_jump_mm + 3.0 * depth_mm / f_px  # a steep but smooth surface is no step
    label = np.where(candidate, ids, -1)
    blocked = ~candidate | _borders(label, depth_mm, jump_mm)
    blocked[0, :] = blocked[-1, :] = True
    blocked[:, 0] = blocked[:, -1] = True
    free = cv2.distanceTransform((~blocked).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    radius_q = np.rint(radius_px / RADIUS_STEP_PX) * RADIUS_STEP_PX  # the filtered disc
    sealable = candidate & (free > np.maximum(radius_px, radius_q))
    normal_std = _disc_normal_std(np.ascontiguousarray(normals_camera, np.float32), radius_px, sealable)
    planarity = np.where(sealable, np.clip(1.0 - (normal_std / p.max_normal_std) ** 2, 0.0, 1.0), 0.0)
    # Horizontal distance to the centre of mass, relative to the object's extent.
    com = np.zeros((n_ids, 3), np.float32)
    extent = np.ones(n_ids, np.float32)
    for i, obj in objects.items():
        com[i], extent[i] = obj.com_camera_m, max(obj.extent_mm, 1e-3)
    pts = pixel_points(np.where(finite, depth_m, 0.0), intrinsics)
    rel = pts - com[ids]
    horiz = rel - np.einsum("hwc,c->hw", rel, up)[..., None] * up
    horiz_mm = np.sqrt(np.einsum("hwc,hwc->hw", horiz, horiz)) * 1000.0
    distance_mm = np.where(ids > 0, horiz_mm, np.nan).astype(np.float32)
    closeness = 1.0 - np.clip(np.nan_to_num(distance_mm, nan=0.0) / extent[ids], 0.0, 1.0)
    w = p.centre_weight
    quality = np.where(planarity > 0, planarity * ((1.0 - w) + w * closeness), 0.0).astype(np.float32)
    return QualityTerms(quality, sealable, normal_std, distance_mm, radius_px)
