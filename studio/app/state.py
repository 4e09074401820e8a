"""The dashboard's shared state, guarded by one lock (no viser here).

``server.gui`` is shared by every browser tab, so callbacks of two tabs can run at once on
viser's thread pool: every read-modify-write of :class:`AppState` happens under ``state.lock``
(re-entrant). The worker publishes results under the same lock; waiting for a result uses the
condition built on it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import StudioError
from ..footprints import Gripper
from ..params import VIEW_MAX_POINTS, WORKING_SIDE_PX
from ..pipeline import DetectParams
from ..workspace import Workspace
from .recompute import Outcome, Request

__all__ = ["COLOR_MODES", "MATCH_SCOPES", "SceneEntry", "AppConfig", "AppState", "scene_labels"]

#: Point cloud colourings, in the order of the dropdown.
COLOR_MODES = ("RGB", "Q", "O_Q", "best gripper")
#: Which grippers are matched: the whole library (with the edited one) or the edited one only.
MATCH_SCOPES = ("whole library", "edited gripper only")


@dataclass(frozen=True)
class SceneEntry:
    """One scene of the dashboard: dropdown label and folder."""

    label: str
    path: Path
    uploaded: bool = False


@dataclass(frozen=True)
class AppConfig:
    """How ``studio serve`` was started."""

    scene_paths: tuple[Path, ...]
    """Scene folders (already expanded from folders of scenes)."""
    footprints_dir: Path
    """Footprint library folder: loaded at start, the editor saves here."""
    upload_dir: Path
    """Where uploaded scenes are extracted."""
    max_side_px: int = WORKING_SIDE_PX
    """Working resolution of the dashboard (longer image side, pixels)."""
    max_points: int = VIEW_MAX_POINTS
    """Largest point cloud sent to the browser (points; every k-th measured pixel kept)."""
    quality: str = "auto"
    """Initial Q source."""
    adapt_norm: bool = False
    """Network Q normalised by each image's own statistics (``DetectParams.adapt_norm``)."""


def scene_labels(paths: list[Path]) -> list[str]:
    """Unique dropdown labels: folder names, with the parent folder added where names repeat."""
    names = [p.name for p in paths]
    out = [f"{p.parent.name}/{n}" if names.count(n) > 1 and p.parent.name else n
           for p, n in zip(paths, names)]
    seen: dict[str, int] = {}
    for i, lab in enumerate(out):
        k = seen.get(lab, 0)
        seen[lab] = k + 1
        if k:
            out[i] = f"{lab} ({k + 1})"
    return out


@dataclass
class AppState:
    """Everything the dashboard shows and edits. Mutate only while holding ``lock``."""

    scenes: list[SceneEntry]
    library: list[Gripper]
    """Working copies of the grippers (edits replace entries; saved only on request)."""
    params: DetectParams
    scene_index: int = 0
    edit_index: int = 0
    """Library index of the gripper shown in the editor."""
    match_scope: str = MATCH_SCOPES[0]
    debug_edge: bool = False
    color_mode: str = COLOR_MODES[0]
    show_normals: bool = False
    selected: int = 0
    """Rank (0-based) of the inspected grasp."""
    generation: int = 0
    published_generation: int = 0
    failed_generation: int = 0
    good: Outcome | None = None
    """The last successfully published result (kept when a later recompute fails)."""
    error: str | None = None
    """Message of the last failed edit or recompute (None after a success)."""
    warm: bool = False
    """True once the matching kernels have been compiled."""
    workspace_edits: dict[Path, Workspace] = field(default_factory=dict)
    """Workspaces edited or reloaded in the dashboard, by scene folder (they override the
    scene's file / estimate until the workspace mode changes)."""
    editing_box: bool = False
    """Transform controls on the workspace box."""
    show_ghosts: bool = False
    """Draw the candidates the collision check rejected (red ghosts)."""
    compare: tuple[str, Gripper] | None = None
    """The compare toggle: ("A", _) matches the edited gripper alone, ("B", g) gripper ``g``
    alone (another library gripper, or the edited one's file); None: the match scope."""
    lock: threading.RLock = field(default_factory=threading.RLock, repr=False)

    def __post_init__(self) -> None:
        self.changed = threading.Condition(self.lock)
        if not self.scenes:
            raise StudioError("no scenes to show", field="scenes")
        if not self.library:
            raise StudioError("no grippers in the footprint library", field="footprints")

    @property
    def scene(self) -> SceneEntry:
        """The scene shown now."""
        return self.scenes[self.scene_index]

    @property
    def edited(self) -> Gripper:
        """The gripper in the editor."""
        return self.library[self.edit_index]

    def gripper_names(self) -> list[str]:
        """Names of the library grippers, in order."""
        return [g.name for g in self.library]

    def matched_grippers(self) -> tuple[Gripper, ...]:
        """Grippers matched now: the library (with the edited copy) or the edited one only."""
        if self.compare is not None:
            side, other = self.compare
            return (self.edited,) if side == "A" else (other,)
        if self.match_scope == MATCH_SCOPES[1]:
            return (self.edited,)
        return tuple(self.library)

    def replace_edited(self, g: Gripper) -> None:
        """Put a validated gripper in the editor's library slot."""
        others = [x.name for i, x in enumerate(self.library) if i != self.edit_index]
        if g.name in others:
            raise StudioError("another gripper in the library has this name", field="name",
                              actual=g.name)
        self.library[self.edit_index] = g

    def add_scene(self, path: Path, uploaded: bool = False) -> int:
        """Append a scene (labels stay unique) and return its index."""
        flags = [s.uploaded for s in self.scenes] + [uploaded]
        paths = [s.path for s in self.scenes] + [Path(path)]
        self.scenes = [SceneEntry(lab, p, up)
                       for lab, p, up in zip(scene_labels(paths), paths, flags)]
        return len(self.scenes) - 1

    def next_request(self) -> Request:
        """Snapshot the state as a new, numbered recompute request."""
        self.generation += 1
        return Request(self.generation, self.scene.path, self.matched_grippers(), self.params,
                       self.debug_edge, time.perf_counter(), self.workspace_edit)

    @property
    def workspace_edit(self) -> Workspace | None:
        """The edited workspace of the scene shown now (None: the file / estimate / none)."""
        return self.workspace_edits.get(self.scene.path)

    def wait_generation(self, generation: int, timeout_s: float = 60.0) -> bool:
        """Block until ``generation`` was published or failed; False on timeout."""
        with self.changed:
            return self.changed.wait_for(
                lambda: max(self.published_generation, self.failed_generation) >= generation,
                timeout=timeout_s)
