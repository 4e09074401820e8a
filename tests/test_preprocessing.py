"""Depth pre-processing: range check, hole filling, outlier removal, large holes."""

from __future__ import annotations

import numpy as np
import pytest

from studio.errors import StudioError
from studio.preprocessing import (
    PreprocessParams, fill_holes, find_outliers, large_hole_mask, preprocess_depth,
    valid_depth_mask,
)


def ramp(h=64, w=80):
    """A tilted plane: depth grows linearly with the column (metres)."""
    return (1.0 + 0.002 * np.arange(w, dtype=np.float32))[None, :].repeat(h, 0)


def test_fill_keeps_valid_pixels_and_fills_a_hole_on_a_ramp():
    d = ramp()
    valid = np.ones_like(d, bool)
    valid[20:30, 30:45] = False
    filled = fill_holes(np.where(valid, d, 0), valid)
    np.testing.assert_array_equal(filled[valid], d[valid])
    # the hole is filled with values between its rim's depths, close to the true plane
    assert np.all(filled[~valid] >= d[~valid].min() - 0.01)
    assert np.abs(filled[~valid] - d[~valid]).max() < 0.02


def test_fill_regular_pattern_of_holes_like_the_apc_scenes():
    d = ramp(96, 96)
    valid = np.ones_like(d, bool)
    valid[::5, :] = False
    valid[:, ::6] = False
    filled = fill_holes(np.where(valid, d, 0), valid)
    assert np.abs(filled - d).max() < 0.005


def test_fill_requires_some_measurement():
    with pytest.raises(StudioError):
        fill_holes(np.zeros((4, 4), np.float32), np.zeros((4, 4), bool))


def test_spikes_and_flying_pixels_are_removed():
    d = ramp()
    d[10, 10] = 47.0          # a spike of tens of metres (range check)
    d[40, 40] = d[40, 40] - 0.2   # a flying pixel 20 cm in front of the plane (outlier test)
    d[5, 70] = np.nan
    d[6, 70] = np.inf
    out = preprocess_depth(d)
    for v, u in [(10, 10), (40, 40), (5, 70), (6, 70)]:
        assert not out.measured[v, u]
        assert abs(out.depth_m[v, u] - ramp()[v, u]) < 0.01
    assert out.outliers[10, 10] and out.outliers[40, 40]
    assert out.measured.sum() == d.size - 4
    assert np.isfinite(out.depth_m).all() and (out.depth_m > 0).all()


def test_outlier_tolerance_follows_params():
    d = ramp()
    d[30, 30] -= 0.012
    filled = fill_holes(d, np.ones_like(d, bool))
    loose = find_outliers(d, filled, np.ones_like(d, bool), PreprocessParams(outlier_abs_m=0.015))
    tight = find_outliers(d, filled, np.ones_like(d, bool), PreprocessParams(outlier_abs_m=0.005,
                                                                             outlier_rel=0.001))
    assert not loose[30, 30] and tight[30, 30]


def test_valid_mask_range():
    d = np.array([[0.0, 0.03, 0.5, 0.6, 50.0]], np.float32)
    assert valid_depth_mask(d).tolist() == [[False, False, True, True, False]]


def test_large_hole_mask_ignores_thin_lines():
    m = np.ones((40, 40), bool)
    m[10, :] = False          # a one-pixel line of holes
    m[20:32, 20:32] = False   # a 12x12 hole
    big = large_hole_mask(m, 3)
    assert not big[10].any()
    assert big[22:30, 22:30].all()


def test_all_invalid_depth_is_a_clear_error():
    with pytest.raises(StudioError, match="no valid measurement"):
        preprocess_depth(np.zeros((10, 10), np.float32))


def test_working_depth_is_median_of_measured():
    d = ramp()
    assert preprocess_depth(d).working_depth_m == pytest.approx(float(np.median(d)), rel=1e-6)


def test_real_scenes_preprocess(real_scenes):
    from studio.scene_io import load_scene

    for p in real_scenes:
        s = load_scene(p)
        out = preprocess_depth(s.depth_m)
        assert np.isfinite(out.depth_m).all() and (out.depth_m > 0).all()
        raw_valid = s.depth_m > 0
        assert out.measured.sum() >= 0.9 * raw_valid.sum(), p.name  # outliers are rare
        assert out.depth_m.max() < 3 * out.working_depth_m + 1e-6, p.name  # spikes are gone
