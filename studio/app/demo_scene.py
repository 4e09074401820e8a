"""A small generated bin scene: the dashboard's fallback when ``sample_scenes/`` is missing.

The camera looks straight down (OpenCV frame: x right, y down, z forward) at a bin floor 0.8 m
away; the bin rim is a band at the image border. In the bin: boxes at several heights and
yaws, a ridge-roofed prism (two planes meeting at an edge: the paper's edge-wrapping case for a
multi-cup gripper), a lying cylinder and a ball. Depth has 0.3 mm noise; colours are flat with
Lambert shading. Deterministic for a given size and seed.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable

import numpy as np

from ..scene_io import Intrinsics, Scene, save_scene

__all__ = ["make_demo_scene", "write_demo_scene"]

FLOOR_M = 0.8
RIM_M = 0.62
HeightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _box(cx: float, cy: float, length: float, width: float, height: float,
         yaw_deg: float) -> HeightFn:
    """Height (m above the floor, NaN outside) of a box with its top at ``height``."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))

    def h(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        lx = c * (x - cx) + s * (y - cy)
        ly = -s * (x - cx) + c * (y - cy)
        inside = (np.abs(lx) <= length / 2) & (np.abs(ly) <= width / 2)
        return np.where(inside, height, np.nan)

    return h


def _ridge(cx: float, cy: float, length: float, width: float, height: float, slope_deg: float,
           yaw_deg: float) -> HeightFn:
    """A prism with a ridge along its length: two roof planes of ``slope_deg`` meet at the top."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    t = math.tan(math.radians(slope_deg))

    def h(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        lx = c * (x - cx) + s * (y - cy)
        ly = -s * (x - cx) + c * (y - cy)
        inside = (np.abs(lx) <= length / 2) & (np.abs(ly) <= width / 2)
        return np.where(inside, height - t * np.abs(ly), np.nan)

    return h


def _cylinder(cx: float, cy: float, length: float, radius: float, yaw_deg: float) -> HeightFn:
    """A cylinder lying on the floor, its axis along ``yaw_deg``."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))

    def h(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        lx = c * (x - cx) + s * (y - cy)
        ly = -s * (x - cx) + c * (y - cy)
        inside = (np.abs(lx) <= length / 2) & (np.abs(ly) < radius)
        return np.where(inside, radius + np.sqrt(np.clip(radius**2 - ly**2, 0, None)), np.nan)

    return h


def _ball(cx: float, cy: float, radius: float) -> HeightFn:
    """A ball resting on the floor."""

    def h(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        d2 = (x - cx) ** 2 + (y - cy) ** 2
        return np.where(d2 < radius**2, radius + np.sqrt(np.clip(radius**2 - d2, 0, None)), np.nan)

    return h


#: (height function, RGB colour) of every item, metres in the floor plane (x right, y down).
ITEMS: list[tuple[HeightFn, tuple[int, int, int]]] = [
    (_box(-0.14, -0.08, 0.20, 0.13, 0.10, 18.0), (214, 160, 92)),
    (_box(0.10, -0.11, 0.14, 0.09, 0.06, -32.0), (70, 130, 200)),
    (_box(0.13, 0.07, 0.12, 0.12, 0.13, 8.0), (220, 220, 210)),
    (_ridge(-0.10, 0.10, 0.22, 0.11, 0.09, 32.0, -12.0), (200, 80, 70)),
    (_cylinder(0.0, 0.02, 0.16, 0.035, 65.0), (90, 170, 90)),
    (_ball(0.21, -0.01, 0.04), (230, 200, 60)),
]


def _heights(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Top height over the floor (m) and the item id (0 = floor) at floor coordinates (x, y)."""
    best = np.zeros(x.shape)
    ids = np.zeros(x.shape, np.int32)
    for k, (fn, _) in enumerate(ITEMS, start=1):
        h = fn(x, y)
        take = np.nan_to_num(h, nan=-1.0) > best
        best = np.where(take, h, best)
        ids = np.where(take, k, ids)
    return best, ids


def make_demo_scene(width: int = 640, height: int = 480, *, seed: int = 0) -> Scene:
    """The demo bin as a :class:`Scene` (depth, colour, empty-bin background, instances)."""
    f = 0.95 * width
    intr = Intrinsics(f, f, (width - 1) / 2, (height - 1) / 2)
    u = (np.arange(width) - intr.cx) / f
    v = (np.arange(height) - intr.cy) / f
    uu, vv = np.meshgrid(u, v)
    z = np.full(uu.shape, FLOOR_M)
    for _ in range(3):  # fixed point: the ray (u, v) meets the height field at depth z
        h, ids = _heights(uu * z, vv * z)
        z = FLOOR_M - h
    margin = max(2, round(0.045 * min(width, height)))
    rim = np.zeros(uu.shape, bool)
    rim[:margin], rim[-margin:], rim[:, :margin], rim[:, -margin:] = True, True, True, True
    rng = np.random.default_rng(seed)
    depth = np.where(rim, RIM_M, z) + rng.normal(0.0, 3e-4, z.shape)
    background = np.where(rim, RIM_M, FLOOR_M).astype(np.float32)
    ids = np.where(rim, 0, ids)
    color = _shade(depth.astype(np.float32), intr, ids, rim, rng)
    return Scene(depth_m=depth.astype(np.float32), intrinsics=intr, color=color,
                 background_depth_m=background, instances=ids.astype(np.int32),
                 meta={"camera": "generated (pinhole, top view)",
                       "description": "demo bin: boxes, a ridge prism, a cylinder, a ball",
                       "source": "studio.app.demo_scene", "license": "CC0-1.0",
                       "name": "demo-bin"})


def _shade(depth: np.ndarray, intr: Intrinsics, ids: np.ndarray, rim: np.ndarray,
           rng: np.random.Generator) -> np.ndarray:
    """Flat item colours with Lambert shading from normals of the depth (RGB uint8)."""
    from ..geometry import estimate_normals

    n = estimate_normals(depth, intr, smooth_px=1.0, step_px=1)
    light = np.array([0.3, -0.4, -0.87])
    lam = np.clip(-(n @ light) / np.linalg.norm(light), 0.0, 1.0)
    palette = np.array([(150, 155, 165)] + [c for _, c in ITEMS], np.float64)
    base = palette[ids]
    base[rim] = (80, 85, 95)
    img = base * (0.62 + 0.38 * lam[..., None]) + rng.normal(0, 4, base.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def write_demo_scene(folder: str | os.PathLike[str], width: int = 640, height: int = 480, *,
                     seed: int = 0) -> Path:
    """Write the demo bin as a scene folder and return its path."""
    return save_scene(make_demo_scene(width, height, seed=seed), folder)
