"""BOP benchmark scenes -> scene folders.

A BOP scene folder holds ``scene_camera.json`` ({image id: {"cam_K": 9 numbers, "depth_scale":
mm per unit, optional "cam_R_w2c", "cam_t_w2c" (mm)}}), ``depth/<id:06d>.png``, ``rgb/`` or
``gray/`` (png, jpg or tif) and optionally ``mask_visib/<id:06d>_<gt:06d>.png`` (the visible part
of each annotated object: instance id gt + 1 in instances.png). The world-to-camera pose, when
present, is kept inverted as T_base_camera (base = the BOP world). SRC is one scene folder or
a split folder of them (``test/000001``, ...).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..errors import StudioError
from ..scene_io import Scene
from .common import ConvertOptions, SceneSource, checked_pose, matrix_intrinsics, select_frames
from .files import first_existing, read_color_file, read_depth_file, read_label_file

__all__ = ["looks_like", "open_bop_source"]

_MAX_JSON_BYTES = 64 * 1024 * 1024


def _scene_dirs(src: Path) -> list[Path]:
    """``src`` if it is a BOP scene, else its child scene folders (sorted)."""
    if (src / "scene_camera.json").is_file():
        return [src]
    return sorted(p for p in src.iterdir() if (p / "scene_camera.json").is_file()) \
        if src.is_dir() else []


def looks_like(src: Path) -> bool:
    """Whether ``src`` is a BOP scene or a folder of BOP scenes."""
    return bool(_scene_dirs(src))


def _read_json(path: Path) -> dict[str, Any]:
    """A BOP JSON file (an object keyed by image id)."""
    if path.stat().st_size > _MAX_JSON_BYTES:
        raise StudioError("file too large", file=path, expected=f"<= {_MAX_JSON_BYTES} bytes")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StudioError(f"invalid JSON: {exc}", file=path) from None
    if not isinstance(data, dict):
        raise StudioError("must be an object keyed by image id", file=path)
    return data


def _image(folder: Path, im: int) -> Path | None:
    """``folder/<im:06d>.{png,jpg,tif}`` if any exists."""
    return first_existing(*(folder / f"{im:06d}.{ext}" for ext in ("png", "jpg", "jpeg", "tif")))


def _instances(scene: Path, im: int, shape: tuple[int, int]) -> np.ndarray | None:
    """Instance ids from mask_visib/<im>_<gt>.png (gt + 1; 0 = background), or None."""
    masks = sorted((scene / "mask_visib").glob(f"{im:06d}_*.png"))
    if not masks:
        return None
    inst = np.zeros(shape, np.int32)
    for m in masks:
        gt = m.stem.split("_")[-1]
        if not gt.isdigit():
            continue
        inst[read_label_file(m, shape) > 0] = int(gt) + 1
    return inst


def _pose(cam: dict[str, Any], src: Path, notes: list[str]) -> list[list[float]] | None:
    """T_base_camera from cam_R_w2c / cam_t_w2c (mm), or None."""
    if "cam_R_w2c" not in cam or "cam_t_w2c" not in cam:
        return None
    try:
        R = np.asarray(cam["cam_R_w2c"], np.float64).reshape(3, 3)
        t = np.asarray(cam["cam_t_w2c"], np.float64).reshape(3) / 1000.0
    except (TypeError, ValueError):
        notes.append(f"{src}: cam_R_w2c / cam_t_w2c are not 3x3 / 3 numbers: pose left out")
        return None
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R.T, -R.T @ t
    return checked_pose(T, src, notes)


def _frame(scene: Path, im: int, cam: dict[str, Any], opts: ConvertOptions,
           notes: list[str]) -> Scene:
    """One BOP image as a Scene."""
    cam_file = scene / "scene_camera.json"
    scale = cam.get("depth_scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not \
            (math.isfinite(scale) and scale > 0):
        raise StudioError("depth_scale must be a positive number (mm per unit)", file=cam_file,
                          field=f"{im}.depth_scale", actual=scale)
    depth_file = _image(scene / "depth", im)
    if depth_file is None:
        raise StudioError("missing depth image", file=scene / "depth" / f"{im:06d}.png")
    depth = read_depth_file(depth_file, opts.depth_unit_m or scale * 1e-3)
    if opts.intrinsics is not None:
        intr = opts.intrinsics
    elif "cam_K" in cam:
        intr = matrix_intrinsics(cam["cam_K"], file=cam_file, field=f"{im}.cam_K")
    else:
        raise StudioError("missing required key", file=cam_file, field=f"{im}.cam_K")
    color_file = _image(scene / "rgb", im) or _image(scene / "gray", im)
    meta: dict[str, Any] = {"camera": "BOP", "license": "", "source": f"BOP {scene.name}/{im:06d}",
                            "description": "BOP scene image"}
    pose = _pose(cam, cam_file, notes)
    if pose is not None:
        meta["T_base_camera"] = pose
    return Scene(depth_m=depth, intrinsics=intr, meta=meta,
                 color=read_color_file(color_file, depth.shape) if color_file else None,
                 instances=_instances(scene, im, depth.shape))


def _image_ids(cams: dict[str, Any], path: Path) -> list[tuple[int, str]]:
    """The image ids of scene_camera.json with their keys, sorted."""
    try:
        return sorted((int(k), k) for k in cams)
    except ValueError:
        raise StudioError("keys must be image ids (integers)", file=path,
                          actual=list(cams)[:5]) from None


def open_bop_source(src: Path, opts: ConvertOptions) -> SceneSource:
    """Plan a BOP conversion: every image of every scene folder."""
    jobs: list[tuple[Path, int, dict[str, Any]]] = []
    for scene in _scene_dirs(src):
        path = scene / "scene_camera.json"
        cams = _read_json(path)
        for im, key in _image_ids(cams, path):
            if not isinstance(cams[key], dict):
                raise StudioError("must be an object", file=path, field=key)
            jobs.append((scene, im, cams[key]))
    if not jobs:
        raise StudioError("no BOP images found", file=src, expected="scene_camera.json entries")
    keep = [jobs[i] for i in select_frames(len(jobs), opts)]
    notes: list[str] = []

    def scenes() -> Iterator[tuple[str, Scene]]:
        for scene, im, cam in keep:
            yield f"{scene.name}_{im:06d}", _frame(scene, im, cam, opts, notes)

    return SceneSource("bop", [f"{s.name}_{im:06d}" for s, im, _ in keep], scenes, notes)
