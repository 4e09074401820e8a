"""Click-to-probe: why is (or is not) there a grasp at one pixel of a detection?

:func:`probe` takes a finished :class:`~studio.pipeline.Detection` and a pixel (u, v) of its
working resolution and returns, by the matching's own formula (:func:`score_terms`):

* the winning footprint and yaw there (O_Type / O_Rot) and its score O_Q (at the matching's
  one image scale), and the score of the gripper placed at the pixel's own depth, which is the
  grasp's score (:mod:`studio.poses`);
* for every footprint its best yaw at that pixel with A, F_Std, the edge-wrapping penalty and
  the Q under each cup;
* the reasons it is not a grasp, in the order the pipeline drops candidates: no depth, outside
  the workspace, not in a graspable area, below ``min_score``, beaten by or not the centre
  candidate of its area's grasp #k, colliding (the collision check run on a gripper placed
  here), ranked below ``top_k``.

:func:`pixel_from_ray` turns a click ray of the 3D view (camera frame, metres) into the pixel
of the nearest surface point it hits. No GUI code here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import StudioError
from .matching import ScoreTerms, score_terms
from .payload import Payload, payload_details, payload_text
from .payload_scene import payload_grasps
from .pipeline import Detection, base_pose, collision_checker, own_scale_focal, pose_params
from .poses import Grasp, cluster_graspable, grasp_at, own_scale

__all__ = ["FootprintProbe", "Probe", "probe", "pixel_from_ray", "probe_markdown", "cluster_labels"]

#: A ray passes a point when closer than this many pixel spacings (at that point's depth).
RAY_TOLERANCE_PX = 1.5


@dataclass(frozen=True)
class FootprintProbe:
    """One footprint at the probed pixel, at its best yaw there."""

    index: int
    """Index in the matching's footprint list."""
    label: str
    """``gripper/group``."""
    yaw_deg: float
    terms: ScoreTerms

    @property
    def score(self) -> float:
        """w_f * A * g(F_Std) at this yaw (0..1)."""
        return self.terms.score


@dataclass(frozen=True)
class Probe:
    """Everything the dashboard shows for one probed pixel."""

    pixel: tuple[int, int]
    """(u, v) at the working resolution."""
    point_m: tuple[float, float, float]
    """Surface point P(u, v) in the camera frame (metres); zeros where no depth."""
    measured: bool
    quality: float
    """Q at the pixel."""
    score: float
    """O_Q at the pixel (the best channel's score)."""
    best: FootprintProbe | None
    """The winning footprint and yaw (None where nothing scores)."""
    footprints: tuple[FootprintProbe, ...]
    """Every footprint at its best yaw here, best first."""
    cluster: int
    """Graspable-area label of the pixel (0: none)."""
    grasp_rank: int | None
    """0-based rank if a returned grasp sits at this pixel."""
    reasons: tuple[str, ...]
    """Why no grasp is returned here (empty when it is one)."""
    grasp: Grasp | None
    """The gripper the winning footprint would place here, at the pixel's own depth (for
    drawing; its ``score`` is the grasp's), None without depth."""
    payload: Payload | None = None
    """What that grasp would hold (:mod:`studio.payload`), None without depth."""
    payload_kg: float | None = None
    """The mass asked for (``DetectParams.payload_kg``), if any."""


def pixel_from_ray(points_m: np.ndarray, measured: np.ndarray, fx: float,
                   origin: np.ndarray, direction: np.ndarray) -> tuple[int, int] | None:
    """(u, v) of the first measured surface point along a ray (camera frame, m), None if missed.

    A point is hit when the ray passes within :data:`RAY_TOLERANCE_PX` pixel spacings of it
    (spacing = depth / fx); of the hit points the one nearest the ray origin wins.
    """
    d = np.asarray(direction, np.float64)
    n = np.linalg.norm(d)
    if not math.isfinite(n) or n < 1e-12:
        raise StudioError("click ray has no direction", field="ray_direction", actual=direction)
    d = d / n
    vs, us = np.nonzero(measured)
    if len(vs) == 0:
        return None
    p = points_m[vs, us].astype(np.float64) - np.asarray(origin, np.float64)
    t = p @ d
    perp2 = np.einsum("ij,ij->i", p, p) - t * t
    tol = RAY_TOLERANCE_PX * points_m[vs, us, 2] / fx
    hit = (t > 0) & (perp2 <= tol * tol)
    if not hit.any():
        return None
    idx = np.flatnonzero(hit)
    first = idx[np.argmin(t[idx])]
    near = idx[t[idx] <= t[first] + 3.0 * tol[first]]  # the front surface: the most central
    i = near[np.argmin(perp2[near])]
    return int(us[i]), int(vs[i])


def _footprint_probes(det: Detection, v: int, u: int) -> list[FootprintProbe]:
    """Each footprint at its best yaw at pixel (v, u) (distinct rasterisations only)."""
    match, q, n = det.match, det.prepared.quality, det.prepared.geometry.normals
    best: dict[int, FootprintProbe] = {}
    for ch in match.channels:
        if ch.duplicate_of is not None:
            continue
        fp = match.footprints[ch.footprint]
        t = score_terms(q, n, fp, match.params, ch.yaw_deg, v, u, ch.weight)
        cur = best.get(ch.footprint)
        if cur is None or t.score > cur.score:
            best[ch.footprint] = FootprintProbe(ch.footprint, fp.label, ch.yaw_deg, t)
    return sorted(best.values(), key=lambda f: (-f.score, f.index))


def cluster_labels(det: Detection) -> np.ndarray:
    """Graspable-area labels of the detection (as :func:`grasps_from_matches` made them)."""
    prep = det.prepared
    labels, _, _ = cluster_graspable(prep.quality, det.match.params.px_per_mm,
                                     pose_params(prep, det.params), prep.geometry.points_m[..., 2])
    return labels


def _area_reasons(det: Detection, label: int, v: int, u: int, score: float) -> list[str]:
    """Why the graspable area's choice is not this pixel (grasp #k, collisions, top_k)."""
    pp = det.params.poses
    chosen = [(r, g) for r, g in enumerate(det.grasps) if g.cluster == label]
    if chosen:
        r, g = chosen[0]
        if score <= g.score + 1e-6:
            return [f"beaten by grasp #{r + 1} in the same graspable area (score "
                    f"{g.score:.3f} at pixel {g.pixel[0]}, {g.pixel[1]})"]
        return [f"not the centre candidate of its graspable area: grasp #{r + 1} (score "
                f"{g.score:.3f} at pixel {g.pixel[0]}, {g.pixel[1]}) lies within centre_fraction "
                f"{pp.centre_fraction:.2f} of the area's centre"]
    if any(g.cluster == label for g in det.rejected):
        return ["every candidate of its graspable area collides (see 'Show colliding "
                "candidates')"]
    return [f"its graspable area's grasp ranked below top_k = {pp.top_k} or scored below "
            f"min_score"]


def _reasons(det: Detection, v: int, u: int, labels: np.ndarray, grasp: Grasp | None,
             score: float) -> list[str]:
    """Why no grasp is returned at pixel (v, u), in the order the pipeline drops candidates."""
    prep, pp = det.prepared, det.params.poses
    if not prep.prep.measured[v, u]:
        return ["no depth measured at this pixel"]
    out = []
    mask = prep.workspace_mask
    if mask is not None and not mask[v, u]:
        out.append("outside the workspace (Q is 0 there)")
    q = float(prep.quality[v, u])
    label = int(labels[v, u])
    if label == 0:
        out.append(f"not in a graspable area: Q {q:.2f} < cluster_quality {pp.cluster_quality:.2f}"
                   if q < pp.cluster_quality else
                   "not in a graspable area: its area is smaller than min_cluster_area_mm2 "
                   f"({pp.min_cluster_area_mm2:g} mm^2) or cut off by a depth step")
    own = grasp.score if grasp is not None else score  # at the grasp's own depth
    if own < pp.min_score:
        out.append(f"score {own:.3f} below min_score {pp.min_score:.2f}" + (
            " (footprint at its own depth)" if grasp is not None and own != score else ""))
    if label:
        out += _area_reasons(det, label, v, u, score)
    cp = det.params.collision
    if grasp is not None and cp.collision_check:
        ok, clear = collision_checker(prep, cp)([grasp])
        if not bool(ok[0]):
            out.append(f"colliding: a gripper placed here hits the scene (clearance "
                       f"{float(clear[0]):.1f} mm)")
    return out


def probe(det: Detection, u: int, v: int, labels: np.ndarray | None = None) -> Probe:
    """Probe pixel (u, v) of a detection (working resolution); ``labels``: cached areas."""
    prep = det.prepared
    h, w = prep.quality.shape
    if not (0 <= int(u) < w and 0 <= int(v) < h):
        raise StudioError("pixel outside the image", field="probe pixel",
                          expected=f"0 <= u < {w}, 0 <= v < {h}", actual=(u, v))
    u, v = int(u), int(v)
    labels = cluster_labels(det) if labels is None else labels
    fps = _footprint_probes(det, v, u)
    score = float(det.match.o_q[v, u])
    ch = det.match.channel_at(v, u)
    best = next((f for f in fps if f.index == ch.footprint), None) if score > 0 else None
    if best is not None:  # the winning channel's own yaw (a duplicate rasterisation may differ)
        t = score_terms(prep.quality, prep.geometry.normals, det.match.footprints[ch.footprint],
                        det.match.params, ch.yaw_deg, v, u, ch.weight)
        best = FootprintProbe(ch.footprint, best.label, ch.yaw_deg, t)
    measured = bool(prep.prep.measured[v, u])
    g = grasp_at(det.match, prep.quality, prep.geometry.points_m, prep.geometry.normals, v, u,
                 int(labels[v, u]), own_scale(own_scale_focal(prep, det.params),
                                              float(prep.geometry.points_m[v, u, 2]))
                 ) if measured else None
    rank = next((r for r, x in enumerate(det.grasps) if tuple(x.pixel) == (u, v)), None)
    reasons = () if rank is not None else tuple(_reasons(det, v, u, labels, g, score))
    point = tuple(float(x) for x in prep.geometry.points_m[v, u]) if measured else (0.0,) * 3
    pay = None
    if g is not None:
        pay = (det.grasps[rank].payload if rank is not None and det.grasps[rank].payload
               is not None else _probe_payload(det, g))
    return Probe((u, v), point, measured, float(prep.quality[v, u]), score, best, tuple(fps),
                 int(labels[v, u]), rank, reasons, g, pay, det.params.payload_kg)


def _probe_payload(det: Detection, g: Grasp) -> Payload | None:
    """The payload of the probed grasp, as a detection computes it."""
    grasps = payload_grasps([g], det.prepared, det.match, det.params.replace(payload_kg=None),
                            base_pose(det.prepared.scene, det.params),
                            pose_params(det.prepared, det.params).depth_step_mm)
    return grasps[0].payload


def _cup_cells(t: ScoreTerms) -> str:
    """'id Q' of every cup, e.g. 'a 0.82 · b 0.40'."""
    return " · ".join(f"{c.id} {c.quality:.2f}" for c in t.cups)


def probe_markdown(p: Probe) -> str:
    """The probe as Markdown: verdict, the winning footprint, one table row per footprint."""
    u, v = p.pixel
    head = f"**Pixel** ({u}, {v}) · Q {p.quality:.2f} · O_Q {p.score:.3f}"
    if p.grasp_rank is not None:
        verdict = f"**This is grasp #{p.grasp_rank + 1}.**"
    else:
        verdict = "**Not a grasp:**\n" + "\n".join(f"- {r}" for r in p.reasons)
    lines = [head, "", verdict, ""]
    if p.best is not None:
        own = "" if p.grasp is None else f" · score at its own depth {p.grasp.score:.3f}"
        lines += [f"**Best here:** {p.best.label} at yaw {p.best.yaw_deg:.1f} deg{own}", ""]
    if p.payload is not None:
        lines += [f"**Payload:** {payload_text(p.payload, p.payload_kg)} · "
                  f"{payload_details(p.payload)}", ""]
    lines += ["| footprint | yaw | score | A | F_Std | penalty | Q under cups |",
              "|---|---:|---:|---:|---:|---:|---|"]
    for f in p.footprints:
        t = f.terms
        lines.append(f"| {f.label} | {f.yaw_deg:.0f} | {f.score:.3f} | {t.a:.3f} | "
                     f"{t.f_std:.3f} | {t.penalty:.2f} | {_cup_cells(t)} |")
    return "\n".join(lines)
