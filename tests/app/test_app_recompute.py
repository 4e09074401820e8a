"""The worker's recompute step and the shared state (no viser)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from studio.app.recompute import Recomputer, Request, edge_wrap_changes, warm_up_steps
from studio.app.state import MATCH_SCOPES, AppState, SceneEntry, scene_labels
from studio.errors import StudioError
from studio.pipeline import DetectParams
from studio.poses import Grasp
from tests.library_fixture import CUP_COUNTS


def _grasp(cluster: int, gripper: str = "g", group: str = "all", yaw: float = 0.0,
           pixel: tuple[int, int] = (10, 10), score: float = 0.9) -> Grasp:
    return Grasp([0, 0, 1], [0, 0, 0, 1], list(pixel), gripper, group, ["a"], yaw, score, 1.0,
                 cluster)


class _Det:
    """The parts of a Detection that edge_wrap_changes reads."""

    def __init__(self, grasps: list[Grasp], step: float = 5.0, px_per_mm: float = 1.0) -> None:
        self.grasps = grasps
        self.match = type("M", (), {"params": type("P", (), {"rotation_step_deg": step,
                                                                "px_per_mm": px_per_mm})})()


def test_edge_wrap_changes_pairs_by_cluster() -> None:
    chosen = [_grasp(1, "lin", "pair", 30.0), _grasp(2, "lin", "all", 90.0), _grasp(3)]
    no_pen = [_grasp(1, "lin", "all", 30.0),          # other group: changed
              _grasp(2, "lin", "all", 92.0, (12, 11)),  # same within 5 deg / 5 px: unchanged
              _grasp(3, yaw=45.0),                      # yaw changed
              _grasp(4)]                                # area without a chosen grasp
    changes = edge_wrap_changes(_Det(chosen), _Det(no_pen))
    assert [(a.cluster, None if c is None else c.cluster) for a, c in changes] == \
        [(1, 1), (3, 3), (4, None)]


def test_recomputer_caches_preparation(scenes_root: Path) -> None:
    rc = Recomputer(cache_size=2)
    p = DetectParams(quality="analytic", max_side_px=120)
    a = rc.prepared(scenes_root / "bin-a", p)
    assert rc.prepared(scenes_root / "bin-a", p) is a
    assert rc.prepared(scenes_root / "bin-a", p.replace(edge_sigma=0.3)) is a  # matching only
    assert a.scene.shape == (90, 120)
    b = rc.prepared(scenes_root / "bin-a", p.replace(max_side_px=100))
    assert b is not a and b.scene.shape == (75, 100)
    rc.prepared(scenes_root / "bin-b", p)  # evicts the oldest (cache of 2)
    assert rc.prepared(scenes_root / "bin-a", p) is not a


def test_run_with_and_without_penalty(scenes_root: Path, fixture_library) -> None:
    lib = tuple(fixture_library)
    p = DetectParams(quality="analytic", max_side_px=120)
    req = Request(1, scenes_root / "bin-a", lib, p, True, 0.0)
    out = Recomputer().run(req)
    assert out.no_penalty is not None and out.no_penalty.params.edge_sigma == 0.0
    assert out.detection.params.edge_sigma == 0.15 and out.grasps
    # Without the penalty no score can be lower: g(F_Std) <= 1.
    assert out.no_penalty.match.o_q.max() >= out.detection.match.o_q.max()
    plain = Recomputer().run(dataclasses.replace(req, debug_edge=False))
    assert plain.no_penalty is None


def test_warm_up_covers_library_cup_counts_first(fixture_library) -> None:
    assert sorted({len(f.cups) for g in fixture_library for f in g.footprints()}) == \
        list(CUP_COUNTS)
    steps = list(warm_up_steps(fixture_library, range(1, 7)))
    extra = set(range(1, 7)) - set(CUP_COUNTS)
    assert len(steps) == 2 * len(CUP_COUNTS) + 2 * len(extra)  # library counts x 2 modes first
    single = [g for g in fixture_library if g.name == "single-cup"]  # one footprint of 1 cup
    assert len(list(warm_up_steps(single, range(1, 7)))) == 2 * 1 + 2 * 5


def test_scene_labels_are_unique() -> None:
    paths = [Path("/a/x"), Path("/b/x"), Path("/c/y"), Path("/b/x")]
    labels = scene_labels(paths)
    assert labels == ["a/x", "b/x", "y", "b/x (2)"] and len(set(labels)) == 4


def test_state_scope_and_name_clash(fixture_library) -> None:
    lib = list(fixture_library)
    st = AppState([SceneEntry("s", Path("/s"))], list(lib), DetectParams())
    assert [g.name for g in st.matched_grippers()] == [g.name for g in lib]
    st.match_scope = MATCH_SCOPES[1]
    assert [g.name for g in st.matched_grippers()] == [lib[0].name]
    clash = dataclasses.replace(lib[0], name=lib[1].name)
    with pytest.raises(StudioError, match="has this name"):
        st.replace_edited(clash)
    assert st.edited is lib[0]
    r1, r2 = st.next_request(), st.next_request()
    assert (r1.generation, r2.generation) == (1, 2) and r2.grippers == (lib[0],)
    assert st.add_scene(Path("/t/s"), uploaded=True) == 1
    assert [(s.label, s.uploaded) for s in st.scenes] == [("s", False), ("t/s", True)]
