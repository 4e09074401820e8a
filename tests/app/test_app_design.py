"""Direct manipulation on the real app (viser server, no browser): dragging cup handles on the
design plane, snapping, mirror symmetry, clicks that add and remove cups, undo and redo."""

from __future__ import annotations

import numpy as np

from studio.footprints import load_library, load_gripper


def _drag(app, cup_id: str, path: list[tuple[float, float]]) -> None:
    """One drag gesture of a cup handle through ``path`` (mm), as the browser sends it."""
    view = app.design.view
    view.drag_to(cup_id, path[0], "start")
    for xy in path[1:]:
        view.drag_to(cup_id, xy, "update")
    view.drag_to(cup_id, path[-1], "end")


def test_a_drag_moves_the_cup_rematches_and_undo_restores_the_file(app) -> None:
    g0 = app.state.edited
    assert g0.name == "linear-3cup" and set(app.design.view.controls) == {"a", "b", "c"}
    grasps0 = [(tuple(x.pixel), x.gripper, x.activation_group) for x in app.state.good.grasps]
    _drag(app, "a", [(-52.2, 0.4), (-58.6, 4.2), (-64.7, 6.1)])
    cup = app.state.edited.cup("a")
    assert (cup.x_mm, cup.y_mm) == (-65.0, 6.0)  # snapped to the 1 mm grid
    assert app.wait_ready(60.0, warm=False)
    grasps1 = [(tuple(x.pixel), x.gripper, x.activation_group) for x in app.state.good.grasps]
    assert grasps1 != grasps0
    assert "x: -65" in app.gripper_yaml()[1].decode()
    assert app.history.can_undo and not app.history.can_redo
    assert app.design.undo()  # one drag = one undo step
    assert app.state.edited.same_as(load_gripper(g0.source))
    assert not app.history.can_undo and app.history.can_redo
    np.testing.assert_allclose(app.design.view.controls["a"].position, (-0.05, 0.0, 0.0))
    assert app.design.redo() and app.state.edited.cup("a").x_mm == -65.0


def test_mirror_symmetry_moves_the_partner(app) -> None:
    app.design.mirror.value = True
    _drag(app, "a", [(-50.0, 0.0), (-61.2, -3.4)])
    g = app.state.edited
    assert (g.cup("a").x_mm, g.cup("a").y_mm) == (-61.0, -3.0)
    assert (g.cup("c").x_mm, g.cup("c").y_mm) == (61.0, -3.0)
    assert (g.cup("b").x_mm, g.cup("b").y_mm) == (0.0, 0.0)


def test_an_overlapping_drag_is_refused_and_the_handle_goes_back(app) -> None:
    _drag(app, "a", [(-40.0, 0.0), (-3.0, 0.0)])  # last valid point, then onto cup b
    cup = app.state.edited.cup("a")
    assert (cup.x_mm, cup.y_mm) == (-40.0, 0.0)  # the last valid position holds
    assert any("not moved there" in body and "overlap" in body for _, body in app.notices)
    np.testing.assert_allclose(app.design.view.controls["a"].position[:2], (-0.04, 0.0))


def test_clicks_add_and_remove_cups(app) -> None:
    app.design.click_mode.value = "add cup"
    new = app.design.plane_clicked((0.4, 40.3))
    g = app.state.edited
    assert (g.cup(new).x_mm, g.cup(new).y_mm) == (0.0, 40.0)
    assert new in g.groups["all"] and new not in g.groups["centre"]
    assert new in app.design.view.controls and app.editor.cup.value == new
    app.design.click_mode.value = "remove cup"
    app.design.cup_clicked(new)
    assert new not in [c.id for c in app.state.edited.cups]
    assert new not in app.design.view.controls
    app.design.undo()
    assert new in [c.id for c in app.state.edited.cups]


def test_other_library_grippers_are_untouched(app) -> None:
    _drag(app, "b", [(0.0, 0.0), (0.0, 3.0)])
    lib = {g.name: g for g in load_library(app.config.footprints_dir)}
    for g in app.state.library:
        if g.name != "linear-3cup":
            assert g.same_as(lib[g.name])


def test_the_radius_handle_resizes_the_selected_cup_and_undo_restores_it(app) -> None:
    app.editor.cup.value = "b"
    app.show_cup()
    view = app.design.view
    assert view.radius_cup == "b" and view.radius_control is not None
    r0 = app.state.edited.cup("b").radius_mm
    np.testing.assert_allclose(view.radius_control.position[:2], (r0 / 1000, 0.0))
    view.radius_to(r0 + 1.2, "start")
    view.radius_to(r0 + 3.3, "update")
    view.radius_to(r0 + 4.1, "end")
    assert app.state.edited.cup("b").radius_mm == r0 + 4.0  # snapped to half the 1 mm grid
    assert app.wait_ready(60.0, warm=False)
    assert f"radius: {r0 + 4:g}" in app.gripper_yaml()[1].decode()
    assert app.design.undo()  # one drag of the handle = one undo step
    assert app.state.edited.cup("b").radius_mm == r0
    view.radius_to(80.0, "start")  # far too big: overlaps cups a and c, refused at release
    try:
        view.radius_to(80.0, "end")
    except Exception:  # noqa: BLE001 - the GUI callback reports it as a notice
        pass
    assert app.state.edited.cup("b").radius_mm == r0
    assert any("radius not set" in body for _, body in app.notices)
