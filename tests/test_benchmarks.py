"""`studio bench matching` runs both paths on the same inputs and reports the figures."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np

import pytest

from studio.benchmarks import synthetic_inputs
from tests.conftest import REPO


def test_synthetic_inputs_are_valid_and_deterministic():
    q, n = synthetic_inputs(320, 200, seed=1)
    assert q.shape == (200, 320) and n.shape == (200, 320, 3)
    assert 0 <= q.min() and q.max() <= 1 and q.std() > 0.05
    assert 0.05 < (q == 0).mean() < 0.6  # background blocks and graspable blocks
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-5)
    q2, _ = synthetic_inputs(320, 200, seed=1)
    assert np.array_equal(q, q2)


@pytest.mark.slow
def test_bench_matching_json_last_line():
    r = subprocess.run([sys.executable, "-m", "studio", "bench", "matching", "--width", "160",
                        "--height", "100", "--px-per-mm", "0.5", "--repeats", "2", "--json"],
                       capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert {"fast_ms", "reference_ms", "max_abs_diff", "peak_rss_mb"} <= set(res)
    assert res["max_abs_diff"] <= 1e-4 and res["argmax_agreement"] > 0.99
    assert res["channels"] == 4 * 36 and res["footprints"] == 4
    assert res["fast_ms"] > 0 and res["peak_rss_mb"] > res["baseline_rss_mb"] > 0
    assert "fast path: median" in r.stdout and "speed-up x" in r.stdout  # the readable summary
    assert res["fast_cpu_ms"] > 0


@pytest.mark.slow
def test_bench_collision_json_last_line():
    r = subprocess.run([sys.executable, "-m", "studio", "bench", "collision", "--candidates",
                        "30", "--repeats", "2", "--json"],
                       capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["candidates"] == 30 and res["width"] == 640 and res["height"] == 480
    assert res["fast_ms"] > 0 and res["dense_reference_ms"] > res["fast_ms"]
    assert 0.8 <= res["decision_agreement"] <= 1.0
    assert 0 <= res["colliding"] <= 30
    assert 1 <= res["ray_check_grasps"] <= 20 and res["ray_check_ms_per_grasp"] > 0
    assert 0 <= res["ray_check_rejected"] <= res["ray_check_grasps"]
    assert "collision check: 30 candidates at 640x480 in" in r.stdout


@pytest.mark.slow
def test_bench_detect_json_last_line(tmp_path):
    from studio.scene_io import save_scene
    from tests.conftest import box_scene

    scene = save_scene(box_scene(), tmp_path / "box")
    r = subprocess.run([sys.executable, "-m", "studio", "bench", "detect", str(scene),
                        "--repeats", "1", "--cold-runs", "1", "--backends", "eager",
                        "--quality", "network", "--precision", "fp32", "--json"],
                       capture_output=True, text=True, cwd=REPO, timeout=900)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["cold_s"] > 0 and set(res["warm_ms"]) == {"640x480", "1280x800"}
    for size in ("640x480", "1280x800"):
        assert set(res["stages_ms"][size]) == {"preprocess", "geometry", "workspace", "quality",
                                               "matching", "poses"}
        assert res["ratio_to_paper"][size] == res["warm_ms"][size] / 628.0
    assert res["paper_ms"] == 628.0 and isinstance(res["amx_bf16"], bool)
    assert res["cpu_capability"]["vector"] in ("AMX", "AVX-512", "AVX2", "baseline")
    assert res["cpu_capability"]["bf16"] == res["amx_bf16"] and res["precision"] == "fp32"
    assert res["quality"] == "network" and res["quality_source"] == "network"
    assert res["import_torch_s"] > 0 and len(res["import_torch_runs_s"]) == 1
    assert res["cold_minus_import_torch_s"] == res["cold_s"] - res["import_torch_s"]
    assert "python -c 'import torch'" in r.stdout and "network precision" in r.stdout
    assert res["cold_cpu_s"] > 0 and set(res["warm_cpu_ms"]) == {"640x480", "1280x800"}
    assert all(v > 0 for v in res["warm_cpu_ms"].values())
    assert res["by_backend"]["eager"]["cold_s"] > 0 and "cpu" in res["machine"]
    assert "detect cold start" in r.stdout and "the paper's 628 ms" in r.stdout
    bad = subprocess.run([sys.executable, "-m", "studio", "bench", "detect", "--backends", "gpu"],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert bad.returncode == 2 and "unknown backend" in bad.stderr


@pytest.mark.slow
def test_bench_inference_without_json_prints_a_readable_summary():
    r = subprocess.run([sys.executable, "-m", "studio", "bench", "inference", "--repeats", "1"],
                       capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines and not lines[-1].startswith("{")  # no JSON without --json
    assert re.search(r"640x480 median \d+ ms \(min \d+\), 1280x800 median \d+ ms", r.stdout), \
        r.stdout


def test_cpu_capability_names_the_widest_vector_unit(monkeypatch):
    import studio.machine as machine

    for flags, vector, bf16 in ((set(), "baseline", False), ({"avx2", "fma"}, "AVX2", False),
                                ({"avx2", "avx512f", "avx512_bf16"}, "AVX-512", True),
                                ({"avx2", "avx512f", "amx_tile", "amx_bf16"}, "AMX", True)):
        monkeypatch.setattr(machine, "cpu_flags", lambda f=flags: frozenset(f))
        cap = machine.cpu_capability()
        assert (cap["vector"], cap["bf16"]) == (vector, bf16), flags
        assert set(cap["flags"]) <= flags and isinstance(cap["torch"], str)
