"""The ARC 2017 (MIT-Princeton) suction and parallel-jaw layouts -> scene folders.

Depth PNGs are uint16 in 0.1 mm (metres = value / 10000), intrinsics a 3x3 text matrix, poses a
4x4 camera-to-world text matrix (kept as ``T_base_camera``, world = base). Three layouts:

- the dataset: ``color-input/``, ``depth-input/``, ``camera-intrinsics/`` with one
  ``<sample>.png`` / ``<sample>.txt`` each, optional ``depth-background/``, ``camera-pose/``;
- the parallel-jaw demo: ``input-K.{color,depth}.png``, ``background-K.depth.png``,
  ``camera-K.intrinsics.txt``, ``camera-K.pose.txt``;
- the suction demo: ``P-image.{color,depth}.png``, ``P-background.depth.png``,
  ``P-camera-intrinsics.txt``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from ..errors import StudioError
from ..scene_io import Scene
from .common import (ConvertOptions, SceneSource, checked_pose, matrix_intrinsics,
                     read_matrix_text, select_frames)
from .files import first_existing, read_color_file, read_depth_file

__all__ = ["looks_like", "open_arc_source", "ARC_DEPTH_UNIT_M"]

ARC_DEPTH_UNIT_M = 1e-4


@dataclass(frozen=True)
class _Sample:
    """The files of one ARC sample (None = absent)."""

    name: str
    depth: Path
    color: Path | None
    intrinsics: Path | None
    background: Path | None
    pose: Path | None


def _root(src: Path) -> Path:
    """The folder holding depth-input/ (``src`` or its ``data/``), or ``src`` itself."""
    return src / "data" if (src / "data" / "depth-input").is_dir() else src


def looks_like(src: Path) -> bool:
    """Whether ``src`` is one of the ARC layouts."""
    root = _root(src)
    if (root / "depth-input").is_dir():
        return True
    return any(src.glob("*.depth.png")) and any(src.glob("*intrinsics*.txt"))


def _dataset_samples(root: Path) -> list[_Sample]:
    """Samples of the dataset layout, sorted by name."""
    out = []
    for depth in sorted((root / "depth-input").glob("*.png")):
        n = depth.stem
        out.append(_Sample(n, depth, first_existing(root / "color-input" / f"{n}.png"),
                           first_existing(root / "camera-intrinsics" / f"{n}.txt"),
                           first_existing(root / "depth-background" / f"{n}.png"),
                           first_existing(root / "camera-pose" / f"{n}.txt")))
    return out


def _demo_samples(root: Path) -> list[_Sample]:
    """Samples of the demo layouts (input-K.* / P-image.*), sorted by name."""
    out = []
    only_intr = sorted(root.glob("*intrinsics*.txt"))
    for depth in sorted(root.glob("*.depth.png")):
        n = depth.name[: -len(".depth.png")]
        if "background" in n or "heightmap" in n:
            continue
        if n.startswith("input-"):
            k = n[len("input-"):]
            bg, intr = root / f"background-{k}.depth.png", root / f"camera-{k}.intrinsics.txt"
            pose = root / f"camera-{k}.pose.txt"
        else:
            p = n[: -len("-image")] if n.endswith("-image") else n
            bg, intr = root / f"{p}-background.depth.png", root / f"{p}-camera-intrinsics.txt"
            pose = root / f"{p}-camera-pose.txt"
        intr_file = first_existing(intr) or (only_intr[0] if len(only_intr) == 1 else None)
        out.append(_Sample(n, depth, first_existing(root / f"{n}.color.png"), intr_file,
                           first_existing(bg), first_existing(pose)))
    return out


def _scene(s: _Sample, opts: ConvertOptions, notes: list[str]) -> Scene:
    """One ARC sample as a Scene."""
    unit = opts.depth_unit_m or ARC_DEPTH_UNIT_M
    depth = read_depth_file(s.depth, unit)
    shape = depth.shape
    if opts.intrinsics is not None:
        intr = opts.intrinsics
    elif s.intrinsics is None:
        raise StudioError("missing camera intrinsics for this sample (or give --intrinsics)",
                          file=s.depth)
    else:
        intr = matrix_intrinsics(read_matrix_text(s.intrinsics, (3, 3)), file=s.intrinsics)
    meta = {"camera": "ARC 2017 (RealSense SR300)", "license": "", "source": f"ARC {s.name}",
            "description": "ARC suction dataset sample"}
    if s.pose is not None:
        pose = checked_pose(None, s.pose, notes)
        if pose is not None:
            meta["T_base_camera"] = pose
    return Scene(
        depth_m=depth, intrinsics=intr, meta=meta,
        color=read_color_file(s.color, shape) if s.color else None,
        background_depth_m=read_depth_file(s.background, unit, shape, check=False)
        if s.background else None)


def open_arc_source(src: Path, opts: ConvertOptions) -> SceneSource:
    """Plan an ARC conversion: every sample (``--every`` / ``--max-frames`` apply)."""
    root = _root(src)
    samples = _dataset_samples(root) if (root / "depth-input").is_dir() else _demo_samples(src)
    if not samples:
        raise StudioError("no ARC samples found", file=src,
                          expected="depth-input/*.png or *.depth.png")
    keep = [samples[i] for i in select_frames(len(samples), opts)]
    notes: list[str] = []

    def scenes() -> Iterator[tuple[str, Scene]]:
        for s in keep:
            yield s.name, _scene(s, opts, notes)

    return SceneSource("arc", [s.name for s in keep], scenes, notes)
