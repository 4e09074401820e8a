"""Gripper body meshes (STL, OBJ, PLY, ... via trimesh) as columns for the collision check.

A footprint file's ``body`` may name a mesh of the housing instead of (or besides) a box. The
mesh is in the file's ``units`` and in the **flange frame**: origin on the tool axis at the
flange (where the cups are mounted), z along the approach (towards the grasped surface), so
the housing lies at z <= 0. The collision check sweeps the gripper along its approach, so what
matters of the mesh is, per column of a grid in x, y, how far it reaches in z: the mesh becomes
up to ``MAX_COLUMNS`` axis-aligned boxes (x0, x1, y0, y1, z_min, z_max in mm), from vertical
rays through each column (at its centre and four inset corners; no watertight mesh needed).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import StudioError

__all__ = ["MAX_COLUMNS", "MAX_TRIANGLES", "body_columns"]

#: Largest number of columns a mesh becomes (the grid pitch grows to stay below it).
MAX_COLUMNS = 64
#: Largest mesh accepted (triangles); simplify bigger housings first.
MAX_TRIANGLES = 200_000
#: Largest housing extent (mm): anything larger is a unit mistake.
MAX_EXTENT_MM = 2000.0
#: A mesh may reach this far below the flange (mm) before it is an error (cups live there).
BELOW_FLANGE_TOL_MM = 1.0


def _load(path: Path, yaml_file: Path | None, field: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (T, 3) of a mesh file, or a StudioError naming it."""
    import trimesh

    if not path.is_file():
        raise StudioError("body mesh file not found", file=yaml_file, field=field,
                          actual=str(path))
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - any loader failure is the file's problem
        raise StudioError(f"body mesh does not load: {exc}", file=path, field=field) from exc
    v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), np.float64)
    f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), np.int64)
    if len(v) < 3 or len(f) < 1:
        raise StudioError("body mesh has no triangles", file=path, field=field)
    if len(f) > MAX_TRIANGLES:
        raise StudioError("body mesh has too many triangles; simplify it", file=path, field=field,
                          expected=f"<= {MAX_TRIANGLES}", actual=len(f))
    if not np.isfinite(v).all():
        raise StudioError("body mesh has non-finite vertices", file=path, field=field)
    return v, f


def _vertical_hits(tri: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest z (NaN: no hit) where vertical lines through (P, 2) points meet the
    triangles (T, 3, 3)."""
    lo = np.full(len(pts), np.inf)
    hi = np.full(len(pts), -np.inf)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = np.abs(det) > 1e-12  # triangles seen edge-on from above add nothing to the z extent
    a, b, c, det = a[ok], b[ok], c[ok], det[ok]
    for s in range(0, len(a), 20000):
        A, B, C, D = a[s:s + 20000], b[s:s + 20000], c[s:s + 20000], det[s:s + 20000]
        px, py = pts[:, None, 0], pts[:, None, 1]
        w1 = ((px - A[:, 0]) * (C[:, 1] - A[:, 1]) - (C[:, 0] - A[:, 0]) * (py - A[:, 1])) / D
        w2 = ((B[:, 0] - A[:, 0]) * (py - A[:, 1]) - (px - A[:, 0]) * (B[:, 1] - A[:, 1])) / D
        w0 = 1 - w1 - w2
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        z = w0 * A[:, 2] + w1 * B[:, 2] + w2 * C[:, 2]
        lo = np.minimum(lo, np.where(inside, z, np.inf).min(1))
        hi = np.maximum(hi, np.where(inside, z, -np.inf).max(1))
    miss = ~np.isfinite(lo)
    lo[miss], hi[miss] = np.nan, np.nan
    return lo, hi


def body_columns(path: str | Path, scale_to_mm: float, yaml_file: Path | None = None,
                 field: str = "body.mesh") -> tuple[tuple[float, ...], ...]:
    """The housing mesh at ``path`` as columns (x0, x1, y0, y1, z_min, z_max; mm, flange frame).

    ``scale_to_mm`` converts the mesh's units (the footprint file's) to mm. Raises a
    StudioError naming the file and ``field`` when the mesh is missing, does not load, is empty,
    too large, or reaches below the flange into the cups.
    """
    path = Path(path)
    v, f = _load(path, yaml_file, field)
    v = v * scale_to_mm
    lo, hi = v.min(0), v.max(0)
    if float((hi - lo).max()) > MAX_EXTENT_MM:
        raise StudioError("body mesh is larger than 2 m: wrong units?", file=path, field=field,
                          actual=f"{(hi - lo).round(1).tolist()} mm")
    if hi[2] > BELOW_FLANGE_TOL_MM:
        raise StudioError("body mesh reaches below the flange into the cups (z must be <= 0 "
                          "in the flange frame, z towards the surface)", file=path, field=field,
                          actual=f"max z {hi[2]:.1f} mm")
    size = np.maximum(hi[:2] - lo[:2], 1e-3)
    pitch = max(2.0, math.sqrt(float(size[0] * size[1]) / MAX_COLUMNS))
    nx, ny = (max(1, int(math.ceil(s / pitch - 1e-9))) for s in size)
    while nx * ny > MAX_COLUMNS:
        pitch *= 1.05
        nx, ny = (max(1, int(math.ceil(s / pitch - 1e-9))) for s in size)
    x0s = lo[0] + np.arange(nx) * pitch
    y0s = lo[1] + np.arange(ny) * pitch
    X0, Y0 = (g.ravel() for g in np.meshgrid(x0s, y0s, indexing="ij"))
    X1, Y1 = np.minimum(X0 + pitch, hi[0]), np.minimum(Y0 + pitch, hi[1])
    inset = 0.02 * pitch
    probes = [(0.5, 0.5), (0, 0), (1, 0), (0, 1), (1, 1)]
    tri = v[f]
    zlo = np.full(len(X0), np.inf)
    zhi = np.full(len(X0), -np.inf)
    for fx, fy in probes:
        px = X0 + inset + fx * (X1 - X0 - 2 * inset)
        py = Y0 + inset + fy * (Y1 - Y0 - 2 * inset)
        a, b = _vertical_hits(tri, np.stack([px, py], 1))
        zlo = np.fmin(zlo, a)
        zhi = np.fmax(zhi, b)
    keep = np.isfinite(zlo) & np.isfinite(zhi)
    if not keep.any():
        raise StudioError("body mesh has no extent seen along the tool axis", file=path,
                          field=field)
    cols = np.stack([X0, X1, Y0, Y1, zlo, np.minimum(zhi, 0.0)], 1)[keep]
    return tuple(tuple(round(float(x), 4) for x in c) for c in cols)
