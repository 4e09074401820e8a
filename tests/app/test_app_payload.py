"""Payload in the dashboard (issue 31): the Grasps tab's 'holds X kg (needs Y)', its payload
field (``payload_kg``), the Probe tab's payload line and the Coverage tab's Lifts column. The
browser test reads all three tabs in Chromium."""

from __future__ import annotations

import re

import pytest

from studio.coverage import ALL_GROUPS, LIFTS_LABEL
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


def test_coverage_tab_counts_what_the_asked_payload_lifts(app) -> None:
    cov = app.coverage
    assert cov.wait(app.state.generation, 60.0)
    assert {r.lifts for r in cov.rows} == {None} and "none asked for" in cov.note.content
    lines = cov.table.content.splitlines()
    assert lines[0].endswith("| Lifts % |") and all(ln.endswith("| - |") for ln in lines[2:])
    app.inspector.payload_kg.value = 2.5
    settle(app)
    assert cov.wait(app.state.generation, 60.0)
    assert all(r.lifts is not None and 0.0 <= r.lifts <= r.objects for r in cov.rows)
    single = next(r for r in cov.rows if r.gripper == "single-cup")
    assert single.lifts == 0.0 and "(2.5 kg)" in cov.note.content
    app.inspector.payload_kg.value = 0.0
    settle(app)
    assert cov.wait(app.state.generation, 60.0) and {r.lifts for r in cov.rows} == {None}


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
def test_payload_in_the_grasps_probe_and_coverage_tabs_in_a_browser(tmp_path) -> None:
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
        # the Coverage tab's Lifts column: objects reached by a grasp estimated to hold 2.5 kg
        assert app.coverage.wait(app.state.generation, 120.0)
        rows = {r.gripper: r for r in app.coverage.rows if r.group == ALL_GROUPS}
        assert rows["linear-3cup"].lifts > 0 and rows["single-cup"].lifts == 0.0
        page.get_by_role("tab", name="Coverage").click()
        page.wait_for_function("() => document.body.innerText.includes('(2.5 kg)')")
        table = page.locator("table", has_text="Lifts %").first.inner_text()
        lines = [ln.split("\t") for ln in table.splitlines()]
        assert lines[0][-1].strip() == "Lifts %", table
        shown = {c[0].strip(): c[-1].strip() for c in lines[1:] if c[1].strip() == ALL_GROUPS}
        assert shown["linear-3cup"] == f"{rows['linear-3cup'].lifts:.1f}", table
        assert shown["single-cup"] == "0.0", table  # one 20 mm cup holds 0.87 kg at most
        page.locator(".js-plotly-plot .legendtext", has_text="Lifts %").first.wait_for()
        legend = page.eval_on_selector_all(".js-plotly-plot .legendtext",
                                           "els => els.map(e => e.textContent)")
        assert LIFTS_LABEL in legend and "linear-3cup" in legend, legend
