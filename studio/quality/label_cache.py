"""On-disk cache of labelled training samples (``studio train --label-cache DIR``).

Labelling a scene (pre-processing, geometry, labels, the workspace estimate, the network input
and the resampling to the training scale) costs about as much as an epoch of training on the
same scenes, and it comes out the same every time for the same inputs. So a run with a cache
folder stores each finished :class:`~studio.quality.dataset.Sample` as ``<key>.npz`` and the
next run with the same scenes and settings reads it back instead.

The key is a SHA-256 over everything the sample depends on: each file of the scene folder
(name, size, modification time), the labelling settings (label parameters, resampling size,
scale, minimum size, loss region) and the source text of the modules that compute a sample, so
a changed scene, setting or labelling code gives a new key and is labelled afresh. An entry
that cannot be read (truncated, foreign) counts as missing and is written again. Entries are
never deleted: remove the folder to reclaim the space (1,260 scenes of 640x480 at the
``cameras`` preset took 2.2 GB, 1.7 MB each).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import atomic_write_bytes
from .sample import Sample

__all__ = ["CODE_SOURCES", "code_fingerprint", "sample_key", "load_cached", "store"]

_PKG = Path(__file__).resolve().parents[1]

#: Sources (relative to the ``studio`` package) whose code decides what a sample holds.
CODE_SOURCES = ("quality/labels.py", "quality/inputs.py", "quality/dataset.py",
                "quality/sample.py", "quality/analytic.py", "preprocessing.py", "geometry.py",
                "sensor_noise.py", "scene_io.py", "workspace", "params")


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 (hex) of the source text of :data:`CODE_SOURCES` (folders: every ``*.py``)."""
    h = hashlib.sha256()
    for rel in CODE_SOURCES:
        p = _PKG / rel
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            h.update(str(f.relative_to(_PKG)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _plain(value: Any) -> Any:
    """A JSON-ready form of a labelling setting (dataclasses as dicts, tuples as lists)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def sample_key(scene_dir: str | Path, settings: dict[str, Any]) -> str:
    """Cache key (hex) of a scene folder's sample under ``settings`` (labelling arguments)."""
    d = Path(scene_dir)
    files = sorted((f.name, f.stat().st_size, f.stat().st_mtime_ns)
                   for f in d.iterdir() if f.is_file())
    blob = json.dumps({"files": files, "settings": _plain(settings), "code": code_fingerprint()},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def load_cached(cache_dir: str | Path, key: str) -> Sample | None:
    """The cached sample of ``key``, or None when it is missing or cannot be read."""
    path = Path(cache_dir) / f"{key}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            loss = z["loss_mask"] if bool(z["has_loss_mask"]) else None
            return Sample(str(z["name"]), z["image"], z["label"], z["mask"],
                          float(z["px_per_mm"]), bool(z["has_color"]), loss)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError):
        return None


def store(cache_dir: str | Path, key: str, sample: Sample) -> Path:
    """Write ``sample`` as the entry of ``key`` (atomically: a reader never sees half a file)."""
    buf = io.BytesIO()
    loss = sample.loss_mask
    np.savez_compressed(buf, name=np.array(sample.name), image=sample.image, label=sample.label,
                        mask=sample.mask, px_per_mm=np.array(sample.px_per_mm),
                        has_color=np.array(sample.has_color),
                        has_loss_mask=np.array(loss is not None),
                        loss_mask=loss if loss is not None else np.zeros((0, 0), bool))
    return atomic_write_bytes(Path(cache_dir) / f"{key}.npz", buf.getvalue())
