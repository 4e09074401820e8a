"""The 'Coverage' tab: objects reached per gripper and activation group over the loaded scenes.

After every published result the tab submits a coverage job to its own latest-wins worker; the
job waits :data:`DEBOUNCE_S` after that result (a drag fires every ~50 ms), then computes
:func:`studio.coverage.gripper_coverage` for every (scene, gripper) not in its cache (keyed by the
gripper's YAML content, so an undo finds the old figures), and stops between two matchings as
soon as a newer edit is made (the dashboard's own rematch gets the CPU; the latest edit wins).
An edited gripper that differs from its file gets a second row
set, ``<name> (file)``: the file and the edit side by side. Results: a Markdown table (its
*Lifts %* column judged by the scenes' true masses, else by the Grasps tab's *Payload to hold*,
and a note below it saying which), a Plotly bar chart (:func:`studio.coverage.coverage_plotly`, Lifts %
as dark bars inside the Objects % bars), CSV and Markdown downloads.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from ..errors import StudioError
from ..scene_io import find_scenes
from ..coverage import (ALL_GROUPS, CoverageRow, GroupStats, SceneObjects, coverage_plotly,
                        coverage_rows, gripper_coverage, lifts_note, rows_to_csv,
                        rows_to_markdown, scene_objects)
from ..footprints import Gripper, gripper_to_dict, load_gripper
from ..pipeline import DetectParams
from ..workspace import Workspace
from .recompute import Outcome, Recomputer
from .worker import LatestWorker

if TYPE_CHECKING:  # pragma: no cover
    from .host import PanelHost

__all__ = ["CoveragePanel", "CoverageJob", "chart_aspect", "file_label"]

log = logging.getLogger(__name__)
#: Seconds a coverage job waits for a newer edit before it starts computing.
DEBOUNCE_S = 0.25


def chart_aspect(n_rows: int) -> float:
    """Width / height of the chart in the control panel: 22 px a row plus axis and legend."""
    return 320.0 / (90.0 + 22.0 * n_rows)


def file_label(name: str) -> str:
    """Row name of a gripper's saved file next to its edit."""
    return f"{name} (file)"


@dataclass(frozen=True)
class CoverageJob:
    """One coverage refresh: the scenes, the (row name, gripper) pairs and the parameters."""

    generation: int
    scenes: tuple[tuple[Path, Workspace | None], ...]
    grippers: tuple[tuple[str, Gripper], ...]
    params: DetectParams
    submitted_s: float
    """time.perf_counter() of the edit that led to this job."""
    queued_s: float
    """time.perf_counter() when the job was queued (after that edit's result)."""


def _gripper_key(g: Gripper) -> str:
    """A gripper by content (an undo back to a saved layout hits the cache)."""
    return json.dumps(gripper_to_dict(g), sort_keys=True, default=str)


class CoverageCache:
    """Prepared scenes, their objects and per-(scene, gripper) stats of one parameter set."""

    def __init__(self) -> None:
        self._prep = Recomputer(cache_size=256)
        self._objects: dict[tuple, SceneObjects] = {}
        self._stats: dict[tuple, dict[str, GroupStats]] = {}
        self._params: DetectParams | None = None

    def stats(self, path: Path, ws: Workspace | None, g: Gripper, params: DetectParams,
              stop: Callable[[], bool] | None = None) -> dict[str, GroupStats] | None:
        """Coverage stats of gripper ``g`` on one scene (cached); None if ``stop()`` ended it."""
        if params != self._params:
            self._objects.clear()
            self._stats.clear()
            self._params = params
        skey = Recomputer.cache_key(path, params, ws)
        key = (skey, _gripper_key(g))
        hit = self._stats.get(key)
        if hit is None:
            prep = self._prep.prepared(path, params, ws)
            objs = self._objects.get(skey)
            if objs is None:
                objs = self._objects[skey] = scene_objects(prep, params)
            hit = gripper_coverage(prep, g, params, objs, stop)
            if hit is not None:
                self._stats[key] = hit
        return hit


class CoveragePanel:
    """The Coverage tab (see the module docstring)."""

    def __init__(self, app: "PanelHost") -> None:
        self.app = app
        gui = app.server.gui
        cb = app.gui_callback
        self.auto = gui.add_checkbox(
            "Recompute after each edit", initial_value=True,
            hint="Refresh the table in the background after every edit (latest edit wins).")
        self.folder = gui.add_text(
            "Scene folder", initial_value="",
            hint="Empty: the loaded scenes. Else a scene folder or a folder of scene folders "
                 "(on the server) whose coverage is computed instead.")
        self.progress = gui.add_progress_bar(0.0, animated=False)
        self.status = gui.add_markdown("_coverage: waiting for the first result..._")
        self.chart = gui.add_plotly(coverage_plotly([]), aspect=chart_aspect(0),
                                    config={"displayModeBar": False})
        self.table = gui.add_markdown("")
        self.note = gui.add_markdown("")
        """What the table's Lifts % column judges by."""
        self.csv = gui.add_button("Download CSV", hint="The coverage table as CSV.")
        self.md = gui.add_button("Download Markdown", hint="The coverage table as Markdown.")
        self.cache = CoverageCache()
        self.rows: list[CoverageRow] = []
        """The table shown now."""
        self.done_generation = 0
        """Generation of the edit the table shows."""
        self.refresh_s: float | None = None
        """Seconds from the edit to the table of its job."""
        self.listeners: list[Callable[[], None]] = []
        """Called (state lock held) after each new table."""
        self.published: list[int] = []
        """Generations whose tables were shown, oldest first (superseded jobs are missing)."""
        self.scene_count = 0
        """Scenes of the table shown now."""
        self.worker: LatestWorker[CoverageJob] = LatestWorker(self._run, name="studio-coverage")
        self.worker.start()
        self.csv.on_click(cb(lambda e: app.send_download(
            e.client, "coverage.csv", rows_to_csv(self.rows).encode())))
        self.md.on_click(cb(lambda e: app.send_download(
            e.client, "coverage.md", rows_to_markdown(self.rows).encode())))
        self.auto.on_update(cb(lambda e: self.submit()))
        self.folder.on_update(cb(lambda e: self.set_folder(self.folder.value)))
        self._folder_scenes: tuple[Path, ...] | None = None

    # -- jobs -------------------------------------------------------------------------------

    def after_result(self, out: Outcome) -> None:
        """Result hook: refresh the coverage for the state now (if automatic)."""
        if self.auto.value:
            self.submit(out.request.submitted_s)

    def set_folder(self, text: str) -> int:
        """Compute the coverage of the scenes in folder ``text`` ('' = the loaded scenes)."""
        text = text.strip()
        if not text:
            self._folder_scenes = None
        else:
            found = find_scenes([Path(text).expanduser()])
            if not found:
                raise StudioError("no scene folders found", file=text, field="Scene folder")
            self._folder_scenes = tuple(found)
        return self.submit()

    def _scenes(self) -> tuple[tuple[Path, Workspace | None], ...]:
        """(scene folder, edited workspace) of the scenes to cover."""
        st = self.app.state
        paths = self._folder_scenes or tuple(s.path for s in st.scenes)
        return tuple((p, st.workspace_edits.get(p)) for p in paths)

    def submit(self, submitted_s: float | None = None) -> int:
        """Queue a coverage job for the current library, scenes and parameters."""
        st = self.app.state
        with st.lock:
            job = CoverageJob(st.generation, self._scenes(),
                              self._named_grippers(), st.params,
                              time.perf_counter() if submitted_s is None else submitted_s,
                              time.perf_counter())
        self.worker.submit(job)
        return job.generation

    def _named_grippers(self) -> tuple[tuple[str, Gripper], ...]:
        """(row name, gripper): the library, plus the edited gripper's file if it differs."""
        st = self.app.state
        out = [(g.name, g) for g in st.library]
        g = st.edited
        if g.source is not None and Path(g.source).is_file():
            try:
                saved = load_gripper(g.source)
            except Exception:  # a file broken since: no comparison row
                log.debug("no file row for %s", g.source, exc_info=True)
            else:
                if not saved.same_as(g) or saved.name != g.name:
                    out.insert(st.edit_index + 1, (file_label(g.name), saved))
        return tuple(out)

    def wait(self, generation: int, timeout_s: float = 60.0) -> bool:
        """Block until the table shows a job of at least ``generation``; False on timeout."""
        t_end = time.monotonic() + timeout_s
        while self.done_generation < generation and time.monotonic() < t_end:
            time.sleep(0.02)
        return self.done_generation >= generation

    def stop(self) -> None:
        """Stop the coverage worker."""
        self.worker.stop()

    def _stale(self, job: CoverageJob) -> bool:
        """True once a newer job waits or the app took a newer request (an edit during the
        job: the dashboard's own rematch goes first, this job's result would be dropped)."""
        return self.worker.pending or self.app.state.generation > job.generation

    def _run(self, job: CoverageJob) -> None:
        """Worker body: debounce, compute what is not cached, publish (unless superseded)."""
        time.sleep(max(0.0, job.queued_s + DEBOUNCE_S - time.perf_counter()))
        units = [(p, ws, name, g) for p, ws in job.scenes for name, g in job.grippers]
        per_scene: dict[Path, dict[str, dict[str, GroupStats]]] = {p: {} for p, _ in job.scenes}
        try:
            for i, (p, ws, name, g) in enumerate(units):
                stats = None if self._stale(job) else \
                    self.cache.stats(p, ws, g, job.params, lambda: self._stale(job))
                if stats is None:
                    return  # a newer edit: its own job follows its result
                per_scene[p][name] = stats
                self._progress(100.0 * (i + 1) / len(units))
        except Exception as exc:  # a scene that fails to load: say so, keep the old table
            log.exception("coverage failed")
            with self.app.state.lock, self.app.syncing():
                self.status.content = f"**Coverage not updated:** {exc}"
            return
        rows = coverage_rows([n for n, _ in job.grippers], list(per_scene.values()))
        self._publish(job, rows)

    def _progress(self, pct: float) -> None:
        """Move the progress bar."""
        self.progress.value = round(pct, 1)

    def _publish(self, job: CoverageJob, rows: list[CoverageRow]) -> None:
        """Show a finished table."""
        dt = time.perf_counter() - job.submitted_s
        with self.app.state.lock, self.app.syncing(), self.app.server.atomic():
            self.rows = rows
            self.table.content = rows_to_markdown(rows)
            self.note.content = f"_{lifts_note(job.params.payload_kg)}_"
            self.chart.figure = coverage_plotly(rows)
            self.chart.aspect = chart_aspect(len(rows))
            self.status.content = (f"**Coverage** of {len(job.scenes)} scene(s) · "
                                   f"{sum(r.group == ALL_GROUPS for r in rows)} gripper row(s) "
                                   f"· refreshed {dt:.1f} s after the edit (#{job.generation})")
            self.refresh_s = dt
            self.done_generation = max(self.done_generation, job.generation)
            self.published.append(job.generation)
            self.scene_count = len(job.scenes)
            for fn in self.listeners:
                fn()
