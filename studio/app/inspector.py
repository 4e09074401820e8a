"""Grasp inspection: every term of a grasp's score, and the edge-wrapping debug summary.

:func:`inspect_grasp` reads the score terms the grasp carries from the matching (Q under each
cup, the mean quality A, F_Std (spread of the normals under the footprint), the penalty
g(F_Std), the footprint weight) and adds the largest angle between the cups' mean normals. :class:`InspectorPanel` shows it in the GUI.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from ..errors import StudioError
from ..footprints import PlacedCup, place_cups
from ..payload import payload_details, payload_text
from ..poses import Grasp
from .host import PanelHost
from .recompute import Outcome

__all__ = ["inspect_grasp", "inspection_markdown", "debug_markdown", "InspectorActions",
           "InspectorPanel"]


def _cup_normals(normals: np.ndarray, placed: list[PlacedCup]) -> list[np.ndarray]:
    """Mean unit normal under each placed cup (camera frame); a cup fully outside: -z."""
    out = []
    for pc in placed:
        m = normals[pc.rows, pc.cols].sum(0) if len(pc.rows) else np.array([0.0, 0.0, -1.0])
        out.append(m / max(float(np.linalg.norm(m)), 1e-9))
    return out


def _max_angle_deg(vectors: list[np.ndarray]) -> float:
    """Largest angle between any two unit vectors (degrees; 0 for fewer than two)."""
    spread = 0.0
    for i in range(len(vectors)):
        for j in range(i + 1, len(vectors)):
            c = float(np.clip(vectors[i] @ vectors[j], -1.0, 1.0))
            spread = max(spread, math.degrees(math.acos(c)))
    return spread


def inspect_grasp(outcome: Outcome, rank: int) -> dict[str, Any]:
    """Score terms of grasp ``rank`` (0-based): gripper, group, yaw, score, per-cup Q, F_Std..."""
    g: Grasp = outcome.detection.grasps[rank]
    t, fp = g.terms, g.footprint
    if t is None or fp is None:
        raise StudioError("grasp has no match record (read from JSON?)", field="grasp",
                          actual=rank + 1)
    u, v = g.pixel
    prep = outcome.prepared
    params = outcome.detection.match.params
    placed = place_cups(fp.cups, g.scale(params.px_per_mm), g.yaw_deg, v, u, prep.quality.shape)
    return {
        "rank": rank + 1, "gripper": g.gripper, "group": g.activation_group, "cups": g.cups,
        "yaw_deg": g.yaw_deg, "score": g.score, "pixel": g.pixel, "quality": g.quality,
        "position_m": g.position, "weight": t.weight, "mean_quality": t.mean_quality,
        "a": t.a, "f_std": t.f_std, "penalty": t.penalty, "score_no_penalty": t.score_no_penalty,
        "s_std": float(prep.geometry.s_std[v, u]),
        "cup_normal_spread_deg": _max_angle_deg(_cup_normals(prep.geometry.normals, placed)),
        "per_cup": [{"id": c.id, "quality": c.quality, "inside": c.inside} for c in t.cups],
        "per_cup_mode": params.per_cup,
        "collision_free": g.collision_free, "clearance_mm": g.clearance_mm,
        "payload": g.payload, "payload_kg": outcome.detection.params.payload_kg,
    }


def _collision_text(free: bool | None, clearance_mm: float | None) -> tuple[str, str]:
    """(collision free, clearance) cells of the inspector table."""
    if free is None:
        return "not checked", "-"
    return ("yes" if free else "no (collides)",
            "-" if clearance_mm is None else f"{clearance_mm:.1f} mm")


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
    free, clearance = _collision_text(info.get("collision_free"), info.get("clearance_mm"))
    rows += [("collision free", free), ("clearance (gripper to scene)", clearance)]
    pay = info.get("payload")
    rows += [("payload", payload_text(pay, info.get("payload_kg")))]
    if pay is not None:
        rows += [("payload terms", payload_details(pay))]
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


class InspectorActions(Protocol):
    """The app actions of the 'Grasps' tab."""

    def select_grasp(self, rank: int) -> None:
        """Inspect grasp ``rank`` (0-based)."""
        ...

    def set_debug(self, enabled: bool) -> int:
        """Edge-wrapping debug mode on/off."""
        ...

    def set_params(self, **overrides: Any) -> int:
        """Change detection parameters (here ``payload_kg``)."""
        ...


class InspectorPanel:
    """The 'Grasps' tab: grasp selection, the inspector table, the edge-wrapping debug mode."""

    def __init__(self, host: PanelHost, actions: InspectorActions) -> None:
        gui = host.server.gui
        cb = host.gui_callback
        self.rank = gui.add_number(
            "Selected grasp", initial_value=1, min=1, max=1, step=1,
            hint="Rank of the inspected grasp (1 = best); clicking a gripper in the 3D view "
                 "selects it too.")
        self.debug = gui.add_checkbox(
            "Edge-wrapping debug", initial_value=False,
            hint="Also match without the F_Std penalty and show the grasps that would win "
                 "then (magenta): the effect of the penalty on edges between surfaces.")
        self.payload_kg = gui.add_number(
            "Payload to hold (kg)", initial_value=0.0, min=0.0, max=1000.0, step=0.1,
            hint="Mass the grasps must hold, as 'studio detect --payload-kg' (0 = none): a "
                 "grasp that cannot is replaced by a footprint that can at its pixel, else "
                 "ranked after those that can.")
        self.text = gui.add_markdown("Waiting for the first matching...")
        self.debug_text = gui.add_markdown(debug_markdown(None, False, 0.15))
        self.rank.on_update(cb(lambda e: actions.select_grasp(int(self.rank.value) - 1)))
        self.debug.on_update(cb(lambda e: actions.set_debug(bool(self.debug.value))))
        self.payload_kg.on_update(cb(lambda e: actions.set_params(
            payload_kg=float(self.payload_kg.value) or None)))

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
