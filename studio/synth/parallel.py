"""Writing many scenes: a process pool, a progress bar, atomic scene folders and resume.

Scene ``i`` of a run is ``OUT/<label>_<i:04d>`` with seed ``seed + i``. Each folder is written
to a temporary sibling (``.tmp-<name>-<pid>``) and renamed into place, so a folder that exists
is complete; ``resume`` skips those. A scene that fails is reported with its seed and does not
stop the others.
"""

from __future__ import annotations

import logging
import os
import shutil
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StudioError
from ..scene_io import save_scene
from .camera import ZIVID_TWO_SIZE
from .generate import generate_scene
from .options import SynthOptions, parse_category

__all__ = ["DatasetReport", "scene_name", "check_workers", "write_dataset", "generate_dataset",
           "is_complete"]

log = logging.getLogger(__name__)


@dataclass
class DatasetReport:
    """What a run wrote, skipped (complete on disk) and which scenes failed (name, seed, error)."""

    written: list[Path] = field(default_factory=list)
    skipped: list[Path] = field(default_factory=list)
    failed: list[tuple[str, int, str]] = field(default_factory=list)

    @property
    def paths(self) -> list[Path]:
        """Every complete scene folder of the run, sorted."""
        return sorted(self.written + self.skipped)


def scene_name(label: str, index: int) -> str:
    """Folder name of scene ``index`` of category spec ``label`` (':' becomes '-')."""
    return f"{label.replace(':', '-')}_{index:04d}"


def check_workers(workers: Any) -> int:
    """``workers`` as a positive int (None: all cores); StudioError naming --workers otherwise."""
    if workers is None:
        return max(os.cpu_count() or 1, 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise StudioError("must be a positive number of processes", field="--workers", actual=workers)
    return workers


def is_complete(path: Path) -> bool:
    """True if ``path`` is a finished scene folder (scene.json and depth.png present)."""
    return (path / "scene.json").is_file() and (path / "depth.png").is_file()


def _write_one(job: tuple[str, str, int, tuple[int, int], Any]) -> tuple[str, int, str | None]:
    """Generate one scene and move it atomically into place; (name, seed, error or None)."""
    root, name, seed, size, (label, options) = job
    target = Path(root) / name
    tmp = Path(root) / f".tmp-{name}-{os.getpid()}"
    try:
        scene = generate_scene(label, seed, size, options=options)
        if tmp.exists():
            shutil.rmtree(tmp)
        save_scene(scene, tmp)
        if target.exists():
            shutil.rmtree(target)
        os.replace(tmp, target)
        return name, seed, None
    except Exception as exc:  # noqa: BLE001 - reported per scene, the run goes on
        shutil.rmtree(tmp, ignore_errors=True)
        return name, seed, f"{type(exc).__name__}: {exc}"


def _init_worker() -> None:
    """One thread per worker process for OpenCV (the pool is the parallelism)."""
    import cv2

    cv2.setNumThreads(1)


def write_dataset(out: str | os.PathLike[str], label: str, count: int, seed: int,
                  size: tuple[int, int], *, options: Any = None, overwrite: bool = False,
                  resume: bool = False, workers: int | None = 1, progress: bool = False) -> DatasetReport:
    """Write ``count`` scenes of category spec ``label`` into ``out`` with ``workers`` processes."""
    workers = check_workers(workers)
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise StudioError("output exists and is not a folder", file=root)
    root.mkdir(parents=True, exist_ok=True)
    report = DatasetReport()
    jobs = []
    for i in range(count):
        name = scene_name(label, i)
        path = root / name
        for stale in root.glob(f".tmp-{name}-*"):  # left by an interrupted run
            shutil.rmtree(stale, ignore_errors=True)
        if path.exists() and resume and is_complete(path):
            report.skipped.append(path)
            continue
        if path.exists() and not (overwrite or resume):
            raise StudioError("scene folder exists (use overwrite / --overwrite to replace it, or "
                              "--resume to keep it)", file=path)
        jobs.append((str(root), name, seed + i, size, (label, options)))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f"synth {label}", unit="scene")
    results = []
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            results.append(_write_one(job))
            if bar is not None:
                bar.update(1)
    else:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(_write_one, job): job for job in jobs}
            for fut in as_completed(futures):
                try:
                    results.append(fut.result())
                except Exception as exc:  # noqa: BLE001 - e.g. a worker killed by the OS
                    _, name, s, _, _ = futures[fut]
                    results.append((name, s, f"worker process failed: {type(exc).__name__}: {exc}"))
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    for name, s, err in results:
        if err is None:
            report.written.append(root / name)
        else:
            log.error("scene %s (seed %d) failed: %s", name, s, err)
            report.failed.append((name, s, err))
    return report


def generate_dataset(out: str | os.PathLike[str], category: str, count: int, seed: int = 0,
                     size: tuple[int, int] = ZIVID_TWO_SIZE, *, overwrite: bool = False,
                     progress: bool = False, options: SynthOptions | None = None,
                     workers: int | None = 1, resume: bool = False) -> list[Path]:
    """Write ``count`` scenes as ``out/<category>_0000`` ... (seeds seed, seed+1, ...).

    ``workers`` processes share the work (None: all cores); ``resume`` keeps complete scene
    folders. Failed scenes are logged with their seed; after all others are written, a
    StudioError lists them.
    """
    label = parse_category(category)[0]
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise StudioError("count must be a positive integer", field="count", actual=count)
    report = write_dataset(out, label, int(count), seed, size, options=options, overwrite=overwrite,
                           resume=resume, workers=workers, progress=progress)
    if report.failed:
        listed = "; ".join(f"{n} (seed {s}): {e}" for n, s, e in report.failed[:5])
        raise StudioError(f"{len(report.failed)} scene(s) failed, the others were written: {listed}",
                          file=out)
    return report.paths
