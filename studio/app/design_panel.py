"""Direct manipulation of the edited footprint: the design plane's controls, drags, clicks, undo.

A cup handle dragged on the design plane (:class:`~studio.app.design_view.DesignView`) moves the
cup to the snapped position (and, with mirror symmetry, its partner at (-x, y) to the mirror
image) through the app's ``edit_gripper``: the same validation, latest-wins rematch, 2D preview and
YAML as the cup fields. One drag, from grab to release, is one undo step. A layout that the
file format refuses (overlapping cups) is not applied; it is reported once, when the handle is
released, and the handle goes back to the cup.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any, Callable, Protocol

from ..errors import StudioError
from ..footprints import Gripper
from . import editing
from .design_view import DesignView
from .host import PanelHost
from .recompute import Outcome

if TYPE_CHECKING:  # pragma: no cover
    from .editor import EditorPanel
    from .history import EditHistory

__all__ = ["DesignActions", "DesignPanel", "CLICK_MODES"]

#: What a click on the design plane does.
CLICK_MODES = ("select cup", "add cup", "remove cup")


class DesignActions(Protocol):
    """The app actions of the design plane (:class:`~studio.app.editor_actions.EditorActions`)."""

    def edit_gripper(self, edit: Callable[[Gripper], Gripper], gesture: object = None) -> int:
        """Apply a validated edit to the edited gripper and rematch."""
        ...

    def show_cup(self) -> None:
        """Refresh the cup fields after another cup was chosen."""
        ...

    def sync_editor(self) -> None:
        """Show the edited gripper in the editor controls (and on the design plane)."""
        ...


class DesignPanel:
    """The 'Design in 3D' controls of the Gripper tab and the design plane."""

    def __init__(self, host: PanelHost, actions: DesignActions, editor: "EditorPanel",
                 history: "EditHistory") -> None:
        self.host = host
        self.actions = actions
        self.editor = editor
        self.history = history
        gui = host.server.gui
        cb = host.gui_callback
        self.show_plane = gui.add_checkbox(
            "Show design plane", initial_value=True,
            hint="The edited gripper's cups as handles in the 3D view: drag them in the plane.")
        self.grid = gui.add_number("Snap grid (mm)", initial_value=1.0, min=0.0, max=50.0,
                                   step=0.5, hint="Dragged cups snap to this grid (0: off).")
        self.mirror = gui.add_checkbox(
            "Mirror symmetry", initial_value=False,
            hint="Dragging a cup moves its partner at (-x, y) to the mirror image.")
        self.click_mode = gui.add_dropdown(
            "Click on the plane", options=list(CLICK_MODES), initial_value=CLICK_MODES[0],
            hint="select: show a clicked cup in the fields; add: a cup where the plane is "
                 "clicked (joins the groups that hold every cup); remove: the clicked cup.")
        with gui.add_folder("History", expand_by_default=True):
            self.undo_button = gui.add_button("Undo", hint="Undo the last gripper edit.")
            self.redo_button = gui.add_button("Redo", hint="Redo the last undone edit.")
        self.view = DesignView(host.server, on_drag=self._on_drag,
                               on_cup_click=lambda cid: self._locked(self.cup_clicked, cid),
                               on_plane_click=lambda p: self._locked(self.plane_clicked, p),
                               on_radius=self._on_radius)
        self._gestures = itertools.count(1)
        self._current: tuple[Any, str | None] | None = None
        self._blocked: str | None = None
        self._placed: object = None
        self.show_plane.on_update(cb(lambda e: self.set_visible(bool(self.show_plane.value))))
        self.grid.on_update(cb(lambda e: self.sync()))
        self.undo_button.on_click(cb(lambda e: self.undo()))
        self.redo_button.on_click(cb(lambda e: self.redo()))

    def _locked(self, fn: Callable[[Any], Any], arg: Any) -> None:
        """Run ``fn(arg)`` as a GUI callback (lock, errors to a notification)."""
        self.host.gui_callback(lambda e: fn(arg))(None)

    # -- display ----------------------------------------------------------------------------

    def sync(self) -> None:
        """Draw the edited gripper on the plane (its preview group's cups highlighted)."""
        g = self.host.state.edited
        group = self.editor.preview_group.value
        active = set(g.groups.get(group, ()))
        self.view.show(g, active, editing.editable_cups(g), float(self.grid.value),
                       selected=self.editor.cup.value)
        self.undo_button.disabled = not self.history.can_undo
        self.redo_button.disabled = not self.history.can_redo

    def after_result(self, out: Outcome) -> None:
        """Result hook: put the plane beside a newly shown scene's cloud."""
        if out.prepared is not self._placed:
            self._placed = out.prepared
            self.view.place(out.prepared)

    def set_visible(self, visible: bool) -> None:
        """Show or hide the design plane."""
        self.view.set_visible(visible)

    # -- edits ------------------------------------------------------------------------------

    def _snap(self, xy: tuple[float, float]) -> tuple[float, float]:
        """A point (mm) on the snapping grid."""
        grid = float(self.grid.value)
        return editing.snap_mm(xy[0], grid), editing.snap_mm(xy[1], grid)

    def _on_drag(self, phase: str, cup_id: str, xy: tuple[float, float]) -> None:
        """A handle moved (viser thread): apply the move under the app's lock."""
        self.host.gui_callback(lambda e: self.drag(phase, cup_id, xy))(None)

    def _gesture(self, phase: str, partner: Callable[[], str | None] = lambda: None) -> Any:
        """The undo gesture of a handle drag (a new one at its start; None without a start
        event) and, at the start, the drag's mirror partner (``partner()``)."""
        if phase == "start" or self._current is None or self._current[0] is None:
            self._current = (next(self._gestures) if phase == "start" else None, partner())
            self._blocked = None
        return self._current[0]

    def _gesture_edit(self, phase: str, gesture: Any, edit: Callable[[Gripper], Gripper] | None,
                      refused: str) -> None:
        """Apply one step of a handle drag (``edit``; None: nothing changes). A layout the
        format refuses is not applied and is reported once, at the release, as ``refused``;
        then the handles are redrawn where the cups are."""
        try:
            if edit is not None:
                self.actions.edit_gripper(edit, gesture=gesture)
            self._blocked = None
        except StudioError as exc:  # reported once, at the release
            self._blocked = str(exc)
        if phase == "end":
            self._current = None
            blocked, self._blocked = self._blocked, None
            self.sync()  # a refused position: the handle goes back to the cup
            if blocked:
                raise StudioError(f"{refused}: {blocked}")

    def drag(self, phase: str, cup_id: str, xy_mm: tuple[float, float]) -> None:
        """Move a cup (and its mirror partner) to the snapped point; one gesture per drag."""
        gesture = self._gesture(phase, lambda: editing.mirror_partner(
            self.host.state.edited, cup_id) if self.mirror.value else None)
        partner = self._current[1]
        x, y = self._snap(xy_mm)
        centres = {cup_id: (x, y)}
        if partner is not None:
            centres[partner] = (-x, y)
        self._gesture_edit(phase, gesture, lambda g: _moved(g, centres),
                           f"cup {cup_id} not moved there")

    def _on_radius(self, phase: str, cup_id: str, radius_mm: float) -> None:
        """The radius handle moved (viser thread): apply it under the app's lock."""
        self.host.gui_callback(lambda e: self.resize(phase, cup_id, radius_mm))(None)

    def resize(self, phase: str, cup_id: str, radius_mm: float) -> None:
        """Set a round cup's radius (snapped to half the grid, at least 0.5 mm); one gesture
        per drag of the radius handle. A refused radius (overlap) is reported at release."""
        gesture = self._gesture(phase)
        r = max(0.5, editing.snap_mm(radius_mm, 0.5 * float(self.grid.value)))
        cup = self.host.state.edited.cup(cup_id)
        edit = None if abs(cup.radius_mm - r) <= 1e-9 else (lambda g: editing.set_cup(
            g, cup_id, x_mm=cup.x_mm, y_mm=cup.y_mm, radius_mm=r))
        self._gesture_edit(phase, gesture, edit, f"cup {cup_id} radius not set")

    def cup_clicked(self, cup_id: str) -> None:
        """A click on a cup disc: select it or remove it (by the click mode)."""
        mode = self.click_mode.value
        if mode == "remove cup":
            self.actions.edit_gripper(lambda g: editing.remove_cup(g, cup_id))
        else:
            with self.host.syncing():
                self.editor.cup.value = cup_id
            self.actions.show_cup()

    def plane_clicked(self, xy_mm: tuple[float, float]) -> str | None:
        """A click on the plane: add a cup there in 'add cup' mode; returns its id."""
        if self.click_mode.value != "add cup":
            return None
        x, y = self._snap(xy_mm)
        new_id: list[str] = []

        def add(g: Gripper) -> Gripper:
            out, cid = editing.add_cup_at(g, x, y)
            new_id.append(cid)
            return out

        self.actions.edit_gripper(add)
        with self.host.syncing():
            self.editor.cup.value = new_id[0]
        self.actions.show_cup()
        return new_id[0]

    # -- history ----------------------------------------------------------------------------

    def undo(self) -> bool:
        """Restore the gripper before the last edit; False if there was nothing to undo."""
        return self._restore(self.history.undo(), after=False)

    def redo(self) -> bool:
        """Re-apply the last undone edit; False if there was nothing to redo."""
        return self._restore(self.history.redo(), after=True)

    def _restore(self, entry: Any, *, after: bool) -> bool:
        """Put one side of a history entry back in its library slot and rematch."""
        if entry is None:
            return False
        st = self.host.state
        with st.lock:
            st.library[entry.index] = entry.after if after else entry.before
            st.edit_index = entry.index
            self.actions.sync_editor()
            self.host.request_recompute()
        return True


def _moved(g: Gripper, centres: dict[str, tuple[float, float]]) -> Gripper:
    """``g`` with cups moved (unchanged cups: the same object, so nothing is rematched)."""
    if all((g.cup(c).x_mm, g.cup(c).y_mm) == xy for c, xy in centres.items()):
        return g
    return editing.move_cups(g, centres)
