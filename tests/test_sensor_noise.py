"""Depth noise estimate, geometry scales that follow it, and camera invariance of Q."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from studio.cli import main
from studio.params import DetectParams
from studio.params.stages import GeometryParams
from studio.pipeline import prepare
from studio.quality.base import get_quality_source
from studio.scene_io import load_scene
from studio.sensor_noise import NOISE_SCALES, depth_noise_m, noise_adapted

H, W = 240, 320


def _tilted_plane() -> np.ndarray:
    """Depth (m) of a plane tilted about both image axes, 0.8-1.1 m."""
    v, u = np.mgrid[0:H, 0:W]
    return (0.8 + 0.0006 * u + 0.0004 * v).astype(np.float32)


@pytest.mark.parametrize("sigma_m", [0.0005, 0.003, 0.012])
def test_white_noise_on_a_tilted_plane_is_measured(sigma_m):
    rng = np.random.default_rng(0)
    z = _tilted_plane() + rng.normal(0, sigma_m, (H, W)).astype(np.float32)
    est = depth_noise_m(z, np.ones((H, W), bool))
    assert est == pytest.approx(sigma_m, rel=0.15)


def test_correlated_noise_edges_and_holes():
    rng = np.random.default_rng(1)
    blobs = cv2.GaussianBlur(rng.normal(0, 1, (H, W)), (0, 0), 2)
    z = _tilted_plane() + (0.005 * blobs / blobs.std()).astype(np.float32)
    z[:, W // 2:] -= 0.15  # a depth edge: an outlier column, not noise
    measured = rng.random((H, W)) > 0.3  # 30 % holes
    est = depth_noise_m(z, measured)
    assert 0.5 * 0.005 < est < 1.5 * 0.005  # stereo-like noise, correlated over a few pixels
    assert depth_noise_m(_tilted_plane(), np.ones((H, W), bool)) < 1e-4  # a clean plane
    assert depth_noise_m(z, np.zeros((H, W), bool)) == 0.0  # nothing measured


def test_scales_follow_the_noise_and_never_drop_below_the_defaults():
    p = GeometryParams()
    assert noise_adapted(p, 0.0004) is p  # a Zivid-class camera: unchanged
    assert noise_adapted(p, float("nan")) is p
    q = noise_adapted(p, 0.010)
    a, b, c = NOISE_SCALES
    assert (q.smooth_mm, q.normal_step_mm, q.std_window_mm) == pytest.approx((10 * a, 10 * b, 10 * c))
    q.validate()
    assert noise_adapted(dataclasses.replace(p, adapt_to_noise=False), 0.010).std_window_mm == \
        p.std_window_mm


def _render(tmp_path, camera: str, distance: float) -> str:
    """The same synthetic tote (typical, seed 7) seen straight down by ``camera``."""
    out = tmp_path / f"{camera}_{distance}"
    assert main(["synth", str(out), "--category", "typical", "--seed", "7", "--size", "320x240",
                 "--camera", camera, "--scene", "tote", "--pose", "random", "--max-tilt", "0",
                 "--distance", f"{distance}:{distance}", "--workers", "1"]) == 0
    return str(out / "typical_0000")


def _object_q(path: str, source: str, params: DetectParams) -> dict[int, float]:
    """Median Q per object (instance ids with at least 40 visible pixels)."""
    p = prepare(load_scene(path), params, quality_source=get_quality_source(source)[0])
    inst = p.scene.instances
    return {int(i): float(np.median(p.quality[inst == i])) for i in np.unique(inst)
            if i and (inst == i).sum() >= 40}


def _mean_gap(a: dict[int, float], b: dict[int, float]) -> float:
    common = sorted(set(a) & set(b))
    assert len(common) >= 5
    return float(np.mean([abs(a[i] - b[i]) for i in common]))


@pytest.mark.slow
@pytest.mark.parametrize("source", ["analytic", "network"])
def test_q_on_objects_agrees_across_cameras_and_distances(tmp_path, source):
    """Zivid Two at 0.7 m against a RealSense D435 (mm-scale stereo noise) at 0.6 and 0.9 m,
    per object the median Q on its pixels, gap = mean absolute difference over the objects.

    The network (the default Q) agrees within 0.15 at both distances. The analytic Q,
    (1 - S_Std) on the foreground, agrees within 0.15 at 0.6 m (6 mm of noise); at 0.9 m
    (10.5 mm) the noise-adapted scales widen the low-Q band along every edge to several
    centimetres, so small objects lose Q whatever the scales: there the claim is that adapting
    the scales removes most of the gap the paper's fixed scales leave (adapted <= 0.6 x fixed
    on the mean of both distances). One scene on one CPU is not a bound to tune to: on two
    CPUs the same code measured 0.08 / 0.14 and 0.08 / 0.25 (analytic, adapted) on two machines."""
    ref_path = _render(tmp_path, "zivid-two", 0.7)
    others = [_render(tmp_path, "realsense-d435", d) for d in (0.6, 0.9)]
    # the workspace off: from the empty-bin image it drops a noisy camera's low object parts
    # with its noise-aware margin, the same with either scales, which is not what this compares
    params = DetectParams().replace(workspace="off")
    ref = _object_q(ref_path, source, params)
    gaps = [_mean_gap(ref, _object_q(o, source, params)) for o in others]
    if source == "network":
        assert max(gaps) <= 0.15, gaps
        return
    assert gaps[0] <= 0.15, gaps
    fixed = params.replace(adapt_to_noise=False)
    fixed_ref = _object_q(ref_path, source, fixed)
    fixed_gaps = [_mean_gap(fixed_ref, _object_q(o, source, fixed)) for o in others]
    assert min(fixed_gaps) > 0.15, fixed_gaps  # the paper's scales miss the bound at both
    assert np.mean(gaps) <= 0.6 * np.mean(fixed_gaps), (gaps, fixed_gaps)


def test_depth_steps_and_collision_bands_follow_the_noise():
    from studio.params.stages import PoseParams
    from studio.sensor_noise import STEP_NOISE_SCALE, noise_adapted_poses
    from tests.test_collision import _check, _cloud

    p = PoseParams()
    assert noise_adapted_poses(p, 0.0005) is p
    assert noise_adapted_poses(p, 0.004).depth_step_mm == pytest.approx(STEP_NOISE_SCALE * 4)
    # a floor 1 m away with 6 mm of correlated axial noise: knowing the noise, the check no
    # longer takes the floor's own bumps beside the cup for obstacles (clearance up by > 4 mm)
    from studio.collision import check_collisions
    from tests.test_collision import K, SINGLE
    pts, valid = _cloud()
    rng = np.random.default_rng(3)
    bumps = cv2.GaussianBlur(rng.normal(0, 1, pts.shape[:2]), (0, 0), 3)
    pts = pts * (1 + 0.006 * bumps / bumps.std())[..., None].astype(np.float32)
    args = (np.array([[0.0, 0.0, 1.0]]), np.eye(3)[None], [SINGLE], pts, valid, K)
    blind, aware = check_collisions(*args), check_collisions(*args, noise_m=0.006)
    assert not blind[0][0] and aware[1][0] > blind[1][0] + 4.0
    assert _check(*_cloud())[0][0]  # the clean floor stays free
