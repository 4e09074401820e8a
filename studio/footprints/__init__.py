"""Footprints: the gripper model (cups, activation groups, symmetry), its YAML file, validation,
footprint PNG import, and rasterisation at a given image scale (paper Sec. V-A, Fig. 5).

Tool frame: x along the gripper, y = z x x, z the approach direction (into the surface); cup
centres are in millimetres in that frame. In the image, a footprint at yaw theta maps tool
(x, y) mm to pixel offsets (du, dv) = px_per_mm * R(theta) (x, y) (u right, v down).

Modules: :mod:`.model` (the dataclasses), :mod:`.parse` (mapping validation, PNG import),
:mod:`.io` (YAML loader, library scan, writer), :mod:`.raster` (rasterisation, preview). Every
public name is importable from ``studio.footprints`` itself. (The shipped gripper library is
the data folder ``footprints/`` of the checkout, ``studio/data/footprints`` in a wheel:
:mod:`studio.resources`.)
"""

from __future__ import annotations

from .io import (default_library_dir, dump_gripper_yaml, gripper_to_dict, load_gripper,
                 load_library, save_gripper, scan_library)
from .model import (CUP_SHAPES, DEFAULT_FRICTION, DEFAULT_LIP_FRACTION, DEFAULT_SAFETY_FACTOR,
                    DEFAULT_VACUUM_KPA, MAX_CUPS, MAX_FILE_BYTES, MAX_KERNEL_PX, MAX_REACH_MM,
                    MIN_CUP_MM, MIN_MM_PER_PX, NAME_RE, UNITS_TO_MM, Body, Cup, Footprint,
                    Gripper, cups_overlap, sanitize_name)
from .parse import gripper_from_image, parse_gripper
from .raster import (PlacedCup, RasterCup, cup_offset_px, footprint_kernel, footprint_preview,
                     place_cups, rasterise_cup)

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
    "cups_overlap",
    "CUP_SHAPES",
    "NAME_RE",
    "MAX_CUPS",
    "MAX_FILE_BYTES",
    "MAX_KERNEL_PX",
    "MAX_REACH_MM",
    "MIN_CUP_MM",
    "MIN_MM_PER_PX",
    "DEFAULT_VACUUM_KPA",
    "DEFAULT_FRICTION",
    "DEFAULT_SAFETY_FACTOR",
    "DEFAULT_LIP_FRACTION",
]
