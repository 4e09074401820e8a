"""Grasps in the robot base frame, and the pre-grasp pose of each grasp.

``T_base_camera`` (4x4, metres) maps camera-frame points to the robot base frame:
p_base = R p_camera + t. It comes from ``--camera-pose FILE`` / ``DetectParams.T_base_camera``
or, failing that, the ``T_base_camera`` field of scene.json; either form is accepted:

- a 4x4 matrix (rows), e.g. ``[[1,0,0,0.5],[0,-1,0,0],[0,0,-1,1.2],[0,0,0,1]]``;
- ``{"xyz": [x, y, z], "quaternion_xyzw": [x, y, z, w]}`` (metres; the camera in the base).

A pose file holds one of these as JSON (bare, or as the ``T_base_camera`` field of an object),
or 16 numbers as text (4 rows of 4). Pre-grasp: the tool z axis points into the surface, so the
pre-grasp position is ``position - approach_mm / 1000 * z`` with the grasp's orientation; the
collision check sweeps the gripper along exactly this segment.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from .errors import StudioError
from .poses import quaternion_to_rotation, rotation_to_quaternion
from .workspace.io import _numbers, _pose  # one rule for every rigid transform read from a file

if TYPE_CHECKING:
    from .poses import Grasp
    from .scene_io import Scene

__all__ = ["POSE_FIELD", "MAX_CAMERA_DISTANCE_M", "pose_from_xyz_quaternion", "parse_pose",
           "load_pose_file", "scene_pose", "pose_to_tuple", "to_base", "pre_grasp_position",
           "pre_grasp", "add_frames"]

#: The scene.json field (and pose-file key) of the camera pose in the robot base frame.
POSE_FIELD = "T_base_camera"
#: Farthest camera from the robot base accepted (metres): more means millimetres were given.
MAX_CAMERA_DISTANCE_M = 10.0
#: Largest pose file read (bytes).
MAX_POSE_FILE_BYTES = 64 * 1024
_QUAT_NORM_TOL = 1e-3


def pose_from_xyz_quaternion(xyz: Sequence[float], quaternion_xyzw: Sequence[float]) -> np.ndarray:
    """4x4 transform from a translation (metres) and a unit quaternion (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_rotation(np.asarray(quaternion_xyzw, np.float64))
    T[:3, 3] = np.asarray(xyz, np.float64)
    return T


def _from_dict(value: dict[str, Any], src: Path | None, fld: str) -> np.ndarray:
    """The {"xyz", "quaternion_xyzw"} form as a 4x4 transform."""
    allowed = {"xyz", "quaternion_xyzw"}
    extra = sorted(set(map(str, value)) - allowed)
    missing = sorted(allowed - set(value))
    if extra or missing:
        raise StudioError("must be a 4x4 matrix or {\"xyz\": [x, y, z], \"quaternion_xyzw\": "
                          "[x, y, z, w]}", file=src, field=fld,
                          actual=f"unknown keys {extra}" if extra else f"missing {missing}")
    xyz = _numbers(value["xyz"], 3, src, f"{fld}.xyz")
    _check_distance(xyz, src, f"{fld}.xyz")
    q = _numbers(value["quaternion_xyzw"], 4, src, f"{fld}.quaternion_xyzw")
    if abs(float(np.linalg.norm(q)) - 1.0) > _QUAT_NORM_TOL:
        raise StudioError("not a unit quaternion (x, y, z, w)", file=src,
                          field=f"{fld}.quaternion_xyzw", expected="norm 1",
                          actual=round(float(np.linalg.norm(q)), 6))
    return pose_from_xyz_quaternion(xyz, q)


def _check_distance(t: np.ndarray, src: Path | None, fld: str) -> None:
    """Refuse a camera over MAX_CAMERA_DISTANCE_M from the base (millimetres given as metres)."""
    dist = float(np.linalg.norm(t))
    if dist > MAX_CAMERA_DISTANCE_M:
        raise StudioError("camera too far from the robot base: the translation is in metres "
                          "(millimetres given?)", file=src, field=fld,
                          expected=f"|t| <= {MAX_CAMERA_DISTANCE_M:g} m", actual=f"{dist:g} m")


def _orthonormal(T: np.ndarray) -> np.ndarray:
    """``T`` with its rotation snapped to the nearest rotation matrix (SVD)."""
    u, _, vt = np.linalg.svd(T[:3, :3])
    out = T.copy()
    out[:3, :3] = u @ vt
    return out


def parse_pose(value: Any, src: str | os.PathLike[str] | None = None,
               fld: str = POSE_FIELD) -> np.ndarray:
    """A checked T_base_camera (4x4 float64, metres) from a matrix or the xyz/quaternion form."""
    path = Path(src) if src is not None else None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    T = _from_dict(value, path, fld) if isinstance(value, dict) else value
    T = _pose(T.tolist() if isinstance(T, np.ndarray) else T, path, fld)
    _check_distance(T[:3, 3], path, fld)
    return _orthonormal(T)


def _text_numbers(text: str, src: Path) -> list[list[float]]:
    """16 numbers of a text file (spaces, commas or brackets; # comments) as 4 rows."""
    body = " ".join(line.split("#", 1)[0] for line in text.splitlines())
    tokens = body.replace(",", " ").replace("[", " ").replace("]", " ").split()
    try:
        nums = [float(t) for t in tokens]
    except ValueError as exc:
        raise StudioError("not JSON and not 16 numbers (a 4x4 matrix)", file=src,
                          field=POSE_FIELD, actual=str(exc)) from exc
    if len(nums) != 16:
        raise StudioError("a text pose file must hold 16 numbers (a 4x4 matrix, rows)", file=src,
                          field=POSE_FIELD, actual=f"{len(nums)} numbers")
    return [nums[i:i + 4] for i in range(0, 16, 4)]


def load_pose_file(path: str | os.PathLike[str]) -> np.ndarray:
    """T_base_camera from a JSON or text pose file (see the module doc); StudioError names it."""
    p = Path(path)
    if not p.is_file():
        raise StudioError("camera pose file not found", file=p)
    if p.stat().st_size > MAX_POSE_FILE_BYTES:
        raise StudioError("camera pose file too large", file=p,
                          expected=f"<= {MAX_POSE_FILE_BYTES} bytes", actual=p.stat().st_size)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StudioError(f"cannot read camera pose file: {exc}", file=p) from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        stripped = text.lstrip()
        if stripped.startswith("{"):  # JSON meant, but broken: say so, not "not 16 numbers"
            raise StudioError("invalid JSON", file=p) from None
        data = _text_numbers(text, p)
    if isinstance(data, dict) and POSE_FIELD in data:
        data = data[POSE_FIELD]
    return parse_pose(data, p, POSE_FIELD)


def scene_pose(scene: "Scene") -> np.ndarray | None:
    """The scene.json ``T_base_camera`` field (checked), or None when it has none."""
    value = scene.meta.get(POSE_FIELD) if isinstance(scene.meta, dict) else None
    if value is None:
        return None
    src = scene.path / "scene.json" if scene.path is not None else None
    return parse_pose(value, src, POSE_FIELD)


def pose_to_tuple(value: Any) -> tuple[tuple[float, ...], ...]:
    """A checked T_base_camera as a hashable tuple of 4 rows (for frozen parameters)."""
    return tuple(tuple(float(x) for x in row) for row in parse_pose(value))


def to_base(T_base_camera: np.ndarray, position: Sequence[float],
            quaternion: Sequence[float]) -> tuple[list[float], list[float]]:
    """A camera-frame pose (metres, quaternion x, y, z, w) in the base frame."""
    T = np.asarray(T_base_camera, np.float64)
    R = T[:3, :3] @ quaternion_to_rotation(np.asarray(quaternion, np.float64))
    p = T[:3, :3] @ np.asarray(position, np.float64) + T[:3, 3]
    return [float(x) for x in p], [float(x) for x in rotation_to_quaternion(R)]


def pre_grasp_position(position: Sequence[float], quaternion: Sequence[float],
                       approach_mm: float) -> list[float]:
    """The point ``approach_mm`` back along the tool z axis (same frame as ``position``, metres)."""
    z = quaternion_to_rotation(np.asarray(quaternion, np.float64))[:, 2]
    return [float(x) for x in np.asarray(position, np.float64) - approach_mm / 1000.0 * z]


def pre_grasp(position: Sequence[float], quaternion: Sequence[float], approach_mm: float,
              T_base_camera: np.ndarray | None = None) -> dict[str, Any]:
    """The pre-grasp pose: camera frame, plus the base frame when ``T_base_camera`` is given."""
    pos = pre_grasp_position(position, quaternion, approach_mm)
    out: dict[str, Any] = {"approach_mm": float(approach_mm), "position": pos,
                           "quaternion": [float(x) for x in quaternion]}
    if T_base_camera is not None:
        out["position_base"], out["quaternion_base"] = to_base(T_base_camera, pos, quaternion)
    return out


def add_frames(grasps: Iterable["Grasp"], T_base_camera: np.ndarray | None,
               approach_mm: float) -> None:
    """Set ``pre_grasp`` and (with a camera pose) ``position_base`` / ``quaternion_base``."""
    for g in grasps:
        g.pre_grasp = pre_grasp(g.position, g.quaternion, approach_mm, T_base_camera)
        if T_base_camera is not None:
            g.position_base, g.quaternion_base = to_base(T_base_camera, g.position, g.quaternion)
