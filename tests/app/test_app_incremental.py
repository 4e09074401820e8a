"""Incremental matching equals the core's match_and_pose and re-matches only edited grippers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.app import editing
from studio.app.incremental import IncrementalMatcher
from studio.pipeline import DetectParams, match_and_pose, prepare
from studio.scene_io import load_scene

PARAMS = DetectParams(quality="analytic", max_side_px=160)


@pytest.fixture(scope="module")
def prepared(scenes_root: Path):
    """bin-a prepared at 160 px with analytic Q."""
    return prepare(load_scene(scenes_root / "bin-a"), PARAMS)


def assert_same(inc, ref) -> None:
    """Same maps (up to float32 rounding of the rescale) and the same grasps."""
    a, b = inc.match, ref.match
    np.testing.assert_allclose(a.o_q, b.o_q, rtol=1e-5, atol=1e-7)
    # Where O_Q = 0 no footprint touches any quality and the argmax is arbitrary (the core's
    # filter2D leaves -1e-9 noise there, clipped to 0 in O_Q): compare where it means something.
    scored = b.o_q > 1e-6
    assert scored.mean() > 0.2
    assert np.mean(a.o_type[scored] == b.o_type[scored]) > 0.999
    assert np.mean(a.o_rot[scored] == b.o_rot[scored]) > 0.999
    assert [f.label for f in a.footprints] == [f.label for f in b.footprints]
    assert [(c.index, c.footprint, c.rotation, c.yaw_deg) for c in a.channels] == \
        [(c.index, c.footprint, c.rotation, c.yaw_deg) for c in b.channels]
    np.testing.assert_allclose([c.weight for c in a.channels], [c.weight for c in b.channels],
                               rtol=1e-6)
    key = [(g.gripper, g.activation_group, tuple(g.pixel), g.yaw_deg) for g in inc.grasps]
    assert key == [(g.gripper, g.activation_group, tuple(g.pixel), g.yaw_deg) for g in ref.grasps]
    np.testing.assert_allclose([g.score for g in inc.grasps], [g.score for g in ref.grasps],
                               rtol=1e-5)
    # the collision check runs in the dashboard too: same verdicts, same rejected candidates
    assert [g.collision_free for g in inc.grasps] == [g.collision_free for g in ref.grasps]
    assert all(g.collision_free is not None for g in inc.grasps)
    np.testing.assert_allclose([g.clearance_mm for g in inc.grasps],
                               [g.clearance_mm for g in ref.grasps], rtol=1e-5)
    assert [(g.gripper, tuple(g.pixel)) for g in inc.rejected] == \
        [(g.gripper, tuple(g.pixel)) for g in ref.rejected]


@pytest.mark.parametrize("preference", [0.0, 0.1, 0.7])
def test_equal_to_matching_the_library_at_once(prepared, fixture_library,
                                               preference: float) -> None:
    lib = list(fixture_library)
    p = PARAMS.replace(footprint_preference=preference)
    assert_same(IncrementalMatcher().match_and_pose(prepared, lib, p),
                match_and_pose(prepared, lib, p))


def test_only_the_edited_gripper_is_rematched(prepared, fixture_library) -> None:
    lib = list(fixture_library)
    p = PARAMS
    m = IncrementalMatcher()
    m.match_and_pose(prepared, lib, p)
    assert m.rematched == ["linear-3cup", "quad-4cup", "single-cup"]
    # A bigger cup makes linear-3cup the largest footprint: every weight changes by a factor.
    lib[0] = editing.set_cup(lib[0], "b", x_mm=0.0, y_mm=0.0, radius_mm=24.0)
    inc = m.match_and_pose(prepared, lib, p)
    assert m.rematched == ["linear-3cup"]
    assert_same(inc, match_and_pose(prepared, lib, p))
    m.match_and_pose(prepared, lib, p.replace(edge_sigma=0.3))  # a parameter: everything
    assert m.rematched == ["linear-3cup", "quad-4cup", "single-cup"]
