"""The object portfolio: random objects per kind and the mix of the three scene categories.

Categories follow the paper's evaluation set: ``simple`` (a few boxes and cylinders),
``typical`` (a heap of many mixed objects), ``complex`` (many challenging objects: stacked
texture-less boxes, blister packs, narrow cylinders, wrinkled bags, transparent objects).
Dimensions are in mm.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .objects import BinConfig, Material, ObjectSpec, Part, bin_parts, ground_part, make_object

__all__ = [
    "CategoryConfig",
    "CATEGORIES",
    "random_object",
    "sample_objects",
    "random_bin_material",
    "random_ground_material",
    "scene_environment",
    "OBJECT_KINDS",
    "TRANSPARENT_KINDS",
    "DENSITY_KG_M3",
    "PAPER_CATEGORIES",
    "MASS_CLASSES_KG",
    "object_mass_kg",
    "mass_class_kg",
]

#: Names of the random object generators.
OBJECT_KINDS = (
    "box", "carton", "plain_box", "cylinder", "narrow_cylinder", "blister", "bag",
    "clear_box", "bottle", "heavy_carton", "jug", "steel_tool",
)

#: Density class of each kind (kg/m^3): an object's mass is this x its mesh volume (parts
#: weighed by their mass weight), its centre of mass the object frame's origin. Light retail
#: goods, plastic-wrapped food, liquids (a full bottle or jug), cartons of goods, steel tools.
DENSITY_KG_M3 = {"box": 250.0, "carton": 250.0, "plain_box": 250.0, "cylinder": 600.0,
                 "narrow_cylinder": 800.0, "blister": 150.0, "bag": 120.0, "clear_box": 200.0,
                 "bottle": 1000.0, "heavy_carton": 600.0, "jug": 1000.0, "steel_tool": 2600.0,
                 # the extended kinds (studio.synth.shapes): the volume is the solid's, so
                 # hollow ones (cups, bowls, empty bottles) weigh as thin-walled
                 "can": 1000.0, "plastic_bottle": 600.0, "clear_bottle": 600.0, "cup": 300.0,
                 "bowl": 300.0, "tool": 1200.0, "book": 700.0, "bevelled_box": 250.0,
                 "soft_bag": 120.0, "pybullet_mesh": 500.0}
#: Mass classes (kg): an object's class is the smallest at or above its mass, the payload a
#: cell that knows its items asks for (``--payload-kg``).
MASS_CLASSES_KG = (0.25, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0)

#: Kinds that are (wholly) transparent and therefore never dark.
TRANSPARENT_KINDS = ("clear_box", "bottle", "clear_bottle")


@dataclass(frozen=True)
class CategoryConfig:
    """How a category fills the bin: object count range, kind weights and placement style."""

    name: str
    count: tuple[int, int]  # inclusive range of objects to drop
    kinds: dict[str, float]  # kind -> relative weight
    style: str  # "spread" (on the floor, apart) or "heap"
    tilt_probability: float  # chance that a placement candidate is tilted
    stack_probability: float = 0.0  # chance that a plain box starts a stack of 2-3
    dark_probability: float = 0.05  # chance of a near-black object (holes on real sensors)


CATEGORIES: dict[str, CategoryConfig] = {
    "simple": CategoryConfig(
        "simple", (2, 6), {"box": 0.35, "carton": 0.3, "cylinder": 0.35},
        style="spread", tilt_probability=0.0, dark_probability=0.0,
    ),
    "typical": CategoryConfig(
        "typical", (10, 25),
        {"box": 0.2, "carton": 0.2, "cylinder": 0.2, "bag": 0.2, "blister": 0.1,
         "narrow_cylinder": 0.05, "plain_box": 0.05},
        style="heap", tilt_probability=0.4, dark_probability=0.05,
    ),
    "complex": CategoryConfig(
        "complex", (12, 25),
        {"plain_box": 0.25, "blister": 0.15, "narrow_cylinder": 0.15, "bag": 0.15,
         "clear_box": 0.1, "bottle": 0.1, "cylinder": 0.05, "box": 0.05},
        style="heap", tilt_probability=0.4, stack_probability=0.6, dark_probability=0.1,
    ),
    # heavy goods (issue 31): cartons of goods, full jugs and steel tools of about 0.5-5 kg;
    # last, since a category's place seeds its scenes: the three before keep theirs
    "heavy": CategoryConfig(
        "heavy", (3, 6), {"heavy_carton": 0.5, "jug": 0.25, "steel_tool": 0.25},
        style="spread", tilt_probability=0.0, dark_probability=0.0,
    ),
}

#: The paper's three categories (Table I): ``--category all`` and the sample scenes.
PAPER_CATEGORIES = ("simple", "typical", "complex")


def _colour(rng: np.random.Generator, sat: tuple[float, float] = (0.4, 0.9),
            val: tuple[float, float] = (0.35, 0.9)) -> tuple[float, float, float]:
    """A random linear RGB colour from hue/saturation/value ranges."""
    r, g, b = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(*sat), rng.uniform(*val))
    return (r, g, b)


def _dark(rng: np.random.Generator) -> tuple[float, float, float]:
    """A near-black colour (albedo 0.02-0.06)."""
    v = rng.uniform(0.02, 0.06)
    return (v, v, v * rng.uniform(0.9, 1.1))


def _seed(rng: np.random.Generator) -> int:
    """A texture seed."""
    return int(rng.integers(0, 2**31 - 1))


def random_object(kind: str, rng: np.random.Generator, dark: bool = False) -> ObjectSpec:
    """One random object of ``kind`` (see OBJECT_KINDS); ``dark`` makes it near-black."""
    u = rng.uniform
    colour = _dark(rng) if dark else None
    if kind in ("box", "carton", "plain_box"):
        dims = {"length": u(60, 240), "width": u(50, 180), "height": u(25, 140)}
        dims["length"], dims["width"] = max(dims["length"], dims["width"]), min(dims["length"], dims["width"])
        if kind == "box":
            mat = Material(colour or _colour(rng), "label", _seed(rng), gloss=u(0.0, 0.3))
        elif kind == "carton":
            brown = (u(0.45, 0.6), u(0.3, 0.4), u(0.17, 0.25))
            mat = Material(colour or brown, "carton", _seed(rng))
        else:  # texture-less: white, grey or a pale colour
            mat = Material(colour or _colour(rng, (0.0, 0.15), (0.6, 0.92)), "plain", _seed(rng))
        return make_object("box", dims, [mat], kind_name=kind)
    if kind == "cylinder":
        lying = int(u() < 0.5)
        dims = {"radius": u(25, 50), "length": u(60, 200), "lying": lying}
        if not lying:
            dims["length"] = min(dims["length"], 150.0)
        mat = Material(colour or _colour(rng), "stripes", _seed(rng), gloss=u(0.1, 0.7))
        return make_object("cylinder", dims, [mat], kind_name=kind)
    if kind == "narrow_cylinder":
        dims = {"radius": u(6, 14), "length": u(90, 220), "lying": 1}
        mat = Material(colour or _colour(rng), "stripes", _seed(rng), gloss=u(0.0, 0.5))
        return make_object("cylinder", dims, [mat], kind_name=kind)
    if kind == "blister":
        rows, cols = int(rng.integers(1, 3)), int(rng.integers(1, 4))
        dims = {"length": u(90, 180), "width": u(70, 140)}
        pitch = min(dims["length"] / cols, dims["width"] / rows)
        dims.update(rows=rows, cols=cols, dome_radius=u(0.25, 0.4) * pitch, card=1.5)
        dims["dome_height"] = u(0.4, 0.9) * dims["dome_radius"]
        card = Material(colour or _colour(rng, (0.2, 0.8), (0.5, 0.95)), "label", _seed(rng))
        clear = u() < 0.7
        dome = Material((0.9, 0.92, 0.95) if clear else _colour(rng), "plain", _seed(rng),
                        transparent=clear, gloss=0.8)
        return make_object("blister", dims, [card, dome], kind_name=kind)
    if kind == "bag":
        dims = {"length": u(110, 260), "width": u(80, 190), "thickness": u(15, 60),
                "wrinkle": u(0.8, 4.0), "wavelength": u(12, 45)}
        mat = Material(colour or _colour(rng), "mottled", _seed(rng), gloss=u(0.0, 0.9))
        return make_object("bag", dims, [mat], rng=rng, kind_name=kind)
    if kind == "heavy_carton":
        dims = {"length": u(150, 300), "width": u(110, 200), "height": u(60, 150)}
        brown = (u(0.45, 0.6), u(0.3, 0.4), u(0.17, 0.25))
        return make_object("box", dims, [Material(colour or brown, "carton", _seed(rng))],
                           kind_name=kind)
    if kind == "jug":  # an opaque plastic jug or bottle, full, lying
        dims = {"radius": u(40, 60), "length": u(160, 260), "lying": 1}
        mat = Material(colour or _colour(rng, (0.3, 0.8), (0.5, 0.9)), "plain", _seed(rng),
                       gloss=u(0.2, 0.6))
        return make_object("cylinder", dims, [mat], kind_name=kind)
    if kind == "steel_tool":  # a steel tool (a wrench, a bar) as its bar: long, narrow, heavy
        dims = {"length": u(180, 320), "width": u(35, 60), "height": u(25, 40)}
        mat = Material(colour or _colour(rng, (0.0, 0.3), (0.3, 0.7)), "plain", _seed(rng),
                       gloss=u(0.3, 0.7))
        return make_object("box", dims, [mat], kind_name=kind)
    if kind == "clear_box":
        dims = {"length": u(80, 200), "width": u(60, 150), "height": u(30, 100)}
        mat = Material((0.9, 0.92, 0.95), "plain", _seed(rng), transparent=True, gloss=0.9)
        return make_object("box", dims, [mat], kind_name=kind)
    if kind == "bottle":
        dims = {"radius": u(25, 45), "length": u(120, 240), "lying": 1}
        mat = Material((0.85, 0.9, 0.92), "plain", _seed(rng), transparent=True, gloss=0.9)
        return make_object("cylinder", dims, [mat], kind_name=kind)
    raise ValueError(f"unknown object kind {kind!r}, expected one of {OBJECT_KINDS}")


def object_mass_kg(spec: ObjectSpec) -> tuple[float, float]:
    """(mass kg, density kg/m^3) of an object: its kind's density class x its mesh volume."""
    density = DENSITY_KG_M3.get(str(spec.info.get("kind_name", spec.kind)), 500.0)
    volume = sum(p.mass_weight * abs(float(p.mesh.volume)) for p in spec.parts)
    return density * volume, density


def mass_class_kg(mass_kg: float) -> float:
    """The smallest of :data:`MASS_CLASSES_KG` at or above ``mass_kg`` (the largest beyond)."""
    return next((c for c in MASS_CLASSES_KG if c >= mass_kg), MASS_CLASSES_KG[-1])


def _stacked_copy(base: ObjectSpec, rng: np.random.Generator) -> ObjectSpec:
    """A box of the same colour and nearly the same size, to be stacked on ``base``."""
    dims = {k: v * rng.uniform(0.97, 1.0) for k, v in base.dims_mm.items()}
    mat = base.parts[0].material
    top = make_object("box", dims, [Material(mat.rgb, mat.texture, _seed(rng))],
                      kind_name=base.info.get("kind_name", "plain_box"))
    top.stack_on_previous = True
    top.info["dark"] = bool(base.info.get("dark", False))
    return top


def sample_objects(category: CategoryConfig, rng: np.random.Generator,
                   maker: Callable[[str, np.random.Generator, bool], ObjectSpec] | None = None
                   ) -> list[ObjectSpec]:
    """The objects to drop into the bin for one scene, in drop order; ``maker(kind, rng, dark)``
    builds each object (default :func:`random_object`)."""
    maker = maker or random_object
    n = int(rng.integers(category.count[0], category.count[1] + 1))
    kinds = list(category.kinds)
    p = np.array([category.kinds[k] for k in kinds], dtype=np.float64)
    p /= p.sum()
    specs: list[ObjectSpec] = []
    while len(specs) < n:
        kind = kinds[int(rng.choice(len(kinds), p=p))]
        dark = kind not in TRANSPARENT_KINDS and rng.uniform() < category.dark_probability
        spec = maker(kind, rng, dark)
        spec.info["dark"] = bool(dark)
        specs.append(spec)
        if kind == "plain_box" and rng.uniform() < category.stack_probability:
            for _ in range(int(rng.integers(1, 3))):  # a stack of 2-3 look-alike boxes
                if len(specs) >= n:
                    break
                specs.append(_stacked_copy(spec, rng))
    return specs


def random_bin_material(rng: np.random.Generator) -> Material:
    """A coloured plastic bin: blue, grey, red, green, yellow or black-ish."""
    palette = [(0.1, 0.25, 0.55), (0.45, 0.47, 0.5), (0.6, 0.12, 0.08), (0.12, 0.4, 0.18),
               (0.75, 0.6, 0.08), (0.08, 0.08, 0.09)]
    base = np.array(palette[int(rng.integers(len(palette)))]) * rng.uniform(0.85, 1.1)
    return Material(tuple(np.clip(base, 0, 1)), "plain", _seed(rng), gloss=0.15)


def random_ground_material(rng: np.random.Generator) -> Material:
    """A grey conveyor belt or floor."""
    v = rng.uniform(0.12, 0.35)
    return Material((v, v, v * 1.05), "plain", _seed(rng))


def scene_environment(rng: np.random.Generator, cfg: BinConfig) -> list[Part]:
    """Bin and ground parts (bin frame) with random materials; ground last."""
    return bin_parts(cfg, random_bin_material(rng)) + [ground_part(cfg, random_ground_material(rng))]
