"""Footprint files as data: validation of the parsed YAML mapping and footprint PNG import.

:func:`parse_gripper` turns a mapping (README: Footprint files) into a :class:`Gripper`, with a
:class:`StudioError` naming the file, field and value for anything it refuses; image
footprints (``image: {file, mm_per_px}``) become one cup per connected white area.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import StudioError
from ..params.spec import is_finite
from ..scene_io import read_png
from .model import (DEFAULT_FRICTION, DEFAULT_SAFETY_FACTOR, DEFAULT_VACUUM_KPA, MAX_CUPS, MAX_KERNEL_PX, MAX_REACH_MM, MIN_CUP_MM, MIN_MM_PER_PX, NAME_RE,
                    UNITS_TO_MM, Body, Cup, Gripper, cups_overlap, sanitize_name)

__all__ = ["parse_gripper", "gripper_from_image"]


def _num(value: Any, src: Path | None, fld: str, *, positive: bool = False) -> float:
    """A finite number (optionally > 0), else StudioError naming the field."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudioError("must be a number", file=src, field=fld, actual=value)
    if not is_finite(value):
        raise StudioError("must be finite", file=src, field=fld, actual=value)
    if positive and value <= 0:
        raise StudioError("must be positive", file=src, field=fld, expected="> 0", actual=value)
    return float(value)


def _check_keys(d: dict[str, Any], allowed: set[str], src: Path | None, fld: str) -> None:
    """Refuse unknown keys (typos would otherwise be silently ignored)."""
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise StudioError("unknown key", file=src, field=f"{fld}.{unknown[0]}" if fld else unknown[0],
                          expected=f"one of {sorted(allowed)}", actual=unknown[0])


def _parse_cup(d: Any, i: int, scale: float, src: Path | None) -> Cup:
    """One entry of ``cups`` -> Cup (lengths converted to mm)."""
    fld = f"cups[{i}]"
    if not isinstance(d, dict):
        raise StudioError("must be a mapping like {id: a, x: 0, y: 0, radius: 10}", file=src,
                          field=fld, actual=d)
    _check_keys(d, {"id", "x", "y", "radius", "shape", "width", "height", "lip", "area"}, src,
                fld)
    cid = d.get("id")
    if not isinstance(cid, (str, int)) or isinstance(cid, bool) or str(cid) == "":
        raise StudioError("missing or invalid cup id", file=src, field=f"{fld}.id", actual=cid)
    cid = str(cid)
    if not re.match(r"^[A-Za-z0-9_-]{1,32}$", cid):
        raise StudioError("cup id must be 1-32 letters, digits, '_' or '-'", file=src,
                          field=f"{fld}.id", actual=cid)
    x = _num(d.get("x", 0.0), src, f"{fld}.x") * scale
    y = _num(d.get("y", 0.0), src, f"{fld}.y") * scale
    shape = d.get("shape", "circle")
    if not isinstance(shape, str):
        raise StudioError("unknown cup shape", file=src, field=f"{fld}.shape",
                          expected="circle or rect", actual=shape)
    if shape == "circle":
        if "radius" not in d:
            raise StudioError("missing required key", file=src, field=f"{fld}.radius")
        r = _num(d["radius"], src, f"{fld}.radius", positive=True) * scale
        return Cup(cid, x, y, "circle", radius_mm=r,
                   **_seal_fields(d, r, math.pi * r * r, scale, src, fld))
    if shape == "rect":
        for k in ("width", "height"):
            if k not in d:
                raise StudioError("missing required key", file=src, field=f"{fld}.{k}")
        w = _num(d["width"], src, f"{fld}.width", positive=True) * scale
        h = _num(d["height"], src, f"{fld}.height", positive=True) * scale
        return Cup(cid, x, y, "rect", width_mm=w, height_mm=h,
                   **_seal_fields(d, 0.5 * min(w, h), w * h, scale, src, fld))
    raise StudioError("unknown cup shape", file=src, field=f"{fld}.shape",
                      expected="circle or rect", actual=shape)


def _seal_fields(d: dict[str, Any], half_mm: float, outer_mm2: float, scale: float,
                 src: Path | None, fld: str) -> dict[str, float | None]:
    """A cup's optional ``lip`` (width, file units; 0 <= lip < radius or half the pad's smaller
    side) and ``area`` (effective area, file units squared; 0 < area <= the cup's outline)."""
    out: dict[str, float | None] = {"lip_mm": None, "effective_area_mm2": None}
    if d.get("lip") is not None:
        lip = _num(d["lip"], src, f"{fld}.lip") * scale
        if not 0 <= lip < half_mm:
            raise StudioError("lip must be at least 0 and narrower than the cup's half size",
                              file=src, field=f"{fld}.lip", expected=f"0 <= lip < {half_mm:g} mm",
                              actual=d["lip"])
        out["lip_mm"] = lip
    if d.get("area") is not None:
        area = _num(d["area"], src, f"{fld}.area", positive=True) * scale * scale
        if area > outer_mm2 * (1 + 1e-9):
            raise StudioError("effective area larger than the cup", file=src, field=f"{fld}.area",
                              expected=f"<= {outer_mm2:g} mm^2", actual=d["area"])
        out["effective_area_mm2"] = area
    return out


#: The payload fields of a footprint file: name -> (default, smallest, largest, unit).
PAYLOAD_FIELDS = {"vacuum_kpa": (DEFAULT_VACUUM_KPA, 0.0, 101.325, "kPa"),
                  "friction": (DEFAULT_FRICTION, 0.0, 5.0, ""),
                  "safety_factor": (DEFAULT_SAFETY_FACTOR, 1.0, 100.0, "")}


def _payload_fields(data: dict[str, Any], src: Path | None) -> dict[str, float]:
    """``vacuum_kpa`` (0 < v <= 101.325: below atmospheric), ``friction`` (0..5) and
    ``safety_factor`` (1..100), each with its default when absent."""
    out = {}
    for key, (default, lo, hi, unit) in PAYLOAD_FIELDS.items():
        v = _num(data[key], src, key) if data.get(key) is not None else default
        if not (lo < v <= hi if key == "vacuum_kpa" else lo <= v <= hi):
            bound = f"> {lo:g} and <= {hi:g}" if key == "vacuum_kpa" else f"{lo:g}..{hi:g}"
            raise StudioError("out of range", file=src, field=key,
                              expected=f"{bound} {unit}".strip(), actual=data[key])
        out[key] = v
    return out


def _validate_cups(cups: list[Cup], src: Path | None) -> None:
    """Unique ids, bounded reach, no overlapping contact areas."""
    if not cups:
        raise StudioError("a gripper needs at least one cup", file=src, field="cups")
    if len(cups) > MAX_CUPS:
        raise StudioError("too many cups", file=src, field="cups", expected=f"<= {MAX_CUPS}",
                          actual=len(cups))
    seen: dict[str, int] = {}
    for i, c in enumerate(cups):
        if c.id in seen:
            raise StudioError("duplicate cup id", file=src, field=f"cups[{i}].id", actual=c.id)
        seen[c.id] = i
        small = [v for v in (c.radius_mm, c.width_mm, c.height_mm) if v and v < MIN_CUP_MM]
        if c.shape in ("circle", "rect") and small:
            raise StudioError("cup absurdly small", file=src, field=f"cups[{i}]",
                              expected=f">= {MIN_CUP_MM} mm", actual=f"{small[0]:g} mm")
        if c.reach_mm > MAX_REACH_MM:
            raise StudioError("cup lies absurdly far from the tool centre", file=src,
                              field=f"cups[{i}]", expected=f"reach <= {MAX_REACH_MM} mm",
                              actual=f"{c.reach_mm:.0f} mm")
    for i, a in enumerate(cups):
        for j in range(i + 1, len(cups)):
            if cups_overlap(a, cups[j]):
                raise StudioError("cups overlap", file=src, field=f"cups[{i}]/cups[{j}]",
                                  actual=f"{a.id} and {cups[j].id}")


def _parse_groups(d: Any, cups: list[Cup], src: Path | None) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``activation_groups`` -> ordered (name, cup ids) pairs; default: one group 'all'."""
    ids = [c.id for c in cups]
    if d is None:
        return (("all", tuple(ids)),)
    if not isinstance(d, dict) or not d:
        raise StudioError("must be a non-empty mapping group -> [cup ids]", file=src,
                          field="activation_groups", actual=d)
    out = []
    for name, members in d.items():
        fld = f"activation_groups.{name}"
        if not isinstance(name, str) or not NAME_RE.match(name):
            raise StudioError("group name must match [a-z0-9-]", file=src, field=fld, actual=name)
        if not isinstance(members, list):
            raise StudioError("must be a list of cup ids", file=src, field=fld, actual=members)
        if not members:
            raise StudioError("empty activation group", file=src, field=fld, actual=members)
        for m in members:
            if isinstance(m, bool) or not isinstance(m, (str, int)):
                raise StudioError("cup ids must be names", file=src, field=fld,
                                  expected=f"one of {ids}", actual=m)
        members = [str(m) for m in members]
        for m in members:
            if m not in ids:
                raise StudioError("unknown cup id", file=src, field=fld,
                                  expected=f"one of {ids}", actual=m)
        if len(set(members)) != len(members):
            raise StudioError("cup listed twice in a group", file=src, field=fld, actual=members)
        out.append((name, tuple(members)))
    return tuple(out)


def _parse_body(b: dict, scale: float, units: str, src: Path | None) -> Body:
    """The ``body`` entry: a box (length, width, height), a mesh file, or both (the box is then
    only drawn); a mesh's box defaults to its bounds. The mesh is in ``mesh_units`` (default:
    the file's units)."""
    columns, mesh_file = None, None
    mesh_units = b.get("mesh_units", units)
    if not isinstance(mesh_units, str) or mesh_units not in UNITS_TO_MM:
        raise StudioError("unknown units", file=src, field="body.mesh_units",
                          expected=f"one of {sorted(UNITS_TO_MM)}", actual=mesh_units)
    if b.get("mesh") is not None:
        mesh_file = b["mesh"]
        if not isinstance(mesh_file, str) or not mesh_file.strip():
            raise StudioError("must be a mesh file path (STL, OBJ, PLY)", file=src,
                              field="body.mesh", actual=mesh_file)
        from .body_mesh import body_columns

        path = Path(mesh_file)
        if not path.is_absolute() and src is not None:
            path = src.parent / path
        columns = body_columns(path, UNITS_TO_MM[mesh_units], src)
    given = [k for k in ("length", "width", "height") if k in b]
    if columns is not None and not given:
        c = np.asarray(columns)
        dims = [float(c[:, 1].max() - c[:, 0].min()), float(c[:, 3].max() - c[:, 2].min()),
                float(-c[:, 4].min())]
        return Body(*(max(d, 1e-3) for d in dims), mesh_file, mesh_units, columns)
    dims = []
    for k in ("length", "width", "height"):
        if k not in b:
            raise StudioError("missing required key", file=src, field=f"body.{k}")
        dims.append(_num(b[k], src, f"body.{k}", positive=True) * scale)
    return Body(*dims, mesh_file, mesh_units, columns)


def parse_gripper(data: Any, source: str | os.PathLike[str] | None = None) -> Gripper:
    """Validate a gripper mapping (the parsed YAML) and build a Gripper; lengths end up in mm."""
    src = Path(source) if source is not None else None
    if not isinstance(data, dict):
        raise StudioError("a footprint file must be a YAML mapping", file=src,
                          actual=type(data).__name__)
    _check_keys(data, {"name", "units", "symmetry_deg", "body", "cups", "activation_groups",
                       "description", "image", *PAYLOAD_FIELDS}, src, "")
    name = data.get("name")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise StudioError("name must be 1-64 characters of [a-z0-9-], starting alphanumeric",
                          file=src, field="name", actual=name)
    units = data.get("units", "mm")
    if not isinstance(units, str) or units not in UNITS_TO_MM:
        raise StudioError("unknown units", file=src, field="units",
                          expected=f"one of {sorted(UNITS_TO_MM)}", actual=units)
    scale = UNITS_TO_MM[units]
    sym = _num(data.get("symmetry_deg", 360.0), src, "symmetry_deg", positive=True)
    if sym > 360:
        raise StudioError("must be in (0, 360]", file=src, field="symmetry_deg", actual=sym)
    body = None
    if data.get("body") is not None:
        b = data["body"]
        if not isinstance(b, dict):
            raise StudioError("must be {length, width, height} and/or {mesh}", file=src,
                              field="body", actual=b)
        _check_keys(b, {"length", "width", "height", "mesh", "mesh_units"}, src, "body")
        body = _parse_body(b, scale, units, src)
    description = data.get("description", "")
    if not isinstance(description, (str, int, float)) or isinstance(description, bool):
        raise StudioError("must be text", file=src, field="description",
                          actual=type(description).__name__)
    description = str(description)
    image_file = None
    if data.get("image") is not None:
        if data.get("cups") is not None:
            raise StudioError("give either cups or image, not both", file=src, field="image")
        cups, image_file = _cups_from_image_entry(data["image"], src)
    else:
        raw = data.get("cups")
        if raw is None:
            raise StudioError("missing required key", file=src, field="cups")
        if not isinstance(raw, list):
            raise StudioError("must be a list of cups", file=src, field="cups", actual=raw)
        cups = [_parse_cup(c, i, scale, src) for i, c in enumerate(raw)]
    _validate_cups(cups, src)
    groups = _parse_groups(data.get("activation_groups"), cups, src)
    return Gripper(name, tuple(cups), groups, sym, body, description, src, image_file,
                   **_payload_fields(data, src))


# ----------------------------------------------------------------------------------------------
# footprint images


def _cups_from_mask(mask: np.ndarray, mm_per_px: float, src: Path | None) -> list[Cup]:
    """Connected components of a contact mask -> image cups, centred on the image centre."""
    if mm_per_px <= 0 or not math.isfinite(mm_per_px):
        raise StudioError("must be positive", file=src, field="mm_per_px", actual=mm_per_px)
    if mm_per_px < MIN_MM_PER_PX:
        raise StudioError("absurdly fine footprint image", file=src, field="mm_per_px",
                          expected=f">= {MIN_MM_PER_PX} mm per pixel", actual=mm_per_px)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
    if n <= 1:
        raise StudioError("footprint image has no contact (white) pixels", file=src)
    if n - 1 > MAX_CUPS:
        raise StudioError("too many separate contact areas", file=src,
                          expected=f"<= {MAX_CUPS}", actual=n - 1)
    h, w = mask.shape
    ocx, ocy = (w - 1) / 2.0, (h - 1) / 2.0
    cups = []
    for k in range(1, n):
        x0, y0, bw, bh, _ = stats[k]
        cx, cy = int(round(centroids[k][0])), int(round(centroids[k][1]))
        half_w = max(cx - x0, x0 + bw - 1 - cx)
        half_h = max(cy - y0, y0 + bh - 1 - cy)
        sub = np.zeros((2 * half_h + 1, 2 * half_w + 1), bool)
        ys, xs = np.nonzero(labels == k)
        sub[ys - cy + half_h, xs - cx + half_w] = True
        cups.append(Cup(f"c{k}", (cx - ocx) * mm_per_px, (cy - ocy) * mm_per_px, "mask",
                        mask=sub, mm_per_px=mm_per_px))
    return cups


def _read_mask_png(path: Path) -> np.ndarray:
    """A footprint PNG as a bool mask (white = contact)."""
    if not path.is_file():
        raise StudioError("footprint image not found", file=path)
    # read_png checks the header first: a small file that decodes to gigapixels is refused
    return read_png(path, flags=cv2.IMREAD_GRAYSCALE, max_side_px=MAX_KERNEL_PX) >= 128


def _cups_from_image_entry(entry: Any, src: Path | None) -> tuple[list[Cup], str]:
    """The ``image: {file, mm_per_px}`` entry of a YAML file -> image cups."""
    if not isinstance(entry, dict):
        raise StudioError("must be {file: footprint.png, mm_per_px: 0.5}", file=src, field="image",
                          actual=entry)
    _check_keys(entry, {"file", "mm_per_px"}, src, "image")
    fname = entry.get("file")
    if not isinstance(fname, str) or not fname:
        raise StudioError("missing image file name", file=src, field="image.file")
    if "mm_per_px" not in entry:
        raise StudioError("missing required key", file=src, field="image.mm_per_px")
    mm_per_px = _num(entry["mm_per_px"], src, "image.mm_per_px", positive=True)
    base = src.parent if src is not None else Path.cwd()
    img_path = (base / fname).resolve()
    if src is not None and base.resolve() not in img_path.parents:
        raise StudioError("image must lie in the footprint file's folder", file=src,
                          field="image.file", actual=fname)
    return _cups_from_mask(_read_mask_png(img_path), mm_per_px, img_path), fname


def gripper_from_image(
    path: str | os.PathLike[str], mm_per_px: float, *, name: str | None = None,
    symmetry_deg: float = 360.0,
) -> Gripper:
    """A gripper from a footprint PNG (white = contact) at ``mm_per_px``; one cup per blob."""
    p = Path(path)
    scale = _num(mm_per_px, p, "mm_per_px", positive=True)
    sym = _num(symmetry_deg, p, "symmetry_deg", positive=True)
    if sym > 360:
        raise StudioError("must be in (0, 360]", file=p, field="symmetry_deg", actual=sym)
    cups = _cups_from_mask(_read_mask_png(p), scale, p)
    _validate_cups(cups, p)
    gname = name or sanitize_name(p.stem)
    if not NAME_RE.match(gname):
        raise StudioError("invalid gripper name", file=p, field="name", actual=gname)
    groups = (("all", tuple(c.id for c in cups)),)
    return Gripper(gname, tuple(cups), groups, sym, None, "", None, p.name)
