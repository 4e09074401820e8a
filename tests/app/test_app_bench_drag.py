"""``studio bench dashboard`` end to end on a small generated bin: the figures are there and
measured (edits, handle drags, coverage refreshes)."""

from __future__ import annotations

import math

import pytest

from studio.app.bench import bench_dashboard
from studio.app.demo_scene import write_demo_scene

pytestmark = pytest.mark.slow


def test_bench_dashboard_reports_drag_and_coverage_figures(tmp_path) -> None:
    scene = write_demo_scene(tmp_path / "bin", 200, 150, seed=3)
    res = bench_dashboard([scene], edits=4, max_side_px=200)
    assert res["edits"] == 4 and res["drag_edits"] == 10
    for key in ("median_ms", "param_median_ms", "drag_median_ms", "drag_p90_ms"):
        assert math.isfinite(res[key]) and res[key] > 0, key
    assert res["drag_p90_ms"] >= res["drag_median_ms"]
    assert len(res["coverage_refresh_s"]) == 3
    assert all(0 < s < 120 for s in res["coverage_refresh_s"])
    assert res["coverage_refresh_max_s"] == max(res["coverage_refresh_s"])
