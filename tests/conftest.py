"""Shared fixtures: hand-built scenes with known geometry, and the real camera scenes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from studio.scene_io import Intrinsics, Scene, save_scene

REPO = Path(__file__).resolve().parents[1]


def _find_real_scenes() -> Path:
    """$STUDIO_REAL_SCENES, else ../shared/real_scenes beside the checkout, else /work/shared."""
    candidates = [os.environ.get("STUDIO_REAL_SCENES"), REPO.parent / "shared" / "real_scenes",
                  "/work/shared/real_scenes"]
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return REPO.parent / "shared" / "real_scenes"


REAL_SCENES = _find_real_scenes()


def real_scene_dirs() -> list[Path]:
    """The real camera scenes of ../shared/real_scenes (read in place)."""
    if not REAL_SCENES.is_dir():
        return []
    return sorted(p for p in REAL_SCENES.iterdir() if (p / "scene.json").is_file())


def box_scene(h: int = 120, w: int = 160, *, floor_m: float = 1.0, box_h_m: float = 0.10,
              box: tuple[int, int, int, int] = (40, 60, 80, 110), f: float = 200.0) -> Scene:
    """A fronto-parallel floor at ``floor_m`` with one box (rows y0:y1, cols x0:x1) nearer by
    ``box_h_m``; the box top is a plane parallel to the floor; background = the empty floor."""
    intr = Intrinsics(f, f, (w - 1) / 2, (h - 1) / 2)
    depth = np.full((h, w), floor_m, np.float32)
    y0, y1, x0, x1 = box
    depth[y0:y1, x0:x1] = floor_m - box_h_m
    inst = np.zeros((h, w), np.int32)
    inst[y0:y1, x0:x1] = 1
    gray = np.full((h, w, 3), 90, np.uint8)
    gray[y0:y1, x0:x1] = 200
    return Scene(depth_m=depth, intrinsics=intr, color=gray,
                 background_depth_m=np.full((h, w), floor_m, np.float32), instances=inst,
                 meta={"camera": "test", "description": "one box on a floor", "source": "tests",
                       "license": "CC0-1.0"})


@pytest.fixture
def box_scene_dir(tmp_path: Path) -> Path:
    """A box scene written to disk as a scene folder."""
    return save_scene(box_scene(), tmp_path / "box")


@pytest.fixture(scope="session")
def real_scenes() -> list[Path]:
    """Real scenes, or skip when ../shared/real_scenes is not beside the checkout."""
    dirs = real_scene_dirs()
    if not dirs:
        pytest.skip(f"real scenes not found at {REAL_SCENES}")
    return dirs
