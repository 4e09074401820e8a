"""Evaluation (paper Sec. VI-A, Table I): the top-20 grasps of each method against pixel-wise
ground truth quality and instance masks, per category (Simple / Typical / Complex).

Per scene, with GT quality G (0..1) and instance ids I (0 = bin):

* a grasp is *feasible* if G > 0 at every active cup centre and all cups lie on the same
  object (one id, not 0); its GT quality is the mean of G over its cup centres;
* Quality = mean GT quality of feasible grasps; Success = % feasible grasps;
* Objects = % of the scene's graspable objects (G > 0 somewhere; at most 20 per scene) with a
  feasible grasp; Multi = mean feasible grasps per grasped object; None = % scenes with no
  feasible grasp;
* for multi-cup grasps (>= 2 active cups): feasibility = % feasible; edge wrapping = % that
  span an edge: cups on different objects (or one on the bin), a cup-to-cup segment crossing
  another object or the bin, or, on one graspable object, some cups on graspable surface and
  others not (a cup over an edge or off the face). Cups all on an object with no graspable
  surface at all (buried, transparent) are infeasible but not counted as wrapping;
* On obj = % of grasps whose pixel lies on an object (instance id > 0);
* Payload (scenes whose objects have masses): whether the first grasp on each object holds its
  true mass at its true centre of mass, blind, ranked and strict (:mod:`studio.payload_eval`);
* Collide = % of grasps whose swept gripper intersects an exact scene mesh (bin, table, room
  or object; synthetic scenes only, see :mod:`studio.gt_collision` for the rule and its
  sampling bound); each method runs with the collision check on and, if asked, off.

Scenes of a scene type other than the original bin are their own category
``<scene type>:<category>`` (e.g. ``tabletop:typical``); named slices keep their label.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from .errors import StudioError
from .eval_methods import METHODS, UNCHECKED_METHODS
from .footprints import Gripper, load_library
from .gt_collision import GTMeshes, grasp_intersects, scene_meshes
from .payload_eval import (PayloadOutcome, PayloadTruth, gripper_payload_metrics, judge_payload,
                           payload_metrics, payload_report, scene_truth)
from .pipeline import (DetectParams, Prepared, match_and_pose, own_scale_focal, pose_grasps,
                       prepare)
from .poses import Grasp, grasps_top_pixels
from .quality import get_quality_source
from .scene_io import Scene, find_scenes, load_scene

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "METHODS",
    "GraspOutcome",
    "SceneResult",
    "judge_grasp",
    "scene_category",
    "scene_metrics",
    "aggregate",
    "evaluate",
    "markdown_report",
    "bar_chart",
    "bar_chart_figure",
]


@dataclass(frozen=True)
class GraspOutcome:
    """One grasp judged against the ground truth."""

    feasible: bool
    gt_quality: float
    object_id: int
    n_cups: int
    wrapped: bool
    collides: bool | None = None
    """The swept gripper intersects an exact scene mesh (None: no meshes for this scene)."""
    payload: PayloadOutcome | None = None
    """Whether it holds its object's true mass (None: no payload ground truth there)."""


@dataclass
class SceneResult:
    """All grasps of one method on one scene, judged."""

    scene: str
    category: str
    method: str
    outcomes: list[GraspOutcome]
    graspable_objects: int
    time_ms: float = 0.0
    collision_check: bool = True
    """Whether the method ran with the collision check."""
    payload_runs: dict[float, list[GraspOutcome]] = dataclasses.field(default_factory=dict)
    """Mass class (kg) -> the outcomes of the same method run with ``payload_kg`` = that class
    (scenes with payload ground truth, method ``ours``): :mod:`studio.payload_eval`."""

    @property
    def label(self) -> str:
        """The method's row name: ``method``, or ``method, no check`` without the check (methods
        without a collision stage keep their name)."""
        if self.collision_check or self.method in UNCHECKED_METHODS:
            return self.method
        return f"{self.method}, no check"


def _segment_pixels(a: Sequence[int], b: Sequence[int]) -> np.ndarray:
    """Integer pixels (u, v) on the segment from a to b, both ends included."""
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 1
    t = np.linspace(0.0, 1.0, n)
    return np.rint(np.outer(1 - t, a) + np.outer(t, b)).astype(int)


def judge_grasp(g: Grasp, gt: np.ndarray, instances: np.ndarray) -> GraspOutcome:
    """Feasibility, GT quality, object id and edge wrapping of one grasp."""
    h, w = gt.shape
    cups = g.cup_pixels or [g.pixel]
    inside = [0 <= u < w and 0 <= v < h for u, v in cups]
    if not all(inside):
        return GraspOutcome(False, 0.0, 0, len(cups), len(cups) > 1)
    q = np.array([gt[v, u] for u, v in cups])
    ids = {int(instances[v, u]) for u, v in cups}
    feasible = bool((q > 0).all() and len(ids) == 1 and 0 not in ids)
    oid = int(instances[g.pixel[1], g.pixel[0]])
    wrapped = False
    if len(cups) > 1:
        wrapped = len(ids) > 1 or 0 in ids or bool((q > 0).any() and (q <= 0).any())
        for a, b in zip(cups[:-1], cups[1:]):
            seg = _segment_pixels(a, b)
            if len(set(instances[seg[:, 1], seg[:, 0]].tolist())) > 1:
                wrapped = True
    return GraspOutcome(feasible, float(q.mean()) if feasible else 0.0, oid, len(cups), wrapped)


def graspable_objects(gt: np.ndarray, instances: np.ndarray, cap: int = 20) -> int:
    """Number of objects with some graspable surface (GT > 0), at most ``cap``."""
    ids = np.unique(instances[(gt > 0) & (instances > 0)])
    return int(min(cap, len(ids)))


def scene_metrics(results: Sequence[SceneResult]) -> dict[str, float]:
    """The paper's metrics over a set of scene results of one method."""
    feas = [o for r in results for o in r.outcomes if o.feasible]
    total = sum(len(r.outcomes) for r in results)
    objects_hit = 0
    objects_all = 0
    multi = []
    none = 0
    for r in results:
        per_obj: dict[int, int] = {}
        for o in r.outcomes:
            if o.feasible:
                per_obj[o.object_id] = per_obj.get(o.object_id, 0) + 1
        objects_hit += min(len(per_obj), r.graspable_objects)
        objects_all += r.graspable_objects
        multi.extend(per_obj.values())
        none += not per_obj
    mc = [o for r in results for o in r.outcomes if o.n_cups > 1]
    known = [o.collides for r in results for o in r.outcomes if o.collides is not None]
    return {
        "on_objects": 100.0 * sum(o.object_id > 0 for r in results for o in r.outcomes) / total
        if total else float("nan"),
        "collide": 100.0 * sum(known) / len(known) if known else float("nan"),
        "grasps_per_scene": total / len(results) if results else 0.0,
        "quality": float(np.mean([o.gt_quality for o in feas])) if feas else 0.0,
        "success": 100.0 * len(feas) / total if total else 0.0,
        "objects": 100.0 * objects_hit / objects_all if objects_all else 0.0,
        "multi": float(np.mean(multi)) if multi else 0.0,
        "none": 100.0 * none / len(results) if results else 0.0,
        "grasps": float(total),
        "multi_cup_grasps": float(len(mc)),
        "multi_cup_feasible": 100.0 * sum(o.feasible for o in mc) / len(mc) if mc else float("nan"),
        "edge_wrapping": 100.0 * sum(o.wrapped for o in mc) / len(mc) if mc else float("nan"),
        "scenes": float(len(results)),
        "time_ms": float(np.mean([r.time_ms for r in results])) if results else 0.0,
        **payload_metrics(results),
        **{f"{k}[{g}]": v[k] for g, v in gripper_payload_metrics(results).items()
           for k in ("holds", "grasps")},
    }


def aggregate(results: Sequence[SceneResult]) -> dict[str, dict[str, dict[str, float]]]:
    """Metrics per category and method: {category: {method: metrics}}."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    cats = sorted({r.category for r in results}, key=_category_order)
    for c in cats:
        out[c] = {}
        for m in dict.fromkeys(r.label for r in results):
            sel = [r for r in results if r.category == c and r.label == m]
            if sel:
                out[c][m] = scene_metrics(sel)
    return out


def _category_order(c: str) -> tuple[int, str]:
    """Simple, Typical, Complex first, then others alphabetically."""
    order = {"simple": 0, "typical": 1, "complex": 2}
    return (order.get(c.lower(), 3), c)


def scene_category(meta: dict[str, Any]) -> str:
    """The evaluation category of a scene: its label, prefixed by a non-bin scene type."""
    cat = str(meta.get("category", "uncategorised"))
    scene_type = str((meta.get("synth") or {}).get("scene_type", "bin"))
    if scene_type != "bin" and cat in ("simple", "typical", "complex"):
        return f"{scene_type}:{cat}"
    return cat


def _single_cup(grippers: Sequence[Gripper]) -> list[Gripper]:
    """The library's single-cup grippers (one cup, one group)."""
    single = [g for g in grippers if len(g.cups) == 1]
    if not single:
        raise StudioError("the gripper library has no single-cup gripper for the baselines")
    return single[:1]


def _grasps_both(prep: Prepared, grippers: list[Gripper], params: DetectParams,
                 modes: Sequence[bool]) -> dict[bool, tuple[list[Grasp], float]]:
    """{collision_check: (grasps, ms)} of the clustered method, one matching for both modes."""
    t0 = time.perf_counter()
    det = match_and_pose(prep, grippers, params.replace(collision_check=True))
    out = {True: (det.grasps, (time.perf_counter() - t0) * 1e3)}
    if False in modes:
        t1 = time.perf_counter()
        g, _ = pose_grasps(prep, det.match, params.replace(collision_check=False))
        out[False] = (g, det.timings_ms["matching"] + (time.perf_counter() - t1) * 1e3)
    return {k: v for k, v in out.items() if k in modes}


def _run_method(method: str, prep: Prepared, prep_analytic: Prepared, grippers: list[Gripper],
                params: DetectParams, modes: Sequence[bool] = (True,)
                ) -> dict[bool, tuple[list[Grasp], float]]:
    """{collision_check: (grasps, ms)} of one method on a prepared scene; top-k-pixels has no
    collision stage and is returned once, as unchecked."""
    if method == "ours":
        return _grasps_both(prep, grippers, params, modes)
    if method == "single-cup":
        return _grasps_both(prep, _single_cup(grippers), params, modes)
    if method == "analytic":
        return _grasps_both(prep_analytic, grippers, params, modes)
    if method == "ours-no-penalty":
        return _grasps_both(prep, grippers, params.replace(edge_sigma=0.0), modes)
    if method == "top-k-pixels":
        t0 = time.perf_counter()
        det = match_and_pose(prep, _single_cup(grippers), params.replace(collision_check=False))
        g = grasps_top_pixels(det.match, prep.quality, prep.geometry.points_m,
                              prep.geometry.normals, prep.prep.measured, params.poses.top_k,
                              own_scale_focal(prep, params))
        return {False: (g, (time.perf_counter() - t0) * 1e3)}
    raise StudioError("unknown method", field="methods", expected=", ".join(METHODS), actual=method)


def _judge_all(grasps: Sequence[Grasp], gt: np.ndarray, inst: np.ndarray,
               meshes: GTMeshes | None, params: DetectParams,
               truth: PayloadTruth | None = None) -> list[GraspOutcome]:
    """Judge every grasp; with meshes, also whether its swept gripper intersects them; with
    payload ground truth, whether it holds its object."""
    out = []
    for g in grasps:
        o = judge_grasp(g, gt, inst)
        if truth is not None:
            o = dataclasses.replace(o, payload=judge_payload(g, o.object_id, truth))
        if meshes is not None and g.footprint is not None:
            hit, _ = grasp_intersects(np.asarray(g.position), g.rotation, g.footprint, meshes,
                                      params.collision)
            o = dataclasses.replace(o, collides=hit)
        out.append(o)
    return out


def _meshes_of(sc: Scene) -> GTMeshes:
    """The exact meshes of a synthetic scene; the error says how to skip the Collide column."""
    try:
        return scene_meshes(sc)
    except StudioError as exc:
        raise StudioError(f"{exc.problem} (--no-gt-collision / gt_collision=False skips the "
                          "Collide column)", file=exc.file, field=exc.field) from exc


def _load_for_eval(d: Path, background: bool) -> Scene:
    """A scene with ground truth; without ``background`` its empty-scene image is dropped."""
    sc = load_scene(d)
    if sc.quality_gt is None or sc.instances is None:
        raise StudioError("evaluation needs quality_gt.png and instances.png", file=d)
    return sc if background else dataclasses.replace(sc, background_depth_m=None)


def evaluate(
    scenes: Sequence[str | Path],
    methods: Sequence[str] = tuple(METHODS),
    *,
    grippers: Sequence[Gripper] | None = None,
    params: DetectParams = DetectParams(),
    progress: Callable[[int, int, str], None] | None = None,
    collision_modes: Sequence[bool] | None = None,
    gt_collision: bool = True,
    background: bool = True,
) -> list[SceneResult]:
    """Run every method on every scene with ground truth; return the judged grasps.

    ``collision_modes``: the collision check settings to run (default: that of ``params``);
    ``gt_collision``: test grasps against the exact meshes of synthetic scenes;
    ``background``: use the scenes' empty-scene depth images (False: ignore them).
    """
    params.validate()
    modes = tuple(dict.fromkeys(collision_modes if collision_modes is not None
                                else (params.collision.collision_check,)))
    if not modes or any(not isinstance(m, bool) for m in modes):
        raise StudioError("collision modes must be True and/or False", field="collision",
                          actual=collision_modes)
    for m in methods:
        if m not in METHODS:
            raise StudioError("unknown method", field="methods", expected=", ".join(METHODS), actual=m)
    dirs = find_scenes(list(scenes), recursive=True)
    if not dirs:
        raise StudioError("no scene folders found", file=scenes[0] if scenes else None)
    grippers = list(grippers) if grippers is not None else load_library()
    source, _ = get_quality_source(params.quality, params.checkpoint, params.adapt_norm)
    analytic, _ = get_quality_source("analytic")
    results: list[SceneResult] = []
    for i, d in enumerate(dirs):
        sc = _load_for_eval(d, background)
        if progress:
            progress(i, len(dirs), sc.name)
        prep = prepare(sc, params, source)
        prep_a = prep if source.name == "analytic" else prepare(sc, params, analytic)
        gt, inst = prep.scene.quality_gt, prep.scene.instances
        meshes = _meshes_of(sc) if gt_collision and sc.meta.get("source") == "studio synth" \
            else None
        n_obj = graspable_objects(gt, inst)
        cat = scene_category(sc.meta)
        truth = scene_truth(sc.meta)
        for m in methods:
            for cc, (grasps, dt) in _run_method(m, prep, prep_a, grippers, params, modes).items():
                results.append(SceneResult(sc.name, cat, m, _judge_all(
                    grasps, gt, inst, meshes, params, truth), n_obj, dt, cc))
                if truth is not None and m == "ours" and params.payload_kg is None:
                    for c in truth.classes():  # the cell asks for each object's mass class
                        p_c = params.replace(payload_kg=c, collision_check=cc)
                        results[-1].payload_runs[c] = _judge_all(
                            match_and_pose(prep, grippers, p_c).grasps, gt, inst, None, p_c, truth)
    if progress:
        progress(len(dirs), len(dirs), "done")
    return results


def _pct(v: float) -> str:
    """A percentage with one decimal, or a dash when unknown (NaN)."""
    return f"{v:.1f}%" if math.isfinite(v) else "-"


def markdown_report(table: dict[str, dict[str, dict[str, float]]], *, title: str = "",
                    notes: Sequence[str] = ()) -> str:
    """The metrics as Markdown tables: Table I per category, then the multi-cup figures."""
    lines = [f"## {title}" if title else "", ""]
    lines += list(notes) + ([""] if notes else [])
    for cat, rows in table.items():
        lines += [f"| **{cat.capitalize()}** | Quality | Success | Objects | Multi | None |"
                  " On obj | Collide | Grasps/scene |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for m, r in rows.items():
            lines.append(f"| {m} | {r['quality']:.3f} | {r['success']:.1f}% | {r['objects']:.1f}% |"
                         f" {r['multi']:.2f} | {r['none']:.0f}% | {_pct(r['on_objects'])} |"
                         f" {_pct(r['collide'])} | {r['grasps_per_scene']:.1f} |")
        lines.append("")
    lines += ["| Category | method | multi-cup grasps | feasible | edge wrapping |",
              "|---|---|---:|---:|---:|"]
    for cat, rows in table.items():
        for m, r in rows.items():
            if r["multi_cup_grasps"] > 0:
                lines.append(f"| {cat} | {m} | {r['multi_cup_grasps']:.0f} | "
                             f"{r['multi_cup_feasible']:.1f}% | {r['edge_wrapping']:.1f}% |")
    pay = payload_report(table, [(c, m, {k[6:-1]: {"holds": r[k], "grasps": r[f"grasps{k[5:]}"]}
                                         for k in r if k.startswith("holds[")})
                                 for c, ms in table.items() for m, r in ms.items()])
    lines += ["", "Payload success (docs: Payload):", ""] + pay if pay else []
    return "\n".join(lines).strip() + "\n"


def bar_chart_figure(table: dict[str, dict[str, dict[str, float]]],
                     metrics: Sequence[str] = ("success", "objects", "quality"), *,
                     title: str = "") -> "Figure":
    """Table I as a matplotlib figure: a panel per metric, categories x methods, one colour and
    one legend entry per method (:func:`studio.charts.grouped_bars`)."""
    from .charts import grouped_bars

    return grouped_bars(table, metrics, title=title)


def bar_chart(table: dict[str, dict[str, dict[str, float]]], path: str | Path,
              metrics: Sequence[str] = ("success", "objects", "quality"), *,
              title: str = "") -> Path:
    """:func:`bar_chart_figure` written as a PNG (``studio eval --chart``); the path."""
    from .charts import save_png

    return save_png(bar_chart_figure(table, metrics, title=title), path)


def results_to_json(results: Sequence[SceneResult]) -> list[dict[str, Any]]:
    """Per-scene, per-method metrics (for the JSON output of ``studio eval``)."""
    out = []
    for r in results:
        m = scene_metrics([r])
        out.append({"scene": r.scene, "category": r.category, "method": r.method,
                    "collision_check": r.collision_check, **m})
    return out
