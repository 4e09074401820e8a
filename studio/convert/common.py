"""What every importer shares: the options, depth-unit checks, intrinsics files and the source
protocol (a list of scene names plus a generator of scenes).

Depth in memory is float32 metres (0 = no measurement), as everywhere in studio; importers turn
their sensor's units into metres with :func:`to_metres` and check them with :func:`check_depth`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import StudioError
from ..scene_io import Intrinsics

__all__ = ["ConvertOptions", "SceneSource", "parse_depth_unit", "to_metres", "check_depth",
           "parse_intrinsics", "read_matrix_text", "select_frames", "matrix_intrinsics",
           "checked_pose",
           "DEPTH_RANGE_M"]

#: Median depth of a plausible scene (metres): outside it the units are almost surely wrong.
DEPTH_RANGE_M = (0.02, 20.0)
_UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 1e-3, "0.1mm": 1e-4, "100um": 1e-4,
          "um": 1e-6}


@dataclass
class ConvertOptions:
    """Options of ``studio convert`` (README: Convert recordings and datasets).

    Times are seconds from the first message of a bag; ``every`` keeps every Nth frame;
    ``depth_unit_m`` overrides the metres per raw depth unit (None = the format's own).
    """

    depth_topic: str | None = None
    color_topic: str | None = None      # "none" = no colour
    info_topic: str | None = None
    start_s: float | None = None
    end_s: float | None = None
    every: int = 1
    max_frames: int | None = None
    sync_tol_s: float = 0.05
    intrinsics: Intrinsics | None = None
    size: tuple[int, int] | None = None  # (width, height) given with --intrinsics
    depth_unit_m: float | None = None
    camera: str | None = None            # GraspNet: realsense | kinect
    progress: bool = True


@dataclass
class SceneSource:
    """A planned conversion: ``names`` of the scenes it will yield, in order, and ``scenes()``,
    a generator of (name, Scene) pairs; ``messages`` are notes for the user."""

    kind: str
    names: list[str]
    scenes: Callable[[], Iterator[tuple[str, Any]]]
    messages: list[str]


def parse_depth_unit(text: str) -> float:
    """``mm``, ``m``, ``0.1mm``, ``um`` ... or a number of metres per unit -> metres per unit."""
    key = text.strip().lower()
    if key in _UNITS:
        return _UNITS[key]
    try:
        value = float(key)
    except ValueError:
        raise StudioError("unknown depth unit", field="--depth-unit",
                          expected=f"one of {', '.join(_UNITS)} or metres per unit (e.g. 0.001)",
                          actual=text) from None
    if not (math.isfinite(value) and 1e-7 <= value <= 10.0):
        raise StudioError("depth unit out of range", field="--depth-unit",
                          expected="1e-7..10 metres per unit", actual=text)
    return value


def to_metres(raw: np.ndarray, unit_m: float) -> np.ndarray:
    """Raw depth (any numeric dtype) times ``unit_m`` -> float32 metres; NaN, inf, <= 0 -> 0."""
    d = raw.astype(np.float32) * np.float32(unit_m)
    return np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0)).astype(np.float32)


def check_depth(depth_m: np.ndarray, *, file: str | Path | None = None,
                field: str | None = None, hint: str = "--depth-unit") -> np.ndarray:
    """Raise if the depth has no measurement or its median is outside :data:`DEPTH_RANGE_M`."""
    valid = depth_m[np.isfinite(depth_m) & (depth_m > 0)]
    if valid.size == 0:
        raise StudioError("depth has no valid measurement (all pixels are 0 or NaN)",
                          file=file, field=field)
    median = float(np.median(valid))
    lo, hi = DEPTH_RANGE_M
    if not lo <= median <= hi:
        guess = "millimetres read as metres?" if median > hi else "metres stored as integers?"
        raise StudioError(f"depth units look wrong ({guess} set {hint})", file=file, field=field,
                          expected=f"a median depth of {lo:g}..{hi:g} m",
                          actual=f"{median:.4g} m")
    return depth_m


def matrix_intrinsics(K: Any, *, file: str | Path | None = None,
                      field: str | None = None) -> Intrinsics:
    """A 3x3 camera matrix (nested or 9 numbers, rows) -> Intrinsics; zeros or NaN raise."""
    try:
        m = np.asarray(K, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise StudioError("camera matrix must be 9 numbers", file=file, field=field,
                          actual=K) from None
    if m.size < 9:
        raise StudioError("camera matrix must be 9 numbers (3x3, rows)", file=file, field=field,
                          actual=f"{m.size} numbers")
    m = m[:9].reshape(3, 3)
    if not np.all(np.isfinite(m)) or m[0, 0] <= 0 or m[1, 1] <= 0:
        raise StudioError("camera matrix is not calibrated (fx, fy must be > 0)", file=file,
                          field=field, actual=m.round(3).tolist())
    return Intrinsics(float(m[0, 0]), float(m[1, 1]), float(m[0, 2]), float(m[1, 2]))


def read_matrix_text(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """A matrix written as text (spaces, tabs or commas; ``numpy.savetxt``, MATLAB dlmwrite)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise StudioError(f"cannot read file: {exc}", file=path) from None
    try:
        values = [float(t) for t in text.replace(",", " ").split()]
    except ValueError:
        raise StudioError("not a matrix of numbers", file=path) from None
    want = shape[0] * shape[1]
    if len(values) != want:
        raise StudioError(f"expected a {shape[0]}x{shape[1]} matrix", file=path,
                          expected=f"{want} numbers", actual=f"{len(values)} numbers")
    return np.array(values, dtype=np.float64).reshape(shape)


def _intrinsics_from_mapping(data: dict[str, Any], path: Path) -> tuple[Intrinsics, Any]:
    """JSON/YAML intrinsics: {fx, fy, cx, cy[, width, height]}, a scene.json, or a ROS
    camera_calibration YAML (camera_matrix.data, image_width, image_height)."""
    if isinstance(data.get("intrinsics"), dict):
        data = {**data, **data["intrinsics"]}
    size = None
    w = data.get("width", data.get("image_width"))
    h = data.get("height", data.get("image_height"))
    if isinstance(w, int) and isinstance(h, int):
        size = (w, h)
    if all(k in data for k in ("fx", "fy", "cx", "cy")):
        try:
            vals = [float(data[k]) for k in ("fx", "fy", "cx", "cy")]
        except (TypeError, ValueError):
            raise StudioError("fx, fy, cx, cy must be numbers", file=path) from None
        return Intrinsics(*vals), size
    for key in ("camera_matrix", "K", "k", "cam_K"):
        if key in data:
            K = data[key]["data"] if isinstance(data[key], dict) else data[key]
            return matrix_intrinsics(K, file=path, field=key), size
    raise StudioError("no intrinsics found", file=path,
                      expected="fx, fy, cx, cy (and width, height), camera_matrix or K")


def parse_intrinsics(text: str) -> tuple[Intrinsics, tuple[int, int] | None]:
    """``--intrinsics``: "fx,fy,cx,cy[,w,h]" or a file (JSON/YAML, a 3x3 text or .npy matrix)."""
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    path = Path(text)
    if not path.exists() and len(parts) in (4, 6):
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise StudioError("must be fx,fy,cx,cy[,width,height] or a file", field="--intrinsics",
                              actual=text) from None
        size = (int(nums[4]), int(nums[5])) if len(nums) == 6 else None
        return Intrinsics(*nums[:4]), size
    if not path.is_file():
        raise StudioError("not fx,fy,cx,cy[,width,height] and no such file", field="--intrinsics",
                          actual=text)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return matrix_intrinsics(np.load(path, allow_pickle=False), file=path), None
    if suffix in (".json", ".yaml", ".yml"):
        import yaml

        try:
            data = json.loads(path.read_text()) if suffix == ".json" else \
                yaml.safe_load(path.read_text())
        except (OSError, ValueError, yaml.YAMLError) as exc:
            raise StudioError(f"cannot parse intrinsics: {exc}", file=path) from None
        if not isinstance(data, dict):
            raise StudioError("must be an object", file=path)
        return _intrinsics_from_mapping(data, path)
    return matrix_intrinsics(read_matrix_text(path, (3, 3)), file=path), None


def select_frames(count: int, opts: ConvertOptions) -> list[int]:
    """Indices 0..count-1 kept by ``every`` and ``max_frames`` (time ranges are the caller's)."""
    if opts.every < 1:
        raise StudioError("must be >= 1", field="--every", actual=opts.every)
    keep = list(range(0, count, opts.every))
    if opts.max_frames is not None:
        keep = keep[: max(0, opts.max_frames)]
    return keep


def checked_pose(value: Any, src: Path, notes: list[str]) -> list[list[float]] | None:
    """A dataset's camera pose as scene.json's T_base_camera (rows, metres), or None with a
    note when it is not a rigid transform (the scene is still written)."""
    from ..frames import load_pose_file, parse_pose

    try:
        T = load_pose_file(src) if value is None else parse_pose(value, src)
    except StudioError as exc:
        notes.append(f"camera pose left out: {exc}")
        return None
    return [[round(float(x), 9) for x in row] for row in T]
