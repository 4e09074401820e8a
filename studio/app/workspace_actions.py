"""Workspace actions of the dashboard (a mixin of :class:`StudioApp`).

An edited box becomes the scene's entry in ``state.workspace_edits``: the next request carries
it and the worker prepares the scene with it (latest edit wins, like footprint edits). Saving
writes ``<scene>/workspace.json`` atomically (the old file kept as ``.bak``); a failed save or a
broken file raises :class:`StudioError` for the notification and status line, and leaves the
edit and the result on screen as they were. Methods run with the state lock held (re-entrant).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from ..errors import StudioError
from ..workspace import (WORKSPACE_FILE, Box, Workspace, find_workspace_file, read_workspace,
                         save_workspace)
from .workspace_edit import default_box, moved_box, resized_box, with_box
from .workspace_panel import PANEL_MODES

if TYPE_CHECKING:  # pragma: no cover
    from pathlib import Path

    from ..pipeline import Prepared
    from .scene_view import SceneView
    from .state import AppState
    from .workspace_panel import WorkspacePanel, WorkspaceView

__all__ = ["WorkspaceActions", "workspace_hint"]


class WorkspaceActions:
    """Workspace actions; expects ``state``, ``view``, ``ws_panel``, ``ws_view``, ``syncing``,
    ``gui_callback``, ``request_recompute``, ``notify`` and ``_shown_prepared`` from
    :class:`StudioApp`."""

    state: "AppState"
    view: "SceneView"
    ws_panel: "WorkspacePanel"
    ws_view: "WorkspaceView"
    _shown_prepared: "Prepared | None"

    # -- what is shown ----------------------------------------------------------------------

    def _scene_prepared(self) -> "Prepared | None":
        """The latest preparation of the scene shown now (None before it is ready)."""
        p = self._shown_prepared
        if p is not None and p.scene.path is not None and \
                p.scene.path.resolve() == self.state.scene.path.resolve():
            return p
        return None

    def current_workspace(self) -> Workspace | None:
        """The workspace of the scene shown now: the edited one, else the prepared one."""
        with self.state.lock:
            edit = self.state.workspace_edit
            if edit is not None:
                return edit
            p = self._scene_prepared()
            return p.workspace if p is not None else None

    def _sync_workspace(self) -> None:
        """Show the current workspace in the tab, the box in 3D and the gizmo if editing."""
        with self.state.lock, self.syncing():
            ws = self.current_workspace()
            box = ws.box if ws is not None else None
            st = self.state
            st.editing_box = st.editing_box and box is not None
            self.ws_panel.show(ws, st.params.workspace, st.editing_box)
            self.ws_view.show(box)
            self.ws_view.show_gizmo(box if st.editing_box else None, self._gizmo_callback())

    def _gizmo_callback(self) -> Any:
        """The transform controls' callback: move the box (and snap the gizmo at release)."""

        def moved(event: viser.TransformControlsEvent) -> None:
            self.ws_view.dragging = event.phase != "end"  # no pose echoes while dragging
            if event.phase == "start":
                return
            self.move_box(np.asarray(event.target.position), np.asarray(event.target.wxyz))
            if event.phase == "end":
                self._sync_workspace()  # snap the gizmo to the box (tilt dropped)

        return self.gui_callback(moved)

    # -- edits ------------------------------------------------------------------------------

    def _editable_box(self) -> tuple[Workspace, Box]:
        """The current workspace and its box (a default box around the scene if it has none)."""
        ws = self.current_workspace()
        if ws is None:
            raise StudioError("the scene is not prepared yet: wait for the first result",
                              field="workspace")
        if ws.box is not None:
            return ws, ws.box
        prepared = self._scene_prepared()
        if prepared is None:
            raise StudioError("the scene is not prepared yet: wait for its result",
                              field="workspace")
        return ws, default_box(prepared)

    def _apply_edit(self, ws: Workspace) -> int:
        """Make ``ws`` the scene's edited workspace, show it and re-run the preparation."""
        with self.state.lock:
            self.state.workspace_edits[self.state.scene.path] = ws
            with self.syncing():
                self.ws_view.show(ws.box)
                self.ws_panel.show(ws, self.state.params.workspace, self.state.editing_box)
            return self.request_recompute()

    def set_workspace_mode(self, mode: str) -> int:
        """Choose auto / estimate / off; drops the scene's unsaved edits and re-prepares it."""
        if mode not in PANEL_MODES:
            raise StudioError("unknown workspace mode", field="workspace mode",
                              expected=PANEL_MODES, actual=mode)
        with self.state.lock:
            self.state.params = self.state.params.replace(workspace=mode)
            self.state.workspace_edits.pop(self.state.scene.path, None)
            self.state.editing_box = False
            self._sync_workspace()
            return self.request_recompute()

    def set_box_editing(self, on: bool) -> None:
        """Transform controls on the box on/off (a scene without a box gets a default one)."""
        with self.state.lock:
            self.state.editing_box = bool(on)
            if on:
                ws, box = self._editable_box()
                if ws.box is None:
                    self._apply_edit(with_box(ws, box))
            self._sync_workspace()

    def move_box(self, position: np.ndarray, wxyz: np.ndarray) -> int:
        """Move the box to a gizmo pose (turned about its z axis only) and re-run."""
        with self.state.lock:
            ws, box = self._editable_box()
            return self._apply_edit(with_box(ws, moved_box(box, position, wxyz)))

    def resize_box(self, length_m: float, width_m: float, height_m: float,
                   wall_m: float) -> int:
        """New box sides and wall thickness (m); a zero side keeps the box's own."""
        with self.state.lock:
            ws, box = self._editable_box()
            sides = [v if v > 0 else s for v, s in zip((length_m, width_m, height_m),
                                                       box.size_m)]
            return self._apply_edit(with_box(ws, resized_box(box, *sides, wall_m)))

    # -- file -------------------------------------------------------------------------------

    def _scene_file(self) -> "Path":
        """``<scene>/workspace.json`` of the scene shown now."""
        return self.state.scene.path / WORKSPACE_FILE

    def save_workspace(self, client: viser.ClientHandle | None = None) -> "Path":
        """Write the current workspace to ``<scene>/workspace.json`` (atomic, ``.bak`` kept)."""
        with self.state.lock:
            ws = self.current_workspace()
            if ws is None or ws.empty:
                raise StudioError("nothing to save: the scene has no workspace (edit the box "
                                  "or choose 'estimate')", field="workspace")
            path = self._scene_file()
            try:
                save_workspace(ws, path)
            except (OSError, StudioError) as exc:  # read-only folder, disk full, ...
                why = exc.problem if isinstance(exc, StudioError) else exc.strerror or str(exc)
                raise StudioError(f"could not save the workspace ({why}); nothing changed on "
                                  "disk and the edit is kept", file=path) from exc
            self.state.workspace_edits[self.state.scene.path] = ws.with_source(str(path))
            self._sync_workspace()
        self.notify("Workspace saved", str(path), client)
        return path

    def reload_workspace(self, client: viser.ClientHandle | None = None) -> int:
        """Read the scene's (or its folder's) workspace.json back and re-run with it."""
        with self.state.lock:
            path = find_workspace_file(self.state.scene.path)
            if path is None:
                raise StudioError("no workspace.json beside the scene or in its folder",
                                  file=self._scene_file())
            ws = read_workspace(path)  # a broken file raises: the edit stays as it was
            self.state.editing_box = self.state.editing_box and ws.box is not None
            gen = self._apply_edit(ws)
            self._sync_workspace()
        self.notify("Workspace reloaded", str(path), client)
        return gen

    # -- collision ghosts -------------------------------------------------------------------

    def set_ghosts(self, on: bool) -> None:
        """Draw the rejected (colliding) candidates as red ghosts, or hide them."""
        with self.state.lock, self.syncing():
            self.state.show_ghosts = bool(on)
            good = self.state.good
            self.view.set_ghosts(good if on else None)
            n = len(good.detection.rejected) if good is not None else None
            self.ws_panel.show_ghost_count(n, self.state.show_ghosts)


def workspace_hint(exc: StudioError) -> str:
    """The message of a failed preparation; for a bad workspace.json, how to get past it."""
    if exc.file is not None and exc.file.name == WORKSPACE_FILE:
        return (f"{exc} · fix the file and press Reload, or choose Workspace mode 'off' "
                "(Workspace tab) to ignore it")
    return str(exc)
