"""Grasp inspection: every term of a grasp's score, and the edge-wrapping debug summary.

:func:`inspect_grasp` recomputes the score of the grasp's footprint at its pixel and yaw with
:func:`evaluate_channel_at` (the matching's own formula): Q under each cup, the mean quality A,
F_Std (spread of the normals under the footprint), the penalty g(F_Std), and the largest angle
between the cups' mean normals. :class:`InspectorPanel` shows it in the GUI.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..footprints import rasterise_cup
from ..matching import evaluate_channel_at, footprint_weights
from ..poses import Grasp
from .recompute import Outcome

if TYPE_CHECKING:  # pragma: no cover
    from .server import StudioApp

__all__ = ["inspect_grasp", "inspection_markdown", "debug_markdown", "InspectorPanel"]


def _cup_normals(normals: np.ndarray, cups, px_per_mm: float, yaw_deg: float, v: int,
                 u: int) -> list[np.ndarray]:
    """Mean unit normal under each cup (camera frame); pixels outside the image are skipped."""
    h, w = normals.shape[:2]
    out = []
    for cup in cups:
        rc = rasterise_cup(cup, px_per_mm, math.radians(yaw_deg))
        hy, hx = rc.half
        ys, xs = np.nonzero(rc.mask)
        ys, xs = ys - hy + v + rc.dy, xs - hx + u + rc.dx
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        m = normals[ys[ok], xs[ok]].sum(0) if ok.any() else np.array([0.0, 0.0, -1.0])
        out.append(m / max(float(np.linalg.norm(m)), 1e-9))
    return out


def inspect_grasp(outcome: Outcome, rank: int) -> dict[str, Any]:
    """Score terms of grasp ``rank`` (0-based): gripper, group, yaw, score, per-cup Q, F_Std..."""
    det = outcome.detection
    g: Grasp = det.grasps[rank]
    match = det.match
    labels = [f.label for f in match.footprints]
    fi = labels.index(f"{g.gripper}/{g.activation_group}")
    fp = match.footprints[fi]
    weight = float(footprint_weights(match.footprints, match.params.footprint_preference)[fi])
    u, v = g.pixel
    prep = outcome.prepared
    ev = evaluate_channel_at(prep.quality, prep.geometry.normals, fp, match.params, g.yaw_deg,
                             v, u, weight)
    cup_n = _cup_normals(prep.geometry.normals, fp.cups, match.params.px_per_mm, g.yaw_deg, v, u)
    spread = 0.0
    for i in range(len(cup_n)):
        for j in range(i + 1, len(cup_n)):
            c = float(np.clip(cup_n[i] @ cup_n[j], -1.0, 1.0))
            spread = max(spread, math.degrees(math.acos(c)))
    return {
        "rank": rank + 1, "gripper": g.gripper, "group": g.activation_group, "cups": g.cups,
        "yaw_deg": g.yaw_deg, "score": g.score, "pixel": g.pixel, "quality": g.quality,
        "position_m": g.position, "weight": weight, "mean_quality": ev["mean_quality"],
        "a": ev["a"], "f_std": ev["f_std"], "penalty": ev["penalty"],
        "score_recomputed": ev["score"], "score_no_penalty": ev["score_no_penalty"],
        "s_std": float(prep.geometry.s_std[v, u]), "cup_normal_spread_deg": spread,
        "per_cup": [{"id": c["id"], "quality": c["quality"], "inside": c["inside"]}
                    for c in ev["cups"]],
        "per_cup_mode": match.params.per_cup,
    }


def inspection_markdown(info: dict[str, Any] | None) -> str:
    """The inspector panel's text for one grasp (or a hint when there is none)."""
    if info is None:
        return "No grasp to inspect: no graspable area in this scene with these settings."
    rows = [
        ("gripper / group", f"{info['gripper']} / {info['group']} ({', '.join(info['cups'])})"),
        ("yaw", f"{info['yaw_deg']:.1f} deg"),
        ("score O_Q", f"{info['score']:.3f}"),
        ("score without F_Std penalty", f"{info['score_no_penalty']:.3f}"),
        ("mean Q under the cups" + (" (per-cup min)" if info["per_cup_mode"] else ""),
         f"{info['a']:.3f}"),
        ("F_Std (normal spread under footprint)", f"{info['f_std']:.3f}"),
        ("penalty g(F_Std)", f"{info['penalty']:.3f}"),
        ("angle between cup normals (max)", f"{info['cup_normal_spread_deg']:.1f} deg"),
        ("S_Std at the pixel", f"{info['s_std']:.3f}"),
        ("Q at the pixel", f"{info['quality']:.3f}"),
        ("pixel (u, v)", f"{info['pixel'][0]}, {info['pixel'][1]}"),
        ("position (m, camera)", ", ".join(f"{x:.3f}" for x in info["position_m"])),
    ]
    lines = [f"**Grasp #{info['rank']}**", "", "| | |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    lines += ["", "| cup | Q under cup | inside image |", "|---|---|---|"]
    lines += [f"| {c['id']} | {c['quality']:.3f} | {100 * c['inside']:.0f}% |"
              for c in info["per_cup"]]
    return "\n".join(lines)


def debug_markdown(changes: list[tuple[Grasp, Grasp | None]] | None, enabled: bool,
                   sigma: float) -> str:
    """Summary of the edge-wrapping debug mode: which grasps the F_Std penalty changed."""
    if not enabled:
        return "Edge-wrapping debug is off."
    if sigma <= 0:
        return "The F_Std penalty is off (sigma = 0): nothing to compare."
    if changes is None:
        return "Computing the matches without the penalty..."
    if not changes:
        return "The F_Std penalty changes no grasp in this scene."
    lines = [f"**{len(changes)} grasp(s) would differ without the F_Std penalty** "
             "(magenta cups):", "", "| without penalty | chosen |", "|---|---|"]
    for alt, chosen in changes:
        a = f"{alt.gripper}/{alt.activation_group} {alt.yaw_deg:.0f} deg, {alt.score:.2f}"
        c = ("none" if chosen is None else
             f"{chosen.gripper}/{chosen.activation_group} {chosen.yaw_deg:.0f} deg, "
             f"{chosen.score:.2f}")
        lines.append(f"| {a} | {c} |")
    return "\n".join(lines)


class InspectorPanel:
    """The 'Grasps' tab: grasp selection, the inspector table, the edge-wrapping debug mode."""

    def __init__(self, app: "StudioApp") -> None:
        gui = app.server.gui
        self.app = app
        self.rank = gui.add_number(
            "Selected grasp", initial_value=1, min=1, max=1, step=1,
            hint="Rank of the inspected grasp (1 = best); clicking a gripper in the 3D view "
                 "selects it too.")
        self.debug = gui.add_checkbox(
            "Edge-wrapping debug", initial_value=False,
            hint="Also match without the F_Std penalty and show the grasps that would win "
                 "then (magenta): the effect of the penalty on edges between surfaces.")
        self.text = gui.add_markdown("Waiting for the first matching...")
        self.debug_text = gui.add_markdown(debug_markdown(None, False, 0.15))
        self.rank.on_update(app.gui_callback(lambda e: app.select_grasp(int(self.rank.value) - 1)))
        self.debug.on_update(app.gui_callback(lambda e: app.set_debug(bool(self.debug.value))))

    def show(self, outcome: Outcome | None, selected: int,
             changes: list[tuple[Grasp, Grasp | None]] | None, debug: bool) -> None:
        """Refresh the selection range and both texts (call under the app's sync guard)."""
        n = len(outcome.grasps) if outcome is not None else 0
        self.rank.max = max(1, n)
        self.rank.value = min(selected, max(n - 1, 0)) + 1
        info = inspect_grasp(outcome, selected) if outcome is not None and 0 <= selected < n \
            else None
        self.text.content = inspection_markdown(info)
        sigma = outcome.request.params.edge_sigma if outcome is not None else 0.15
        self.debug_text.content = debug_markdown(changes, debug, sigma)
