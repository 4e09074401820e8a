"""Footprint edits as pure functions: each returns a new, fully validated :class:`Gripper`.

Every edit goes through the YAML mapping (:func:`gripper_to_dict` -> change ->
:func:`parse_gripper`), so the dashboard accepts exactly what a footprint file accepts, and an
invalid edit (overlapping cups, an empty group, a non-positive radius) raises the same
:class:`StudioError` the file would.
Lengths are millimetres in the tool frame (x along the gripper, y = z x x).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Iterable

from ..errors import StudioError
from ..footprints import NAME_RE, Gripper, gripper_to_dict, parse_gripper, sanitize_name

__all__ = [
    "rebuild",
    "set_cup",
    "add_cup",
    "remove_cup",
    "groups_to_text",
    "parse_groups_text",
    "set_groups",
    "set_symmetry",
    "rename",
    "duplicate",
    "editable_cups",
    "move_cups",
    "add_cup_at",
    "snap_mm",
    "mirror_partner",
]

#: Gap between a new cup and the outermost existing one (mm).
NEW_CUP_GAP_MM = 5.0


def _source(g: Gripper) -> Path:
    """The path named in error messages: the gripper's file, or ``<name>.yaml`` for new ones."""
    return g.source if g.source is not None else Path(f"{g.name}.yaml")


def rebuild(g: Gripper, data: dict[str, Any]) -> Gripper:
    """Validate an edited mapping of ``g`` and return the new gripper (keeps ``g.source``)."""
    new = parse_gripper(data, _source(g))
    return new if g.source is not None else _without_source(new)


def _without_source(g: Gripper) -> Gripper:
    """``g`` with no source file (grippers created in the editor)."""
    import dataclasses

    return dataclasses.replace(g, source=None)


def editable_cups(g: Gripper) -> bool:
    """True if the gripper's cups are geometric (circle/rect), not masks from a footprint PNG."""
    return g.image_file is None


def _require_editable(g: Gripper) -> None:
    """Refuse cup edits of image footprints (their cups are the PNG's blobs)."""
    if not editable_cups(g):
        raise StudioError("cups of an image footprint come from its PNG; edit the image instead",
                          file=_source(g), field="image.file", actual=g.image_file)


def _finite(value: float, field: str, g: Gripper) -> float:
    """``value`` as a finite float, else StudioError naming the field."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise StudioError("must be a number", file=_source(g), field=field, actual=value) from exc
    if not math.isfinite(v):
        raise StudioError("must be finite", file=_source(g), field=field, actual=value)
    return v


def set_cup(
    g: Gripper,
    cup_id: str,
    *,
    x_mm: float,
    y_mm: float,
    radius_mm: float | None = None,
    width_mm: float | None = None,
    height_mm: float | None = None,
    shape: str | None = None,
) -> Gripper:
    """Move/resize cup ``cup_id``: centre (x_mm, y_mm), circle radius or rect sides (mm)."""
    _require_editable(g)
    d = gripper_to_dict(g)
    for i, e in enumerate(d["cups"]):
        if e["id"] != cup_id:
            continue
        fld = f"cups[{i}]"
        e["x"] = _finite(x_mm, f"{fld}.x", g)
        e["y"] = _finite(y_mm, f"{fld}.y", g)
        kind = shape or e.get("shape", "circle")
        if kind == "circle":
            r = radius_mm if radius_mm is not None else e.get("radius", 0.5 * max(
                e.get("width", 20.0), e.get("height", 20.0)))
            for k in ("shape", "width", "height"):
                e.pop(k, None)
            e["radius"] = _finite(r, f"{fld}.radius", g)
        elif kind == "rect":
            w = width_mm if width_mm is not None else e.get("width", 2 * e.get("radius", 10.0))
            h = height_mm if height_mm is not None else e.get("height", 2 * e.get("radius", 10.0))
            e.pop("radius", None)
            e.update(shape="rect", width=_finite(w, f"{fld}.width", g),
                     height=_finite(h, f"{fld}.height", g))
        else:
            raise StudioError("unknown cup shape", file=_source(g), field=f"{fld}.shape",
                              expected="circle or rect", actual=kind)
        return rebuild(g, d)
    raise StudioError("unknown cup id", file=_source(g), field="cups",
                      expected=f"one of {[c.id for c in g.cups]}", actual=cup_id)


def _next_cup_id(taken: Iterable[str]) -> str:
    """The first free id among a..z, then c1, c2, ..."""
    used = set(taken)
    for ch in "abcdefghijklmnopqrstuvwxyz":
        if ch not in used:
            return ch
    k = 1
    while f"c{k}" in used:
        k += 1
    return f"c{k}"


def add_cup(g: Gripper) -> tuple[Gripper, str]:
    """Add a circular cup beside the outermost one on +x (same radius as the others): (g, id)."""
    _require_editable(g)
    d = gripper_to_dict(g)
    radii = [c.radius_mm for c in g.cups if c.shape == "circle"]
    r = sorted(radii)[len(radii) // 2] if radii else 10.0
    x_edge = max(c.x_mm + (c.radius_mm if c.shape == "circle" else c.width_mm / 2) for c in g.cups)
    new_id = _next_cup_id(c.id for c in g.cups)
    d["cups"].append({"id": new_id, "x": round(x_edge + NEW_CUP_GAP_MM + r, 3), "y": 0,
                      "radius": r})
    return rebuild(g, d), new_id


def remove_cup(g: Gripper, cup_id: str) -> Gripper:
    """Remove a cup and drop it from every group; groups left empty are removed."""
    _require_editable(g)
    if cup_id not in [c.id for c in g.cups]:
        raise StudioError("unknown cup id", file=_source(g), field="cups", actual=cup_id)
    if len(g.cups) == 1:
        raise StudioError("a gripper needs at least one cup", file=_source(g), field="cups",
                          actual=f"removing {cup_id}, the last cup")
    d = gripper_to_dict(g)
    d["cups"] = [e for e in d["cups"] if e["id"] != cup_id]
    groups = {k: [m for m in v if m != cup_id] for k, v in d["activation_groups"].items()}
    groups = {k: v for k, v in groups.items() if v}
    d["activation_groups"] = groups or {"all": [e["id"] for e in d["cups"]]}
    return rebuild(g, d)


def move_cups(g: Gripper, centres: dict[str, tuple[float, float]]) -> Gripper:
    """Move several cups at once to (x_mm, y_mm) (validated once: a mirrored pair may pass
    through each other's old place)."""
    _require_editable(g)
    d = gripper_to_dict(g)
    ids = [e["id"] for e in d["cups"]]
    for cup_id in centres:
        if cup_id not in ids:
            raise StudioError("unknown cup id", file=_source(g), field="cups", actual=cup_id)
    for i, e in enumerate(d["cups"]):
        if e["id"] in centres:
            x, y = centres[e["id"]]
            e["x"], e["y"] = _finite(x, f"cups[{i}].x", g), _finite(y, f"cups[{i}].y", g)
    return rebuild(g, d)


def add_cup_at(g: Gripper, x_mm: float, y_mm: float) -> tuple[Gripper, str]:
    """Add a round cup (the median radius) at (x_mm, y_mm), also to every group that holds all
    cups: (gripper, new id)."""
    _require_editable(g)
    d = gripper_to_dict(g)
    radii = [c.radius_mm for c in g.cups if c.shape == "circle"]
    r = sorted(radii)[len(radii) // 2] if radii else 10.0
    new_id = _next_cup_id(c.id for c in g.cups)
    d["cups"].append({"id": new_id, "x": _finite(x_mm, "x", g), "y": _finite(y_mm, "y", g),
                      "radius": r})
    every = {c.id for c in g.cups}
    for members in d["activation_groups"].values():
        if set(members) == every:
            members.append(new_id)
    return rebuild(g, d), new_id


def snap_mm(value_mm: float, grid_mm: float) -> float:
    """``value_mm`` on a grid of ``grid_mm`` (0: no snapping), mm."""
    return float(value_mm) if grid_mm <= 0 else round(round(value_mm / grid_mm) * grid_mm, 6)


def mirror_partner(g: Gripper, cup_id: str, tol_mm: float = 0.5) -> str | None:
    """The cup at the mirror image (-x, y) of ``cup_id`` (mirror about the tool y axis), None
    if there is none or it is the cup itself (a cup on the axis)."""
    c = g.cup(cup_id)
    for o in g.cups:
        if o.id != cup_id and math.hypot(o.x_mm + c.x_mm, o.y_mm - c.y_mm) <= tol_mm:
            return o.id
    return None


def groups_to_text(g: Gripper) -> str:
    """Activation groups as editable text, one ``name: id id ...`` line per group."""
    return "\n".join(f"{name}: {' '.join(ids)}" for name, ids in g.activation_groups)


def parse_groups_text(text: str, g: Gripper) -> dict[str, list[str]]:
    """Parse ``name: id id`` lines (ids separated by spaces or commas) into a group mapping."""
    groups: dict[str, list[str]] = {}
    for lineno, line in enumerate(str(text).splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if ":" not in line:
            raise StudioError("each line must read 'group-name: cup ids'", file=_source(g),
                              field=f"activation_groups line {lineno}", actual=line)
        name, _, rest = line.partition(":")
        name = name.strip()
        if name in groups:
            raise StudioError("group defined twice", file=_source(g),
                              field=f"activation_groups line {lineno}", actual=name)
        groups[name] = [m for m in re.split(r"[\s,]+", rest.strip()) if m]
    if not groups:
        raise StudioError("at least one activation group is needed", file=_source(g),
                          field="activation_groups", expected="lines like 'all: a b c'",
                          actual=text)
    return groups


def set_groups(g: Gripper, text: str) -> Gripper:
    """Replace the activation groups by those written in ``text`` (:func:`groups_to_text`)."""
    d = gripper_to_dict(g)
    d["activation_groups"] = parse_groups_text(text, g)
    return rebuild(g, d)


def set_symmetry(g: Gripper, symmetry_deg: float) -> Gripper:
    """Set the rotational symmetry (degrees in (0, 360]): yaws in [0, symmetry) are searched."""
    d = gripper_to_dict(g)
    d["symmetry_deg"] = _finite(symmetry_deg, "symmetry_deg", g)
    return rebuild(g, d)


def rename(g: Gripper, name: str, taken: Iterable[str] = ()) -> Gripper:
    """Rename the gripper to ``sanitize_name(name)``; a name used by another gripper raises."""
    new = sanitize_name(name)
    if not NAME_RE.match(new):  # pragma: no cover - sanitize_name always matches
        raise StudioError("invalid gripper name", file=_source(g), field="name", actual=name)
    if new != g.name and new in set(taken):
        raise StudioError("another gripper in the library has this name", file=_source(g),
                          field="name", actual=new)
    d = gripper_to_dict(g)
    d["name"] = new
    return _without_source(rebuild(g, d)) if new != g.name else g


def duplicate(g: Gripper, taken: Iterable[str]) -> Gripper:
    """A copy named ``<name>-copy`` (``-copy-2`` ... if taken), with no source file yet."""
    used = set(taken)
    base = sanitize_name(f"{g.name}-copy")[:58]
    name, k = base, 2
    while name in used:
        name, k = f"{base}-{k}", k + 1
    d = gripper_to_dict(g)
    d["name"] = name
    return _without_source(rebuild(g, d))
