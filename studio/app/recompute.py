"""What the dashboard's worker runs: a snapshot of the app state in, matches and grasps out.

A :class:`Request` is an immutable snapshot (scene, grippers, parameters) taken under the state
lock when something changes. :class:`Recomputer` keeps the scene-dependent stages (pre-processing,
geometry, Q) of the last few scenes, so a footprint or parameter edit re-runs only matching and
poses, and its :class:`IncrementalMatcher` re-matches only the grippers that changed. No viser.
"""

from __future__ import annotations

import json
import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..footprints import Cup, Gripper
from ..matching import MatchParams, match_footprints
from ..pipeline import Detection, DetectParams, Prepared, prepare
from ..poses import Grasp
from ..scene_io import load_scene
from ..workspace import Workspace, find_workspace_file, workspace_to_dict
from .incremental import IncrementalMatcher

__all__ = ["Request", "Outcome", "Recomputer", "edge_wrap_changes", "warm_up_steps"]


@dataclass(frozen=True)
class Request:
    """Everything one recompute needs, frozen at the moment of the edit."""

    generation: int
    """Increases with every state change; results are published in this order."""
    scene_path: Path
    grippers: tuple[Gripper, ...]
    params: DetectParams
    debug_edge: bool
    """Also match without the F_Std penalty (edge-wrapping debug mode)."""
    submitted_s: float
    """time.perf_counter() when the change was made."""
    workspace: Workspace | None = None
    """A workspace edited in the dashboard (overrides the file / estimate); None = resolve."""


@dataclass
class Outcome:
    """A finished recompute: the detection (and the no-penalty one in debug mode)."""

    request: Request
    prepared: Prepared
    detection: Detection
    no_penalty: Detection | None

    @property
    def grasps(self) -> list[Grasp]:
        """The grasps, best first."""
        return self.detection.grasps

    @property
    def grippers_by_name(self) -> dict[str, Gripper]:
        """The matched grippers by name."""
        return {g.name: g for g in self.request.grippers}


class Recomputer:
    """Runs requests; keeps the prepared stages of the ``cache_size`` most recent scenes."""

    def __init__(self, cache_size: int = 4) -> None:
        self._cache: OrderedDict[tuple, Prepared] = OrderedDict()
        self._cache_size = cache_size
        self.matcher = IncrementalMatcher()
        """Re-matches only the grippers that changed since the last request."""
        self._matcher_no_penalty = IncrementalMatcher()

    @staticmethod
    def _key(scene_path: Path, p: DetectParams, workspace: Workspace | None = None) -> tuple:
        """Cache key: everything :func:`prepare` depends on (an edited workspace by content)."""
        ws = _file_stamp(scene_path, p) if workspace is None else \
            json.dumps(workspace_to_dict(workspace))
        return (str(Path(scene_path).resolve()), p.quality, p.checkpoint, p.max_side_px,
                p.preprocess, p.geometry, p.workspace, p.workspace_file, p.region, ws)

    cache_key = _key
    """The cache key of a preparation (public: other caches of prepared scenes use it)."""

    def prepared(self, scene_path: Path, params: DetectParams,
                 workspace: Workspace | None = None) -> Prepared:
        """Load and prepare a scene (with an edited workspace), or return the cached one."""
        key = self._key(scene_path, params, workspace)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        prep = prepare(load_scene(scene_path), params, workspace=workspace)
        self._cache[key] = prep
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return prep

    def run(self, req: Request) -> Outcome:
        """Prepare (cached), match and pose; in debug mode also without the F_Std penalty."""
        prep = self.prepared(req.scene_path, req.params, req.workspace)
        det = self.matcher.match_and_pose(prep, req.grippers, req.params)
        no_pen = None
        if req.debug_edge and req.params.edge_sigma > 0:
            no_pen = self._matcher_no_penalty.match_and_pose(
                prep, req.grippers, req.params.replace(edge_sigma=0.0))
        return Outcome(req, prep, det, no_pen)


def _file_stamp(scene_path: Path, p: DetectParams) -> tuple | None:
    """(path, mtime, size) of the workspace.json a preparation would read: a changed file
    misses the cache."""
    if p.workspace == "off":
        return None
    f = Path(p.workspace_file) if p.workspace_file else find_workspace_file(scene_path)
    if f is None:
        return None
    try:
        st = f.stat()
    except OSError:
        return (str(f),)
    return (str(f), st.st_mtime_ns, st.st_size)


def _same_grasp(a: Grasp, b: Grasp, yaw_tol_deg: float, px_tol: float) -> bool:
    """Same footprint, yaw within tolerance (mod 180 deg symmetry ignored) and nearby pixel."""
    if (a.gripper, a.activation_group) != (b.gripper, b.activation_group):
        return False
    dyaw = abs((a.yaw_deg - b.yaw_deg + 180.0) % 360.0 - 180.0)
    return dyaw <= yaw_tol_deg and math.dist(a.pixel, b.pixel) <= px_tol


def edge_wrap_changes(det: Detection, no_penalty: Detection) -> list[tuple[Grasp, Grasp | None]]:
    """Grasps that would win without the F_Std penalty but differ from the chosen ones.

    Grasps are paired by graspable area (cluster, which depends on Q only). Returns
    (no-penalty grasp, chosen grasp of the same area or None), best no-penalty score first.
    """
    chosen = {g.cluster: g for g in det.grasps}
    tol = max(det.match.params.rotation_step_deg, 1.0)
    px = max(3.0, 5.0 * det.match.params.px_per_mm)
    out = []
    for g in no_penalty.grasps:
        c = chosen.get(g.cluster)
        if c is None or not _same_grasp(g, c, tol, px):
            out.append((g, c))
    return out


def _warm_gripper(n_cups: int) -> Gripper:
    """A throw-away gripper with ``n_cups`` small cups in a row (compiles that kernel arity)."""
    cups = tuple(Cup(f"c{i}", 12.0 * i, 0.0, "circle", radius_mm=4.0) for i in range(n_cups))
    return Gripper(f"warm-{n_cups}", cups, (("all", tuple(c.id for c in cups)),), 360.0)


def warm_up_steps(grippers: list[Gripper] | tuple[Gripper, ...],
                  extra_arities: range = range(1, 7)) -> Iterator[Callable[[], None]]:
    """Steps that compile the fused matching kernels, most urgent first.

    The kernel is compiled per number of cups in a footprint and per scoring mode; two small
    image sizes make the compiled code shape-generic. First the library's cup counts in the
    default (mean) mode, then per-cup mode, then other cup counts an edit may create.
    """
    lib = sorted({len(f.cups) for g in grippers for f in g.footprints()})
    rest = [k for k in extra_arities if k not in lib]
    order = [(k, False) for k in lib] + [(k, True) for k in lib] + \
            [(k, pc) for k in rest for pc in (False, True)]
    rng = np.random.default_rng(0)
    for n_cups, per_cup in order:
        def step(n_cups: int = n_cups, per_cup: bool = per_cup) -> None:
            fp = _warm_gripper(n_cups).footprints()
            for h, w in ((40, 48), (44, 56)):
                q = rng.random((h, w), dtype=np.float32)
                n = np.zeros((h, w, 3), np.float32)
                n[..., 2] = -1.0
                match_footprints(q, n, fp, MatchParams(px_per_mm=0.5, rotation_step_deg=90.0,
                                                       per_cup=per_cup))
        yield step
