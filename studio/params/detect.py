"""Every parameter of :func:`studio.detect`: :class:`DetectParams` and the names it accepts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import StudioError
from .spec import Params, find_field, nested, param, replace_path
from .stages import (CollisionParams, GeometryParams, MatchParams, PoseParams, PreprocessParams,
                     WorkspaceParams)

__all__ = ["DetectParams", "QUALITY_SOURCES", "WORKSPACE_MODES", "WORKING_SIDE_PX",
           "MIN_SIDE_PX", "MAX_SIDE_PX"]

#: Quality sources: auto (the network if a checkpoint exists, else analytic), network, analytic.
QUALITY_SOURCES = ("auto", "network", "analytic")
#: auto = the scene's or cell's workspace.json, else none where the scene has an empty-bin
#: image (background subtraction decides), else the automatic estimate; estimate = that file,
#: else the estimate; file = a file is required; off = no workspace (README: Workspace).
WORKSPACE_MODES = ("auto", "estimate", "file", "off")
#: Smallest and largest working resolution (longer image side, pixels) of ``max_side_px``.
MIN_SIDE_PX, MAX_SIDE_PX = 32, 8192
#: Working resolution of the dashboard and its benchmarks (longer image side, pixels).
WORKING_SIDE_PX = 640
#: Most points of the cloud the dashboard sends to the browser by default (every k-th measured
#: pixel kept; a 640x480 working image has 307,200).
VIEW_MAX_POINTS = 300_000


@dataclass(frozen=True)
class DetectParams(Params):
    """Every parameter of :func:`detect`; each stage keeps its own dataclass.

    Any field, nested ones included, is set by name with :meth:`replace` (and as a keyword of
    :func:`studio.detect`): ``DetectParams().replace(top_k=5, edge_sigma=0.2)`` sets
    ``poses.top_k`` and ``match.edge_sigma``, and read by name too (``params.edge_sigma`` is
    ``params.match.edge_sigma``). Field names are unique across the stages.
    """

    quality: str = param("auto", "grasp-quality source: the network if a checkpoint exists "
                                 "(auto), or force one", choices=QUALITY_SOURCES)
    checkpoint: str | None = param(None, "quality network checkpoint; unset = the shipped one")
    adapt_norm: bool = param(False, "network Q: normalise each image's features by its own "
                                    "statistics (prediction-time batch norm) instead of the "
                                    "training data's; for cameras unlike the training data. On "
                                    "the synthetic benchmark it reaches more objects at lower "
                                    "Success (README)")
    max_side_px: int | None = param(None, "resample the scene so that its longer side is at most "
                                          "this many pixels; unset = as captured",
                                    lo=MIN_SIDE_PX, hi=MAX_SIDE_PX, unit="px", flag="--max-side")
    workspace: str = param(
        "auto", "workspace (support plane, bin or region; Q = 0 outside it and on the support): "
                "auto = workspace.json beside the scene or in its folder if present, else "
                "estimated: from the empty-bin image when the scene has one (its floor and "
                "walls: nothing outside the bin), else from the cloud; estimate = the same "
                "(kept for older commands); file = the file is required; off = none",
        choices=WORKSPACE_MODES)
    workspace_file: str | None = param(None, "workspace.json to use instead of the scene's own")
    preprocess: PreprocessParams = nested(PreprocessParams(), "depth pre-processing")
    geometry: GeometryParams = nested(GeometryParams(), "normals and S_Std")
    match: MatchParams = nested(MatchParams(), "footprint matching (scale, yaw step, penalty)")
    poses: PoseParams = nested(PoseParams(), "clustering and grasp selection")
    region: WorkspaceParams = nested(WorkspaceParams(), "margins of the workspace mask")
    collision: CollisionParams = nested(CollisionParams(), "collision check of the gripper body, "
                                                           "cups and approach")
    payload_kg: float | None = param(
        None, "mass the grasps must hold (kg; docs: Payload): grasps whose payload (static "
              "model, safety factor included) is below it are ranked after those that hold it; "
              "unset = payload-blind ranking", above=0.0, hi=10000.0, unit="kg")
    payload_strict: bool = param(False, "with payload_kg: drop the grasps that cannot hold it "
                                        "instead of ranking them last")
    T_base_camera: tuple[tuple[float, ...], ...] | None = param(
        None, "camera pose in the robot base frame (4x4 rows, metres; a matrix or {xyz, "
              "quaternion_xyzw} is accepted and checked); None = scene.json's field, if any")

    def __post_init__(self) -> None:
        """Check and freeze ``T_base_camera`` (any accepted form -> tuple of 4 rows)."""
        if self.T_base_camera is not None:
            from ..frames import pose_to_tuple

            object.__setattr__(self, "T_base_camera", pose_to_tuple(self.T_base_camera))

    def __getattr__(self, name: str) -> Any:
        """A nested field by its own name (``top_k`` = ``poses.top_k``); only called when normal
        lookup fails."""
        path = None if name.startswith("_") else find_field(type(self), name)
        if path is None or len(path) == 1:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value: Any = self
        for part in path:
            value = getattr(value, part)
        return value

    def replace(self, **overrides: Any) -> "DetectParams":
        """A copy with fields replaced; names of nested fields (``top_k``...) are found too."""
        out = self
        for k, v in overrides.items():
            path = find_field(type(self), k)
            if path is None:
                raise StudioError("unknown detection parameter", field=k)
            out = replace_path(out, path, v)
        return out
