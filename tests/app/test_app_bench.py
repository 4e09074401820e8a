"""`studio bench dashboard`: a readable summary, and the JSON figures under their keys."""

from __future__ import annotations

import json
import re

import pytest

from studio.app.demo_scene import write_demo_scene
from studio.cli import main

pytestmark = pytest.mark.slow

#: The JSON keys of `studio bench dashboard --json` (README, Performance).
DASHBOARD_KEYS = {
    "median_ms", "p90_ms", "mean_ms", "min_ms", "max_ms", "matching_median_ms", "edits",
    "param_median_ms", "param_edits", "width", "height", "sizes", "scenes", "grippers",
    "footprints", "backend", "loadavg_before", "loadavg_after", "cpu_count", "threads",
    "drag_median_ms", "drag_p90_ms", "drag_edits", "coverage_refresh_s", "coverage_refresh_max_s",
}


def test_bench_dashboard_prints_a_summary_and_its_figures(tmp_path, capsys) -> None:
    scene = write_demo_scene(tmp_path / "bin", 160, 120)
    assert main(["bench", "dashboard", str(scene), "--edits", "4", "--max-side", "160",
                 "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    res = json.loads(out[-1])
    assert set(res) == DASHBOARD_KEYS
    assert res["edits"] == 4 and res["scenes"] == ["bin"] and (res["width"], res["height"]) == \
        (160, 120)
    assert 0 < res["min_ms"] <= res["median_ms"] <= res["max_ms"]
    summary = out[-2]
    assert re.search(r"cup-radius edit to update median \d+ ms, p90 \d+ ms \(4 edits at 160x120",
                     summary), summary
