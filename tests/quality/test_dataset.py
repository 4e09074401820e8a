"""Network input channels and the training dataset's crops and augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from studio.errors import StudioError
from studio.quality.dataset import (DEPTH_CLIP, QualityDataset, instance_weights, make_sample,
                                    network_input, reference_plane_depth, rescale_sample,
                                    training_reference_depth)
from studio.quality.inputs import plane_depth, support_reference_depth
from studio.scene_io import Intrinsics
from studio.workspace.model import Plane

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

    def test_plane_depth_by_hand(self):
        # Floor 1 m away, fronto-parallel: every ray meets it at z = 1. Tilted: n = (0, s, -c)
        # through (0, 0, 1); the ray of row v meets it where s y - c z + c = 0, y = z (v - cy)/fy.
        np.testing.assert_allclose(plane_depth((0, 0, -1), 1.0, 100, 100, 2, 1, (3, 5)), 1.0)
        c, s = np.cos(0.3), np.sin(0.3)
        z = plane_depth((0, s, -c), c, 100.0, 100.0, 2.0, 1.0, (3, 5))
        for v in range(3):
            t = (v - 1.0) / 100.0
            assert z[v, 0] == pytest.approx(c / (c - s * t), rel=1e-5)
        # The wall x = -0.5 m: rays to its side meet it far away (0.5 / 0.02 = 25 m), the
        # others run parallel or away and never do: +inf, which the depth channel clips.
        wall = plane_depth((1, 0, 0), 0.5, 100, 100, 2, 1, (3, 5))
        np.testing.assert_allclose(wall[:, :2], [[25.0, 50.0]] * 3, rtol=1e-5)
        assert np.isinf(wall[:, 2:]).all()
        assert network_input(None, np.ones((3, 5), np.float32), np.ones((3, 5), bool),
                             np.zeros((3, 5), np.float32), wall)[1, 0, 4] == DEPTH_CLIP

    def test_a_packed_layer_stands_on_the_support_not_at_height_zero(self):
        # Boxes 10 cm tall cover 90 % of the view, the floor shows in a 10 % strip: the
        # dominant plane (version 2) is the layer, so the boxes read as floor (0); against the
        # support plane (version 3) they are 10 cm up (+1).
        depth = np.full((60, 80), 0.9, np.float32)
        depth[:, :8] = 1.0
        depth[:, 40] = 0.95  # a seam
        ones = np.ones_like(depth, bool)
        v2 = network_input(None, depth, ones, np.zeros_like(depth))
        ref = support_reference_depth(Plane.make(np.array([0, 0, -1.0]), 1.0),
                                      Intrinsics(100, 100, 39.5, 29.5), depth.shape)
        v3 = network_input(None, depth, ones, np.zeros_like(depth), ref)
        np.testing.assert_allclose(v2[1][:, 10:30], 0.0, atol=1e-3)
        np.testing.assert_allclose(v3[1][:, 10:30], 1.0, atol=1e-3)
        np.testing.assert_allclose(v3[1][:, :8], 0.0, atol=1e-3)
        with pytest.raises(StudioError, match="reference plane depth"):
            network_input(None, depth, ones, np.zeros_like(depth), ref[:, :10])

    def test_support_reference_falls_back_to_the_empty_bin_then_to_none(self):
        intr = Intrinsics(100, 100, 39.5, 29.5)
        bg = np.full((60, 80), 1.2, np.float32)
        bg[:5] = 0  # unmeasured rows of the empty bin do not move its plane
        np.testing.assert_allclose(support_reference_depth(None, intr, bg.shape, bg), 1.2,
                                   rtol=1e-5)
        assert support_reference_depth(None, intr, bg.shape, None) is None
        plane = Plane.make(np.array([0, 0, -1.0]), 0.8)
        np.testing.assert_allclose(support_reference_depth(plane, intr, bg.shape, bg), 0.8)

    def test_training_reference_is_the_estimated_support(self):
        # One box on a floor: the estimate's support is the floor 1 m away (conftest FLOOR_M).
        sc = boxes_scene(w=160, h=128, boxes=((60, 40, 110, 90, 0.9),))
        ref = training_reference_depth(sc, *_prep_geo(sc))
        assert ref is not None
        np.testing.assert_allclose(np.median(ref), 1.0, atol=0.005)

    def test_shape_mismatch(self):
        with pytest.raises(StudioError, match="share one"):
            network_input(None, np.ones((2, 2)), np.ones((2, 3), bool), np.ones((2, 2)))


def _prep_geo(scene):
    """Pre-processed depth and geometry of a scene with default parameters."""
    from studio.geometry import compute_geometry
    from studio.preprocessing import preprocess_depth
    prep = preprocess_depth(scene.depth_m)
    return prep, compute_geometry(prep.depth_m, scene.intrinsics, prep.working_depth_m)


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


def test_instance_weights_favour_small_objects_and_keep_the_mean():
    m = np.zeros((60, 90), bool)
    m[5:45, 5:45] = True   # 1,600 px box
    m[50:54, 50:80] = True  # 120 px tool
    w = instance_weights(m, 0.5)
    assert (w[~m] == 0).all() and w[m].mean() == pytest.approx(1.0, abs=1e-5)
    big, small = float(w[10, 10]), float(w[52, 60])
    # per-pixel ratio = (area ratio) ** 0.5
    assert small / big == pytest.approx((1600 / 120) ** 0.5, rel=1e-4)
    assert (instance_weights(m, 0.0)[m] == pytest.approx(1.0))
    # balance 1 with a one-pixel fragment (mean area 574 px): the tool (4.8x) and the fragment
    # (574x) are both clipped at 4x the weight of a mean-sized object
    m2 = m.copy()
    m2[58, 88] = True
    w2 = instance_weights(m2, 1.0)
    assert w2[58, 88] == pytest.approx(w2[52, 60])
    assert w2[52, 60] / w2[10, 10] == pytest.approx(4.0 / (574 / 1600), rel=1e-3)
    assert instance_weights(np.zeros((4, 4), bool), 0.5).sum() == 0


def test_balanced_dataset_returns_weights_where_the_mask_was():
    s = make_sample(boxes_scene(w=96, h=64, boxes=((5, 5, 60, 50, 0.9), (70, 10, 76, 40, 0.85))))
    plain = QualityDataset([s], (32, 64), False)[0][2]
    weighted = QualityDataset([s], (32, 64), False, instance_balance=0.5)[0][2]
    assert torch.equal(plain > 0, weighted > 0)
    assert float(weighted.max()) > float(weighted[weighted > 0].min())


def test_workspace_loss_region_leaves_the_support_out_of_the_loss():
    """loss_region "workspace": the floor the estimate finds is out of the loss (-1), the boxes
    on it are in (their mask weight), as inference multiplies Q by that workspace mask."""
    sc = boxes_scene(w=160, h=128, boxes=((20, 20, 70, 60, 0.9), (90, 60, 140, 110, 0.92)))
    plain = make_sample(sc)
    s = make_sample(sc, loss_region="workspace")
    assert plain.loss_mask is None and s.loss_mask is not None
    assert np.array_equal(plain.mask, s.mask) and np.array_equal(plain.image, s.image)
    inner = np.zeros_like(s.mask)
    inner[25:55, 25:65] = inner[65:105, 95:135] = True  # the boxes without their borders
    assert s.loss_mask[inner].all()
    floor = np.ones_like(s.mask)
    floor[10:70, 10:80] = floor[50:120, 80:150] = False
    assert not s.loss_mask[floor].any()
    m = QualityDataset([s], (128, 160), False)[0][2][0].numpy()
    assert (m[floor] == -1).all() and (m[inner] == 1).all()
    half = rescale_sample(s, 0.5 * s.px_per_mm)
    assert half.loss_mask.shape == half.mask.shape == (64, 80)
    assert half.loss_mask[15:25, 15:30].all() and not half.loss_mask[:4].any()
    with pytest.raises(StudioError, match="loss region"):
        make_sample(sc, loss_region="bin")
