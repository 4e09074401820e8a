"""The whole pipeline as one call: scene -> pre-processing -> geometry -> Q -> matching -> grasps.

:func:`prepare` runs the scene-dependent stages once (the dashboard reuses its result for every
footprint edit); :func:`match_and_pose` runs the footprint-dependent ones; :func:`detect` both.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import StudioError
from .fileio import atomic_write_text
from .footprints import Footprint, Gripper, load_library
from .geometry import Geometry, compute_geometry, px_per_mm_at
from .matching import MatchParams, MatchResult, match_footprints
from .collision import (CLEARANCE_CAP_MM, CollisionParams, check_collisions, confirm_collision,
                        nearest_depth)
from .frames import add_frames, scene_pose
from .payload_scene import payload_grasps
from .poses import CollisionCheck, CollisionConfirm, Grasp, PoseParams, grasps_from_matches
from .preprocessing import Preprocessed, coverage_note, preprocess_depth
from .quality import QualityInputs, get_quality_source
from .quality.analytic import TRANSFER_HINT, transfer_check
from .scene_io import Scene, load_scene, validate_scene
from .sensor_noise import depth_noise_m, noise_adapted, noise_adapted_poses
from .threads import blas_single_threaded
from .params import DetectParams
from .workspace import Workspace, resolve_workspace

__all__ = ["DetectParams", "Prepared", "Detection", "prepare", "match_params", "match_and_pose", "detect",
           "footprints_of", "collision_checker", "pose_grasps", "base_pose", "own_scale_focal",
           "pose_params", "footprint_scale"]

@dataclass
class Prepared:
    """Scene-dependent results: pre-processed depth, geometry and the quality map Q."""

    scene: Scene
    prep: Preprocessed
    geometry: Geometry
    quality: np.ndarray
    """Q (H, W) float32 in [0, 1]."""
    quality_source: str
    messages: list[str] = field(default_factory=list)
    timings_ms: dict[str, float] = field(default_factory=dict)
    resize_factor: float = 1.0
    """Working size / captured size (1 unless ``max_side_px`` resampled the scene)."""
    workspace: Workspace = field(default_factory=Workspace)
    """The scene's workspace (file or estimate); Q is 0 outside it."""
    workspace_mask: np.ndarray | None = None
    depth_noise_m: float = 0.0
    """Measured axial depth noise (robust sigma, metres; :func:`sensor_noise.depth_noise_m`)."""
    """Pixels inside the workspace and off the support surface (bool), None without one."""

    @property
    def px_per_mm(self) -> float:
        """Automatic footprint scale fx / working depth (pixels per mm)."""
        return self.geometry.px_per_mm


@dataclass
class Detection:
    """The output of :func:`detect`: grasps plus every intermediate map."""

    grasps: list[Grasp]
    prepared: Prepared
    match: MatchResult
    params: DetectParams
    timings_ms: dict[str, float] = field(default_factory=dict)
    rejected: list[Grasp] = field(default_factory=list)
    """Candidates dropped by the collision check (each replaced by the next best)."""

    @property
    def messages(self) -> list[str]:
        """Notes on what the pipeline chose (quality source, fallbacks)."""
        return self.prepared.messages

    def to_json(self) -> list[dict[str, Any]]:
        """The grasp list (README: Detect grasps; sorted by score)."""
        return [g.to_dict() for g in self.grasps]

    def write_json(self, path: str | os.PathLike[str]) -> Path:
        """Write the grasp list to ``path`` atomically."""
        return atomic_write_text(path, json.dumps(self.to_json(), indent=2) + "\n")


def _fit_size(scene: Scene, max_side_px: int | None) -> Scene:
    """The scene resampled so that its longer side is at most ``max_side_px``."""
    if max_side_px is None:
        return scene
    h, w = scene.shape
    f = max_side_px / max(h, w)
    if f >= 1:
        return scene
    return scene.resized(max(1, round(w * f)), max(1, round(h * f)))


@blas_single_threaded
def prepare(scene: Scene, params: DetectParams = DetectParams(), quality_source=None,
            workspace: Workspace | None = None) -> Prepared:
    """Pre-process depth, compute geometry and Q for a scene (footprint independent).

    ``workspace`` (e.g. one edited in the dashboard) is used as given instead of resolving
    ``params.workspace`` / ``params.workspace_file``; an empty one restricts nothing.
    """
    t0 = time.perf_counter()
    validate_scene(scene)
    captured_w = scene.shape[1]
    scene = _fit_size(scene, params.max_side_px)
    try:
        prep = preprocess_depth(scene.depth_m, params.preprocess)
    except StudioError as exc:  # name the depth file of a scene read from a folder
        if exc.file is None and scene.path is not None:
            raise exc.with_file(scene.path / "depth.png") from exc
        raise
    t1 = time.perf_counter()
    noise_m = depth_noise_m(prep.depth_m, prep.measured)
    geo_params = noise_adapted(params.geometry, noise_m)
    geometry = compute_geometry(prep.depth_m, scene.intrinsics, prep.working_depth_m, geo_params)
    t2 = time.perf_counter()
    messages = []
    sparse = coverage_note(prep)
    if sparse:
        messages.append(sparse)
    if geo_params is not params.geometry:
        messages.append(f"geometry: depth noise {noise_m * 1e3:.1f} mm: normals smoothed "
                        f"over {geo_params.smooth_mm:.1f} mm, S_Std over "
                        f"{geo_params.std_window_mm:.0f} mm")
    trusted = prep.trusted
    ws = workspace if workspace is not None else resolve_workspace(
        scene, geometry.points_m, geometry.normals, trusted, params.workspace,
        params.workspace_file, noise_m)
    ws_mask = None if ws.empty else ws.mask(geometry.points_m, geometry.normals, trusted,
                                            params.region, scene.shape[1] / captured_w,
                                            scene.background_depth_m)
    if not ws.empty:
        messages.append(f"workspace: {ws.source}" + (f" ({'; '.join(ws.notes)})" if ws.notes
                                                     else ""))
    t2b = time.perf_counter()
    if quality_source is None:
        quality_source, msg = get_quality_source(params.quality, params.checkpoint,
                                                 params.adapt_norm)
        messages.append(msg)
    inputs = QualityInputs(scene, prep, geometry, ws_mask, ws.plane)
    q = np.asarray(quality_source.predict(inputs), np.float32)
    if q.shape != scene.shape:
        raise StudioError("quality source returned a map of the wrong size", field="quality",
                          expected=scene.shape, actual=q.shape)
    q = np.clip(np.nan_to_num(q), 0, 1)
    if ws_mask is not None:
        q = q * ws_mask
    steep = ws.too_steep(geometry.normals, params.region, geometry.points_m)
    if steep is not None:
        q[steep] = 0.0
    name = quality_source.name
    if name == "network":
        q, name, note = _fuse(q, inputs, params, steep)
        if note:
            messages.append(note)
    t3 = time.perf_counter()
    return Prepared(scene, prep, geometry, q, name,
                    messages, {"preprocess": (t1 - t0) * 1e3, "geometry": (t2 - t1) * 1e3,
                               "workspace": (t2b - t2) * 1e3, "quality": (t3 - t2b) * 1e3},
                    scene.shape[1] / captured_w, ws, ws_mask, noise_m)


def _fuse(q: np.ndarray, inputs: QualityInputs, params: DetectParams,
          steep: np.ndarray | None) -> tuple[np.ndarray, str, str | None]:
    """The network's Q after the transfer check, its source name and a note.

    Where the network marks far less of the view graspable than the analytic Q (a camera or
    cell unlike its training data: :func:`~studio.quality.analytic.transfer_check`),
    ``quality auto`` fuses the two where the network sees objects at all (Q >=
    :data:`FUSE_GATE`): there the larger counts, so the objects it marks just under the
    threshold get the analytic Q's flatness while the table, walls and rims it leaves at 0
    stay 0. Elsewhere, and always with ``quality network``, the network's Q is kept (on scenes
    like its training data it declines buried objects that the analytic Q would pick)."""
    note, qa = transfer_check(q, inputs, params.poses.cluster_quality,
                              params.poses.min_cluster_area_mm2)
    if note is None:
        return q, "network", None
    if params.quality != "auto" or qa is None:
        return q, "network", note + TRANSFER_HINT
    fused = np.where(q >= FUSE_GATE, np.maximum(q, qa.astype(np.float32)), q)
    if steep is not None:
        fused[steep] = 0.0
    return fused, FUSED_SOURCE, note + (
        f"; --quality auto fuses the analytic Q where the network sees objects ({FUSED_SOURCE})")


#: Source name of the network's Q fused with the analytic Q (``quality auto``).
FUSED_SOURCE = "network+analytic"
#: The analytic Q joins the network's where the network's Q is at least this.
FUSE_GATE = 0.25


def footprints_of(grippers: Sequence[Gripper | Footprint]) -> list[Footprint]:
    """Every footprint (gripper x activation group) of a list of grippers or footprints."""
    out: list[Footprint] = []
    for g in grippers:
        out.extend(g.footprints() if isinstance(g, Gripper) else [g])
    if not out:
        raise StudioError("no grippers given", field="grippers")
    return out


#: Fewest graspable pixels whose depth sets the automatic footprint scale (else: all pixels).
MIN_GRASPABLE_PX = 50


def footprint_scale(prepared: Prepared, q_min: float) -> float:
    """Automatic footprint scale (px per mm, working resolution): f / z at the median depth of
    the graspable pixels (Q >= ``q_min``, measured), where the grasps land (object tops, not
    the floor); with fewer than :data:`MIN_GRASPABLE_PX` of them, the working depth's scale
    (median of all measured depth)."""
    sel = (prepared.quality >= q_min) & prepared.prep.measured
    if int(sel.sum()) < MIN_GRASPABLE_PX:
        return prepared.px_per_mm
    z = float(np.median(prepared.geometry.points_m[..., 2][sel]))
    if not (np.isfinite(z) and z > 0):
        return prepared.px_per_mm
    return px_per_mm_at(prepared.scene.intrinsics, z)


def match_params(prepared: Prepared, params: DetectParams) -> MatchParams:
    """``params.match`` with the scale of a prepared scene (:func:`footprint_scale` unless
    overridden)."""
    mp = params.match
    if mp.px_per_mm is None:
        scale = footprint_scale(prepared, params.poses.cluster_quality)
    else:  # the override is given at the captured resolution
        scale = mp.px_per_mm * prepared.resize_factor
    return dataclasses.replace(mp, px_per_mm=float(scale))


@blas_single_threaded
def match_and_pose(
    prepared: Prepared, grippers: Sequence[Gripper | Footprint], params: DetectParams = DetectParams()
) -> Detection:
    """Footprint matching and pixel-to-pose on a prepared scene."""
    t0 = time.perf_counter()
    mp = match_params(prepared, params)
    match = match_footprints(prepared.quality, prepared.geometry.normals, footprints_of(grippers), mp)
    t1 = time.perf_counter()
    grasps, rejected = pose_grasps(prepared, match, params)
    t2 = time.perf_counter()
    timings = dict(prepared.timings_ms)
    timings.update({"matching": (t1 - t0) * 1e3, "poses": (t2 - t1) * 1e3})
    return Detection(grasps, prepared, match, params, timings, rejected)


def pose_grasps(prepared: Prepared, match: MatchResult,
                params: DetectParams) -> tuple[list[Grasp], list[Grasp]]:
    """Pixel to pose with the collision check: (grasps best first, rejected candidates)."""
    rejected: list[Grasp] = []
    cp = params.collision
    check = collision_checker(prepared, cp) if cp.collision_check else None
    poses = pose_params(prepared, params)
    confirm = collision_confirmer(prepared, cp) if cp.collision_check and cp.ray_check else None
    grasps = grasps_from_matches(match, prepared.quality, prepared.geometry.points_m,
                                 prepared.geometry.normals, prepared.prep.measured, poses,
                                 check, cp.candidates_per_area, rejected, confirm,
                                 own_scale_focal(prepared, params))
    T_base_camera = base_pose(prepared.scene, params)
    add_frames(grasps + rejected, T_base_camera, cp.approach_mm)
    grasps = payload_grasps(grasps, prepared, match, params, T_base_camera, poses.depth_step_mm,
                            check, confirm, own_scale_focal(prepared, params))
    return grasps, rejected


def pose_params(prepared: Prepared, params: DetectParams) -> PoseParams:
    """``params.poses`` for this scene: its depth step widened with the measured noise when
    ``adapt_to_noise`` is on."""
    if params.geometry.adapt_to_noise:
        return noise_adapted_poses(params.poses, prepared.depth_noise_m)
    return params.poses


def own_scale_focal(prepared: Prepared, params: DetectParams) -> float | None:
    """Focal length (px, working resolution; the mean of fx and fy, as the working scale) for
    scoring each grasp at its own depth; None when ``own_depth_scale`` is off or an explicit
    ``px_per_mm`` fixes the scale."""
    if not params.poses.own_depth_scale or params.match.px_per_mm is not None:
        return None
    intr = prepared.scene.intrinsics
    return 0.5 * (float(intr.fx) + float(intr.fy))


def base_pose(scene: Scene, params: DetectParams) -> np.ndarray | None:
    """T_base_camera (4x4, metres): the parameter, else the scene.json field, else None."""
    if params.T_base_camera is not None:
        return np.array(params.T_base_camera, np.float64)
    return scene_pose(scene)


def collision_checker(prepared: Prepared, params: CollisionParams) -> CollisionCheck:
    """The collision check of a prepared scene: grasps -> (collision_free, clearance_mm)."""
    geo = prepared.geometry

    def check(grasps: list[Grasp]) -> tuple[np.ndarray, np.ndarray]:
        pos = np.array([g.position for g in grasps], np.float64)
        rot = np.stack([g.rotation for g in grasps])
        fps = [g.footprint for g in grasps]
        if any(f is None for f in fps):
            raise StudioError("grasp without a footprint cannot be checked", field="grasps")
        return check_collisions(pos, rot, fps, geo.points_m, prepared.prep.measured,
                                prepared.scene.intrinsics,
                                None if prepared.workspace.empty else prepared.workspace, params,
                                noise_m=prepared.depth_noise_m)

    return check


def collision_confirmer(prepared: Prepared, params: CollisionParams) -> CollisionConfirm:
    """The exact per-pixel test of a prepared scene: grasp -> (collision_free, gap_mm)."""
    depth: list[np.ndarray] = []  # made on first use: most frames ask only a few grasps

    def confirm(g: Grasp) -> tuple[bool, float]:
        if g.footprint is None:
            raise StudioError("grasp without a footprint cannot be checked", field="grasps")
        if not depth:
            depth.append(nearest_depth(prepared.geometry.points_m[..., 2]))
        known = CLEARANCE_CAP_MM if g.clearance_mm is None else g.clearance_mm
        return confirm_collision(np.asarray(g.position), g.rotation, g.footprint, depth[0],
                                 prepared.scene.intrinsics, params, prepared.depth_noise_m, known)

    return confirm


def detect(
    scene: Scene | str | os.PathLike[str],
    grippers: Sequence[Gripper | Footprint] | str | os.PathLike[str] | None = None,
    params: DetectParams | None = None,
    **overrides: Any,
) -> Detection:
    """Grasps for a scene (object or folder) with grippers (list, folder/file, or the library).

    Keyword overrides name any :class:`DetectParams` field or nested field, e.g.
    ``detect(path, top_k=5, quality="analytic", per_cup=True)`` (``poses.top_k``,
    ``match.per_cup``); every value is validated before any work is done.
    """
    p = (params or DetectParams()).replace(**overrides) if overrides else (params or DetectParams())
    p.validate()
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    if grippers is None or isinstance(grippers, (str, os.PathLike)):
        grippers = load_library(grippers)
    t0 = time.perf_counter()
    det = match_and_pose(prepare(sc, p), grippers, p)
    det.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
    return det


