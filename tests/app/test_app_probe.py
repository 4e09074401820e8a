"""The Probe tab's logic on the real app (viser server, no browser): probing a pixel, a ray,
and the probe following an edit."""

from __future__ import annotations

import time

import numpy as np
import pytest

from studio.errors import StudioError


def test_probe_pixel_shows_the_breakdown_and_draws_the_footprint(app) -> None:
    g = app.state.good.grasps[0]
    p = app.probe_panel.probe_pixel(*g.pixel)
    assert p.grasp_rank == 0
    assert "This is grasp #1." in app.probe_panel.text.content
    assert "| footprint | yaw | score | A | F_Std | penalty |" in app.probe_panel.text.content
    assert app.view.instance_owners("/probe/cups").size == len(g.cups)
    assert (app.probe_panel.u.value, app.probe_panel.v.value) == tuple(g.pixel)


def test_probe_ray_finds_the_clicked_point(app) -> None:
    g = app.state.good.grasps[1]
    target = np.asarray(g.position)
    origin = target + np.array([0.0, -0.1, -0.4])
    p = app.probe_panel.probe_ray(origin, target - origin)
    assert np.linalg.norm(np.asarray(p.point_m) - target) < 0.01
    with pytest.raises(StudioError, match="hit no point"):
        app.probe_panel.probe_ray(np.zeros(3), np.array([0.0, 0.0, -1.0]))


def test_the_probe_follows_an_edit(app) -> None:
    g = app.state.good.grasps[0]
    u, v = g.pixel
    before = app.probe_panel.probe_pixel(u + 2, v + 2)
    app.editor.radius.value = float(app.editor.radius.value) + 4.0  # as a browser edit does
    assert app.wait_ready(60.0, warm=False)
    scores = [f.score for f in before.footprints]
    for _ in range(200):  # the probe is re-run just after each result is published
        after = app.probe_panel.last
        if [f.score for f in after.footprints] != scores:
            break
        time.sleep(0.05)
    assert after.pixel == (u + 2, v + 2)
    assert [f.score for f in after.footprints] != scores, "the probe did not follow the edit"


def test_probe_on_click_registers_and_removes_the_scene_click(app) -> None:
    def registered() -> list:
        return [e.callback for e in app.server.scene._scene_pointer_cb]  # noqa: SLF001

    app.probe_panel.clicks.value = True
    assert registered() == [app.probe_panel._clicked]
    app.probe_panel.clicks.value = False
    assert registered() == []
