"""The workspace: the support plane, and a bin or a region of interest, in the camera frame.

Camera frame = OpenCV (x right, y down, z forward), metres. The support plane is ``n . p + d = 0``
with the unit normal ``n`` pointing towards the camera (``d > 0``); the height of a point above
it is ``n . p + d``. A box (a bin's inner volume or a region of interest) has its own frame
``T_camera_box`` (box -> camera): origin at the centre of its floor, z up (along the support
normal), x along its length. A bin is such a box whose four side faces are walls of a given
thickness; a region of interest has no walls. An image polygon (pixels) restricts the view
instead of, or as well as, a box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..errors import StudioError
from ..params.stages import WorkspaceParams
from .empty import above_empty

__all__ = ["Plane", "Box", "Workspace", "WorkspaceParams", "support_height", "support_surface",
           "smooth_normals", "pixels_per_mm", "image_scale", "outline_points", "drop_narrow",
           "drop_rims", "drop_frames", "steep_surfaces"]

#: Most scale bands (openings) of the rim test: a view spanning more than 1.25^12 = 15x in depth
#: gets wider bands.
MAX_SCALE_BANDS = 12
#: Leftovers of a dropped rim smaller than (this x the rim width)^2 are its corners.
REMNANT_FACTOR = 1.5
#: Largest size of a bin or box side (m): anything larger is a unit mistake.
MAX_SIDE_M = 20.0


@dataclass(frozen=True)
class Plane:
    """A plane n . p + d = 0 in the camera frame; n a unit vector towards the camera (d > 0)."""

    normal: tuple[float, float, float]
    d: float

    def height(self, points_m: np.ndarray) -> np.ndarray:
        """Signed height of points (..., 3) above the plane (m; > 0 on the camera's side)."""
        return points_m @ np.asarray(self.normal, points_m.dtype if points_m.dtype.kind == "f"
                                     else np.float64) + self.d

    @staticmethod
    def make(normal: np.ndarray, d: float) -> "Plane":
        """A plane from any normal and offset: normalised and turned towards the camera."""
        n = np.asarray(normal, np.float64)
        s = float(np.linalg.norm(n))
        if not (math.isfinite(s) and s > 1e-9 and math.isfinite(d)):
            raise StudioError("plane normal must be a finite non-zero vector", field="normal",
                              actual=[float(x) for x in n])
        n, d = n / s, float(d) / s
        if d < 0:
            n, d = -n, -d
        return Plane((float(n[0]), float(n[1]), float(n[2])), d)


@dataclass(frozen=True)
class Box:
    """An oriented box standing on its floor: pose (box -> camera) and inner size (m)."""

    T_camera_box: np.ndarray = field(repr=False)
    """4x4 rigid transform; box frame: origin at the floor centre, z up, x along the length."""
    size_m: tuple[float, float, float]
    """Inner length (x), width (y) and height (z) in metres."""
    wall_thickness_m: float = 0.0
    """Thickness of the four side walls (m); 0 = a region of interest without walls."""

    @property
    def is_bin(self) -> bool:
        """True if the box has walls (a bin), False for a region of interest."""
        return self.wall_thickness_m > 0

    def to_box(self, points_m: np.ndarray) -> np.ndarray:
        """Points (..., 3) in the camera frame expressed in the box frame (m)."""
        T = np.linalg.inv(self.T_camera_box)
        return points_m @ T[:3, :3].T.astype(points_m.dtype) + T[:3, 3].astype(points_m.dtype)

    def contains(self, points_m: np.ndarray, margin_m: float = 0.0,
                 open_top: bool = True) -> np.ndarray:
        """Points (..., 3, camera frame) inside the box shrunk by ``margin_m`` at the sides; with
        ``open_top`` anything above the box counts as inside (objects stick out of bins)."""
        q = self.to_box(points_m)
        hx, hy = 0.5 * self.size_m[0] - margin_m, 0.5 * self.size_m[1] - margin_m
        inside = (np.abs(q[..., 0]) <= hx) & (np.abs(q[..., 1]) <= hy) & (q[..., 2] >= -margin_m)
        return inside if open_top else inside & (q[..., 2] <= self.size_m[2])

    def walls(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The four walls as boxes (T_camera_wall 4x4, half extents (3,) m), centred frames."""
        if not self.is_bin:
            return []
        L, W, H = self.size_m
        t = self.wall_thickness_m
        out = []
        for cx, cy, hx, hy in ((0.5 * (L + t), 0.0, 0.5 * t, 0.5 * W + t),
                               (-0.5 * (L + t), 0.0, 0.5 * t, 0.5 * W + t),
                               (0.0, 0.5 * (W + t), 0.5 * L, 0.5 * t),
                               (0.0, -0.5 * (W + t), 0.5 * L, 0.5 * t)):
            T = np.eye(4)
            T[:3, 3] = (cx, cy, 0.5 * H)
            out.append((self.T_camera_box @ T, np.array([hx, hy, 0.5 * H])))
        return out


def pixels_per_mm(points_m: np.ndarray, valid: np.ndarray) -> float:
    """Image scale of an ordered cloud (H, W, 3; m): pixels per mm across the view, from the
    median step in x between horizontally neighbouring valid pixels (z / fx; the depth noise
    in the step is signed and cancels in the median)."""
    both = valid[:, 1:] & valid[:, :-1]
    if not both.any():
        return 1.0
    med = float(np.median((points_m[:, 1:, 0] - points_m[:, :-1, 0])[both]))
    return 1.0 / (1000.0 * med) if med > 1e-7 else 1.0


def image_scale(points_m: np.ndarray, valid: np.ndarray, px_per_mm: float) -> np.ndarray:
    """Each pixel's image scale relative to ``px_per_mm`` (H, W): how many times larger a
    millimetre looks at the pixel's own depth, fx / (1000 z) / px_per_mm (1 where invalid).
    1 / fx is the step of x / z between horizontal neighbours, exact for a pinhole camera."""
    both = valid[:, 1:] & valid[:, :-1]
    out = np.ones(valid.shape, np.float32)
    if not both.any() or px_per_mm <= 0:
        return out
    z = np.where(valid, points_m[..., 2], 1.0).astype(np.float64)
    ray = np.where(valid, points_m[..., 0], 0.0) / np.maximum(z, 1e-9)
    inv_fx = float(np.median((ray[:, 1:] - ray[:, :-1])[both]))
    if inv_fx <= 0:
        return out
    ok = valid & (z > 1e-6)
    out[ok] = 1.0 / (1000.0 * z[ok] * inv_fx * px_per_mm)
    return out


def drop_narrow(mask: np.ndarray, width_px: float) -> np.ndarray:
    """The parts of a mask (H, W bool) at least ``width_px`` wide: a morphological opening with
    a disc of that diameter (nothing changes below 2 px)."""
    d = int(round(width_px))
    if d < 2:
        return mask
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d | 1, d | 1))
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, disc).astype(bool)


def _pieces(mask: np.ndarray, min_length_px: float):
    """The 8-connected parts of a mask whose bounding box could hold ``min_length_px``: per
    part its box slices, its pixels in that box (bool) and its area (px)."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    for k in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[k])
        if math.hypot(w, h) >= min_length_px:
            box = (slice(y, y + h), slice(x, x + w))
            yield box, labels[box] == k, area


def outline_points(region: np.ndarray) -> np.ndarray:
    """The (N, 2) int32 pixel points (x, y) of a region's outer contours (bool H x W): they hold
    the vertices of the convex hull of all its pixels, so hulls and minimum-area rectangles of
    the region need only these."""
    contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    return np.concatenate(contours).reshape(-1, 2) if contours else np.zeros((0, 2), np.int32)


def _long_side(pts: np.ndarray) -> float:
    """The longer side (px) of the minimum-area rectangle of a part's outline points (N, 2)."""
    if not len(pts):
        return 0.0
    (_, _), (a, b), _ = cv2.minAreaRect(pts)
    return max(a, b)


def _piece_scale(scale: np.ndarray | None, box: tuple[slice, slice], piece: np.ndarray) -> float:
    """A part's own image scale: the median of ``scale`` over its pixels (1 without a map)."""
    return 1.0 if scale is None else float(np.median(scale[box][piece]))


def _smallest_scale(scale: np.ndarray | None, mask: np.ndarray) -> float:
    """The smallest image scale over a mask (1 without a map): a part's length test at its own
    scale asks at least this times the reference length, so shorter parts can be skipped."""
    return 1.0 if scale is None or not mask.any() else min(1.0, float(np.min(scale[mask])))


def _thin_parts(mask: np.ndarray, max_width_px: float, scale: np.ndarray | None,
                band: float = 1.25) -> np.ndarray | None:
    """The pixels of a mask (H, W bool) that an opening with a disc of ``max_width_px`` removes,
    the disc taken at each pixel's own scale: the mask is opened once per band of ``scale``
    (bands ``band`` apart, at most ``MAX_SCALE_BANDS``, from its 1st to its 99th percentile over
    the mask) and each pixel keeps its band's answer. Bands whose disc is below 4 px keep their
    pixels; None when every band's does (the image is too coarse to tell a rim from the border
    of an object). Openings by Euclidean distance transforms (erode: farther than r from the
    border; dilate: within r of what remains), whose cost does not grow with the disc."""
    s = np.ones(1) if scale is None or not mask.any() else scale[mask]
    lo, hi = (float(v) for v in np.percentile(s, [1, 99]))
    band = max(band, (hi / lo) ** (1.0 / MAX_SCALE_BANDS))  # a deep view: wider bands
    n = max(1, int(math.ceil(math.log(max(hi / lo, 1.0)) / math.log(band) - 1e-9)))
    edges = lo * band ** np.arange(n + 1)
    widths = [max_width_px * (1.0 if scale is None else math.sqrt(edges[k] * edges[k + 1]))
              for k in range(n)]
    if int(round(max(widths))) < 4:
        return None
    m8 = mask.astype(np.uint8)
    inside = cv2.distanceTransform(m8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    which = (np.zeros(mask.shape, np.int64) if scale is None else
             np.clip(np.searchsorted(edges, scale, side="right") - 1, 0, n - 1))
    out = np.zeros_like(mask)
    for k, w in enumerate(widths):
        sel = mask & (which == k)
        if int(round(w)) < 4 or not sel.any():
            continue
        r = 0.5 * int(round(w))
        core = (inside > r).astype(np.uint8)  # erosion by the disc
        opened = cv2.distanceTransform(1 - core, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) <= r
        out |= sel & ~opened
    return out


def drop_rims(mask: np.ndarray, max_width_px: float, min_length_px: float,
              scale: np.ndarray | None = None) -> np.ndarray:
    """A mask (H, W bool) without its long thin parts: the parts that an opening with a disc
    of ``max_width_px`` removes, where they form a connected piece at least ``min_length_px``
    long (the longer side of its minimum-area rectangle) and their small leftovers (corners,
    :func:`_drop_remnants`), then without its frames (:func:`drop_frames`, up to 3 x
    ``max_width_px`` wide). A rim touching objects goes, the objects stay. Below 4 px of rim
    width the image is too coarse to tell a rim from the border of an object: nothing changes.

    ``scale`` (H, W), optional: each pixel's image scale relative to the one the pixel sizes
    refer to (reference depth / the pixel's depth). A rim nearer the camera than the reference
    looks wider and longer: the opening takes each pixel's own scale (:func:`_thin_parts`),
    and each piece is measured at its own (median) scale, its width by the mask's distance
    transform.
    """
    thin = _thin_parts(mask, max_width_px, scale)
    if thin is None:
        return mask
    out = mask.copy()
    dist = None if scale is None else cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
    for box, piece, _ in _pieces(thin, min_length_px * _smallest_scale(scale, thin)):
        s = _piece_scale(scale, box, piece)
        if dist is not None and 2 * float(np.percentile(dist[box][piece], 90)) > max_width_px * s:
            continue  # wider than a rim at its own depth (cut at a band's edge)
        if _long_side(outline_points(piece)) >= min_length_px * s:
            out[box][piece] = False
    out = _drop_remnants(out, mask & ~out, max_width_px, scale)
    return drop_frames(out, 3 * max_width_px, min_length_px, scale=scale)


def _drop_remnants(mask: np.ndarray, dropped: np.ndarray, max_width_px: float,
                   scale: np.ndarray | None) -> np.ndarray:
    """A mask (H, W bool) without the small leftovers of its dropped rims: parts touching a
    dropped pixel whose area is below (``REMNANT_FACTOR`` x ``max_width_px``)^2 px at their own
    scale (a rim's corner, wider than its straight runs)."""
    if not dropped.any():
        return mask
    near = cv2.dilate(dropped.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    out = mask.copy()
    for k in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[k])
        box = (slice(y, y + h), slice(x, x + w))
        piece = labels[box] == k
        if not near[box][piece].any():
            continue
        s = _piece_scale(scale, box, piece)
        if area < (REMNANT_FACTOR * max_width_px * s) ** 2:
            out[box][piece] = False
    return out


def drop_frames(mask: np.ndarray, max_width_px: float, min_length_px: float,
                max_solidity: float = 0.35, scale: np.ndarray | None = None) -> np.ndarray:
    """A mask (H, W bool) without its frames: connected parts that are thin (90 % of their
    pixels nearer than ``max_width_px / 2`` to their border), long (minimum-area rectangle at
    least ``min_length_px``) and hollow (area at most ``max_solidity`` of their convex hull):
    the rim of a bin seen whole, or three sides of it, also with a small object touching it.
    ``scale`` as in :func:`drop_rims`: each part's sizes are taken at its own scale."""
    if not mask.any():
        return mask
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
    out = mask.copy()
    for box, piece, area in _pieces(mask, min_length_px * _smallest_scale(scale, mask)):
        s = _piece_scale(scale, box, piece)
        if area < 10 or 2 * float(np.percentile(dist[box][piece], 90)) > max_width_px * s:
            continue
        pts = outline_points(piece)
        if _long_side(pts) >= min_length_px * s and area <= max_solidity * cv2.contourArea(
                cv2.convexHull(pts)):
            out[box][piece] = False
    return out


def steep_surfaces(normals: np.ndarray, plane: Plane, max_tilt_deg: float,
                   points_m: np.ndarray | None = None) -> np.ndarray:
    """Pixels (H, W bool) whose surface is tilted more than ``max_tilt_deg`` from the plane's
    normal, by the pixel's own normal, majority-voted over 5 x 5 pixels against noise. With
    ``points_m`` (H, W, 3, camera frame, m) a surface that faces the camera within
    ``max_tilt_deg`` of its line of sight is not steep: the gripper can come along that ray."""
    cos_max = math.cos(math.radians(max_tilt_deg))
    n = np.asarray(plane.normal, normals.dtype)
    steep = normals @ n < cos_max
    if points_m is not None:
        dist = np.linalg.norm(points_m, axis=-1)
        facing = -np.einsum("hwc,hwc->hw", normals, points_m) >= cos_max * dist
        steep &= ~facing
    return cv2.medianBlur(steep.astype(np.uint8) * 255, 5) > 127


def smooth_normals(normals: np.ndarray, valid: np.ndarray, window_frac: float = 0.02) -> np.ndarray:
    """Unit normals (H, W, 3) averaged over a box of ``window_frac`` of the shorter image side
    (at least 5 px) among valid pixels: the large-scale surface orientation, steady under the
    axial noise of short-baseline and time-of-flight cameras. Invalid pixels keep zeros."""
    h, w = valid.shape
    k = max(5, int(round(window_frac * min(h, w))) | 1)
    src = normals if valid.all() else np.where(valid[..., None], normals, np.float32(0))
    acc = cv2.blur(np.ascontiguousarray(src, np.float32), (k, k), borderType=cv2.BORDER_REPLICATE)
    norm = np.sqrt(acc[..., 0] ** 2 + acc[..., 1] ** 2 + acc[..., 2] ** 2)
    small = norm <= 1e-6
    acc /= np.maximum(norm, np.float32(1e-6))[..., None]
    acc[small | ~valid] = 0.0
    return acc


def support_height(plane: Plane, points_m: np.ndarray, normals: np.ndarray, valid: np.ndarray,
                   band_m: float = 0.03, max_samples: int = 20000) -> np.ndarray:
    """Height (m) of points (H, W, 3) above the support surface: the plane refined by a smooth
    quadratic correction fitted to the visible support (points within ``band_m`` of the plane
    whose normal agrees within 20 degrees), so that a warped floor or a depth bias of the
    sensor does not read as objects. Without enough support points: the plane's height."""
    return support_surface(plane, points_m, normals, valid, band_m, max_samples)[0]


def support_surface(plane: Plane, points_m: np.ndarray, normals: np.ndarray, valid: np.ndarray,
                    band_m: float = 0.03, max_samples: int = 20000) -> tuple[np.ndarray, float]:
    """:func:`support_height` and the measured noise of the support surface: the robust
    standard deviation (1.4826 x MAD, metres) of its points about the refined surface; 0 when
    too few support points are visible to tell."""
    h = plane.height(points_m).astype(np.float64)
    n = np.asarray(plane.normal, np.float64)
    near = valid & (np.abs(h) < band_m) & (np.abs(normals @ n.astype(normals.dtype)) > 0.94)
    idx = np.flatnonzero(near.ravel())
    if len(idx) < 500:
        return h, 0.0
    if len(idx) > max_samples:
        idx = idx[:: len(idx) // max_samples + 1]
    e1 = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    flat = points_m.reshape(-1, 3).astype(np.float64)

    def design(p: np.ndarray) -> np.ndarray:
        a, b = p @ e1, p @ e2
        return np.stack([np.ones_like(a), a, b, a * a, a * b, b * b], 1)

    A, y = design(flat[idx]), h.ravel()[idx]
    keep = np.ones(len(y), bool)
    coef = np.zeros(6)
    for _ in range(3):  # robust refit: drop points far from the surface (objects on it)
        coef = np.linalg.lstsq(A[keep], y[keep], rcond=None)[0]
        r = y - A @ coef
        sigma = 1.4826 * float(np.median(np.abs(r[keep]))) + 1e-4
        keep = np.abs(r) < 2.5 * sigma
        if keep.sum() < 100:
            return h, 0.0
    a, b = flat @ e1, flat @ e2  # the fitted quadratic at every pixel, without a design matrix
    corr = coef[0] + a * (coef[1] + coef[3] * a + coef[4] * b) + b * (coef[2] + coef[5] * b)
    return h - np.clip(corr, -band_m, band_m).reshape(h.shape), sigma


@dataclass(frozen=True)
class Workspace:
    """Where objects can be: above the support plane, inside the bin / box and the polygon."""

    plane: Plane | None = None
    box: Box | None = None
    polygon_px: tuple[tuple[float, float], ...] | None = None
    """Image polygon (u, v) in pixels of the scene's captured resolution."""
    source: str = "none"
    """Where it came from: a file path, "auto" (estimated) or "none"."""
    notes: tuple[str, ...] = ()
    """What the estimate decided, for the user (e.g. which plane is the support)."""

    @property
    def empty(self) -> bool:
        """True if nothing restricts the scene."""
        return self.plane is None and self.box is None and self.polygon_px is None

    def with_source(self, source: str) -> "Workspace":
        """A copy with another ``source``."""
        return replace(self, source=source)

    def too_steep(self, normals: np.ndarray, params: WorkspaceParams = WorkspaceParams(),
                  points_m: np.ndarray | None = None) -> np.ndarray | None:
        """Pixels (H, W) bool whose surface is tilted more than ``params.max_tilt_deg`` from the
        support plane's normal, the direction a gripper comes from (no cup seals there), and,
        with ``points_m`` (H, W, 3, camera frame) and ``params.camera_approach``, from the
        camera's line of sight too; None without a support plane or with the limit at 90
        degrees."""
        if self.plane is None or params.max_tilt_deg >= 90:
            return None
        return steep_surfaces(normals, self.plane, params.max_tilt_deg,
                              points_m if params.camera_approach else None)

    def mask(self, points_m: np.ndarray, normals: np.ndarray, valid: np.ndarray,
             params: WorkspaceParams = WorkspaceParams(), scale_uv: float = 1.0,
             background_m: np.ndarray | None = None) -> np.ndarray:
        """Pixels (H, W) bool whose points lie in the workspace: above the support surface,
        inside the bin (off its walls) or region, and inside the polygon. Object pixels stay in
        it however steep their surface (:meth:`too_steep` judges the approach).

        ``points_m`` is the ordered cloud (H, W, 3, camera frame) and ``normals`` its unit
        normals; invalid pixels are False; the support surface is the plane refined by
        :func:`support_height`, or where ``background_m`` (the empty-bin depth, m, 0 = none)
        measured it, the empty bin itself (:func:`above_empty`; long thin parts are dropped as
        rims only where it did not);
        ``scale_uv`` maps the polygon's captured pixels to this image (working / captured).
        """
        keep = valid.copy()
        if self.plane is not None:
            h, noise = support_surface(self.plane, points_m, smooth_normals(normals, valid),
                                       valid)
            above = h > params.support_margin(noise)
            if background_m is not None:
                seen = np.isfinite(background_m) & (background_m > 0)
                above = np.where(seen, above_empty(points_m[..., 2], background_m, valid,
                                                   params), above)
            keep &= above
        if self.box is not None:
            margin = params.wall_margin_m if self.box.is_bin else 0.0
            keep &= self.box.contains(points_m, margin)
        if self.polygon_px is not None:
            poly = np.round(np.asarray(self.polygon_px, np.float64) * scale_uv).astype(np.int32)
            m = np.zeros(valid.shape, np.uint8)
            cv2.fillPoly(m, [poly], 1)
            keep &= m.astype(bool)
        ppmm = pixels_per_mm(points_m, valid)
        if params.min_width_mm > 0:
            keep = drop_narrow(keep, params.min_width_mm * ppmm)
        if self.plane is not None and params.rim_width_mm > 0:
            rimless = drop_rims(keep, params.rim_width_mm * ppmm, params.rim_length_mm * ppmm,
                                scale=image_scale(points_m, valid, ppmm))
            # where the empty bin was measured its rims are in that image, not nearer than it:
            # what is nearer there is an object, however long and thin (a flashlight, a tool)
            keep = rimless if background_m is None else np.where(seen, keep, rimless)
        return keep
