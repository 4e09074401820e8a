"""Which workspace a scene gets: its file, the cell's file, or the automatic estimate (from the
empty-bin image when the scene has one, else from the scene itself)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import StudioError
from ..geometry import compute_geometry
from ..params.detect import WORKSPACE_MODES
from ..preprocessing import preprocess_depth, same_depth_image
from ..scene_io import Intrinsics, Scene
from .estimate import estimate_workspace
from .io import find_workspace_file, read_workspace
from .model import Workspace

__all__ = ["WORKSPACE_MODES", "resolve_workspace", "empty_bin_workspace"]


def resolve_workspace(scene: Scene, points_m: np.ndarray, normals: np.ndarray,
                      trusted: np.ndarray, mode: str = "auto",
                      file: str | Path | None = None, noise_m: float = 0.0) -> Workspace:
    """The workspace of ``scene`` (cloud and normals at the working resolution, camera frame;
    ``noise_m`` the measured depth noise, m)."""
    if mode not in WORKSPACE_MODES:
        raise StudioError("unknown workspace mode", field="workspace",
                          expected=" | ".join(WORKSPACE_MODES), actual=mode)
    if mode == "off":
        return Workspace(source="none")
    path = Path(file) if file is not None else find_workspace_file(scene.path)
    if path is not None:
        if not path.is_file():
            raise StudioError("workspace file not found", file=path, field="workspace_file")
        return read_workspace(path)
    if mode == "file":
        raise StudioError("no workspace.json beside the scene or in its folder",
                          file=scene.path, field="workspace")
    if scene.background_depth_m is not None:
        return empty_bin_workspace(scene.background_depth_m, scene.intrinsics)
    return estimate_workspace(points_m, normals, trusted, scene.intrinsics, noise_m=noise_m)


#: The last empty-bin image estimated and its workspace: a cell compares every frame with the
#: same one (the estimate costs tens of milliseconds).
_last_empty: list[tuple[np.ndarray, Intrinsics, Workspace]] = []


def empty_bin_workspace(background_m: np.ndarray, intrinsics: Intrinsics) -> Workspace:
    """The workspace estimated from an empty-bin image (depth in metres, 0 = no measurement):
    the bin's floor and walls where it is empty, so nothing outside the bin is grasped; the
    whole view (no restriction) when the image holds no usable depth."""
    last = _last_empty[0] if _last_empty else None
    if last is not None and last[1] == intrinsics and last[0].shape == background_m.shape \
            and same_depth_image(last[0], background_m):
        return last[2]
    try:
        prep = preprocess_depth(background_m)
        geo = compute_geometry(prep.depth_m, intrinsics, prep.working_depth_m)
    except StudioError:
        ws = Workspace(source="none")
    else:
        est = estimate_workspace(geo.points_m, geo.normals, prep.trusted, intrinsics, empty=True)
        ws = Workspace(est.plane, est.box, None, "auto (empty-bin image)",
                       tuple(est.notes)) if not est.empty else Workspace(source="none")
    _last_empty[:] = [(np.array(background_m, copy=True), intrinsics, ws)]
    return ws
