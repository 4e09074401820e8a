"""Footprint edits of the dashboard editor: validated like a footprint file."""

from __future__ import annotations

import pytest

from studio.app import editing
from studio.errors import StudioError


@pytest.fixture
def linear(fixture_library):
    """The test library's linear 3-cup gripper (cups a, b, c at x = -50, 0, 50 mm, radius 12)."""
    return next(g for g in fixture_library if g.name == "linear-3cup")


def test_set_cup_moves_and_resizes(linear) -> None:
    g = editing.set_cup(linear, "b", x_mm=0.0, y_mm=5.0, radius_mm=15.0)
    b = g.cup("b")
    assert (b.x_mm, b.y_mm, b.radius_mm) == (0.0, 5.0, 15.0)
    assert g.cup("a").radius_mm == 12.0 and linear.cup("b").radius_mm == 12.0  # a copy


def test_overlapping_cups_raise_naming_file_and_cups(linear) -> None:
    with pytest.raises(StudioError) as exc:
        editing.set_cup(linear, "a", x_mm=-20.0, y_mm=0.0, radius_mm=12.0)
    msg = str(exc.value)
    assert "linear-3cup.yaml" in msg and "cups overlap" in msg and "a and b" in msg


def test_non_positive_radius_raises(linear) -> None:
    with pytest.raises(StudioError, match="radius"):
        editing.set_cup(linear, "b", x_mm=0.0, y_mm=0.0, radius_mm=0.0)


def test_cup_to_rect_pad(linear) -> None:
    g = editing.set_cup(linear, "b", x_mm=0.0, y_mm=0.0, width_mm=30.0, height_mm=20.0,
                        shape="rect")
    b = g.cup("b")
    assert b.shape == "rect" and (b.width_mm, b.height_mm) == (30.0, 20.0)


def test_add_cup_places_it_without_overlap(linear) -> None:
    g, new_id = editing.add_cup(linear)
    assert new_id == "d"
    d = g.cup("d")
    assert d.radius_mm == 12.0 and d.x_mm == pytest.approx(50 + 12 + 5 + 12)
    assert len(g.cups) == 4 and g.groups == linear.groups  # groups untouched


def test_remove_cup_updates_groups(linear) -> None:
    g = editing.remove_cup(linear, "b")
    assert [c.id for c in g.cups] == ["a", "c"]
    # 'centre' held only b: dropped; the others lose b.
    assert g.groups == {"all": ("a", "c"), "left-pair": ("a",), "right-pair": ("c",)}


def test_remove_last_cup_refused(fixture_library) -> None:
    single = next(g for g in fixture_library if g.name == "single-cup")
    with pytest.raises(StudioError, match="at least one cup"):
        editing.remove_cup(single, "a")


def test_groups_text_round_trip(linear) -> None:
    text = editing.groups_to_text(linear)
    assert text.splitlines()[0] == "all: a b c"
    g = editing.set_groups(linear, "outer: a, c\n\n# comment\nmiddle: b")
    assert g.groups == {"outer": ("a", "c"), "middle": ("b",)}
    assert [f.label for f in g.footprints()] == ["linear-3cup/outer", "linear-3cup/middle"]


@pytest.mark.parametrize("text, needle", [
    ("all a b", "group-name: cup ids"),
    ("all: a\nall: b", "group defined twice"),
    ("all: a z", "unknown cup id"),
    ("all:", "empty activation group"),
    ("", "at least one activation group"),
    ("Bad Name: a", "group name"),
])
def test_bad_groups_text(linear, text: str, needle: str) -> None:
    with pytest.raises(StudioError, match=needle):
        editing.set_groups(linear, text)


def test_symmetry_range(linear) -> None:
    assert editing.set_symmetry(linear, 90).symmetry_deg == 90.0
    with pytest.raises(StudioError, match="symmetry_deg"):
        editing.set_symmetry(linear, 400)


def test_rename_sanitises_and_refuses_taken_names(linear) -> None:
    g = editing.rename(linear, "My Gripper!", taken=["quad-4cup"])
    assert g.name == "my-gripper" and g.source is None
    with pytest.raises(StudioError, match="has this name"):
        editing.rename(linear, "quad-4cup", taken=["quad-4cup"])


def test_duplicate_names_are_unique(linear) -> None:
    a = editing.duplicate(linear, ["linear-3cup"])
    b = editing.duplicate(linear, ["linear-3cup", a.name])
    assert (a.name, b.name) == ("linear-3cup-copy", "linear-3cup-copy-2")
    assert all(x.same_as(y) for x, y in zip(a.cups, linear.cups)) and a.groups == linear.groups
    assert a.source is None
