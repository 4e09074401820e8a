"""Collision check of candidate grasps: gripper body, cups and approach vs cloud and bin walls.

The gripper in its tool frame (z = approach, into the surface; origin = the contact point; mm):

- active cups: cylinders (pads: boxes) of the cup outline from the flange at z = -cup_height
  down to ``contact_mm`` above the contact (the compliant lip that shapes itself to the grasped
  surface); inactive cups are retracted by ``cup_height - inactive_cup_height``;
- the body: the footprint file's ``body`` box, standing on the flange (z from
  -(cup_height + body height) to -cup_height), centred on the tool axis.

Each part is swept back along -z by ``approach_mm``: the straight approach from the pre-grasp
pose. A part collides with a point of the measured cloud that lies inside it; points under an
active cup within ``contact_mm`` of the contact plane are the surface being grasped and are
ignored. The clearance of a grasp is the smallest signed distance from any other measured
point (over the image window that the swept gripper covers) and from the bin walls of the workspace (sampled on the gripper's
surface every ``wall_sample_mm``) to the swept gripper; it collides below ``margin_mm``.
Everything is vectorised over candidates (numpy, float32). The gripper's primitives are
:mod:`studio.gripper_shape`'s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from .footprints import Footprint
from .gripper_shape import INACTIVE_CUP_HEIGHT_MM, GripperShape, grasped_surface, gripper_shape
from .params.stages import CUP_HEIGHT_MM, CollisionParams
from .scene_io import Intrinsics
from .workspace import Workspace

__all__ = ["CUP_HEIGHT_MM", "INACTIVE_CUP_HEIGHT_MM", "CollisionParams", "GripperShape",
           "NearestPyramid", "gripper_shape", "check_collisions", "CLEARANCE_CAP_MM",
           "nearest_depth", "depth_gap", "confirm_collision", "grasped_surface",
           "noise_widened"]

#: Clearances are reported up to this (mm); farther obstacles read as this value.
CLEARANCE_CAP_MM = 100.0


def _pad(arrays: Sequence[np.ndarray], width: int, fill: np.ndarray) -> np.ndarray:
    """Stack (n_i, width) arrays into (len, max n_i, width), padding rows with ``fill``."""
    n = max([len(a) for a in arrays] + [1])
    out = np.tile(fill.astype(np.float32), (len(arrays), n, 1))
    for i, a in enumerate(arrays):
        out[i, : len(a)] = a
    return out


_EMPTY_BOX = np.array([0, 0, 0, -1e3, -1e3, -1e3])  # negative half sizes: never inside/near
_EMPTY_CYL = np.array([0, 0, -1e3, 0, 0])


def _sdf(p: np.ndarray, boxes: np.ndarray, cyls: np.ndarray) -> np.ndarray:
    """Signed distance (m) of points p (C, N, 3) to the union of per-candidate primitives."""
    return _sdf_xyz(*(np.ascontiguousarray(p[..., i], np.float32) for i in range(3)), boxes, cyls)


def _sdf_xyz(px: np.ndarray, py: np.ndarray, pz: np.ndarray, boxes: np.ndarray,
             cyls: np.ndarray) -> np.ndarray:
    """:func:`_sdf` of points given as coordinate arrays (C, N) each (tool frame, m): one
    element-wise pass per primitive, no reductions over a length-3 axis (which NumPy runs slowly)."""
    d = np.full(px.shape, np.inf, np.float32)
    boxes, cyls = boxes.astype(np.float32, copy=False), cyls.astype(np.float32, copy=False)
    for j in range(boxes.shape[1]):
        b = boxes[:, j, :, None]  # (C, 6, 1)
        qx = np.abs(px - b[:, 0]) - b[:, 3]
        qy = np.abs(py - b[:, 1]) - b[:, 4]
        qz = np.abs(pz - b[:, 2]) - b[:, 5]
        inside = np.minimum(np.maximum(np.maximum(qx, qy), qz), 0)
        np.maximum(qx, 0, out=qx)
        np.maximum(qy, 0, out=qy)
        np.maximum(qz, 0, out=qz)
        out = np.sqrt(qx * qx + qy * qy + qz * qz)
        out += inside
        np.minimum(d, out, out=d)
    for j in range(cyls.shape[1]):
        c = cyls[:, j, :, None]  # (C, 5, 1)
        dx, dy = px - c[:, 0], py - c[:, 1]
        dr = np.sqrt(dx * dx + dy * dy) - c[:, 2]
        dz = np.abs(pz - 0.5 * (c[:, 3] + c[:, 4])) - 0.5 * (c[:, 4] - c[:, 3])
        inside = np.minimum(np.maximum(dr, dz), 0)
        np.maximum(dr, 0, out=dr)
        np.maximum(dz, 0, out=dz)
        out = np.sqrt(dr * dr + dz * dz)
        out += inside
        np.minimum(d, out, out=d)
    return d


def _linear_xyz(cols: Sequence[np.ndarray], M: np.ndarray) -> tuple[np.ndarray, ...]:
    """out_i = sum_j M[c, i, j] cols_j[c] for coordinate arrays cols (3 x (C, N)) and per-candidate
    3x3 matrices M (C, 3, 3): a rotation of points without NumPy's slow length-3 reductions."""
    return tuple(cols[0] * M[:, i, 0, None] + cols[1] * M[:, i, 1, None]
                 + cols[2] * M[:, i, 2, None] for i in range(3))


def _windows(corners_cam: np.ndarray, K: Intrinsics, shape: tuple[int, int]) -> np.ndarray:
    """Image windows (C, 4: u0, v0, u1, v1) covered by each candidate's corners (C, 8, 3)."""
    h, w = shape
    z = corners_cam[..., 2]
    u = K.fx * corners_cam[..., 0] / np.maximum(z, 1e-6) + K.cx
    v = K.fy * corners_cam[..., 1] / np.maximum(z, 1e-6) + K.cy
    win = np.stack([u.min(1), v.min(1), u.max(1), v.max(1)], 1)
    behind = (z <= 0.02).any(1)  # the swept gripper reaches the camera: check everything
    win[behind] = (0, 0, w - 1, h - 1)
    win[:, [0, 2]] = np.clip(win[:, [0, 2]], 0, w - 1)
    win[:, [1, 3]] = np.clip(win[:, [1, 3]], 0, h - 1)
    return win


class NearestPyramid:
    """Min-depth pyramid of a depth map: level l keeps, per 2^l x 2^l block, the depth nearest
    the camera (the highest obstacle), so sampling a window at level l misses no block."""

    def __init__(self, depth_m: np.ndarray, valid: np.ndarray, levels: int = 7) -> None:
        d = np.where(valid & (depth_m > 0), depth_m, np.inf).astype(np.float32)
        self.levels = [d]
        for _ in range(levels):
            d = self.levels[-1]
            h, w = (d.shape[0] + 1) // 2, (d.shape[1] + 1) // 2
            pad = np.full((2 * h, 2 * w), np.inf, np.float32)
            pad[: d.shape[0], : d.shape[1]] = d
            # the min of each 2x2 block, as four strided views (a reshape-and-reduce is 10x slower)
            self.levels.append(np.minimum(np.minimum(pad[0::2, 0::2], pad[0::2, 1::2]),
                                          np.minimum(pad[1::2, 0::2], pad[1::2, 1::2])))

    def sample(self, win: np.ndarray, k: int,
               K: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points (C, k*k, 3), validity (C, k*k) and block size (C,) in pixels covering each
        window at the finest level whose blocks it spans with at most k samples per side
        (camera frame, m)."""
        C = len(win)
        span = np.maximum(win[:, 2] - win[:, 0], win[:, 3] - win[:, 1]) + 1
        lvl = np.clip(np.ceil(np.log2(np.maximum(span / k, 1.0))), 0, len(self.levels) - 1)
        lvl = lvl.astype(np.int64)
        g = np.linspace(0.0, 1.0, k)
        pts = np.empty((C, k * k, 3), np.float32)
        ok = np.empty((C, k * k), bool)
        for L in np.unique(lvl):
            sel = np.flatnonzero(lvl == L)
            s = 1 << int(L)
            d = self.levels[int(L)]
            wl = win[sel] / s
            us = np.rint(wl[:, 0:1] + (wl[:, 2:3] - wl[:, 0:1]) * g).astype(np.int64)
            vs = np.rint(wl[:, 1:2] + (wl[:, 3:4] - wl[:, 1:2]) * g).astype(np.int64)
            us = np.clip(us, 0, d.shape[1] - 1)
            vs = np.clip(vs, 0, d.shape[0] - 1)
            uu = np.broadcast_to(us[:, None, :], (len(sel), k, k)).reshape(len(sel), -1)
            vv = np.broadcast_to(vs[:, :, None], (len(sel), k, k)).reshape(len(sel), -1)
            z = d[vv, uu]
            good = np.isfinite(z)
            z = np.where(good, z, 0.0)
            uc, vc = (uu + 0.5) * s - 0.5, (vv + 0.5) * s - 0.5  # block centre, full-res px
            pts[sel, :, 0] = (uc - K.cx) / K.fx * z
            pts[sel, :, 1] = (vc - K.cy) / K.fy * z
            pts[sel, :, 2] = z
            ok[sel] = good
        return pts, ok, (1 << lvl).astype(np.float64)


def _cloud_clearance(pyramid: NearestPyramid, K: Intrinsics, R: np.ndarray, t: np.ndarray,
                     shapes: list[GripperShape], params: CollisionParams,
                     shape: tuple[int, int]) -> np.ndarray:
    """Clearance (m) of each candidate's swept gripper from the measured cloud."""
    corners = np.stack([s.bound for s in shapes])  # (C, 8, 3) tool frame
    corners_cam = np.einsum("cij,cnj->cni", R, corners) + t[:, None, :]
    pts, ok, _ = pyramid.sample(_windows(corners_cam, K, shape), params.samples, K)
    Rf, tf = R.astype(np.float32), t.astype(np.float32)
    rel = [pts[..., j] - tf[:, j, None] for j in range(3)]  # (C, N) each, camera axes
    tx, ty, tz = _linear_xyz(rel, Rf.transpose(0, 2, 1))  # tool frame: R^T (p - t)
    boxes = _pad([s.boxes for s in shapes], 6, _EMPTY_BOX)
    cyls = _pad([s.cylinders for s in shapes], 5, _EMPTY_CYL)
    d = _sdf_xyz(tx, ty, tz, boxes, cyls)
    # the grasped surface: under an active cup and near the contact plane
    contact = _pad([s.contact for s in shapes], 3, np.array([np.nan, np.nan, np.nan]))
    under = np.zeros(ok.shape, bool)
    for j in range(contact.shape[1]):
        dx, dy = tx - contact[:, None, j, 0], ty - contact[:, None, j, 1]
        under |= dx * dx + dy * dy <= contact[:, None, j, 2] ** 2
    under &= tz > -params.contact_mm * 1e-3
    return np.where(ok & ~under, d, np.inf).min(1)


def _wall_clearance(workspace: Workspace | None, R: np.ndarray, t: np.ndarray,
                    shapes: list[GripperShape]) -> np.ndarray:
    """Clearance (m) of each candidate's swept gripper surface from the bin walls (inf: none)."""
    best = np.full(len(shapes), np.inf)
    if workspace is None or workspace.box is None or not workspace.box.is_bin:
        return best
    walls = [(np.linalg.inv(T), half) for T, half in workspace.box.walls()]
    # candidates with as many surface points as each other together: no padding to the most
    same_size: dict[int, list[int]] = {}
    for i, s in enumerate(shapes):
        same_size.setdefault(len(s.surface), []).append(i)
    for n, idx in same_size.items():
        if n == 0:
            continue
        surf = np.stack([shapes[i].surface for i in idx]).astype(np.float32)
        p = np.einsum("cij,cnj->cni", R[idx], surf) + t[idx][:, None, :]  # camera frame
        for Ti, half in walls:
            q = np.abs(p @ Ti[:3, :3].T + Ti[:3, 3]) - half
            qx, qy, qz = q[..., 0], q[..., 1], q[..., 2]  # the box's signed distance, per axis
            ox, oy, oz = np.maximum(qx, 0), np.maximum(qy, 0), np.maximum(qz, 0)
            d = (np.sqrt(ox * ox + oy * oy + oz * oz)
                 + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0))
            best[idx] = np.minimum(best[idx], np.where(np.isnan(d), np.inf, d).min(1))
    return best


def _hidden_gap(pyramid: NearestPyramid, K: Intrinsics, R: np.ndarray, t: np.ndarray,
                shapes: list[GripperShape], params: CollisionParams,
                noise_m: float = 0.0) -> np.ndarray:
    """Per candidate, the smallest (measured depth - depth) along the camera ray over the swept
    gripper's surface samples (m; negative: a part lies behind the measured surface, in solid
    or unseen space), less a tolerance of margin + 0.4 % of the depth + 3 x the measured depth
    noise ``noise_m``."""
    C = len(shapes)
    surf = _pad([s.surface if s.coarse is None else s.coarse for s in shapes], 3,
                np.array([np.nan, np.nan, np.nan]))
    Rf, tf = R.astype(np.float32), t.astype(np.float32)
    # camera frame R s + t (the NaN padding stays NaN)
    x, y, z = (c + tf[:, i, None] for i, c in
               enumerate(_linear_xyz([np.ascontiguousarray(surf[..., j]) for j in range(3)], Rf)))
    d = pyramid.levels[1]  # 2x2 blocks: the nearest surface of each, a little conservative
    ok = z > 0.02  # False for the NaN padding
    zs = np.where(ok, z, np.float32(1.0))
    u = np.floor((K.fx * np.where(ok, x, 0) / zs + (K.cx + 0.5)) * 0.5)
    v = np.floor((K.fy * np.where(ok, y, 0) / zs + (K.cy + 0.5)) * 0.5)
    ok &= (u >= 0) & (u < d.shape[1]) & (v >= 0) & (v < d.shape[0])
    meas = np.full(zs.shape, np.inf, np.float32)
    meas[ok] = d[v[ok].astype(np.int64), u[ok].astype(np.int64)]
    tol = np.float32(params.margin_mm * 1e-3 + 3.0 * noise_m)
    gap = meas - zs * np.float32(0.996) + tol  # inf where unmeasured or outside the image
    return gap.min(1) if C else np.zeros(0)


def check_collisions(positions_m: np.ndarray, rotations: np.ndarray,
                     footprints: Sequence[Footprint], points_m: np.ndarray, valid: np.ndarray,
                     intrinsics: Intrinsics, workspace: Workspace | None = None,
                     params: CollisionParams = CollisionParams(),
                     pyramid: NearestPyramid | None = None,
                     noise_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(collision_free (C,) bool, clearance_mm (C,) float) of C candidate grasps.

    ``noise_m`` (the cloud's measured axial noise, metres) widens the grasped-surface band
    under the cups to at least 3 x the noise and the tolerance of the hidden-part test by
    3 x the noise, so that a noisy camera's own surface is not an obstacle.

    ``positions_m`` (C, 3) and ``rotations`` (C, 3, 3) are tool poses in the camera frame;
    ``points_m`` (H, W, 3) the measured cloud with ``valid`` (H, W) marking real measurements;
    ``pyramid`` the cloud's :class:`NearestPyramid` when the caller keeps one per scene.
    """
    params.validate()
    params = noise_widened(params, noise_m)
    C = len(footprints)
    if C == 0:
        return np.zeros(0, bool), np.zeros(0)
    R = np.asarray(rotations, np.float64).reshape(C, 3, 3)
    t = np.asarray(positions_m, np.float64).reshape(C, 3)
    shapes = [gripper_shape(f, params) for f in footprints]
    pyr = pyramid or NearestPyramid(points_m[..., 2], valid)
    clear = np.minimum(_cloud_clearance(pyr, intrinsics, R, t, shapes, params, valid.shape),
                       _wall_clearance(workspace, R, t, shapes))
    clear_mm = np.minimum(clear * 1e3, CLEARANCE_CAP_MM)
    hidden = _hidden_gap(pyr, intrinsics, R, t, shapes, params, noise_m) < 0
    # a part hidden behind the measured surface collides: its clearance reads negative
    clear_mm = np.where(hidden, np.minimum(clear_mm, -params.margin_mm), clear_mm)
    return (clear_mm >= params.margin_mm) & ~hidden, clear_mm


def _slab(o: float, inv_d: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameters (s_in, s_out) where o + s d lies in lo <= x <= hi along one axis, for
    rays given by 1 / d (+-inf for rays parallel to the axis: inside for every s, or never)."""
    s1, s2 = (lo - o) * inv_d, (hi - o) * inv_d
    parallel = ~np.isfinite(inv_d)
    inside = lo <= o <= hi
    return (np.where(parallel, -np.inf if inside else np.inf, np.minimum(s1, s2)),
            np.where(parallel, np.inf if inside else -np.inf, np.maximum(s1, s2)))


def _disc_span(ox: float, oy: float, dx: np.ndarray, dy: np.ndarray,
               r: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameters (s_in, s_out) where (ox, oy) + s (dx, dy) lies within ``r`` of the
    origin (an empty span, in > out, for rays that miss)."""
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - r * r
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    along = a <= 1e-18  # parallel to the axis: inside the circle for every s, or never
    s_in = np.where(along, -np.inf if c <= 0 else np.inf, (-b - root) / a)
    s_out = np.where(along, np.inf if c <= 0 else -np.inf, (-b + root) / a)
    return s_in, np.where(disc < 0, -np.inf, s_out)


def _ray_spans(o: np.ndarray, d: tuple[np.ndarray, np.ndarray, np.ndarray],
               shape: GripperShape) -> np.ndarray:
    """Far end (camera depth, m) of the swept gripper on each ray o + s d (tool frame; d (N,)
    per axis with camera depth s), -inf where a ray misses every primitive."""
    far = np.full(d[0].shape, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = [1.0 / di for di in d]  # +-inf along axes the ray is parallel to
        for b in shape.boxes:  # axis-aligned in the tool frame: three slabs
            spans = [_slab(o[a], inv[a], b[a] - b[3 + a], b[a] + b[3 + a]) for a in range(3)]
            s_in = np.maximum.reduce([sp[0] for sp in spans])
            s_out = np.minimum.reduce([sp[1] for sp in spans])
            far = np.where(s_in <= s_out, np.maximum(far, s_out), far)
        for cx, cy, r, z0, z1 in shape.cylinders:  # axis along the tool z: disc and slab
            d_in, d_out = _disc_span(o[0] - cx, o[1] - cy, d[0], d[1], r)
            z_in, z_out = _slab(o[2], inv[2], z0, z1)
            s_in, s_out = np.maximum(d_in, z_in), np.minimum(d_out, z_out)
            far = np.where(s_in <= s_out, np.maximum(far, s_out), far)
    return far


def depth_gap(position_m: np.ndarray, rotation: np.ndarray, shape: GripperShape,
              depth_m: np.ndarray, K: Intrinsics, contact_m: float,
              max_gap_m: float = CLEARANCE_CAP_MM * 1e-3) -> float:
    """How far (m) in front of the depth image the swept gripper stays, pixel by pixel.

    For every pixel of the gripper's image window the camera ray meets the surface at the
    image's depth; the gap is that depth less the farthest depth at which the ray is still
    inside the gripper's primitives. Free space ends at the measured surface, so a negative gap
    is a part that reaches the surface or lies behind it (in solid or unseen space). Pixels
    whose surface point is the grasped surface (under an active cup, within ``contact_m`` of
    the contact plane) and rays that miss the gripper are skipped. Every pixel is tested, so
    no obstacle narrower than the cloud check's samples slips through. Returns the smallest
    gap, at most ``max_gap_m`` (pixels whose surface is farther than that behind the gripper's
    farthest point are not traced).
    """
    R = np.asarray(rotation, np.float64).reshape(3, 3)
    t = np.asarray(position_m, np.float64).reshape(3)
    h, w = depth_m.shape
    corners = shape.bound @ R.T + t
    u0, v0, u1, v1 = _windows(corners[None], K, (h, w))[0]
    u0, v0 = int(math.floor(u0)), int(math.floor(v0))
    u1, v1 = int(math.ceil(u1)), int(math.ceil(v1))
    zm = depth_m[v0:v1 + 1, u0:u1 + 1]
    near = np.isfinite(zm) & (zm > 0) & (zm < corners[:, 2].max() + max_gap_m)
    vv, uu = np.nonzero(near)
    if len(vv) == 0:
        return max_gap_m
    z = zm[vv, uu].astype(np.float64)
    rays = ((uu + (u0 - K.cx)) / K.fx, (vv + (v0 - K.cy)) / K.fy)  # camera ray per unit depth
    # tool frame: p_tool = R^T (s d - t) = s R^T d - R^T t
    d = tuple(R[0, i] * rays[0] + R[1, i] * rays[1] + R[2, i] for i in range(3))
    o = -(R.T @ t)
    far = _ray_spans(o, d, shape)
    hit = np.isfinite(far)
    grasped = grasped_surface(*(o[i] + z * d[i] for i in range(3)), shape, contact_m)
    gap = np.where(hit & ~grasped, z - far, max_gap_m)
    return float(min(max_gap_m, gap.min()))


def noise_widened(params: CollisionParams, noise_m: float) -> CollisionParams:
    """``params`` with the grasped-surface band under the cups at least 3 x the depth noise
    (m), at most the cup height: a noisy camera's own surface is not an obstacle."""
    if noise_m > 0 and 3e3 * noise_m > params.contact_mm:
        return dataclasses.replace(params, contact_mm=min(CUP_HEIGHT_MM, 3e3 * noise_m))
    return params


def nearest_depth(depth_m: np.ndarray) -> np.ndarray:
    """The depth image (m) with each pixel the nearest of its 3x3 neighbourhood: a surface seen
    in a neighbouring pixel (a thin rim seen edge-on, a silhouette a sub-pixel away) also stands
    in front of the rays of the pixels beside it."""
    import cv2

    return cv2.erode(np.ascontiguousarray(depth_m, np.float32), np.ones((3, 3), np.uint8),
                     borderType=cv2.BORDER_REPLICATE)


def confirm_collision(position_m: np.ndarray, rotation: np.ndarray, footprint: Footprint,
                      depth_m: np.ndarray, K: Intrinsics,
                      params: CollisionParams = CollisionParams(),
                      noise_m: float = 0.0,
                      known_mm: float = CLEARANCE_CAP_MM) -> tuple[bool, float]:
    """(collision_free, gap_mm) of one grasp by :func:`depth_gap` on ``depth_m`` (hole-filled,
    best :func:`nearest_depth`): free when every part of the swept gripper stays at least
    ``margin_mm`` in front of the surface, less 4 x the depth noise ``noise_m`` (the deepest
    that noise alone reaches over a few thousand pixels). The grasped-surface band under the
    active cups widens with the noise as in :func:`check_collisions`. Gaps above ``known_mm``
    (the clearance already known from the cloud check) are not traced and read as that."""
    widened = noise_widened(params, noise_m)
    shape = gripper_shape(footprint, widened)
    cap_m = min(CLEARANCE_CAP_MM, max(float(known_mm), 0.0)) * 1e-3
    gap = depth_gap(position_m, rotation, shape, depth_m, K, widened.contact_mm * 1e-3, cap_m)
    return gap >= params.margin_mm * 1e-3 - 4.0 * noise_m, gap * 1e3
