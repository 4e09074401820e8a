"""Footprint-editor actions of the dashboard (a mixin of :class:`StudioApp`).

Each method is what one editor control does: validate the edit with :mod:`studio.app.editing`,
put the new gripper in the state, show it in the editor and request a rematch. They run with
the state lock held (re-entrant) and raise :class:`StudioError` for the notification.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import viser

from ..errors import StudioError
from ..footprints import Gripper, dump_gripper_yaml, load_gripper, save_gripper
from . import editing
from .state import MATCH_SCOPES

if TYPE_CHECKING:  # pragma: no cover
    from .design_panel import DesignPanel
    from .editor import EditorPanel
    from .history import EditHistory
    from .state import AppConfig, AppState

__all__ = ["EditorActions"]


class EditorActions:
    """Gripper actions; expects ``state``, ``config``, ``editor``, ``syncing``,
    ``request_recompute`` and ``notify`` from :class:`StudioApp`."""

    state: "AppState"
    config: "AppConfig"
    editor: "EditorPanel"
    history: "EditHistory | None" = None
    """Undo / redo of gripper edits (set by the app)."""
    design: "DesignPanel | None" = None
    """The design plane (built after the editor; follows every editor sync)."""

    def sync_editor(self) -> None:
        """Show the edited gripper in the editor controls (and on the design plane)."""
        with self.syncing():
            st = self.state
            self.editor.sync(st.edited, st.gripper_names(), st.match_scope)
            if self.design is not None:
                self.design.sync()

    def _replace_recorded(self, new: Gripper, gesture: object = None) -> None:
        """Put ``new`` in the edited slot and remember the edit for undo."""
        st = self.state
        before = st.edited
        st.replace_edited(new)
        if self.history is not None:
            self.history.record(st.edit_index, before, new, gesture)

    def choose_gripper(self, name: str) -> None:
        """Edit another library gripper."""
        with self.state.lock:
            names = self.state.gripper_names()
            if name not in names:
                raise StudioError("unknown gripper", field="gripper", expected=names, actual=name)
            self.state.edit_index = names.index(name)
            self.sync_editor()
            if self.state.match_scope == MATCH_SCOPES[1]:
                self.request_recompute()

    def set_match_scope(self, scope: str) -> int:
        """Match the whole library or the edited gripper only."""
        if scope not in MATCH_SCOPES:
            raise StudioError("unknown choice", field="match", expected=MATCH_SCOPES, actual=scope)
        with self.state.lock:
            self.state.match_scope = scope
            return self.request_recompute()

    def edit_gripper(self, edit: Callable[[Gripper], Gripper], gesture: object = None) -> int:
        """Apply a validated edit to the edited gripper and rematch; errors keep the old one.
        Edits of one ``gesture`` (a drag) are one undo step."""
        with self.state.lock:
            new = edit(self.state.edited)
            self._replace_recorded(new, gesture)
            self.sync_editor()
            return self.request_recompute()

    def add_cup(self) -> int:
        """Add a cup and show it in the cup fields."""
        with self.state.lock:
            new, cup_id = editing.add_cup(self.state.edited)
            self._replace_recorded(new)
            with self.syncing():
                self.editor.cup.options = [c.id for c in new.cups]
                self.editor.cup.value = cup_id
            self.sync_editor()
            return self.request_recompute()

    def show_cup(self) -> None:
        """Refresh the cup fields after another cup was chosen."""
        with self.state.lock, self.syncing():
            self.editor.show_cup(self.state.edited)
            if self.design is not None:
                self.design.sync()  # the radius handle follows the chosen cup

    def show_preview(self) -> None:
        """Refresh the footprint preview after another group was chosen."""
        with self.state.lock, self.syncing():
            self.editor.show_preview(self.state.edited)

    def save_gripper(self, name: str | None = None,
                     client: viser.ClientHandle | None = None) -> Path:
        """Save the edited gripper (renamed to ``name`` if given) to the footprint folder."""
        with self.state.lock:
            g = self.state.edited
            others = [x.name for i, x in enumerate(self.state.library)
                      if i != self.state.edit_index]
            if name:
                g = editing.rename(g, name, others)
            path = save_gripper(g, self.config.footprints_dir)
            saved = dataclasses.replace(load_gripper(path), source=path)
            self.state.replace_edited(saved)
            self.sync_editor()
            self.request_recompute()
        self.notify("Gripper saved", str(path), client)
        return path

    def gripper_yaml(self) -> tuple[str, bytes]:
        """(file name, bytes) of the edited gripper as YAML."""
        with self.state.lock:
            g = self.state.edited
            return f"{g.name}.yaml", dump_gripper_yaml(g).encode()

    def duplicate_gripper(self) -> str:
        """Add a copy of the edited gripper to the library and edit it; returns its name."""
        with self.state.lock:
            copy = editing.duplicate(self.state.edited, self.state.gripper_names())
            self.state.library.insert(self.state.edit_index + 1, copy)
            self.state.edit_index += 1
            if self.history is not None:
                self.history.clear()  # library slots moved
            self.sync_editor()
            self.request_recompute()
            return copy.name

    def revert_gripper(self) -> None:
        """Reload the edited gripper from its file."""
        with self.state.lock:
            g = self.state.edited
            if g.source is None or not Path(g.source).is_file():
                raise StudioError("this gripper has not been saved yet", field="gripper",
                                  actual=g.name)
            self._replace_recorded(load_gripper(g.source))
            self.sync_editor()
            self.request_recompute()

