"""Editing a workspace box in the dashboard: pure functions on :class:`Box` (no GUI here).

A box is moved by the transform controls (translation, and rotation about the box's own z axis
only: any tilt the gizmo reports is projected away, so z stays along the support normal) and
resized by the number fields. A workspace without a box gets a default one around the
measured cloud, standing on the support plane when there is one.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from viser import transforms as vtf

from ..errors import StudioError
from ..pipeline import Prepared
from ..workspace import Box, Workspace
from ..workspace.model import MAX_SIDE_M

__all__ = ["EDITED", "default_box", "moved_box", "resized_box", "with_box", "box_wxyz",
           "box_edges_local", "workspace_summary"]

#: ``Workspace.source`` of a workspace edited in the dashboard and not saved yet.
EDITED = "edited (not saved)"
MAX_WALL_M = 0.5
BOX_NOTE = "box edited in the dashboard"


def box_wxyz(box: Box) -> tuple[float, float, float, float]:
    """The box rotation as a (w, x, y, z) quaternion for viser."""
    return tuple(float(v) for v in vtf.SO3.from_matrix(box.T_camera_box[:3, :3]).wxyz)


def _frame(z: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """Rotation (3x3) with unit z axis ``z`` and x axis ``x_hint`` projected perpendicular to it."""
    z = z / np.linalg.norm(z)
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-6:  # hint along z: any perpendicular x
        x = np.cross(z, [0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def default_box(prepared: Prepared) -> Box:
    """A region-of-interest box around the measured cloud, on the support plane if known."""
    pts = prepared.geometry.points_m[prepared.prep.measured].astype(np.float64)
    if len(pts) < 10:
        raise StudioError("no measured points to put a box around", field="workspace")
    plane = prepared.workspace.plane
    if plane is not None:
        z = np.asarray(plane.normal, np.float64)
        R = _frame(z, np.array([1.0, 0.0, 0.0]))
        floor = -plane.d * z  # the plane's point nearest to the camera's optical centre
    else:  # camera looking down: up = towards the camera, floor at the far points
        R = _frame(np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]))
        floor = np.array([0.0, 0.0, float(np.percentile(pts[:, 2], 98))])
    local = (pts - floor) @ R
    lo, hi = np.percentile(local, [1, 99], axis=0)
    centre = floor + R @ np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, centre
    size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(max(hi[2], 0.05)))
    return Box(T, tuple(round(min(max(s, 0.01), MAX_SIDE_M), 3)  # whole millimetres
                        for s in size))  # type: ignore[arg-type]


def moved_box(box: Box, position: np.ndarray, wxyz: np.ndarray) -> Box:
    """The box at a gizmo pose: translated, turned about its own z axis only (tilt dropped)."""
    p = np.asarray(position, np.float64)
    if p.shape != (3,) or not np.isfinite(p).all() or np.abs(p).max() > 100:
        raise StudioError("box position out of range", field="box position",
                          expected="finite, |x| <= 100 m", actual=list(map(float, p.ravel())))
    R_new = vtf.SO3(np.asarray(wxyz, np.float64)).as_matrix()
    z = box.T_camera_box[:3, 2]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _frame(z, R_new[:, 0]), p
    return replace(box, T_camera_box=T)


def resized_box(box: Box, length_m: float, width_m: float, height_m: float,
                wall_m: float) -> Box:
    """The box with new inner sides and wall thickness (0 = no walls); StudioError if bad."""
    for name, v in (("box length", length_m), ("box width", width_m), ("box height", height_m)):
        if not (math.isfinite(v) and 0 < v <= MAX_SIDE_M):
            raise StudioError("out of range", field=name,
                              expected=f"0 < side <= {MAX_SIDE_M * 1000:.0f} mm",
                              actual=f"{v * 1000:g} mm")
    if not (math.isfinite(wall_m) and 0 <= wall_m <= MAX_WALL_M):
        raise StudioError("out of range", field="wall thickness",
                          expected=f"0..{MAX_WALL_M * 1000:.0f} mm (0 = no walls)",
                          actual=f"{wall_m * 1000:g} mm")
    return Box(box.T_camera_box.copy(), (float(length_m), float(width_m), float(height_m)),
               float(wall_m))


def with_box(ws: Workspace, box: Box, source: str = EDITED) -> Workspace:
    """A copy of ``ws`` with another box (and source); the estimate's notes on its box go."""
    notes = tuple(n for n in ws.notes if not n.startswith(("region", "bin")))
    if BOX_NOTE not in notes:
        notes += (BOX_NOTE,)
    return replace(ws, box=box, source=source, notes=notes)


def box_edges_local(box: Box) -> np.ndarray:
    """The 12 edges of the inner volume in the box frame (12, 2, 3), metres."""
    L, W, H = box.size_m
    c = np.array([[sx * L / 2, sy * W / 2, z] for sx in (-1, 1) for sy in (-1, 1)
                  for z in (0.0, H)], np.float32)
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    return np.stack([c[[i, j]] for i, j in pairs])


def workspace_summary(ws: Workspace | None, mode: str) -> str:
    """The Workspace tab's text: where the workspace comes from, what it holds, the notes."""
    if ws is None:
        return f"**Workspace** ({mode}): waiting for the scene..."
    if ws.empty:
        what = "none: the whole view is matched" if mode != "off" else "off"
        return f"**Workspace** ({mode}): {what}"
    parts = []
    if ws.plane is not None:
        parts.append(f"support plane {ws.plane.d:.3f} m from the camera")
    if ws.box is not None:
        L, W, H = (1000 * s for s in ws.box.size_m)
        walls = f" (walls {1000 * ws.box.wall_thickness_m:.0f} mm)" if ws.box.is_bin else ""
        kind = "bin" if ws.box.is_bin else "region box"
        parts.append(f"{kind} {L:.0f} x {W:.0f} x {H:.0f} mm{walls}")
    if ws.polygon_px is not None:
        parts.append(f"image polygon of {len(ws.polygon_px)} points")
    lines = [f"**Workspace** ({mode}) · source: `{ws.source}`", "; ".join(parts)]
    lines += [f"_{n}_" for n in ws.notes]
    return "  \n".join(lines)
