"""Click-to-probe on a bundled sample scene: the breakdown agrees with the matching and the
reasons name what the pipeline did."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.errors import StudioError
from studio.pipeline import Detection, detect
from studio.probe import pixel_from_ray, probe, probe_markdown

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def det() -> Detection:
    """The default library on a sample scene (analytic Q, 320 px)."""
    return detect(REPO / "sample_scenes" / "typical_0000", quality="analytic", max_side_px=320)


def test_probe_at_a_grasp_reports_it_and_its_terms(det: Detection) -> None:
    g = det.grasps[0]
    p = probe(det, *g.pixel)
    assert p.grasp_rank == 0 and p.reasons == ()
    assert p.best.label == f"{g.gripper}/{g.activation_group}"
    assert p.best.yaw_deg == pytest.approx(g.yaw_deg)
    assert p.best.score == pytest.approx(float(det.match.o_q[g.pixel[1], g.pixel[0]]), abs=1e-4)
    assert p.grasp.score == pytest.approx(g.score, abs=1e-6)  # the gripper at its own depth
    assert [c.id for c in p.best.terms.cups] == g.cups
    text = probe_markdown(p)
    assert "This is grasp #1." in text and f"score at its own depth {g.score:.3f}" in text


def test_every_footprint_is_listed_and_none_beats_o_q(det: Detection) -> None:
    for g in det.grasps[:5]:
        u, v = g.pixel
        p = probe(det, u + 2, v + 1)
        labels = {f.label for f in p.footprints}
        assert labels == {f.label for f in det.match.footprints}
        scores = [f.score for f in p.footprints]
        assert scores == sorted(scores, reverse=True)
        # O_Q is the max over channels: the best yaw of the best footprint is O_Q
        assert max(scores) == pytest.approx(p.score, abs=1e-4)
        for f in p.footprints:
            t = f.terms
            assert 0 <= t.f_std <= 1 and 0 < t.penalty <= 1
            assert t.a == pytest.approx(np.mean([c.quality for c in t.cups]), abs=0.05)


def test_a_pixel_beside_a_grasp_names_that_grasp(det: Detection) -> None:
    g = det.grasps[0]
    u, v = g.pixel
    p = probe(det, u + 3, v + 2)
    assert p.grasp_rank is None and p.cluster == g.cluster
    assert any("grasp #1" in r for r in p.reasons), p.reasons


def test_low_quality_and_unmeasured_pixels(det: Detection) -> None:
    prep = det.prepared
    q = np.where(prep.prep.measured, prep.quality, 9)
    v, u = np.unravel_index(int(np.argmin(q)), q.shape)
    p = probe(det, int(u), int(v))
    assert any("not in a graspable area" in r for r in p.reasons), p.reasons
    assert any("below min_score" in r for r in p.reasons) == (p.score < 0.05)
    holes = np.argwhere(~prep.prep.measured)
    assert len(holes), "the sample scene has pixels without depth"
    v, u = holes[len(holes) // 2]
    p = probe(det, int(u), int(v))
    assert p.reasons == ("no depth measured at this pixel",) and p.grasp is None


def test_a_rejected_candidate_is_reported_colliding(det: Detection) -> None:
    assert det.rejected, "the sample scene has colliding candidates"
    r = det.rejected[0]
    p = probe(det, *r.pixel)
    assert any(x.startswith("colliding") for x in p.reasons), p.reasons


def test_outside_the_image_is_refused(det: Detection) -> None:
    h, w = det.prepared.quality.shape
    with pytest.raises(StudioError, match="outside the image"):
        probe(det, w, 0)


def test_a_ray_through_a_surface_point_finds_its_pixel(det: Detection) -> None:
    prep = det.prepared
    pts, meas, fx = prep.geometry.points_m, prep.prep.measured, prep.scene.intrinsics.fx
    for g in det.grasps[:5]:
        target = np.asarray(g.position)
        origin = target + np.array([0.03, -0.2, -0.35])
        u, v = pixel_from_ray(pts, meas, fx, origin, target - origin)
        assert np.linalg.norm(pts[v, u] - target) < 3 * target[2] / fx
    assert pixel_from_ray(pts, meas, fx, np.zeros(3), np.array([0.0, 0.0, -1.0])) is None
    with pytest.raises(StudioError, match="no direction"):
        pixel_from_ray(pts, meas, fx, np.zeros(3), np.zeros(3))


def test_a_pixel_outside_the_workspace_says_so() -> None:
    det = detect(REPO / "sample_scenes" / "typical_0000", quality="analytic", max_side_px=320,
                 workspace="estimate")
    prep = det.prepared
    assert prep.workspace_mask is not None, "the sample bin has an estimated workspace"
    outside = np.argwhere(prep.prep.measured & ~prep.workspace_mask)
    v, u = outside[len(outside) // 2]
    p = probe(det, int(u), int(v))
    assert p.reasons[0] == "outside the workspace (Q is 0 there)"
    assert p.quality == 0.0
