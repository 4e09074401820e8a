"""The real thing: ``python -m studio serve`` in a subprocess, driven by headless Chromium.

Chromium is Debian's /usr/bin/chromium (installed by .ci/run), driven by the playwright
package; ``playwright install`` is never needed. The scene is a generated 320x240 bin (77k
points) because software WebGL is slow. The server uses the eager matching backend (same
maths as the compiled one, without its multi-second first-start compilation).
Set STUDIO_DOCS_SCREENSHOT=1 to also write the screenshot to docs/dashboard.png.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests import serving
from tests.library_fixture import FIRST_CUP_RADIUS_MM

pytestmark = [pytest.mark.browser, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
VIEWPORT = {"width": 1100, "height": 720}
UPDATE_RE = re.compile(r"update #(\d+)")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory):
    """``studio serve`` on a free port with a small scene; yields its URL."""
    root = tmp_path_factory.mktemp("served")
    with serving.served_demo(root, "demo-bin", (320, 240)) as (url, _):
        yield url


@pytest.fixture(scope="module")
def browser():
    """Headless Debian Chromium through playwright."""
    with serving.chromium() as b:
        yield b


@pytest.fixture(scope="module")
def page(served, browser):
    """One tab for the module: software WebGL compiles its shaders once (seconds) per tab."""
    pg = open_dashboard(browser, served)
    yield pg
    pg.close()


def open_dashboard(browser, url: str):
    """A new tab on the dashboard, connected and showing the first matching result."""
    page = serving.open_dashboard(browser, url, VIEWPORT)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')")
    return page


def update_number(page) -> int:
    """The update counter of the status line."""
    return int(UPDATE_RE.search(page.inner_text("body")).group(1))


def status_line(page) -> str:
    """The status text: grasp count, matching time, update counter."""
    text = page.inner_text("body")
    return next(line for line in text.splitlines() if "grasps ·" in line)


def test_page_connects_and_panels_are_there(served, page) -> None:
    assert served.startswith("http://127.0.0.1:") and page.url == served
    assert re.search(r"\d+ grasps · matching \d+ ms", status_line(page))
    for tab in ("Scene", "Gripper", "Grasps"):
        assert page.get_by_role("tab", name=tab).count() == 1
    for label in ("Q source", "Colour by", "Show normals"):
        assert page.get_by_label(label).count() >= 1, label
    for text in ("Grasps shown", "Upload scene (.zip)", "Download grasps (JSON)",
                 "Colour image", "Q heatmap", "O_Q (best score per pixel)", "Footprint overlay"):
        assert page.get_by_text(text, exact=True).count() >= 1, text
    page.get_by_role("tab", name="Gripper").click()
    for label in ("Cup radius (mm)", "Cup x (mm)", "Symmetry (deg)"):
        assert page.get_by_label(label).count() == 1, label
    for text in ("Activation groups", "Footprint preview", "Save to library",
                 "Download YAML"):
        assert page.get_by_text(text, exact=True).count() >= 1, text
    page.get_by_role("tab", name="Grasps").click()
    assert page.get_by_label("Selected grasp").count() == 1
    page.get_by_text("Grasp #1", exact=True).wait_for()


def _viewport_spread(png: bytes) -> tuple[float, int]:
    """(std of grey levels, number of distinct colours) of the 3D view part of a screenshot."""
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    view = img[:, : int(img.shape[1] * 0.6)]
    distinct = len(np.unique(view.reshape(-1, 3)[::7], axis=0))
    return float(cv2.cvtColor(view, cv2.COLOR_BGR2GRAY).std()), distinct


def test_screenshot_is_not_blank(page, tmp_path: Path) -> None:
    page.get_by_role("tab", name="Scene").click()
    notice = page.locator("#webgl-software-rendering .mantine-Notification-closeButton")
    if notice.count():  # viser's "software WebGL" notice: not part of the dashboard
        notice.first.click()
        notice.first.wait_for(state="detached")
    std, distinct, png = 0.0, 0, b""
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:  # the scene fades in after it arrives
        png = page.screenshot()
        std, distinct = _viewport_spread(png)
        if std > 20 and distinct > 200:
            break
        time.sleep(1.0)
    (tmp_path / "dashboard.png").write_bytes(png)
    assert std > 20 and distinct > 200, f"3D view looks blank: std {std:.1f}, {distinct} colours"
    if os.environ.get("STUDIO_DOCS_SCREENSHOT"):
        (REPO / "docs").mkdir(exist_ok=True)
        (REPO / "docs" / "dashboard.png").write_bytes(png)


def test_editing_a_cup_radius_changes_the_grasps(page) -> None:
    page.get_by_role("tab", name="Grasps").click()
    page.get_by_text("Grasp #1", exact=True).wait_for()
    inspector_before = page.locator("table").first.inner_text()
    status_before, n_before = status_line(page), update_number(page)
    page.get_by_role("tab", name="Gripper").click()
    radius = page.get_by_label("Cup radius (mm)")
    assert radius.input_value() == str(FIRST_CUP_RADIUS_MM)  # cup a of the first gripper
    radius.fill("20")
    radius.press("Enter")
    page.wait_for_function(
        f"() => {{ const m = /update #(\\d+)/.exec(document.body.innerText);"
        f" return m && Number(m[1]) > {n_before}; }}")
    assert status_line(page) != status_before
    page.get_by_role("tab", name="Grasps").click()
    page.get_by_text("Grasp #1", exact=True).wait_for()
    assert page.locator("table").first.inner_text() != inspector_before
