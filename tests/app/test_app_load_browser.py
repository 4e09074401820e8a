"""Load: several browser clients on one ``studio serve`` at once (headless Chromium pages).

Four pages connect to one server; an edit in one shows up in all of them; two pages editing
the same field at once end in one consistent state, in every page and in the saved file; the
server stays responsive. Times are printed per client. The scene is a small generated bin
(128x96, 12k points) so that four software-WebGL pages fit on a 2-core machine: one GPU process
draws all four, about 1 s per frame of 43k points.
"""

from __future__ import annotations

import time

import pytest

from studio.footprints import load_gripper
from tests import serving
from tests.app.browser_app import set_number

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CLIENTS = 4
#: Smaller than the other browser tests: four pages render software WebGL at once on 2 cores.
VIEWPORT = {"width": 760, "height": 480}
UPDATE_JS = "() => { const m = /update #(\\d+)/.exec(document.body.innerText); " \
            "return m ? Number(m[1]) : -1; }"


@pytest.fixture(scope="module")
def served_small(tmp_path_factory: pytest.TempPathFactory):
    """``studio serve`` on a free port with a 128x96 bin; yields (url, footprint folder)."""
    with serving.served_demo(tmp_path_factory.mktemp("load"), "small-bin", (128, 96),
                             ["--quality", "analytic"]) as served:
        yield served


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium whose background pages are not throttled (all four are 'visible')."""
    with serving.chromium(["--disable-background-timer-throttling",
                           "--disable-renderer-backgrounding",
                           "--disable-backgrounding-occluded-windows"]) as b:
        yield b


def _updates(pages) -> list[int]:
    """The update counter shown by each page."""
    return [p.evaluate(UPDATE_JS) for p in pages]


def _time_to_update(pages, before: int, timeout_s: float = 120.0) -> list[float]:
    """Seconds until each page shows an update number above ``before`` (polled round-robin)."""
    t0 = time.perf_counter()
    done: dict[int, float] = {}
    while len(done) < len(pages) and time.perf_counter() - t0 < timeout_s:
        for i, p in enumerate(pages):
            if i not in done and p.evaluate(UPDATE_JS) > before:
                done[i] = time.perf_counter() - t0
        time.sleep(0.02)
    assert len(done) == len(pages), f"pages {sorted(set(range(len(pages))) - set(done))} " \
                                    f"did not update within {timeout_s} s"
    return [done[i] for i in range(len(pages))]


def _settled(pages, timeout_s: float = 120.0) -> int:
    """Wait until every page shows the same update number for a second; return it."""
    t_end = time.monotonic() + timeout_s
    last, since = None, time.monotonic()
    while time.monotonic() < t_end:
        now = _updates(pages)
        if len(set(now)) == 1 and now == last and time.monotonic() - since > 1.0:
            return now[0]
        if now != last:
            last, since = now, time.monotonic()
        time.sleep(0.1)
    pytest.fail(f"pages never agreed on an update: {last}")


def test_four_clients_at_once(served_small, browser, capsys) -> None:
    url, lib = served_small
    t0 = time.perf_counter()
    pages, connect_s = [], []
    for _ in range(CLIENTS):
        t = time.perf_counter()
        pages.append(serving.open_dashboard(browser, url, VIEWPORT))
        connect_s.append(time.perf_counter() - t)
    try:
        for p in pages:
            p.get_by_role("tab", name="Gripper").click(force=True)
        base = _settled(pages)

        # 1. an edit in one page shows up in all of them
        set_number(pages[0], "Cup radius (mm)", "15")
        one_edit = _time_to_update(pages, base)
        _settled(pages)
        assert {p.get_by_label("Cup radius (mm)").input_value() for p in pages} == {"15"}

        # 2. two pages editing the same field at once: one consistent outcome everywhere
        before = _settled(pages)
        set_number(pages[1], "Cup radius (mm)", "17")
        set_number(pages[2], "Cup radius (mm)", "19")
        set_number(pages[1], "Cup x (mm)", "-55")
        concurrent = _time_to_update(pages, before)
        final = _settled(pages)
        radii = {p.get_by_label("Cup radius (mm)").input_value() for p in pages}
        xs = {p.get_by_label("Cup x (mm)").input_value() for p in pages}
        assert len(radii) == 1 and radii <= {"17", "19"} and xs == {"-55"}, (radii, xs)
        pages[3].get_by_text("Save to library", exact=True).click(force=True)
        saved, bak = lib / "linear-3cup.yaml", lib / "linear-3cup.yaml.bak"
        deadline = time.monotonic() + 60
        # the backup lands first, the new file after it: wait until the file differs from it
        while time.monotonic() < deadline and not (
                bak.exists() and saved.read_bytes() != bak.read_bytes()):
            time.sleep(0.1)
        cup = load_gripper(saved).cup("a")
        assert cup.radius_mm == float(radii.pop()) and cup.x_mm == -55.0  # file == every page
        load_gripper(bak)

        # 3. still responsive: an edit from the last page reaches all pages
        set_number(pages[3], "Cup radius (mm)", "12")
        last_edit = _time_to_update(pages, final)
        total = time.perf_counter() - t0
    finally:
        for p in pages:
            p.close()
    with capsys.disabled():
        print(f"\nload: {CLIENTS} clients; connect s {[round(x, 1) for x in connect_s]}; "
              f"edit -> update in every client s {[round(x, 2) for x in one_edit]}; "
              f"two pages editing at once -> s {[round(x, 2) for x in concurrent]}; "
              f"after save s {[round(x, 2) for x in last_edit]}; total {total:.0f} s")
    # a liveness bound (a stalled server never updates every page); the latency itself is the
    # printed figure: 1-3 s alone, 12.5 s once inside the full suite on a slow, loaded day
    assert max(one_edit + last_edit) < 30.0
