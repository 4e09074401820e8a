"""Writing converted scenes: one scene -> OUT is the scene folder; several -> OUT/<name>/ each.

Every scene folder is written under a hidden temp name beside its target (``.<name>.tmp-*``)
and renamed when complete, so ``studio detect --watch OUT`` never sees half a scene.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import StudioError
from ..scene_io import Scene, save_scene, validate_scene
from .common import SceneSource

__all__ = ["write_source", "depth_scale_for"]


def depth_scale_for(depth_m: np.ndarray) -> float:
    """0.1 mm units when the deepest pixel fits uint16 (6.5 m), else 1 mm (65 m)."""
    return 1e-4 if float(np.max(depth_m, initial=0.0)) <= 65535 * 1e-4 else 1e-3


def _check_target(target: Path, overwrite: bool) -> None:
    """A target folder must not exist (or be empty) unless ``overwrite``."""
    if target.exists() and not target.is_dir():
        raise StudioError("output exists and is not a folder", file=target)
    if target.is_dir() and any(target.iterdir()) and not overwrite:
        raise StudioError("output folder exists and is not empty (use --overwrite)", file=target)


def _write_one(scene: Scene, target: Path, overwrite: bool) -> Path:
    """Save ``scene`` to a temp folder beside ``target``, then rename it into place."""
    validate_scene(scene)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    try:
        save_scene(scene, tmp, depth_scale_m=depth_scale_for(scene.depth_m))
        if target.exists():
            if not overwrite and any(target.iterdir()):
                raise StudioError("output folder exists and is not empty (use --overwrite)",
                                  file=target)
            shutil.rmtree(target)
        os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def _bar(total: int, enabled: bool, desc: str):
    """A tqdm progress bar on stderr (off when not a terminal or not ``enabled``)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="scene", file=sys.stderr,
                disable=not enabled or not sys.stderr.isatty() or total < 2)


def write_source(source: SceneSource, out: str | os.PathLike[str], *, folders: bool = False,
                 overwrite: bool = False, progress: bool = True) -> list[Path]:
    """Write every scene of ``source`` under ``out``; return the scene folders written."""
    root = Path(out)
    if not source.names:
        raise StudioError("nothing to convert: no frame is left after the topic, time range "
                          "and --every/--max-frames choices", file=None, field=source.kind)
    single = len(source.names) == 1 and not folders
    if single or not root.is_dir():
        _check_target(root, overwrite)
    written: list[Path] = []
    with _bar(len(source.names), progress, f"convert {source.kind}") as bar:
        for name, scene in source.scenes():
            target = root if single else root / name
            if not single:
                _check_target(target, overwrite)
            written.append(_write_one(scene, target, overwrite))
            bar.update(1)
    return written
