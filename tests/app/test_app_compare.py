"""The Compare tab on the real app (viser server, no browser): A / B toggle and figures."""

from __future__ import annotations

import pytest

from studio.app.compare_panel import FILE_CHOICE, SHOW_CHOICES
from studio.app.coverage_panel import file_label
from studio.errors import StudioError
from studio.footprints import load_gripper


def _shown(app) -> tuple[str, ...]:
    """Names of the grippers of the result on screen."""
    return tuple(g.name for g in app.state.good.request.grippers)


def test_toggle_between_a_b_and_the_library(app) -> None:
    cmp = app.compare
    names = tuple(g.name for g in app.state.library)
    cmp.other.value = "single-cup"
    app.wait_ready(60.0, warm=False)
    cmp.show.value = SHOW_CHOICES[2]
    assert app.wait_ready(60.0, warm=False) and _shown(app) == ("single-cup",)
    assert {g.gripper for g in app.state.good.grasps} == {"single-cup"}
    cmp.show.value = SHOW_CHOICES[1]
    assert app.wait_ready(60.0, warm=False) and _shown(app) == (app.state.edited.name,)
    cmp.show.value = SHOW_CHOICES[0]
    assert app.wait_ready(60.0, warm=False) and _shown(app) == names


def test_file_versus_edit_shows_both_coverage_rows(app) -> None:
    cmp, cov = app.compare, app.coverage
    name = app.state.edited.name
    app.editor.radius.value = float(app.editor.radius.value) + 5.0
    gen = app.state.generation
    assert cov.wait(gen, 60.0)
    cmp.other.value = FILE_CHOICE
    cmp.refresh()
    text = cmp.table.content
    assert f"**A:** {name} (edit)" in text and f"**B:** {file_label(name)}" in text
    row_a = next(r for r in cov.rows if r.gripper == name and r.group == "(all groups)")
    assert f"| Objects reached % | {row_a.objects:.1f} |" in text
    cmp.show.value = SHOW_CHOICES[2]  # B: the file's layout on the scene
    assert app.wait_ready(60.0, warm=False)
    shown = app.state.good.request.grippers[0]
    assert shown.same_as(load_gripper(app.state.edited.source))
    assert app.state.edited.cups[0].radius_mm != shown.cups[0].radius_mm


def test_an_unsaved_gripper_has_no_file_to_compare(app) -> None:
    app.duplicate_gripper()
    app.compare.other.value = FILE_CHOICE
    with pytest.raises(StudioError, match="no file yet"):
        app.compare.set_show(SHOW_CHOICES[2])
    app.compare.refresh()
    assert "no file yet" in app.compare.table.content


def test_presentation_layout_hides_the_design_plane(app) -> None:
    app.compare.present.value = True
    assert app.design.view.visible is False
    app.compare.present.value = False
    assert app.design.view.visible is True
