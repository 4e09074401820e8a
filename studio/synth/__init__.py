"""Synthetic RGB-D bin scenes with exact ground truth (the paper's data is proprietary).

Stages, in data-flow order (one module each):

- :mod:`.objects` / :mod:`.catalogue`: trimesh meshes of boxes, cylinders, blister packs, bags,
  transparent objects, the bin and its floor; the object mix of each category;
- :mod:`.shapes` / :mod:`.meshes`: revolved bottles, cups, bowls, cans, tools, bevelled books and
  boxes, soft bags; optionally the pybullet_data random_urdfs meshes;
- :mod:`.scenes`: scene types (the original bin, random totes, tabletops, shelves);
- :mod:`.layout`: heightmap drop of the objects into the bin (no floating, no interpenetration);
- :mod:`.presets` / :mod:`.camera` / :mod:`.viewpoint`: camera presets (Zivid, PhoXi,
  RealSense, Kinect v1, Azure Kinect) and their fixed or random poses;
- :mod:`.render`: exact ray casting with open3d (depth, instance ids, normals, projector shadows);
- :mod:`.shading` / :mod:`.textures`: colour image (textured Lambertian shading);
- :mod:`.sensor`: structured-light depth sensor model (holes, flying pixels, noise, spikes);
- :mod:`.artefacts` / :mod:`.sensors`: the artefacts of each sensor family, composed per preset;
- :mod:`.options` / :mod:`.parallel`: what to generate (preset, scene type, pose, slices such
  as ``closerange``) and writing many scenes with worker processes and resume
  (:func:`generate_dataset`);
- :mod:`.ground_truth`: pixel-wise suction grasp quality from the exact geometry;
- :mod:`.statistics`: sensor statistics of synthetic and real depth, side by side;
- :mod:`.generate`: :func:`generate_scene`;
- :mod:`.samples`: the bundled ``sample_scenes/``.

Names are imported lazily so that importing the package does not load open3d.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "generate_scene": "studio.synth.generate",
    "generate_dataset": "studio.synth.parallel",
    "synthesize": "studio.synth.generate",
    "exact_quality": "studio.synth.generate",
    "SynthResult": "studio.synth.generate",
    "CATEGORY_NAMES": "studio.synth.generate",
    "parse_size": "studio.synth.generate",
    "SensorModel": "studio.synth.sensor",
    "GraspQualityParams": "studio.synth.ground_truth",
    "grasp_quality": "studio.synth.ground_truth",
    "depth_statistics": "studio.synth.statistics",
    "scene_statistics": "studio.synth.statistics",
    "statistics_table": "studio.synth.statistics",
    "zivid_two_intrinsics": "studio.synth.camera",
    "write_samples": "studio.synth.samples",
    "CameraPreset": "studio.synth.presets",
    "PRESETS": "studio.synth.presets",
    "get_preset": "studio.synth.presets",
    "SynthOptions": "studio.synth.options",
    "SLICES": "studio.synth.options",
    "PoseSpec": "studio.synth.viewpoint",
    "write_dataset": "studio.synth.parallel",
    "SCENE_TYPES": "studio.synth.scenes",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import public names on first use (PEP 562)."""
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'studio.synth' has no attribute {name!r}")
