"""Gravity and the centre of mass of a grasped object without a model of it (issue 31, part 2).

- **Gravity** (camera frame): with a camera pose ``T_base_camera`` it is the base frame's -z
  (a robot base with z up) turned into the camera; else it points against the workspace's
  support normal (the support plane's normal points up, towards the camera); else along the
  camera's +z: the camera looks down into the bin (:func:`gravity_direction`).
- **The object's region**: the depth segment around the grasp, grown from the grasp pixel
  through measured pixels (or small filled holes) that are in the workspace and off the support (when the scene has
  one), never across a depth step higher than the clustering's ``depth_step_mm``
  (:func:`studio.poses.depth_steps`): the connected visible surface of the object (for an
  object so narrow that the step test's band covers it, the band is thinned to its line).
- **Centre of mass**: with a support plane the object is taken as solid from its visible
  surface down to what it rests on (the median height of the lower pixels just around it:
  the plane, or the top of an object below): each pixel a column of height h above that and
  area (z / f)^2, whose centre lies h / 2 below the point; without one, the centroid of the visible
  surface (each pixel weighed by its area on the surface, (z / f)^2).
- **Reliability** (0..1): the share of the region's outline that borders what can be seen
  (the support or something farther), times 0.5 without a support plane. Unmeasured pixels,
  the image border and nearer surfaces (an occluder, a touching taller object) within a few
  pixels of the outline count against it: there the object may go on unseen.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import cv2
import numpy as np

from .footprints import Footprint
from .frames import add_frames
from .matching import MatchResult
from .payload import G, Payload, cup_force_n, payload_of
from .poses import CollisionCheck, CollisionConfirm, Grasp, depth_steps, grasp_at, own_scale

__all__ = ["ObjectEstimate", "gravity_direction", "ObjectRegions", "grasp_payload",
           "add_payloads", "rank_by_payload", "holding_bound_kg",
           "reselect_for_payload", "payload_grasps"]

#: Regions with fewer pixels than this give no estimate (the grasp's own point, reliability 0).
MIN_REGION_PX = 20
#: Side (px) of the window around the region's outline that is looked at: wider than the
#: band :func:`studio.poses.depth_steps` cuts out at an edge (2 x 3 px and its dilation).
RING_PX = 11
#: How far (px) from the grasp pixel the region may start when the pixel itself is on an edge.
SEED_RADIUS_PX = 6


def gravity_direction(T_base_camera: np.ndarray | None, plane_normal: Sequence[float] | None
                      ) -> tuple[np.ndarray, str]:
    """Unit gravity in the camera frame and where it came from (pose, support, camera)."""
    if T_base_camera is not None:
        g = np.asarray(T_base_camera, np.float64)[:3, :3].T @ np.array([0.0, 0.0, -1.0])
        return g / np.linalg.norm(g), "pose"
    if plane_normal is not None:
        n = np.asarray(plane_normal, np.float64)
        return -n / np.linalg.norm(n), "support"
    return np.array([0.0, 0.0, 1.0]), "camera"


@dataclass(frozen=True)
class ObjectEstimate:
    """The centre of mass of the object around one grasp, as far as the depth shows it."""

    com_m: np.ndarray
    """Centre of mass (camera frame, metres)."""
    reliability: float
    """0..1 (module docstring)."""
    pixels: int
    """Pixels of the object's region."""


class ObjectRegions:
    """The depth segments of a prepared scene, computed once for all of its grasps."""

    def __init__(self, points_m: np.ndarray, measured: np.ndarray, objects: np.ndarray | None,
                 plane: tuple[Sequence[float], float] | None, focal_px: float,
                 depth_step_mm: float) -> None:
        """``objects``: pixels in the workspace and off the support (None: every measured
        pixel); ``plane``: the support's (normal towards the camera, d) or None."""
        self.points = points_m
        z = points_m[..., 2]
        edges = depth_steps(z, 1.0, depth_step_mm)
        base = measured & np.isfinite(z) & (z > 0)
        if objects is not None:
            base &= objects
        ok = base & ~edges
        self.ok = ok
        # narrow objects vanish in the step band: their fallback cuts at the thin step line
        thin = base & ~cv2.erode(edges.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        _, self.thin_labels = cv2.connectedComponents(thin.astype(np.uint8), connectivity=4)
        self.measured = measured
        self.plane = plane
        self.focal = float(focal_px)
        self.step_m = depth_step_mm / 1000.0
        _, self.labels = cv2.connectedComponents(ok.astype(np.uint8), connectivity=4)
        self._estimates: dict[tuple[bool, int], ObjectEstimate] = {}

    def label_at(self, v: int, u: int, labels: np.ndarray | None = None) -> int:
        """The region label at (v, u), or of the nearest region pixel within a few px (0: none)."""
        labels = self.labels if labels is None else labels
        h, w = labels.shape
        if 0 <= v < h and 0 <= u < w and labels[v, u]:
            return int(labels[v, u])
        r = SEED_RADIUS_PX
        y0, x0 = max(v - r, 0), max(u - r, 0)
        win = labels[y0:v + r + 1, x0:u + r + 1]
        ys, xs = np.nonzero(win)
        if not len(ys):
            return 0
        k = int(np.argmin((ys + y0 - v) ** 2 + (xs + x0 - u) ** 2))
        return int(win[ys[k], xs[k]])

    def estimate(self, v: int, u: int, fallback_m: Sequence[float]) -> ObjectEstimate:
        """The object's centre of mass around pixel (v, u); ``fallback_m`` (the grasp point,
        reliability 0) where no region is found."""
        for thin, labels in ((False, self.labels), (True, self.thin_labels)):  # then narrow
            lab = self.label_at(v, u, labels)
            if (thin, lab) in self._estimates:  # grasps on one object share its estimate
                return self._estimates[thin, lab]
            region = labels == lab if lab else None
            if region is not None and int(region.sum()) >= MIN_REGION_PX:
                self._estimates[thin, lab] = est = self._region_estimate(region)
                return est
        return ObjectEstimate(np.asarray(fallback_m, np.float64), 0.0, 0)

    def _region_estimate(self, region: np.ndarray) -> ObjectEstimate:
        """The centre of mass and reliability of one region (H, W bool)."""
        p = self.points[region].astype(np.float64)
        area = (p[:, 2] / self.focal) ** 2
        if self.plane is not None:
            n = np.asarray(self.plane[0], np.float64)
            h = np.maximum(p @ n + float(self.plane[1]) - self._rests_at(region, n, p @ n), 0.0)
            wgt = area * h
            if wgt.sum() <= 0:
                wgt = area
            centres = p - 0.5 * h[:, None] * n
        else:
            wgt, centres = area, p
        com = (wgt[:, None] * centres).sum(0) / wgt.sum()
        return ObjectEstimate(com, self._visible_outline(region), int(region.sum()))

    def _rests_at(self, region: np.ndarray, n: np.ndarray, heights: np.ndarray) -> float:
        """Height above the support plane (m) of what the object rests on: the median height
        of the measured pixels in a ring just beyond the depth-step band around it that lie
        lower than all of it (the floor, or the top of the object below); 0 when none do."""
        k1, k2 = (np.ones((s, s), np.uint8) for s in (RING_PX, 2 * RING_PX + 1))
        ring = cv2.dilate(region.astype(np.uint8), k2).astype(bool) & ~cv2.dilate(
            region.astype(np.uint8), k1).astype(bool) & self.measured
        h = self.points[ring].astype(np.float64) @ n + float(self.plane[1])
        low = h[h < float(heights.min()) + float(self.plane[1]) - self.step_m]
        return max(float(np.median(low)), 0.0) if len(low) else 0.0

    def _visible_outline(self, region: np.ndarray) -> float:
        """Share of the region's outline bordering the support or something farther."""
        k = np.ones((RING_PX, RING_PX), np.uint8)  # reaches past the depth-step band
        ring = cv2.dilate(region.astype(np.uint8), k).astype(bool) & ~region
        z = self.points[..., 2].astype(np.float32)
        near = cv2.erode(np.where(region, z, np.float32(np.inf)).astype(np.float32),
                         k)  # the region's nearest depth beside a pixel
        bad = ring & (~self.measured | (z < near - self.step_m))
        edge = np.zeros_like(region)
        edge[0, :], edge[-1, :], edge[:, 0], edge[:, -1] = (region[0, :], region[-1, :],
                                                           region[:, 0], region[:, -1])
        n = int(ring.sum()) + int(edge.sum())
        share = 1.0 - (int(bad.sum()) + int(edge.sum())) / n if n else 0.0
        return float(max(share, 0.0)) * (1.0 if self.plane is not None else 0.5)

    @classmethod
    def of(cls, prepared: Any, depth_step_mm: float) -> "ObjectRegions":
        """The regions of a :class:`studio.pipeline.Prepared` scene (its workspace mask and
        support plane, if any; typed Any: the pipeline imports this module). Pixels count as
        measured where their depth is trusted: measured, or a small hole filled."""
        intr = prepared.scene.intrinsics
        plane = prepared.workspace.plane
        return cls(prepared.geometry.points_m, prepared.prep.trusted, prepared.workspace_mask,
                   None if plane is None else (plane.normal, plane.d),
                   0.5 * (float(intr.fx) + float(intr.fy)), depth_step_mm)


def grasp_payload(grasp: Grasp, com_m: Sequence[float], gravity: Sequence[float],
                  reliability: float | None = None) -> Payload | None:
    """The payload of a grasp with its footprint, for a centre of mass and gravity in the
    camera frame (None for a grasp without a footprint, e.g. read from JSON)."""
    if grasp.footprint is None:
        return None
    R = grasp.rotation
    com_tool = R.T @ (np.asarray(com_m, np.float64) - np.asarray(grasp.position)) * 1000.0
    g_tool = R.T @ np.asarray(gravity, np.float64)
    cups = None if grasp.terms is None else [(c.id, c.quality, c.inside) for c in grasp.terms.cups]
    return payload_of(grasp.footprint, com_tool, g_tool, cups, reliability)


def add_payloads(grasps: Sequence[Grasp], regions: ObjectRegions, gravity: np.ndarray) -> None:
    """Set ``payload`` on every grasp that has a footprint (centre of mass from ``regions``)."""
    for g in grasps:
        u, v = g.pixel
        est = regions.estimate(int(v), int(u), g.position)
        p = grasp_payload(g, est.com_m, gravity, est.reliability)
        g.payload = None if p is None else replace(
            p, com_camera_m=tuple(float(x) for x in est.com_m))


def rank_by_payload(grasps: list[Grasp], mass_kg: float | None, strict: bool) -> list[Grasp]:
    """Grasps that hold ``mass_kg`` first, each part by score (best first; ties keep their
    order), or only those with ``strict``; unchanged without a mass. A grasp without a payload
    counts as holding it."""
    if mass_kg is None:
        return grasps
    holds = sorted((g for g in grasps if g.payload is None or g.payload.holds(mass_kg)),
                   key=lambda g: -g.score)
    if strict:
        return holds
    return holds + sorted((g for g in grasps if not (g.payload is None
                                                     or g.payload.holds(mass_kg))),
                          key=lambda g: -g.score)


def holding_bound_kg(footprint: Footprint) -> float:
    """The most any grasp with ``footprint`` can hold: all its cups sealed, the load on the
    pull centre along the approach (kg, safety factor included)."""
    gr = footprint.gripper
    return sum(cup_force_n(c, gr.vacuum_kpa) for c in footprint.cups) / (G * gr.safety_factor)


def reselect_for_payload(grasps: list[Grasp], match: MatchResult, prepared: Any,
                         regions: ObjectRegions, gravity: np.ndarray, mass_kg: float,
                         min_score: float, check: CollisionCheck | None = None,
                         confirm: CollisionConfirm | None = None,
                         fx_px: float | None = None) -> list[Grasp]:
    """Each grasp that cannot hold ``mass_kg`` replaced, where one exists, by the best-scoring
    other (footprint, yaw) of the matching at the same pixel that holds it, scores at least
    ``min_score`` and passes the collision check (and ``confirm``); the others are kept."""
    quality, points, normals = (prepared.quality, prepared.geometry.points_m,
                                prepared.geometry.normals)
    able = [c for c in match.channels if c.duplicate_of is None
            and holding_bound_kg(match.footprints[c.footprint]) >= mass_kg]
    out = []
    for g in grasps:
        if g.payload is None or g.payload.holds(mass_kg) or not able:
            out.append(g)
            continue
        u, v = g.pixel
        est = regions.estimate(int(v), int(u), g.position)
        scale = own_scale(fx_px, float(points[v, u, 2]))
        cands = [grasp_at(match, quality, points, normals, v, u, g.cluster, scale, c)
                 for c in able if c.index != g.channel]
        cands = sorted((c for c in cands if c.score >= min_score), key=lambda c: -c.score)
        out.append(next((c for c in cands if _holds_and_clear(c, est, gravity, mass_kg, check,
                                                              confirm)), g))
    return out


def _holds_and_clear(c: Grasp, est: ObjectEstimate, gravity: np.ndarray, mass_kg: float,
                     check: CollisionCheck | None, confirm: CollisionConfirm | None) -> bool:
    """Set the candidate's payload; True if it holds ``mass_kg`` and is collision-free."""
    p = grasp_payload(c, est.com_m, gravity, est.reliability)
    if p is None or not p.holds(mass_kg):
        return False
    c.payload = replace(p, com_camera_m=tuple(float(x) for x in est.com_m))
    if check is not None:
        ok, clear = check([c])
        c.collision_free, c.clearance_mm = bool(ok[0]), float(clear[0])
        if not c.collision_free:
            return False
    if confirm is not None:
        ok2, gap = confirm(c)
        c.collision_free = bool(ok2)
        c.clearance_mm = float(gap) if c.clearance_mm is None else min(c.clearance_mm, float(gap))
    return c.collision_free is not False


def payload_grasps(grasps: list[Grasp], prepared: Any, match: MatchResult, params: Any,
                   T_base_camera: np.ndarray | None, depth_step_mm: float,
                   check: CollisionCheck | None = None, confirm: CollisionConfirm | None = None,
                   fx_px: float | None = None) -> list[Grasp]:
    """Payloads of a detection's grasps (gravity from the camera pose or the support plane of
    the :class:`~studio.pipeline.Prepared` scene, centres of mass from its depth segments cut
    at ``depth_step_mm``) and, with ``params.payload_kg``, the re-selection
    (:func:`reselect_for_payload`) and ranking (:func:`rank_by_payload`) for that mass;
    ``params`` is the :class:`~studio.params.DetectParams` (pre-grasp frames of replacements
    are added here)."""
    if not grasps:
        return grasps
    plane = prepared.workspace.plane
    gravity, _ = gravity_direction(T_base_camera, None if plane is None else plane.normal)
    regions = ObjectRegions.of(prepared, depth_step_mm)
    add_payloads(grasps, regions, gravity)
    if params.payload_kg is None:
        return grasps
    chosen = reselect_for_payload(grasps, match, prepared, regions, gravity, params.payload_kg,
                                  params.poses.min_score, check, confirm, fx_px)
    new = [c for c, g in zip(chosen, grasps) if c is not g]
    add_frames(new, T_base_camera, params.collision.approach_mm)
    return rank_by_payload(chosen, params.payload_kg, params.payload_strict)
