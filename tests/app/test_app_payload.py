"""Payload in the dashboard (issue 31): the Grasps tab's 'holds X kg (needs Y)', its payload
field (``payload_kg``), and the Probe tab's payload line. The browser test reads both tabs in
Chromium."""

from __future__ import annotations

import re

import pytest

from tests.app.test_app_server import settle

HOLDS_RE = re.compile(r"holds (\d+\.\d) kg")


def test_grasps_tab_shows_the_payload_and_asks_for_a_mass(app) -> None:
    text = app.inspector.text.content
    m = HOLDS_RE.search(text)
    assert m and "| payload terms | sealed cups" in text
    kg = app.state.good.grasps[0].payload.max_kg
    assert float(m.group(1)) == pytest.approx(kg, abs=0.05)
    app.inspector.payload_kg.value = 3.0
    settle(app)
    assert app.state.params.payload_kg == 3.0
    assert "(needs 3.0)" in app.inspector.text.content
    holds = [g.payload.max_kg >= 3.0 for g in app.state.good.grasps]
    assert holds == sorted(holds, reverse=True)  # those that hold 3 kg first
    app.inspector.payload_kg.value = 0.0
    settle(app)
    assert app.state.params.payload_kg is None and "needs" not in app.inspector.text.content


def test_probe_tab_shows_what_the_grasp_there_would_hold(app) -> None:
    g = app.state.good.grasps[0]
    p = app.probe_panel.probe_pixel(*g.pixel)
    assert p.payload is not None and p.payload.max_kg == pytest.approx(g.payload.max_kg)
    assert "**Payload:** holds" in app.probe_panel.text.content
    u, v = g.pixel
    off = app.probe_panel.probe_pixel(u + 3, v + 2)  # not a grasp: computed for the probe
    assert off.grasp_rank is None and off.payload is not None


@pytest.mark.browser
@pytest.mark.slow
def test_payload_in_the_grasps_and_probe_tabs_in_a_browser(tmp_path) -> None:
    from tests.app.browser_app import app_on_bin, set_number, tab_on, update_number, wait_update

    with app_on_bin(tmp_path) as app, tab_on(app) as page:
        page.get_by_role("tab", name="Grasps").click()
        page.wait_for_function("() => /holds \\d+\\.\\d kg/.test(document.body.innerText)")
        n = update_number(page)
        set_number(page, "Payload to hold (kg)", "2.5")
        wait_update(page, n)
        page.wait_for_function("() => document.body.innerText.includes('(needs 2.5)')")
        assert app.state.params.payload_kg == 2.5
        g = app.state.good.grasps[0]
        page.get_by_role("tab", name="Probe").click()
        app.probe_panel.probe_pixel(*g.pixel)  # what a click on the grasp's point calls
        page.wait_for_function("() => document.body.innerText.includes('Payload:')")
        body = page.inner_text("body")
        assert re.search(r"Payload:\s*holds \d+\.\d kg \(needs 2\.5\)", body), body[-800:]
