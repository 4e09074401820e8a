"""Footprint rasterisation at a given image scale and yaw, cup placement, and previews.

In the image, a footprint at yaw theta maps tool (x, y) mm to pixel offsets
(du, dv) = px_per_mm * R(theta) (x, y) (u right, v down).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Iterable

import cv2
import numpy as np

from ..errors import StudioError
from .model import MAX_KERNEL_PX, Cup, Footprint

__all__ = ["RasterCup", "PlacedCup", "rasterise_cup", "cup_offset_px", "place_cups",
           "footprint_kernel", "footprint_preview"]


@dataclass(frozen=True, eq=False)
class RasterCup:
    """A cup rasterised at one scale and yaw: a mask centred on its centre pixel."""

    mask: np.ndarray
    """Contact pixels (bool, odd side lengths, centre pixel = cup centre)."""
    dy: int
    dx: int
    """Offset of the cup centre from the tool origin (pixels, v down / u right)."""
    key: tuple
    """Identity of the mask: equal keys mean equal masks (shared convolutions)."""

    @property
    def area_px(self) -> int:
        """Number of contact pixels."""
        return int(self.mask.sum())

    @property
    def half(self) -> tuple[int, int]:
        """Half sizes (hy, hx) of the mask."""
        return self.mask.shape[0] // 2, self.mask.shape[1] // 2


def cup_offset_px(cup: Cup, px_per_mm: float, yaw_rad: float) -> tuple[int, int]:
    """Integer pixel offset (dy, dx) of a cup centre at ``yaw_rad``: round(s R(yaw) (x, y))."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x = px_per_mm * (c * cup.x_mm - s * cup.y_mm)
    y = px_per_mm * (s * cup.x_mm + c * cup.y_mm)
    return int(np.rint(y)), int(np.rint(x))


def _disc(radius_px: float) -> np.ndarray:
    """Pixels whose centres lie within ``radius_px`` of the centre pixel (at least one pixel).

    Read-only and shared: a circle does not change with yaw, so every yaw of every footprint
    reuses one mask per radius instead of holding a copy per channel.
    """
    return _disc_cached(round(float(radius_px), 9))


@functools.lru_cache(maxsize=16)
def _disc_cached(radius_px: float) -> np.ndarray:
    """:func:`_disc` for a rounded radius (at most 16 kept: <= 64 MB at the largest size)."""
    h = int(math.floor(radius_px + 1e-9))
    yy, xx = np.ogrid[-h : h + 1, -h : h + 1]
    m = (yy * yy + xx * xx) <= radius_px * radius_px + 1e-9
    m.flags.writeable = False
    return m


def _rect(width_px: float, height_px: float, yaw_rad: float) -> np.ndarray:
    """Pixels whose centres lie in a width x height rectangle rotated by yaw (at least one)."""
    h = int(math.ceil(0.5 * math.hypot(width_px, height_px))) + 1
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1].astype(np.float64)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    lx = c * xx + s * yy
    ly = -s * xx + c * yy
    m = (np.abs(lx) <= width_px / 2 + 1e-9) & (np.abs(ly) <= height_px / 2 + 1e-9)
    m[h, h] = True
    return _trim(m)


def _trim(m: np.ndarray) -> np.ndarray:
    """Crop a centred mask to the smallest odd, still centred box holding its pixels."""
    ys, xs = np.nonzero(m)
    cy, cx = m.shape[0] // 2, m.shape[1] // 2
    hy = int(max(cy - ys.min(), ys.max() - cy))
    hx = int(max(cx - xs.min(), xs.max() - cx))
    return m[cy - hy : cy + hy + 1, cx - hx : cx + hx + 1]


def _image_cup_mask(cup: Cup, px_per_mm: float, yaw_rad: float) -> np.ndarray:
    """An image cup's mask resampled to ``px_per_mm`` and rotated by yaw about its centre."""
    f = cup.mm_per_px * px_per_mm
    src = cup.image_mask.astype(np.float32)
    h = int(math.ceil(0.5 * math.hypot(*src.shape) * f)) + 2
    size = 2 * h + 1
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    sy, sx = (src.shape[0] - 1) / 2.0, (src.shape[1] - 1) / 2.0
    # destination (x, y) = h + f R (src - centre): affine map from source to destination
    M = np.array([[f * c, -f * s, h - f * (c * sx - s * sy)],
                  [f * s, f * c, h - f * (s * sx + c * sy)]], np.float64)
    out = cv2.warpAffine(src, M, (size, size), flags=cv2.INTER_LINEAR, borderValue=0)
    m = out >= 0.5
    m[h, h] |= not m.any()
    return _trim(m)


def _raster_side_px(cup: Cup, px_per_mm: float) -> int:
    """Side (pixels) of the grid :func:`rasterise_cup` builds for ``cup`` (before trimming)."""
    if cup.shape == "circle":
        return 2 * int(math.floor(cup.radius_mm * px_per_mm + 1e-9)) + 1
    if cup.shape == "rect":
        half = math.hypot(cup.width_mm * px_per_mm, cup.height_mm * px_per_mm) / 2
        return 2 * (int(math.ceil(half)) + 1) + 1
    f = cup.mm_per_px * px_per_mm
    return 2 * (int(math.ceil(0.5 * math.hypot(*cup.image_mask.shape) * f)) + 2) + 1


def rasterise_cup(cup: Cup, px_per_mm: float, yaw_rad: float = 0.0) -> RasterCup:
    """Rasterise one cup at ``px_per_mm`` and ``yaw_rad`` (circle masks do not depend on yaw)."""
    if not (math.isfinite(px_per_mm) and px_per_mm > 0):
        raise StudioError("scale must be positive", field="px_per_mm", actual=px_per_mm)
    side = _raster_side_px(cup, px_per_mm)
    if side > MAX_KERNEL_PX:  # checked before the mask grid (side x side) is allocated
        raise StudioError("cup too large at this scale", field=f"cup {cup.id}",
                          expected=f"<= {MAX_KERNEL_PX} px", actual=f"{side} px")
    dy, dx = cup_offset_px(cup, px_per_mm, yaw_rad)
    if cup.shape == "circle":
        r = cup.radius_mm * px_per_mm
        mask, key = _disc(r), ("circle", round(r, 9))
    elif cup.shape == "rect":
        w, h = cup.width_mm * px_per_mm, cup.height_mm * px_per_mm
        mask = _rect(w, h, yaw_rad)
        key = ("rect", round(w, 9), round(h, 9), round(yaw_rad % (2 * math.pi), 12))
    else:
        mask = _image_cup_mask(cup, px_per_mm, yaw_rad)
        key = ("mask", id(cup.mask), round(px_per_mm, 9), round(yaw_rad % (2 * math.pi), 12))
    if max(mask.shape) > MAX_KERNEL_PX:
        raise StudioError("cup too large at this scale", field=f"cup {cup.id}",
                          expected=f"<= {MAX_KERNEL_PX} px", actual=f"{max(mask.shape)} px")
    return RasterCup(mask, dy, dx, key)


@dataclass(frozen=True, eq=False)
class PlacedCup:
    """One cup of a footprint placed in an image: its contact pixels, clipped to the image."""

    cup: Cup
    rows: np.ndarray
    """Image rows v of the contact pixels inside the image (int)."""
    cols: np.ndarray
    """Image columns u of the contact pixels inside the image (int)."""
    centre: tuple[int, int]
    """(u, v) of the cup centre (may lie outside the image)."""
    area_px: int
    """Contact pixels of the cup, inside the image or not."""
    radius_px: int
    """Half side of the cup's mask (pixels): its radius for a circle."""

    @property
    def inside(self) -> float:
        """Share of the contact pixels that lie inside the image (0..1)."""
        return len(self.rows) / self.area_px


def place_cups(cups: Iterable[Cup], px_per_mm: float, yaw_deg: float, v: int, u: int,
               shape: tuple[int, int]) -> list[PlacedCup]:
    """Contact pixels of each cup with the tool origin at pixel (v, u) and the footprint turned
    by ``yaw_deg`` (image frame), clipped to an image of ``shape`` (H, W)."""
    h, w = shape[:2]
    out = []
    for cup in cups:
        rc = rasterise_cup(cup, px_per_mm, math.radians(yaw_deg))
        hy, hx = rc.half
        ys, xs = np.nonzero(rc.mask)
        ys, xs = ys - hy + v + rc.dy, xs - hx + u + rc.dx
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        out.append(PlacedCup(cup, ys[ok], xs[ok], (u + rc.dx, v + rc.dy), rc.area_px, max(hy, hx)))
    return out


def footprint_kernel(
    cups: Iterable[Cup], px_per_mm: float, yaw_rad: float
) -> tuple[np.ndarray, tuple[int, int], list[RasterCup]]:
    """Full footprint kernel at one yaw: the SUM of the rasterised cup masks (float32).

    Returns (kernel, (oy, ox) index of the tool origin in the kernel, the raster cups).
    """
    rc = [rasterise_cup(c, px_per_mm, yaw_rad) for c in cups]
    reach_y = max(abs(r.dy) + r.half[0] for r in rc)
    reach_x = max(abs(r.dx) + r.half[1] for r in rc)
    if 2 * max(reach_x, reach_y) + 1 > MAX_KERNEL_PX:
        raise StudioError("footprint too large at this scale",
                          expected=f"<= {MAX_KERNEL_PX} px a side",
                          actual=f"{2 * max(reach_x, reach_y) + 1} px")
    k = np.zeros((2 * reach_y + 1, 2 * reach_x + 1), np.float32)
    for r in rc:
        hy, hx = r.half
        y0, x0 = reach_y + r.dy - hy, reach_x + r.dx - hx
        k[y0 : y0 + r.mask.shape[0], x0 : x0 + r.mask.shape[1]] += r.mask
    return k, (reach_y, reach_x), rc


def footprint_preview(footprint: Footprint, yaw_rad: float = 0.0, *, size_px: int = 240) -> np.ndarray:
    """An RGB preview (size_px square, uint8), scaled to fit the whole gripper: all cups grey,
    the active group's cups white, tool x axis red and y axis green."""
    g = footprint.gripper
    reach = max(max(c.reach_mm for c in g.cups), 1.0)
    if g.body is not None:
        reach = max(reach, 0.5 * math.hypot(g.body.length_mm, g.body.width_mm))
    scale = (size_px / 2 - 4) / reach
    img = np.full((size_px, size_px, 3), 24, np.uint8)
    k_all, (oy, ox), _ = footprint_kernel(g.cups, scale, yaw_rad)
    k_act, (ay, ax), _ = footprint_kernel(footprint.cups, scale, yaw_rad)
    c = size_px // 2

    def paste(k: np.ndarray, o: tuple[int, int], color: tuple[int, int, int]) -> None:
        y0, x0 = c - o[0], c - o[1]
        ys, xs = np.nonzero(k)
        ys, xs = ys + y0, xs + x0
        ok = (ys >= 0) & (ys < size_px) & (xs >= 0) & (xs < size_px)
        img[ys[ok], xs[ok]] = color

    paste(k_all, (oy, ox), (90, 90, 90))
    paste(k_act, (ay, ax), (245, 245, 245))
    cs, sn = math.cos(yaw_rad), math.sin(yaw_rad)
    L = size_px // 6
    cv2.arrowedLine(img, (c, c), (int(c + L * cs), int(c + L * sn)), (230, 60, 60), 2, tipLength=0.25)
    cv2.arrowedLine(img, (c, c), (int(c - L * sn), int(c + L * cs)), (60, 200, 60), 2, tipLength=0.25)
    return img
