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
from .catalogue import PAPER_CATEGORIES
from .generate import generate_scene

__all__ = ["SAMPLE_SIZE", "SAMPLES_PER_CATEGORY", "SAMPLE_SEED", "sample_names", "write_samples"]

#: Image size (W, H) of the sample scenes: about the Zivid Two aspect ratio, and 2 scenes per
#: category stay well under 5 MB (sensor noise makes the PNGs incompressible).
SAMPLE_SIZE = (512, 320)
SAMPLES_PER_CATEGORY = 2
SAMPLE_SEED = 0


def sample_names() -> list[tuple[str, str, int]]:
    """(folder name, category, seed) of every sample scene: the paper's categories."""
    return [(f"{c}_{i:04d}", c, SAMPLE_SEED + i)
            for c in PAPER_CATEGORIES for i in range(SAMPLES_PER_CATEGORY)]


def write_samples(out: str | os.PathLike[str] = "sample_scenes", *, progress: bool = False) -> list[Path]:
    """(Re)write the sample scenes into ``out`` (existing sample folders are replaced)."""
    root = Path(out)
    names = sample_names()
    iterator = names
    if progress:
        from tqdm import tqdm

        iterator = tqdm(names, desc="samples", unit="scene")
    paths, lines = [], []
    for name, category, seed in iterator:
        path = root / name
        if path.exists():
            shutil.rmtree(path)
        scene = generate_scene(category, seed, SAMPLE_SIZE)
        save_scene(scene, path)
        paths.append(path)
        objects = scene.meta["objects"]
        kinds = sorted({o["kind"] for o in objects})
        graspable = sum(o["graspable_px"] > 0 for o in objects)
        lines.append(f"| {name} | {category} | {seed} | {len(objects)} | {graspable} | {', '.join(kinds)} |")
    _write_readme(root, lines)
    return paths


def _write_readme(root: Path, lines: list[str]) -> None:
    """README.md of the sample folder: what the scenes are and how to regenerate them."""
    w, h = SAMPLE_SIZE
    text = (
        "# Sample scenes\n\n"
        f"Synthetic bin scenes made by `studio synth` ({w}x{h}, Zivid Two-like camera about "
        "1.2 m above a 600x400x200 mm bin), in the scene folder format (README: Scene "
        "folders), with "
        "`background_depth.png`, `instances.png` and ground-truth `quality_gt.png`. "
        "Licence: CC0-1.0.\n\n"
        "Regenerate them (deterministic) from the repository root with\n\n"
        "    python -m studio synth sample_scenes --samples\n\n"
        "| scene | category | seed | objects | graspable objects | kinds |\n"
        "|---|---|---:|---:|---:|---|\n" + "\n".join(lines) + "\n"
    )
    (root / "README.md").write_text(text)


if __name__ == "__main__":  # pragma: no cover - thin command-line wrapper
    target = sys.argv[1] if len(sys.argv) > 1 else "sample_scenes"
    for p in write_samples(target, progress=True):
        print(p)
