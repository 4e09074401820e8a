"""Automatic labels (Eq. 1) on hand-built scenes, against values worked out by hand."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from studio.errors import StudioError
from studio.geometry import compute_geometry
from studio.preprocessing import preprocess_depth
from studio.quality.labels import (LabelParams, distance_score, graspable_clusters, make_labels,
                                   object_mask)

from .conftest import boxes_scene


def _inputs(scene):
    prep = preprocess_depth(scene.depth_m)
    return prep, compute_geometry(prep.depth_m, scene.intrinsics, prep.working_depth_m)


class TestDistanceScore:
    def test_line_of_points_hand_values(self):
        # One cluster of 5 pixels in a row, points 0, 10, 20, 30, 40 mm along x: centre 20 mm,
        # d = 20, 10, 0, 10, 20 mm, d_max = 20 -> L_Dist = 0, 0.5, 1, 0.5, 0.
        clusters = np.zeros((1, 7), np.int32)
        clusters[0, 1:6] = 1
        pts = np.zeros((1, 7, 3), np.float32)
        pts[0, 1:6, 0] = np.array([0, 10, 20, 30, 40]) / 1000.0
        pts[0, :, 2] = 1.0
        got = distance_score(clusters, pts)
        np.testing.assert_allclose(got[0], [0, 0, 0.5, 1, 0.5, 0, 0], atol=1e-6)

    def test_two_clusters_scored_separately(self):
        clusters = np.array([[1, 1, 1, 0, 2, 2]], np.int32)
        pts = np.zeros((1, 6, 3), np.float32)
        pts[0, :, 0] = np.array([0, 1, 2, 0, 0, 100]) / 1000.0
        got = distance_score(clusters, pts)
        np.testing.assert_allclose(got[0], [0, 1, 0, 0, 0, 0], atol=1e-6)

    def test_single_pixel_cluster_scores_one(self):
        got = distance_score(np.array([[0, 1]], np.int32), np.ones((1, 2, 3), np.float32))
        np.testing.assert_allclose(got, [[0, 1]])

    def test_shape_mismatch_raises(self):
        with pytest.raises(StudioError, match="shape"):
            distance_score(np.zeros((2, 2), np.int32), np.zeros((2, 3, 3), np.float32))


class TestGraspableClusters:
    def test_cut_splits_and_small_clusters_dropped(self):
        g = np.zeros((3, 9), bool)
        g[:, 0:4] = True
        g[:, 5:9] = True
        g[0, 4] = True  # bridge
        cut = np.zeros_like(g)
        cut[:, 4] = True  # cut through the bridge
        ids = graspable_clusters(g, cut, min_px=1)
        assert set(np.unique(ids)) == {0, 1, 2}
        assert ids[1, 0] != ids[1, 8]
        ids = graspable_clusters(g & ~(np.arange(9) >= 5), cut, min_px=13)
        assert ids.max() == 0  # 12 px < 13


class TestMakeLabels:
    def test_one_box_matches_eq1_by_hand(self, one_box):
        prep, geo = _inputs(one_box)
        lab = make_labels(one_box, prep, geo)
        assert lab.mask_source == "instances"
        inst = one_box.instances > 0
        np.testing.assert_array_equal(lab.object_mask, inst)
        # Off the object: L = 0 exactly.
        assert np.all(lab.label[~inst] == 0)
        # The top face is flat: graspable pixels are those with S_Std <= 0.5, one rectangle,
        # less the box's outermost ring of pixels (an instance border cuts clusters).
        ring = inst.copy()
        ring[41:79, 31:89] = False  # box spans x 30..89, y 40..79
        grasp = inst & (geo.s_std <= 0.5) & ~ring
        ys, xs = np.nonzero(grasp)
        assert lab.clusters.max() == 1
        np.testing.assert_array_equal(lab.clusters > 0, grasp)
        # Eq. 1 by hand: centre = mean point, d_max = farthest pixel, L = .5 (1 - S) + .5 (1 - d / d_max).
        p = geo.points_m[grasp].astype(np.float64)
        c = p.mean(0)
        d = np.linalg.norm(p - c, axis=1)
        expected = 0.5 * (1 - geo.s_std[grasp]) + 0.5 * (1 - d / d.max())
        np.testing.assert_allclose(lab.label[grasp], expected, atol=1e-5)
        # Hand-worked values: the box centre (pixels 59.5, 59.5 ... symmetric) scores about 1,
        # the cluster's corners 0.5 (L_Std = 1 there, L_Dist = 0).
        assert lab.label[60, 60] == pytest.approx(1.0, abs=0.02)
        corner = (ys.min(), xs.min())
        assert lab.l_dist[corner] == pytest.approx(0.0, abs=1e-6)
        assert lab.label[corner] == pytest.approx(0.5 * (1 - geo.s_std[corner]), abs=1e-6)
        # Object pixels outside the cluster (the rim): L = 0.5 * L_Std only.
        rim = inst & ~grasp
        assert rim.sum() >= ring.sum()
        np.testing.assert_allclose(lab.label[rim], 0.5 * (1 - geo.s_std[rim]), atol=1e-6)

    def test_weights_enter_linearly(self, one_box):
        prep, geo = _inputs(one_box)
        a = make_labels(one_box, prep, geo, LabelParams(w_std=1.0, w_dist=0.0))
        b = make_labels(one_box, prep, geo, LabelParams(w_std=0.0, w_dist=1.0))
        c = make_labels(one_box, prep, geo, LabelParams(w_std=0.3, w_dist=0.7))
        np.testing.assert_allclose(c.label, 0.3 * a.label + 0.7 * b.label, atol=1e-6)
        inst = one_box.instances > 0
        np.testing.assert_allclose(a.label[inst], 1 - geo.s_std[inst], atol=1e-6)

    def test_touching_boxes_separate_clusters_with_instances(self, two_boxes):
        prep, geo = _inputs(two_boxes)
        lab = make_labels(two_boxes, prep, geo)
        assert lab.clusters.max() == 2
        # Each box has its own centre: L ~ 1 at both (x centres 44.5 and 99.5, y 64.5).
        assert lab.label[65, 45] > 0.97 and lab.label[65, 100] > 0.97
        # Background subtraction cannot split two equal-height boxes: one cluster, one centre.
        no_ids = replace(two_boxes, instances=None)
        lab_bg = make_labels(no_ids, prep, geo)
        assert lab_bg.mask_source == "background"
        assert lab_bg.clusters.max() == 1
        assert lab_bg.label[65, 45] < 0.85

    def test_truth_lifts_the_label_where_noise_hid_a_flat_surface(self, one_box):
        # Noise on the box top raises S_Std, so Eq. 1 rates it low; the exact-geometry truth
        # (quality_gt) knows the top is flat. L = max(L_Eq1, w * GT) on M, 0 elsewhere.
        rng = np.random.default_rng(3)
        noisy = replace(one_box, depth_m=(one_box.depth_m + rng.normal(0, 0.004, one_box.shape)
                                          * (one_box.depth_m > 0)).astype(np.float32))
        prep, geo = _inputs(noisy)
        gt = np.zeros(one_box.shape, np.float32)
        gt[45:75, 35:85] = 0.9
        gt[0:10, 0:10] = 1.0  # truth off the object mask must not leak into the label
        truthful = replace(noisy, quality_gt=gt)
        plain = make_labels(truthful, prep, geo)
        lifted = make_labels(truthful, prep, geo, LabelParams(truth_weight=0.8))
        m = plain.object_mask
        np.testing.assert_allclose(lifted.label[m], np.maximum(plain.label[m], 0.8 * gt[m]),
                                   atol=1e-6)
        assert np.all(lifted.label[~m] == 0)
        top = np.zeros_like(m)
        top[45:75, 35:85] = True
        assert plain.label[top].mean() < 0.7 < lifted.label[top].mean()
        with pytest.raises(StudioError, match="quality_gt"):
            make_labels(noisy, prep, geo, LabelParams(truth_weight=0.8))

    def test_depth_step_splits_clusters_without_instances(self):
        sc = boxes_scene(boxes=((20, 40, 70, 90, 0.9), (70, 40, 130, 90, 0.85)), instances=False)
        prep, geo = _inputs(sc)
        lab = make_labels(sc, prep, geo)
        assert lab.clusters.max() == 2


class TestObjectMask:
    def test_background_subtraction_matches_instances(self, one_box):
        prep, _ = _inputs(one_box)
        m_inst, src = object_mask(one_box, prep)
        assert src == "instances"
        m_bg, src = object_mask(replace(one_box, instances=None), prep)
        assert src == "background"
        np.testing.assert_array_equal(m_bg, m_inst)

    def test_the_prepared_empty_bin_is_reused_only_for_the_same_values(self, one_box):
        """The empty-bin image prepared for one frame serves the next frames of the cell; a new
        or changed (even in place) image, or another margin, is prepared again."""
        from studio.quality.analytic import foreground_from_background

        prep, _ = _inputs(one_box)
        bg = one_box.background_depth_m.copy()
        first = foreground_from_background(prep.depth_m, bg, 0.01, 2)
        assert first.any() and np.array_equal(
            foreground_from_background(prep.depth_m, bg.copy(), 0.01, 2), first)
        bg[:, :] = prep.depth_m  # the "empty bin" now holds the objects: nothing stands out
        assert not foreground_from_background(prep.depth_m, bg, 0.01, 2).any()
        far = one_box.background_depth_m + 0.5
        assert foreground_from_background(prep.depth_m, far, 0.01, 2).all()
        assert foreground_from_background(prep.depth_m, far, 0.01, 0).all()

    def test_low_objects_below_threshold_are_background(self):
        sc = boxes_scene(boxes=((30, 40, 90, 80, 0.99),), instances=False)  # 1 cm < 1.5 cm
        prep, _ = _inputs(sc)
        m, _ = object_mask(sc, prep)
        assert not m.any()
        m, _ = object_mask(sc, prep, LabelParams(background_threshold_m=0.005))
        assert m[60, 60] and m.sum() >= 0.9 * 60 * 40

    def test_large_holes_get_no_label(self, one_box):
        depth = one_box.depth_m.copy()
        depth[50:70, 50:70] = 0  # a 20x20 px hole on the box
        sc = replace(one_box, depth_m=depth)
        prep, geo = _inputs(sc)
        lab = make_labels(sc, prep, geo)
        assert np.all(lab.label[52:68, 52:68] == 0)
        assert not lab.object_mask[55:65, 55:65].any()

    def test_no_background_no_instances_is_an_error(self, one_box):
        sc = replace(one_box, instances=None, background_depth_m=None)
        prep, _ = _inputs(sc)
        with pytest.raises(StudioError, match="instances.png or background_depth.png"):
            object_mask(sc, prep)


class TestPickableObjects:
    def test_box_lying_partly_under_another_is_left_out(self):
        # Box 2 (z 0.85) overlaps box 1 (z 0.9) from the right: box 1 lies partly under box 2.
        sc = boxes_scene(boxes=((20, 40, 80, 90, 0.9), (70, 50, 130, 80, 0.85)))
        prep, geo = _inputs(sc)
        lab = make_labels(sc, prep, geo)
        assert not lab.object_mask[sc.instances == 1].any()
        assert lab.object_mask[sc.instances == 2].all()
        assert np.all(lab.label[sc.instances == 1] == 0) and lab.label[65, 100] > 0.9
        keep = make_labels(sc, prep, geo, LabelParams(exclude_occluded=False))
        assert keep.object_mask[sc.instances == 1].all()

    def test_a_synthetic_scene_s_own_stack_record_decides_over_the_border_rule(self):
        # The same overlap, but scene.json records (as synth does) that box 1 is free and box 2
        # buried: the record wins; "border" and an incomplete record fall back to the rule.
        sc = boxes_scene(boxes=((20, 40, 80, 90, 0.9), (70, 50, 130, 80, 0.85)))
        sc = replace(sc, meta={**sc.meta, "objects": [{"id": 1, "buried": False},
                                                      {"id": 2, "buried": True}]})
        prep, geo = _inputs(sc)
        lab = make_labels(sc, prep, geo)
        assert lab.object_mask[sc.instances == 1].all()
        assert not lab.object_mask[sc.instances == 2].any()
        assert np.all(lab.label[sc.instances == 2] == 0)
        rule = make_labels(sc, prep, geo, LabelParams(occlusion_truth="border"))
        assert not rule.object_mask[sc.instances == 1].any()
        assert rule.object_mask[sc.instances == 2].all()
        partial = replace(sc, meta={**sc.meta, "objects": [{"id": 2, "buried": True}]})
        np.testing.assert_array_equal(make_labels(partial, prep, geo).object_mask, rule.object_mask)

    def test_equal_height_neighbours_are_not_occluded(self, two_boxes):
        prep, geo = _inputs(two_boxes)
        lab = make_labels(two_boxes, prep, geo)
        np.testing.assert_array_equal(lab.object_mask, two_boxes.instances > 0)

    def test_mostly_unmeasured_object_is_left_out(self):
        sc = boxes_scene(boxes=((20, 40, 60, 90, 0.9), (80, 40, 130, 90, 0.9)))
        depth = sc.depth_m.copy()
        holes = np.zeros_like(depth, bool)
        holes[40:90:2, 80:130] = True  # every other row of box 2: 50 % unmeasured, small holes
        depth[holes] = 0
        sc = replace(sc, depth_m=depth)
        prep, geo = _inputs(sc)
        assert not prep.large_holes[holes].any()  # the holes alone would not clear the label
        lab = make_labels(sc, prep, geo)
        assert not lab.object_mask[sc.instances == 2].any()
        assert lab.object_mask[sc.instances == 1].all()
        lab = make_labels(sc, prep, geo, LabelParams(max_unmeasured_fraction=1.0))
        assert lab.object_mask[sc.instances == 2].all()
