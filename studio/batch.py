"""Many scenes in one process: name expansion, per-scene outputs and the run summary.

``studio detect A B C --out DIR`` (or a folder of scenes, or a quoted glob) detects every scene
in one process, so that imports and kernels are paid once. Each scene's grasp list goes to
``DIR/<name>.json``; ``DIR/summary.json`` lists every scene with its grasp count, stage times
(ms) or error. A scene that fails is reported and the run goes on.
"""

from __future__ import annotations

import dataclasses
import glob
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from .errors import StudioError
from .fileio import atomic_write_text
from .scene_io import find_scenes

__all__ = ["expand_scenes", "has_glob", "output_names", "SceneOutcome", "Summary", "run_scenes"]

SUMMARY_NAME = "summary.json"


def has_glob(text: str) -> bool:
    """Whether ``text`` contains glob wildcards (* ? [)."""
    return any(ch in text for ch in "*?[")


def expand_scenes(args: Iterable[str]) -> list[Path]:
    """Scene folders named by ``args``: scene folders, folders of scenes or globs (in order).

    A path that is neither stays in the list, so that its scene fails and is reported.
    """
    found: list[Path] = []
    for a in args:
        if has_glob(a) and not Path(a).exists():
            hits = sorted(Path(p) for p in glob.glob(a) if Path(p).is_dir())
            if not hits:
                raise StudioError("no folders match the pattern", field="scene", actual=a)
            for p in hits:
                found.extend(find_scenes(p))
            continue
        p = Path(a)
        scenes = find_scenes(p) if p.is_dir() else []
        found.extend(scenes or [p])  # a missing or empty folder fails as a scene, reported
    unique: dict[Path, None] = {}
    for p in found:
        unique.setdefault(p.resolve(), None)
    return list(unique)


def output_names(scenes: list[Path]) -> dict[Path, str]:
    """A distinct file stem per scene: its folder name, with parent names added on clashes."""
    names: dict[Path, str] = {}
    depth = {p: 1 for p in scenes}
    while True:
        stems = {p: "__".join(p.parts[-depth[p]:]) for p in scenes}
        seen: dict[str, list[Path]] = {}
        for p, s in stems.items():
            seen.setdefault(s, []).append(p)
        clashes = [ps for ps in seen.values() if len(ps) > 1]
        if not clashes:
            names = stems
            break
        grew = False
        for ps in clashes:
            for p in ps:
                if depth[p] < len(p.parts) - 1:
                    depth[p] += 1
                    grew = True
        if not grew:  # cannot happen for distinct resolved paths; keep names unique anyway
            names = {p: f"{s}-{i}" for i, (p, s) in enumerate(stems.items())}
            break
    return {p: s.replace(os.sep, "_") for p, s in names.items()}


@dataclass
class SceneOutcome:
    """One scene's result in the summary: grasps and stage times (ms), or the error."""

    scene: str
    output: str | None
    grasps: int | None = None
    times_ms: dict[str, float] = field(default_factory=dict)
    backend: str | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        """True when the scene was detected and written."""
        return self.error is None


@dataclass
class Summary:
    """Every scene's outcome, written as ``summary.json`` beside the per-scene files."""

    path: Path
    scenes: list[SceneOutcome] = field(default_factory=list)
    started: float = field(default_factory=time.time)

    @property
    def failed(self) -> int:
        """Number of scenes that failed."""
        return sum(not s.ok for s in self.scenes)

    def to_json(self) -> dict[str, Any]:
        """The summary object: totals plus one entry per scene."""
        ok = [s for s in self.scenes if s.ok]
        totals = [s.times_ms.get("total", 0.0) for s in ok]
        return {
            "format": "studio-detect-summary", "version": 1,
            "scenes": [s.__dict__ | {"ok": s.ok} for s in self.scenes],
            "count": len(self.scenes), "failed": self.failed,
            "grasps": sum(s.grasps or 0 for s in ok),
            "mean_total_ms": sum(totals) / len(totals) if totals else None,
            "wall_s": time.time() - self.started,
        }

    def write(self) -> None:
        """Write ``summary.json`` atomically."""
        atomic_write_text(self.path, json.dumps(self.to_json(), indent=2) + "\n")

    def record(self, outcome: SceneOutcome) -> None:
        """Add a scene's outcome, replacing an earlier one of the same scene (a retry)."""
        self.scenes = [s for s in self.scenes if s.scene != outcome.scene] + [outcome]

    @classmethod
    def resume(cls, path: Path) -> "Summary":
        """The summary at ``path`` to continue (a restarted watcher), else a new one.

        A file that is not a readable studio summary is replaced (its scenes are not lost:
        each scene's own JSON stays beside it).
        """
        summary = cls(path)
        try:
            data = json.loads(path.read_text())
            if data.get("format") == "studio-detect-summary":
                names = {f.name for f in dataclasses.fields(SceneOutcome)}
                summary.scenes = [SceneOutcome(**{k: v for k, v in e.items() if k in names})
                                  for e in data.get("scenes", [])]
        except (OSError, ValueError, TypeError, AttributeError):
            summary.scenes = []
        return summary


def run_scenes(scenes: list[Path], out_dir: Path, detect_one: Callable[[Path, Path], Any],
               summary: Summary | None = None, progress: bool = True,
               report: Callable[[str], None] | None = None) -> Summary:
    """Detect each scene with ``detect_one(scene, out_json) -> Detection``; errors go on.

    Writes ``out_dir/<name>.json`` per scene and rewrites the summary after each scene.
    """
    from tqdm import tqdm

    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summary or Summary(out_dir / SUMMARY_NAME)
    names = output_names(scenes)
    # disable=None: tqdm shows the bar only on a terminal
    bar = tqdm(scenes, unit="scene", disable=None if progress else True, dynamic_ncols=True)
    say = report or (lambda msg: tqdm.write(msg, file=sys.stderr))
    for scene in bar:
        bar.set_postfix_str(scene.name)
        summary.scenes.append(detect_scene(scene, out_dir / f"{names[scene]}.json", detect_one,
                                           say))
        summary.write()
    bar.close()
    return summary


def detect_scene(scene: Path, out_json: Path, detect_one: Callable[[Path, Path], Any],
                 say: Callable[[str], None]) -> SceneOutcome:
    """One scene: detect and write, or report the error (never raises but on Ctrl-C)."""
    try:
        det = detect_one(scene, out_json)
    except StudioError as exc:
        say(f"{scene}: error: {exc}")
        return SceneOutcome(str(scene), None, error=str(exc))
    except (MemoryError, Exception) as exc:  # a bad scene must not stop the run
        msg = f"internal error ({type(exc).__name__}: {exc})"
        say(f"{scene}: {msg}")
        return SceneOutcome(str(scene), None, error=msg)
    return SceneOutcome(str(scene), str(out_json), len(det.grasps),
                        {k: round(float(v), 2) for k, v in det.timings_ms.items()},
                        det.match.backend)
