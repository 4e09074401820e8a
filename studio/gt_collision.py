"""Ground-truth collision of returned grasps: the swept gripper against the exact scene meshes.

For a synthetic scene the meshes (bin or table and room, instance 0; objects, instance > 0) are
regenerated from the scene's ``scene.json`` (category, seed, scene type, object mix; the layout
does not depend on the image size) and checked against the recorded object poses. The gripper
is :func:`studio.collision.gripper_shape` (body box, cups, approach sweep), in each grasp's tool
frame (z = approach, origin = the contact point).

Rule: a grasp collides when a surface sample of any mesh lies strictly inside a primitive of
the swept gripper (signed distance < 0), except samples under an active cup (within its radius
+ 1 mm) less than ``contact_mm`` above the contact plane: the grasped surface, the same
exclusion as the measured-cloud check. No margin is added (the check on the measured cloud
uses ``margin_mm``; this one asks whether the solids intersect).

Sampling bound: each triangle that meets the gripper's tool-frame bounding box is clipped to
it and sampled on a barycentric grid whose sub-triangles have edges <= ``spacing_mm`` (default
1 mm); every point of such a triangle lies within spacing / sqrt(3) of a sample (the largest
circumradius of a triangle with edges <= s, or s / 2 for an obtuse one). The signed distance is
1-Lipschitz, so every surface point deeper than spacing / sqrt(3) (0.58 mm) inside the swept
gripper is found; shallower grazes can be missed, and nothing is flagged that does not
intersect (every flagged sample is a surface point inside the solid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .collision import CollisionParams, GripperShape, _sdf, grasped_surface, gripper_shape
from .errors import StudioError
from .footprints import Footprint
from .scene_io import Scene

__all__ = ["GTMeshes", "DEFAULT_SPACING_MM", "scene_meshes", "sample_triangles",
           "clip_triangle", "grasp_intersects", "meshes_from_parts"]

#: Largest edge of the sampling grid's sub-triangles (mm).
DEFAULT_SPACING_MM = 1.0


@dataclass(frozen=True)
class GTMeshes:
    """All triangles of a scene in the camera frame (metres) with their instance id."""

    triangles: np.ndarray
    """(M, 3, 3) float64: vertices of each triangle."""
    instance: np.ndarray
    """(M,) int32: 0 = bin / table / room, else the object id."""


def meshes_from_parts(parts: list[tuple[np.ndarray, np.ndarray, int]],
                      T_camera_world: np.ndarray | None = None) -> GTMeshes:
    """GTMeshes of (vertices (N, 3) m, faces (F, 3), instance id) parts, moved by a 4x4 pose."""
    T = np.eye(4) if T_camera_world is None else np.asarray(T_camera_world, np.float64)
    tris, ids = [], []
    for verts, faces, iid in parts:
        v = np.asarray(verts, np.float64) @ T[:3, :3].T + T[:3, 3]
        f = np.asarray(faces, np.int64).reshape(-1, 3)
        tris.append(v[f])
        ids.append(np.full(len(f), int(iid), np.int32))
    if not tris:
        return GTMeshes(np.zeros((0, 3, 3)), np.zeros(0, np.int32))
    return GTMeshes(np.concatenate(tris), np.concatenate(ids))


def _synth_options(meta: dict[str, Any]) -> tuple[str, Any]:
    """(category spec, SynthOptions or None) that regenerate the scene described by ``meta``."""
    from .synth.options import SynthOptions, parse_category

    label = str(meta.get("category", ""))
    _, _, slice_opts = parse_category(label)
    if slice_opts is not None:
        return label, None
    syn = meta.get("synth") or {}
    scene_type = str(syn.get("scene_type", "bin"))
    mix = str(syn.get("object_mix", "classic"))
    meshes = "pybullet" if any(o.get("kind") == "pybullet_mesh" for o in meta.get("objects", [])) \
        else "none"
    return label, SynthOptions(camera=str(syn.get("camera_preset", "zivid-two")), scene=scene_type,
                               objects=mix if mix in ("classic", "extended") else "auto",
                               meshes=meshes)


def scene_meshes(scene: Scene, tol_m: float = 1e-5) -> GTMeshes:
    """The exact meshes of a synthetic scene, regenerated from its scene.json (camera frame)."""
    meta = scene.meta
    if meta.get("source") != "studio synth" or "seed" not in meta or "T_bin_camera" not in meta:
        raise StudioError("ground-truth meshes need a scene made by `studio synth` "
                          "(scene.json with source, category, seed, T_bin_camera)",
                          file=scene.path, field="scene.json")
    from .synth.generate import synthesize

    label, opts = _synth_options(meta)
    res = synthesize(label, int(meta["seed"]), (64, 40), options=opts)
    placed = {o.id: o.T_bin_object for o in res.placed}
    recorded = {int(o["id"]): np.asarray(o["T_bin_object"], np.float64)
                for o in meta.get("objects", [])}
    if set(placed) != set(recorded) or any(
            np.abs(placed[k] - recorded[k]).max() > tol_m for k in recorded):
        raise StudioError("the regenerated layout differs from scene.json (another generator "
                          "version or options): no ground-truth meshes", file=scene.path,
                          field="objects")
    T_camera_bin = np.linalg.inv(np.asarray(meta["T_bin_camera"], np.float64))
    parts = [(p.vertices_bin, p.triangles, p.instance_id) for p in res.geometry.parts]
    return meshes_from_parts(parts, T_camera_bin)


def _bary_grid(n: int) -> np.ndarray:
    """Barycentric weights (K, 3) of the grid with n subdivisions per edge."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = (i + j) <= n
    a, b = i[keep] / n, j[keep] / n
    return np.stack([1 - a - b, a, b], 1)


def sample_triangles(tris: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points (K, 3) on triangles (M, 3, 3): grids whose sub-triangles have edges <= spacing."""
    if len(tris) == 0:
        return np.zeros((0, 3))
    edges = np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=-1).max(1)
    n = np.maximum(1, np.ceil(edges / spacing_m - 1e-9)).astype(np.int64)
    out = []
    for k in np.unique(n):
        sel = tris[n == k]
        w = _bary_grid(int(k))
        out.append(np.einsum("kj,mjd->mkd", w, sel).reshape(-1, 3))
    return np.concatenate(out)


def clip_triangle(tri: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The part of a triangle (3, 3) inside the box [lo, hi], as triangles (K, 3, 3) (a fan)."""
    poly = [np.asarray(p, np.float64) for p in tri]
    for axis in range(3):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            if not poly:
                break
            out = []
            for a, b in zip(poly, poly[1:] + poly[:1]):
                da, db = sign * (a[axis] - bound), sign * (b[axis] - bound)
                if da >= 0:
                    out.append(a)
                if (da >= 0) != (db >= 0):
                    out.append(a + (b - a) * (da / (da - db)))
            poly = out
    if len(poly) < 3:
        return np.zeros((0, 3, 3))
    return np.array([[poly[0], poly[i], poly[i + 1]] for i in range(1, len(poly) - 1)])


def _shape_bounds(shape: GripperShape) -> tuple[np.ndarray, np.ndarray]:
    """Tool-frame axis-aligned bounds (lo, hi) of the swept gripper (m)."""
    b = shape.bound
    return b.min(0), b.max(0)


def _samples_in_bound(tris_tool: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      spacing_m: float) -> np.ndarray:
    """Samples (K, 3, tool frame) of the triangles' parts inside [lo, hi]."""
    tmin, tmax = tris_tool.min(1), tris_tool.max(1)
    near = ((tmax >= lo) & (tmin <= hi)).all(1)
    tris = tris_tool[near]
    if len(tris) == 0:
        return np.zeros((0, 3))
    inside = ((tris.min(1) >= lo) & (tris.max(1) <= hi)).all(1)
    small = np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=-1).max(1) <= 4 * spacing_m
    keep = [tris[inside | small]]
    for t in tris[~(inside | small)]:
        keep.append(clip_triangle(t, lo, hi))
    return sample_triangles(np.concatenate(keep), spacing_m)


def grasp_intersects(position_m: np.ndarray, rotation: np.ndarray, footprint: Footprint,
                     meshes: GTMeshes, params: CollisionParams = CollisionParams(),
                     spacing_mm: float = DEFAULT_SPACING_MM) -> tuple[bool, set[int]]:
    """(collides, instance ids hit) of one grasp (tool pose in the camera frame, m) vs meshes."""
    if not (math.isfinite(spacing_mm) and 0.05 <= spacing_mm <= 10.0):
        raise StudioError("out of range", field="spacing_mm", expected="0.05..10 mm",
                          actual=spacing_mm)
    R = np.asarray(rotation, np.float64).reshape(3, 3)
    t = np.asarray(position_m, np.float64).reshape(3)
    shape = gripper_shape(footprint, params)
    lo, hi = _shape_bounds(shape)
    tris_tool = (meshes.triangles - t) @ R  # row-vector form of R^T (p - t)
    near = ((tris_tool.max(1) >= lo) & (tris_tool.min(1) <= hi)).all(1)
    tris_tool, inst = tris_tool[near], meshes.instance[near]
    s = spacing_mm * 1e-3
    hits: set[int] = set()
    for iid in np.unique(inst):
        p = _samples_in_bound(tris_tool[inst == iid], lo, hi, s)
        if len(p) == 0:
            continue
        d = _sdf(p[None].astype(np.float32), shape.boxes[None].astype(np.float32),
                 shape.cylinders[None].astype(np.float32))[0]
        under = grasped_surface(p[:, 0], p[:, 1], p[:, 2], shape, params.contact_mm * 1e-3)
        if ((d < 0) & ~under).any():
            hits.add(int(iid))
    return bool(hits), hits
