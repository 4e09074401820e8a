"""Soak: 1500 random GUI edits (a fifth of them invalid) and scene switches on the real app.

Prints the figures (edits, recomputes published, expected and internal errors, memory) and
asserts: no internal error, no exception escaping a callback, no stalled worker, a published
final result, valid footprint files, and bounded memory growth.

Memory bound: RSS is measured after the warm-up (every scene, colour mode, debug and per-cup
mode once, 100 edits) and after a garbage collection and malloc_trim at each tenth of the run.
Measured on this project's 2-core machine (with a training job running beside it): this test
+28 MB (second half +8 to +11 MB) over 1500 edits; the same set-up over 6000 edits +23 MB
(337 -> 370 MB in the first fifth, then flat at 355-360 MB: second half +5.5 MB); `python -m
tools.soak --edits 8000` (then `studio bench soak`; 6 scenes at 320 px) +55 MB. So the growth
is caches filling (4 prepared scenes, per-gripper match results of a library that grows to 6
grippers, shared disc masks, allocator pools), not a leak. The bounds, total < 60 MB and second half < 20 MB, fail
for a leak of about 40 kB per edit, or of one kept result (~2 MB: maps and cloud) per
published recompute (~160 here).
"""

from __future__ import annotations

import json

import pytest

from tools.soak import main as soak_main, run_soak

pytestmark = pytest.mark.slow

EDITS = 1500


def test_soak_random_edits_and_scene_switches(app, capsys, record_property) -> None:
    res = run_soak(app, edits=EDITS, seed=0)
    for key in ("edits", "duration_s", "recomputes_published", "expected_errors",
                "internal_errors", "rss_start_mb", "rss_end_mb", "rss_growth_mb",
                "rss_growth_second_half_mb"):
        record_property(key, res[key])
    with capsys.disabled():
        print(f"\nsoak: {res['edits']} edits in {res['duration_s']:.0f} s "
              f"({res['scene_switches']} scene switches), {res['recomputes_published']} "
              f"recomputes published, {res['invalid_edits_made']} invalid edits made, "
              f"{res['expected_errors']} expected errors, {res['internal_errors']} internal "
              f"errors, {res['escaped_exceptions']} escaped; RSS {res['rss_start_mb']:.0f} -> "
              f"{res['rss_end_mb']:.0f} MB ({res['rss_growth_mb']:+.1f}, second half "
              f"{res['rss_growth_second_half_mb']:+.1f}), peak {res['rss_peak_mb']:.0f} MB, "
              f"load {res['loadavg']}")
        print("soak figures:", json.dumps({k: v for k, v in res.items() if k != "actions"}))
    assert res["internal_errors"] == 0, res["internal_messages"]
    assert res["escaped_exceptions"] == 0, res["escaped_messages"]
    assert res["stalled_waits"] == 0 and res["final_published"]
    assert res["files_valid"], res["file_problems"]
    assert res["recomputes_published"] >= 50 and res["scene_switches"] >= 30
    assert res["expected_errors"] >= res["invalid_edits_made"] * 0.9  # refused, with a notice
    assert res["rss_growth_mb"] < 60, res["rss_samples_mb"]
    assert res["rss_growth_second_half_mb"] < 20, res["rss_samples_mb"]


def test_bench_soak_command(tmp_path, capsys) -> None:
    """`python -m tools.soak` runs its own server and library copy; JSON figures on the last
    line."""
    from studio.app.demo_scene import write_demo_scene
    from studio.footprints import default_library_dir

    before = {p: p.read_bytes() for p in default_library_dir().rglob("*") if p.is_file()}
    scene = write_demo_scene(tmp_path / "bin", 160, 120)
    assert soak_main([str(scene), "--edits", "120", "--max-side", "160", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["edits"] == 120 and res["internal_errors"] == 0 and res["files_valid"]
    assert res["recomputes_published"] >= 3 and res["final_published"]
    # saves went to the temporary copy: the shipped library is untouched
    assert {p: p.read_bytes() for p in default_library_dir().rglob("*") if p.is_file()} == before
