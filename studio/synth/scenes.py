"""Scene types: what the objects lie on and what else the camera sees (support frame, metres).

- ``bin``: the original fixed 600x400x200 mm bin on a grey floor (the default; old seeds
  reproduce exactly);
- ``tote``: totes and bins of random size, depth, wall height and thickness, draft and colour;
- ``tabletop``: a table with legs, the floor 0.7-0.9 m below the top, furniture boxes and a
  wall behind, so that the table edge and the room are in view;
- ``shelf``: a shelf compartment (with its neighbours) seen from the front; the picker
  approaches horizontally, so the ground truth's approach axis is the shelf's outward normal.

The support frame has its origin at the centre of the support surface (bin floor, table top,
shelf board), z up; shelves open towards -y. New scene types use the extended object mix
(:data:`EXTENDED_KINDS`), the ``bin`` keeps the original one.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from .catalogue import CategoryConfig, random_ground_material, scene_environment
from .objects import BinConfig, Material, Part, bin_parts, box_mesh, ground_part

__all__ = ["SCENE_TYPES", "EXTENDED_KINDS", "Stage", "build_stage", "extended_category"]

SCENE_TYPES = ("bin", "tote", "tabletop", "shelf")

#: Object mix of the new scene types, per category (kind -> weight).
EXTENDED_KINDS: dict[str, dict[str, float]] = {
    "simple": {"box": 0.25, "carton": 0.2, "cylinder": 0.15, "can": 0.15, "book": 0.1,
               "bevelled_box": 0.15},
    "typical": {"box": 0.12, "carton": 0.12, "cylinder": 0.08, "bag": 0.1, "soft_bag": 0.06,
                "blister": 0.06, "can": 0.08, "plastic_bottle": 0.08, "cup": 0.06, "bowl": 0.04,
                "tool": 0.06, "book": 0.07, "bevelled_box": 0.07},
    "complex": {"plain_box": 0.15, "blister": 0.1, "narrow_cylinder": 0.08, "bag": 0.07,
                "soft_bag": 0.07, "clear_box": 0.07, "bottle": 0.06, "clear_bottle": 0.05,
                "cup": 0.07, "bowl": 0.05, "tool": 0.1, "book": 0.06, "bevelled_box": 0.04,
                "can": 0.03},
}


@dataclass
class Stage:
    """The support of one scene: layout region, environment parts and what to record."""

    scene_type: str
    layout_region: BinConfig  # floor extents and height limit for the object drop
    environment: list[Part]  # bin frame, instance id 0
    target_bin_m: np.ndarray | None  # what the camera looks at (None: the support's centre)
    approach_bin: np.ndarray  # unit vector from the support towards the picker (bin frame)
    bin: BinConfig | None = None  # the tote, if any
    shelf: dict | None = None  # the shelf compartment, if any (metres, support frame)


def extended_category(category: CategoryConfig, meshes_weight: float = 0.0) -> CategoryConfig:
    """``category`` with the extended object mix (plus ``mesh`` objects at ``meshes_weight``)."""
    kinds = dict(EXTENDED_KINDS[category.name])
    if meshes_weight > 0:
        total = sum(kinds.values())
        kinds["mesh"] = meshes_weight * total / (1.0 - meshes_weight)
    from dataclasses import replace

    return replace(category, kinds=kinds)


def _material(rng: np.random.Generator, sat: tuple[float, float], val: tuple[float, float],
              texture: str = "plain") -> Material:
    """A random material (linear RGB) from saturation / value ranges."""
    rgb = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(*sat), rng.uniform(*val))
    return Material(tuple(float(c) for c in rgb), texture, int(rng.integers(2**31 - 1)),
                    gloss=float(rng.uniform(0.0, 0.3)))


def _box(material: Material, centre: tuple[float, float, float], size: tuple[float, float, float]) -> Part:
    """An axis-aligned box part (metres, bin frame)."""
    mesh = box_mesh(*size)
    mesh.apply_translation(centre)
    return Part(mesh, material, uv_mode="box")


def _tote(rng: np.random.Generator) -> Stage:
    """A random tote (inner 300-650 x 200-450 x 80-320 mm) on the floor."""
    L = rng.uniform(300, 650)
    W = rng.uniform(200, min(L, 450))
    cfg = BinConfig(inner_length_mm=L, inner_width_mm=W, inner_height_mm=rng.uniform(80, 320),
                    wall_mm=rng.uniform(4, 12), floor_mm=rng.uniform(4, 10),
                    draft_deg=rng.uniform(0, 4), rim_mm=rng.uniform(8, 35),
                    rim_thickness_mm=rng.uniform(3, 8))
    if rng.uniform() < 0.5:
        env = scene_environment(rng, cfg)
    else:  # any colour, not only the palette
        env = bin_parts(cfg, _material(rng, (0.3, 0.9), (0.15, 0.8))) + \
            [ground_part(cfg, random_ground_material(rng))]
    target = np.array([0.0, 0.0, cfg.height_m])  # the camera distance counts from the rim
    return Stage("tote", cfg, env, target, np.array([0.0, 0.0, 1.0]), bin=cfg)


def _tabletop(rng: np.random.Generator) -> Stage:
    """A table (top at z = 0) with legs, the floor 0.7-0.9 m lower, furniture and a wall."""
    region = BinConfig(inner_length_mm=rng.uniform(350, 550), inner_width_mm=rng.uniform(250, 400),
                       inner_height_mm=160.0, draft_deg=0.0, wall_mm=0.0)
    L, W, t = rng.uniform(0.7, 1.4), rng.uniform(0.55, 0.9), rng.uniform(0.02, 0.04)
    floor_z = -rng.uniform(0.7, 0.9)
    off = np.array([rng.uniform(-0.5, 0.5) * (L - 0.55), rng.uniform(-0.5, 0.5) * (W - 0.42), 0.0])
    top_mat = _material(rng, (0.0, 0.5), (0.2, 0.85), "mottled")
    parts = [_box(top_mat, (off[0], off[1], -t / 2), (L, W, t))]
    leg = rng.uniform(0.03, 0.06)
    for sx in (-1, 1):
        for sy in (-1, 1):
            c = (off[0] + sx * (L / 2 - leg), off[1] + sy * (W / 2 - leg), (floor_z - t) / 2)
            parts.append(_box(top_mat, c, (leg, leg, -floor_z - t)))
    floor = ground_part(BinConfig(floor_mm=0.0), random_ground_material(rng), half_extent_m=4.0)
    floor.mesh.apply_translation([0, 0, floor_z])
    parts.append(floor)
    for _ in range(int(rng.integers(2, 5))):  # furniture boxes around the table
        size = (rng.uniform(0.3, 0.8), rng.uniform(0.3, 0.8), rng.uniform(0.3, 1.1))
        ang = rng.uniform(0, 2 * np.pi)
        r = rng.uniform(0.9, 1.8) + max(L, W) / 2
        c = (off[0] + r * np.cos(ang), off[1] + r * np.sin(ang), floor_z + size[2] / 2)
        parts.append(_box(_material(rng, (0.0, 0.6), (0.1, 0.8), "carton"), c, size))
    wall_y = off[1] + W / 2 + rng.uniform(0.6, 1.6)
    parts.append(_box(_material(rng, (0.0, 0.2), (0.5, 0.9)), (0, wall_y + 0.05, floor_z + 1.5),
                      (8.0, 0.1, 3.0)))
    return Stage("tabletop", region, parts, np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))


def _shelf(rng: np.random.Generator) -> Stage:
    """A shelf compartment (3 x 3 of them), board top at z = 0, open towards -y."""
    W, D, H = rng.uniform(0.4, 0.8), rng.uniform(0.3, 0.45), rng.uniform(0.25, 0.4)
    t = rng.uniform(0.015, 0.03)
    region = BinConfig(inner_length_mm=W * 1000 - 10, inner_width_mm=D * 1000 - 10,
                       inner_height_mm=H * 1000 - 50, draft_deg=0.0, wall_mm=0.0)
    mat = _material(rng, (0.0, 0.5), (0.25, 0.85), "mottled")
    parts = []
    span = 3 * W + 4 * t
    for k in range(-1, 3):  # boards (top surfaces at k (H + t))
        z = k * (H + t)
        parts.append(_box(mat, (0, 0, z - t / 2), (span, D, t)))
    for k in (-2, -1, 1, 2):  # vertical walls between compartments
        x = np.sign(k) * ((abs(k) - 0.5) * W + (abs(k) - 1) * t + t / 2)
        parts.append(_box(mat, (x, 0, H / 2 + 0.0), (t, D, 4 * (H + t))))
    parts.append(_box(mat, (0, D / 2 + t / 2, H / 2), (span, t, 4 * (H + t))))  # back wall
    floor_z = -(H + t) - rng.uniform(0.2, 0.6)
    floor = ground_part(BinConfig(floor_mm=0.0), random_ground_material(rng), half_extent_m=4.0)
    floor.mesh.apply_translation([0, 0, floor_z])
    parts.append(floor)
    target = np.array([0.0, 0.0, 0.35 * H])
    record = {"compartment_size_m": [round(W, 6), round(D, 6), round(H, 6)],
              "board_thickness_m": round(t, 6), "opening_axis": [0.0, -1.0, 0.0]}
    return Stage("shelf", region, parts, target, np.array([0.0, -1.0, 0.0]), shelf=record)


def build_stage(scene_type: str, rng: np.random.Generator) -> Stage:
    """The stage of ``scene_type``, random from ``rng`` (the original bin for ``bin``)."""
    if scene_type == "bin":
        cfg = BinConfig()
        return Stage("bin", cfg, scene_environment(rng, cfg), np.array([0.0, 0.0, cfg.height_m]),
                     np.array([0.0, 0.0, 1.0]), bin=cfg)
    if scene_type == "tote":
        return _tote(rng)
    if scene_type == "tabletop":
        return _tabletop(rng)
    if scene_type == "shelf":
        return _shelf(rng)
    raise ValueError(f"unknown scene type {scene_type!r}, expected one of {SCENE_TYPES}")

