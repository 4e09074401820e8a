"""Suction Studio: model-free grasping with multi-suction-cup grippers (Schillinger et al.).

Public API (imported lazily so that ``import studio`` stays light):

- :func:`load_scene`, :func:`save_scene`, :class:`Scene`, :class:`Intrinsics` (scene I/O)
- :func:`load_gripper`, :func:`load_library`, :class:`Gripper` (footprints)
- :func:`detect` (the whole pipeline: scene -> grasps), :class:`DetectParams`
- :class:`StudioError` (every user-facing error)
"""

from __future__ import annotations

import os
from importlib import import_module
from typing import Any

# OpenMP worker threads that spin while they wait take the CPU their siblings need on a busy or
# shared machine: there, the network's forward pass took 10x the time (README: Performance).
# Waiting passively costs microseconds per parallel region. Read when torch loads its OpenMP
# runtime, so it applies where studio is imported first; a setting of the user's wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"

_EXPORTS = {
    "StudioError": "studio.errors",
    "Scene": "studio.scene_io",
    "Intrinsics": "studio.scene_io",
    "load_scene": "studio.scene_io",
    "save_scene": "studio.scene_io",
    "Gripper": "studio.footprints",
    "Cup": "studio.footprints",
    "load_gripper": "studio.footprints",
    "load_library": "studio.footprints",
    "detect": "studio.pipeline",
    "DetectParams": "studio.pipeline",
    "Detection": "studio.pipeline",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str) -> Any:
    """Import public names on first use (PEP 562)."""
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'studio' has no attribute {name!r}")
