"""Which workspace a scene gets: its file, the cell's file, or the automatic estimate."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import StudioError
from ..scene_io import Scene
from .estimate import estimate_workspace
from .io import find_workspace_file, read_workspace
from ..params.detect import WORKSPACE_MODES
from .model import Workspace

__all__ = ["WORKSPACE_MODES", "resolve_workspace"]



def resolve_workspace(scene: Scene, points_m: np.ndarray, normals: np.ndarray,
                      trusted: np.ndarray, mode: str = "auto",
                      file: str | Path | None = None) -> Workspace:
    """The workspace of ``scene`` (cloud and normals at the working resolution, camera frame)."""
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
    if mode == "auto" and scene.background_depth_m is not None:
        return Workspace(source="none")  # the empty-bin image tells objects apart better
    return estimate_workspace(points_m, normals, trusted, scene.intrinsics)
