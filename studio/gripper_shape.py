"""The swept gripper of a footprint in its tool frame, as primitives for the collision check.

Tool frame: z = approach, into the surface; origin = the contact point. Active cups are
cylinders (pads: boxes) of the cup outline from the flange at z = -cup_height down to
``contact_mm`` above the contact; inactive cups are retracted by ``cup_height -
inactive_cup_height``; the body (the footprint file's box, or one box per column of its mesh)
stands on the flange. Each part is swept back along -z by ``approach_mm``. Used by
:mod:`studio.collision` (which re-exports these names) and :mod:`studio.gt_collision`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .footprints import Footprint
from .params.stages import CUP_HEIGHT_MM, CollisionParams

__all__ = ["INACTIVE_CUP_HEIGHT_MM", "GripperShape", "gripper_shape", "grasped_surface"]

#: Length of a retracted (inactive) cup below the flange (mm).
INACTIVE_CUP_HEIGHT_MM = 12.0


@dataclass(frozen=True)
class GripperShape:
    """A footprint's swept gripper as primitives in the tool frame (metres)."""

    boxes: np.ndarray
    """(B, 6): centre x, y, z and half sizes; axis-aligned in the tool frame."""
    cylinders: np.ndarray
    """(C, 5): centre x, y, radius, z0, z1 (z0 < z1); axis along the tool z."""
    contact: np.ndarray
    """(A, 3): active cup centre x, y and radius: the grasped surface under them is ignored."""
    surface: np.ndarray
    """(S, 3): points on the primitives' surfaces (for the wall check)."""
    coarse: np.ndarray | None = None
    """(S', 3): sparser surface points (for the check against the depth map); None: surface."""

    @functools.cached_property
    def bound(self) -> np.ndarray:
        """(8, 3) corners of the tool-frame bounding box of all primitives."""
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        if len(self.boxes):
            lo = np.minimum(lo, (self.boxes[:, :3] - self.boxes[:, 3:]).min(0))
            hi = np.maximum(hi, (self.boxes[:, :3] + self.boxes[:, 3:]).max(0))
        if len(self.cylinders):
            c = self.cylinders
            lo = np.minimum(lo, [(c[:, 0] - c[:, 2]).min(), (c[:, 1] - c[:, 2]).min(), c[:, 3].min()])
            hi = np.maximum(hi, [(c[:, 0] + c[:, 2]).max(), (c[:, 1] + c[:, 2]).max(), c[:, 4].max()])
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                         for z in (lo[2], hi[2])])


def _box_surface(b: np.ndarray, step: float) -> np.ndarray:
    """Points on the surface of an axis-aligned box (cx, cy, cz, hx, hy, hz), spacing ~step."""
    c, h = b[:3], b[3:]
    axes = [np.linspace(-h[i], h[i], max(2, int(math.ceil(2 * h[i] / step)) + 1)) for i in range(3)]
    out = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        gj, gk = np.meshgrid(axes[j], axes[k], indexing="ij")
        for s in (-1, 1):
            p = np.zeros((gj.size, 3))
            p[:, i], p[:, j], p[:, k] = s * h[i], gj.ravel(), gk.ravel()
            out.append(p + c)
    return np.concatenate(out)


def _cylinder_surface(c: np.ndarray, step: float) -> np.ndarray:
    """Points on the surface of a cylinder (cx, cy, r, z0, z1), spacing ~step."""
    cx, cy, r, z0, z1 = c
    n_a = max(8, int(math.ceil(2 * math.pi * r / step)))
    a = np.linspace(0, 2 * math.pi, n_a, endpoint=False)
    zs = np.linspace(z0, z1, max(2, int(math.ceil((z1 - z0) / step)) + 1))
    A, Z = np.meshgrid(a, zs)
    side = np.stack([cx + r * np.cos(A.ravel()), cy + r * np.sin(A.ravel()), Z.ravel()], 1)
    caps = np.stack([np.full(n_a, cx), np.full(n_a, cy), np.zeros(n_a)], 1)
    return np.concatenate([side, caps + [0, 0, z0], caps + [0, 0, z1]])


@functools.lru_cache(maxsize=64)
def _shape_cached(footprint: Footprint, approach_mm: float, step_mm: float,
                  contact_mm: float, coarse_mm: float = 12.0) -> GripperShape:
    """:func:`gripper_shape` for one footprint object (cached: footprints are immutable)."""
    m = 1e-3
    D = approach_mm
    active = {c.id for c in footprint.cups}
    boxes, cyls, contact = [], [], []
    for cup in footprint.gripper.cups:
        on = cup.id in active
        # an active cup's lip (the last contact_mm) complies with the grasped surface
        z1 = -contact_mm if on else -(CUP_HEIGHT_MM - INACTIVE_CUP_HEIGHT_MM)
        z0 = -(CUP_HEIGHT_MM + D)
        if cup.shape == "rect":
            boxes.append([cup.x_mm, cup.y_mm, 0.5 * (z0 + z1), 0.5 * cup.width_mm,
                          0.5 * cup.height_mm, 0.5 * (z1 - z0)])
            r = 0.5 * math.hypot(cup.width_mm, cup.height_mm)
        else:
            r = cup.radius_mm if cup.shape == "circle" else math.sqrt(cup.area_mm2 / math.pi)
            cyls.append([cup.x_mm, cup.y_mm, r, z0, z1])
        if on:
            contact.append([cup.x_mm, cup.y_mm, r + 1.0])
    body = footprint.gripper.body
    if body is not None and body.columns is not None:  # a mesh: one swept box per column
        for x0, x1, y0, y1, zlo, zhi in body.columns:
            z0, z1 = zlo - CUP_HEIGHT_MM - D, zhi - CUP_HEIGHT_MM
            boxes.append([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1), 0.5 * (x1 - x0),
                          0.5 * (y1 - y0), 0.5 * (z1 - z0)])
    elif body is not None:
        z1 = -CUP_HEIGHT_MM
        z0 = -(CUP_HEIGHT_MM + body.height_mm + D)
        boxes.append([0.0, 0.0, 0.5 * (z0 + z1), 0.5 * body.length_mm, 0.5 * body.width_mm,
                      0.5 * (z1 - z0)])
    b = np.array(boxes, np.float64).reshape(-1, 6) * m
    c = np.array(cyls, np.float64).reshape(-1, 5) * m
    def sample(step: float) -> np.ndarray:
        parts = [_box_surface(x, step * m) for x in b] + [_cylinder_surface(x, step * m) for x in c]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    return GripperShape(b, c, np.array(contact, np.float64).reshape(-1, 3) * m, sample(step_mm),
                        sample(coarse_mm))


def gripper_shape(footprint: Footprint, params: CollisionParams = CollisionParams()) -> GripperShape:
    """The swept gripper of ``footprint`` (active cups of its group, body, approach)."""
    return _shape_cached(footprint, float(params.approach_mm), float(params.wall_sample_mm),
                         float(params.contact_mm), float(params.hidden_sample_mm))


def grasped_surface(px: np.ndarray, py: np.ndarray, pz: np.ndarray, shape: GripperShape,
                    contact_m: float) -> np.ndarray:
    """Which tool-frame points (coordinate arrays, m) are the grasped surface: under an active
    cup of ``shape`` and less than ``contact_m`` above the contact plane."""
    under = np.zeros(np.shape(px), bool)
    for cx, cy, r in shape.contact:
        under |= (px - cx) ** 2 + (py - cy) ** 2 <= r * r
    return under & (pz > -contact_m)
