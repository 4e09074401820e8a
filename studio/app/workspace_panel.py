"""The 'Workspace' tab and the workspace box in the 3D view.

The tab shows where the scene's workspace comes from, chooses the workspace mode, edits the box
(transform controls in 3D plus number fields for its sides), saves and reloads
``<scene>/workspace.json``, and toggles the collision ghosts. Every control calls one method of
:class:`~studio.app.workspace_actions.WorkspaceActions` (:class:`WorkspacePanelActions`) through
the host's ``gui_callback``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import viser

from ..workspace import Box, Workspace
from .host import PanelHost
from .workspace_edit import box_edges_local, box_wxyz, workspace_summary

__all__ = ["PANEL_MODES", "WorkspacePanelActions", "WorkspacePanel", "WorkspaceView"]

#: Workspace modes offered in the tab ("file" is for the command line: it requires a file).
PANEL_MODES = ("auto", "estimate", "off")
EDGE_COLOR = (0, 170, 230)
WALL_COLOR = (120, 150, 175)
#: Number fields of the box: (label, index into (length, width, height, wall)), millimetres.
SIZE_FIELDS = (("Box length (mm)", 0), ("Box width (mm)", 1), ("Box height (mm)", 2),
               ("Wall thickness (mm)", 3))


class WorkspacePanelActions(Protocol):
    """The app actions of the 'Workspace' tab."""

    def set_workspace_mode(self, mode: str) -> int:
        """Choose the workspace mode."""
        ...

    def set_box_editing(self, on: bool) -> None:
        """Transform controls on the box on/off."""
        ...

    def resize_box(self, length_m: float, width_m: float, height_m: float,
                   wall_m: float) -> int:
        """Set the box's sides and wall thickness (m)."""
        ...

    def save_workspace(self, client: viser.ClientHandle | None = None) -> object:
        """Write the scene's workspace.json."""
        ...

    def reload_workspace(self, client: viser.ClientHandle | None = None) -> int:
        """Read the scene's workspace.json back."""
        ...

    def set_ghosts(self, on: bool) -> None:
        """Show or hide the colliding candidates."""
        ...


class WorkspacePanel:
    """The 'Workspace' tab's controls."""

    def __init__(self, host: PanelHost, actions: WorkspacePanelActions) -> None:
        gui = host.server.gui
        params = host.state.params
        self.text = gui.add_markdown(workspace_summary(None, params.workspace))
        self.mode = gui.add_dropdown(
            "Workspace mode", options=list(PANEL_MODES), initial_value=params.workspace
            if params.workspace in PANEL_MODES else "auto",
            hint="auto: the scene's (or its folder's) workspace.json, else none with an "
                 "empty-bin image, else the automatic estimate; estimate: that file, else the "
                 "estimate; off: no workspace. Choosing a mode "
                 "drops unsaved box edits.")
        self.edit = gui.add_checkbox(
            "Edit box", initial_value=False,
            hint="Transform controls on the box in the 3D view: move it, turn it about its "
                 "vertical axis. A workspace without a box gets one around the scene.")
        self.sizes = [gui.add_number(label, initial_value=0.0, min=0.0, max=20000.0, step=0.1)
                      for label, _ in SIZE_FIELDS]
        self.save = gui.add_button("Save workspace",
                                   hint="Write <scene>/workspace.json (the old file is kept "
                                        "as workspace.json.bak).")
        self.reload = gui.add_button("Reload", hint="Read the scene's workspace.json back.")
        self.ghosts = gui.add_checkbox(
            "Show colliding candidates", initial_value=host.state.show_ghosts,
            hint="Draw the candidate grasps that the collision check rejected as red ghosts.")
        self.ghost_text = gui.add_markdown("")
        cb = host.gui_callback
        self.mode.on_update(cb(lambda e: actions.set_workspace_mode(self.mode.value)))
        self.edit.on_update(cb(lambda e: actions.set_box_editing(self.edit.value)))
        for n in self.sizes:
            n.on_update(cb(lambda e: actions.resize_box(*self.size_values())))
        self.save.on_click(cb(lambda e: actions.save_workspace(e.client)))
        self.reload.on_click(cb(lambda e: actions.reload_workspace(e.client)))
        self.ghosts.on_update(cb(lambda e: actions.set_ghosts(self.ghosts.value)))

    def size_values(self) -> tuple[float, float, float, float]:
        """(length, width, height, wall thickness) of the number fields, metres."""
        return tuple(float(n.value) / 1000 for n in self.sizes)  # type: ignore[return-value]

    def show(self, ws: Workspace | None, mode: str, editing: bool) -> None:
        """Show a workspace (call under the app's sync guard)."""
        self.text.content = workspace_summary(ws, mode)
        self.mode.value = mode if mode in PANEL_MODES else self.mode.value
        self.edit.value = editing
        box = ws.box if ws is not None else None
        values = (0.0, 0.0, 0.0, 0.0) if box is None else (*box.size_m, box.wall_thickness_m)
        for n, v in zip(self.sizes, values):
            n.value = round(1000 * v, 1)

    def show_ghost_count(self, n: int | None, visible: bool) -> None:
        """How many rejected candidates there are (and whether they are drawn)."""
        if n is None:
            self.ghost_text.content = ""
        elif n == 0:
            self.ghost_text.content = "_The collision check rejected no candidate._"
        else:
            self.ghost_text.content = (f"**{n} colliding candidate(s)**"
                                       + (" shown in red." if visible else "."))


class WorkspaceView:
    """The box in 3D (edges, translucent walls for a bin) and its transform controls."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self._frame: viser.FrameHandle | None = None
        self._gizmo: viser.TransformControlsHandle | None = None
        self._n_walls = 0
        self._shape: tuple | None = None
        self.dragging = False
        """True while the user drags the gizmo: its pose is then not written back."""

    def show(self, box: Box | None) -> None:
        """Draw ``box`` (None: remove it); only its pose is sent when the shape is unchanged."""
        if box is None:
            if self._frame is not None:
                self.server.scene.remove_by_name("/workspace/box")
                self._frame, self._shape, self._n_walls = None, None, 0
            return
        wxyz, pos = box_wxyz(box), tuple(float(v) for v in box.T_camera_box[:3, 3])
        shape = (box.size_m, box.wall_thickness_m)
        if self._frame is not None and shape == self._shape:
            self._frame.wxyz, self._frame.position = wxyz, pos
            return
        self._frame = self.server.scene.add_frame("/workspace/box", show_axes=False, wxyz=wxyz,
                                                  position=pos)
        edges = box_edges_local(box)
        self.server.scene.add_line_segments(
            "/workspace/box/edges", edges, np.broadcast_to(np.array(EDGE_COLOR, np.uint8),
                                                           edges.shape),
            thickness=2.5, thickness_units="screen")
        self._show_walls(box)
        self._shape = shape

    def _show_walls(self, box: Box) -> None:
        """Translucent walls of a bin, in the box frame; none for a region box."""
        inv = np.linalg.inv(box.T_camera_box)
        walls = box.walls()
        for i, (T, half) in enumerate(walls):
            local = inv @ T
            self.server.scene.add_box(
                f"/workspace/box/wall{i}", WALL_COLOR, tuple(2 * half), opacity=0.3,
                side="double", cast_shadow=False, receive_shadow=False,
                position=tuple(float(v) for v in local[:3, 3]))
        for i in range(len(walls), self._n_walls):
            self.server.scene.remove_by_name(f"/workspace/box/wall{i}")
        self._n_walls = len(walls)

    def show_gizmo(self, box: Box | None, on_move) -> None:
        """Transform controls at the box's floor centre (None: remove them)."""
        if box is None:
            if self._gizmo is not None:
                self._gizmo.remove()
                self._gizmo, self.dragging = None, False
            return
        wxyz, pos = box_wxyz(box), tuple(float(v) for v in box.T_camera_box[:3, 3])
        if self._gizmo is not None:
            if not self.dragging:
                self._gizmo.wxyz, self._gizmo.position = wxyz, pos
            return
        scale = float(np.clip(0.4 * max(box.size_m[:2]), 0.05, 1.0))
        self._gizmo = self.server.scene.add_transform_controls(
            "/workspace/gizmo", scale=scale, depth_test=False, wxyz=wxyz, position=pos,
            rotation_limits=((0.0, 0.0), (0.0, 0.0), (-1000.0, 1000.0)))
        self._gizmo.on_update(on_move)

    @property
    def gizmo(self) -> viser.TransformControlsHandle | None:
        """The transform controls while the box is edited (for tests)."""
        return self._gizmo
