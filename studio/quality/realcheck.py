"""Real scenes in the training loop: how many grasps a quality source finds on real camera
scenes, and how many of them land on objects.

Object truth per scene: ``instances.png`` (> 0) where present, else depth background
subtraction against ``background_depth.png`` (15 mm, as the labels); scenes with neither count
grasps only. With ``instances.png`` the report also counts the objects that hold a grasp and
gives the figures of ``studio eval --real`` (:mod:`studio.real_scenes`). The
full default pipeline runs (shipped gripper library, collision check), so the figures are those
a user sees. These scenes are never trained on.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..scene_io import find_scenes, load_scene
from .labels import LabelParams, object_mask

__all__ = ["real_scene_report", "real_score"]


#: Object truth for the check: every instance counts (nothing left out as occluded or
#: unmeasured), background subtraction with the analytic Q's 15 mm and 5 px.
_TRUTH = LabelParams(exclude_occluded=False, max_unmeasured_fraction=1.0,
                     background_threshold_m=0.015, background_margin_px=5)


def _object_truth(scene, prep) -> tuple[np.ndarray | None, str]:
    """Object pixels (H, W) of a scene and where they come from ("none": no truth)."""
    if scene.instances is None and scene.background_depth_m is None:
        return None, "none"
    return object_mask(scene, prep, _TRUTH)


def real_scene_report(source: Any, scenes: Sequence[str | Path]) -> dict[str, dict[str, Any]]:
    """Per scene folder name: grasps found with ``source`` and how many lie on objects."""
    from ..footprints import load_library
    from ..pipeline import DetectParams, match_and_pose, prepare

    grippers = load_library()
    params = DetectParams()
    out: dict[str, dict[str, Any]] = {}
    for path in find_scenes([str(p) for p in scenes]):
        scene = load_scene(path)
        prepared = prepare(scene, params, quality_source=source)
        det = match_and_pose(prepared, grippers, params)
        truth, kind = _object_truth(prepared.scene, prepared.prep)
        on = None
        if truth is not None:
            on = int(sum(bool(truth[g.pixel[1], g.pixel[0]]) for g in det.grasps))
        out[path.name] = {"grasps": len(det.grasps), "on_objects": on, "truth": kind,
                          **_objects_reached(prepared.scene.instances, det.grasps),
                          **_mask_figures(det)}
    return out


def _mask_figures(det: Any) -> dict[str, float]:
    """With an instance mask, the figures of ``studio eval --real`` (studio.real_scenes): the
    share of grasps within 2 px of an object, Multi and the workspace's keep shares."""
    from ..real_scenes import real_scene_result

    r = real_scene_result(det)
    if r is None:
        return {}
    return {"on_objects_share": r.on_objects_share, "multi": r.multi,
            "kept_objects": r.kept_objects, "kept_other": r.kept_other}


def _objects_reached(instances: np.ndarray | None, grasps: Sequence[Any]) -> dict[str, int | None]:
    """With an instance mask: its objects (ids > 0) and how many of them hold at least one grasp
    (the share of objects a detection reaches); None for both without one."""
    if instances is None:
        return {"objects": None, "objects_reached": None}
    ids = {int(instances[g.pixel[1], g.pixel[0]]) for g in grasps} - {0}
    return {"objects": int(np.count_nonzero(np.unique(instances))),
            "objects_reached": len(ids)}


def real_score(report: dict[str, dict[str, Any]], baseline: dict[str, dict[str, Any]]) -> float:
    """One figure for checkpoint selection (0..1): the mean over scenes with object truth of
    min(1, grasps / baseline grasps), times the share of all their grasps on objects."""
    ratios, on, total = [], 0, 0
    for name, r in report.items():
        if r["on_objects"] is None:
            continue
        base = max(1, baseline.get(name, {}).get("grasps", 1))
        ratios.append(min(1.0, r["grasps"] / base))
        on += r["on_objects"]
        total += r["grasps"]
    if not ratios:
        return float("nan")
    return float(np.mean(ratios)) * (on / total if total else 0.0)
