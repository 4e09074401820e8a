"""The workspace mask's parts: noise-aware support margin, rims, narrow parts, image scale."""

from __future__ import annotations

import cv2
import numpy as np

from studio.workspace import Plane, Workspace, WorkspaceParams
from studio.workspace.empty import above_empty, empty_drift, grow_from_seeds
from studio.workspace.model import (drop_narrow, drop_rims, image_scale, pixels_per_mm,
                                    smooth_normals)

FX, W, H = 500.0, 320, 240


def _cloud(depth: np.ndarray) -> np.ndarray:
    """Ordered cloud (H, W, 3) of a depth image with focal length FX, centred."""
    u, v = np.meshgrid(np.arange(W) - (W - 1) / 2, np.arange(H) - (H - 1) / 2)
    return np.stack([u * depth / FX, v * depth / FX, depth], -1).astype(np.float32)


def _floor_with_box(noise_m: float, seed: int = 0):
    """A floor 1 m in front of the camera with spatially correlated axial noise (blobs of
    ~10 px, as stereo matching windows make them), and a 40 mm box on it."""
    rng = np.random.default_rng(seed)
    blobs = cv2.GaussianBlur(rng.normal(0, 1, (H, W)), (0, 0), 4)
    depth = 1.0 + noise_m * blobs / blobs.std()
    box = np.zeros((H, W), bool)
    box[90:150, 130:200] = True
    depth[box] -= 0.04
    pts = _cloud(depth)
    normals = np.zeros_like(pts)
    normals[..., 2] = -1.0  # the true orientation: facing the camera
    return pts, normals, box


def test_a_noisy_floor_is_not_foreground_but_objects_are():
    pts, normals, box = _floor_with_box(noise_m=0.006)
    valid = np.ones((H, W), bool)
    ws = Workspace(Plane.make(np.array([0, 0, -1.0]), 1.0))
    fixed = ws.mask(pts, normals, valid, WorkspaceParams(support_noise_factor=0.0))
    adaptive = ws.mask(pts, normals, valid)
    floor = ~box
    assert fixed[floor].mean() > 0.05  # a 6 mm margin lets the noise through
    assert adaptive[floor].mean() < 0.01  # 2.5 sigma of the measured floor does not
    assert adaptive[box].mean() > 0.9


def test_smoothed_normals_recover_the_plane_under_noise():
    rng = np.random.default_rng(1)
    n = np.array([0.0, 0.0, -1.0]) + rng.normal(0, 0.6, (H, W, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    valid = np.ones((H, W), bool)
    valid[:, :10] = False
    s = smooth_normals(n.astype(np.float32), valid)
    assert np.median(s[valid] @ np.array([0, 0, -1.0])) > 0.97
    assert not s[~valid].any()


def test_image_scale_from_the_cloud_ignores_depth_noise():
    rng = np.random.default_rng(2)
    depth = 1.0 + rng.normal(0, 0.01, (H, W))
    ppmm = pixels_per_mm(_cloud(depth), np.ones((H, W), bool))
    assert abs(ppmm - FX / 1000.0) < 0.01 * FX / 1000.0


def test_rims_go_objects_touching_them_stay():
    mask = np.zeros((H, W), bool)
    mask[20:220, 20:300] = True
    mask[30:210, 30:290] = False  # a frame 10 px wide, 280 x 200 px
    blob = np.zeros((H, W), bool)
    blob[150:200, 40:110] = True  # an object touching the frame's inside
    out = drop_rims(mask | blob, max_width_px=30, min_length_px=150)
    assert out[blob].mean() > 0.9
    assert out[mask & ~blob].mean() < 0.05
    short = np.zeros((H, W), bool)
    short[100:110, 100:180] = True  # a thin part shorter than min_length: kept
    assert drop_rims(short, 30, 150).all() == short.all() and drop_rims(short, 30, 150)[short].all()


def test_narrow_parts_go():
    mask = np.zeros((H, W), bool)
    mask[50:54, 20:300] = True  # 4 px wide
    mask[100:160, 100:160] = True
    out = drop_narrow(mask, 8)
    assert not out[50:54].any() and out[110:150, 110:150].all()


def test_a_wide_frame_goes_objects_inside_it_stay():
    frame = np.zeros((H, W), bool)
    frame[20:220, 20:300] = True
    frame[36:204, 36:284] = False  # a frame 16 px wide: wider than a rim piece, but hollow
    nub = np.zeros((H, W), bool)
    nub[60:75, 40:60] = True  # a small object touching the frame
    inside = np.zeros((H, W), bool)
    inside[100:170, 100:200] = True  # an object inside, not touching it
    out = drop_rims(frame | nub | inside, max_width_px=10, min_length_px=150)
    assert out[frame & ~nub].mean() < 0.05
    assert out[inside].all()
    solid = np.zeros((H, W), bool)
    solid[60:180, 60:260] = True  # a large solid object: not hollow, kept
    assert drop_rims(solid, 10, 150)[solid].all()


def test_image_scale_is_each_pixels_own_depth_against_the_reference():
    depth = np.full((H, W), 1.0)
    depth[:, : W // 4] = 0.5  # a near strip
    pts = _cloud(depth)
    valid = np.ones((H, W), bool)
    valid[0, :] = False
    ppmm = FX / 1000.0  # the scale at 1 m
    s = image_scale(pts, valid, ppmm)
    assert np.allclose(s[1:, W // 4:], 1.0, atol=1e-4)
    assert np.allclose(s[1:, : W // 4], 2.0, atol=1e-4)  # twice as near: twice as large
    assert (s[0] == 1.0).all()  # invalid pixels read 1


def test_rims_are_measured_at_their_own_depth():
    """A shelf board's front edge 0.5 m from the camera, the rest of the scene at 1 m: 16 mm
    wide, it looks 32 mm wide at the scene's reference scale, wider than a 20 mm rim; at its
    own depth it is a rim and goes. A 32 mm wide strip at 2 m looks 16 mm wide at the
    reference scale but is no rim of 20 mm at its own depth: it stays."""
    depth = np.full((H, W), 1.0)
    near = np.zeros((H, W), bool)
    near[20:36, 20:300] = True  # 16 px wide, 280 px long at 0.5 m: 16 x 280 mm
    far = np.zeros((H, W), bool)
    far[150:158, 20:300] = True  # 8 px wide at 2 m: 32 mm wide, 1,120 mm long
    blob = np.zeros((H, W), bool)
    blob[80:130, 100:180] = True  # an object at the reference depth
    touching = np.zeros((H, W), bool)
    touching[36:90, 145:175] = True  # a near object touching the near edge in its middle
    depth[near | touching] = 0.5
    short_far = np.zeros((H, W), bool)
    short_far[200:204, 40:80] = True  # 4 x 40 px at 2 m: 16 x 160 mm, a rim there
    depth[far | short_far] = 2.0
    depth[100, 120] = 0.1  # one stray near pixel does not widen every opening
    pts = _cloud(depth)
    valid = np.ones((H, W), bool)
    mask = near | far | blob | touching | short_far
    ppmm = FX / 1000.0
    width_px, length_px = 20 * ppmm, 100 * ppmm  # a rim: <= 20 mm wide, >= 100 mm long
    scale = image_scale(pts, valid, ppmm)
    fixed = drop_rims(mask, width_px, length_px)
    assert fixed[near].all()  # at the reference scale the near edge looks too wide
    assert not fixed[far].any()  # ... and the far strip thin enough
    out = drop_rims(mask, width_px, length_px, scale=scale)
    beside = near.copy()
    beside[:, 125:195] = False  # the edge away from the object it touches
    assert out[beside].mean() < 0.05
    assert out[near].mean() < 0.3
    assert out[far].all()
    assert out[blob].all()
    assert out[touching].mean() > 0.9
    assert not out[short_far].any()  # shorter than 100 mm at the reference scale, not at 2 m


def test_a_deep_view_is_opened_in_at_most_max_scale_bands(monkeypatch):
    """Scales spanning 200x (a spike near the camera beside a far floor) cost at most
    MAX_SCALE_BANDS openings (each two distance transforms, plus one for the mask), and a thin
    strip at the far end is still found thin."""
    import studio.workspace.model as model

    mask = np.zeros((H, W), bool)
    mask[20:200, 20:300] = True
    strip = np.zeros((H, W), bool)
    strip[210:214, 20:300] = True  # 4 px wide at scale 1
    scale = np.ones((H, W), np.float32)
    scale[20:200, 20:160] = 200.0
    calls = []
    real = cv2.distanceTransform
    monkeypatch.setattr(model.cv2, "distanceTransform",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    thin = model._thin_parts(mask | strip, 10.0, scale)
    assert len(calls) <= 1 + 2 * model.MAX_SCALE_BANDS
    assert thin[strip].all() and not thin[60:160, 200:260].any()


def test_a_rims_corner_goes_with_it_an_object_touching_it_stays():
    """An L of two 10 px rims meeting in a 24 px square (wider than the 20 px disc, so the
    opening keeps it): the square is a leftover of the dropped rims, smaller than
    (1.5 x 20)^2, and goes; a 40 x 40 px object touching the top rim near its end stays."""
    rim = np.zeros((H, W), bool)
    rim[20:30, 40:300] = True
    rim[20:220, 40:50] = True
    corner = np.zeros((H, W), bool)
    corner[16:40, 36:60] = True
    obj = np.zeros((H, W), bool)
    obj[30:70, 250:290] = True  # touching the top rim from below
    out = drop_rims(rim | corner | obj, max_width_px=20, min_length_px=150)
    assert not out[corner].any()
    away = rim & ~corner
    away[:, 240:] = False  # the rim over the object stays with it
    assert not out[away].any()
    assert out[obj].all()


def _floor_with_thin_object(noise_m: float, height_m: float, seed: int = 3):
    """The noisy floor of :func:`_floor_with_box` with a long thin object on it (a flashlight:
    24 x 250 mm at 1 m, ``height_m`` high, its middle highest), and the empty floor's image."""
    rng = np.random.default_rng(seed)
    blobs = cv2.GaussianBlur(rng.normal(0, 1, (H, W)), (0, 0), 4)
    empty = (1.0 + noise_m * blobs / blobs.std()).astype(np.float32)
    blobs2 = cv2.GaussianBlur(rng.normal(0, 1, (H, W)), (0, 0), 4)
    depth = (1.0 + noise_m * blobs2 / blobs2.std()).astype(np.float32)
    thin = np.zeros((H, W), bool)
    thin[114:126, 40:165] = True
    across = 1.0 - np.abs(np.arange(114, 126) - 119.5) / 6.0  # 1 in the middle, ~0 at the sides
    depth[thin] -= np.repeat(height_m * across[:, None], 125, 1).ravel()
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1.0
    return _cloud(depth), normals, thin, empty


def test_with_an_empty_bin_image_long_thin_objects_are_no_rims_and_low_parts_stay():
    """Where the empty-bin image measured the floor, its rims are in that image: a long thin
    object nearer than it stays (the rim rule drops it from a plane-only mask), and its low
    sides, connected to its clearly nearer middle, stay with it (hysteresis)."""
    pts, normals, thin, empty = _floor_with_thin_object(noise_m=0.002, height_m=0.02)
    valid = np.ones((H, W), bool)
    ws = Workspace(Plane.make(np.array([0, 0, -1.0]), 1.0))
    params = WorkspaceParams(rim_length_mm=100.0)  # the object is 250 mm long
    plane_only = ws.mask(pts, normals, valid, params)
    with_empty = ws.mask(pts, normals, valid, params, background_m=empty)
    assert plane_only[thin].mean() < 0.2  # taken for a rim
    assert with_empty[thin].mean() > 0.8 > plane_only[thin].mean() + 0.6
    assert with_empty[~cv2.dilate(thin.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(
        bool)].mean() < 0.02  # the floor's noise stays out (0.5 % without the hysteresis)
    seeds = np.zeros((H, W), bool)
    seeds[120, 100] = True
    grow = thin.copy()
    grow[10:20, 10:20] = True  # a loose part without a seed
    assert (grow_from_seeds(seeds, grow) == thin).all()


def test_an_empty_bin_difference_with_drift_and_heavy_tails_keeps_the_object_not_the_floor():
    """Scene and empty-bin image with independent correlated noise (2 mm), a slow drift of a
    few millimetres across the view (the camera's scale, a shifted bin) and a few deep dips in
    the empty image (multipath, ripples): the drift is fitted away and only clearly nearer
    pixels seed objects, so the floor stays out while a 12 mm flat object stays whole."""
    rng = np.random.default_rng(0)

    def blobs() -> np.ndarray:
        b = cv2.GaussianBlur(rng.normal(0, 1, (H, W)), (0, 0), 4)
        return 0.002 * b / b.std()

    vv, uu = np.mgrid[0:H, 0:W]
    box = np.zeros((H, W), bool)
    box[90:150, 130:200] = True
    scene = 1.0 + blobs()
    scene[box] -= 0.012
    empty = 1.0 + blobs() + 0.004 * (uu / W - 0.5) + 0.003 * (vv / H - 0.5) ** 2
    for y, x in [(40, 40), (200, 60), (50, 270), (190, 280), (120, 40)]:
        empty += 0.009 * np.exp(-((vv - y) ** 2 + (uu - x) ** 2) / (2 * 5.0 ** 2))
    drift = empty_drift(cv2.blur((empty - scene).astype(np.float32), (7, 7)), ~box)
    assert abs(float(drift[0, 0] - drift[0, -1]) + 0.004) < 0.0015  # the tilt, found
    kept = above_empty(scene.astype(np.float32), empty.astype(np.float32),
                       np.ones((H, W), bool), WorkspaceParams())
    floor = ~cv2.dilate(box.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    assert kept[box].mean() > 0.95
    assert kept[floor].mean() < 0.01  # 3.2 % with seeds at 2.5 sigma and no drift removal
