"""GraspNet-1Billion / SuctionNet-1Billion scene layout -> scene folders.

``scenes/scene_XXXX/<camera>/`` (camera = ``realsense`` or ``kinect``) holds ``rgb/NNNN.png``,
``depth/NNNN.png`` (uint16, metres = value / factor_depth, 1000 unless ``meta/NNNN.mat`` says
otherwise), ``label/NNNN.png`` (object ids, 0 = background; kept as instances.png),
``camK.npy`` (3x3) and ``camera_poses.npy`` + ``cam0_wrt_table.npy`` (kept as T_base_camera,
base = the table). SRC may be the dataset root, its ``scenes/``, one ``scene_XXXX`` or one
camera folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..errors import StudioError
from ..scene_io import Scene
from .common import ConvertOptions, SceneSource, checked_pose, matrix_intrinsics, select_frames
from .files import first_existing, read_color_file, read_depth_file, read_label_file

__all__ = ["looks_like", "open_graspnet_source", "CAMERAS"]

CAMERAS = ("realsense", "kinect")


def _is_camera_dir(p: Path) -> bool:
    """A scene_XXXX/<camera> folder."""
    return p.name in CAMERAS and (p / "depth").is_dir()


def _scene_dirs(src: Path) -> list[Path]:
    """The scene_XXXX folders under ``src`` (itself, scenes/, or its children)."""
    if any(_is_camera_dir(src / c) for c in CAMERAS):
        return [src]
    base = src / "scenes" if (src / "scenes").is_dir() else src
    return sorted(p for p in base.glob("scene_*") if any(_is_camera_dir(p / c) for c in CAMERAS))


def looks_like(src: Path) -> bool:
    """Whether ``src`` is a GraspNet dataset root, scenes/ folder, scene or camera folder."""
    return _is_camera_dir(src) or bool(_scene_dirs(src))


def _camera_dirs(src: Path, camera: str | None) -> list[Path]:
    """The camera folders to convert (``camera`` or realsense first, else kinect)."""
    if _is_camera_dir(src):
        return [src]
    if camera is not None and camera not in CAMERAS:
        raise StudioError("unknown GraspNet camera", field="--camera", expected=CAMERAS,
                          actual=camera)
    out = []
    for scene in _scene_dirs(src):
        names = [camera] if camera else [c for c in CAMERAS if _is_camera_dir(scene / c)][:1]
        for c in names:
            if not _is_camera_dir(scene / c):
                raise StudioError(f"no {c} folder in this scene", file=scene, field="--camera")
            out.append(scene / c)
    return out


def _load_mat(path: Path) -> dict[str, Any]:
    """A GraspNet meta .mat (scipy), or {} when scipy is missing."""
    try:
        import scipy.io
    except ImportError:
        return {}
    try:
        return scipy.io.loadmat(str(path))
    except (OSError, ValueError) as exc:
        raise StudioError(f"cannot read meta file: {exc}", file=path) from None


def _npy(path: Path) -> np.ndarray | None:
    """A .npy array (no pickles), or None when the file is absent."""
    if not path.is_file():
        return None
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise StudioError(f"cannot read array: {exc}", file=path) from None


def _frame(cam: Path, frame: str, camK: np.ndarray | None, poses: np.ndarray | None,
           align: np.ndarray | None, opts: ConvertOptions, notes: list[str]) -> Scene:
    """One GraspNet frame as a Scene."""
    meta_file = first_existing(cam / "meta" / f"{frame}.mat")
    mat = _load_mat(meta_file) if meta_file else {}
    factor = float(np.asarray(mat.get("factor_depth", 1000.0)).reshape(-1)[0])
    depth = read_depth_file(cam / "depth" / f"{frame}.png", opts.depth_unit_m or 1.0 / factor)
    shape = depth.shape
    if opts.intrinsics is not None:
        intr = opts.intrinsics
    elif camK is not None:
        intr = matrix_intrinsics(camK, file=cam / "camK.npy")
    elif "intrinsic_matrix" in mat:
        intr = matrix_intrinsics(mat["intrinsic_matrix"], file=meta_file, field="intrinsic_matrix")
    else:
        raise StudioError("missing camera intrinsics (camK.npy or meta/*.mat)", file=cam)
    rgb = first_existing(cam / "rgb" / f"{frame}.png", cam / "rgb" / f"{frame}.jpg")
    label = first_existing(cam / "label" / f"{frame}.png")
    scene_name = cam.parent.name
    meta: dict[str, Any] = {"camera": f"GraspNet {cam.name}", "license": "",
                            "source": f"GraspNet {scene_name}/{cam.name}/{frame}",
                            "description": "GraspNet-1Billion scene frame"}
    i = int(frame) if frame.isdigit() else -1
    if poses is not None and align is not None and 0 <= i < len(poses):
        pose = checked_pose(np.asarray(align) @ np.asarray(poses[i]), cam / "camera_poses.npy",
                            notes)
        if pose is not None:
            meta["T_base_camera"] = pose
    return Scene(depth_m=depth, intrinsics=intr, meta=meta,
                 color=read_color_file(rgb, shape) if rgb else None,
                 instances=read_label_file(label, shape) if label else None)


def open_graspnet_source(src: Path, opts: ConvertOptions) -> SceneSource:
    """Plan a GraspNet conversion: every frame of every chosen camera folder."""
    cams = _camera_dirs(src, opts.camera)
    jobs = [(cam, p.stem) for cam in cams for p in sorted((cam / "depth").glob("*.png"))]
    if not jobs:
        raise StudioError("no GraspNet frames found", file=src,
                          expected="scenes/scene_XXXX/realsense|kinect/depth/*.png")
    keep = [jobs[i] for i in select_frames(len(jobs), opts)]
    notes: list[str] = []

    def scenes() -> Iterator[tuple[str, Scene]]:
        cache: dict[Path, tuple] = {}
        for cam, frame in keep:
            if cam not in cache:
                cache[cam] = (_npy(cam / "camK.npy"), _npy(cam / "camera_poses.npy"),
                              _npy(cam / "cam0_wrt_table.npy"))
            yield _name(cam, frame), _frame(cam, frame, *cache[cam], opts, notes)

    return SceneSource("graspnet", [_name(c, f) for c, f in keep], scenes, notes)


def _name(cam: Path, frame: str) -> str:
    """scene_XXXX_<camera>_NNNN."""
    return f"{cam.parent.name}_{cam.name}_{frame}"
