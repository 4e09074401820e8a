"""Hand-built synthetic scenes with a known answer: a camera straight above the bin centre,
plain materials, objects at exact poses (bypassing the random layout)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from studio.synth.camera import Camera, look_at, zivid_two_intrinsics
from studio.synth.generate import exact_quality
from studio.synth.ground_truth import QualityTerms
from studio.synth.layout import PlacedObject, rotation_matrix
from studio.synth.objects import BinConfig, Material, ObjectSpec, bin_parts, ground_part, make_object
from studio.synth.render import Render, SceneGeometry, render, scene_geometry


def _find_real_scenes() -> Path:
    """$STUDIO_REAL_SCENES, else the first ``shared/real_scenes`` above this file."""
    env = os.environ.get("STUDIO_REAL_SCENES")
    if env:
        return Path(env)
    for parent in Path(__file__).resolve().parents:
        cand = parent / "shared" / "real_scenes"
        if cand.is_dir():
            return cand
    return Path("/nonexistent/real_scenes")


REAL_SCENES = _find_real_scenes()
GREY = Material((0.5, 0.5, 0.5))
WHITE = Material((0.8, 0.8, 0.8))
CLEAR = Material((0.9, 0.9, 0.9), transparent=True, gloss=0.9)


def real_scene_dirs() -> list[Path]:
    """The real camera scenes (read in place, never copied)."""
    if not REAL_SCENES.is_dir():
        return []
    return sorted(p for p in REAL_SCENES.iterdir() if (p / "scene.json").is_file())


def overhead_camera(size: tuple[int, int] = (640, 400), height_m: float = 1.2) -> Camera:
    """A camera ``height_m`` above the bin centre looking straight down (no jitter)."""
    T = look_at(np.array([0.0, 0.0, height_m]), np.array([0.0, 0.0, 0.0]))
    return Camera(zivid_two_intrinsics(size), size[0], size[1], T)


def environment(cfg: BinConfig | None = None) -> list:
    """Bin and ground with plain grey materials."""
    cfg = cfg or BinConfig()
    return bin_parts(cfg, GREY) + [ground_part(cfg, GREY)]


def box(length_mm: float, width_mm: float, height_mm: float, material: Material = WHITE) -> ObjectSpec:
    """A box object (COM at its centre)."""
    return make_object("box", {"length": length_mm, "width": width_mm, "height": height_mm}, [material])


def at(obj_id: int, spec: ObjectSpec, x_m: float, y_m: float, bottom_z_m: float = 0.0,
       yaw_rad: float = 0.0) -> PlacedObject:
    """``spec`` with its COM at (x, y) and its lowest point at ``bottom_z_m`` (bin frame)."""
    T = np.eye(4)
    T[:3, :3] = rotation_matrix(yaw_rad)
    low = float((spec.combined_mesh().vertices @ T[:3, :3].T)[:, 2].min())
    T[:3, 3] = [x_m, y_m, bottom_z_m - low]
    return PlacedObject(obj_id, spec, T, supports=[0])


def render_objects(placed: list[PlacedObject], size: tuple[int, int] = (640, 400),
                   camera: Camera | None = None) -> tuple[SceneGeometry, Render, QualityTerms]:
    """Exact render and ground truth of hand-placed objects in the plain bin."""
    cam = camera or overhead_camera(size)
    geo = scene_geometry(placed, environment())
    rend = render(geo, cam)
    return geo, rend, exact_quality(rend, placed)


def project(camera: Camera, point_bin_m: np.ndarray) -> tuple[float, float]:
    """Pixel (u, v) of a bin-frame point."""
    T = np.linalg.inv(camera.T_bin_camera)
    p = T[:3, :3] @ point_bin_m + T[:3, 3]
    K = camera.intrinsics
    return K.fx * p[0] / p[2] + K.cx, K.fy * p[1] / p[2] + K.cy
