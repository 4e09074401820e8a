"""Network input channels and the training dataset's crops and augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from studio.errors import StudioError
from studio.quality.dataset import (DEPTH_CLIP, QualityDataset, make_sample, network_input,
                                    reference_plane_depth)

from .conftest import boxes_scene


class TestNetworkInput:
    def test_channels_by_hand(self):
        depth = np.full((4, 6), 1.0, np.float32)
        depth[1, 1] = 0.9  # 10 cm nearer than the median -> +1
        depth[2, 2] = 2.0  # 1 m farther -> clipped to -DEPTH_CLIP
        measured = np.ones_like(depth, bool)
        gray = np.full((4, 6), 0.75, np.float32)
        s_std = np.zeros_like(depth)
        s_std[0, 0] = 1.0
        x = network_input(gray, depth, measured, s_std)
        assert x.shape == (3, 4, 6) and x.dtype == np.float32
        np.testing.assert_allclose(x[0], 0.5)
        assert x[1, 1, 1] == pytest.approx(1.0) and x[1, 0, 0] == pytest.approx(0.0)
        assert x[1, 2, 2] == pytest.approx(-DEPTH_CLIP)
        assert x[2, 0, 0] == 1.0 and x[2, 3, 5] == -1.0

    def test_depth_only_gray_is_mid_gray(self):
        depth = np.ones((4, 6), np.float32)
        x = network_input(None, depth, np.ones_like(depth, bool), np.zeros_like(depth))
        assert np.all(x[0] == 0)

    def test_reference_plane_from_measured_pixels_only(self):
        depth = np.full((2, 4), 1.0, np.float32)
        depth[0] = 0.5  # filled-in hole values must not move the median
        measured = np.ones_like(depth, bool)
        measured[0] = False
        x = network_input(None, depth, measured, np.zeros_like(depth))
        assert x[1, 1, 0] == pytest.approx(0.0) and x[1, 0, 0] == pytest.approx(3.0)

    def test_tilted_floor_is_removed(self):
        # A floor tilted by ~30 degrees (1/z affine in u, v) with a box 5 cm nearer than it:
        # the depth channel is 0 on the floor and +0.5 on the box, not a ramp over the image.
        h, w = 60, 80
        v, u = np.mgrid[0:h, 0:w]
        z_floor = 1.0 / (1.0 + 0.5 * (v / h) + 0.1 * (u / w))
        depth = z_floor.astype(np.float32).copy()
        depth[20:40, 30:50] -= 0.05
        x = network_input(None, depth, np.ones_like(depth, bool), np.zeros_like(depth))
        assert float(np.ptp(z_floor)) > 0.3  # the floor spans more than 30 cm of depth
        floor = np.ones_like(depth, bool)
        floor[18:42, 28:52] = False
        np.testing.assert_allclose(x[1][floor], 0.0, atol=1e-3)
        np.testing.assert_allclose(x[1][22:38, 32:48], 0.5, atol=1e-3)

    def test_reference_plane_falls_back_to_median(self):
        rng = np.random.default_rng(0)
        depth = rng.uniform(0.5, 2.0, (40, 40)).astype(np.float32)  # no plane anywhere
        ref = reference_plane_depth(depth, np.ones_like(depth, bool))
        np.testing.assert_allclose(ref, np.median(depth), rtol=1e-6)

    def test_shape_mismatch(self):
        with pytest.raises(StudioError, match="share one"):
            network_input(None, np.ones((2, 2)), np.ones((2, 3), bool), np.ones((2, 2)))


@pytest.fixture(scope="module")
def sample():
    s = make_sample(boxes_scene(w=160, h=128, boxes=((100, 80, 140, 110, 0.9),)))
    return s


class TestDataset:
    def test_centre_crop_without_augmentation(self, sample):
        ds = QualityDataset([sample], (64, 96), augment=False)
        x, lab, m = ds[0]
        assert x.shape == (3, 64, 96) and lab.shape == (1, 64, 96) and m.shape == (1, 64, 96)
        np.testing.assert_allclose(x.numpy(), sample.image[:, 32:96, 32:128].astype(np.float32))

    def test_augmented_crops_hold_objects_and_are_reproducible(self, sample):
        ds = QualityDataset([sample], (32, 32), augment=True, seed=1, scale_jitter=0.2)
        hits = 0
        for epoch in range(20):
            ds.set_epoch(epoch)
            x, lab, m = ds[0]
            assert x.shape == (3, 32, 32) and set(np.unique(m.numpy())) <= {0.0, 1.0}
            hits += bool(m.sum() > 0)
            again = ds[0]
            assert torch.equal(x, again[0]) and torch.equal(lab, again[1])
        assert hits == 20  # the crop always contains the (small, off-centre) box
        ds.set_epoch(0)
        a = ds[0][0]
        ds.set_epoch(1)
        assert not torch.equal(a, ds[0][0])

    def test_gray_dropout(self, sample):
        ds = QualityDataset([sample], (64, 96), augment=True, gray_dropout=1.0)
        assert torch.all(ds[0][0][0] == 0)
        ds = QualityDataset([sample], (64, 96), augment=True, gray_dropout=0.0)
        assert torch.any(ds[0][0][0] != 0)

    def test_crop_must_fit_and_be_multiple_of_32(self, sample):
        with pytest.raises(StudioError, match="multiple of 32"):
            QualityDataset([sample], (50, 64), augment=False)
        with pytest.raises(StudioError, match="smaller than the training crop"):
            QualityDataset([sample], (160, 192), augment=False)

    def test_height_scale_keeps_the_reference_plane(self, sample):
        # No flips matter here: compare the multiset of values. Heights scale by one factor,
        # the floor (0) stays 0.
        base = QualityDataset([sample], (128, 160), augment=False)[0][0][1].numpy()
        ds = QualityDataset([sample], (128, 160), augment=True, height_scale=0.3)
        for epoch in range(5):
            ds.set_epoch(epoch)
            d = ds[0][0][1].numpy()
            assert np.isclose(d, 0, atol=1e-3).sum() == np.isclose(base, 0, atol=1e-3).sum()
            f = d.max() / base.max()
            assert 0.3 - 1e-6 <= f <= 0.3 ** -0.25 + 1e-6
            np.testing.assert_allclose(np.sort(d.ravel()), np.sort(base.ravel()) * f, atol=1e-4)

    def test_depth_ramp_is_bounded(self):
        flat = make_sample(boxes_scene(w=160, h=128, boxes=()))
        ds = QualityDataset([flat], (128, 160), augment=True, depth_ramp=0.1)
        assert np.all(ds.samples[0].image[1] == 0)
        for epoch in range(5):
            ds.set_epoch(epoch)
            d = ds[0][0][1].numpy()
            # ramps <= 0.1 along each axis (0.2 in a corner) plus bumps <= 0.1 (bicubic overshoot)
            assert 0.01 < np.abs(d).max() <= 0.35


def test_rescale_sample_reaches_the_fixed_scale_and_keeps_the_mask_binary():
    from studio.quality.dataset import rescale_sample

    from .conftest import boxes_scene

    s = make_sample(boxes_scene(w=160, h=96, boxes=((30, 20, 90, 70, 0.9),), seed=0))
    half = rescale_sample(s, s.px_per_mm / 2)
    assert half.label.shape == (48, 80) and half.image.shape == (3, 48, 80)
    assert half.px_per_mm == pytest.approx(s.px_per_mm / 2, rel=0.02)
    assert half.mask.dtype == bool and 0 < half.mask.mean() < 1
    floor = rescale_sample(s, s.px_per_mm / 4, min_hw=(64, 96))  # never below the crop
    assert floor.label.shape[0] >= 64 and floor.label.shape[1] >= 96
    assert rescale_sample(s, s.px_per_mm) is s
