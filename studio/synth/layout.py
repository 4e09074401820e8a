"""Placing objects in the bin: a heightmap drop without floating or interpenetration.

The bin's inner floor is a grid of square cells (bin frame, metres) holding the height of the
highest surface so far and which object reaches it. An object at a candidate pose (x, y, yaw)
has, per cell it covers, the lowest and highest z of its surface: ray casts through the cell
corners plus the mesh vertices inside the cell, and a one-cell safety ring around the footprint
(conservative, so that the solid between the samples stays inside). It rests at the lowest
height where it touches the surface below in at least one cell. A candidate is kept only if its
centre of mass lies inside the convex hull of its contact cells (it would not tip over); an
unsupported one may instead tilt onto the surface below (the tilt that puts its COM lowest,
up to ``max_tilt_deg``) if that rest is supported. It must fit on the floor's footprint and not
rise far above the rim. Each vertical line meets every object once, so objects stacked by this
rule never intersect (tests: < 0.2 mm) and touch what they rest on (within ``contact_mm``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import open3d as o3d

from .objects import BinConfig, ObjectSpec

__all__ = ["LayoutConfig", "PlacedObject", "Heightmap", "object_profile", "place_objects",
           "rotation_matrix", "ProfileCaster", "settle_slope", "drop_at"]


@dataclass(frozen=True)
class LayoutConfig:
    """Parameters of the drop; lengths in mm, angles in degrees."""

    cell_mm: float = 2.0  # heightmap cell size
    contact_mm: float = 1.5  # a cell touches the support if within this height of it
    support_margin_mm: float = 3.0  # COM at least this far inside the contact hull
    max_above_rim_mm: float = 40.0  # highest allowed top, above the rim
    orientations: int = 4  # yaws tried per object
    positions: int = 40  # xy positions tried per orientation
    max_tilt_deg: float = 25.0  # steepest rest on the objects below
    heap_sigma_mm: float = 160.0  # spread of the heap around its centre
    lowest_probability: float = 0.75  # heap: chance to take the lowest candidate (else random)
    keep_per_orientation: int = 4  # stable candidates kept per orientation
    settle_tries: int = 3  # unsupported candidates per orientation tilted onto their support


@dataclass
class PlacedObject:
    """An object at rest: pose in the bin frame and how it lies on the others."""

    id: int
    spec: ObjectSpec
    T_bin_object: np.ndarray
    supports: list[int] = field(default_factory=list)  # ids below it (0 = bin floor)
    footprint_cells: int = 0
    covered_cells: int = 0  # cells of its top later covered by other objects
    covered_by: list[int] = field(default_factory=list)

    @property
    def covered_fraction(self) -> float:
        """Fraction of its top (cells) that lies under other objects."""
        return self.covered_cells / max(self.footprint_cells, 1)

    @property
    def com_bin_m(self) -> np.ndarray:
        """Centre of mass in the bin frame (metres)."""
        return self.T_bin_object[:3, 3].copy()


def rotation_matrix(yaw_rad: float, tilt_rad: float = 0.0, tilt_axis_rad: float = 0.0) -> np.ndarray:
    """3x3 rotation: tilt by ``tilt_rad`` about the horizontal axis at ``tilt_axis_rad``, then yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    if tilt_rad == 0.0:
        return Rz
    a = np.array([math.cos(tilt_axis_rad), math.sin(tilt_axis_rad), 0.0])
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    Rt = np.eye(3) + math.sin(tilt_rad) * K + (1 - math.cos(tilt_rad)) * (K @ K)
    return Rz @ Rt


@dataclass
class Profile:
    """Per-cell bottom and top z (m, relative to the COM) of an oriented object."""

    offsets: np.ndarray  # (K, 2) int cell offsets (dx, dy) from the COM's cell
    bottom: np.ndarray  # (K,) lowest z in the cell
    top: np.ndarray  # (K,) highest z in the cell
    core: np.ndarray  # (K,) bool: the object itself is sampled in the cell (not the safety ring)


class ProfileCaster:
    """Ray caster of one object's mesh (object frame) for profiles at any orientation."""

    def __init__(self, vertices_m: np.ndarray, triangles: np.ndarray) -> None:
        self.vertices = np.asarray(vertices_m, dtype=np.float64)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                                 o3d.core.Tensor(np.asarray(triangles, dtype=np.uint32)))

    def profile(self, R: np.ndarray, cell_m: float) -> Profile:
        """Conservative bottom/top profile of the object rotated by ``R`` about its COM.

        Rays up and down through every cell corner give the surface there; vertices falling in
        a cell add the mesh's own extremes (wrinkle crests, dome tops): the surface of a
        piecewise-planar mesh peaks at its vertices or on the cell borders. The ring of cells
        around the footprint takes the min (bottom) / max (top) of its 3x3 neighbourhood, so
        that the solid reaching past the outermost samples stays inside the profile.
        """
        verts = self.vertices @ R.T
        lo, hi = verts[:, :2].min(0), verts[:, :2].max(0)
        n_lo = np.floor(lo / cell_m).astype(int) - 2
        n_hi = np.ceil(hi / cell_m).astype(int) + 2
        # Corners of cells n_lo..n_hi (cell i spans (i - 1/2, i + 1/2) * cell_m).
        kx = np.arange(n_lo[0], n_hi[0] + 2) - 0.5
        ky = np.arange(n_lo[1], n_hi[1] + 2) - 0.5
        gx, gy = np.meshgrid(kx * cell_m, ky * cell_m)
        zmin, zmax = verts[:, 2].min() - 1.0, verts[:, 2].max() + 1.0
        n = gx.size
        rays = np.zeros((2 * n, 6), np.float64)
        rays[:, 0], rays[:, 1] = np.tile(gx.ravel(), 2), np.tile(gy.ravel(), 2)
        rays[:n, 2], rays[:n, 5] = zmin, 1.0
        rays[n:, 2], rays[n:, 5] = zmax, -1.0
        # Rotate the rays into the object frame instead of the mesh (t is unchanged).
        rays[:, :3], rays[:, 3:] = rays[:, :3] @ R, rays[:, 3:] @ R
        t = self.scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        big = np.float32(1e3)
        bottom_k = np.where(np.isfinite(t[:n]), zmin + t[:n], big).astype(np.float32).reshape(gx.shape)
        top_k = np.where(np.isfinite(t[n:]), zmax - t[n:], -big).astype(np.float32).reshape(gx.shape)
        corners_b = [bottom_k[:-1, :-1], bottom_k[1:, :-1], bottom_k[:-1, 1:], bottom_k[1:, 1:]]
        corners_t = [top_k[:-1, :-1], top_k[1:, :-1], top_k[:-1, 1:], top_k[1:, 1:]]
        bottom, top = np.minimum.reduce(corners_b), np.maximum.reduce(corners_t)
        ix = np.rint(verts[:, 0] / cell_m).astype(int) - n_lo[0]
        iy = np.rint(verts[:, 1] / cell_m).astype(int) - n_lo[1]
        np.minimum.at(bottom, (iy, ix), verts[:, 2].astype(np.float32))
        np.maximum.at(top, (iy, ix), verts[:, 2].astype(np.float32))
        hit = bottom < big / 2
        kernel = np.ones((3, 3), np.uint8)
        ring = ~hit & cv2.dilate(hit.astype(np.uint8), kernel).astype(bool)
        # The ring around the footprint takes its neighbours' extremes: the solid may reach
        # into it between the samples.
        bottom = np.where(ring, cv2.erode(bottom, kernel, borderValue=float(big)), bottom)
        top = np.where(ring, cv2.dilate(top, kernel, borderValue=-float(big)), top)
        cover = hit | ring
        cx, cy = np.meshgrid(np.arange(n_lo[0], n_hi[0] + 1), np.arange(n_lo[1], n_hi[1] + 1))
        return Profile(np.stack([cx[cover], cy[cover]], -1), bottom[cover], top[cover], hit[cover])


def object_profile(vertices_m: np.ndarray, triangles: np.ndarray, cell_m: float) -> Profile:
    """Conservative bottom/top profile (see :meth:`ProfileCaster.profile`) of an unrotated mesh."""
    return ProfileCaster(vertices_m, triangles).profile(np.eye(3), cell_m)


class Heightmap:
    """Per floor cell: height (m, bin frame) of the highest surface, the id of the object that
    reaches it (``owner``, safety ring included) and of the object really there (``core``)."""

    def __init__(self, bin_cfg: BinConfig, cell_m: float) -> None:
        hx, hy = bin_cfg.floor_half_extents_m
        self.cell_m = cell_m
        self.nx, self.ny = int(2 * hx / cell_m), int(2 * hy / cell_m)
        self.x0, self.y0 = -self.nx * cell_m / 2 + cell_m / 2, -self.ny * cell_m / 2 + cell_m / 2
        self.height = np.zeros((self.ny, self.nx), np.float32)
        self.owner = np.zeros((self.ny, self.nx), np.int32)
        self.core = np.zeros((self.ny, self.nx), np.int32)

    def cell_centre(self, ix: np.ndarray, iy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bin-frame xy (m) of cell indices."""
        return self.x0 + ix * self.cell_m, self.y0 + iy * self.cell_m

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """Nearest cell index (ix, iy) of a bin-frame point (m)."""
        return int(round((x - self.x0) / self.cell_m)), int(round((y - self.y0) / self.cell_m))


@dataclass
class _Candidate:
    """A feasible resting pose."""

    R: np.ndarray
    ix: int
    iy: int
    z: float
    profile: Profile
    contact: np.ndarray


def _orientations(cfg: LayoutConfig, rng: np.random.Generator,
                  base_yaw: float | None) -> list[np.ndarray]:
    """Candidate rotations: random yaws, or two close to ``base_yaw`` for stacks."""
    if base_yaw is not None:
        return [rotation_matrix(base_yaw + rng.uniform(-0.05, 0.05)) for _ in range(2)]
    return [rotation_matrix(rng.uniform(0, 2 * math.pi)) for _ in range(cfg.orientations)]


def _tilt_to(normal: np.ndarray) -> np.ndarray:
    """3x3 rotation taking the z axis to the unit vector ``normal`` (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, normal)
    s, c = float(np.linalg.norm(axis)), float(normal @ z)
    if s < 1e-9:
        return np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def settle_slope(gap_m: np.ndarray, xy_m: np.ndarray, max_slope: float) -> tuple[float, float, float]:
    """Slope (a, b) of the bottom plane and COM height minimising ``max(gap - a x - b y)``.

    The lowest centre of mass over all small tilts is the stable rest on the surface below: at
    the minimum the COM lies in the hull of the active contacts. ``gap_m`` (K,) is the support
    height minus the object's bottom per cell, ``xy_m`` (K, 2) the cells' offsets from the COM.
    Coarse-to-fine grid search over ``|a|, |b| <= max_slope``.
    """
    radius = np.hypot(xy_m[:, 0], xy_m[:, 1])
    floor_z = float((gap_m - max_slope * radius).max())  # no tilt can rest the COM lower
    keep = gap_m + max_slope * radius >= floor_z  # only these cells can ever touch
    gap_m, xy_m = gap_m[keep], xy_m[keep]
    if len(gap_m) > 2000:  # a flat contact: a regular subsample finds the same tilt
        step = int(np.ceil(len(gap_m) / 2000))
        gap_m, xy_m = gap_m[::step], xy_m[::step]
    centre = np.zeros(2)
    half = max_slope
    best = (0.0, 0.0, float(gap_m.max()))
    steps = np.linspace(-1.0, 1.0, 9)
    for _ in range(3):
        a = centre[0] + half * steps
        b = centre[1] + half * steps
        A, B = np.meshgrid(a, b, indexing="ij")
        ab = np.stack([A.ravel(), B.ravel()], -1)
        ok = np.hypot(ab[:, 0], ab[:, 1]) <= max_slope
        ab = ab[ok]
        z = (gap_m[None, :] - ab @ xy_m.T).max(axis=1)
        k = int(np.argmin(z))
        if z[k] < best[2]:
            best = (float(ab[k, 0]), float(ab[k, 1]), float(z[k]))
        centre = np.array(best[:2])
        half /= 4.0
    return best


def _evaluate(hm: Heightmap, prof: Profile, ix: np.ndarray, iy: np.ndarray,
              cfg: LayoutConfig) -> tuple[np.ndarray, np.ndarray]:
    """Rest height of the COM (m) and contact masks (n, K) for candidate COM cells."""
    cx = ix[:, None] + prof.offsets[None, :, 0]
    cy = iy[:, None] + prof.offsets[None, :, 1]
    gap = hm.height[cy, cx] - prof.bottom[None, :]
    z = gap.max(axis=1)
    contact = gap >= z[:, None] - cfg.contact_mm * 1e-3
    return z, contact


def _supported(prof: Profile, contact: np.ndarray, cell_m: float, margin_m: float) -> bool:
    """True if the COM (origin) lies inside the contact cells' hull by at least ``margin_m``."""
    pts = (prof.offsets[contact] * cell_m).astype(np.float32)
    if len(pts) < 3:
        return False
    # Contact cells are squares: use their corners so that a single row of cells has an area.
    h = cell_m / 2
    corners = np.concatenate([pts + np.float32([dx, dy]) for dx in (-h, h) for dy in (-h, h)])
    hull = cv2.convexHull(corners.reshape(-1, 1, 2))
    return cv2.pointPolygonTest(hull, (0.0, 0.0), True) >= margin_m


def place_objects(specs: list[ObjectSpec], bin_cfg: BinConfig, rng: np.random.Generator,
                  style: str = "heap", tilt_probability: float = 0.0,
                  cfg: LayoutConfig | None = None, max_objects: int | None = None) -> list[PlacedObject]:
    """Drop ``specs`` in order into the bin; objects that find no stable place are left out.

    Stops once ``max_objects`` are placed (the rest of ``specs`` are spares for those left out).

    ``style`` is "spread" (largest first, on free floor where possible, lowest rest wins:
    objects lie on the floor apart) or "heap" (positions around a random heap centre, in the
    given order). Ids are 1, 2, ... in placement order.
    """
    if style not in ("spread", "heap"):
        raise ValueError(f"unknown layout style {style!r}")
    cfg = cfg or LayoutConfig()
    cell = cfg.cell_mm * 1e-3
    hm = Heightmap(bin_cfg, cell)
    top_limit = bin_cfg.height_m + cfg.max_above_rim_mm * 1e-3
    heap_centre = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.07, 0.07)])
    placed: list[PlacedObject] = []
    if style == "spread":  # largest footprints first, while the floor is still free
        specs = sorted(specs, key=lambda s: -_footprint_area(s))
    for i, spec in enumerate(specs):
        if max_objects is not None and len(placed) >= max_objects:
            break
        combined = spec.combined_mesh()
        mesh = ProfileCaster(combined.vertices, combined.faces)
        stack_base = spec.stack_on_previous and placed and placed[-1].spec is specs[i - 1]
        prev = placed[-1] if stack_base else None
        base_yaw = None
        if prev is not None:
            Rp = prev.T_bin_object[:3, :3]
            base_yaw = math.atan2(Rp[1, 0], Rp[0, 0])
        may_tilt = prev is None and rng.uniform() < tilt_probability
        valid = _candidates(hm, mesh, cfg, rng, style, may_tilt, base_yaw, prev, heap_centre,
                            top_limit)
        if not valid and style == "heap" and prev is None:  # no room on the heap: anywhere else
            valid = _candidates(hm, mesh, cfg, rng, "spread", may_tilt, None, None, heap_centre,
                                top_limit)
        if not valid:
            continue
        if style == "spread" or prev is not None or rng.uniform() < cfg.lowest_probability:
            best = min(valid, key=lambda c: c.z + c.profile.bottom.min())
        else:
            best = valid[int(rng.integers(len(valid)))]
        placed.append(_commit(hm, spec, best, len(placed) + 1, placed))
    return placed


def drop_at(specs: list[ObjectSpec], poses: list[tuple[float, float, float]], bin_cfg: BinConfig,
            cfg: LayoutConfig | None = None) -> list[PlacedObject]:
    """Drop each object at a given (x_m, y_m, yaw_rad) of its COM (bin frame), in order.

    The object comes to rest on whatever lies below (x, y snapped to the heightmap cells), with
    supports and covers recorded as in :func:`place_objects`; no stability check. For hand-built
    scenes with a known answer.
    """
    if len(specs) != len(poses):
        raise ValueError(f"{len(specs)} objects but {len(poses)} poses")
    cfg = cfg or LayoutConfig()
    hm = Heightmap(bin_cfg, cfg.cell_mm * 1e-3)
    placed: list[PlacedObject] = []
    for spec, (x, y, yaw) in zip(specs, poses):
        combined = spec.combined_mesh()
        R = rotation_matrix(yaw)
        prof = ProfileCaster(combined.vertices, combined.faces).profile(R, hm.cell_m)
        ix, iy = hm.cell_of(x, y)
        ox, oy = prof.offsets[:, 0] + ix, prof.offsets[:, 1] + iy
        if ox.min() < 0 or oy.min() < 0 or ox.max() >= hm.nx or oy.max() >= hm.ny:
            raise ValueError(f"object {spec.kind} at ({x:.3f}, {y:.3f}) m does not fit on the bin floor")
        z, contact = _evaluate(hm, prof, np.array([ix]), np.array([iy]), cfg)
        cand = _Candidate(R, ix, iy, float(z[0]), prof, contact[0])
        placed.append(_commit(hm, spec, cand, len(placed) + 1, placed))
    return placed


def _footprint_area(spec: ObjectSpec) -> float:
    """Area (m^2) of the object's axis-aligned xy bounding box, lying as it is."""
    lo, hi = spec.combined_mesh().bounds
    return float((hi[0] - lo[0]) * (hi[1] - lo[1]))


def _position_samples(hm: Heightmap, prof: Profile, cfg: LayoutConfig, rng: np.random.Generator,
                      style: str, prev: PlacedObject | None,
                      heap_centre: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Candidate COM cells (ix, iy) keeping the footprint on the floor; None if it cannot fit."""
    ox, oy = prof.offsets[:, 0], prof.offsets[:, 1]
    lo_x, hi_x = -ox.min(), hm.nx - 1 - ox.max()
    lo_y, hi_y = -oy.min(), hm.ny - 1 - oy.max()
    if lo_x > hi_x or lo_y > hi_y:
        return None
    n, cell = cfg.positions, hm.cell_m
    if prev is not None:  # a stack: right on top of the previous object
        px, py = hm.cell_of(*prev.T_bin_object[:2, 3])
        jit = max(1, int(round(0.006 / cell)))
        ix, iy = px + rng.integers(-jit, jit + 1, n), py + rng.integers(-jit, jit + 1, n)
    elif style == "heap":
        xy = heap_centre + rng.normal(0, cfg.heap_sigma_mm * 1e-3, (n, 2)) * [1.3, 0.8]
        ix = np.rint((xy[:, 0] - hm.x0) / cell).astype(int)
        iy = np.rint((xy[:, 1] - hm.y0) / cell).astype(int)
    else:  # spread: free floor where the whole footprint fits, else anywhere
        fy, fx = np.nonzero(_free_floor(hm, prof))
        if len(fx):
            k = rng.integers(0, len(fx), n)
            ix, iy = fx[k], fy[k]
        else:
            ix, iy = rng.integers(lo_x, hi_x + 1, n), rng.integers(lo_y, hi_y + 1, n)
    return np.clip(ix, lo_x, hi_x), np.clip(iy, lo_y, hi_y)


def _free_floor(hm: Heightmap, prof: Profile) -> np.ndarray:
    """COM cells (ny, nx) bool where the footprint lies entirely on empty bin floor.

    An erosion of the empty-floor mask by the footprint's bounding rectangle (anchored at the
    COM cell; a rectangle erodes fast and only errs on the safe side).
    """
    ox, oy = prof.offsets[:, 0], prof.offsets[:, 1]
    kernel = np.ones((oy.max() - oy.min() + 1, ox.max() - ox.min() + 1), np.uint8)
    empty = (hm.height <= 1e-6).astype(np.uint8)
    free = cv2.erode(empty, kernel, anchor=(int(-ox.min()), int(-oy.min())),
                     borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return free.astype(bool)


def _settled(hm: Heightmap, mesh: ProfileCaster, R: np.ndarray, prof: Profile, ix: int, iy: int,
             cfg: LayoutConfig, top_limit: float) -> _Candidate | None:
    """The candidate tilted onto its stable rest at cell (ix, iy), if that rest is stable."""
    cell = hm.cell_m
    gap = hm.height[iy + prof.offsets[:, 1], ix + prof.offsets[:, 0]] - prof.bottom
    a, b, _ = settle_slope(gap, prof.offsets * cell, math.tan(math.radians(cfg.max_tilt_deg)))
    if a == 0.0 and b == 0.0:
        return None
    normal = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1.0)
    R2 = _tilt_to(normal) @ R
    prof2 = mesh.profile(R2, cell)
    ox, oy = prof2.offsets[:, 0], prof2.offsets[:, 1]
    if not (-ox.min() <= ix <= hm.nx - 1 - ox.max() and -oy.min() <= iy <= hm.ny - 1 - oy.max()):
        return None
    z, contact = _evaluate(hm, prof2, np.array([ix]), np.array([iy]), cfg)
    if z[0] + prof2.top.max() > top_limit:
        return None
    if not _supported(prof2, contact[0], cell, cfg.support_margin_mm * 1e-3):
        return None
    return _Candidate(R2, ix, iy, float(z[0]), prof2, contact[0])


def _candidates(hm: Heightmap, mesh: ProfileCaster, cfg: LayoutConfig,
                rng: np.random.Generator, style: str, may_tilt: bool,
                base_yaw: float | None, prev: PlacedObject | None, heap_centre: np.ndarray,
                top_limit: float) -> list[_Candidate]:
    """Stable resting poses for one object: a few per orientation, lowest first."""
    cell = hm.cell_m
    valid: list[_Candidate] = []
    for R in _orientations(cfg, rng, base_yaw):
        if len(valid) >= 2 * cfg.keep_per_orientation:
            break  # enough choice already
        prof = mesh.profile(R, cell)
        cells = _position_samples(hm, prof, cfg, rng, style, prev, heap_centre)
        if cells is None:
            continue  # does not fit in the bin in this orientation
        ix, iy = cells
        z, contact = _evaluate(hm, prof, ix, iy, cfg)
        found, settles = 0, 0
        for k in np.argsort(z, kind="stable"):
            if z[k] + prof.top.max() > top_limit or found >= cfg.keep_per_orientation:
                break
            if _supported(prof, contact[k], cell, cfg.support_margin_mm * 1e-3):
                valid.append(_Candidate(R, int(ix[k]), int(iy[k]), float(z[k]), prof, contact[k]))
                found += 1
            elif may_tilt and settles < cfg.settle_tries:
                settles += 1
                cand = _settled(hm, mesh, R, prof, int(ix[k]), int(iy[k]), cfg, top_limit)
                if cand is not None:
                    valid.append(cand)
                    found += 1
    return valid


def _commit(hm: Heightmap, spec: ObjectSpec, c: _Candidate, obj_id: int,
            placed: list[PlacedObject]) -> PlacedObject:
    """Write a chosen candidate into the heightmap and the support/cover records."""
    cx = c.ix + c.profile.offsets[:, 0]
    cy = c.iy + c.profile.offsets[:, 1]
    below = hm.owner[cy, cx]
    supports = sorted({int(i) for i in below[c.contact]})
    core = c.profile.core
    under = hm.core[cy[core], cx[core]]  # objects really lying below this one's own cells
    for j in np.unique(under[under > 0]):
        other = placed[int(j) - 1]
        other.covered_cells += int((under == j).sum())
        if obj_id not in other.covered_by:
            other.covered_by.append(obj_id)
    hm.height[cy, cx] = c.z + c.profile.top
    hm.owner[cy, cx] = obj_id
    hm.core[cy[core], cx[core]] = obj_id
    T = np.eye(4)
    T[:3, :3] = c.R
    x, y = hm.cell_centre(c.ix, c.iy)
    T[:3, 3] = [x, y, c.z]
    return PlacedObject(obj_id, spec, T, supports, footprint_cells=int(core.sum()))
