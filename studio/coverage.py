"""Coverage of a scene set per gripper and activation group: which objects does a layout reach?

For every gripper, matched alone, and for each of its activation groups matched alone (a
gripper with one group has only the gripper row), over a set of prepared scenes:

* **Objects**: % of the scene's objects reached by a returned grasp. Objects are the instance ids
  of ``instances.png`` (with ``quality_gt.png``: those with some graspable surface, at most 20
  a scene, and a grasp reaches one when it is feasible, as in ``studio eval``; without it, when
  every cup centre lies on that one object); scenes without ``instances.png`` count the
  graspable areas (clusters) instead, each reached by its grasp.
* **Score**: mean O_Q of the returned grasps.
* **Multi**: mean number of grasps per reached object.
* **Lifts %**: % of the objects (counted as for Objects, so at most Objects %) reached by a
  grasp that also holds them (docs/payload.md): their true mass at their true centre of mass
  where the scene has masses (synthetic scenes; ``payload_kg`` then only steers the detection),
  else the grasp's estimated payload at least ``payload_kg``; ``-`` where no scene has either.

No GUI here: the dashboard's 'Coverage' tab and ``studio eval --by-gripper`` both use it.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from .evaluation import graspable_objects, judge_grasp
from .footprints import Footprint, Gripper
from .payload_eval import PayloadTruth, judge_payload, scene_truth
from .pipeline import DetectParams, Prepared, match_and_pose, match_params, pose_params
from .poses import Grasp, cluster_graspable

if TYPE_CHECKING:  # pragma: no cover
    import plotly.graph_objects as go
    from matplotlib.figure import Figure

__all__ = ["GroupStats", "CoverageRow", "SceneObjects", "ALL_GROUPS", "LIFTS_LABEL",
           "scene_objects", "gripper_coverage", "coverage_rows", "coverage", "lifts_note",
           "rows_to_csv", "rows_to_markdown", "coverage_figure", "coverage_chart",
           "coverage_plotly"]

#: Group name of a gripper's row (every activation group matched together, as in detection).
ALL_GROUPS = "(all groups)"
#: Columns of the table, in order: (header, CoverageRow attribute).
COLUMNS = (("Gripper", "gripper"), ("Group", "group"), ("Objects %", "objects"),
           ("Reached", "reached"), ("Of", "total"), ("Score", "mean_score"),
           ("Multi", "multi"), ("Grasps", "grasps"), ("Lifts %", "lifts"))


@dataclass
class GroupStats:
    """Grasps of one gripper row on one scene: grasps per reached object, scores, objects."""

    total: int
    """Objects in the scene (instances or graspable areas)."""
    per_object: dict[int, int] = field(default_factory=dict)
    """Object id -> grasps that reach it."""
    scores: list[float] = field(default_factory=list)
    lifted: set[int] | None = None
    """Reached objects that a grasp also lifts; None where that is unknown."""


@dataclass(frozen=True)
class CoverageRow:
    """One row of the coverage table, over every scene of the set."""

    gripper: str
    group: str
    objects: float
    """% of the objects reached (0..100)."""
    reached: int
    total: int
    mean_score: float
    """Mean O_Q of the returned grasps (NaN without grasps)."""
    multi: float
    """Grasps per reached object (0 when none is reached)."""
    grasps: int
    lifts: float | None = None
    """% of the objects reached and lifted, of the scenes that say (masses or ``payload_kg``);
    None where none does."""


@dataclass(frozen=True)
class SceneObjects:
    """What counts as an object in one prepared scene."""

    kind: str
    """'instances' or 'clusters'."""
    total: int
    labels: np.ndarray
    """(H, W) int object id per pixel (0 = none), working resolution."""
    graspable: np.ndarray | None
    """GT quality (H, W) if the scene has ``quality_gt.png``."""
    truth: PayloadTruth | None = None
    """The objects' masses and centres of mass, where the scene has them."""


def scene_objects(prep: Prepared, params: DetectParams) -> SceneObjects:
    """The objects of a prepared scene: instances where present, graspable areas otherwise."""
    sc = prep.scene
    if sc.instances is not None:
        inst = np.asarray(sc.instances, np.int64)
        truth = scene_truth(sc.meta) if isinstance(sc.meta, dict) else None
        if sc.quality_gt is not None:
            return SceneObjects("instances", graspable_objects(sc.quality_gt, inst), inst,
                                sc.quality_gt, truth)
        return SceneObjects("instances", int(len(np.unique(inst[inst > 0]))), inst, None, truth)
    labels, _, _ = cluster_graspable(prep.quality, match_params(prep, params).px_per_mm,
                                     pose_params(prep, params), prep.geometry.points_m[..., 2])
    return SceneObjects("clusters", int(len(np.unique(labels[labels > 0]))), labels, None)


def _reached_object(g: Grasp, objs: SceneObjects) -> int:
    """The object id a grasp reaches, 0 if none."""
    if objs.kind == "clusters":
        return int(g.cluster) if g.cluster > 0 else 0
    if objs.graspable is not None:
        o = judge_grasp(g, objs.graspable, objs.labels)
        return o.object_id if o.feasible else 0
    h, w = objs.labels.shape
    ids = {int(objs.labels[v, u]) if 0 <= u < w and 0 <= v < h else 0
           for u, v in (g.cup_pixels or [g.pixel])}
    return ids.pop() if len(ids) == 1 and 0 not in ids else 0


def _lifts_known(objs: SceneObjects, payload_kg: float | None) -> bool:
    """Whether a scene says what a grasp lifts: its objects' true masses or a mass asked for."""
    return (objs.truth is not None and objs.kind == "instances") or payload_kg is not None


def _lifts(g: Grasp, oid: int, objs: SceneObjects, payload_kg: float | None) -> bool:
    """Whether grasp ``g`` lifts the object ``oid`` it reaches: the true mass at the true
    centre of mass where the scene has masses, else its estimated payload ``payload_kg``."""
    if objs.truth is not None and objs.kind == "instances":
        out = judge_payload(g, oid, objs.truth)
        return out is not None and out.holds
    return payload_kg is not None and g.payload is not None and g.payload.holds(payload_kg)


def _stats(grasps: Sequence[Grasp], objs: SceneObjects,
           payload_kg: float | None = None) -> GroupStats:
    """Grasps of one row on one scene, judged (and whether they lift what they reach)."""
    st = GroupStats(objs.total, scores=[float(g.score) for g in grasps],
                    lifted=set() if _lifts_known(objs, payload_kg) else None)
    for g in grasps:
        oid = _reached_object(g, objs)
        if oid:
            st.per_object[oid] = st.per_object.get(oid, 0) + 1
            if st.lifted is not None and _lifts(g, oid, objs, payload_kg):
                st.lifted.add(oid)
    return st


def gripper_coverage(prep: Prepared, gripper: Gripper, params: DetectParams,
                     objs: SceneObjects, stop: Callable[[], bool] | None = None
                     ) -> dict[str, GroupStats] | None:
    """{group (or ALL_GROUPS): stats} of one gripper on one prepared scene; None when
    ``stop()`` turned true between two matchings (a newer request makes this one moot)."""
    fps: list[Footprint] = gripper.footprints()
    out: dict[str, GroupStats] = {}
    for key, what in [(ALL_GROUPS, gripper)] + ([(f.group, f) for f in fps] if len(fps) > 1
                                                else []):
        if stop is not None and stop():
            return None
        out[key] = _stats(match_and_pose(prep, [what], params).grasps, objs, params.payload_kg)
    return out


def coverage_rows(names: Sequence[str],
                  per_scene: Sequence[dict[str, dict[str, GroupStats]]]) -> list[CoverageRow]:
    """Rows over scenes: ``per_scene[i][gripper][group]``, in ``names`` and group order."""
    rows = []
    for name in names:
        groups = list(dict.fromkeys(k for sc in per_scene for k in sc.get(name, {})))
        for grp in groups:
            stats = [sc[name][grp] for sc in per_scene if grp in sc.get(name, {})]
            total = sum(min(s.total, len(s.per_object)) for s in stats)
            objects = sum(s.total for s in stats)
            counts = [c for s in stats for c in s.per_object.values()]
            scores = [x for s in stats for x in s.scores]
            known = [s for s in stats if s.lifted is not None]  # scenes that say what lifts
            lifted = sum(min(s.total, len(s.lifted or ())) for s in known)
            of = sum(s.total for s in known)
            rows.append(CoverageRow(
                name, grp, 100.0 * total / objects if objects else 0.0, total, objects,
                float(np.mean(scores)) if scores else float("nan"),
                float(np.mean(counts)) if counts else 0.0, len(scores),
                100.0 * lifted / of if of else None))
    return rows


def coverage(prepared: Sequence[Prepared], grippers: Sequence[Gripper],
             params: DetectParams = DetectParams(),
             progress: Callable[[int, int, str], None] | None = None) -> list[CoverageRow]:
    """The coverage table of grippers over prepared scenes (headless; progress per scene)."""
    per_scene = []
    for i, prep in enumerate(prepared):
        if progress:
            progress(i, len(prepared), prep.scene.name)
        objs = scene_objects(prep, params)
        per_scene.append({g.name: gripper_coverage(prep, g, params, objs)  # type: ignore[misc]
                          for g in grippers})
    if progress:
        progress(len(prepared), len(prepared), "done")
    return coverage_rows([g.name for g in grippers], per_scene)


def lifts_note(payload_kg: float | None) -> str:
    """What the Lifts % column judges by, in one sentence (the report's and the tab's note)."""
    asked = f"{payload_kg:g} kg" if payload_kg is not None else "none asked for"
    return ("Lifts %: objects reached by a grasp that also holds them: their true mass at "
            "their true centre of mass where a scene has masses, else the payload to hold "
            f"({asked}) by the grasp's estimate; '-' with neither.")


def _cells(r: CoverageRow) -> list[str]:
    """The row's values as table text."""
    score = f"{r.mean_score:.3f}" if math.isfinite(r.mean_score) else "-"
    lifts = "-" if r.lifts is None else f"{r.lifts:.1f}"
    return [r.gripper, r.group, f"{r.objects:.1f}", str(r.reached), str(r.total), score,
            f"{r.multi:.2f}", str(r.grasps), lifts]


def rows_to_csv(rows: Sequence[CoverageRow]) -> str:
    """The table as CSV text (header row first)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([h for h, _ in COLUMNS])
    for r in rows:
        w.writerow(_cells(r))
    return buf.getvalue()


def rows_to_markdown(rows: Sequence[CoverageRow]) -> str:
    """The table as Markdown."""
    lines = ["| " + " | ".join(h for h, _ in COLUMNS) + " |",
             "|---|---|" + "---:|" * (len(COLUMNS) - 2)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _chart_rows(rows: Sequence[CoverageRow]) -> tuple[list[str], list[float], list[str],
                                                        list[bool], list[float | None]]:
    """(label, Objects %, gripper, is a group row, Lifts % or None) per row, for the charts."""
    labels = [r.gripper if r.group == ALL_GROUPS else f"{r.gripper} · {r.group}" for r in rows]
    return (labels, [float(r.objects) for r in rows], [r.gripper for r in rows],
            [r.group != ALL_GROUPS for r in rows], [r.lifts for r in rows])


#: Legend entry of the Lifts bars inside the Objects bars (both charts).
LIFTS_LABEL = "Lifts % (reached and held)"


def coverage_figure(rows: Sequence[CoverageRow]) -> "Figure":
    """Objects % per row as a matplotlib figure: a colour and a legend entry per gripper, its
    group rows lighter, rows top to bottom as in the table; Lifts % (where known) as a narrow
    dark bar inside each."""
    from .charts import horizontal_bars

    labels, values, grippers, sub, lifts = _chart_rows(rows)
    return horizontal_bars(labels, values, grippers, shade=sub, xmax=100.0,
                           xlabel="Objects reached (% of the scenes' objects)",
                           inner=lifts, inner_label=LIFTS_LABEL)


def coverage_chart(rows: Sequence[CoverageRow], path: str | Path) -> Path:
    """:func:`coverage_figure` written as a PNG; the path."""
    from .charts import save_png

    return save_png(coverage_figure(rows), path)


def coverage_plotly(rows: Sequence[CoverageRow]) -> "go.Figure":
    """Objects % per row as a Plotly figure (the dashboard's Coverage tab): one trace, colour
    and legend entry per gripper, its group rows lighter, rows top to bottom as in the table;
    Lifts % (where known) as one more trace of narrow dark bars inside them."""
    import plotly.graph_objects as go

    from .charts import qualitative_colors

    labels, values, grippers, sub, lifts = _chart_rows(rows)
    names = list(dict.fromkeys(grippers))
    colors = dict(zip(names, qualitative_colors(len(names)))) if names else {}
    fig = go.Figure()
    for name in names:
        idx = [i for i, g in enumerate(grippers) if g == name]
        r, g, b, _ = colors[name]
        rgba = [f"rgba({r * 255:.0f},{g * 255:.0f},{b * 255:.0f},{0.45 if sub[i] else 1.0})"
                for i in idx]
        fig.add_trace(go.Bar(
            name=name, orientation="h", x=[values[i] for i in idx], y=[labels[i] for i in idx],
            marker={"color": rgba}, text=[f"{values[i]:.0f} %" for i in idx],
            textposition="outside", cliponaxis=False,
            hovertemplate="%{y}: %{x:.1f} % of the objects<extra></extra>"))
    known = [i for i, v in enumerate(lifts) if v is not None]
    if known:
        fig.add_trace(go.Bar(
            name=LIFTS_LABEL, orientation="h", x=[lifts[i] for i in known],
            y=[labels[i] for i in known], width=0.3, marker={"color": "rgba(30,30,30,0.75)"},
            hovertemplate="%{y}: %{x:.1f} % reached and held<extra></extra>"))
    fig.update_layout(
        margin={"l": 8, "r": 8, "t": 24, "b": 8}, barmode="overlay",
        legend={"orientation": "h", "yanchor": "bottom", "y": 1.0, "x": 0},
        xaxis={"title": {"text": "Objects reached (%)"}, "range": [0, 110]},
        yaxis={"categoryorder": "array", "categoryarray": labels, "autorange": "reversed",
               "automargin": True},
        font={"size": 10})
    return fig
