"""Undo / redo stacks and the pure design edits (snapping, mirror partner, moves, adds)."""

from __future__ import annotations

import pytest

from studio.app import editing
from studio.app.history import EditHistory
from studio.errors import StudioError
from studio.footprints import load_library


@pytest.fixture
def linear():
    return next(g for g in load_library() if g.name == "linear-3cup")


def test_history_undo_redo_and_gestures(linear) -> None:
    h = EditHistory(limit=3)
    g1 = editing.move_cups(linear, {"a": (-60.0, 0.0)})
    g2 = editing.move_cups(g1, {"a": (-61.0, 0.0)})
    g3 = editing.move_cups(g2, {"a": (-62.0, 0.0)})
    h.record(0, linear, g1, gesture=7)
    h.record(0, g1, g2, gesture=7)  # same drag: merged
    h.record(0, g2, g3)
    e = h.undo()
    assert e.before is g2 and e.after is g3
    e = h.undo()
    assert e.before is linear and e.after is g2
    assert h.undo() is None and h.can_redo
    assert h.redo().after is g2
    h.record(0, g2, g1)  # a new edit drops the redo stack
    assert not h.can_redo
    for _ in range(5):
        h.record(0, g1, g2)
    n = 0
    while h.undo() is not None:
        n += 1
    assert n == 3  # the limit


def test_snap_and_mirror_partner(linear) -> None:
    assert editing.snap_mm(12.26, 0.5) == 12.5 and editing.snap_mm(-7.4, 5.0) == -5.0
    assert editing.snap_mm(3.3, 0.0) == 3.3
    assert editing.mirror_partner(linear, "a") == "c"
    assert editing.mirror_partner(linear, "b") is None  # on the axis


def test_moves_are_validated_once(linear) -> None:
    swapped = editing.move_cups(linear, {"a": (50.0, 0.0), "c": (-50.0, 0.0)})
    assert swapped.cup("a").x_mm == 50.0 and swapped.cup("c").x_mm == -50.0
    with pytest.raises(StudioError, match="overlap"):
        editing.move_cups(linear, {"a": (5.0, 0.0)})
    with pytest.raises(StudioError, match="unknown cup id"):
        editing.move_cups(linear, {"z": (5.0, 0.0)})


def test_add_cup_at_joins_the_groups_holding_every_cup(linear) -> None:
    g, cid = editing.add_cup_at(linear, 0.0, 40.0)
    assert cid not in [c.id for c in linear.cups]
    assert g.cup(cid).radius_mm == 12.0 and g.groups["all"][-1] == cid
    assert cid not in g.groups["left-pair"]
    with pytest.raises(StudioError, match="overlap"):
        editing.add_cup_at(linear, 1.0, 1.0)
