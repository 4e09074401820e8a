"""Pixel to pose (paper Sec. V-B): cluster the graspable areas, pick one pixel per cluster near
its centre with the highest O_Q, and build 6-DoF tool poses; sorted by score, top k.

The matching places every footprint at one image scale (in a detection, f / the median depth of
the graspable pixels: :func:`studio.pipeline.footprint_scale`). A grasp lies nearer or farther
than that (a tall object's top, a shelf board's front edge), where the same gripper spans more
or fewer pixels. So with the focal length ``fx_px`` each candidate is scored once more with its
footprint at its own depth (f / z px per mm, :func:`own_scale`): its score, score terms and cup
pixels are those of the gripper as it lands there, and ``min_score`` applies to that score.

Camera frame = OpenCV (x right, y down, z forward), metres. Tool frame: z = approach direction
(-normal, into the surface), x = the footprint's x axis after yaw, y = z cross x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable

import cv2
import numpy as np

from .footprints import Footprint
from .matching import MatchResult, ScoreTerms, score_terms
from .params.stages import PoseParams

__all__ = [
    "PoseParams",
    "Grasp",
    "depth_steps",
    "cluster_graspable",
    "select_grasp_pixels",
    "cluster_candidates",
    "CollisionCheck",
    "tool_rotation",
    "rotation_to_quaternion",
    "quaternion_to_rotation",
    "grasps_from_matches",
    "grasps_top_pixels",
    "grasp_at",
    "own_scale",
]


@dataclass
class Grasp:
    """One grasp: pose in the camera frame, what to activate, and the match that chose it."""

    position: list[float]
    """Tool origin P(u, v) in the camera frame (metres)."""
    quaternion: list[float]
    """Tool orientation (x, y, z, w) in the camera frame."""
    pixel: list[int]
    """(u, v) of the grasp in the image."""
    gripper: str
    activation_group: str
    cups: list[str]
    """Ids of the active cups."""
    yaw_deg: float
    score: float
    """O_Q at the pixel, with the footprint at the grasp's own depth (module docstring)."""
    quality: float
    """Q at the pixel."""
    cluster: int = -1
    """Graspable-area label the grasp was chosen from."""
    cup_pixels: list[list[int]] = field(default_factory=list)
    """(u, v) of each active cup centre, in the order of ``cups``."""
    collision_free: bool | None = None
    """The swept gripper body, cups and approach clear the cloud and bin walls (None: unchecked)."""
    clearance_mm: float | None = None
    """Smallest distance of the swept gripper to the cloud or walls (mm, capped; None: unchecked)."""
    position_base: list[float] | None = None
    """Tool origin in the robot base frame (metres); None without a camera pose (studio.frames)."""
    quaternion_base: list[float] | None = None
    """Tool orientation (x, y, z, w) in the robot base frame; None without a camera pose."""
    pre_grasp: dict[str, Any] | None = None
    """Pre-grasp pose ``approach_mm`` back along the tool z axis: ``position`` / ``quaternion``
    (camera frame) and, with a camera pose, ``position_base`` / ``quaternion_base``."""
    footprint: Footprint | None = field(default=None, repr=False, compare=False)
    """The matched footprint (gripper + activation group); None for a grasp read from JSON."""
    footprint_index: int = -1
    """Index of ``footprint`` in the matching's footprint list."""
    channel: int = -1
    """Index of the matching channel (footprint, yaw) that won at the pixel."""
    terms: ScoreTerms | None = field(default=None, repr=False, compare=False)
    """Every term of ``score`` (A, F_Std, penalty, weight, Q under each cup)."""
    px_per_mm: float | None = field(default=None, repr=False, compare=False)
    """Image scale (px per mm) the footprint was placed at for ``score`` and ``cup_pixels``
    (its own depth, or the matching's scale); None for a grasp read from JSON."""
    payload: Any = field(default=None, compare=False)
    """What the grasp holds (:class:`studio.payload.Payload`: max_kg, holding_force_n,
    com_offset_mm, sealed_cups); None where it was not computed."""

    def scale(self, default: float) -> float:
        """The footprint's image scale (px per mm), or ``default`` where it is unknown."""
        return default if self.px_per_mm is None else self.px_per_mm

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping: the documented grasp keys plus ``score_terms``."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in _NOT_IN_JSON}
        out = {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in out.items()
               if v is not None or k not in _ONLY_WHEN_SET}
        out["cup_pixels"] = [list(map(int, p)) for p in self.cup_pixels]
        if self.terms is not None:
            out["score_terms"] = self.terms.to_dict()
        if self.payload is not None:
            out["payload"] = self.payload.to_dict()
        return out

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation of the tool frame in the camera frame."""
        return quaternion_to_rotation(np.asarray(self.quaternion))


#: Grasp fields that only mean something inside one run (objects, indices into its tables).
_NOT_IN_JSON = frozenset({"footprint", "footprint_index", "channel", "terms", "px_per_mm"})
#: Grasp keys left out of the JSON when unset (no camera pose, no pre-grasp computed).
_ONLY_WHEN_SET = frozenset({"position_base", "quaternion_base", "pre_grasp", "payload"})


_STEP_K = 3
_STEP_GAIN = 0.824  # response of the k=3 second difference of a sigma=1 blurred unit step


def depth_steps(depth_m: np.ndarray, px_per_mm: float, step_mm: float) -> np.ndarray:
    """Pixels at a depth discontinuity higher than ``step_mm`` (bool, H x W).

    The measure is the second difference z[i-3] - 2 z[i] + z[i+3] along rows and columns of the
    depth blurred with sigma = 1 px, divided by its response to a unit step: about the step
    height at an edge between stacked or touching objects, zero on planes however steep.
    ``px_per_mm`` is accepted for a future scale-aware window.
    """
    k = _STEP_K
    z = cv2.GaussianBlur(depth_m.astype(np.float32) * 1000.0, (0, 0), 1.0)
    thr = step_mm * _STEP_GAIN
    edge = np.zeros(z.shape, bool)
    if z.shape[1] > 2 * k:
        edge[:, k:-k] = np.abs(z[:, 2 * k:] - 2 * z[:, k:-k] + z[:, : -2 * k]) > thr
    if z.shape[0] > 2 * k:
        edge[k:-k, :] |= np.abs(z[2 * k:, :] - 2 * z[k:-k, :] + z[: -2 * k, :]) > thr
    # the response peaks 1-2 px either side of the step: close the band across it
    return cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def cluster_graspable(
    quality: np.ndarray, px_per_mm: float, params: PoseParams, depth_m: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Label graspable areas: (labels (H, W) int32, stats (n, 5), distance to area border px).

    Graspable = Q >= cluster_quality, cut at depth discontinuities when ``depth_m`` is given.
    """
    mask = quality >= params.cluster_quality
    if depth_m is not None:
        mask &= ~depth_steps(depth_m, px_per_mm, params.depth_step_mm)
    mask = mask.astype(np.uint8)
    r = int(round(params.split_mm * px_per_mm))
    if r >= 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    min_area = params.min_cluster_area_mm2 * px_per_mm * px_per_mm
    small = stats[:, cv2.CC_STAT_AREA] < min_area
    small[0] = True
    labels = np.where(small[labels], 0, labels).astype(np.int32)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
    return labels, stats, dist


def select_grasp_pixels(
    labels: np.ndarray, stats: np.ndarray, dist: np.ndarray, o_q: np.ndarray,
    measured: np.ndarray, params: PoseParams,
) -> list[tuple[int, int, int]]:
    """Per cluster, the measured pixel near its centre with the highest O_Q: [(v, u, label)].

    The centre is the middle of the cluster's deepest part (pixels at >= 90 % of the largest
    distance to the cluster border: its centre point, or the middle of its ridge); candidates lie within
    ``centre_fraction`` of the equivalent radius sqrt(area / pi) of it (at least 2 px); ties in
    O_Q go to the candidate nearest the centre.
    """
    return [c[0] for c in cluster_candidates(labels, stats, dist, o_q, measured, params, 1)]


def cluster_candidates(
    labels: np.ndarray, stats: np.ndarray, dist: np.ndarray, o_q: np.ndarray,
    measured: np.ndarray, params: PoseParams, per_area: int,
) -> list[list[tuple[int, int, int]]]:
    """Per cluster, up to ``per_area`` candidate pixels [(v, u, label)], best first.

    The first is the pick of :func:`select_grasp_pixels`; the others are the cluster's measured
    pixels with the highest O_Q, on a grid of spacing a quarter of the cluster's equivalent
    radius (at least 2 px) and at least that far from each other: the replacements when the
    first collides.
    """
    out = []
    for k in range(1, stats.shape[0]):
        x0, y0, w, h, area = (int(s) for s in stats[k])
        if area == 0:
            continue
        sl = (slice(y0, y0 + h), slice(x0, x0 + w))
        inside = labels[sl] == k
        if not inside.any():
            continue
        d = np.where(inside, dist[sl], -1.0)
        yy, xx = np.mgrid[0:h, 0:w]
        ridge = d >= 0.9 * d.max()  # the deepest part of the area (a point, or a ridge)
        my, mx = yy[ridge].mean(), xx[ridge].mean()
        k_near = np.argmin(np.where(ridge, (yy - my) ** 2 + (xx - mx) ** 2, np.inf))
        cy, cx = np.unravel_index(int(k_near), d.shape)
        eq_r = math.sqrt(inside.sum() / math.pi)
        rad = max(2.0, params.centre_fraction * eq_r)
        near = inside & ((yy - cy) ** 2 + (xx - cx) ** 2 <= rad * rad)
        cand = near & measured[sl]
        if not cand.any():
            cand = inside & measured[sl]
            if not cand.any():
                continue
        score = np.where(cand, o_q[sl], -1.0)
        # the best score; among (near) equal ones, the pixel nearest the centre
        best = (score >= score.max() - 1e-6) & cand
        d2 = np.where(best, (yy - cy) ** 2 + (xx - cx) ** 2, np.iinfo(np.int64).max)
        v, u = np.unravel_index(int(np.argmin(d2)), d2.shape)
        picks = [(int(v), int(u))]
        if per_area > 1:
            step = max(2, int(round(0.25 * eq_r)))
            grid = np.zeros_like(inside)
            grid[::step, ::step] = True
            others = inside & measured[sl] & grid
            oy, ox = np.nonzero(others)
            order = np.argsort(-o_q[sl][oy, ox], kind="stable")
            for i in order:
                if len(picks) >= per_area:
                    break
                py, px = int(oy[i]), int(ox[i])
                if all((py - a) ** 2 + (px - b) ** 2 >= step * step for a, b in picks):
                    picks.append((py, px))
        out.append([(a + y0, b + x0, k) for a, b in picks])
    return out


def tool_rotation(normal: np.ndarray, yaw_deg: float) -> np.ndarray:
    """Tool rotation [x y z] in the camera frame: z = -normal, x = image yaw direction on the plane."""
    z = -np.asarray(normal, np.float64)
    nz = np.linalg.norm(z)
    z = z / nz if nz > 1e-9 else np.array([0.0, 0.0, 1.0])
    if z[2] < 0:  # approach must point away from the camera
        z = -z
    yaw = math.radians(yaw_deg)
    d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x = d - (d @ z) * z
    if np.linalg.norm(x) < 1e-6:  # surface seen edge-on along the yaw direction
        d = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        x = np.cross(d, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix (w >= 0)."""
    m = np.asarray(R, np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[3] < 0 else qa


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


#: A collision checker: grasps -> (collision_free (n,) bool, clearance_mm (n,) float).
CollisionCheck = Callable[[list["Grasp"]], tuple[np.ndarray, np.ndarray]]
#: An exact collision test of one grasp: grasp -> (collision_free, clearance_mm).
CollisionConfirm = Callable[["Grasp"], tuple[bool, float]]


def grasps_from_matches(
    match: MatchResult,
    quality: np.ndarray,
    points_m: np.ndarray,
    normals: np.ndarray,
    measured: np.ndarray,
    params: PoseParams,
    check: CollisionCheck | None = None,
    per_area: int = 1,
    rejected: list["Grasp"] | None = None,
    confirm: CollisionConfirm | None = None,
    fx_px: float | None = None,
) -> list[Grasp]:
    """Clustered, posed grasps sorted by score (best first), at most ``top_k``.

    With a collision ``check``, up to ``per_area`` candidates per graspable area are checked
    and the best collision-free one is kept (the colliding ones are appended to ``rejected``);
    ``confirm``, a slower exact test, is asked only about the candidate about to be kept. With
    ``fx_px`` (focal length, px) each candidate is scored at its own depth (module docstring).
    """
    params.validate()
    px_per_mm = match.params.px_per_mm
    labels, stats, dist = cluster_graspable(quality, px_per_mm, params, points_m[..., 2])
    areas = cluster_candidates(labels, stats, dist, match.o_q, measured, params,
                               per_area if check is not None else 1)
    cands = [[g for g in (grasp_at(match, quality, points_m, normals, v, u, k,
                                   own_scale(fx_px, points_m[v, u, 2]))
                          for v, u, k in area) if g.score >= params.min_score] for area in areas]
    if check is not None:
        flat = [g for area in cands for g in area]
        ok, clear = check(flat) if flat else (np.zeros(0, bool), np.zeros(0))
        for g, f, c in zip(flat, ok, clear):
            g.collision_free, g.clearance_mm = bool(f), float(c)
    grasps = []
    for area in cands:  # in order: the centre pick, then its replacements
        n_tried = next((i for i, g in enumerate(area) if g.collision_free is not False
                        and _confirmed(g, confirm)), None)
        if n_tried is not None:
            grasps.append(area[n_tried])
        if rejected is not None:
            rejected.extend(area[: len(area) if n_tried is None else n_tried])
    grasps.sort(key=lambda g: -g.score)
    return grasps[: int(params.top_k)]


def _confirmed(g: Grasp, confirm: CollisionConfirm | None) -> bool:
    """Whether the exact test (if any) lets a checked grasp through; records its verdict."""
    if confirm is None:
        return True
    ok, clear = confirm(g)
    g.collision_free = bool(ok)
    g.clearance_mm = float(clear) if g.clearance_mm is None else min(g.clearance_mm, float(clear))
    return g.collision_free


def own_scale(fx_px: float | None, z_m: float) -> float | None:
    """Footprint scale (px per mm) at depth ``z_m`` (m) for focal length ``fx_px`` (px); None
    without a focal length or a positive finite depth (the matching's scale is used)."""
    if fx_px is None or not (math.isfinite(z_m) and z_m > 0):
        return None
    return float(fx_px) / (1000.0 * float(z_m))


def grasp_at(match: MatchResult, quality: np.ndarray, points_m: np.ndarray, normals: np.ndarray,
             v: int, u: int, cluster: int, px_per_mm: float | None = None,
             channel: Any = None) -> Grasp:
    """The grasp of the best channel at pixel (v, u) (or of ``channel``, a
    :class:`~studio.matching.Channel` of the matching), with its footprint and score terms;
    with ``px_per_mm`` the footprint is placed at that scale (the grasp's own depth) and the
    score is its O_Q there, else the matching's O_Q at its own scale (a given channel's own
    score where it is not the best)."""
    ch = match.channel_at(v, u) if channel is None else channel
    fp: Footprint = match.footprints[ch.footprint]
    yaw = ch.yaw_deg
    mp = match.params if px_per_mm is None else replace(match.params, px_per_mm=px_per_mm)
    terms = score_terms(quality, normals, fp, mp, yaw, v, u, ch.weight)
    score = float(match.o_q[v, u]) if px_per_mm is None and channel is None else terms.score
    return Grasp(
        position=[float(x) for x in points_m[v, u]],
        quaternion=[float(x) for x in rotation_to_quaternion(tool_rotation(normals[v, u], yaw))],
        pixel=[u, v],
        gripper=fp.gripper.name,
        activation_group=fp.group,
        cups=[c.id for c in fp.cups],
        yaw_deg=float(yaw),
        score=score,
        quality=float(quality[v, u]),
        cluster=int(cluster),
        cup_pixels=[list(c.pixel) for c in terms.cups],
        footprint=fp,
        footprint_index=int(ch.footprint),
        channel=int(ch.index),
        terms=terms,
        px_per_mm=float(mp.px_per_mm),
    )


def grasps_top_pixels(
    match: MatchResult, quality: np.ndarray, points_m: np.ndarray, normals: np.ndarray,
    measured: np.ndarray, k: int, fx_px: float | None = None,
) -> list[Grasp]:
    """The baseline without clustering: the k measured pixels with the highest O_Q (ranked by
    the matching's O_Q; with ``fx_px`` each grasp's terms and cup pixels at its own depth)."""
    o = np.where(measured, match.o_q, -1.0).ravel()
    k = int(min(k, int((o > 0).sum())))
    if k <= 0:
        return []
    idx = np.argpartition(-o, k - 1)[:k]
    idx = idx[np.argsort(-o[idx], kind="stable")]
    w = match.o_q.shape[1]
    return [grasp_at(match, quality, points_m, normals, int(i // w), int(i % w), -1,
                     own_scale(fx_px, points_m[i // w, i % w, 2])) for i in idx]
