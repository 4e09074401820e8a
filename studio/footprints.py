"""Footprints: the gripper model (cups, activation groups, symmetry), its YAML file, validation,
footprint PNG import, and rasterisation at a given image scale (paper Sec. V-A, Fig. 5).

Tool frame: x along the gripper, y = z x x, z the approach direction (into the surface); cup
centres are in millimetres in that frame. In the image, a footprint at yaw theta maps tool
(x, y) mm to pixel offsets (du, dv) = px_per_mm * R(theta) (x, y) (u right, v down).
"""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import cv2
import numpy as np
import yaml

from .errors import StudioError
from .fileio import atomic_write_text
from .scene_io import read_png

__all__ = [
    "Cup",
    "Body",
    "Gripper",
    "Footprint",
    "RasterCup",
    "PlacedCup",
    "place_cups",
    "UNITS_TO_MM",
    "parse_gripper",
    "load_gripper",
    "load_library",
    "scan_library",
    "gripper_to_dict",
    "dump_gripper_yaml",
    "save_gripper",
    "gripper_from_image",
    "rasterise_cup",
    "cup_offset_px",
    "footprint_kernel",
    "footprint_preview",
    "sanitize_name",
    "default_library_dir",
]

NAME_RE = re.compile(r"^[a-z0-9][a-z0-9-]{0,63}$")
UNITS_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
#: Largest distance of any contact point from the tool origin (mm): beyond this a file is absurd.
MAX_REACH_MM = 2000.0
#: Largest footprint kernel side in pixels accepted by rasterisation.
MAX_KERNEL_PX = 2049
#: Smallest cup radius or pad side (mm): anything smaller is a typo (or a unit mix-up).
MIN_CUP_MM = 0.1
#: Finest footprint image resolution accepted (mm per pixel).
MIN_MM_PER_PX = 1e-3
MAX_CUPS = 64
MAX_FILE_BYTES = 1024 * 1024


@dataclass(frozen=True, eq=False)
class Cup:
    """One contact element: a circular cup, a rectangular pad, or a mask from a footprint image."""

    id: str
    x_mm: float
    y_mm: float
    shape: str = "circle"
    radius_mm: float = 0.0
    width_mm: float = 0.0
    """Rectangle side along the tool x axis (mm)."""
    height_mm: float = 0.0
    """Rectangle side along the tool y axis (mm)."""
    mask: np.ndarray | None = field(default=None, repr=False)
    """Contact mask of an image cup (bool), centred on the cup centre; pixels of mm_per_px."""
    mm_per_px: float = 0.0

    @property
    def area_mm2(self) -> float:
        """Contact area (mm^2)."""
        if self.shape == "circle":
            return math.pi * self.radius_mm**2
        if self.shape == "rect":
            return self.width_mm * self.height_mm
        assert self.mask is not None
        return float(self.mask.sum()) * self.mm_per_px**2

    @property
    def reach_mm(self) -> float:
        """Largest distance of a contact point of this cup from the tool origin (mm)."""
        centre = math.hypot(self.x_mm, self.y_mm)
        if self.shape == "circle":
            return centre + self.radius_mm
        if self.shape == "rect":
            return centre + 0.5 * math.hypot(self.width_mm, self.height_mm)
        assert self.mask is not None
        h, w = self.mask.shape
        return centre + 0.5 * math.hypot(h, w) * self.mm_per_px

    def same_as(self, other: "Cup") -> bool:
        """Field-wise equality (masks compared by value)."""
        a = (self.id, self.x_mm, self.y_mm, self.shape, self.radius_mm, self.width_mm,
             self.height_mm, self.mm_per_px)
        b = (other.id, other.x_mm, other.y_mm, other.shape, other.radius_mm, other.width_mm,
             other.height_mm, other.mm_per_px)
        if a != b:
            return False
        if self.mask is None or other.mask is None:
            return self.mask is None and other.mask is None
        return self.mask.shape == other.mask.shape and bool(np.array_equal(self.mask, other.mask))


@dataclass(frozen=True)
class Body:
    """Optional gripper housing, a box above the cups (mm): for drawing and collision."""

    length_mm: float
    width_mm: float
    height_mm: float


@dataclass(frozen=True, eq=False)
class Gripper:
    """A multi-cup gripper: cups, named activation groups, rotational symmetry, optional body."""

    name: str
    cups: tuple[Cup, ...]
    activation_groups: tuple[tuple[str, tuple[str, ...]], ...]
    symmetry_deg: float = 360.0
    body: Body | None = None
    description: str = ""
    source: Path | None = None
    image_file: str | None = None
    """For image footprints: the PNG path as written in the YAML file."""

    @property
    def groups(self) -> dict[str, tuple[str, ...]]:
        """Activation groups as an ordered dict: group name -> cup ids."""
        return dict(self.activation_groups)

    def cup(self, cup_id: str) -> Cup:
        """The cup with id ``cup_id``."""
        for c in self.cups:
            if c.id == cup_id:
                return c
        raise StudioError("unknown cup id", file=self.source, field="cups", actual=cup_id)

    def footprints(self) -> list["Footprint"]:
        """One footprint per activation group, in file order."""
        return [Footprint(self, g, tuple(self.cup(i) for i in ids))
                for g, ids in self.activation_groups]

    def same_as(self, other: "Gripper") -> bool:
        """Value equality of everything that is saved to the YAML file."""
        return (
            self.name == other.name
            and self.activation_groups == other.activation_groups
            and self.symmetry_deg == other.symmetry_deg
            and self.body == other.body
            and self.description == other.description
            and len(self.cups) == len(other.cups)
            and all(a.same_as(b) for a, b in zip(self.cups, other.cups))
        )


@dataclass(frozen=True, eq=False)
class Footprint:
    """A gripper with one activation group: the unit of footprint matching."""

    gripper: Gripper
    group: str
    cups: tuple[Cup, ...]

    @property
    def label(self) -> str:
        """``gripper/group``."""
        return f"{self.gripper.name}/{self.group}"

    @property
    def area_mm2(self) -> float:
        """Total contact area of the active cups (mm^2)."""
        return float(sum(c.area_mm2 for c in self.cups))

    @property
    def reach_mm(self) -> float:
        """Largest distance of an active contact point from the tool origin (mm)."""
        return max(c.reach_mm for c in self.cups)


# ----------------------------------------------------------------------------------------------
# parsing and validation


def _num(value: Any, src: Path | None, fld: str, *, positive: bool = False) -> float:
    """A finite number (optionally > 0), else StudioError naming the field."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudioError("must be a number", file=src, field=fld, actual=value)
    if not math.isfinite(value):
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
    _check_keys(d, {"id", "x", "y", "radius", "shape", "width", "height"}, src, fld)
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
        return Cup(cid, x, y, "circle", radius_mm=r)
    if shape == "rect":
        for k in ("width", "height"):
            if k not in d:
                raise StudioError("missing required key", file=src, field=f"{fld}.{k}")
        w = _num(d["width"], src, f"{fld}.width", positive=True) * scale
        h = _num(d["height"], src, f"{fld}.height", positive=True) * scale
        return Cup(cid, x, y, "rect", width_mm=w, height_mm=h)
    raise StudioError("unknown cup shape", file=src, field=f"{fld}.shape",
                      expected="circle or rect", actual=shape)


def _rect_circle_overlap(r: Cup, c: Cup) -> bool:
    """True if axis-aligned rectangle cup ``r`` and circle cup ``c`` overlap (positive area)."""
    dx = max(abs(c.x_mm - r.x_mm) - r.width_mm / 2, 0.0)
    dy = max(abs(c.y_mm - r.y_mm) - r.height_mm / 2, 0.0)
    return dx * dx + dy * dy < c.radius_mm**2 - 1e-9


def cups_overlap(a: Cup, b: Cup) -> bool:
    """True if two cups' contact areas overlap (touching is allowed)."""
    if a.shape == "circle" and b.shape == "circle":
        return math.hypot(a.x_mm - b.x_mm, a.y_mm - b.y_mm) < a.radius_mm + b.radius_mm - 1e-9
    if a.shape == "rect" and b.shape == "rect":
        return (abs(a.x_mm - b.x_mm) < (a.width_mm + b.width_mm) / 2 - 1e-9
                and abs(a.y_mm - b.y_mm) < (a.height_mm + b.height_mm) / 2 - 1e-9)
    if a.shape == "rect" and b.shape == "circle":
        return _rect_circle_overlap(a, b)
    if a.shape == "circle" and b.shape == "rect":
        return _rect_circle_overlap(b, a)
    return False  # image cups are connected components of one mask: disjoint by construction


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


def parse_gripper(data: Any, source: str | os.PathLike[str] | None = None) -> Gripper:
    """Validate a gripper mapping (the parsed YAML) and build a Gripper; lengths end up in mm."""
    src = Path(source) if source is not None else None
    if not isinstance(data, dict):
        raise StudioError("a footprint file must be a YAML mapping", file=src,
                          actual=type(data).__name__)
    _check_keys(data, {"name", "units", "symmetry_deg", "body", "cups", "activation_groups",
                       "description", "image"}, src, "")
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
            raise StudioError("must be {length, width, height}", file=src, field="body", actual=b)
        _check_keys(b, {"length", "width", "height"}, src, "body")
        dims = []
        for k in ("length", "width", "height"):
            if k not in b:
                raise StudioError("missing required key", file=src, field=f"body.{k}")
            dims.append(_num(b[k], src, f"body.{k}", positive=True) * scale)
        body = Body(*dims)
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
    return Gripper(name, tuple(cups), groups, sym, body, description, src, image_file)


class _SafeNoAliasLoader(yaml.SafeLoader):
    """yaml.safe_load's loader without aliases: footprint files need none, and a few hundred
    bytes of nested aliases (a 'billion laughs' file) expand to billions of values."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.composer.ComposerError(None, None, "aliases (*name) are not allowed in a "
                                              "footprint file", mark)
        return super().compose_node(parent, index)


def _safe_load_no_aliases(text: str) -> Any:
    """Parse one YAML document with :class:`_SafeNoAliasLoader`."""
    loader = _SafeNoAliasLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _read_yaml(path: Path) -> Any:
    """Load a YAML file safely, with errors naming the file and the line."""
    if not path.is_file():
        raise StudioError("footprint file not found", file=path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise StudioError("file too large for a footprint", file=path,
                          expected=f"<= {MAX_FILE_BYTES} bytes", actual=f"{size} bytes")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise StudioError("not UTF-8 text", file=path) from exc
    try:
        return _safe_load_no_aliases(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise StudioError(f"invalid YAML{where}: {problem}", file=path) from exc
    except RecursionError as exc:
        raise StudioError("invalid YAML: nested too deeply", file=path) from exc


def load_gripper(path: str | os.PathLike[str]) -> Gripper:
    """Load and validate one footprint file (YAML, or a PNG with a sidecar scale; see README)."""
    p = Path(path)
    if p.suffix.lower() == ".png":
        raise StudioError("a footprint PNG needs its scale: use gripper_from_image(path, mm_per_px)"
                          " or a YAML file with image: {file, mm_per_px}", file=p)
    return parse_gripper(_read_yaml(p), p)


def scan_library(path: str | os.PathLike[str]) -> tuple[list[Gripper], list[StudioError]]:
    """Load every *.yaml/*.yml in a folder (or one file); bad files are returned as errors."""
    root = Path(path)
    files = [root] if root.is_file() else sorted(
        [*root.glob("*.yaml"), *root.glob("*.yml")]) if root.is_dir() else []
    if not root.exists():
        return [], [StudioError("footprint folder not found", file=root)]
    grippers: list[Gripper] = []
    errors: list[StudioError] = []
    names: dict[str, Path] = {}
    for f in files:
        try:
            g = load_gripper(f)
        except StudioError as exc:
            errors.append(exc)
            continue
        if g.name in names:
            errors.append(StudioError("duplicate gripper name", file=f, field="name",
                                      actual=f"{g.name} (also in {names[g.name]})"))
            continue
        names[g.name] = f
        grippers.append(g)
    return grippers, errors


def load_library(path: str | os.PathLike[str] | None = None) -> list[Gripper]:
    """Load a footprint folder (default: the shipped library); the first bad file raises."""
    grippers, errors = scan_library(path if path is not None else default_library_dir())
    if errors:
        raise errors[0]
    if not grippers:
        raise StudioError("no footprint files (*.yaml) found", file=path or default_library_dir())
    return grippers


def default_library_dir() -> Path:
    """The shipped gripper library (or $STUDIO_FOOTPRINTS): see :mod:`studio.resources`."""
    env = os.environ.get("STUDIO_FOOTPRINTS")
    if env:
        return Path(env)
    from .resources import footprints_dir

    return footprints_dir()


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
    cups = _cups_from_mask(_read_mask_png(p), float(mm_per_px), p)
    _validate_cups(cups, p)
    gname = name or sanitize_name(p.stem)
    if not NAME_RE.match(gname):
        raise StudioError("invalid gripper name", file=p, field="name", actual=gname)
    groups = (("all", tuple(c.id for c in cups)),)
    return Gripper(gname, tuple(cups), groups, float(symmetry_deg), None, "", None, p.name)


# ----------------------------------------------------------------------------------------------
# writing


def gripper_to_dict(g: Gripper) -> dict[str, Any]:
    """The YAML mapping of a gripper (mm units), the inverse of :func:`parse_gripper`."""
    d: dict[str, Any] = {"name": g.name, "units": "mm", "symmetry_deg": _clean(g.symmetry_deg)}
    if g.description:
        d["description"] = g.description
    if g.body is not None:
        d["body"] = {"length": _clean(g.body.length_mm), "width": _clean(g.body.width_mm),
                     "height": _clean(g.body.height_mm)}
    if g.image_file is not None:
        d["image"] = {"file": g.image_file, "mm_per_px": _clean(g.cups[0].mm_per_px)}
    else:
        cups = []
        for c in g.cups:
            e: dict[str, Any] = {"id": c.id, "x": _clean(c.x_mm), "y": _clean(c.y_mm)}
            if c.shape == "circle":
                e["radius"] = _clean(c.radius_mm)
            else:
                e.update(shape="rect", width=_clean(c.width_mm), height=_clean(c.height_mm))
            cups.append(e)
        d["cups"] = cups
    d["activation_groups"] = {k: list(v) for k, v in g.activation_groups}
    return d


def _clean(v: float) -> float | int:
    """Exactly round-tripping number for YAML: whole numbers as ints, other floats unrounded.

    (Rounding to 1 um here lost what the parser had accepted: a 0.3125 mm radius came back
    as 0.312, a 0.0625 degree symmetry as 0.062 or 0.)
    """
    r = float(v)
    return int(r) if r.is_integer() else r


class _FlowDumper(yaml.SafeDumper):
    """Safe dumper writing short lists/mappings (cups, groups) in flow style, never aliases
    (the loader refuses them)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _repr_dict(dumper: yaml.SafeDumper, data: dict) -> yaml.Node:
    flow = all(not isinstance(v, (dict, list)) for v in data.values()) and len(data) <= 8
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=flow)


def _repr_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(v, (dict, list)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowDumper.add_representer(dict, _repr_dict)
_FlowDumper.add_representer(list, _repr_list)


def dump_gripper_yaml(g: Gripper) -> str:
    """The gripper as YAML text (what :func:`save_gripper` writes)."""
    return yaml.dump(gripper_to_dict(g), Dumper=_FlowDumper, sort_keys=False, width=100)


def save_gripper(g: Gripper, folder: str | os.PathLike[str]) -> Path:
    """Validate and write ``<folder>/<name>.yaml`` atomically, keeping the old file as ``.bak``."""
    text = dump_gripper_yaml(g)
    parse_gripper(yaml.safe_load(text), Path(folder) / f"{g.name}.yaml")  # re-validate
    target = Path(folder) / f"{sanitize_name(g.name)}.yaml"
    atomic_write_text(target, text, keep_backup=True)
    return target


def sanitize_name(text: str) -> str:
    """A safe gripper/file name: lower-case [a-z0-9-], at most 64 characters, never empty."""
    s = re.sub(r"[^a-z0-9-]+", "-", str(text).lower()).strip("-")
    s = re.sub(r"-{2,}", "-", s)[:64].strip("-")
    return s or "gripper"


# ----------------------------------------------------------------------------------------------
# rasterisation


@dataclass(frozen=True, eq=False)
class RasterCup:
    """A cup rasterised at one scale and yaw: a mask centred on its centre pixel."""

    mask: np.ndarray
    """Contact pixels (bool, odd side lengths, centre pixel = cup centre)."""
    dy: int
    dx: int
    """Offset of the cup centre from the tool origin (pixels, v down / u right)."""
    key: tuple
    """Identity of the mask: equal keys mean equal masks (shared convolutions)."""

    @property
    def area_px(self) -> int:
        """Number of contact pixels."""
        return int(self.mask.sum())

    @property
    def half(self) -> tuple[int, int]:
        """Half sizes (hy, hx) of the mask."""
        return self.mask.shape[0] // 2, self.mask.shape[1] // 2


def cup_offset_px(cup: Cup, px_per_mm: float, yaw_rad: float) -> tuple[int, int]:
    """Integer pixel offset (dy, dx) of a cup centre at ``yaw_rad``: round(s R(yaw) (x, y))."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x = px_per_mm * (c * cup.x_mm - s * cup.y_mm)
    y = px_per_mm * (s * cup.x_mm + c * cup.y_mm)
    return int(np.rint(y)), int(np.rint(x))


def _disc(radius_px: float) -> np.ndarray:
    """Pixels whose centres lie within ``radius_px`` of the centre pixel (at least one pixel).

    Read-only and shared: a circle does not change with yaw, so every yaw of every footprint
    reuses one mask per radius instead of holding a copy per channel.
    """
    return _disc_cached(round(float(radius_px), 9))


@functools.lru_cache(maxsize=16)
def _disc_cached(radius_px: float) -> np.ndarray:
    """:func:`_disc` for a rounded radius (at most 16 kept: <= 64 MB at the largest size)."""
    h = int(math.floor(radius_px + 1e-9))
    yy, xx = np.ogrid[-h : h + 1, -h : h + 1]
    m = (yy * yy + xx * xx) <= radius_px * radius_px + 1e-9
    m.flags.writeable = False
    return m


def _rect(width_px: float, height_px: float, yaw_rad: float) -> np.ndarray:
    """Pixels whose centres lie in a width x height rectangle rotated by yaw (at least one)."""
    h = int(math.ceil(0.5 * math.hypot(width_px, height_px))) + 1
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1].astype(np.float64)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    lx = c * xx + s * yy
    ly = -s * xx + c * yy
    m = (np.abs(lx) <= width_px / 2 + 1e-9) & (np.abs(ly) <= height_px / 2 + 1e-9)
    m[h, h] = True
    return _trim(m)


def _trim(m: np.ndarray) -> np.ndarray:
    """Crop a centred mask to the smallest odd, still centred box holding its pixels."""
    ys, xs = np.nonzero(m)
    cy, cx = m.shape[0] // 2, m.shape[1] // 2
    hy = int(max(cy - ys.min(), ys.max() - cy))
    hx = int(max(cx - xs.min(), xs.max() - cx))
    return m[cy - hy : cy + hy + 1, cx - hx : cx + hx + 1]


def _image_cup_mask(cup: Cup, px_per_mm: float, yaw_rad: float) -> np.ndarray:
    """An image cup's mask resampled to ``px_per_mm`` and rotated by yaw about its centre."""
    assert cup.mask is not None
    f = cup.mm_per_px * px_per_mm
    src = cup.mask.astype(np.float32)
    h = int(math.ceil(0.5 * math.hypot(*src.shape) * f)) + 2
    size = 2 * h + 1
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    sy, sx = (src.shape[0] - 1) / 2.0, (src.shape[1] - 1) / 2.0
    # destination (x, y) = h + f R (src - centre): affine map from source to destination
    M = np.array([[f * c, -f * s, h - f * (c * sx - s * sy)],
                  [f * s, f * c, h - f * (s * sx + c * sy)]], np.float64)
    out = cv2.warpAffine(src, M, (size, size), flags=cv2.INTER_LINEAR, borderValue=0)
    m = out >= 0.5
    m[h, h] |= not m.any()
    return _trim(m)


def _raster_side_px(cup: Cup, px_per_mm: float) -> int:
    """Side (pixels) of the grid :func:`rasterise_cup` builds for ``cup`` (before trimming)."""
    if cup.shape == "circle":
        return 2 * int(math.floor(cup.radius_mm * px_per_mm + 1e-9)) + 1
    if cup.shape == "rect":
        half = math.hypot(cup.width_mm * px_per_mm, cup.height_mm * px_per_mm) / 2
        return 2 * (int(math.ceil(half)) + 1) + 1
    assert cup.mask is not None
    f = cup.mm_per_px * px_per_mm
    return 2 * (int(math.ceil(0.5 * math.hypot(*cup.mask.shape) * f)) + 2) + 1


def rasterise_cup(cup: Cup, px_per_mm: float, yaw_rad: float = 0.0) -> RasterCup:
    """Rasterise one cup at ``px_per_mm`` and ``yaw_rad`` (circle masks do not depend on yaw)."""
    if not (math.isfinite(px_per_mm) and px_per_mm > 0):
        raise StudioError("scale must be positive", field="px_per_mm", actual=px_per_mm)
    side = _raster_side_px(cup, px_per_mm)
    if side > MAX_KERNEL_PX:  # checked before the mask grid (side x side) is allocated
        raise StudioError("cup too large at this scale", field=f"cup {cup.id}",
                          expected=f"<= {MAX_KERNEL_PX} px", actual=f"{side} px")
    dy, dx = cup_offset_px(cup, px_per_mm, yaw_rad)
    if cup.shape == "circle":
        r = cup.radius_mm * px_per_mm
        mask, key = _disc(r), ("circle", round(r, 9))
    elif cup.shape == "rect":
        w, h = cup.width_mm * px_per_mm, cup.height_mm * px_per_mm
        mask = _rect(w, h, yaw_rad)
        key = ("rect", round(w, 9), round(h, 9), round(yaw_rad % (2 * math.pi), 12))
    else:
        mask = _image_cup_mask(cup, px_per_mm, yaw_rad)
        key = ("mask", id(cup.mask), round(px_per_mm, 9), round(yaw_rad % (2 * math.pi), 12))
    if max(mask.shape) > MAX_KERNEL_PX:
        raise StudioError("cup too large at this scale", field=f"cup {cup.id}",
                          expected=f"<= {MAX_KERNEL_PX} px", actual=f"{max(mask.shape)} px")
    return RasterCup(mask, dy, dx, key)


@dataclass(frozen=True, eq=False)
class PlacedCup:
    """One cup of a footprint placed in an image: its contact pixels, clipped to the image."""

    cup: Cup
    rows: np.ndarray
    """Image rows v of the contact pixels inside the image (int)."""
    cols: np.ndarray
    """Image columns u of the contact pixels inside the image (int)."""
    centre: tuple[int, int]
    """(u, v) of the cup centre (may lie outside the image)."""
    area_px: int
    """Contact pixels of the cup, inside the image or not."""
    radius_px: int
    """Half side of the cup's mask (pixels): its radius for a circle."""

    @property
    def inside(self) -> float:
        """Share of the contact pixels that lie inside the image (0..1)."""
        return len(self.rows) / self.area_px


def place_cups(cups: Iterable[Cup], px_per_mm: float, yaw_deg: float, v: int, u: int,
               shape: tuple[int, int]) -> list[PlacedCup]:
    """Contact pixels of each cup with the tool origin at pixel (v, u) and the footprint turned
    by ``yaw_deg`` (image frame), clipped to an image of ``shape`` (H, W)."""
    h, w = shape[:2]
    out = []
    for cup in cups:
        rc = rasterise_cup(cup, px_per_mm, math.radians(yaw_deg))
        hy, hx = rc.half
        ys, xs = np.nonzero(rc.mask)
        ys, xs = ys - hy + v + rc.dy, xs - hx + u + rc.dx
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        out.append(PlacedCup(cup, ys[ok], xs[ok], (u + rc.dx, v + rc.dy), rc.area_px, max(hy, hx)))
    return out


def footprint_kernel(
    cups: Iterable[Cup], px_per_mm: float, yaw_rad: float
) -> tuple[np.ndarray, tuple[int, int], list[RasterCup]]:
    """Full footprint kernel at one yaw: the SUM of the rasterised cup masks (float32).

    Returns (kernel, (oy, ox) index of the tool origin in the kernel, the raster cups).
    """
    rc = [rasterise_cup(c, px_per_mm, yaw_rad) for c in cups]
    reach_y = max(abs(r.dy) + r.half[0] for r in rc)
    reach_x = max(abs(r.dx) + r.half[1] for r in rc)
    if 2 * max(reach_x, reach_y) + 1 > MAX_KERNEL_PX:
        raise StudioError("footprint too large at this scale",
                          expected=f"<= {MAX_KERNEL_PX} px a side",
                          actual=f"{2 * max(reach_x, reach_y) + 1} px")
    k = np.zeros((2 * reach_y + 1, 2 * reach_x + 1), np.float32)
    for r in rc:
        hy, hx = r.half
        y0, x0 = reach_y + r.dy - hy, reach_x + r.dx - hx
        k[y0 : y0 + r.mask.shape[0], x0 : x0 + r.mask.shape[1]] += r.mask
    return k, (reach_y, reach_x), rc


def footprint_preview(footprint: Footprint, yaw_rad: float = 0.0, *, size_px: int = 240) -> np.ndarray:
    """An RGB preview (size_px square, uint8), scaled to fit the whole gripper: all cups grey,
    the active group's cups white, tool x axis red and y axis green."""
    g = footprint.gripper
    reach = max(max(c.reach_mm for c in g.cups), 1.0)
    if g.body is not None:
        reach = max(reach, 0.5 * math.hypot(g.body.length_mm, g.body.width_mm))
    scale = (size_px / 2 - 4) / reach
    img = np.full((size_px, size_px, 3), 24, np.uint8)
    k_all, (oy, ox), _ = footprint_kernel(g.cups, scale, yaw_rad)
    k_act, (ay, ax), _ = footprint_kernel(footprint.cups, scale, yaw_rad)
    c = size_px // 2

    def paste(k: np.ndarray, o: tuple[int, int], color: tuple[int, int, int]) -> None:
        y0, x0 = c - o[0], c - o[1]
        ys, xs = np.nonzero(k)
        ys, xs = ys + y0, xs + x0
        ok = (ys >= 0) & (ys < size_px) & (xs >= 0) & (xs < size_px)
        img[ys[ok], xs[ok]] = color

    paste(k_all, (oy, ox), (90, 90, 90))
    paste(k_act, (ay, ax), (245, 245, 245))
    cs, sn = math.cos(yaw_rad), math.sin(yaw_rad)
    L = size_px // 6
    cv2.arrowedLine(img, (c, c), (int(c + L * cs), int(c + L * sn)), (230, 60, 60), 2, tipLength=0.25)
    cv2.arrowedLine(img, (c, c), (int(c - L * sn), int(c + L * cs)), (60, 200, 60), 2, tipLength=0.25)
    return img
