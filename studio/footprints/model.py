"""The gripper model: cups, bodies, grippers and their footprints (paper Sec. V-A, Fig. 5).

Tool frame: x along the gripper, y = z x x, z the approach direction (into the surface); cup
centres are in millimetres in that frame.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import StudioError
from ..params.spec import is_finite

__all__ = ["Cup", "Body", "Gripper", "Footprint", "CUP_SHAPES", "NAME_RE", "UNITS_TO_MM",
           "MAX_REACH_MM", "MAX_KERNEL_PX", "MIN_CUP_MM", "MIN_MM_PER_PX", "MAX_CUPS",
           "MAX_FILE_BYTES", "DEFAULT_VACUUM_KPA", "DEFAULT_FRICTION", "DEFAULT_SAFETY_FACTOR",
           "DEFAULT_LIP_FRACTION", "cups_overlap", "sanitize_name"]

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
#: Payload defaults (footprint-file fields ``vacuum_kpa``, ``friction``, ``safety_factor`` and a
#: cup's ``lip``): a typical ejector's vacuum, rubber on cardboard, a static safety factor of 2.
DEFAULT_VACUUM_KPA = 60.0
DEFAULT_FRICTION = 0.5
DEFAULT_SAFETY_FACTOR = 2.0
#: Lip width as a fraction of a cup's radius (or of a pad's smaller half-side) by default.
DEFAULT_LIP_FRACTION = 0.1
#: Cup shapes: a circle (radius), a rectangle (width x height) or a mask from a footprint image.
CUP_SHAPES = ("circle", "rect", "mask")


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
    lip_mm: float | None = None
    """Width of the sealing lip (mm); None = :data:`DEFAULT_LIP_FRACTION` of the radius (or of
    the smaller half-side of a pad). The vacuum acts inside the lip's middle line."""
    effective_area_mm2: float | None = None
    """Area the vacuum acts on (mm^2) as the file gives it; None = from the size and lip."""

    def __post_init__(self) -> None:
        """Refuse an unknown shape, non-finite centres and sizes that do not fit the shape."""
        fld = f"cup {self.id}"
        if self.shape not in CUP_SHAPES:
            raise StudioError("unknown cup shape", field=f"{fld}.shape",
                              expected=" | ".join(CUP_SHAPES), actual=self.shape)
        sizes = {"circle": ("radius_mm",), "rect": ("width_mm", "height_mm"),
                 "mask": ("mm_per_px",)}[self.shape]
        for name in ("x_mm", "y_mm", *sizes):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise StudioError("must be a number", field=f"{fld}.{name}", actual=v)
            if not is_finite(v) or (name in sizes and v <= 0):
                raise StudioError("must be finite" + (" and positive" if name in sizes else ""),
                                  field=f"{fld}.{name}", actual=v)
        if self.shape == "mask" and not (isinstance(self.mask, np.ndarray) and self.mask.ndim == 2
                                         and self.mask.size and self.mask.dtype == bool):
            raise StudioError("an image cup needs a non-empty 2-D bool mask", field=f"{fld}.mask",
                              actual=getattr(self.mask, "shape", self.mask))

    @property
    def image_mask(self) -> np.ndarray:
        """The contact mask of an image cup (bool); StudioError for a circle or rectangle."""
        if self.mask is None:
            raise StudioError("not an image cup", field=f"cup {self.id}.mask",
                              expected="shape mask", actual=self.shape)
        return self.mask

    @property
    def area_mm2(self) -> float:
        """Contact area (mm^2)."""
        if self.shape == "circle":
            return math.pi * self.radius_mm**2
        if self.shape == "rect":
            return self.width_mm * self.height_mm
        return float(self.image_mask.sum()) * self.mm_per_px**2

    @property
    def lip(self) -> float:
        """Lip width (mm): the file's, else :data:`DEFAULT_LIP_FRACTION` of the cup's half size."""
        if self.lip_mm is not None:
            return self.lip_mm
        if self.shape == "circle":
            half = self.radius_mm
        elif self.shape == "rect":
            half = 0.5 * min(self.width_mm, self.height_mm)
        else:  # an image cup: the radius of the circle of its area
            half = math.sqrt(self.area_mm2 / math.pi)
        return DEFAULT_LIP_FRACTION * half

    @property
    def effective_area(self) -> float:
        """Area the vacuum pulls on (mm^2): the file's ``area``, else inside the lip's middle
        line: pi (r - lip/2)^2 for a circle, (w - lip)(h - lip) for a pad, and for an image cup
        its pixel area scaled as a circle of the same area."""
        if self.effective_area_mm2 is not None:
            return self.effective_area_mm2
        lip = self.lip
        if self.shape == "circle":
            return math.pi * max(self.radius_mm - 0.5 * lip, 0.0) ** 2
        if self.shape == "rect":
            return max(self.width_mm - lip, 0.0) * max(self.height_mm - lip, 0.0)
        r = math.sqrt(self.area_mm2 / math.pi)
        return math.pi * max(r - 0.5 * lip, 0.0) ** 2

    @property
    def reach_mm(self) -> float:
        """Largest distance of a contact point of this cup from the tool origin (mm)."""
        centre = math.hypot(self.x_mm, self.y_mm)
        if self.shape == "circle":
            return centre + self.radius_mm
        if self.shape == "rect":
            return centre + 0.5 * math.hypot(self.width_mm, self.height_mm)
        h, w = self.image_mask.shape
        return centre + 0.5 * math.hypot(h, w) * self.mm_per_px

    def same_as(self, other: "Cup") -> bool:
        """Field-wise equality (masks compared by value)."""
        a = (self.id, self.x_mm, self.y_mm, self.shape, self.radius_mm, self.width_mm,
             self.height_mm, self.mm_per_px, self.lip_mm, self.effective_area_mm2)
        b = (other.id, other.x_mm, other.y_mm, other.shape, other.radius_mm, other.width_mm,
             other.height_mm, other.mm_per_px, other.lip_mm, other.effective_area_mm2)
        if a != b:
            return False
        if self.mask is None or other.mask is None:
            return self.mask is None and other.mask is None
        return self.mask.shape == other.mask.shape and bool(np.array_equal(self.mask, other.mask))


@dataclass(frozen=True)
class Body:
    """Optional gripper housing above the cups (mm): a box for drawing and collision, or a mesh
    file whose columns (:func:`studio.footprints.body_mesh.body_columns`) the collision check
    uses instead of the box."""

    length_mm: float
    width_mm: float
    height_mm: float
    mesh_file: str | None = None
    """The mesh path as written in the footprint file (relative to it), if any."""
    mesh_units: str = "mm"
    """Length unit of the mesh file's coordinates."""
    columns: tuple[tuple[float, ...], ...] | None = None
    """The mesh as columns (x0, x1, y0, y1, z_min, z_max; mm, flange frame, z towards the
    surface), if a mesh is given."""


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
    vacuum_kpa: float = DEFAULT_VACUUM_KPA
    """Vacuum below atmospheric pressure at the cups (kPa): each sealed cup pulls with at most
    vacuum x effective area (:mod:`studio.payload`)."""
    friction: float = DEFAULT_FRICTION
    """Friction coefficient between the cup lips and the object."""
    safety_factor: float = DEFAULT_SAFETY_FACTOR
    """The payload a grasp is said to hold is the largest static one divided by this."""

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
            and (self.vacuum_kpa, self.friction, self.safety_factor)
            == (other.vacuum_kpa, other.friction, other.safety_factor)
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


def sanitize_name(text: str) -> str:
    """A safe gripper/file name: lower-case [a-z0-9-], at most 64 characters, never empty."""
    s = re.sub(r"[^a-z0-9-]+", "-", str(text).lower()).strip("-")
    s = re.sub(r"-{2,}", "-", s)[:64].strip("-")
    return s or "gripper"
