"""Undo and redo of footprint edits: a stack of (library slot, gripper before, gripper after).

Grippers are immutable, so an entry keeps the two versions themselves. A drag gesture is one
entry: consecutive records with the same ``gesture`` key (a cup drag from grab to release)
merge into the first one's "before". No viser here.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..footprints import Gripper

__all__ = ["EditHistory", "HistoryEntry"]


@dataclass(frozen=True)
class HistoryEntry:
    """One undoable edit of library slot ``index``."""

    index: int
    before: Gripper
    after: Gripper
    gesture: object = None


class EditHistory:
    """Undo / redo stacks (at most ``limit`` entries)."""

    def __init__(self, limit: int = 200) -> None:
        self.limit = limit
        self._undo: list[HistoryEntry] = []
        self._redo: list[HistoryEntry] = []

    def record(self, index: int, before: Gripper, after: Gripper, gesture: object = None) -> None:
        """Remember an edit; the redo stack is dropped. Same ``gesture`` as the last: merged."""
        if before is after:
            return
        last = self._undo[-1] if self._undo else None
        if gesture is not None and last is not None and last.gesture == gesture \
                and last.index == index:
            self._undo[-1] = HistoryEntry(index, last.before, after, gesture)
        else:
            self._undo.append(HistoryEntry(index, before, after, gesture))
            del self._undo[: -self.limit]
        self._redo.clear()

    def undo(self) -> HistoryEntry | None:
        """The edit to undo (restore its ``before``), None if there is none."""
        if not self._undo:
            return None
        e = self._undo.pop()
        self._redo.append(e)
        return e

    def redo(self) -> HistoryEntry | None:
        """The edit to redo (restore its ``after``), None if there is none."""
        if not self._redo:
            return None
        e = self._redo.pop()
        self._undo.append(e)
        return e

    def clear(self) -> None:
        """Forget everything (the library's slots changed)."""
        self._undo.clear()
        self._redo.clear()

    @property
    def can_undo(self) -> bool:
        """True if there is an edit to undo."""
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        """True if there is an edit to redo."""
        return bool(self._redo)
