"""The synthetic camera: Zivid Two-like intrinsics, a pose above the bin, per-pixel rays.

Camera frame = OpenCV (x right, y down, z forward), metres. The bin frame has its origin at the
centre of the bin's inner floor, z up. ``T_bin_camera`` maps camera coordinates to bin
coordinates. The structured-light projector sits beside the camera at ``projector_offset_m``
(camera frame); it casts the shadows that become holes at depth discontinuities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scene_io import Intrinsics

__all__ = [
    "ZIVID_TWO_SIZE",
    "ZIVID_TWO_FOCAL_PX",
    "CameraConfig",
    "Camera",
    "zivid_two_intrinsics",
    "look_at",
    "sample_camera",
    "camera_rays",
]

#: Zivid Two image size (width, height) in pixels.
ZIVID_TWO_SIZE = (1944, 1200)
#: Zivid Two-like focal length in pixels at full resolution.
ZIVID_TWO_FOCAL_PX = 1750.0


def zivid_two_intrinsics(size: tuple[int, int] = ZIVID_TWO_SIZE) -> Intrinsics:
    """Intrinsics of a Zivid Two-like camera (fx = fy = 1750 px, centred) scaled to ``size``."""
    W0, H0 = ZIVID_TWO_SIZE
    base = Intrinsics(ZIVID_TWO_FOCAL_PX, ZIVID_TWO_FOCAL_PX, (W0 - 1) / 2.0, (H0 - 1) / 2.0)
    w, h = size
    return base.scaled(w / W0, h / H0)


@dataclass(frozen=True)
class CameraConfig:
    """How the camera is placed: height above the bin floor and random jitter (m, degrees)."""

    height_m: float = 1.2
    height_jitter_m: float = 0.05
    offset_jitter_m: float = 0.04  # xy offset of the camera centre from the bin centre
    target_jitter_m: float = 0.02  # xy offset of the point the camera looks at
    roll_jitter_deg: float = 3.0
    projector_offset_m: tuple[float, float, float] = (0.12, 0.0, 0.0)


@dataclass(frozen=True)
class Camera:
    """A posed pinhole camera with its projector."""

    intrinsics: Intrinsics
    width: int
    height: int
    T_bin_camera: np.ndarray
    projector_offset_m: tuple[float, float, float] = (0.12, 0.0, 0.0)

    @property
    def centre_bin_m(self) -> np.ndarray:
        """Camera centre in the bin frame (m)."""
        return self.T_bin_camera[:3, 3].copy()

    @property
    def projector_bin_m(self) -> np.ndarray:
        """Projector centre in the bin frame (m)."""
        return self.T_bin_camera[:3, :3] @ np.asarray(self.projector_offset_m) + self.T_bin_camera[:3, 3]

    @property
    def up_camera(self) -> np.ndarray:
        """The bin's +z (against gravity) as a unit vector in the camera frame."""
        return self.T_bin_camera[:3, :3].T @ np.array([0.0, 0.0, 1.0])


def look_at(eye_bin_m: np.ndarray, target_bin_m: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """T_bin_camera of a camera at ``eye`` looking at ``target``, image x roughly along bin +x."""
    z = np.asarray(target_bin_m, float) - np.asarray(eye_bin_m, float)
    z /= np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0]) - z * z[0]
    x /= np.linalg.norm(x)
    return rolled_pose(x, np.cross(z, x), z, eye_bin_m, roll_rad)


def rolled_pose(x: np.ndarray, y: np.ndarray, z: np.ndarray, eye: np.ndarray,
                roll_rad: float) -> np.ndarray:
    """T_bin_camera with axes (x, y, z) at ``eye``, rolled about z by ``roll_rad``."""
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def sample_camera(rng: np.random.Generator, size: tuple[int, int] = ZIVID_TWO_SIZE,
                  cfg: CameraConfig | None = None) -> Camera:
    """A camera about ``cfg.height_m`` above the bin floor, looking down with a small tilt."""
    cfg = cfg or CameraConfig()
    eye = np.array([
        rng.uniform(-1, 1) * cfg.offset_jitter_m,
        rng.uniform(-1, 1) * cfg.offset_jitter_m,
        cfg.height_m + rng.uniform(-1, 1) * cfg.height_jitter_m,
    ])
    tj = cfg.target_jitter_m
    target = np.array([rng.uniform(-1, 1) * tj, rng.uniform(-1, 1) * tj, 0.0])
    roll = math.radians(rng.uniform(-1, 1) * cfg.roll_jitter_deg)
    return Camera(zivid_two_intrinsics(size), int(size[0]), int(size[1]), look_at(eye, target, roll),
                  cfg.projector_offset_m)


def camera_rays(camera: Camera) -> np.ndarray:
    """Rays (H, W, 6) float32 in the bin frame: origin, direction scaled so that t = depth z."""
    K = camera.intrinsics
    u = (np.arange(camera.width, dtype=np.float64) - K.cx) / K.fx
    v = (np.arange(camera.height, dtype=np.float64) - K.cy) / K.fy
    uu, vv = np.meshgrid(u, v)
    d_cam = np.stack([uu, vv, np.ones_like(uu)], -1)
    d_bin = np.einsum("hwj,ij->hwi", d_cam, camera.T_bin_camera[:3, :3])
    rays = np.empty((camera.height, camera.width, 6), np.float32)
    rays[..., :3] = camera.T_bin_camera[:3, 3]
    rays[..., 3:] = d_bin
    return rays
