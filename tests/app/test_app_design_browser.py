"""The design loop in headless Chromium against the real app on a real viser server.

The app runs in this process (the tests read its state), the browser drives the real GUI and
3D view: a cup handle of the design plane dragged with the mouse, a probe click on the cloud,
the Coverage tab following a cup-radius edit, Undo back to the file's layout.
The scene is a generated 240x180 bin (43k points: software WebGL is slow).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from studio.footprints import load_gripper
from tests.app.browser_app import app_on_bin, screen_point, tab_on, update_number, wait_update

pytestmark = [pytest.mark.browser, pytest.mark.slow]

@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory):
    """The dashboard on one generated bin (analytic Q, 240 px), first result published."""
    with app_on_bin(tmp_path_factory.mktemp("design-browser")) as a:
        yield a


@pytest.fixture(scope="module")
def page(app):
    """One Chromium tab on the app, the scene faded in."""
    with tab_on(app) as pg:
        time.sleep(2.0)
        yield pg


def _grasp_keys(app) -> list[tuple]:
    """What identifies the grasps on screen: pixel, gripper and group."""
    return [(tuple(g.pixel), g.gripper, g.activation_group) for g in app.state.good.grasps]


def test_dragging_a_cup_handle_changes_the_grasps(app, page) -> None:
    page.get_by_role("tab", name="Gripper").click()
    view = app.design.view
    cup = app.state.edited.cup("c")
    handle = view.anchor + np.array([cup.x_mm / 1000, cup.y_mm / 1000, 0.0])
    x, y = screen_point(app, page, handle + np.array([0.85 * 0.035, 0.0, 0.0]))  # x arrow
    before, n = _grasp_keys(app), update_number(page)
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, 11):  # drag cup c outwards along the tool x axis
        page.mouse.move(x + 6 * k, y, steps=2)
        time.sleep(0.1)
    page.mouse.up()
    wait_update(page, n)
    for _ in range(200):  # the release has been handled and its result published
        moved = app.state.edited.cup("c")
        if not view.dragging and app.state.good.request.grippers[0] is app.state.edited:
            break
        time.sleep(0.1)
    assert moved.x_mm > cup.x_mm + 5, f"cup c moved {moved.x_mm - cup.x_mm:.1f} mm"
    assert moved.x_mm == round(moved.x_mm)  # on the 1 mm grid
    assert _grasp_keys(app) != before
    page.get_by_label("Cup x (mm)").wait_for()


def test_a_probe_click_shows_the_breakdown(app, page) -> None:
    page.get_by_role("tab", name="Probe").click()
    page.get_by_label("Probe on click").check()
    g = app.state.good.grasps[0]
    for _ in range(50):  # the click callback is registered
        if app.server.scene._scene_pointer_cb:  # noqa: SLF001
            break
        time.sleep(0.1)
    for _ in range(3):  # the tab must have taken the click mode (and its camera pose) first
        time.sleep(1.0)
        x, y = screen_point(app, page, np.asarray(g.position))
        page.mouse.click(x, y)
        for _ in range(50):
            if app.probe_panel.last is not None:
                break
            time.sleep(0.2)
        if app.probe_panel.last is not None:
            break
    page.get_by_text("Q under cups").wait_for()
    p = app.probe_panel.last
    assert p is not None and np.hypot(p.pixel[0] - g.pixel[0], p.pixel[1] - g.pixel[1]) < 12
    body = page.inner_text("body")
    assert f"Pixel ({p.pixel[0]}, {p.pixel[1]})" in body
    assert "F_Std" in body and "penalty" in body
    assert "This is grasp #1." in body or "Not a grasp:" in body
    for f in p.footprints:
        assert f.label in body
    assert app.view.instance_owners("/probe/cups").size > 0  # drawn at the point


def test_the_coverage_table_updates_after_an_edit(app, page) -> None:
    assert app.coverage.wait(app.state.generation, 60.0)
    page.get_by_role("tab", name="Coverage").click()
    page.get_by_text("refreshed").first.wait_for()
    table = page.locator("table", has_text="Objects %").first.inner_text()
    assert "linear-3cup" in table and "single-cup" in table
    # the chart is viser's Plotly panel: a legend entry per gripper of the table
    page.locator(".js-plotly-plot .legendtext").first.wait_for()
    legend = page.eval_on_selector_all(".js-plotly-plot .legendtext",
                                       "els => els.map(e => e.textContent)")
    assert {"linear-3cup", "single-cup"} <= set(legend)
    done = app.coverage.done_generation
    page.get_by_role("tab", name="Gripper").click()
    radius = page.get_by_label("Cup radius (mm)")
    radius.fill("17")
    radius.press("Enter")
    t0 = time.monotonic()
    page.get_by_role("tab", name="Coverage").click()
    page.wait_for_function(
        "(before) => { const t = Array.from(document.querySelectorAll('table'))"
        ".find(x => x.innerText.includes('Objects %'));"
        " return t && t.innerText !== before; }", arg=table)
    assert app.coverage.done_generation > done
    after = page.locator("table", has_text="Objects %").first.inner_text()
    assert "linear-3cup (file)" in after  # the file beside the edit
    print(f"coverage table in the browser {time.monotonic() - t0:.1f} s after the edit")


def test_undo_restores_the_files_layout(app, page) -> None:
    page.get_by_role("tab", name="Gripper").click()
    saved = load_gripper(app.state.edited.source)
    undo = page.get_by_role("button", name="Undo")
    for _ in range(10):
        if app.state.edited.same_as(saved):
            break
        n = update_number(page)
        undo.click()
        wait_update(page, n)
    assert app.state.edited.same_as(saved)
    assert not app.history.can_undo
    page.get_by_label("Cup radius (mm)").wait_for()
    assert float(page.get_by_label("Cup radius (mm)").input_value()) == \
        saved.cup(app.editor.cup.value).radius_mm
    np.testing.assert_allclose(app.design.view.controls["c"].position[:2],
                               (saved.cup("c").x_mm / 1000, saved.cup("c").y_mm / 1000))


def test_compare_view_png_and_presentation_layout(app, page, tmp_path) -> None:
    import cv2

    page.get_by_role("tab", name="Compare").click()
    page.get_by_text("Objects reached %").first.wait_for()
    with page.expect_download() as dl:
        page.get_by_role("button", name="Save view as PNG").click()
    png = tmp_path / "view.png"
    dl.value.save_as(png)
    img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    cam = next(iter(app.server.get_clients().values())).camera
    assert img is not None and img.shape[:2] == (cam.image_height, cam.image_width)
    assert float(img[..., :3].std()) > 10, "the exported view is blank"
    width = page.locator("canvas").first.bounding_box()["width"]
    box = page.get_by_label("Presentation layout")
    assert not box.is_checked()
    # a click, not check(): check() then waits to see the box checked, but the layout folds
    # the panel that holds it at once (seen once in the full suite); the canvas tells
    box.click()
    page.wait_for_function(
        f"() => document.querySelector('canvas').getBoundingClientRect().width > {width + 100}")
    assert app.design.view.visible is False
    app.compare.present.value = False  # the panel is folded: restore it from here
    page.wait_for_function(
        f"() => document.querySelector('canvas').getBoundingClientRect().width < {width + 20}")
