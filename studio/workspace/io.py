"""``workspace.json``: reading (with validation that names the file and field), writing, lookup.

A scene's workspace is ``<scene>/workspace.json``, else a cell-wide ``workspace.json`` in the
folder that holds the scene. Format (camera frame, metres)::

    {"format": "studio-workspace", "version": 1,
     "support_plane": {"normal": [nx, ny, nz], "d": d},          # n . p + d = 0
     "bin": {"T_camera_bin": [[4x4]], "inner_size_m": [l, w, h], "wall_thickness_m": t},
     "roi_box": {"T_camera_box": [[4x4]], "size_m": [l, w, h]},   # instead of "bin"
     "roi_polygon_px": [[u, v], ...]}                              # optional, image pixels

Every key but ``format`` and ``version`` is optional; ``bin`` and ``roi_box`` exclude each other.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StudioError
from ..fileio import atomic_write_text, read_json_object
from .model import MAX_SIDE_M, Box, Plane, Workspace

__all__ = ["WORKSPACE_FILE", "find_workspace_file", "read_workspace", "parse_workspace",
           "workspace_to_dict", "save_workspace"]

WORKSPACE_FILE = "workspace.json"
FORMAT = "studio-workspace"
MAX_FILE_BYTES = 256 * 1024
MAX_POLYGON_POINTS = 1000


def find_workspace_file(scene_dir: str | os.PathLike[str] | None) -> Path | None:
    """The workspace file of a scene folder: its own, else its parent folder's (a cell's)."""
    if scene_dir is None:
        return None
    d = Path(scene_dir)
    for cand in (d / WORKSPACE_FILE, d.parent / WORKSPACE_FILE):
        if cand.is_file():
            return cand
    return None


def _numbers(value: Any, n: int | None, src: Path | None, fld: str) -> np.ndarray:
    """A list of finite numbers (of length n, if given) as float64; StudioError otherwise."""
    if not isinstance(value, (list, tuple)) or any(isinstance(x, bool) for x in value):
        raise StudioError("must be a list of numbers", file=src, field=fld, actual=value)
    if n is not None and len(value) != n:
        raise StudioError(f"must have {n} numbers", file=src, field=fld, actual=value)
    try:
        arr = np.array(value, np.float64)
    except (TypeError, ValueError) as exc:
        raise StudioError("must be a list of numbers", file=src, field=fld, actual=value) from exc
    if arr.ndim != 1 or not np.isfinite(arr).all():
        raise StudioError("must be finite numbers", file=src, field=fld, actual=value)
    return arr


def _pose(value: Any, src: Path | None, fld: str) -> np.ndarray:
    """A 4x4 rigid transform (rotation orthonormal, det +1, last row 0 0 0 1)."""
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise StudioError("must be a 4x4 matrix (4 rows of 4 numbers)", file=src, field=fld,
                          actual=value)
    T = np.stack([_numbers(r, 4, src, f"{fld}[{i}]") for i, r in enumerate(value)])
    R = T[:3, :3]
    if (not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6)
            or not np.allclose(R.T @ R, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0):
        raise StudioError("not a rigid transform (rotation must be orthonormal with det +1, "
                          "last row 0 0 0 1)", file=src, field=fld)
    if np.abs(T[:3, 3]).max() > 100:
        raise StudioError("translation out of range (metres expected)", file=src, field=fld,
                          expected="|t| <= 100 m", actual=T[:3, 3].tolist())
    return T


def _sizes(value: Any, src: Path | None, fld: str) -> tuple[float, float, float]:
    """Three positive box sides in metres."""
    s = _numbers(value, 3, src, fld)
    if (s <= 0).any() or (s > MAX_SIDE_M).any():
        raise StudioError("box sides must be positive metres", file=src, field=fld,
                          expected=f"0 < side <= {MAX_SIDE_M} m", actual=s.tolist())
    return (float(s[0]), float(s[1]), float(s[2]))


def _keys(d: Any, allowed: set[str], src: Path | None, fld: str) -> dict[str, Any]:
    """``d`` as a dict with only ``allowed`` keys."""
    if not isinstance(d, dict):
        raise StudioError("must be a JSON object", file=src, field=fld, actual=type(d).__name__)
    extra = sorted(set(map(str, d)) - allowed)
    if extra:
        raise StudioError("unknown key", file=src, field=f"{fld}.{extra[0]}",
                          expected=sorted(allowed))
    return d


def _plane(d: Any, src: Path | None) -> Plane:
    """The support plane entry."""
    d = _keys(d, {"normal", "d"}, src, "support_plane")
    if "normal" not in d or "d" not in d:
        raise StudioError("needs 'normal' and 'd'", file=src, field="support_plane")
    n = _numbers(d["normal"], 3, src, "support_plane.normal")
    off = _numbers([d["d"]], 1, src, "support_plane.d")[0]
    if np.linalg.norm(n) < 1e-6:
        raise StudioError("normal must not be zero", file=src, field="support_plane.normal")
    if abs(off) > 100:
        raise StudioError("out of range (metres expected)", file=src, field="support_plane.d",
                          expected="|d| <= 100 m", actual=off)
    return Plane.make(n, off)


def _box(d: Any, src: Path | None, fld: str, pose_key: str, size_key: str,
         with_walls: bool) -> Box:
    """A bin (with walls) or a region-of-interest box entry."""
    allowed = {pose_key, size_key} | ({"wall_thickness_m"} if with_walls else set())
    d = _keys(d, allowed, src, fld)
    for k in (pose_key, size_key):
        if k not in d:
            raise StudioError("missing key", file=src, field=f"{fld}.{k}")
    T = _pose(d[pose_key], src, f"{fld}.{pose_key}")
    size = _sizes(d[size_key], src, f"{fld}.{size_key}")
    t = 0.0
    if with_walls:
        t = float(_numbers([d.get("wall_thickness_m", 0.01)], 1, src,
                           f"{fld}.wall_thickness_m")[0])
        if not 0 < t <= 0.5:
            raise StudioError("out of range", file=src, field=f"{fld}.wall_thickness_m",
                              expected="0 < t <= 0.5 m", actual=t)
    return Box(T, size, t)


def _polygon(value: Any, src: Path | None) -> tuple[tuple[float, float], ...]:
    """An image polygon of at least 3 (u, v) points."""
    fld = "roi_polygon_px"
    if not isinstance(value, list) or not 3 <= len(value) <= MAX_POLYGON_POINTS:
        raise StudioError("must be a list of 3 or more [u, v] points", file=src, field=fld,
                          expected=f"3..{MAX_POLYGON_POINTS} points",
                          actual=len(value) if isinstance(value, list) else value)
    pts = [_numbers(p, 2, src, f"{fld}[{i}]") for i, p in enumerate(value)]
    if any(np.abs(p).max() > 1e5 for p in pts):
        raise StudioError("point out of range (pixels expected)", file=src, field=fld)
    return tuple((float(p[0]), float(p[1])) for p in pts)


def parse_workspace(data: Any, source: str | os.PathLike[str] | None = None) -> Workspace:
    """A Workspace from parsed JSON; StudioError naming the file and field on any problem."""
    src = Path(source) if source is not None else None
    d = _keys(data, {"format", "version", "support_plane", "bin", "roi_box", "roi_polygon_px",
                     "notes"}, src, "workspace")
    if d.get("format") != FORMAT:
        raise StudioError("not a workspace file", file=src, field="format", expected=FORMAT,
                          actual=d.get("format"))
    if d.get("version") != 1:
        raise StudioError("unsupported version", file=src, field="version", expected=1,
                          actual=d.get("version"))
    if "bin" in d and "roi_box" in d:
        raise StudioError("give either a bin or a region-of-interest box, not both", file=src,
                          field="roi_box")
    plane = _plane(d["support_plane"], src) if "support_plane" in d else None
    box = None
    if "bin" in d:
        box = _box(d["bin"], src, "bin", "T_camera_bin", "inner_size_m", True)
    elif "roi_box" in d:
        box = _box(d["roi_box"], src, "roi_box", "T_camera_box", "size_m", False)
    if plane is not None and box is not None:
        up = box.T_camera_box[:3, 2]
        if float(up @ np.asarray(plane.normal)) < math.cos(math.radians(45)):
            raise StudioError("contradictory: the box's z axis must point up along the support "
                              "plane normal (within 45 deg)", file=src, field="bin" if box.is_bin
                              else "roi_box")
    poly = _polygon(d["roi_polygon_px"], src) if "roi_polygon_px" in d else None
    notes = d.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(x, str) for x in notes):
        raise StudioError("must be a list of strings", file=src, field="notes")
    return Workspace(plane, box, poly, str(src) if src else "memory", tuple(notes))


def read_workspace(path: str | os.PathLike[str]) -> Workspace:
    """Read and validate a workspace.json file."""
    p = Path(path)
    return parse_workspace(read_json_object(p, MAX_FILE_BYTES, "a workspace"), p)


def workspace_to_dict(ws: Workspace) -> dict[str, Any]:
    """The JSON mapping of a workspace (the file format above)."""
    out: dict[str, Any] = {"format": FORMAT, "version": 1}
    if ws.plane is not None:
        out["support_plane"] = {"normal": list(ws.plane.normal), "d": ws.plane.d}
    if ws.box is not None:
        T = [[float(x) for x in row] for row in ws.box.T_camera_box]
        if ws.box.is_bin:
            out["bin"] = {"T_camera_bin": T, "inner_size_m": list(ws.box.size_m),
                          "wall_thickness_m": ws.box.wall_thickness_m}
        else:
            out["roi_box"] = {"T_camera_box": T, "size_m": list(ws.box.size_m)}
    if ws.polygon_px is not None:
        out["roi_polygon_px"] = [list(p) for p in ws.polygon_px]
    if ws.notes:
        out["notes"] = list(ws.notes)
    return out


def save_workspace(ws: Workspace, path: str | os.PathLike[str]) -> Path:
    """Write ``ws`` to ``path`` atomically, keeping the previous file as ``<path>.bak``."""
    text = json.dumps(workspace_to_dict(ws), indent=2) + "\n"
    parse_workspace(json.loads(text), path)  # never write a file that would not load
    return atomic_write_text(path, text, keep_backup=True)
