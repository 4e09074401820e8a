"""Scene types, presets and poses end to end: exact ground truth and the scene.json 'synth' key."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.errors import StudioError
from studio.scene_io import load_scene, save_scene
from studio.synth.generate import generate_scene, synthesize
from studio.synth.options import SynthOptions, parse_category
from studio.synth.presets import PRESET_NAMES, PRESETS, get_preset, preset_intrinsics
from studio.synth.viewpoint import PoseSpec, distance_range, parse_distance, sample_view

SMALL = (160, 120)


@pytest.fixture(scope="module", params=["tote", "tabletop", "shelf"])
def result(request):
    opts = SynthOptions(camera="realsense-d435", scene=request.param)
    return synthesize("typical", 2, SMALL, options=opts)


def _support_points(res) -> np.ndarray:
    """Camera-frame points of background pixels that lie on the support surface (bin z = 0)."""
    rend = res.render
    on = (rend.instances == 0) & rend.first.hit & (np.abs(rend.first.points_bin[..., 2]) < 1e-4)
    return rend.points_camera("first")[on]


@pytest.mark.slow
def test_ground_truth_is_exact(result):
    s = result.scene
    np.testing.assert_array_equal(s.instances, result.render.instances)
    assert (s.quality_gt[s.instances == 0] == 0).all()
    assert (s.quality_gt > 0).any()
    assert s.background_depth_m is not None and s.background_depth_m.shape == s.depth_m.shape
    assert (s.background_depth_m > 0).mean() > 0.3


def test_support_plane_in_the_camera_frame(result):
    plane = result.scene.meta["synth"]["support_plane"]
    n, d = np.array(plane["n"]), plane["d"]
    assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-5) and d > 0  # camera on the n side
    pts = _support_points(result)
    assert len(pts) > 20
    np.testing.assert_allclose(pts @ n + d, 0.0, atol=2e-4)


def test_scene_json_keeps_the_synth_key(tmp_path, result):
    save_scene(result.scene, tmp_path / "s")
    meta = load_scene(tmp_path / "s").meta["synth"]
    assert meta["camera_preset"] == "realsense-d435" and meta["camera_family"] == "active-stereo"
    assert meta["scene_type"] == result.scene.meta["synth"]["scene_type"]


def test_tote_records_the_bin():
    res = synthesize("simple", 5, SMALL, options=SynthOptions(camera="kinect-v1", scene="tote"))
    b = res.scene.meta["synth"]["bin"]
    T = np.array(b["T_camera_bin"])
    np.testing.assert_allclose(T, np.linalg.inv(res.camera.T_bin_camera), atol=1e-5)
    L, W, H = b["inner_size_m"]
    assert 0.3 <= L <= 0.65 and 0.2 <= W <= L and 0.08 <= H <= 0.32
    assert 0.004 <= b["wall_thickness_m"] <= 0.012
    # the bin's origin (centre of the inner floor) is where the plane says
    plane = res.scene.meta["synth"]["support_plane"]
    assert np.dot(plane["n"], T[:3, 3]) + plane["d"] == pytest.approx(0.0, abs=1e-5)


def test_tabletop_shows_the_floor_far_below():
    res = synthesize("simple", 3, SMALL, options=SynthOptions(camera="zivid-two", scene="tabletop"))
    z = res.render.first.points_bin[..., 2][res.render.first.hit]
    assert (z < -0.69).mean() > 0.02  # the floor beyond the table edge, 0.7+ m lower
    assert (np.abs(z) < 1e-3).mean() > 0.1  # the table top


@pytest.mark.slow
def test_shelf_is_seen_from_the_front():
    res = synthesize("typical", 4, SMALL, options=SynthOptions(camera="realsense-d415", scene="shelf"))
    axis = res.camera.T_bin_camera[:3, 2]
    assert axis[1] > 0.8  # looking into the shelf (+y)
    approach = np.array(res.scene.meta["synth"]["approach_camera"])
    np.testing.assert_allclose(approach, res.camera.T_bin_camera[:3, :3].T @ [0, -1, 0], atol=1e-5)
    assert (res.scene.quality_gt > 0).any()  # front faces are graspable with a horizontal approach
    shelf = res.scene.meta["synth"]["shelf"]
    W, D, H = shelf["compartment_size_m"]
    assert 0.4 <= W <= 0.8 and 0.3 <= D <= 0.45 and 0.25 <= H <= 0.4
    assert "bin" not in res.scene.meta["synth"] and "layout_region" in res.scene.meta


@pytest.mark.slow
def test_default_is_the_original_generator():
    s = generate_scene("simple", 0, (96, 60))
    assert s.meta["camera"] == "synthetic (Zivid Two-like)" and s.meta["generator_version"] == 1
    assert s.meta["synth"]["scene_type"] == "bin" and s.meta["synth"]["camera_preset"] == "zivid-two"
    explicit = generate_scene("simple", 0, (96, 60), camera="zivid-two", scene_type="bin")
    np.testing.assert_array_equal(s.depth_m, explicit.depth_m)


@pytest.mark.slow
def test_closerange_slice():
    label, category, opts = parse_category("closerange")
    assert (label, category) == ("closerange", "typical") and opts is not None
    for seed in range(3):
        s = generate_scene("closerange", seed, SMALL)
        meta = s.meta["synth"]
        assert s.meta["category"] == "closerange" and meta["camera_preset"] == "realsense-d435"
        assert meta["scene_type"] in ("tabletop", "tote")
        assert 0.5 - 1e-3 <= meta["camera_distance_m"] <= 0.8 + 1e-3
    assert parse_category("closerange:complex")[1] == "complex"
    with pytest.raises(StudioError, match="category"):
        parse_category("closerange:hard")


@pytest.mark.slow
def test_random_camera_and_scene_are_deterministic_per_seed():
    opts = SynthOptions(camera="random", scene="random", pose=PoseSpec("random"))
    a = generate_scene("simple", 7, (64, 48), options=opts)
    b = generate_scene("simple", 7, (64, 48), options=opts)
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    picked = {generate_scene("simple", s, (32, 24), options=opts).meta["synth"]["camera_preset"]
              for s in range(6)}
    assert len(picked) >= 3


def test_random_poses_respect_distance_tilt_and_roll():
    rng = np.random.default_rng(0)
    preset = get_preset("realsense-d435")
    spec = PoseSpec("random", (0.4, 1.6), 40.0)
    tilts, rolls = [], []
    for _ in range(200):
        cam = sample_view(rng, preset, (64, 36), "tote", spec)
        d = np.linalg.norm(cam.centre_bin_m)
        assert 0.4 - 1e-9 <= d <= 1.6 + 1e-9
        axis = cam.T_bin_camera[:3, 2]
        tilts.append(math.degrees(math.acos(-axis[2])))
        x = cam.T_bin_camera[:3, 0]
        rolls.append(math.degrees(math.atan2(x[1], x[0])))
    assert max(tilts) <= 40.0 + 1e-6 and max(tilts) > 30
    assert np.ptp(rolls) > 300  # any roll


def test_distance_clamped_to_the_working_range():
    assert distance_range(get_preset("phoxi-m"), PoseSpec("random")) == pytest.approx((0.558, 1.118))
    with pytest.raises(StudioError, match="--distance"):
        distance_range(get_preset("phoxi-s"), PoseSpec("random", (1.0, 2.0)))
    assert parse_distance("0.5:0.8") == (0.5, 0.8) and parse_distance("0.7") == (0.7, 0.7)
    for bad in ("far", "0.8:0.5", "-1", "0:1"):
        with pytest.raises(StudioError, match="--distance"):
            parse_distance(bad)


def test_presets_registry():
    assert set(PRESET_NAMES) >= {"zivid-two", "phoxi-s", "phoxi-m", "realsense-d415", "realsense-d435",
                                 "realsense-sr300", "kinect-v1", "azure-kinect"}
    assert PRESETS["realsense-d435"].hfov_deg == pytest.approx(87.0)
    assert PRESETS["realsense-d415"].hfov_deg == pytest.approx(65.0)
    assert get_preset("D435").name == "realsense-d435"
    with pytest.raises(StudioError, match="--camera"):
        get_preset("kinect-v9")
    K = preset_intrinsics(PRESETS["realsense-d435"], (640, 480))
    assert K.fx == K.fy == pytest.approx(PRESETS["realsense-d435"].focal_px / 2)
    assert (K.cx, K.cy) == (319.5, 239.5)
    for p in PRESETS.values():
        near, far = p.range_m
        assert 0 < near < far and p.family in ("structured-light", "active-stereo", "coded-light",
                                               "time-of-flight")


@pytest.mark.parametrize("kwargs, flag", [
    (dict(camera="nope"), "--camera"), (dict(scene="garden"), "--scene"),
    (dict(objects="odd"), "--objects"), (dict(meshes="ycb"), "--meshes"),
])
def test_bad_options_name_the_flag(kwargs, flag):
    with pytest.raises(StudioError, match=flag):
        SynthOptions(**kwargs)
    with pytest.raises(StudioError, match="--pose"):
        PoseSpec("orbit")
    with pytest.raises(StudioError, match="--max-tilt"):
        PoseSpec("random", None, 95.0)


def test_random_camera_with_a_distance_only_picks_presets_that_reach_it():
    opts = SynthOptions(camera="random", pose=PoseSpec("random", (1.7, 2.5)))
    assert "phoxi-s" not in opts.camera_choices and "realsense-d435" in opts.camera_choices
    with pytest.raises(StudioError, match="--distance"):
        SynthOptions(camera="random", pose=PoseSpec("random", (5.0, 6.0)))


def test_measured_depth_stays_in_the_working_range():
    """PhoXi S (0.384-0.52 m) over a tilted tabletop: the far side of the table returns nothing."""
    res = synthesize("simple", 1, SMALL, options=SynthOptions(camera="phoxi-s", scene="tabletop"))
    z = res.scene.depth_m
    near, far = PRESETS["phoxi-s"].range_m
    assert ((z >= near) & (z <= far)).mean() > 0.1
    outside = (z > 0) & ((z < near) | (z > far))  # only spikes: at least 1.5 x the true depth
    assert (z[outside] >= 1.49 * res.render.opaque.depth_m[outside]).all()
    assert (res.render.opaque.depth_m > far + 0.03).any()  # in view, just not measured


def test_a_pose_that_sees_nothing_in_range_is_moved_into_the_working_range():
    """A random PhoXi S pose (384-520 mm) aimed at a tote saw the whole tote beyond 520 mm:
    an image without one valid depth (seed 20562 of a training set). The camera now moves
    along its axis until the median depth lies mid-range; other scenes are untouched."""
    import studio.synth.generate as G

    opts = SynthOptions(camera="random", scene="random", pose=PoseSpec("random"))
    seen = []
    orig = G.in_range_fraction
    G.in_range_fraction = lambda d, r: seen.append(orig(d, r)) or seen[-1]
    try:
        res = synthesize("complex", 20562, SMALL, options=opts)
        fine = synthesize("complex", 20561, SMALL, options=opts)
    finally:
        G.in_range_fraction = orig
    assert res.scene.meta["synth"]["camera_preset"] == "phoxi-s"
    assert seen[0] < G.MIN_IN_RANGE_FRACTION  # the drawn pose: (almost) nothing in range
    near, far = get_preset("phoxi-s").range_m
    exact = res.render.first.depth_m
    seen_px = exact[np.isfinite(exact) & (exact > 0)]
    assert near <= float(np.median(seen_px)) <= far
    assert (res.scene.depth_m > 0).mean() > 0.1
    # a scene whose drawn pose sees enough in range keeps it (one check, no second render)
    assert len(seen) == 2 and seen[1] >= G.MIN_IN_RANGE_FRACTION
    assert (fine.scene.depth_m > 0).mean() > 0.5


def test_into_range_moves_the_camera_along_its_axis():
    from studio.synth.generate import into_range

    res = synthesize("typical", 2, SMALL, options=SynthOptions(camera="realsense-d435",
                                                               scene="tote"))
    cam = res.camera
    depth = np.full((4, 4), 2.0)
    moved = into_range(cam, depth, (0.4, 1.0))  # median 2.0 -> 0.7: 1.3 m forward
    step = moved.T_bin_camera[:3, 3] - cam.T_bin_camera[:3, 3]
    assert np.allclose(step, 1.3 * cam.T_bin_camera[:3, 2])
    assert np.array_equal(moved.T_bin_camera[:3, :3], cam.T_bin_camera[:3, :3])
    assert into_range(cam, np.zeros((4, 4)), (0.4, 1.0)) is cam
