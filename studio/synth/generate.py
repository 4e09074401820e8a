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
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import StudioError
from ..scene_io import Scene
from .camera import ZIVID_TWO_SIZE, Camera, CameraConfig, sample_camera
from .catalogue import (CATEGORIES, mass_class_kg, object_mass_kg, random_object, sample_objects,
                        scene_environment)
from .ground_truth import GraspQualityParams, ObjectTruth, QualityTerms, grasp_quality
from .layout import LayoutConfig, PlacedObject, place_objects
from .meshes import pybullet_mesh_dir, random_mesh_object
from .objects import BinConfig, ObjectSpec
from .options import Resolved, SynthOptions, parse_category, resolve
from .presets import CameraPreset
from .render import Render, SceneGeometry, render, scene_geometry
from .scenes import Stage, build_stage, extended_category
from .sensor import SensorModel
from .sensors import measure, sample_sensor_state
from .shading import LightConfig, albedo_map, shade, specular_map
from .shapes import EXTRA_KINDS, random_extra_object
from .viewpoint import PoseSpec, sample_view

__all__ = [
    "CATEGORY_NAMES",
    "SynthResult",
    "generate_scene",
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


def _rngs(category: str, seed: int, salt: int = 0) -> dict[str, np.random.Generator]:
    """Independent generators per stage from (category, seed); ``salt`` separates named slices.

    The first seven streams are those of the original generator (same seeds, same scenes); the
    later ones draw the new choices (random preset / scene type, sensor constants).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise StudioError("seed must be a non-negative integer", field="seed", actual=seed)
    key = [int(seed), CATEGORY_NAMES.index(category), 0x5EED] + ([salt] if salt else [])
    ss = np.random.SeedSequence(key)
    names = ("objects", "layout", "environment", "camera", "sensor", "background", "shading",
             "options", "sensor_state")
    return {n: np.random.default_rng(s) for n, s in zip(names, ss.spawn(len(names)))}


def object_truths(placed: list[PlacedObject], camera: Camera, params: GraspQualityParams,
                  approach_bin: np.ndarray | None = None) -> dict[int, ObjectTruth]:
    """Per-instance COM (camera frame), extent (mm) perpendicular to the approach axis (bin
    frame, default +z: the horizontal extent) and buried flag."""
    T_camera_bin = np.linalg.inv(camera.T_bin_camera)
    out = {}
    for obj in placed:
        com_bin = obj.com_bin_m
        verts = np.concatenate([np.asarray(p.mesh.vertices) for p in obj.spec.parts])
        verts = verts @ obj.T_bin_object[:3, :3].T
        if approach_bin is None or abs(float(approach_bin[2])) > 0.999:
            extent_mm = float(np.max(np.hypot(verts[:, 0], verts[:, 1]))) * 1000.0
        else:
            a = np.asarray(approach_bin, float) / np.linalg.norm(approach_bin)
            perp = verts - np.outer(verts @ a, a)
            extent_mm = float(np.max(np.linalg.norm(perp, axis=1))) * 1000.0
        out[obj.id] = ObjectTruth(
            com_camera_m=(T_camera_bin[:3, :3] @ com_bin + T_camera_bin[:3, 3]).astype(np.float32),
            extent_mm=extent_mm,
            excluded=obj.covered_fraction > params.max_covered_fraction,
        )
    return out


def exact_quality(rend: Render, placed: list[PlacedObject],
                  params: GraspQualityParams | None = None,
                  approach_bin: np.ndarray | None = None) -> QualityTerms:
    """Ground-truth grasp quality of an exact render of ``placed`` objects; ``approach_bin`` is
    the unit vector (bin frame) from the surface towards the picker, default up (+z)."""
    params = params or GraspQualityParams()
    up = rend.camera.up_camera if approach_bin is None else \
        rend.camera.T_bin_camera[:3, :3].T @ np.asarray(approach_bin, float)
    return grasp_quality(
        rend.first.depth_m, rend.normals_camera("first"), rend.instances, rend.transparent,
        rend.camera.intrinsics, object_truths(placed, rend.camera, params, approach_bin), up,
        params,
    )


def _measure(geometry: SceneGeometry, rend: Render, rng: np.random.Generator, preset: CameraPreset,
             state: dict[str, Any], light: LightConfig, original: bool
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(measured depth, albedo, specular highlight) of a render's opaque surfaces."""
    alb = albedo_map(geometry, rend.opaque)
    spec = specular_map(geometry, rend, rend.opaque, light)
    gray = np.einsum("hwc,c->hw", alb, _GRAY)
    return measure(rend, gray, spec, rng, preset, state, legacy=original), alb, spec


def _object_meta(obj: PlacedObject, terms: QualityTerms, rend: Render,
                 truth: ObjectTruth) -> dict[str, Any]:
    """The scene.json record of one object."""
    mask = rend.instances == obj.id
    spec = obj.spec
    mass, density = object_mass_kg(spec)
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
        "mass_kg": round(mass, 4),
        "density_kg_m3": density,
        "mass_class_kg": mass_class_kg(mass),
        "supports": obj.supports,
        "covered_by": sorted(obj.covered_by),
        "covered_fraction": round(obj.covered_fraction, 4),
        "buried": truth.excluded,
        "visible_px": int(mask.sum()),
        "graspable_px": int((mask & (terms.quality > 0)).sum()),
    }


def _support_plane(T_bin_camera: np.ndarray) -> dict[str, Any]:
    """The support plane z = 0 (bin frame) in the camera frame: n . p + d = 0, n towards the camera."""
    T = np.linalg.inv(T_bin_camera)
    n = T[:3, :3] @ np.array([0.0, 0.0, 1.0])
    d = -float(n @ T[:3, 3])
    if d < 0:  # the camera (origin) must lie on the positive side
        n, d = -n, -d
    return {"n": np.round(n, 6).tolist(), "d": round(d, 6)}


def _synth_meta(stage: Stage, res: Resolved, cam: Camera, state: dict[str, Any],
                label: str, category: str) -> dict[str, Any]:
    """The scene.json ``synth`` record: scene type, preset, support plane, bin, pose."""
    T_cb = np.linalg.inv(cam.T_bin_camera)
    target = np.zeros(3) if stage.target_bin_m is None else stage.target_bin_m
    out: dict[str, Any] = {
        "scene_type": stage.scene_type,
        "camera_preset": res.preset.name,
        "camera_family": res.preset.family,
        "category": label,
        "object_category": category,
        "object_mix": "extended" if res.extended else "classic",
        "support_plane": _support_plane(cam.T_bin_camera),
        "approach_camera": np.round(T_cb[:3, :3] @ stage.approach_bin, 6).tolist(),
        "camera_distance_m": round(float(np.linalg.norm(cam.centre_bin_m - target)), 4),
        "sensor_state": state,
    }
    if stage.shelf is not None:  # compartment in the support frame (origin: board centre)
        out["shelf"] = {"T_camera_shelf": np.round(T_cb, 6).tolist(), **stage.shelf}
    if stage.bin is not None:
        b = stage.bin
        out["bin"] = {
            "T_camera_bin": np.round(T_cb, 6).tolist(),
            "inner_size_m": [b.inner_length_mm / 1000, b.inner_width_mm / 1000, b.inner_height_mm / 1000],
            "wall_thickness_m": b.wall_mm / 1000,
            "floor_inner_size_m": [round(2 * v, 6) for v in b.floor_half_extents_m],
            "draft_deg": b.draft_deg,
        }
    return out


#: A camera pose whose view holds less than this share of pixels within the preset's working
#: range is moved along its optical axis until the median depth lies mid-range: a close PhoXi
#: S (384-520 mm) aimed at a tote can otherwise see the whole tote beyond its 520 mm, an image
#: without one valid depth.
MIN_IN_RANGE_FRACTION = 0.05


def in_range_fraction(depth_m: np.ndarray, range_m: tuple[float, float]) -> float:
    """Share of pixels whose exact depth (m) lies in the working range [near, far]."""
    near, far = range_m
    return float(((depth_m >= near) & (depth_m <= far)).mean()) if depth_m.size else 0.0


def into_range(cam: Camera, depth_m: np.ndarray, range_m: tuple[float, float]) -> Camera:
    """``cam`` moved along its optical axis so that the median of the exact depth (m) that it
    renders lies in the middle of the working range (unchanged if it renders nothing)."""
    seen = depth_m[np.isfinite(depth_m) & (depth_m > 0)]
    if not seen.size:
        return cam
    shift = float(np.median(seen)) - 0.5 * (range_m[0] + range_m[1])  # > 0: move forward
    T = cam.T_bin_camera.copy()
    T[:3, 3] += shift * T[:3, 2]  # the camera's z axis in the bin frame
    return dataclasses.replace(cam, T_bin_camera=T)


def _maker(meshes: str) -> Callable[[str, np.random.Generator, bool], ObjectSpec]:
    """Object factory over the original, extra and (optional) mesh kinds."""
    def make(kind: str, rng: np.random.Generator, dark: bool) -> ObjectSpec:
        if kind == "mesh":
            spec = random_mesh_object(rng, dark)
            return spec if spec is not None else random_object("box", rng, dark)
        if kind in EXTRA_KINDS:
            return random_extra_object(kind, rng, dark)
        return random_object(kind, rng, dark)
    return make


def synthesize(category: str, seed: int, size: tuple[int, int] = ZIVID_TWO_SIZE, *,
               sensor: SensorModel | None = None, quality: GraspQualityParams | None = None,
               layout: LayoutConfig | None = None, camera: CameraConfig | None = None,
               bin_config: BinConfig | None = None, light: LightConfig | None = None,
               options: SynthOptions | None = None) -> SynthResult:
    """Generate one scene and keep the exact render, layout and ground-truth terms.

    ``category`` is a spec: simple | typical | complex, or a slice (``closerange[:category]``,
    whose options replace ``options``). ``sensor`` / ``camera`` / ``bin_config`` override the
    original generator's models (``sensor`` applies to structured-light presets only).
    """
    label, category, slice_opts = parse_category(category)
    opts = slice_opts or options or SynthOptions()
    size = (int(size[0]), int(size[1]))
    _check_size(size)
    quality, light = quality or GraspQualityParams(), light or LightConfig()
    rng = _rngs(category, seed, salt=zlib.crc32(label.encode()) if slice_opts else 0)
    res = resolve(opts, rng["options"])
    preset = res.preset
    if sensor is not None and preset.sensor is not None:
        preset = dataclasses.replace(preset, sensor=sensor)
    cat = CATEGORIES[category]
    if res.extended:
        cat = extended_category(cat, 0.3 if opts.meshes == "pybullet" else 0.0)
        if opts.meshes == "pybullet":
            pybullet_mesh_dir()  # a clear error now if pybullet is missing
    make = _maker(opts.meshes)
    specs = sample_objects(cat, rng["objects"], make)
    # Heaps: stand-ins for objects that find no place (spread scenes sort by size, no spares).
    spares = sample_objects(cat, rng["objects"], make) if cat.style == "heap" else []
    if bin_config is not None and res.scene_type == "bin":
        stage = Stage("bin", bin_config, scene_environment(rng["environment"], bin_config),
                      np.array([0.0, 0.0, bin_config.height_m]), np.array([0.0, 0.0, 1.0]),
                      bin=bin_config)
    else:
        stage = build_stage(res.scene_type, rng["environment"])
    placed = place_objects(specs + spares, stage.layout_region, rng["layout"], cat.style,
                           cat.tilt_probability, layout, max_objects=len(specs))
    if res.original and camera is not None:
        cam = sample_camera(rng["camera"], size, camera)
    else:
        cam = sample_view(rng["camera"], preset, size, stage.scene_type, opts.pose, stage.target_bin_m)
    state = sample_sensor_state(preset, rng["sensor_state"])
    geometry = scene_geometry(placed, stage.environment)
    rend = render(geometry, cam)
    if in_range_fraction(rend.first.depth_m, preset.range_m) < MIN_IN_RANGE_FRACTION:
        cam = into_range(cam, rend.first.depth_m, preset.range_m)
        rend = render(geometry, cam)
    depth_m, alb, spec = _measure(geometry, rend, rng["sensor"], preset, state, light, res.original)
    color = shade(geometry, rend, rng["shading"], light, albedo_opaque=alb, specular_opaque=spec)
    bg_geometry = scene_geometry([], stage.environment, include_objects=False)
    bg_render = render(bg_geometry, cam)
    background_m, _, _ = _measure(bg_geometry, bg_render, rng["background"], preset, state, light,
                                  res.original)
    approach = None if stage.scene_type != "shelf" else stage.approach_bin
    terms = exact_quality(rend, placed, quality, approach)
    truths = object_truths(placed, cam, quality, approach)
    camera_name = "synthetic (Zivid Two-like)" if preset.name == "zivid-two" else f"synthetic ({preset.name})"
    meta = {
        "camera": camera_name,
        "description": f"{label} {stage.scene_type} scene, {len(placed)} objects (synthetic)",
        "source": "studio synth",
        "license": "CC0-1.0",
        "category": label,
        "seed": int(seed),
        "size": list(size),
        "generator_version": 1 if res.original else 2,
        "T_bin_camera": np.round(cam.T_bin_camera, 6).tolist(),
        "projector_offset_m": list(cam.projector_offset_m),
        ("bin" if stage.bin is not None else "layout_region"): dataclasses.asdict(stage.layout_region),
        "sensor_model": dataclasses.asdict(preset.sensor or preset.artefacts),
        "quality_gt_params": dataclasses.asdict(quality),
        "objects": [_object_meta(o, terms, rend, truths[o.id]) for o in placed],
        "synth": _synth_meta(stage, res, cam, state, label, category),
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
                   sensor: SensorModel | None = None, quality: GraspQualityParams | None = None,
                   options: SynthOptions | None = None, camera: str | None = None,
                   scene_type: str | None = None, pose: PoseSpec | None = None) -> Scene:
    """One synthetic RGB-D scene of ``category`` (simple | typical | complex | closerange[:c]).

    ``camera`` (preset name or ``random``), ``scene_type`` (bin | tote | tabletop | shelf |
    random) and ``pose`` override the fields of ``options``; all default to the original bin.
    """
    opts = options or SynthOptions()
    changes = {k: v for k, v in (("camera", camera), ("scene", scene_type), ("pose", pose)) if v is not None}
    if changes:
        opts = dataclasses.replace(opts, **changes)
    return synthesize(category, seed, size, sensor=sensor, quality=quality, options=opts).scene
