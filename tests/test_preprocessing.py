"""Depth pre-processing: range check, hole filling, outlier removal, large holes."""

from __future__ import annotations

import numpy as np
import pytest

from studio.errors import StudioError
from studio.preprocessing import (
    SPARSE_DEPTH_SHARE, PreprocessParams, coverage_note, fill_holes, find_outliers,
    large_hole_mask, preprocess_depth, valid_depth_mask,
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


def test_mostly_unmeasured_depth_is_reported_with_its_share():
    d = ramp(120, 160)
    assert coverage_note(preprocess_depth(d)) is None
    sparse = d.copy()
    sparse[:, :100] = 0.0  # 62 % of the columns out of range: one large hole
    note = coverage_note(preprocess_depth(sparse))
    assert note is not None and "62%" in note and "did not see" in note
    few = d.copy()
    few[:, : int(0.3 * 160)] = 0.0  # 30 %: below the warning's share
    assert 0.3 < SPARSE_DEPTH_SHARE and coverage_note(preprocess_depth(few)) is None


def test_real_scenes_preprocess(real_scenes):
    from studio.scene_io import load_scene

    for p in real_scenes:
        s = load_scene(p)
        out = preprocess_depth(s.depth_m)
        assert np.isfinite(out.depth_m).all() and (out.depth_m > 0).all()
        raw_valid = s.depth_m > 0
        assert out.measured.sum() >= 0.9 * raw_valid.sum(), p.name  # outliers are rare
        assert out.depth_m.max() < 3 * out.working_depth_m + 1e-6, p.name  # spikes are gone
        # the apc_* depth, registered to the colour image, is 72-74 % holes; the others <= 38 %
        assert (coverage_note(out) is not None) == p.name.startswith("apc_"), p.name


# --- the hole filling against the per-pixel reference (tests/reference_geometry.py) ---
# Same float32 operations in the same order: agreement to 1e-6 m (identical on x86-64).

@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (5, 7), (64, 80), (480, 640)])
@pytest.mark.parametrize("missing", [0.0, 0.3, 0.95])
def test_fill_holes_equals_reference(shape, missing):
    from tests import reference_geometry as ref

    rng = np.random.default_rng(int(missing * 100) + shape[0] + shape[1])
    d = (0.5 + rng.random(shape)).astype(np.float32)
    valid = rng.random(shape) >= missing
    valid.flat[0] = True
    for depth in (np.where(valid, d, 0), np.where(valid, d, 0).astype(np.float64)):
        out = fill_holes(depth, valid)
        assert out.dtype == np.float32
        np.testing.assert_allclose(out, ref.fill_holes(depth, valid), rtol=0, atol=1e-6)


def test_preprocess_of_real_scenes_equals_reference_fill():
    """The whole pre-processing of every real scene at 1280x800 gives the reference's depth."""
    from studio.scene_io import load_scene
    from tests import reference_geometry as ref
    from tests.conftest import real_scene_dirs

    dirs = real_scene_dirs()
    if not dirs:
        pytest.skip("no real scenes in ../shared/real_scenes")
    for path in dirs:
        sc = load_scene(path).resized(1280, 800)
        p = PreprocessParams()
        out = preprocess_depth(sc.depth_m, p)
        in_range = valid_depth_mask(sc.depth_m, p)
        d = np.where(in_range, sc.depth_m, 0).astype(np.float32)
        outliers = find_outliers(d, ref.fill_holes(d, in_range), in_range, p)
        measured = in_range & ~outliers
        np.testing.assert_array_equal(out.measured, measured, err_msg=path.name)
        np.testing.assert_allclose(out.depth_m, ref.fill_holes(np.where(measured, d, 0), measured),
                                   rtol=0, atol=1e-6, err_msg=path.name)
