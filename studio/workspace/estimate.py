"""Automatic workspace estimate from one ordered point cloud (camera frame, metres).

1. Up to six dominant planes by sequential RANSAC, inlier distance growing with depth.
2. The **support plane** is the plane facing the camera (within ``max_facing_angle_deg``) with
   the largest share of inliers x cos^2(angle to the camera): a bin's floor, a tabletop, or the
   back of a shelf bin seen from the front (not one of its side walls, which can fill more of
   the image at 55-65 degrees to the view); a nearer parallel plane that holds things wins over
   it (a table over the room's floor, a bin's floor over the ground), unless the farther
   plane is seen through it (inside the outline of its pixels: then it only joins the tops of
   objects standing on the farther plane) or it holds less than ``min_nearer_share`` of what
   rests on the farther one (the top of a large box in a heap); when nothing rests on the
   farther plane either, the nearer one wins all the same (an empty table). If the support
   covers most of the view with almost nothing above it and nothing standing inside its
   outline (a packed layer of boxes hides the floor), the support is moved parallel to it
   below the lowest points.
3. **Bin walls**: planes standing on the support plane (tilted by more than 60 degrees from it)
   bound a rectangle; their inner faces give its sides and their tops its height. Sides without
   a wall take the extent of the supported points. Without any wall the region of interest is
   the minimum-area rectangle of the supported points (a tabletop). Walls whose rectangle holds
   less than ``min_bin_share`` of the supported points, or stand closer than 5 cm, are ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import sequential_planes
from ..params.stages import EstimateParams
from ..scene_io import Intrinsics
from .model import Box, Plane, Workspace, outline_points, smooth_normals

__all__ = ["EstimateParams", "fit_planes", "estimate_workspace"]

#: Narrowest inner side of an estimated bin (m); walls closer than this are not a bin's.
MIN_BIN_SIDE_M = 0.05
#: A nearer parallel support that holds things has at least this share of the farther
#: plane's inliers (a table far from the camera fills a sixth of the view beside the floor) ...
MIN_NEARER_INLIERS = 0.1
#: ... and one on which nothing rests (an empty table) at least this share.
EMPTY_NEARER_INLIERS = 0.25
#: Plane inliers lie within this many times the camera's depth noise (robust sigma).
NOISE_BAND = 2.5


def _inlier_distance(points: np.ndarray, params: EstimateParams) -> float:
    """RANSAC distance for this cloud: plane_distance_m * max(1, median z^2) (m)."""
    z = float(np.median(points[:, 2])) if len(points) else 1.0
    return params.plane_distance_m * max(1.0, z * z)


def fit_planes(points: np.ndarray, params: EstimateParams, tol_m: float,
               seed: int = 0) -> list[Plane]:
    """Up to ``max_planes`` dominant planes of an (N, 3) cloud by sequential RANSAC
    (:func:`~studio.geometry.sequential_planes`: the same planes on any machine)."""
    return [Plane.make(n, d) for n, d, _ in sequential_planes(
        points, tol_m, params.max_planes, params.min_plane_fraction, seed=seed)]


def _region(points_m: np.ndarray, normals: np.ndarray, trusted: np.ndarray, plane: Plane,
            tol_m: float) -> np.ndarray:
    """The plane's visible region in the image: its inlier pixels without specks (bool H x W)."""
    on = (np.abs(plane.height(points_m)) < tol_m) & trusted
    on &= np.abs(normals @ np.asarray(plane.normal, np.float32)) > math.cos(math.radians(25))
    # close first: a noisy camera's plane is a speckle of inliers (noise above the tolerance)
    on = cv2.morphologyEx(on.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    on = cv2.morphologyEx(on, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(on, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= max(20, 0.002 * on.size)
    keep[0] = False
    return keep[labels]


def _merge_parallel(planes: list[Plane], tol_m: float) -> list[Plane]:
    """Drop planes within 8 degrees and 3 inlier distances of a larger one (a warped floor)."""
    out: list[Plane] = []
    for pl in planes:
        n = np.asarray(pl.normal)
        if not any(float(n @ np.asarray(q.normal)) > math.cos(math.radians(8))
                   and abs(pl.d - q.d) < 3 * tol_m for q in out):
            out.append(pl)
    return out


def _hull_mask(region: np.ndarray) -> np.ndarray:
    """The convex hull of a pixel region, filled (bool H x W), from its outline points."""
    pts = outline_points(region)
    m = np.zeros(region.shape, np.uint8)
    if len(pts) >= 3:
        cv2.fillConvexPoly(m, cv2.convexHull(pts), 1)
    return m.astype(bool)


def _feet_inside(points: np.ndarray, plane: Plane, hull: np.ndarray,
                 K: Intrinsics) -> np.ndarray:
    """For points (N, 3): does the point dropped onto the plane project inside ``hull``?"""
    n = np.asarray(plane.normal, np.float64)
    feet = points - plane.height(points)[:, None] * n
    z = feet[:, 2]
    ok = z > 1e-3
    u = np.full(len(points), -1, np.int64)
    v = np.full(len(points), -1, np.int64)
    u[ok] = np.rint(K.fx * feet[ok, 0] / z[ok] + K.cx).astype(np.int64)
    v[ok] = np.rint(K.fy * feet[ok, 1] / z[ok] + K.cy).astype(np.int64)
    h, w = hull.shape
    ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
    out = np.zeros(len(points), bool)
    out[ok] = hull[v[ok], u[ok]]
    return out


@dataclass
class _Candidate:
    """A plane with what rests on it."""

    plane: Plane
    region: np.ndarray
    supported: np.ndarray
    """Indices (into the flat trusted points) of the non-planar points resting on the plane."""


def _candidates(points_m: np.ndarray, normals: np.ndarray, trusted: np.ndarray,
                planes: list[Plane], tol: float, K: Intrinsics, pts: np.ndarray,
                planar: np.ndarray, towards_camera: np.ndarray,
                params: EstimateParams) -> list[_Candidate]:
    """Planes facing the camera (``towards_camera``: unit vector from the sampled points
    ``pts`` (N, 3) to the camera) with the non-planar points that rest over their region."""
    out = []
    cos_face = math.cos(math.radians(params.max_facing_angle_deg))
    for pl in planes:
        if float(np.asarray(pl.normal) @ towards_camera) < cos_face:
            continue
        region = _region(points_m, normals, trusted, pl, tol)
        h = pl.height(pts)
        above = (h > 3 * tol) & (h < params.max_object_height_m) & ~planar
        idx = np.flatnonzero(above)
        idx = idx[_feet_inside(pts[idx], pl, _hull_mask(region), K)]
        out.append(_Candidate(pl, region, idx))
    return out


def _plane_axes(n: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane of normal ``n``; the first along ``hint`` if given."""
    a = np.array([1.0, 0.0, 0.0]) if hint is None else np.asarray(hint, np.float64)
    a = a - (a @ n) * n
    if np.linalg.norm(a) < 1e-6:
        a = np.array([0.0, 1.0, 0.0]) - n[1] * n
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def _box_pose(n: np.ndarray, origin: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """4x4 box -> camera with z = n, x = e1, origin on the support plane."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = e1, np.cross(n, e1), n, origin
    return T


def _wall_sides(walls: list[tuple[Plane, np.ndarray]], o: np.ndarray, e1: np.ndarray,
                e2: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> dict[tuple[int, bool], float]:
    """Per side of the rectangle (axis 0/1, upper or not) the position (m along e1 / e2 from
    ``o``) of the wall that bounds it: of several on one side the outermost (an object's face
    leaning on a wall stands in front of it)."""
    sides: dict[tuple[int, bool], float] = {}
    for wpl, wpts in walls:
        wn = np.asarray(wpl.normal)
        axis = 0 if abs(wn @ e1) >= abs(wn @ e2) else 1
        pos = float(np.median((wpts - o) @ (e1 if axis == 0 else e2)))
        upper = pos > 0.5 * (lo[axis] + hi[axis])
        prev = sides.get((axis, upper))
        sides[(axis, upper)] = pos if prev is None else (max(prev, pos) if upper
                                                         else min(prev, pos))
    return sides


def _fit_box(support: _Candidate, walls: list[tuple[Plane, np.ndarray]], pts: np.ndarray,
             params: EstimateParams, tol_m: float, is_bin: bool = True) -> tuple[Box, list[str]]:
    """The bin (``walls`` and ``is_bin``) or region-of-interest rectangle on the support plane.

    A bin's sides without a wall reach as far as anything stands over the support (``pts``
    (N, 3); ``tol_m`` the plane inlier distance, m); a region's sides as far as what rests on
    it, except where a wall bounds it (``walls`` without ``is_bin``: one wall alone), just
    inside that wall."""
    pl = support.plane
    n = np.asarray(pl.normal)
    sup = pts[support.supported]
    feet = sup - pl.height(sup)[:, None] * n
    notes = []
    if walls:
        big = max(walls, key=lambda w: len(w[1]))
        e1, e2 = _plane_axes(n, np.asarray(big[0].normal))
    else:
        rect = cv2.minAreaRect(feet[:, :2].astype(np.float32) if len(feet) >= 3
                               else np.zeros((3, 2), np.float32))
        ang = math.radians(rect[2])
        e1, e2 = _plane_axes(n, np.array([math.cos(ang), math.sin(ang), 0.0]))
    o = feet.mean(0) if len(feet) else -pl.d * n
    coords = np.stack([(feet - o) @ e1, (feet - o) @ e2], 1) if len(feet) else np.zeros((1, 2))
    lo = np.percentile(coords, 0.2, axis=0) - 0.02
    hi = np.percentile(coords, 99.8, axis=0) + 0.02
    sides = _wall_sides(walls, o, e1, e2, lo, hi)
    if walls and is_bin:  # a side without a wall is open: as far as anything stands over it
        h_all = pl.height(pts)
        over = pts[(h_all > 3 * tol_m) & (h_all < params.max_object_height_m)]
        if len(over):
            f_all = over - pl.height(over)[:, None] * n
            c_all = np.stack([(f_all - o) @ e1, (f_all - o) @ e2], 1)
            lo = np.minimum(lo, np.percentile(c_all, 0.5, axis=0))
            hi = np.maximum(hi, np.percentile(c_all, 99.5, axis=0))
    inset = 0.0 if is_bin else 3 * tol_m  # a region stops short of its wall's own points
    for (axis, upper), pos in sides.items():
        if upper:
            hi[axis] = pos - inset
        else:
            lo[axis] = pos + inset
    size_xy = np.maximum(hi - lo, 0.02)
    mid = o + 0.5 * (lo[0] + hi[0]) * e1 + 0.5 * (lo[1] + hi[1]) * e2
    if walls and is_bin:
        wall_height = max(float(np.percentile(pl.height(w), 95)) for _, w in walls)
        top = float(np.percentile(pl.height(sup), 99.5)) + 0.02 if len(sup) else 0.0
        height = max(0.02, wall_height, top)
        notes.append(f"bin: {len(walls)} wall(s) found, inner {size_xy[0]:.3f} x "
                     f"{size_xy[1]:.3f} x {height:.3f} m")
        box = Box(_box_pose(n, mid, e1), (float(size_xy[0]), float(size_xy[1]), height),
                  params.default_wall_thickness_m)
    else:
        top = float(np.percentile(pl.height(sup), 99)) + 0.02 if len(sup) else 0.1
        bound = "bounded by one wall" if walls else "no walls"
        notes.append(f"region: {bound}, {size_xy[0]:.3f} x {size_xy[1]:.3f} m over the "
                     "support plane")
        box = Box(_box_pose(n, mid, e1), (float(size_xy[0]), float(size_xy[1]), max(top, 0.02)))
    return box, notes


def view_dir(points: np.ndarray) -> np.ndarray:
    """Unit vector from the centroid of a cloud (N, 3) towards the camera (camera frame)."""
    c = points.mean(0)
    return -c / max(float(np.linalg.norm(c)), 1e-9)


def seen_through(near: _Candidate, far: _Candidate) -> float:
    """Share of the pixels inside the outline (convex hull) of ``near``'s region that belong to
    ``far``'s region: 0 for a table over the floor, large for object tops over a table."""
    hull = _hull_mask(near.region)
    n = int(hull.sum())
    return float((hull & far.region).sum()) / n if n else 1.0


def _heights_inside(c: _Candidate, points_m: np.ndarray, trusted: np.ndarray) -> np.ndarray:
    """Heights (m) above the candidate's plane of the trusted pixels inside the outline (convex
    hull) of its region."""
    inside = _hull_mask(c.region) & trusted
    return c.plane.height(points_m[inside]) if inside.any() else np.zeros(0)


def _holds(c: _Candidate, n_points: int, params: EstimateParams) -> bool:
    """Does something rest on the candidate: at least ``min_supported_fraction`` of the
    ``n_points`` sampled points?"""
    return len(c.supported) >= params.min_supported_fraction * n_points


def _seen_beyond(c: _Candidate, points_m: np.ndarray, trusted: np.ndarray, tol_m: float,
                 params: EstimateParams) -> bool:
    """Is the scene seen beyond ``c``: more than ``max_seen_through`` of the trusted pixels
    inside its outline lie over 3 inlier distances behind it (a shelf's front frame, a bin's
    rim, the tops of a layer of boxes: not what things stand on)?"""
    inside = _heights_inside(c, points_m, trusted)
    return bool(len(inside)) and float((inside < -3 * tol_m).mean()) > params.max_seen_through


def _choose_support(cands: list[_Candidate], pts: np.ndarray, towards_camera: np.ndarray,
                    tol: float, params: EstimateParams, points_m: np.ndarray,
                    trusted: np.ndarray, empty: bool = False) -> tuple[_Candidate, list[str]]:
    """The support: the plane with the largest inlier share x facing^2 (cos to the camera).

    A plane on which nothing rests and through which the scene is seen (points below it
    inside its outline: the gaps between boxes of a packed layer, or between the objects of a
    heap) is the tops of objects; the support then lies below the lowest points inside that
    outline, parallel to it. An empty floor is seen through nowhere and stays the support.
    In an ``empty`` cloud (an empty-bin image) what stands on the farther plane is the bin or
    table itself, so a nearer parallel plane wins on its share of the inliers alone.
    """
    def inliers(c: _Candidate) -> float:
        return float((np.abs(c.plane.height(pts)) < tol).mean())

    def facing(c: _Candidate) -> float:
        return float(np.asarray(c.plane.normal) @ towards_camera)

    # a plane through which a farther parallel one is seen is a frame (a shelf's front, a
    # bin's rim, the tops of a heap), not what things stand on
    pool = [c for c in cands if not _seen_beyond(c, points_m, trusted, tol, params)] or cands
    best = max(pool, key=lambda c: inliers(c) * facing(c) ** 2)
    # a nearer parallel plane that holds things is the support, the farther one lies beyond
    # it (a table over the room's floor, a bin's floor over the ground around the bin); one
    # through which the farther plane is seen only joins the tops of objects standing on it
    n_b = np.asarray(best.plane.normal)
    # ... and when nothing rests on the farther one either, the nearer is the support all the
    # same (an empty table over the room's floor, an empty tote's floor over the ground):
    # otherwise the whole empty table would stand above the support, as an object
    # ... but only one that holds a share of what rests on the farther one: the top of a box
    # in a heap holds a few of the objects, a table all of its own
    best_holds = _holds(best, len(pts), params)
    nearer = [c for c in cands if c is not best
              and float(np.asarray(c.plane.normal) @ n_b) > math.cos(math.radians(10))
              and c.plane.d < best.plane.d - 0.03
              and ((_holds(c, len(pts), params)
                    and len(c.supported) >= params.min_nearer_share * len(best.supported)
                    and inliers(c) >= MIN_NEARER_INLIERS * inliers(best))
                   or ((empty or not best_holds)
                       and inliers(c) >= EMPTY_NEARER_INLIERS * inliers(best)))
              and seen_through(c, best) <= params.max_seen_through
              and not _seen_beyond(c, points_m, trusted, tol, params)]
    if nearer:
        best = min(nearer, key=lambda c: c.plane.d)
    inside = _heights_inside(best, points_m, trusted)
    gaps = float((inside < -3 * tol).mean()) if len(inside) else 0.0
    if not _holds(best, len(pts), params) and gaps >= params.min_layer_gaps:
        low = float(np.percentile(inside, 1.0))
        pl = Plane.make(np.asarray(best.plane.normal), best.plane.d - low + 2 * tol)
        hh = pl.height(pts)
        sup = np.flatnonzero((hh > 0) & (hh < params.max_object_height_m))
        return _Candidate(pl, best.region, sup), [
            f"nothing rests on the largest plane ({100 * inliers(best):.0f} % of the view) "
            f"and {100 * gaps:.0f} % of its outline is seen through it: it is the tops of a "
            "packed layer or heap of objects; the support is taken below the lowest points"]
    return best, [f"support plane: {100 * inliers(best):.0f} % of the points, "
                  f"{best.plane.d:.3f} m from the camera, "
                  f"{100 * len(best.supported) / len(pts):.0f} % resting on it"]


def estimate_workspace(points_m: np.ndarray, normals: np.ndarray, trusted: np.ndarray,
                       intrinsics: Intrinsics, params: EstimateParams = EstimateParams(),
                       max_points: int = 40000, noise_m: float = 0.0,
                       empty: bool = False) -> Workspace:
    """Support plane and bin / region of interest of an ordered cloud (H, W, 3; camera, m).

    ``trusted`` marks pixels whose depth is usable (measured, or filled inside small holes);
    ``noise_m`` is the camera's axial depth noise (robust sigma, m): plane inliers reach
    :data:`NOISE_BAND` times it. ``empty``: the cloud is the empty bin or table (an empty-bin
    image), so the support's own visible surface, not what rests on it, sets the region and
    confirms the walls.
    """
    params.validate()
    flat = np.flatnonzero(trusted.ravel())
    if len(flat) < 200:
        return Workspace(source="auto", notes=("too few measured points for a workspace",))
    normals = smooth_normals(normals, trusted)
    rng = np.random.default_rng(0)
    sample = flat if len(flat) <= max_points else np.sort(rng.choice(flat, max_points, False))
    pts = points_m.reshape(-1, 3)[sample].astype(np.float64)
    nrm = normals.reshape(-1, 3)[sample].astype(np.float64)
    tol = max(_inlier_distance(pts, params), NOISE_BAND * noise_m)
    planes = _merge_parallel(fit_planes(pts, params, tol), tol)
    if not planes:
        return Workspace(source="auto", notes=("no plane found: the whole view is the workspace",))
    planar = np.zeros(len(pts), bool)
    for pl in planes:
        planar |= (np.abs(pl.height(pts)) < tol) & (np.abs(nrm @ np.asarray(pl.normal)) > 0.9)
    towards = view_dir(pts)
    cands = _candidates(points_m, normals, trusted, planes, tol, intrinsics, pts, planar, towards,
                        params)
    if not cands:
        return Workspace(source="auto", notes=("no plane faces the camera: the whole view is "
                                               "the workspace",))
    support, notes = _choose_support(cands, pts, towards, tol, params, points_m, trusted, empty)
    if empty:  # nothing rests on an empty bin's floor: its visible surface is the region, all
        # of it (a tote on the floor splits the plane's pixels into the tote's floor and the
        # ground around it; one part alone left objects outside the region)
        on = np.flatnonzero((np.abs(support.plane.height(pts)) < tol)
                            & support.region.ravel()[sample])
        support = _Candidate(support.plane, support.region, on)
    n_s = np.asarray(support.plane.normal)
    cos_wall = math.cos(math.radians(params.wall_angle_deg))
    walls = []
    for pl in planes:
        if pl is support.plane or abs(float(np.asarray(pl.normal) @ n_s)) > cos_wall:
            continue
        on = (np.abs(pl.height(pts)) < tol) & (np.abs(nrm @ np.asarray(pl.normal)) > 0.9)
        h = support.plane.height(pts)
        on &= (h > -tol) & (h < params.max_object_height_m)
        if on.sum() >= 0.5 * params.min_plane_fraction * len(pts):
            walls.append((pl, pts[on]))
    walls, why_not, is_bin = _bin_walls(support, walls, pts, tol)
    notes += why_not
    if not _holds(support, len(pts), params) and not walls:
        return Workspace(support.plane, None, None, "auto", tuple(notes + [
            "nothing rests on the support and no walls stand on it: no bin or region, only "
            "the support plane"]))
    box, more = _fit_box(support, walls, pts, params, tol, is_bin)
    why = _walls_rejected(box, pts[support.supported], len(walls), params) if walls else None
    if why is not None:
        if not _holds(support, len(pts), params):
            return Workspace(support.plane, None, None, "auto", tuple(notes + [
                why + ", and nothing rests on the support: only the support plane"]))
        box, more = _fit_box(support, [], pts, params, tol)
        more = [why + ": walls ignored"] + more
    return Workspace(support.plane, box, None, "auto", tuple(notes + more))


#: A bin wall has at most this share of the points resting on the support outside it.
MAX_OUTSIDE_WALL = 0.05
#: ... and spans at least this share of their extent along it.
MIN_WALL_SPAN = 0.5


def _wall_side(wall: Plane, resting: np.ndarray, tol_m: float) -> tuple[float, float]:
    """Of the points resting on the support (N, 3), the sign of the wall's inner side (+1 or -1
    along its normal) and the share lying beyond it (outside, by more than ``tol_m``)."""
    h = wall.height(resting)
    sign = 1.0 if float(np.median(h)) >= 0 else -1.0
    return sign, float((sign * h < -tol_m).mean())


def _span(values: np.ndarray) -> float:
    """The 2nd-98th percentile range of 1-D values (m); 0 for fewer than two."""
    return float(np.subtract(*np.percentile(values, [98, 2]))) if len(values) > 1 else 0.0


def _bin_walls(support: _Candidate, walls: list[tuple[Plane, np.ndarray]], pts: np.ndarray,
               tol_m: float) -> tuple[list[tuple[Plane, np.ndarray]], list[str], bool]:
    """The wall candidates that bound what rests on the support, notes on the ones that do not,
    and whether they make a bin (walls on two sides at least) or only bound a region.

    A plane standing on the support is a bin wall only when the evidence says so: at most
    :data:`MAX_OUTSIDE_WALL` of what rests on the support lies beyond it (a bin holds its
    objects; one face of a box on a table has objects on both sides), it spans at least
    :data:`MIN_WALL_SPAN` of the resting points' extent along it (a box face is short beside
    the clutter); it takes walls on two sides (more than 45 degrees apart) to make a bin.
    """
    resting = pts[support.supported]
    if not walls or len(resting) < 10:
        return [], [], False
    n_s = np.asarray(support.plane.normal)
    kept, dropped = [], 0
    for wpl, wpts in walls:
        _, outside = _wall_side(wpl, resting, 3 * tol_m)
        along = np.cross(n_s, np.asarray(wpl.normal))
        along /= max(float(np.linalg.norm(along)), 1e-9)
        if outside > MAX_OUTSIDE_WALL or _span(wpts @ along) < MIN_WALL_SPAN * _span(
                resting @ along):
            dropped += 1
            continue
        kept.append((wpl, wpts))
    notes = [f"{dropped} plane(s) standing on the support are not bin walls (objects beyond "
             "them, or too short)"] if dropped else []
    inward = [np.asarray(w.normal) * _wall_side(w, resting, 0)[0] for w, _ in kept]
    if kept and all(float(d @ inward[0]) > math.cos(math.radians(45)) for d in inward):
        notes.append("the walls found stand on one side only: no bin, they bound the region")
        return kept, notes, False
    return kept, notes, True


def _walls_rejected(box: Box, resting: np.ndarray, n_walls: int,
                    params: EstimateParams) -> str | None:
    """Why the bin the walls bound is not the workspace (None: it is): it holds less than
    ``min_bin_share`` of the points resting on the support (N, 3; camera frame, m), or its
    walls stand less than :data:`MIN_BIN_SIDE_M` apart."""
    q = box.to_box(resting)  # beside each other, whatever the height (a floor's own points)
    inside = (np.abs(q[:, 0]) <= 0.5 * box.size_m[0]) & (np.abs(q[:, 1]) <= 0.5 * box.size_m[1])
    share = float(inside.mean()) if len(resting) else 1.0
    if share < params.min_bin_share:
        return (f"the {n_walls} wall(s) found bound only {100 * share:.0f} % of the points "
                "resting on the support")
    if min(box.size_m[:2]) < MIN_BIN_SIDE_M:
        return f"the {n_walls} wall(s) found leave {100 * min(box.size_m[:2]):.0f} cm between them"
    return None
