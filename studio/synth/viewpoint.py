"""Camera poses for presets and scene types: the original fixed pose, or random ones.

Frames: the support frame (called the bin frame elsewhere) has its origin at the centre of the
support surface (bin floor, table top, shelf board), z up, metres. A camera looks at a target
near that origin (bins and totes: at the rim's height) from ``distance`` metres away.

``fixed`` poses repeat the original generator: the preset's nominal distance straight above
the target, a few cm and degrees of jitter (the Zivid Two-like preset in the original bin keeps
its exact original pose, 1.2 m above the floor); tabletops are tilted 20-35 degrees so that the
table edge and the room show, shelves are seen from the front. ``random`` poses draw the
distance uniformly from the requested range (default 0.4-1.6 m, clamped to the preset's
working range with the near limit raised by NEAR_MARGIN_M so that the objects on the support
are in range), a tilt away from the support normal up to ``max_tilt_deg`` and any roll.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import StudioError
from .camera import Camera, CameraConfig, look_at, rolled_pose, sample_camera
from .presets import CameraPreset, preset_intrinsics

__all__ = ["PoseSpec", "DEFAULT_DISTANCE_M", "distance_range", "parse_distance", "sample_view",
           "look_at_up", "POSE_MODES"]

#: Distance range (m) of random poses before clamping to a preset's working range.
DEFAULT_DISTANCE_M = (0.4, 1.6)
POSE_MODES = ("fixed", "random")
#: Random poses keep the support's top this far beyond the near limit (objects stand on it).
NEAR_MARGIN_M = 0.1


@dataclass(frozen=True)
class PoseSpec:
    """How to place the camera: ``fixed`` or ``random``, distance range (m), max tilt (degrees)."""

    mode: str = "fixed"
    distance_m: tuple[float, float] | None = None  # None: DEFAULT_DISTANCE_M (random poses)
    max_tilt_deg: float = 40.0

    def __post_init__(self) -> None:
        if self.mode not in POSE_MODES:
            raise StudioError("unknown pose mode", field="--pose", expected=" | ".join(POSE_MODES),
                              actual=self.mode)
        if not 0.0 <= self.max_tilt_deg <= 80.0:
            raise StudioError("tilt out of range", field="--max-tilt", expected="0..80 degrees",
                              actual=self.max_tilt_deg)


def parse_distance(text: str) -> tuple[float, float]:
    """'LO:HI' or 'D' (metres) -> (lo, hi); StudioError naming --distance otherwise."""
    parts = str(text).split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (1, 2) or not all(math.isfinite(v) and v > 0 for v in values):
        raise StudioError("distance must look like LO:HI or D, in metres", field="--distance",
                          expected="e.g. 0.5:0.8", actual=text)
    lo, hi = values[0], values[-1]
    if lo > hi:
        raise StudioError("distance range is empty (LO > HI)", field="--distance", actual=text)
    return lo, hi


def distance_range(preset: CameraPreset, spec: PoseSpec) -> tuple[float, float]:
    """The distance range (m) of random poses: requested or default, clamped to the preset.

    An explicitly requested range that misses the working range entirely is a StudioError.
    """
    lo, hi = spec.distance_m or DEFAULT_DISTANCE_M
    near, far = preset.range_m
    c_lo, c_hi = max(lo, near + NEAR_MARGIN_M), min(hi, far)
    if c_lo > c_hi:
        raise StudioError(f"distance range outside the working range of {preset.name}",
                          field="--distance", expected=f"within {near + NEAR_MARGIN_M:g}..{far:g} m",
                          actual=f"{lo:g}:{hi:g}")
    return c_lo, c_hi


def look_at_up(eye: np.ndarray, target: np.ndarray, up: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """T_bin_camera looking from ``eye`` at ``target`` with image y along -``up`` (then rolled)."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    y = -np.asarray(up, float)
    y = y - z * float(z @ y)
    if np.linalg.norm(y) < 1e-3:  # looking along up: the original convention
        return look_at(eye, target, roll_rad)
    y /= np.linalg.norm(y)
    return rolled_pose(np.cross(y, z), y, z, np.asarray(eye, float), roll_rad)


def _direction(outward: np.ndarray, side: np.ndarray, tilt_rad: float, azimuth_rad: float) -> np.ndarray:
    """Unit vector ``outward`` tilted by ``tilt_rad`` towards azimuth (0 = ``side``)."""
    other = np.cross(outward, side)
    lateral = math.cos(azimuth_rad) * side + math.sin(azimuth_rad) * other
    return math.cos(tilt_rad) * outward + math.sin(tilt_rad) * lateral


def _camera(preset: CameraPreset, size: tuple[int, int], T: np.ndarray) -> Camera:
    """A Camera of ``preset`` at pose ``T`` (bin <- camera) with its baseline."""
    return Camera(preset_intrinsics(preset, size), int(size[0]), int(size[1]), T,
                  (float(preset.baseline_m), 0.0, 0.0))


def sample_view(rng: np.random.Generator, preset: CameraPreset, size: tuple[int, int],
                scene_type: str, spec: PoseSpec, target_bin: np.ndarray | None = None) -> Camera:
    """A camera of ``preset`` for ``scene_type`` (bin | tote | tabletop | shelf), pose per ``spec``."""
    target = np.zeros(3) if target_bin is None else np.asarray(target_bin, float)
    shelf = scene_type == "shelf"
    outward = np.array([0.0, -1.0, 0.0]) if shelf else np.array([0.0, 0.0, 1.0])
    side = np.array([1.0, 0.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    if spec.mode == "fixed" and scene_type in ("bin", "tote"):
        if preset.name == "zivid-two" and scene_type == "bin":  # the original generator, exactly
            return sample_camera(rng, size, CameraConfig(height_m=preset.nominal_distance_m))
        cfg = CameraConfig(height_m=preset.nominal_distance_m)
        legacy = sample_camera(rng, size, cfg)
        T = legacy.T_bin_camera.copy()
        T[:3, 3] += target
        return _camera(preset, size, T)
    if spec.mode == "fixed":
        d = preset.nominal_distance_m * rng.uniform(0.95, 1.05)
        if shelf:  # from the front, looking slightly down into the compartment
            tilt, azimuth = math.radians(rng.uniform(10, 25)), math.pi / 2 + rng.uniform(-0.3, 0.3)
            side = np.array([1.0, 0.0, 0.0])
            outward_dir = _direction(outward, np.array([1.0, 0.0, 0.0]), tilt, azimuth)
        else:  # tabletop: tilted so that the table edge and the room behind show
            tilt, azimuth = math.radians(rng.uniform(20, 35)), rng.uniform(0, 2 * math.pi)
            outward_dir = _direction(outward, side, tilt, azimuth)
        roll = math.radians(rng.uniform(-3, 3))
    else:
        lo, hi = distance_range(preset, spec)
        d = rng.uniform(lo, hi)
        tilt = math.radians(rng.uniform(0.0, spec.max_tilt_deg))
        # shelves: only from above the board's plane (azimuth 0..pi lifts the camera)
        azimuth = rng.uniform(0, math.pi) if shelf else rng.uniform(0, 2 * math.pi)
        outward_dir = _direction(outward, side, tilt, azimuth)
        roll = rng.uniform(-math.pi, math.pi)
    eye = target + d * outward_dir
    return _camera(preset, size, look_at_up(eye, target, up, roll))
