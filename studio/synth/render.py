"""Exact rendering by ray casting (open3d ``RaycastingScene``): depth, ids, normals, shadows.

Everything here is noise-free geometry; :mod:`studio.synth.sensor` turns it into a measurement.
Depth is the camera-frame z in metres (inf where a ray hits nothing), normals are unit vectors
facing the camera, points are in the bin frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from .camera import Camera, camera_rays
from .layout import PlacedObject
from .objects import Material, Part

__all__ = ["RenderPart", "SceneGeometry", "Hits", "Render", "scene_geometry", "render"]

_INVALID = o3d.t.geometry.RaycastingScene.INVALID_ID


@dataclass
class RenderPart:
    """One mesh in the bin frame with what the renderer needs to shade and label it."""

    vertices_bin: np.ndarray  # (N, 3) float32, metres
    triangles: np.ndarray  # (M, 3) uint32
    vertex_normals_bin: np.ndarray | None  # (N, 3) for smooth parts, else None (face normals)
    material: Material
    uv_mode: str
    T_texture_bin: np.ndarray  # 4x4: bin frame -> the part's texture frame
    instance_id: int  # 0 = bin / ground, else the object id


@dataclass
class SceneGeometry:
    """All meshes of a scene (bin frame)."""

    parts: list[RenderPart]

    def raycasting_scene(self, opaque_only: bool = False
                         ) -> tuple[o3d.t.geometry.RaycastingScene, np.ndarray]:
        """An open3d scene and the map geometry id -> part index."""
        scene = o3d.t.geometry.RaycastingScene()
        ids = []
        for i, p in enumerate(self.parts):
            if opaque_only and p.material.transparent:
                continue
            gid = scene.add_triangles(o3d.core.Tensor(p.vertices_bin), o3d.core.Tensor(p.triangles))
            ids.append((gid, i))
        lut = np.full(max((g for g, _ in ids), default=-1) + 1, -1, np.int32)
        for g, i in ids:
            lut[g] = i
        return scene, lut

    @property
    def transparent_parts(self) -> np.ndarray:
        """Bool per part: is it transparent."""
        return np.array([p.material.transparent for p in self.parts], dtype=bool)

    @property
    def part_instances(self) -> np.ndarray:
        """Instance id per part."""
        return np.array([p.instance_id for p in self.parts], dtype=np.int32)


def _render_part(part: Part, T_bin_object: np.ndarray, instance_id: int) -> RenderPart:
    """A Part moved into the bin frame."""
    mesh = part.mesh
    R, t = T_bin_object[:3, :3], T_bin_object[:3, 3]
    verts = (np.asarray(mesh.vertices) @ R.T + t).astype(np.float32)
    normals = None
    if part.smooth:
        normals = (part.vertex_normals @ R.T).astype(np.float32)
    T_texture_bin = part.T_texture_object @ np.linalg.inv(T_bin_object)
    return RenderPart(verts, np.asarray(mesh.faces, dtype=np.uint32), normals, part.material,
                      part.uv_mode, T_texture_bin, instance_id)


def scene_geometry(placed: list[PlacedObject], environment: list[Part],
                   include_objects: bool = True) -> SceneGeometry:
    """The meshes of placed objects (ids from the layout) and of the bin/ground (id 0)."""
    parts = [_render_part(p, np.eye(4), 0) for p in environment]
    if include_objects:
        for obj in placed:
            parts += [_render_part(p, obj.T_bin_object, obj.id) for p in obj.spec.parts]
    return SceneGeometry(parts)


@dataclass
class Hits:
    """One surface per pixel: depth z (m), part index (-1 = none), point and normal (bin frame)."""

    depth_m: np.ndarray  # (H, W) float32, inf = no hit
    part: np.ndarray  # (H, W) int32
    points_bin: np.ndarray  # (H, W, 3) float32
    normals_bin: np.ndarray  # (H, W, 3) float32, unit, facing the camera

    @property
    def hit(self) -> np.ndarray:
        """Pixels whose ray hit something (H, W) bool."""
        return self.part >= 0


@dataclass
class Render:
    """Exact render of a scene from one camera."""

    camera: Camera
    first: Hits  # the first surface along each ray, transparent or not
    opaque: Hits  # the first opaque surface along each ray (seen through transparent ones)
    instances: np.ndarray  # (H, W) int32 instance id of the first surface, 0 = bin / ground / none
    transparent: np.ndarray  # (H, W) bool: the first surface is transparent
    projector_lit: np.ndarray  # (H, W) bool: the opaque surface is seen by the projector

    def normals_camera(self, which: str = "first") -> np.ndarray:
        """Normals (H, W, 3) of ``first`` or ``opaque`` hits in the camera frame."""
        hits = self.first if which == "first" else self.opaque
        R = self.camera.T_bin_camera[:3, :3].astype(np.float32)
        return np.einsum("hwj,ji->hwi", hits.normals_bin, R)

    def points_camera(self, which: str = "first") -> np.ndarray:
        """Points (H, W, 3) of ``first`` or ``opaque`` hits in the camera frame (m)."""
        hits = self.first if which == "first" else self.opaque
        T = np.linalg.inv(self.camera.T_bin_camera).astype(np.float32)
        return np.einsum("hwj,ij->hwi", hits.points_bin, T[:3, :3]) + T[:3, 3]


def _hits_from(result: dict, rays: np.ndarray, lut: np.ndarray, geometry: SceneGeometry) -> Hits:
    """Convert an open3d cast result (N rays) to Hits with smooth normals where asked for."""
    t = result["t_hit"].numpy().astype(np.float32)
    gid = result["geometry_ids"].numpy()
    valid = gid != _INVALID
    part = np.full(t.shape, -1, np.int32)
    part[valid] = lut[gid[valid]]
    origin, direction = rays[:, :3], rays[:, 3:]
    points = origin + direction * np.where(valid, t, 0.0)[:, None]
    normals = result["primitive_normals"].numpy().astype(np.float32)
    prim = result["primitive_ids"].numpy()
    uvs = result["primitive_uvs"].numpy()
    for i in np.unique(part[valid]):
        rp = geometry.parts[int(i)]
        if rp.vertex_normals_bin is None:
            continue
        sel = np.nonzero(part == i)[0]
        tri = rp.triangles[prim[sel]]
        u, v = uvs[sel, 0:1], uvs[sel, 1:2]
        n = (1 - u - v) * rp.vertex_normals_bin[tri[:, 0]] + u * rp.vertex_normals_bin[tri[:, 1]] \
            + v * rp.vertex_normals_bin[tri[:, 2]]
        normals[sel] = n
    norm = np.sqrt(np.einsum("ij,ij->i", normals, normals))[:, None]
    normals = normals / np.maximum(norm, 1e-12)
    flip = np.einsum("ij,ij->i", normals, direction) > 0
    normals[flip] *= -1
    depth = np.where(valid, t, np.inf).astype(np.float32)
    return Hits(depth, part, points.astype(np.float32), normals)


def _cast(scene: o3d.t.geometry.RaycastingScene, rays: np.ndarray) -> dict:
    """open3d cast_rays on an (N, 6) float32 array."""
    return scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays, dtype=np.float32)))


def _merge(a: Hits, b: Hits, sel: np.ndarray) -> None:
    """Overwrite entries ``sel`` of the flat Hits ``a`` with the flat Hits ``b`` (len = sel.sum())."""
    a.depth_m[sel], a.part[sel] = b.depth_m, b.part
    a.points_bin[sel], a.normals_bin[sel] = b.points_bin, b.normals_bin


def render(geometry: SceneGeometry, camera: Camera) -> Render:
    """Ray cast every pixel: first and first-opaque surfaces, ids, normals, projector shadows."""
    H, W = camera.height, camera.width
    rays = camera_rays(camera).reshape(-1, 6)
    scene, lut = geometry.raycasting_scene()
    first = _hits_from(_cast(scene, rays), rays, lut, geometry)
    transparent_part = geometry.transparent_parts
    opaque = Hits(first.depth_m.copy(), first.part.copy(), first.points_bin.copy(), first.normals_bin.copy())
    through = first.hit & transparent_part[np.maximum(first.part, 0)]
    opaque_scene, opaque_lut = geometry.raycasting_scene(opaque_only=True)
    idx = np.nonzero(through)[0]
    if idx.size:  # the first opaque surface behind: the same rays without transparent parts
        sel = np.zeros(len(first.part), bool)
        sel[idx] = True
        behind = _hits_from(_cast(opaque_scene, rays[idx]), rays[idx], opaque_lut, geometry)
        _merge(opaque, behind, sel)
    lit = _projector_visible(opaque_scene, camera, opaque)
    inst = np.where(first.hit, geometry.part_instances[np.maximum(first.part, 0)], 0)
    shape = (H, W)
    return Render(
        camera=camera,
        first=_reshape(first, shape),
        opaque=_reshape(opaque, shape),
        instances=inst.reshape(shape).astype(np.int32),
        transparent=through.reshape(shape),
        projector_lit=lit.reshape(shape),
    )


def _projector_visible(opaque_scene: o3d.t.geometry.RaycastingScene, camera: Camera,
                       hits: Hits) -> np.ndarray:
    """True where the opaque surface point sees the projector (transparent parts cast no shadow)."""
    proj = camera.projector_bin_m.astype(np.float32)
    ok = hits.hit
    p = hits.points_bin[ok] + hits.normals_bin[ok] * np.float32(2e-4)
    d = proj[None, :] - p
    rays = np.concatenate([p, d], axis=1).astype(np.float32)
    occluded = opaque_scene.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=1.0).numpy()
    lit = np.zeros(len(ok), bool)
    lit[ok] = ~occluded.astype(bool)
    return lit


def _reshape(h: Hits, shape: tuple[int, int]) -> Hits:
    """Flat Hits -> image-shaped Hits."""
    H, W = shape
    return Hits(h.depth_m.reshape(H, W), h.part.reshape(H, W), h.points_bin.reshape(H, W, 3),
                h.normals_bin.reshape(H, W, 3))
