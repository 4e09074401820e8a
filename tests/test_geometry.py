"""Geometry: back-projection, normals (orientation, tilted planes), S_Std."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.geometry import (
    GeometryParams, compute_geometry, depth_to_points, estimate_normals, normal_spread,
    normal_std, px_per_mm_at,
)
from studio.scene_io import Intrinsics

K = Intrinsics(200.0, 200.0, 39.5, 29.5)


def plane_depth(n_cam, d0=1.0, h=60, w=80, intr=K):
    """Depth of the plane n . p = n . (0, 0, d0) seen by the camera (exact ray intersection)."""
    u = (np.arange(w) - intr.cx) / intr.fx
    v = (np.arange(h) - intr.cy) / intr.fy
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((h, w))), -1)
    n = np.asarray(n_cam, float) / np.linalg.norm(n_cam)
    return (n[2] * d0 / (rays @ n)).astype(np.float32)


def test_depth_to_points_hand_worked():
    d = np.full((2, 3), 2.0, np.float32)
    p = depth_to_points(d, Intrinsics(100, 50, 1, 0))
    np.testing.assert_allclose(p[1, 2], [(2 - 1) * 2 / 100, (1 - 0) * 2 / 50, 2.0])
    np.testing.assert_allclose(p[0, 1], [0.0, 0.0, 2.0])


def test_px_per_mm():
    assert px_per_mm_at(Intrinsics(1750, 1750, 0, 0), 1.2) == pytest.approx(1750 / 1200)


@pytest.mark.parametrize("tilt_deg", [0, 20, 45])
def test_normals_of_tilted_plane_point_to_camera(tilt_deg):
    t = math.radians(tilt_deg)
    n_true = np.array([math.sin(t), 0.0, -math.cos(t)])  # towards the camera
    d = plane_depth(n_true)
    n = estimate_normals(d, K, smooth_px=1.0, step_px=2)
    inner = n[10:-10, 10:-10].reshape(-1, 3)
    np.testing.assert_allclose(inner, np.broadcast_to(n_true, inner.shape), atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    pts = depth_to_points(d, K)
    assert (np.sum(n * pts, -1) < 0).all()


def test_spread_is_zero_on_plane_and_known_at_a_crease():
    h, w = 40, 40
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    assert normal_spread(n, 5).max() < 1e-3
    a = np.array([math.sin(math.pi / 4), 0, -math.cos(math.pi / 4)], np.float32)
    b = np.array([-math.sin(math.pi / 4), 0, -math.cos(math.pi / 4)], np.float32)
    n[:, :20] = a
    n[:, 20:] = b  # 90 degrees between the faces
    s = normal_spread(n, 4)
    # a 4x4 window centred on the crease holds half of each: |mean| = cos 45 => spread = sqrt(1/2)
    assert s[20, 20] == pytest.approx(math.sqrt(0.5), abs=1e-5)
    assert s[20, 5] < 1e-3
    sstd = normal_std(n, 4, saturation=0.35)
    assert sstd[20, 20] == 1.0 and sstd[20, 5] == pytest.approx(0.0, abs=3e-3)
    assert 0 <= sstd.min() and sstd.max() <= 1


def test_compute_geometry_scales_with_depth():
    d = plane_depth([0, 0, -1], d0=1.0)
    g = compute_geometry(d, K, 1.0, GeometryParams())
    assert g.px_per_mm == pytest.approx(0.2)
    assert g.s_std.max() < 0.05
    assert g.points_m.shape == (60, 80, 3) and g.normals.shape == (60, 80, 3)


def test_box_edges_have_high_s_std():
    from tests.conftest import box_scene

    sc = box_scene()
    g = compute_geometry(sc.depth_m, sc.intrinsics, 0.95)
    assert g.s_std[50, 95] < 0.1        # box top centre (rows 40:60, cols 80:110): planar
    assert g.s_std[40, 95] > 0.9        # top edge of the box: a 10 cm step
    assert g.s_std[50, 80] > 0.9        # left edge


# --- the vectorised geometry against the per-pixel reference (tests/reference_geometry.py) ---
# Same float32 operations in the same order: the results agree to rounding (stated tolerance
# 1e-6, in metres for points and unitless for normals and S_Std; on x86-64 they are identical).

REFERENCE_ATOL = 1e-6


def _reference_cases():
    """(name, depth, intrinsics): every real scene as captured and resampled to 1280x800."""
    from studio.preprocessing import preprocess_depth
    from studio.scene_io import load_scene
    from tests.conftest import real_scene_dirs

    for path in real_scene_dirs():
        sc = load_scene(path)
        for s in (sc, sc.resized(1280, 800)):
            prep = preprocess_depth(s.depth_m)
            yield f"{path.name}@{s.shape[1]}x{s.shape[0]}", prep, s.intrinsics


def test_vectorised_geometry_equals_reference_on_real_scenes():
    from tests import reference_geometry as ref

    cases = list(_reference_cases())
    if not cases:
        pytest.skip("no real scenes in ../shared/real_scenes")
    p = GeometryParams()
    for name, prep, K_ in cases:
        wd = prep.working_depth_m
        g = compute_geometry(prep.depth_m, K_, wd, p)
        scale = px_per_mm_at(K_, wd)
        n_ref = ref.estimate_normals(prep.depth_m, K_, smooth_px=p.smooth_mm * scale,
                                     step_px=max(1, round(p.normal_step_mm * scale)))
        window = max(3, round(p.std_window_mm * scale) | 1)
        for field, new, old in (
            ("points", g.points_m, ref.depth_to_points(prep.depth_m, K_)),
            ("normals", g.normals, n_ref),
            ("s_std", g.s_std, ref.normal_std(n_ref, window, p.std_saturation)),
        ):
            assert new.dtype == old.dtype == np.float32 and new.shape == old.shape, (name, field)
            np.testing.assert_allclose(new, old, rtol=0, atol=REFERENCE_ATOL, err_msg=f"{name} {field}")


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (7, 1), (3, 4), (17, 23), (60, 80), (101, 41)])
@pytest.mark.parametrize("step", [1, 3, 9, 40])  # 40: beyond a band of rows
def test_vectorised_normals_equal_reference_on_rough_small_images(shape, step):
    from tests import reference_geometry as ref

    rng = np.random.default_rng(shape[0] * 100 + shape[1] + step)
    d = (0.5 + rng.random(shape)).astype(np.float32)
    d[rng.random(shape) < 0.1] = 0.7  # flat patches and steps
    for smooth in (0.0, 1.3):
        n = estimate_normals(d, K, smooth_px=smooth, step_px=step)
        n_ref = ref.estimate_normals(d, K, smooth_px=smooth, step_px=step)
        np.testing.assert_allclose(n, n_ref, rtol=0, atol=REFERENCE_ATOL)
        np.testing.assert_allclose(normal_std(n, 5, 0.5), ref.normal_std(n_ref, 5, 0.5), rtol=0,
                                   atol=REFERENCE_ATOL)
    flat = np.ones(shape, np.float32)  # constant depth seen head-on; no flip, no NaN
    np.testing.assert_allclose(estimate_normals(flat, K, smooth_px=0, step_px=step),
                               ref.estimate_normals(flat, K, smooth_px=0, step_px=step),
                               rtol=0, atol=REFERENCE_ATOL)


def _noisy_plane_cloud(seed: int = 3) -> tuple[np.ndarray, np.ndarray, float]:
    """A tilted plane (n . p + d = 0, 2 mm noise, 6,000 points) among 4,000 outliers (m)."""
    rng = np.random.default_rng(seed)
    n = np.array([0.2, -0.5, -1.0])
    n /= np.linalg.norm(n)
    d = 0.9
    a = np.cross(n, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    uv = rng.uniform(-0.4, 0.4, size=(6000, 2))
    on = -d * n + uv[:, :1] * a + uv[:, 1:] * b + rng.normal(0, 0.002, (6000, 1)) * n
    off = rng.uniform([-0.5, -0.5, 0.3], [0.5, 0.5, 1.5], size=(4000, 3))
    return np.concatenate([on, off]), n, d


def test_ransac_plane_recovers_a_plane_among_outliers():
    from studio.geometry import ransac_plane

    pts, n, d = _noisy_plane_cloud()
    found = ransac_plane(pts, 0.006, 200, np.random.default_rng(0))
    assert found is not None
    n_fit, d_fit, inl = found
    assert float(n_fit @ n) > math.cos(math.radians(0.5)) and abs(d_fit - d) < 0.002
    assert d_fit > 0  # oriented towards the camera
    assert (inl < 6000).mean() > 0.97 and len(inl) > 0.97 * 6000
    assert ransac_plane(pts[:2], 0.006, 10, np.random.default_rng(0)) is None


def test_ransac_plane_is_the_same_on_any_number_of_threads(tmp_path):
    """The workspace estimate's planes used to depend on the thread count (open3d's RANSAC):
    the same scene chose another support on 1 and 2 cores. The result must not."""
    import os
    import subprocess
    import sys

    np.save(tmp_path / "cloud.npy", _noisy_plane_cloud()[0])
    code = ("import sys, numpy as np; from studio.geometry import ransac_plane; "
            "n, d, i = ransac_plane(np.load(sys.argv[1]), 0.006, 300, np.random.default_rng(1)); "
            "print(repr((n.tolist(), d, int(i.sum()))))")
    out = {t: subprocess.run([sys.executable, "-c", code, str(tmp_path / "cloud.npy")],
                             capture_output=True, text=True, check=True,
                             env={**os.environ, "OMP_NUM_THREADS": t,
                                  "OPENBLAS_NUM_THREADS": t, "MKL_NUM_THREADS": t}).stdout
           for t in ("1", "2")}
    assert out["1"] == out["2"] and out["1"].strip()
