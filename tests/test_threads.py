"""OpenBLAS thread pools during a detection (studio.threads)."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info

from studio.threads import blas_single_threaded, single_threaded_blas


def _blas_threads() -> list[int]:
    """Threads of every loaded BLAS library."""
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_blas_runs_on_one_thread_inside_and_is_restored_after():
    before = _blas_threads()
    assert before, "numpy's OpenBLAS should be loaded"
    with single_threaded_blas():
        assert _blas_threads() == [1] * len(before)
        with single_threaded_blas():  # nested (detect -> prepare) keeps it
            assert set(_blas_threads()) == {1}
        assert set(_blas_threads()) == {1}
        a = np.random.default_rng(0).random((64, 64))
        assert np.allclose(a @ np.linalg.inv(a), np.eye(64), atol=1e-6)
    assert _blas_threads() == before


def test_the_decorator_limits_the_call_and_passes_results_and_errors_through():
    seen = []

    @blas_single_threaded
    def work(x: int) -> int:
        seen.append(_blas_threads())
        if x < 0:
            raise ValueError("negative")
        return 2 * x

    before = _blas_threads()
    assert work(3) == 6 and set(seen[0]) == {1}
    try:
        work(-1)
    except ValueError:
        pass
    assert _blas_threads() == before


def test_a_detection_restores_the_callers_blas_threads(tmp_path):
    from studio.pipeline import detect
    from tests.conftest import REPO

    before = _blas_threads()
    scene = next(p for p in sorted((REPO / "sample_scenes").iterdir()) if p.is_dir())
    det = detect(scene, quality="analytic", top_k=3)
    assert det.grasps and _blas_threads() == before
