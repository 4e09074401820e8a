"""Public entry points: one synthetic bin scene, or a folder of them.

``generate_scene(category, seed, size)`` drops random objects of the category into a bin, ray
casts the scene from a Zivid Two-like camera, applies the sensor model to the depth (and, with
its own noise, to the empty bin for ``background_depth``), shades the colour image and computes
the ground-truth grasp quality from the exact geometry. The result is deterministic given
(category, seed, size); the objects, their layout and the camera pose depend on (category, seed)
only, so the same scene can be made at any resolution.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StudioError
from ..scene_io import Scene, save_scene
from .camera import ZIVID_TWO_SIZE, Camera, CameraConfig, sample_camera
from .catalogue import CATEGORIES, sample_objects, scene_environment
from .ground_truth import GraspQualityParams, ObjectTruth, QualityTerms, grasp_quality
from .layout import LayoutConfig, PlacedObject, place_objects
from .objects import BinConfig, Part
from .render import Render, SceneGeometry, render, scene_geometry
from .sensor import SensorModel, measure_depth
from .shading import LightConfig, albedo_map, shade, specular_map

__all__ = [
    "CATEGORY_NAMES",
    "SynthResult",
    "generate_scene",
    "generate_dataset",
    "synthesize",
    "exact_quality",
    "object_truths",
    "parse_size",
]

#: Scene categories, as in the paper's evaluation.
CATEGORY_NAMES = tuple(CATEGORIES)
_GRAY = np.array([0.299, 0.587, 0.114], np.float32)
MAX_SIZE_PX = 8192


@dataclass
class SynthResult:
    """A generated scene with everything behind it (exact render, layout, camera, GT terms)."""

    scene: Scene
    placed: list[PlacedObject]
    camera: Camera
    render: Render
    quality: QualityTerms
    geometry: SceneGeometry


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H) in pixels; StudioError on anything else."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise StudioError("image size must look like WIDTHxHEIGHT", field="--size",
                          expected="e.g. 1944x1200 or 640x400", actual=text)
    w, h = int(parts[0]), int(parts[1])
    _check_size((w, h))
    return w, h


def _check_size(size: tuple[int, int]) -> None:
    """Raise StudioError unless 16 <= W, H <= MAX_SIZE_PX."""
    w, h = size
    if not (16 <= w <= MAX_SIZE_PX and 16 <= h <= MAX_SIZE_PX):
        raise StudioError("image size out of range", field="size",
                          expected=f"16..{MAX_SIZE_PX} pixels a side", actual=f"{w}x{h}")


def _check_category(category: str) -> str:
    """Normalised category name or StudioError."""
    name = str(category).lower()
    if name not in CATEGORIES:
        raise StudioError("unknown scene category", field="category",
                          expected=" | ".join(CATEGORY_NAMES), actual=category)
    return name


def _rngs(category: str, seed: int) -> dict[str, np.random.Generator]:
    """Independent generators per stage from (category, seed)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise StudioError("seed must be a non-negative integer", field="seed", actual=seed)
    ss = np.random.SeedSequence([int(seed), CATEGORY_NAMES.index(category), 0x5EED])
    names = ("objects", "layout", "environment", "camera", "sensor", "background", "shading")
    return {n: np.random.default_rng(s) for n, s in zip(names, ss.spawn(len(names)))}


def object_truths(placed: list[PlacedObject], camera: Camera,
                  params: GraspQualityParams) -> dict[int, ObjectTruth]:
    """Per-instance COM (camera frame), horizontal extent (mm) and buried flag."""
    T_camera_bin = np.linalg.inv(camera.T_bin_camera)
    out = {}
    for obj in placed:
        com_bin = obj.com_bin_m
        verts = np.concatenate([np.asarray(p.mesh.vertices) for p in obj.spec.parts])
        verts = verts @ obj.T_bin_object[:3, :3].T
        extent_mm = float(np.max(np.hypot(verts[:, 0], verts[:, 1]))) * 1000.0
        out[obj.id] = ObjectTruth(
            com_camera_m=(T_camera_bin[:3, :3] @ com_bin + T_camera_bin[:3, 3]).astype(np.float32),
            extent_mm=extent_mm,
            excluded=obj.covered_fraction > params.max_covered_fraction,
        )
    return out


def exact_quality(rend: Render, placed: list[PlacedObject],
                  params: GraspQualityParams | None = None) -> QualityTerms:
    """Ground-truth grasp quality of an exact render of ``placed`` objects."""
    params = params or GraspQualityParams()
    return grasp_quality(
        rend.first.depth_m, rend.normals_camera("first"), rend.instances, rend.transparent,
        rend.camera.intrinsics, object_truths(placed, rend.camera, params), rend.camera.up_camera,
        params,
    )


def _measure(geometry: SceneGeometry, rend: Render, rng: np.random.Generator,
             sensor: SensorModel, light: LightConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(measured depth, albedo, specular highlight) of a render's opaque surfaces."""
    alb = albedo_map(geometry, rend.opaque)
    spec = specular_map(geometry, rend, rend.opaque, light)
    return measure_depth(rend, np.einsum("hwc,c->hw", alb, _GRAY), spec, rng, sensor), alb, spec


def _object_meta(obj: PlacedObject, terms: QualityTerms, rend: Render,
                 truth: ObjectTruth) -> dict[str, Any]:
    """The scene.json record of one object."""
    mask = rend.instances == obj.id
    spec = obj.spec
    return {
        "id": obj.id,
        "kind": spec.info.get("kind_name", spec.kind),
        "shape": spec.kind,
        "transparent": spec.transparent,
        "partly_transparent": spec.partly_transparent,
        "dark": bool(spec.info.get("dark", False)),
        "dims_mm": {k: round(float(v), 2) for k, v in spec.dims_mm.items()},
        "T_bin_object": np.round(obj.T_bin_object, 6).tolist(),
        "com_camera_m": np.round(truth.com_camera_m.astype(float), 6).tolist(),
        "supports": obj.supports,
        "covered_by": sorted(obj.covered_by),
        "covered_fraction": round(obj.covered_fraction, 4),
        "buried": truth.excluded,
        "visible_px": int(mask.sum()),
        "graspable_px": int((mask & (terms.quality > 0)).sum()),
    }


def synthesize(category: str, seed: int, size: tuple[int, int] = ZIVID_TWO_SIZE, *,
               sensor: SensorModel | None = None, quality: GraspQualityParams | None = None,
               layout: LayoutConfig | None = None, camera: CameraConfig | None = None,
               bin_config: BinConfig | None = None, light: LightConfig | None = None) -> SynthResult:
    """Generate one scene and keep the exact render, layout and ground-truth terms."""
    category = _check_category(category)
    size = (int(size[0]), int(size[1]))
    _check_size(size)
    sensor, quality = sensor or SensorModel(), quality or GraspQualityParams()
    bin_cfg, light = bin_config or BinConfig(), light or LightConfig()
    rng = _rngs(category, seed)
    cat = CATEGORIES[category]
    specs = sample_objects(cat, rng["objects"])
    # Heaps: stand-ins for objects that find no place (spread scenes sort by size, no spares).
    spares = sample_objects(cat, rng["objects"]) if cat.style == "heap" else []
    placed = place_objects(specs + spares, bin_cfg, rng["layout"], cat.style, cat.tilt_probability,
                           layout, max_objects=len(specs))
    environment: list[Part] = scene_environment(rng["environment"], bin_cfg)
    cam = sample_camera(rng["camera"], size, camera)
    geometry = scene_geometry(placed, environment)
    rend = render(geometry, cam)
    depth_m, alb, spec = _measure(geometry, rend, rng["sensor"], sensor, light)
    color = shade(geometry, rend, rng["shading"], light, albedo_opaque=alb, specular_opaque=spec)
    bg_geometry = scene_geometry([], environment, include_objects=False)
    bg_render = render(bg_geometry, cam)
    background_m, _, _ = _measure(bg_geometry, bg_render, rng["background"], sensor, light)
    terms = exact_quality(rend, placed, quality)
    truths = object_truths(placed, cam, quality)
    meta = {
        "camera": "synthetic (Zivid Two-like)",
        "description": f"{category} bin scene, {len(placed)} objects (synthetic)",
        "source": "studio synth",
        "license": "CC0-1.0",
        "category": category,
        "seed": int(seed),
        "size": list(size),
        "generator_version": 1,
        "T_bin_camera": np.round(cam.T_bin_camera, 6).tolist(),
        "projector_offset_m": list(cam.projector_offset_m),
        "bin": dataclasses.asdict(bin_cfg),
        "sensor_model": dataclasses.asdict(sensor),
        "quality_gt_params": dataclasses.asdict(quality),
        "objects": [_object_meta(o, terms, rend, truths[o.id]) for o in placed],
    }
    scene = Scene(
        depth_m=depth_m,
        intrinsics=cam.intrinsics,
        color=color,
        background_depth_m=background_m,
        instances=rend.instances.astype(np.int32),
        quality_gt=terms.quality,
        meta=meta,
    )
    return SynthResult(scene, placed, cam, rend, terms, geometry)


def generate_scene(category: str, seed: int, size: tuple[int, int] = ZIVID_TWO_SIZE, *,
                   sensor: SensorModel | None = None,
                   quality: GraspQualityParams | None = None) -> Scene:
    """One synthetic RGB-D bin scene of ``category`` (simple | typical | complex) at ``size``."""
    return synthesize(category, seed, size, sensor=sensor, quality=quality).scene


def generate_dataset(out: str | os.PathLike[str], category: str, count: int, seed: int = 0,
                     size: tuple[int, int] = ZIVID_TWO_SIZE, *, overwrite: bool = False,
                     progress: bool = False) -> list[Path]:
    """Write ``count`` scenes as ``out/<category>_0000`` ... (seeds seed, seed+1, ...)."""
    category = _check_category(category)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise StudioError("count must be a positive integer", field="count", actual=count)
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise StudioError("output exists and is not a folder", file=root)
    paths = [root / f"{category}_{i:04d}" for i in range(count)]
    existing = [p for p in paths if p.exists()]
    if existing and not overwrite:
        raise StudioError("scene folder exists (use overwrite / --overwrite to replace it)",
                          file=existing[0])
    iterator: Any = range(count)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"synth {category}", unit="scene")
    for i in iterator:
        scene = generate_scene(category, seed + i, size)
        if paths[i].exists():
            shutil.rmtree(paths[i])
        save_scene(scene, paths[i])
    return paths
