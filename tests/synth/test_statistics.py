"""Sensor statistics: hand-worked values on synthetic arrays, then the real scenes."""

from __future__ import annotations

import numpy as np
import pytest

from studio.synth.statistics import (DepthStatistics, depth_statistics, local_plane_residual_mm,
                                     scene_statistics, statistics_table)

from .conftest import real_scene_dirs


def _tilted_plane(h: int = 120, w: int = 160) -> np.ndarray:
    """Depth (m) of a plane tilted in both image directions, about 1 m away."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return (1.0 + 0.0004 * u - 0.0003 * v).astype(np.float64)


class TestLocalPlaneResidual:
    def test_noise_free_plane_is_zero(self):
        res = local_plane_residual_mm(_tilted_plane())
        assert np.nanmax(res) < 1e-3

    def test_recovers_known_noise(self):
        rng = np.random.default_rng(0)
        depth = _tilted_plane() + rng.normal(0, 0.001, (120, 160))  # sigma = 1 mm
        res = local_plane_residual_mm(depth)
        assert np.nanmedian(res) == pytest.approx(1.0, rel=0.05)

    def test_with_holes(self):
        rng = np.random.default_rng(1)
        depth = _tilted_plane() + rng.normal(0, 0.002, (120, 160))
        depth[rng.uniform(size=depth.shape) < 0.4] = 0.0
        res = local_plane_residual_mm(depth)
        assert np.nanmedian(res) == pytest.approx(2.0, rel=0.08)

    def test_sparse_windows_are_nan(self):
        depth = np.zeros((20, 20))
        depth[10, 10] = 1.0
        assert np.isnan(local_plane_residual_mm(depth)).all()

    def test_window_must_be_odd(self):
        with pytest.raises(ValueError):
            local_plane_residual_mm(np.ones((10, 10)), window_px=4)


def test_coarse_over_fine_noise_tells_white_from_smooth_noise():
    """White noise: the 25 px and 7 px plane residuals agree (ratio about 1); the same noise
    blurred over 6 px (a ripple) nearly vanishes from the 7 px fit and shows at 25 px."""
    import cv2

    rng = np.random.default_rng(3)
    white = rng.normal(0, 0.001, (160, 200))
    s = depth_statistics(_tilted_plane(160, 200) + white)
    assert s.noise_ratio == pytest.approx(1.0, abs=0.1)
    ripple = cv2.GaussianBlur(white, (0, 0), 6)
    ripple *= 0.002 / ripple.std()
    r = depth_statistics(_tilted_plane(160, 200) + 0.0005 * rng.standard_normal((160, 200))
                         + ripple)
    assert r.noise_ratio > 1.8


def test_hole_and_spike_fractions():
    depth = np.full((100, 100), 1.0, np.float32)
    depth[:25] = 0.0  # 25 % holes
    depth[60, 10:70:10] = 5.0  # 6 isolated spikes
    s = depth_statistics(depth, name="hand")
    assert s.hole_fraction == pytest.approx(0.25)
    assert s.spike_fraction == pytest.approx(6 / 7500)
    assert s.median_depth_m == pytest.approx(1.0)
    assert s.noise_mm < 1e-3


def test_table_has_a_row_per_scene():
    rows = [depth_statistics(np.full((30, 40), 1.0), name=f"s{i}", camera="cam") for i in range(3)]
    table = statistics_table(rows)
    lines = table.strip().splitlines()
    assert len(lines) == 2 + 3
    assert lines[2].startswith("| s0 | cam | 40x30 | 1.000 | 0.0 % |")


@pytest.fixture(scope="module")
def stats() -> dict[str, DepthStatistics]:
    """Statistics of every real scene, by folder name."""
    return {p.name: scene_statistics(p) for p in real_scene_dirs()}


@pytest.mark.skipif(not real_scene_dirs(), reason="real scenes not available")
class TestRealScenes:
    @pytest.mark.slow
    def test_hole_fractions_match_the_readme(self, stats):
        # README: apc ~73 % holes (colour-aligned pattern), arc_test-image ~24 %.
        for name, s in stats.items():
            if name.startswith("apc_shelf"):
                assert 0.65 < s.hole_fraction < 0.8
        if "arc_test-image" in stats:
            assert stats["arc_test-image"].hole_fraction == pytest.approx(0.24, abs=0.02)

    def test_noise_is_sub_millimetre(self, stats):
        for s in stats.values():
            assert 0.1 < s.noise_mm < 1.5

    def test_real_noise_is_spatially_correlated(self, stats):
        """Every real camera here: coarse/fine noise 1.5-6 (the synthetic sensors: 1.0-1.4)."""
        for s in stats.values():
            assert 1.5 < s.noise_ratio < 6.0, (s.name, s.noise_ratio)

    def test_backgrounds_are_measured(self, stats):
        for name, s in stats.items():
            if name.startswith("arc_"):
                assert s.background_hole_fraction is not None
                assert s.background_noise_mm is not None and s.background_noise_mm < 1.0
