"""Optional mesh source: the 1,000 procedurally generated objects of ``pybullet_data/random_urdfs``.

Only available when the optional ``pybullet`` package is installed (``pip install
suction-studio[synth]``); nothing is downloaded at run time. The OBJ files are scaled by the
URDFs' 0.015 (objects of about 1-21 cm). Broken meshes (e.g. number 168, all NaN) are skipped
with a log line. Most meshes are unions of overlapping closed parts: fine for ray casting, so
the centre of mass is taken from the convex hull instead of the (unreliable) volume.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import numpy as np
import trimesh

from ..errors import StudioError
from .objects import Material, ObjectSpec, Part

__all__ = ["MESH_SOURCES", "pybullet_mesh_dir", "mesh_paths", "load_mesh", "random_mesh_object"]

log = logging.getLogger(__name__)
#: Values of ``--meshes``.
MESH_SOURCES = ("none", "pybullet")
#: Scale of the random_urdfs OBJ files in their URDFs.
URDF_SCALE = 0.015


def pybullet_mesh_dir() -> Path:
    """``pybullet_data/random_urdfs``; StudioError naming --meshes if pybullet is missing."""
    try:
        import pybullet_data
    except ImportError as exc:
        raise StudioError("the pybullet mesh source needs the optional pybullet package "
                          "(pip install 'suction-studio[synth]')", field="--meshes",
                          actual="pybullet") from exc
    return Path(pybullet_data.getDataPath()) / "random_urdfs"


@functools.lru_cache(maxsize=1)
def mesh_paths() -> tuple[Path, ...]:
    """OBJ files of the random_urdfs objects, sorted by number (collision ``_coll`` files excluded)."""
    root = pybullet_mesh_dir()
    paths = [p for p in root.glob("*/*.obj") if "_coll" not in p.stem]
    return tuple(sorted(paths, key=lambda p: p.parent.name))


@functools.lru_cache(maxsize=64)
def load_mesh(path: str) -> trimesh.Trimesh | None:
    """The mesh at ``path`` in metres (URDF scale), or None (logged) if it is broken."""
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is skipped, with its reason
        log.warning("skipping mesh %s: cannot read it (%s)", path, exc)
        return None
    v = np.asarray(mesh.vertices, float)
    if len(v) < 4 or len(mesh.faces) < 4 or not np.isfinite(v).all():
        log.warning("skipping mesh %s: %s", path,
                    "non-finite vertices" if len(v) and not np.isfinite(v).all() else "empty")
        return None
    mesh = trimesh.Trimesh(v * URDF_SCALE, np.asarray(mesh.faces), process=True)
    if mesh.extents.min() < 1e-3:
        log.warning("skipping mesh %s: flatter than 1 mm", path)
        return None
    return mesh


def random_mesh_object(rng: np.random.Generator, dark: bool = False, tries: int = 5) -> ObjectSpec | None:
    """A random random_urdfs object with a random material, COM at the origin (None if all tries
    hit broken meshes)."""
    paths = mesh_paths()
    for _ in range(tries):
        path = paths[int(rng.integers(len(paths)))]
        mesh = load_mesh(str(path))
        if mesh is None:
            continue
        mesh = mesh.copy()
        mesh.apply_translation(-mesh.convex_hull.center_mass)
        import colorsys

        rgb = (rng.uniform(0.02, 0.06),) * 3 if dark else colorsys.hsv_to_rgb(
            rng.uniform(0, 1), rng.uniform(0.3, 0.9), rng.uniform(0.35, 0.9))
        mat = Material(tuple(float(c) for c in rgb), "mottled", int(rng.integers(2**31 - 1)),
                       gloss=float(rng.uniform(0.0, 0.6)))
        dims = {k: float(v) * 1000 for k, v in zip(("length", "width", "height"), mesh.extents)}
        return ObjectSpec(kind="mesh", parts=[Part(mesh, mat, uv_mode="box")], dims_mm=dims,
                          info={"kind_name": "pybullet_mesh", "mesh": path.parent.name})
    return None
