"""Real-scene evaluation: how a detection does on camera scenes with object masks but no
ground-truth quality.

Per scene with ``instances.png`` (0 = not an object, 1..N one id per object), at the working
resolution of the detection:

- **grasps** returned, and **on objects**: the share whose pixel lies on an object, the mask
  dilated by :data:`ON_OBJECT_DILATION_PX` pixels (hand-drawn masks are a few pixels off);
- **Objects reached**: objects holding at least one grasp, of all objects in the mask;
- **Multi**: grasps per reached object;
- **workspace keeps objects / other**: of the measured pixels (valid depth) on objects, and of
  the other measured pixels (table, bin, walls, room), the shares inside the workspace mask
  (Q is 0 outside it). Without a workspace both are 100 %.

:func:`evaluate_real` runs the full default pipeline (shipped gripper library, collision check),
so the figures are what a user sees; :func:`real_table` prints them per scene and as means by
camera. The same figures serve the training log (``studio train --real-scenes``).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import cv2
import numpy as np

from .scene_io import find_scenes, load_scene

__all__ = ["ON_OBJECT_DILATION_PX", "RealSceneResult", "real_scene_result", "evaluate_real",
           "camera_means", "real_table"]

#: Grasps within this many pixels of an object mask count as on it (masks are drawn +-5 px).
ON_OBJECT_DILATION_PX = 2


@dataclass(frozen=True)
class RealSceneResult:
    """The figures of one detection on one masked real scene."""

    scene: str
    camera: str
    """The camera named in scene.json, or for synthetic scenes their scene type (the group
    of the means)."""
    grasps: int
    on_objects: int
    objects: int
    objects_reached: int
    kept_objects: float
    """Share (0..1) of the measured object pixels inside the workspace mask."""
    kept_other: float
    """Share (0..1) of the other measured pixels inside the workspace mask."""
    quality_source: str = ""

    @property
    def on_objects_share(self) -> float:
        """Share (0..1) of the grasps on an object; NaN without grasps."""
        return self.on_objects / self.grasps if self.grasps else float("nan")

    @property
    def reached_share(self) -> float:
        """Share (0..1) of the objects with a grasp; NaN without objects."""
        return self.objects_reached / self.objects if self.objects else float("nan")

    @property
    def multi(self) -> float:
        """Grasps on objects per reached object; NaN when none is reached."""
        return self.on_objects / self.objects_reached if self.objects_reached else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """The fields and the derived shares, for JSON."""
        return dict(asdict(self), on_objects_share=self.on_objects_share,
                    reached_share=self.reached_share, multi=self.multi)


def _dilated_ids(instances: np.ndarray, px: int) -> np.ndarray:
    """Instance ids grown by ``px`` pixels into the background (objects keep their own ids)."""
    if px <= 0:
        return instances
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
    grown = cv2.dilate(instances.astype(np.float32), k).astype(instances.dtype)
    return np.where(instances > 0, instances, grown)


def allowed_region(prepared: Any) -> np.ndarray:
    """Pixels (H, W bool) that the workspace keeps: its mask, or every pixel without one."""
    if prepared.workspace_mask is None:
        return np.ones(prepared.scene.shape, bool)
    return np.asarray(prepared.workspace_mask, bool)


def _group(meta: dict[str, Any]) -> str:
    """The group a scene's figures are averaged in: its camera, or for a synthetic scene
    (a ``synth`` record in scene.json) "synthetic TYPE" (the close-range slice its own)."""
    synth = meta.get("synth")
    if not isinstance(synth, dict) or "scene_type" not in synth:
        return str(meta.get("camera", "unknown"))
    kind = "closerange" if str(meta.get("category", "")).startswith("closerange") \
        else str(synth["scene_type"])
    return f"synthetic {kind}"


def real_scene_result(detection: Any) -> RealSceneResult | None:
    """The figures of a :class:`~studio.pipeline.Detection` on its scene; None without
    ``instances.png``."""
    prepared = detection.prepared
    scene = prepared.scene
    if scene.instances is None:
        return None
    ids = np.asarray(scene.instances)
    grown = _dilated_ids(ids, ON_OBJECT_DILATION_PX)
    h, w = ids.shape
    hit = [int(grown[min(max(g.pixel[1], 0), h - 1), min(max(g.pixel[0], 0), w - 1)])
           for g in detection.grasps]
    measured = prepared.prep.measured
    obj = (ids > 0) & measured
    other = (ids == 0) & measured
    keep = allowed_region(prepared)
    name = scene.path.name if scene.path is not None else "scene"
    return RealSceneResult(
        scene=name, camera=_group(scene.meta),
        grasps=len(detection.grasps), on_objects=sum(i > 0 for i in hit),
        objects=int(np.count_nonzero(np.unique(ids))),
        objects_reached=len(set(hit) - {0}),
        kept_objects=float(keep[obj].mean()) if obj.any() else float("nan"),
        kept_other=float(keep[other].mean()) if other.any() else float("nan"),
        quality_source=prepared.quality_source)


def evaluate_real(scenes: Sequence[str | Path], params: Any = None, quality_source: Any = None,
                  grippers: Any = None,
                  progress: Callable[[int, int, str], None] | None = None,
                  background: bool = True) -> list[RealSceneResult]:
    """Detect on every scene folder under ``scenes`` that has ``instances.png`` and return its
    figures (scenes without a mask are skipped); ``background=False`` ignores the scenes'
    empty-bin images (the workspace is then estimated from the scene alone)."""
    from .footprints import load_library
    from .pipeline import DetectParams, match_and_pose, prepare

    params = params or DetectParams()
    grippers = load_library() if grippers is None else grippers
    dirs = [d for d in find_scenes([str(s) for s in scenes], recursive=True)
            if (d / "instances.png").is_file()]
    out = []
    for i, d in enumerate(dirs):
        if progress is not None:
            progress(i, len(dirs), d.name)
        scene = load_scene(d)
        if not background:
            scene = replace(scene, background_depth_m=None)
        det = match_and_pose(prepare(scene, params, quality_source), grippers, params)
        res = real_scene_result(det)
        if res is not None:
            out.append(replace(res, scene=_label(d, dirs)))
    if progress is not None:
        progress(len(dirs), len(dirs), "")
    return out


def _label(d: Path, dirs: Sequence[Path]) -> str:
    """A scene's name in the table: its folder name, with its parent's if another scene has
    the same name."""
    return f"{d.parent.name}/{d.name}" if sum(x.name == d.name for x in dirs) > 1 else d.name


def _mean(values: Sequence[float]) -> float:
    """Mean of the finite values; NaN if there are none."""
    v = [x for x in values if np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def camera_means(results: Sequence[RealSceneResult]) -> dict[str, dict[str, float]]:
    """Per camera (and "all"): grasps per scene, on objects (pooled over the grasps), Objects
    reached (pooled over the objects), Multi, and the mean workspace shares."""
    groups: dict[str, list[RealSceneResult]] = defaultdict(list)
    for r in results:
        groups[r.camera].append(r)
    if len(groups) > 1 or not groups:
        groups["all"] = list(results)
    out = {}
    for cam, rs in groups.items():
        grasps = sum(r.grasps for r in rs)
        on = sum(r.on_objects for r in rs)
        reached = sum(r.objects_reached for r in rs)
        objects = sum(r.objects for r in rs)
        out[cam] = {"scenes": len(rs), "grasps": grasps / len(rs) if rs else float("nan"),
                    "on_objects": on / grasps if grasps else float("nan"),
                    "objects_reached": reached / objects if objects else float("nan"),
                    "multi": on / reached if reached else float("nan"),
                    "kept_objects": _mean([r.kept_objects for r in rs]),
                    "kept_other": _mean([r.kept_other for r in rs])}
    return out


def _pct(x: float) -> str:
    """A share as a whole percentage, '-' for NaN."""
    return "-" if not np.isfinite(x) else f"{100 * x:.0f}"


def real_table(results: Sequence[RealSceneResult], title: str = "Real scenes") -> str:
    """A Markdown table: one row per scene, then the means by camera."""
    head = ("| scene | camera | grasps | on obj % | objects reached | Multi | ws keeps obj % "
            "| ws keeps other % |\n|---|---|---|---|---|---|---|---|\n")
    rows = [f"| {r.scene} | {r.camera} | {r.grasps} | {_pct(r.on_objects_share)} | "
            f"{r.objects_reached}/{r.objects} | "
            + ("-" if not np.isfinite(r.multi) else f"{r.multi:.1f}")
            + f" | {_pct(r.kept_objects)} | {_pct(r.kept_other)} |" for r in results]
    means = camera_means(results)
    mrows = [f"| **mean** | {cam} ({m['scenes']:.0f}) | {m['grasps']:.1f} | "
             f"{_pct(m['on_objects'])} | {_pct(m['objects_reached'])} % | "
             + ("-" if not np.isfinite(m["multi"]) else f"{m['multi']:.1f}")
             + f" | {_pct(m['kept_objects'])} | {_pct(m['kept_other'])} |"
             for cam, m in means.items()]
    source = sorted({r.quality_source for r in results if r.quality_source})
    note = (f"{len(results)} scenes with instances.png; Q: {', '.join(source) or '-'}. "
            f"On obj: grasps on an object (mask dilated by {ON_OBJECT_DILATION_PX} px); objects "
            "reached: objects with a grasp; Multi: grasps per reached object; ws keeps: measured "
            "object / other pixels inside the workspace mask (Q is 0 outside it). Means pool "
            "grasps and objects over the camera's scenes.")
    return f"## {title}\n\n{note}\n\n" + head + "\n".join(rows + mrows) + "\n"
