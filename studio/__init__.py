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
# So they wait passively, after a short spin (GOMP_SPINCOUNT, about 0.1 ms): with no spin at
# all, each of the network's layers paid a wake-up and a 640x480 detection took 150-155 ms on
# the quiet 2-core machine instead of 135-139 ms, at the same CPU time. Read when torch loads
# its OpenMP runtime, so they apply where studio is imported first; the user's settings win.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("GOMP_SPINCOUNT", "10000")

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
