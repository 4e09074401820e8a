"""Footprint matching: the fast path equals the reference; hand-worked scores, yaws, penalties."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from studio.errors import StudioError
from studio.footprints import footprint_kernel, gripper_from_image, load_gripper, load_library, parse_gripper
from studio.matching import (
    MatchParams, score_terms, footprint_weights, match_footprints, match_reference,
    plan_channels, rotations_deg,
)
from tests.conftest import REPO


def random_inputs(h=48, w=64, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.random((h, w)).astype(np.float32)
    n = rng.normal(size=(h, w, 3))
    n[..., 2] -= 2.0
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return q, n.astype(np.float32)


def all_footprints(tmp_path=None):
    fps = [f for g in load_library(REPO / "footprints") for f in g.footprints()]
    fps += load_gripper(REPO / "footprints" / "extra" / "foam-pad.yaml").footprints()
    return fps


def assert_equal(fast, ref, q, n):
    """O_Q equal to 1e-5; where the argmax differs, the fast path's channel is optimal too."""
    assert np.abs(fast.o_q - ref.o_q).max() <= 1e-5
    differ = np.argwhere((fast.o_type != ref.o_type) | (fast.o_rot != ref.o_rot))
    for v, u in differ[:200]:
        ch = fast.channel_at(v, u)
        got = score_terms(q, n, fast.footprints[ch.footprint], fast.params, ch.yaw_deg,
                                  int(v), int(u), ch.weight).score
        assert got == pytest.approx(float(ref.o_q[v, u]), abs=1e-5), (v, u)


@pytest.mark.slow
@pytest.mark.parametrize("per_cup", [False, True])
@pytest.mark.parametrize("edge_sigma", [0.15, 0.0])
def test_fast_path_equals_reference_for_every_footprint(per_cup, edge_sigma):
    q, n = random_inputs()
    fps = all_footprints()
    p = MatchParams(px_per_mm=0.35, rotation_step_deg=15, per_cup=per_cup, edge_sigma=edge_sigma)
    assert_equal(match_footprints(q, n, fps, p), match_reference(q, n, fps, p), q, n)


@pytest.mark.parametrize("name", ["linear-3cup", "quad-4cup", "single-cup"])
def test_fast_path_equals_reference_per_gripper_5deg(name):
    """Every rotation at the default 5 degree resolution and every activation group."""
    q, n = random_inputs(40, 52, seed=3)
    fps = load_gripper(REPO / "footprints" / f"{name}.yaml").footprints()
    p = MatchParams(px_per_mm=0.3, rotation_step_deg=5)
    fast, ref = match_footprints(q, n, fps, p), match_reference(q, n, fps, p)
    assert_equal(fast, ref, q, n)
    assert len(fast.channels) == len(fps) * len(rotations_deg(fps[0].gripper.symmetry_deg, 5))


def test_fast_path_equals_reference_for_an_image_footprint(tmp_path):
    img = np.zeros((40, 60), np.uint8)
    cv2.ellipse(img, (20, 20), (12, 6), 30, 0, 360, 255, -1)
    cv2.rectangle(img, (40, 10), (50, 30), 255, -1)
    cv2.imwrite(str(tmp_path / "fp.png"), img)
    fps = gripper_from_image(tmp_path / "fp.png", mm_per_px=1.0, symmetry_deg=180).footprints()
    q, n = random_inputs(36, 44, seed=5)
    p = MatchParams(px_per_mm=0.5, rotation_step_deg=20)
    assert_equal(match_footprints(q, n, fps, p), match_reference(q, n, fps, p), q, n)


def test_reference_fft_equals_direct_convolution():
    """The reference's FFT correlation equals torch conv2d with the full kernel (float64)."""
    q, n = random_inputs(30, 34, seed=7)
    fp = load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()[0]
    p = MatchParams(px_per_mm=0.3, rotation_step_deg=180, footprint_preference=0.0)
    ref = match_reference(q, n, [fp], p)
    k, (oy, ox), _ = footprint_kernel(fp.cups, 0.3, 0.0)
    x = torch.from_numpy(np.concatenate([q[None], np.moveaxis(n, -1, 0)]).astype(np.float64))[:, None]
    kt = torch.from_numpy(k.astype(np.float64))[None, None] / k.sum()
    pad = (ox, k.shape[1] - 1 - ox, oy, k.shape[0] - 1 - oy)
    y = torch.nn.functional.conv2d(torch.nn.functional.pad(x, pad), kt)[:, 0].numpy()
    var = np.clip(1 - (y[1:] ** 2).sum(0), 0, None)
    direct = y[0] / (1 + var / 0.15**2)
    np.testing.assert_allclose(ref.o_q, direct, atol=1e-6)


def test_uniform_plane_scores_the_largest_footprint():
    h, w = 80, 120
    q = np.ones((h, w), np.float32)
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    fps = load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()
    p = MatchParams(px_per_mm=0.4, rotation_step_deg=30, footprint_preference=0.1)
    res = match_footprints(q, n, fps, p)
    # centre: all footprints inside, A = 1, F_Std = 0, score = preference weight; 'all' wins
    assert res.o_q[40, 60] == pytest.approx(1.0, abs=1e-6)
    assert res.footprints[res.o_type[40, 60]].group == "all"
    w = footprint_weights(fps, 0.1)
    assert w[1] == pytest.approx((1 / 3) ** 0.1)  # centre cup: a third of the contact area
    # near the left border the 3-cup footprint hangs out; the one-cup 'centre' wins at yaw 0..
    assert res.o_q[40, 2] < 1.0


def test_edge_wrapping_penalty_on_a_crease():
    """Two cups on two faces at 90 degrees: F_Std = sqrt(1/2), score = A / (1 + 0.5 / s^2)."""
    h, w = 60, 100
    q = np.ones((h, w), np.float32)
    n = np.zeros((h, w, 3), np.float32)
    s = math.sqrt(0.5)
    n[:, :50] = [s, 0, -s]
    n[:, 50:] = [-s, 0, -s]
    g = parse_gripper({"name": "pair", "symmetry_deg": 180,
                       "cups": [{"id": "a", "x": -20, "y": 0, "radius": 8},
                                {"id": "b", "x": 20, "y": 0, "radius": 8}]})
    fp = g.footprints()[0]
    p = MatchParams(px_per_mm=0.5, rotation_step_deg=90, edge_sigma=0.15, footprint_preference=0)
    at = score_terms(q, n, fp, p, 0.0, 30, 50)   # one cup per face
    assert at.f_std == pytest.approx(s, abs=1e-6)
    assert at.score == pytest.approx(1 / (1 + 0.5 / 0.15**2), abs=1e-6)
    assert at.score_no_penalty == pytest.approx(1.0)
    res = match_footprints(q, n, [fp], p)
    # at the crease the footprint turns to 90 deg (both cups on the crease line: F_Std 0.707 too
    # for the discs' halves) or stays; away from it, yaw 0 on one face scores 1 (to 1e-5: the
    # float32 normals have |n|^2 = 1 - 6e-8, which the penalty multiplies by 1 / sigma^2 = 44)
    assert res.o_q[30, 20] == pytest.approx(1.0, abs=1e-5)
    ref = match_reference(q, n, [fp], p)
    assert abs(float(res.o_q[30, 20]) - float(ref.o_q[30, 20])) <= 1e-5  # as assert_equal
    assert res.o_q[30, 50] < 0.1
    off = match_footprints(q, n, [fp], MatchParams(px_per_mm=0.5, rotation_step_deg=90,
                                                   edge_sigma=0.0, footprint_preference=0))
    assert off.o_q[30, 50] == pytest.approx(1.0, abs=1e-6)  # without the penalty: wrapped


def test_yaw_follows_an_elongated_strip():
    h, w = 90, 90
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    fp = [f for f in load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()
          if f.group == "all"]
    p = MatchParams(px_per_mm=0.5, rotation_step_deg=15)
    for yaw_true in (0, 60, 90, 135):
        q = np.zeros((h, w), np.float32)
        L = 80
        c, s = math.cos(math.radians(yaw_true)), math.sin(math.radians(yaw_true))
        cv2.line(q, (int(45 - L * c), int(45 - L * s)), (int(45 + L * c), int(45 + L * s)), 1.0, 13)
        res = match_footprints(q, n, fp, p)
        assert res.yaw_deg_at(45, 45) == pytest.approx(yaw_true), yaw_true


def test_per_cup_mode_rejects_a_leaking_cup():
    h, w = 50, 90
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = -1
    q = np.ones((h, w), np.float32)
    q[:, 60:] = 0.0  # the right cup of a pair centred at u=45 (+20 mm = 10 px .. ) leaks
    g = parse_gripper({"name": "pair", "symmetry_deg": 360,
                       "cups": [{"id": "a", "x": -30, "y": 0, "radius": 8},
                                {"id": "b", "x": 30, "y": 0, "radius": 8}]})
    fp = g.footprints()
    p_mean = MatchParams(px_per_mm=0.5, rotation_step_deg=360)
    p_min = MatchParams(px_per_mm=0.5, rotation_step_deg=360, per_cup=True)
    at_mean = score_terms(q, n, fp[0], p_mean, 0.0, 25, 50)
    at_min = score_terms(q, n, fp[0], p_min, 0.0, 25, 50)
    assert at_mean.score == pytest.approx(0.5, abs=1e-6)   # one of two cups fully off
    assert at_min.score == pytest.approx(0.0, abs=1e-6)
    assert match_footprints(q, n, fp, p_min).o_q[25, 50] == pytest.approx(0.0, abs=1e-6)
    assert match_footprints(q, n, fp, p_mean).o_q[25, 50] == pytest.approx(0.5, abs=1e-6)


def test_rotation_invariant_footprint_is_evaluated_once():
    fp = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()
    chans = plan_channels(fp, MatchParams(px_per_mm=1.0, rotation_step_deg=5))
    assert len(chans) == 72
    assert sum(c.duplicate_of is None for c in chans) == 1


def test_bad_inputs():
    q, n = random_inputs(10, 12)
    fp = load_gripper(REPO / "footprints" / "single-cup.yaml").footprints()
    p = MatchParams(px_per_mm=0.5)
    bad = q.copy()
    bad[0, 0] = np.nan
    with pytest.raises(StudioError, match="NaN"):
        match_footprints(bad, n, fp, p)
    with pytest.raises(StudioError, match="normals"):
        match_footprints(q, n[..., :2], fp, p)
    with pytest.raises(StudioError, match="px_per_mm"):
        match_footprints(q, n, fp, MatchParams(px_per_mm=0.0))
    with pytest.raises(StudioError, match="rotation_step_deg"):
        match_footprints(q, n, fp, MatchParams(px_per_mm=1, rotation_step_deg=0))
    with pytest.raises(StudioError, match="larger than the image"):
        match_footprints(q, n, fp, MatchParams(px_per_mm=99))


@pytest.mark.slow
def test_compiled_backend_ran_and_gives_the_eager_maps(monkeypatch):
    from studio.matching import backend_override

    q, n = random_inputs(32, 40, seed=11)
    fps = load_gripper(REPO / "footprints" / "quad-4cup.yaml").footprints()
    p = MatchParams(px_per_mm=0.3, rotation_step_deg=30)
    with backend_override("compiled"):
        compiled = match_footprints(q, n, fps, p)
    assert compiled.backend == "compiled"  # torch.compile ran: no fallback to eager
    monkeypatch.setenv("STUDIO_MATCH_BACKEND", "eager")
    eager = match_footprints(q, n, fps, p)
    assert eager.backend == "eager"
    assert np.abs(compiled.o_q - eager.o_q).max() < 1e-6
    assert np.array_equal(compiled.o_type, eager.o_type)


@pytest.mark.slow
def test_compiled_matching_restores_the_process_wide_compiler_settings():
    """The kernels' dynamo settings hold only during a matching call, and are restored after."""
    import torch._dynamo
    import torch.fx.experimental._config as fx_config

    from studio.matching import backend_override
    from studio.matching.kernels import compile_settings

    dyn = torch._dynamo.config
    with dyn.patch(cache_size_limit=3), fx_config.patch(use_duck_shape=True):
        with compile_settings():
            assert (dyn.cache_size_limit, fx_config.use_duck_shape) == (64, False)
            with compile_settings():  # nested (another thread matching): still in force
                pass
            assert (dyn.cache_size_limit, fx_config.use_duck_shape) == (64, False)
        assert (dyn.cache_size_limit, fx_config.use_duck_shape) == (3, True)
        q, n = random_inputs(24, 30, seed=3)
        with backend_override("compiled"):
            r = match_footprints(q, n, all_footprints()[:2], MatchParams(px_per_mm=0.4))
        assert r.backend == "compiled"
        assert (dyn.cache_size_limit, fx_config.use_duck_shape) == (3, True)


def test_backend_override_is_per_thread():
    import threading

    from studio.matching import backend_override, match_backend

    seen = {}
    with backend_override("eager"):
        assert match_backend() == "eager"
        t = threading.Thread(target=lambda: seen.setdefault("other", match_backend()))
        t.start()
        t.join()
    assert seen["other"] == match_backend()  # the other thread was not affected
    with pytest.raises(StudioError, match="unknown backend"):
        with backend_override("fast"):
            match_backend()


@pytest.mark.slow
def test_kernels_compiled_on_small_images_serve_real_scenes_without_recompiling():
    """The dashboard's warm-up compiles on two tiny images; a real scene must not recompile.

    With dynamo's duck shapes the warm-up kernels carried guards on view offsets that happened
    to coincide, and the first edit after warm-up recompiled for 15-20 s.
    """
    from torch._dynamo.utils import counters

    from studio.app.recompute import warm_up_steps
    from studio.matching import backend_override

    lib = [load_gripper(REPO / "footprints" / "linear-3cup.yaml")]
    with backend_override("compiled"):
        for step in warm_up_steps(lib, extra_arities=range(0)):  # mean and per-cup, 1-3 cups
            step()
        before = sum(counters["stats"].values()), dict(counters["frames"])
        for (h, w), ppm in (((160, 256), 0.8), ((120, 200), 1.1)):
            q, n = random_inputs(h, w, seed=w)
            r = match_footprints(q, n, lib[0].footprints(), MatchParams(px_per_mm=ppm))
            assert r.backend == "compiled"
    assert (sum(counters["stats"].values()), dict(counters["frames"])) == before, \
        "a real-sized scene recompiled the matching kernels"


@pytest.mark.slow
@pytest.mark.parametrize("per_cup", [False, True])
@pytest.mark.parametrize("backend", ["native", "compiled", "eager"])
def test_every_backend_equals_the_reference(backend, per_cup):
    from studio.matching import backend_override

    q, n = random_inputs(40, 52, seed=5)
    fps = all_footprints()
    p = MatchParams(px_per_mm=0.45, rotation_step_deg=15, per_cup=per_cup)
    with backend_override(backend):
        fast = match_footprints(q, n, fps, p)
    assert fast.backend == backend
    assert_equal(fast, match_reference(q, n, fps, p), q, n)


def test_native_kernel_is_the_eager_maths_bit_for_bit():
    from studio.matching import backend_override

    q, n = random_inputs(37, 61, seed=8)
    fps = all_footprints()
    for per_cup in (False, True):
        p = MatchParams(px_per_mm=0.5, rotation_step_deg=10, per_cup=per_cup)
        with backend_override("native"):
            nat = match_footprints(q, n, fps, p)
        with backend_override("eager"):
            eag = match_footprints(q, n, fps, p)
        assert (nat.backend, eag.backend) == ("native", "eager")  # the C kernel ran
        assert np.array_equal(nat.o_q, eag.o_q)
        assert np.array_equal(nat.o_type, eag.o_type) and np.array_equal(nat.o_rot, eag.o_rot)


@pytest.fixture
def fresh_native(monkeypatch, tmp_path):
    """The native module as in a new process, with an empty kernel cache in tmp_path."""
    from studio.matching import native

    monkeypatch.setattr(native, "_lib", None)
    monkeypatch.setattr(native, "_failed", None)
    monkeypatch.setenv("STUDIO_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("STUDIO_MATCH_BACKEND", raising=False)
    return native


def test_without_a_compiler_auto_is_eager_one_shot_and_compiled_long_running(fresh_native,
                                                                            monkeypatch):
    from studio.matching import kernels

    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(kernels, "_long_running", False)
    assert kernels.match_backend() == "eager"
    assert not fresh_native.native_available()
    kernels.set_long_running()
    assert kernels.match_backend() == "compiled"
    with kernels.backend_override("native"):  # asked for but unavailable: the same maths, eager
        assert kernels.match_backend() == "eager"
    q, n = random_inputs(20, 24)
    with kernels.backend_override("native"):
        r = match_footprints(q, n, load_gripper(REPO / "footprints" / "single-cup.yaml")
                             .footprints(), MatchParams(px_per_mm=0.5))
    assert r.backend == "eager"


def test_kernel_is_built_once_into_the_cache_and_loaded_without_a_compiler(fresh_native,
                                                                          monkeypatch, tmp_path):
    assert fresh_native.native_available()
    built = list((tmp_path / "kernels").glob("match-*.so"))
    assert len(built) == 1 and not list((tmp_path / "kernels").glob(".build-*"))
    monkeypatch.setattr(fresh_native, "_lib", None)  # a later process: no compiler needed
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert fresh_native.native_available()
    assert list((tmp_path / "kernels").glob("match-*.so")) == built


def _native_backend_ran(q, n, fps, p) -> str:
    """The backend that matched when asked for the native one (in a forked child)."""
    from studio.matching import backend_override

    with backend_override("native"):
        return match_footprints(q, n, fps, p).backend


def test_native_kernel_works_in_a_forked_child_after_use_in_the_parent():
    import multiprocessing as mp

    from studio.matching import backend_override

    q, n = random_inputs(30, 34, seed=3)
    fps = load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()
    p = MatchParams(px_per_mm=0.4, rotation_step_deg=30)
    with backend_override("native"):
        parent = match_footprints(q, n, fps, p)
    assert parent.backend == "native"
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:  # the parent's row threads do not exist in the child
        child = pool.apply_async(_match_native, (q, n, fps, p)).get(timeout=120)
        backend = pool.apply_async(_native_backend_ran, (q, n, fps, p)).get(timeout=120)
    assert backend == "native" and np.array_equal(parent.o_q, child)


def _match_native(q, n, fps, p):
    from studio.matching import backend_override

    with backend_override("native"):
        return match_footprints(q, n, fps, p).o_q


def test_native_kernel_refuses_buffers_it_would_overrun():
    """The raw-pointer kernel checks its buffers with real errors (not asserts, which -O drops)."""
    from studio.matching.native import native_available, native_update

    if not native_available():
        pytest.skip("native kernel not built here")
    best, arg = np.zeros((8, 8), np.float32), np.zeros((8, 8), np.int32)
    ok = np.zeros((4, 10, 10), np.float32)
    args = ([0, 1], [1.0], [1.0], [1.0], [0], 0.0, False)
    native_update(best, arg, [(ok, 1, 1)], *args)  # a window inside the map: fine
    with pytest.raises(ValueError, match="best / arg"):
        native_update(best.astype(np.float64), arg, [(ok, 1, 1)], *args)
    with pytest.raises(ValueError, match="cover the output window"):
        native_update(best, arg, [(ok, 3, 0)], *args)  # rows 3..11 of a 10-row map


def test_native_kernel_over_several_column_tiles_is_the_eager_maths_bit_for_bit(monkeypatch):
    """Images wider than one column tile, with a width that is no multiple of the vector
    lanes: tiles, vector body and scalar tail all give the eager path's maps exactly."""
    from studio.matching import backend_override, native

    monkeypatch.setattr(native, "TILE_COLUMNS", 64)
    q, n = random_inputs(23, 203, seed=11)
    fps = load_gripper(REPO / "footprints" / "linear-3cup.yaml").footprints()
    for per_cup in (False, True):
        p = MatchParams(px_per_mm=0.4, rotation_step_deg=20, per_cup=per_cup)
        with backend_override("native"):
            nat = match_footprints(q, n, fps, p)
        with backend_override("eager"):
            eag = match_footprints(q, n, fps, p)
        assert nat.backend == "native"
        assert np.array_equal(nat.o_q, eag.o_q)
        assert np.array_equal(nat.o_type, eag.o_type) and np.array_equal(nat.o_rot, eag.o_rot)


@pytest.mark.parametrize("shape, mask_shape, pad", [((30, 41), (7, 9), 6), ((12, 13), (11, 5), 8),
                                                     ((1, 1), (3, 3), 1), ((40, 7), (9, 9), 4)])
def test_native_correlation_equals_a_float64_sum_of_shifted_images(shape, mask_shape, pad):
    """The C correlation (runs of mask pixels over float64 prefix sums) is the float64 sum of
    the image shifted by every mask pixel, up to one float32 rounding; zero beyond its reach."""
    from studio.matching import native

    if not native.native_available():
        pytest.skip("no C compiler for the native kernel")
    rng = np.random.default_rng(sum(shape) + sum(mask_shape))
    h, w = shape
    mask = rng.random(mask_shape) > 0.4
    mask[mask_shape[0] // 2, mask_shape[1] // 2] = True
    x = np.zeros((4, h + 2 * pad, w + 2 * pad), np.float32)
    x[:, pad:pad + h, pad:pad + w] = rng.random((4, h, w))
    got = native.native_correlate(x, mask, pad, (h, w))
    hy, hx = mask_shape[0] // 2, mask_shape[1] // 2
    big = np.zeros((4, h + 4 * pad, w + 4 * pad))  # room for every shift
    big[:, 2 * pad:2 * pad + h, 2 * pad:2 * pad + w] = x[:, pad:pad + h, pad:pad + w]
    want = np.zeros(x.shape)
    for y, c in zip(*np.nonzero(mask)):
        dy, dx = y - hy, c - hx
        want += big[:, pad + dy:pad + dy + x.shape[1], pad + dx:pad + dx + x.shape[2]]
    reach = np.zeros(x.shape[1:], bool)
    reach[pad - hy:pad + h + hy, pad - hx:pad + w + hx] = True
    want[:, ~reach] = 0.0
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)  # one float32 rounding
    dy, a, b = native.mask_runs(mask)
    assert int((b - a + 1).sum()) == int(mask.sum()) and (a <= b).all()


@pytest.mark.parametrize("per_cup", [False, True])
def test_native_skips_pixels_that_see_no_quality_and_gives_the_full_maps(monkeypatch, per_cup):
    """The native path scores only the spans of pixels with some Q > 0 within the footprints'
    reach: the maps are bit for bit those of scoring every pixel (elsewhere every channel
    scores exactly 0, channel 0 wins the tie), also with no Q > 0 at all."""
    from studio.matching import backend_override, fast, native

    if not native.native_available():
        pytest.skip("native kernel not built here")
    q, n = random_inputs(90, 150, seed=5)
    q[:, :40] = 0.0  # zero Q left, an island in the middle, zero below
    q[30:40, 60:70] = 0.0
    q[60:] = 0.0
    q[75, 20] = 0.7  # one lone graspable pixel in the zero region
    fps = all_footprints()
    p = MatchParams(px_per_mm=0.3, rotation_step_deg=15, per_cup=per_cup)
    reach = []
    orig = fast.live_spans
    monkeypatch.setattr(fast, "live_spans", lambda qq, r: reach.append(r) or orig(qq, r))
    for qq, rows in ((q, 16), (q, 1), (np.zeros_like(q), 16)):
        monkeypatch.setattr(fast, "SPAN_ROWS", rows)  # 1: spans as tight as rows allow
        with backend_override("native"):
            skip = match_footprints(qq, n, fps, p)
            spans = orig(np.clip(qq, 0, 1), reach[-1])
            monkeypatch.setattr(fast, "live_spans", lambda qq, r: None)
            full = match_footprints(qq, n, fps, p)
            monkeypatch.setattr(fast, "live_spans", orig)
        assert sum((b - a) * (d - c) for a, b, c, d in spans) < qq.size  # some pixels skipped
        assert skip.backend == full.backend == "native"
        for name in ("o_q", "o_type", "o_rot"):
            assert np.array_equal(getattr(skip, name), getattr(full, name)), name
