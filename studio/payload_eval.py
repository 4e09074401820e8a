"""Payload success (issue 31, part 4): do the returned grasps hold their objects?

A synthetic scene's objects carry a mass (density class x mesh volume), a mass class and a
true centre of mass (scene.json ``objects``: ``mass_kg``, ``mass_class_kg``,
``com_camera_m``), and the scene's ``T_bin_camera`` gives the true gravity (the bin frame's
-z). A grasp *holds* its object when, under the same static model (:mod:`studio.payload`, its
sealed cups, the gripper's safety factor), its ``max_kg`` at the object's true centre of mass
and the true gravity is at least the object's true mass.

Per object the grasp that counts is the first returned on it (the one a cell executes):

* **Payload** = % of the objects with a returned grasp whose first grasp is feasible and holds;
* **Payload, ranked** = the same with ``payload_kg`` = each object's mass class (the way a cell
  knows its items): the detection is run once per mass class of the scene (its grasps that
  cannot hold the mass replaced by another footprint at the pixel that can, then ranked last)
  and each object judged by its first grasp in the run of its own class; **Payload, strict**
  takes only grasps whose estimate reaches the class (an object may then get none) and
  **Objects, ranked / strict** are the Objects figure of those runs;
* **CoM within 20 %** = % of the grasps on objects with a mass whose estimated centre of mass
  lies within 20 % of the object's size (its largest dimension) of the true one;
* per gripper: **Holds** = % of that gripper's feasible grasps that hold their object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from .payload_scene import grasp_payload, gravity_direction
from .poses import Grasp

__all__ = ["ObjectMass", "PayloadTruth", "PayloadOutcome", "scene_truth", "judge_payload",
           "payload_metrics", "gripper_payload_metrics", "payload_report", "COM_TOLERANCE"]

#: The estimated centre of mass counts as right within this share of the object's size.
COM_TOLERANCE = 0.2
#: dims_mm keys that are not lengths (counts, flags, texture scales).
_NOT_LENGTHS = {"lying", "rows", "cols", "wrinkle", "wavelength", "card"}


@dataclass(frozen=True)
class ObjectMass:
    """One object's ground truth for the payload."""

    mass_kg: float
    mass_class_kg: float
    com_camera_m: tuple[float, float, float]
    size_mm: float
    """The object's largest dimension (a radius counts twice)."""


@dataclass(frozen=True)
class PayloadTruth:
    """A scene's payload ground truth: gravity (camera frame) and its objects by id."""

    gravity: tuple[float, float, float]
    objects: dict[int, ObjectMass]

    def classes(self) -> list[float]:
        """The scene's mass classes (kg), ascending."""
        return sorted({o.mass_class_kg for o in self.objects.values()})


@dataclass(frozen=True)
class PayloadOutcome:
    """One grasp judged for its payload."""

    gripper: str
    holds: bool
    """Its payload at the true centre of mass and gravity reaches the object's true mass."""
    estimated_kg: float
    """Its payload as detected (estimated centre of mass)."""
    mass_class_kg: float
    com_error: float | None
    """|estimated - true centre of mass| / the object's size; None without an estimate."""


def _size_mm(dims: dict[str, Any]) -> float:
    """Largest dimension of an object from its scene.json dims_mm."""
    lengths = [2 * float(v) if "radius" in k else float(v) for k, v in dims.items()
               if k not in _NOT_LENGTHS and isinstance(v, (int, float))]
    return max(lengths) if lengths else float("nan")


def scene_truth(meta: dict[str, Any]) -> PayloadTruth | None:
    """The payload ground truth of a scene's scene.json, None unless its objects have masses."""
    objs = {}
    for o in meta.get("objects") or []:
        if "mass_kg" in o and "com_camera_m" in o:
            objs[int(o["id"])] = ObjectMass(float(o["mass_kg"]), float(o["mass_class_kg"]),
                                            tuple(map(float, o["com_camera_m"])),
                                            _size_mm(o.get("dims_mm", {})))
    if not objs or meta.get("T_bin_camera") is None:
        return None
    g, _ = gravity_direction(np.asarray(meta["T_bin_camera"], np.float64), None)
    return PayloadTruth(tuple(float(x) for x in g), objs)


def judge_payload(g: Grasp, object_id: int, truth: PayloadTruth | None) -> PayloadOutcome | None:
    """The payload outcome of a grasp on object ``object_id``; None off objects with a mass or
    for a grasp without a payload."""
    obj = truth.objects.get(int(object_id)) if truth is not None else None
    if obj is None or g.payload is None:
        return None
    true = grasp_payload(g, obj.com_camera_m, truth.gravity)
    err = None
    if g.payload.com_camera_m is not None and obj.size_mm > 0:
        d = np.asarray(g.payload.com_camera_m) - np.asarray(obj.com_camera_m)
        err = float(np.linalg.norm(d)) * 1000.0 / obj.size_mm
    return PayloadOutcome(g.gripper, bool(true is not None and true.max_kg >= obj.mass_kg),
                          float(g.payload.max_kg), obj.mass_class_kg, err)


def _pct(num: int, den: int) -> float:
    """num / den in percent, NaN for an empty denominator."""
    return 100.0 * num / den if den else float("nan")


def payload_metrics(results: Sequence[Any]) -> dict[str, float]:
    """Payload, Payload ranked / strict, Objects strict and CoM within 20 % over scene results
    (:class:`studio.evaluation.SceneResult`, whose outcomes carry ``payload``)."""
    firsts = {"blind": [0, 0], "ranked": [0, 0], "strict": [0, 0]}
    reached = {"ranked": [0, 0], "strict": [0, 0]}
    errors: list[float] = []
    for r in results:
        blind = _by_object(r.outcomes)
        errors += [o.payload.com_error for outs in blind.values() for o in outs
                   if o.payload.com_error is not None]
        for oid, outs in blind.items():
            firsts["blind"][1] += 1
            firsts["blind"][0] += bool(outs[0].feasible and outs[0].payload.holds)
        runs = getattr(r, "payload_runs", None) or {}
        if not runs:
            continue
        hit = {"ranked": set(), "strict": set()}
        for c, outcomes in runs.items():
            for oid, outs in _by_object(outcomes).items():
                if outs[0].payload.mass_class_kg != c:
                    continue  # judged in the run of its own class
                meets = [o for o in outs if o.payload.estimated_kg >= c]
                for k, pick, pool in (("ranked", outs[0], outs),
                                      ("strict", meets[0] if meets else None, meets)):
                    if pick is not None:
                        firsts[k][1] += 1
                        firsts[k][0] += bool(pick.feasible and pick.payload.holds)
                    if any(o.feasible for o in pool):
                        hit[k].add(oid)
        for k in reached:
            reached[k][0] += min(len(hit[k]), r.graspable_objects)
            reached[k][1] += r.graspable_objects
    return {
        "payload": _pct(*firsts["blind"]),
        "payload_ranked": _pct(*firsts["ranked"]),
        "payload_strict": _pct(*firsts["strict"]),
        "objects_ranked": _pct(*reached["ranked"]),
        "objects_strict": _pct(*reached["strict"]),
        "com_within": _pct(sum(e <= COM_TOLERANCE for e in errors), len(errors)),
        "com_grasps": float(len(errors)),
        "payload_objects": float(firsts["blind"][1]),
    }


def _by_object(outcomes: Iterable[Any]) -> dict[int, list[Any]]:
    """Outcomes with a payload judgement by object id, in grasp order."""
    out: dict[int, list[Any]] = {}
    for o in outcomes:
        if o.payload is not None:
            out.setdefault(o.object_id, []).append(o)
    return out


def gripper_payload_metrics(results: Sequence[Any]) -> dict[str, dict[str, float]]:
    """Per gripper: its feasible grasps on objects with a mass, and the % that hold them."""
    out: dict[str, list[int]] = {}
    for r in results:
        for o in r.outcomes:
            if o.payload is not None and o.feasible:
                c = out.setdefault(o.payload.gripper, [0, 0])
                c[0] += o.payload.holds
                c[1] += 1
    return {g: {"grasps": float(n), "holds": _pct(h, n)} for g, (h, n) in sorted(out.items())}


def _f(v: float) -> str:
    """A percentage, or a dash when unknown."""
    return f"{v:.1f}%" if math.isfinite(v) else "-"


def payload_report(table: dict[str, dict[str, dict[str, float]]],
                   grippers: Iterable[tuple[str, str, dict[str, dict[str, float]]]] = ()
                   ) -> list[str]:
    """Markdown lines: Payload success per category and method, then per gripper; empty when
    no scene has payload ground truth."""
    rows = [(c, m, r) for c, ms in table.items() for m, r in ms.items()
            if math.isfinite(r.get("payload", float("nan")))]
    if not rows:
        return []
    lines = ["| Category | method | Payload | Payload, ranked | Payload, strict | Objects | "
             "Objects, ranked | Objects, strict | CoM within 20 % |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for c, m, r in rows:
        lines.append(f"| {c} | {m} | {_f(r['payload'])} | {_f(r['payload_ranked'])} | "
                     f"{_f(r['payload_strict'])} | {_f(r['objects'])} | "
                     f"{_f(r['objects_ranked'])} | {_f(r['objects_strict'])} | "
                     f"{_f(r['com_within'])} |")
    per = [(c, m, g, v) for c, m, gs in grippers for g, v in gs.items()]
    if per:
        lines += ["", "| Category | method | gripper | feasible grasps | Holds |",
                  "|---|---|---|---:|---:|"]
        lines += [f"| {c} | {m} | {g} | {v['grasps']:.0f} | {_f(v['holds'])} |"
                  for c, m, g, v in per]
    return lines
