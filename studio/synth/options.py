"""What to generate besides (category, seed, size): camera preset, scene type, pose, objects.

:class:`SynthOptions` holds the choices of ``studio synth --camera --scene --pose --distance
--max-tilt --objects --meshes``; the defaults are the original generator (Zivid Two-like
camera, fixed pose about 1.2 m above the original bin, the original object mix), so old seeds
reproduce exactly. Named slices are category spec strings for the evaluation table:
``closerange`` (or ``closerange:<category>``) is a RealSense D435 0.5-0.8 m from a tabletop or
a tote, with the typical object mix unless another category is named.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import StudioError
from .catalogue import CATEGORIES
from .meshes import MESH_SOURCES
from .presets import PRESET_NAMES, CameraPreset, get_preset
from .scenes import SCENE_TYPES
from .viewpoint import PoseSpec, distance_range

__all__ = ["SynthOptions", "SLICES", "OBJECT_MIXES", "parse_category", "resolve"]

#: Values of ``--objects``: auto = classic for the original bin, extended for other scenes.
OBJECT_MIXES = ("auto", "classic", "extended")


@dataclass(frozen=True)
class SynthOptions:
    """Camera preset (or ``random``), scene type (or ``random``), pose, object mix, mesh source.

    ``scene_choices`` / ``camera_choices`` are what ``random`` picks from (uniformly, per seed);
    with an explicit distance range, ``random`` cameras are only the presets whose working range
    allows it.
    """

    camera: str = "zivid-two"
    scene: str = "bin"
    pose: PoseSpec = field(default_factory=PoseSpec)
    objects: str = "auto"
    meshes: str = "none"
    camera_choices: tuple[str, ...] = PRESET_NAMES
    scene_choices: tuple[str, ...] = ("tote", "tabletop", "shelf")

    def __post_init__(self) -> None:
        if self.camera != "random":
            object.__setattr__(self, "camera", get_preset(self.camera).name)
        choices = tuple(get_preset(c).name for c in self.camera_choices)
        if self.camera == "random" and self.pose.distance_m is not None:
            choices = tuple(c for c in choices if _fits(get_preset(c), self.pose))
            if not choices:
                raise StudioError("no camera preset works at this distance", field="--distance",
                                  actual=self.pose.distance_m)
        object.__setattr__(self, "camera_choices", choices)
        if self.scene != "random" and self.scene not in SCENE_TYPES:
            raise StudioError("unknown scene type", field="--scene",
                              expected=" | ".join(SCENE_TYPES + ("random",)), actual=self.scene)
        bad = [s for s in self.scene_choices if s not in SCENE_TYPES]
        if bad or not self.scene_choices:
            raise StudioError("unknown scene type", field="--scene", expected=" | ".join(SCENE_TYPES),
                              actual=bad or "nothing")
        if self.objects not in OBJECT_MIXES:
            raise StudioError("unknown object mix", field="--objects", expected=" | ".join(OBJECT_MIXES),
                              actual=self.objects)
        if self.meshes not in MESH_SOURCES:
            raise StudioError("unknown mesh source", field="--meshes", expected=" | ".join(MESH_SOURCES),
                              actual=self.meshes)

    @property
    def is_original(self) -> bool:
        """True for the original generator's settings (exact reproduction of old seeds)."""
        return (self.camera == "zivid-two" and self.scene == "bin" and self.pose.mode == "fixed"
                and self.objects in ("auto", "classic") and self.meshes == "none")


def _fits(preset: CameraPreset, pose: PoseSpec) -> bool:
    """True if ``preset``'s working range allows the requested distances."""
    try:
        distance_range(preset, pose)
    except StudioError:
        return False
    return True


#: Named slices: spec name -> (default object category, options).
SLICES: dict[str, SynthOptions] = {
    "closerange": SynthOptions(camera="realsense-d435", scene="random",
                               pose=PoseSpec("random", (0.5, 0.8), 30.0),
                               scene_choices=("tabletop", "tote")),
}


def parse_category(spec: str) -> tuple[str, str, SynthOptions | None]:
    """Category spec -> (label for scene.json, object category, slice options or None).

    ``simple`` | ``typical`` | ``complex``, or a slice name (``closerange``), optionally with
    ``:<category>`` for its object mix. StudioError naming ``category`` otherwise.
    """
    text = str(spec).strip().lower()
    name, _, sub = text.partition(":")
    if name in CATEGORIES and not sub:
        return name, name, None
    if name in SLICES and (not sub or sub in CATEGORIES):
        return (text, sub or "typical", SLICES[name])
    raise StudioError("unknown scene category", field="category",
                      expected=" | ".join(tuple(CATEGORIES) + tuple(SLICES)) + " (slice[:category])",
                      actual=spec)


@dataclass(frozen=True)
class Resolved:
    """The per-scene choices after drawing ``random`` ones: preset, scene type, object mix."""

    preset: CameraPreset
    scene_type: str
    extended: bool
    original: bool


def resolve(opts: SynthOptions, rng: np.random.Generator) -> Resolved:
    """Draw the random choices of ``opts`` from ``rng`` (the same draws for the same seed)."""
    camera = opts.camera
    if camera == "random":
        camera = opts.camera_choices[int(rng.integers(len(opts.camera_choices)))]
    scene = opts.scene
    if scene == "random":
        scene = opts.scene_choices[int(rng.integers(len(opts.scene_choices)))]
    extended = opts.objects == "extended" or (opts.objects == "auto" and scene != "bin")
    original = replace(opts, camera=camera, scene=scene).is_original
    return Resolved(get_preset(camera), scene, extended or opts.meshes != "none", original)
