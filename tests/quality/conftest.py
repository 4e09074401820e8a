"""Hand-built scenes for the quality tests: boxes on a bin floor, with background and instances."""

from __future__ import annotations

import numpy as np
import pytest

from studio.scene_io import Intrinsics, Scene

FLOOR_M = 1.0
INTR = Intrinsics(fx=400.0, fy=400.0, cx=79.5, cy=63.5)


def boxes_scene(w: int = 160, h: int = 128, boxes=((30, 40, 90, 80, 0.9),), color: bool = True,
              instances: bool = True, background: bool = True, seed: int = 0) -> Scene:
    """Floor at 1 m with fronto-parallel box tops; ``boxes`` = (x0, y0, x1, y1, z_m), ids 1..n."""
    depth = np.full((h, w), FLOOR_M, np.float32)
    ids = np.zeros((h, w), np.int32)
    for k, (x0, y0, x1, y1, z) in enumerate(boxes, start=1):
        depth[y0:y1, x0:x1] = z
        ids[y0:y1, x0:x1] = k
    rng = np.random.default_rng(seed)
    rgb = None
    if color:
        rgb = np.where(ids[..., None] > 0, 200, 60).astype(np.uint8).repeat(3, axis=2)
        rgb = np.clip(rgb + rng.integers(-5, 6, rgb.shape), 0, 255).astype(np.uint8)
    return Scene(
        depth_m=depth, intrinsics=INTR, color=rgb,
        background_depth_m=np.full((h, w), FLOOR_M, np.float32) if background else None,
        instances=ids if instances else None, meta={"name": "boxes"},
    )


@pytest.fixture
def one_box() -> Scene:
    """One 60x40 px box, 10 cm tall, on the floor."""
    return boxes_scene()


@pytest.fixture
def two_boxes() -> Scene:
    """Two touching boxes of equal height (ids 1 and 2)."""
    return boxes_scene(boxes=((20, 40, 70, 90, 0.9), (70, 40, 130, 90, 0.9)))
