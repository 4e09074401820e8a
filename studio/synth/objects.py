"""Meshes of the synthetic scene: objects (boxes, cylinders, blister packs, bags), bin and floor.

Every mesh is a :class:`trimesh.Trimesh` in metres. An object is a list of :class:`Part` in its
own frame, whose origin is the object's centre of mass, z up; the bin frame has its origin at
the centre of the bin's inner floor, z up, x along the bin's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

__all__ = [
    "Material",
    "Part",
    "ObjectSpec",
    "BinConfig",
    "box_mesh",
    "cylinder_mesh",
    "spherical_cap_mesh",
    "pillow_mesh",
    "area_weighted_normals",
    "make_object",
    "bin_parts",
    "ground_part",
    "TEXTURES",
    "UV_MODES",
]

#: Procedural textures known to :mod:`studio.synth.textures`.
TEXTURES = ("plain", "carton", "label", "stripes", "mottled")
#: How a part's texture coordinates are taken from its texture frame.
UV_MODES = ("box", "cylinder", "planar")


@dataclass(frozen=True)
class Material:
    """Surface appearance: linear RGB albedo in [0, 1], a procedural texture and optics."""

    rgb: tuple[float, float, float]
    texture: str = "plain"
    texture_seed: int = 0
    transparent: bool = False
    gloss: float = 0.0  # strength of the specular highlight, 0 (matte) .. 1 (shiny foil, metal)

    def __post_init__(self) -> None:
        if self.texture not in TEXTURES:
            raise ValueError(f"unknown texture {self.texture!r}, expected one of {TEXTURES}")


@dataclass
class Part:
    """One mesh of an object in the object frame (metres) with its material and texture frame."""

    mesh: trimesh.Trimesh
    material: Material
    smooth: bool = False  # interpolate vertex normals (curved surfaces) instead of face normals
    uv_mode: str = "box"
    T_texture_object: np.ndarray = field(default_factory=lambda: np.eye(4))
    mass_weight: float = 1.0  # density relative to the object's other parts (0 = hollow shell)
    normals: np.ndarray | None = None  # (N, 3) exact vertex normals; None: trimesh's averages

    def __post_init__(self) -> None:
        if self.uv_mode not in UV_MODES:
            raise ValueError(f"unknown uv_mode {self.uv_mode!r}, expected one of {UV_MODES}")

    @property
    def vertex_normals(self) -> np.ndarray:
        """Unit vertex normals (N, 3) in the object frame (area-weighted where not exact)."""
        if self.normals is None:
            self.normals = area_weighted_normals(np.asarray(self.mesh.vertices), np.asarray(self.mesh.faces))
        return self.normals

    def transform(self, T: np.ndarray) -> None:
        """Move the part by the rigid 4x4 ``T`` (mesh, normals and texture frame follow)."""
        self.mesh.apply_transform(T)
        if self.normals is not None:
            self.normals = self.normals @ T[:3, :3].T
        self.T_texture_object = self.T_texture_object @ np.linalg.inv(T)


@dataclass
class ObjectSpec:
    """An object before placement: its parts (object frame, origin at the centre of mass)."""

    kind: str
    parts: list[Part]
    dims_mm: dict[str, float]
    stack_on_previous: bool = False  # place on top of the object placed just before (stacks)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def transparent(self) -> bool:
        """True if every part is transparent (the whole object returns no reliable depth)."""
        return all(p.material.transparent for p in self.parts)

    @property
    def partly_transparent(self) -> bool:
        """True if at least one part is transparent."""
        return any(p.material.transparent for p in self.parts)

    def combined_mesh(self) -> trimesh.Trimesh:
        """All parts as one mesh (object frame, metres)."""
        return trimesh.util.concatenate([p.mesh for p in self.parts])


@dataclass(frozen=True)
class BinConfig:
    """A plastic bin: inner size at the top (mm), wall and floor thickness, draft and rim."""

    inner_length_mm: float = 600.0
    inner_width_mm: float = 400.0
    inner_height_mm: float = 200.0
    wall_mm: float = 8.0
    floor_mm: float = 8.0
    draft_deg: float = 2.0  # walls lean outwards by this angle (the floor is smaller than the top)
    rim_mm: float = 25.0  # width of the flange around the top
    rim_thickness_mm: float = 6.0

    @property
    def floor_half_extents_m(self) -> tuple[float, float]:
        """Half length and half width (m) of the inner floor (smaller than the top by the draft)."""
        inset = self.inner_height_mm * math.tan(math.radians(self.draft_deg))
        return ((self.inner_length_mm / 2 - inset) / 1000.0, (self.inner_width_mm / 2 - inset) / 1000.0)

    @property
    def height_m(self) -> float:
        """Inner height (m) from the floor's top surface to the rim."""
        return self.inner_height_mm / 1000.0


# ----------------------------------------------------------------------------------------------
# mesh factories


def area_weighted_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals (N, 3): the area-weighted mean of the adjacent face normals."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # 2 x area x normal
    acc = np.zeros_like(v)
    for k in range(3):
        np.add.at(acc, f[:, k], cross)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    return acc / np.maximum(norm, 1e-300)


def box_mesh(length_m: float, width_m: float, height_m: float) -> trimesh.Trimesh:
    """Box centred at the origin, extents along x, y, z (metres)."""
    return trimesh.creation.box(extents=(length_m, width_m, height_m))


def cylinder_mesh(radius_m: float, height_m: float, sections: int = 64) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Cylinder centred at the origin, axis along z (metres), and its exact vertex normals.

    Mantle and caps have their own vertices so that interpolated normals are radial on the
    mantle and axial on the caps (a sharp rim).
    """
    phi = np.linspace(0.0, 2 * math.pi, sections, endpoint=False)
    ring = np.stack([radius_m * np.cos(phi), radius_m * np.sin(phi)], -1)
    radial = np.stack([np.cos(phi), np.sin(phi), np.zeros(sections)], -1)
    h = height_m / 2
    z = np.zeros((sections, 1))
    verts = [np.hstack([ring, z - h]), np.hstack([ring, z + h]),  # mantle bottom, top
             np.hstack([ring, z - h]), [[0, 0, -h]],  # bottom cap ring, centre
             np.hstack([ring, z + h]), [[0, 0, h]]]  # top cap ring, centre
    normals = [radial, radial, np.tile([0, 0, -1.0], (sections + 1, 1)),
               np.tile([0, 0, 1.0], (sections + 1, 1))]
    i = np.arange(sections)
    j = (i + 1) % sections
    S = sections
    mantle = np.concatenate([np.stack([i, j, S + j], -1), np.stack([i, S + j, S + i], -1)])
    bc, tc = 3 * S, 4 * S + 1  # cap centres
    bottom = np.stack([np.full(S, bc), 2 * S + j, 2 * S + i], -1)
    top = np.stack([np.full(S, tc), 3 * S + 1 + i, 3 * S + 1 + j], -1)
    mesh = trimesh.Trimesh(np.vstack(verts), np.concatenate([mantle, bottom, top]), process=False)
    return mesh, np.vstack(normals)


def spherical_cap_mesh(base_radius_m: float, height_m: float, rings: int = 10,
                       sections: int = 32) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Closed spherical cap (dome) standing on z = 0, apex at z = height_m (metres), and its
    exact vertex normals (radial on the dome, -z on the separate base disc)."""
    if not 0 < height_m <= base_radius_m:
        raise ValueError("a cap needs 0 < height <= base radius")
    radius = (base_radius_m**2 + height_m**2) / (2.0 * height_m)
    centre_z = height_m - radius
    theta_max = math.asin(min(1.0, base_radius_m / radius))
    theta = np.linspace(0.0, theta_max, rings + 1)[1:]
    phi = np.linspace(0.0, 2 * math.pi, sections, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    dirs = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    ring_pts = dirs * radius + [0.0, 0.0, centre_z]
    ring_pts[-sections:, 2] = 0.0  # the last ring lies exactly on the base plane
    base_ring = ring_pts[-sections:].copy()
    verts = np.vstack([[0.0, 0.0, height_m], ring_pts, base_ring, [0.0, 0.0, 0.0]])
    normals = np.vstack([[0.0, 0.0, 1.0], dirs, np.tile([0.0, 0.0, -1.0], (sections + 1, 1))])
    apex, base = 0, len(verts) - 1
    S = sections
    faces = []
    ring = lambda r, s: 1 + r * S + (s % S)  # noqa: E731 - index helper
    for k in range(S):
        faces.append([apex, ring(0, k), ring(0, k + 1)])
    for r in range(rings - 1):
        for k in range(S):
            a, b = ring(r, k), ring(r, k + 1)
            c, d = ring(r + 1, k), ring(r + 1, k + 1)
            faces += [[a, c, d], [a, d, b]]
    b0 = 1 + rings * S
    for k in range(S):
        faces.append([base, b0 + (k + 1) % S, b0 + k])
    return trimesh.Trimesh(verts, np.array(faces), process=False), normals


def _grid_solid(xs: np.ndarray, ys: np.ndarray, top: np.ndarray) -> trimesh.Trimesh:
    """Closed solid between z = 0 and the height field ``top`` (ny, nx) over the grid xs, ys."""
    ny, nx = top.shape
    gx, gy = np.meshgrid(xs, ys)
    top_v = np.stack([gx, gy, top], -1).reshape(-1, 3)
    bot_v = np.stack([gx, gy, np.zeros_like(top)], -1).reshape(-1, 3)
    verts = np.vstack([top_v, bot_v])
    off = ny * nx
    idx = np.arange(off).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    top_f = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    bot_f = top_f[:, ::-1] + off
    ring = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]])
    nxt = np.roll(ring, -1)
    side = np.concatenate([np.stack([ring, ring + off, nxt + off], -1), np.stack([ring, nxt + off, nxt], -1)])
    mesh = trimesh.Trimesh(verts, np.concatenate([top_f, bot_f, side]), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def pillow_mesh(length_m: float, width_m: float, thickness_m: float, wrinkle_m: float,
                wavelength_m: float, rng: np.random.Generator, spacing_m: float = 0.003) -> trimesh.Trimesh:
    """A bag: flat bottom on z = 0, a rounded wrinkled top of peak height ``thickness_m``."""
    nx = int(np.clip(round(length_m / spacing_m), 8, 90)) + 1
    ny = int(np.clip(round(width_m / spacing_m), 8, 90)) + 1
    xs = np.linspace(-length_m / 2, length_m / 2, nx)
    ys = np.linspace(-width_m / 2, width_m / 2, ny)
    gx, gy = np.meshgrid(xs, ys)
    ex = np.clip(1.0 - np.abs(2 * gx / length_m) ** 4, 0.0, 1.0)
    ey = np.clip(1.0 - np.abs(2 * gy / width_m) ** 4, 0.0, 1.0)
    shape = np.sqrt(ex * ey)
    wrinkles = np.zeros_like(gx)
    for _ in range(4):
        ang = rng.uniform(0, math.pi)
        lam = wavelength_m * rng.uniform(0.6, 1.6)
        phase = rng.uniform(0, 2 * math.pi)
        coord = gx * math.cos(ang) + gy * math.sin(ang)
        wrinkles += rng.uniform(0.4, 1.0) * np.sin(2 * math.pi * coord / lam + phase)
    crease_ang = rng.uniform(0, math.pi)
    along = gx * math.cos(crease_ang) + gy * math.sin(crease_ang)
    crease = np.abs(np.sin(math.pi * along / (2 * wavelength_m)))
    wrinkles = wrinkles / 2.0 - 0.8 * crease
    seam = 0.002
    top = seam + (thickness_m - seam) * shape + wrinkle_m * wrinkles * shape
    top = np.maximum(top, seam)
    top[0, :] = top[-1, :] = seam
    top[:, 0] = top[:, -1] = seam
    return _grid_solid(xs, ys, top)


# ----------------------------------------------------------------------------------------------
# objects


def _rotation_to_x() -> np.ndarray:
    """4x4 rotation taking the z axis to the x axis (a cylinder lying along x)."""
    return trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0])


def make_object(kind: str, dims_mm: dict[str, float], materials: list[Material],
                rng: np.random.Generator | None = None, **info: Any) -> ObjectSpec:
    """Build an object of ``kind`` with dimensions in mm; parts are re-centred on the COM.

    kinds: ``box`` (length, width, height), ``cylinder`` (radius, length, lying 0/1),
    ``blister`` (length, width, dome_radius, dome_height, rows, cols),
    ``bag`` (length, width, thickness, wrinkle, wavelength).
    ``materials`` holds the main material first (blister: card, then domes).
    """
    mm = 1e-3
    parts: list[Part]
    if kind == "box":
        mesh = box_mesh(dims_mm["length"] * mm, dims_mm["width"] * mm, dims_mm["height"] * mm)
        parts = [Part(mesh, materials[0], uv_mode="box")]
    elif kind == "cylinder":
        mesh, normals = cylinder_mesh(dims_mm["radius"] * mm, dims_mm["length"] * mm)
        part = Part(mesh, materials[0], smooth=True, uv_mode="cylinder", normals=normals)
        if dims_mm.get("lying", 0):
            part.transform(_rotation_to_x())
        parts = [part]
    elif kind == "blister":
        L, W, t = dims_mm["length"] * mm, dims_mm["width"] * mm, dims_mm.get("card", 1.5) * mm
        card = Part(box_mesh(L, W, t), materials[0], uv_mode="box")
        card.transform(_translation([0, 0, t / 2]))
        parts = [card]
        rows, cols = int(dims_mm["rows"]), int(dims_mm["cols"])
        r, h = dims_mm["dome_radius"] * mm, dims_mm["dome_height"] * mm
        for i in range(rows):
            for j in range(cols):
                x = (j - (cols - 1) / 2) * (L / cols)
                y = (i - (rows - 1) / 2) * (W / rows)
                mesh, normals = spherical_cap_mesh(r, h)
                dome = Part(mesh, materials[1], smooth=True, uv_mode="planar", mass_weight=0.05,
                            normals=normals)
                dome.transform(_translation([x, y, t]))
                parts.append(dome)
    elif kind == "bag":
        if rng is None:
            raise ValueError("a bag needs an rng for its wrinkles")
        mesh = pillow_mesh(dims_mm["length"] * mm, dims_mm["width"] * mm, dims_mm["thickness"] * mm,
                           dims_mm["wrinkle"] * mm, dims_mm["wavelength"] * mm, rng)
        parts = [Part(mesh, materials[0], smooth=True, uv_mode="planar")]
    else:
        raise ValueError(f"unknown object kind {kind!r}")
    _recentre_on_com(parts)
    return ObjectSpec(kind=kind, parts=parts, dims_mm=dict(dims_mm), info=dict(info))


def _translation(t: list[float] | np.ndarray) -> np.ndarray:
    """4x4 homogeneous translation."""
    T = np.eye(4)
    T[:3, 3] = t
    return T


def _recentre_on_com(parts: list[Part]) -> None:
    """Move all parts so that the mass-weighted centre of mass is at the origin."""
    weights = np.array([p.mass_weight * abs(p.mesh.volume) for p in parts])
    centres = np.array([p.mesh.center_mass for p in parts])
    com = (weights[:, None] * centres).sum(0) / max(weights.sum(), 1e-12)
    T = _translation(-com)
    for p in parts:
        p.transform(T)


# ----------------------------------------------------------------------------------------------
# bin and floor


def _hexahedron(bottom: list[list[float]], top: list[list[float]]) -> trimesh.Trimesh:
    """Closed solid between two quads (4 xyz corners each, same winding), metres."""
    verts = np.asarray(bottom + top, dtype=np.float64)
    faces = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
    for i in range(4):
        j = (i + 1) % 4
        faces += [[i, j, 4 + j], [i, 4 + j, 4 + i]]
    mesh = trimesh.Trimesh(verts, np.array(faces), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def bin_parts(cfg: BinConfig, material: Material) -> list[Part]:
    """The bin in the bin frame: floor slab, four drafted walls and the rim flange (metres)."""
    mm = 1e-3
    fx, fy = cfg.floor_half_extents_m
    tx, ty = cfg.inner_length_mm / 2 * mm, cfg.inner_width_mm / 2 * mm
    h, t, fl = cfg.height_m, cfg.wall_mm * mm, cfg.floor_mm * mm
    meshes = [box_mesh(2 * (fx + t), 2 * (fy + t), fl)]
    meshes[0].apply_translation([0, 0, -fl / 2])
    for sx in (-1, 1):  # walls at +-x, spanning the full width
        quads = []
        for x, y, z in ((fx, fy + t, -fl), (tx, ty + t, h)):
            quads.append([[sx * x, -y, z], [sx * (x + t), -y, z], [sx * (x + t), y, z], [sx * x, y, z]])
        meshes.append(_hexahedron(*quads))
    for sy in (-1, 1):  # walls at +-y, between the x walls
        quads = []
        for x, y, z in ((fx, fy, -fl), (tx, ty, h)):
            quads.append([[-x, sy * y, z], [x, sy * y, z], [x, sy * (y + t), z], [-x, sy * (y + t), z]])
        meshes.append(_hexahedron(*quads))
    rim, rt = cfg.rim_mm * mm, cfg.rim_thickness_mm * mm
    outer_x, outer_y = tx + t + rim, ty + t + rim
    for sx in (-1, 1):
        m = box_mesh(rim + t, 2 * outer_y, rt)
        m.apply_translation([sx * (tx + (rim + t) / 2), 0, h - rt / 2])
        meshes.append(m)
    for sy in (-1, 1):
        m = box_mesh(2 * outer_x, rim + t, rt)
        m.apply_translation([0, sy * (ty + (rim + t) / 2), h - rt / 2])
        meshes.append(m)
    mesh = trimesh.util.concatenate(meshes)
    return [Part(mesh, material, uv_mode="box")]


def ground_part(cfg: BinConfig, material: Material, half_extent_m: float = 2.0) -> Part:
    """The floor (e.g. a conveyor) the bin stands on: a large slab whose top is the bin's bottom."""
    fl = cfg.floor_mm * 1e-3
    mesh = box_mesh(2 * half_extent_m, 2 * half_extent_m, 0.02)
    mesh.apply_translation([0, 0, -fl - 0.01])
    return Part(mesh, material, uv_mode="planar")
