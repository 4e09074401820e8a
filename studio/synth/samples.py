"""The bundled ``sample_scenes/``: two small synthetic scenes per category.

Regenerate them (deterministically) from the repository root with either of::

    python -m studio synth sample_scenes --samples
    python -m studio.synth.samples [OUT]
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from ..scene_io import save_scene
from .generate import CATEGORY_NAMES, generate_scene

__all__ = ["SAMPLE_SIZE", "SAMPLES_PER_CATEGORY", "SAMPLE_SEED", "sample_names", "write_samples"]

#: Image size (W, H) of the sample scenes: Zivid Two's aspect ratio, small enough to ship.
SAMPLE_SIZE = (640, 400)
SAMPLES_PER_CATEGORY = 2
SAMPLE_SEED = 0


def sample_names() -> list[tuple[str, str, int]]:
    """(folder name, category, seed) of every sample scene."""
    return [(f"{c}_{i:04d}", c, SAMPLE_SEED + i) for c in CATEGORY_NAMES for i in range(SAMPLES_PER_CATEGORY)]


def write_samples(out: str | os.PathLike[str] = "sample_scenes", *, progress: bool = False) -> list[Path]:
    """(Re)write the sample scenes into ``out`` (existing sample folders are replaced)."""
    root = Path(out)
    names = sample_names()
    iterator = names
    if progress:
        from tqdm import tqdm

        iterator = tqdm(names, desc="samples", unit="scene")
    paths = []
    for name, category, seed in iterator:
        path = root / name
        if path.exists():
            shutil.rmtree(path)
        save_scene(generate_scene(category, seed, SAMPLE_SIZE), path)
        paths.append(path)
    return paths


if __name__ == "__main__":  # pragma: no cover - thin command-line wrapper
    target = sys.argv[1] if len(sys.argv) > 1 else "sample_scenes"
    for p in write_samples(target, progress=True):
        print(p)
