"""The whole pipeline on real camera scenes, through the Python API and the `studio detect` CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

import studio
from studio.errors import StudioError
from studio.footprints import load_library
from studio.pipeline import DetectParams, detect, match_and_pose, prepare
from studio.poses import quaternion_to_rotation
from studio.quality.network import InferenceParams, NetworkQuality, default_checkpoint
from studio.scene_io import load_scene
from tests.conftest import REPO, box_scene


def check_grasps(grasps: list[dict], shape: tuple[int, int]) -> None:
    """DESIGN.md's grasp contract: <= 20, sorted, unit quaternions, z away from the camera."""
    assert len(grasps) <= 20
    scores = [g["score"] for g in grasps]
    assert scores == sorted(scores, reverse=True)
    for g in grasps:
        q = np.asarray(g["quaternion"])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-6)
        R = quaternion_to_rotation(q)
        assert R[2, 2] > 0, "tool z (approach) must point away from the camera"
        u, v = g["pixel"]
        assert 0 <= u < shape[1] and 0 <= v < shape[0]
        assert g["position"][2] > 0
        assert set(g) >= {"position", "quaternion", "pixel", "gripper", "activation_group", "cups",
                          "yaw_deg", "score", "quality"}


@pytest.mark.slow
def test_detect_every_real_scene(real_scenes):
    for d in real_scenes:
        det = detect(d, quality="analytic")
        check_grasps(det.to_json(), det.prepared.scene.shape)
        depth = det.prepared.scene.depth_m
        for g in det.grasps:  # only pixels with measured depth become grasps
            u, v = g.pixel
            assert depth[v, u] > 0, d.name
            np.testing.assert_allclose(g.position[2], depth[v, u], rtol=1e-5)


def test_detect_every_sample_scene():
    from studio.scene_io import find_scenes

    scenes = find_scenes(REPO / "sample_scenes")
    assert len(scenes) >= 6
    for d in scenes:
        det = detect(d, quality="analytic")
        check_grasps(det.to_json(), det.prepared.scene.shape)
        assert det.grasps, d.name
        inst = det.prepared.scene.instances
        on_objects = sum(inst[g.pixel[1], g.pixel[0]] > 0 for g in det.grasps)
        assert on_objects >= 0.8 * len(det.grasps), d.name


#: Grasps the analytic Q finds at least, per arc scene: arc_input-1 holds only a whisk, scissors,
#: a narrow flashlight and a wine glass, where no cup of the library seals. (arc_test-image had
#: 5 while the tote's far wall and a box beside the tote were taken for objects: the bin from
#: the empty-tote image leaves them out, and 4 grasps on objects remain.)
ARC_MIN_GRASPS = {"arc_test-image": 4, "arc_input-0": 1, "arc_input-1": 0}


def arc_counts(det) -> tuple[int, int]:
    """(grasps on objects, grasps on the tote): depth differs from the empty tote by > 1 cm."""
    sc = det.prepared.scene
    on_object = on_tote = 0
    for g in det.grasps:
        u, v = g.pixel
        z, bg = sc.depth_m[v, u], sc.background_depth_m[v, u]
        if z > 0 and bg > 0:
            if abs(bg - z) > 0.01:
                on_object += 1
            else:
                on_tote += 1
    return on_object, on_tote


@pytest.fixture(scope="module")
def arc_detection(real_scenes):
    """detect(arc scene ``name``, quality=...), each computed once for the module; ``gate=False``
    runs the shipped network without its empty-bin gate; ``workspace`` as in DetectParams."""
    cache = {}

    def get(name: str, quality: str, gate: bool = True, workspace: str = "auto"):
        key = name, quality, gate, workspace
        if key not in cache:
            d = next(p for p in real_scenes if p.name == name)
            if gate:
                cache[key] = detect(d, quality=quality, workspace=workspace)
            else:
                net = NetworkQuality.load(default_checkpoint(), InferenceParams(background_gate=False))
                p = DetectParams(quality=quality, workspace=workspace)
                cache[key] = match_and_pose(
                    prepare(load_scene(d), p, quality_source=net), load_library(), p)
        return cache[key]

    return get


@pytest.mark.parametrize("name", sorted(ARC_MIN_GRASPS))
def test_arc_grasps_lie_on_objects_not_on_the_tote(arc_detection, name):
    """Issue 2: >= 80 % of grasps on objects (> 1 cm off the empty tote), none on it."""
    det = arc_detection(name, "analytic")
    on_object, on_tote = arc_counts(det)
    assert len(det.grasps) >= ARC_MIN_GRASPS[name]
    assert on_tote == 0, f"{on_tote} grasps on the tote rim or floor"
    assert on_object >= 0.8 * len(det.grasps)
    box = det.prepared.workspace.box  # the tote, from the empty-tote image: nothing outside
    assert box is not None and box.is_bin, det.prepared.workspace.notes
    assert box.contains(np.array([g.position for g in det.grasps]).reshape(-1, 3)).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", [
    "apc_shelf_frame00", "apc_shelf_frame05",
    pytest.param("apc_shelf_frame10", marks=pytest.mark.xfail(strict=True, reason=(
        "the shelf's back wall is hardly measured in this view: the estimate takes the "
        "book's face for the support and keeps nothing of the objects (docs: Real scenes)")))])
def test_apc_shelf_grasps_lie_on_objects(real_scenes, name):
    """Workspace issue: the analytic Q without an empty-bin image puts >= 90 % of its grasps on
    the instances.png objects of every apc shelf view. The upper board's front edge, 0.3 m
    nearer than the back wall, is no grasp: at its own depth the cup overhangs it."""
    d = next((p for p in real_scenes if p.name == name), None)
    assert d is not None, f"no {name} among the real scenes"
    det = detect(d, quality="analytic")
    inst = det.prepared.scene.instances
    assert inst is not None, d.name
    on = sum(bool(inst[g.pixel[1], g.pixel[0]] > 0) for g in det.grasps)
    assert det.grasps and on >= 0.9 * len(det.grasps), (d.name, on, len(det.grasps))


#: Grasps the shipped network finds at least; on the other arc scenes it finds none (the xfail
#: below), so those are checked through the gate instead.
NETWORK_MIN_GRASPS = {"arc_test-image": 1}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NETWORK_MIN_GRASPS))
def test_arc_network_grasps_objects_not_the_tote(arc_detection, name):
    """The shipped network with the empty-bin gate finds grasps, every one on an object."""
    det = arc_detection(name, "network")
    on_object, on_tote = arc_counts(det)
    assert len(det.grasps) >= NETWORK_MIN_GRASPS[name]
    assert on_tote == 0 and on_object == len(det.grasps)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["arc_input-0"])  # ungated, v2 no longer grasps arc_input-1's tote
def test_arc_background_gate_removes_the_networks_tote_grasps(arc_detection, name):
    """Without its gate the network grasps the tote of this scene; with it, never. The workspace
    is off: from the empty-bin image it drops the tote's floor as well, which would hide what
    the gate does."""
    _, ungated_on_tote = arc_counts(arc_detection(name, "network", gate=False, workspace="off"))
    assert ungated_on_tote >= 1, "the ungated network no longer grasps the tote: pick a scene "\
                                 "where it does, or this test guards nothing"
    det = arc_detection(name, "network", workspace="off")
    on_object, on_tote = arc_counts(det)
    assert on_tote == 0 and on_object == len(det.grasps)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="known gap: the network, trained on synthetic scenes only, "
                   "finds few grasps on the real arc_* totes (README, Results)")
def test_arc_network_finds_as_many_grasps_as_the_analytic_q(arc_detection):
    """Issue 4's real-scene target: the network's grasps on objects reach the analytic minimum."""
    short = {}
    for name, least in ARC_MIN_GRASPS.items():
        on_object, _ = arc_counts(arc_detection(name, "network"))
        if on_object < least:
            short[name] = on_object
    assert not short, f"grasps on objects below the target: {short}"


@pytest.mark.slow
def test_detect_cli_writes_json_and_overlay(tmp_path, real_scenes):
    d = next(p for p in real_scenes if p.name == "arc_test-image")
    out, ov = tmp_path / "g.json", tmp_path / "ov.png"
    r = subprocess.run([sys.executable, "-m", "studio", "detect", str(d), "--out", str(out),
                        "--overlay", str(ov), "--top", "5", "--quality", "analytic"],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    grasps = json.loads(out.read_text())
    assert 1 <= len(grasps) <= 5
    check_grasps(grasps, (480, 640))
    img = cv2.imread(str(ov))
    assert img.shape == (480, 640, 3) and img.std() > 10
    assert "grasps in" in r.stderr and "px/mm" in r.stderr


@pytest.mark.slow
def test_detect_cli_reports_bad_input_in_one_line(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "scene.json").write_text("{not json")
    r = subprocess.run([sys.executable, "-m", "studio", "detect", str(bad)], capture_output=True,
                       text=True, cwd=REPO, timeout=120)
    assert r.returncode == 2
    assert "scene.json" in r.stderr and "invalid JSON" in r.stderr
    assert "Traceback" not in r.stderr


def test_python_api_on_a_hand_built_scene():
    det = studio.detect(box_scene(h=160, w=220, box=(40, 120, 50, 170), f=300.0),
                        quality="analytic", top_k=3, rotation_step_deg=15)
    assert 1 <= len(det.grasps) <= 3
    g = det.grasps[0]
    # one graspable area (the box top, rows 40:120, cols 50:170): the grasp is near its centre
    assert abs(g.pixel[0] - 110) <= 8 and abs(g.pixel[1] - 80) <= 8
    assert g.position[2] == pytest.approx(0.9, abs=1e-3)
    # the box is 120 x 80 px at 300/900 px/mm = 360 x 240 mm: the big linear gripper fits
    assert g.gripper in {"linear-3cup", "quad-4cup"} and len(g.cups) >= 3


def test_unknown_parameter_is_refused():
    with pytest.raises(StudioError, match="unknown detection parameter"):
        DetectParams().replace(not_a_param=1)
    p = DetectParams().replace(top_k=5, edge_sigma=0.2, smooth_mm=2.0)
    assert p.poses.top_k == 5 and p.edge_sigma == 0.2 and p.geometry.smooth_mm == 2.0


@pytest.mark.slow
def test_max_side_resamples_and_keeps_scale(real_scenes):
    d = next(p for p in real_scenes if p.name == "kpick_test")
    full = studio.detect(d, quality="analytic", px_per_mm=1.8, rotation_step_deg=30)
    half = studio.detect(d, quality="analytic", px_per_mm=1.8, rotation_step_deg=30, max_side_px=640)
    assert half.prepared.scene.shape == (360, 640)
    assert half.match.params.px_per_mm == pytest.approx(full.match.params.px_per_mm / 2)


def test_prepare_uses_a_given_workspace_instead_of_the_file(tmp_path):
    from studio.pipeline import prepare
    from studio.scene_io import save_scene
    from studio.workspace import Box, Workspace, save_workspace

    scene_dir = save_scene(box_scene(), tmp_path / "box")
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # z up towards the camera
    T[:3, 3] = (0.0, 0.0, 1.0)  # floor centre under the optical axis
    whole = Workspace(box=Box(T, (2.0, 2.0, 0.3)), source="whole")
    save_workspace(whole, scene_dir / "workspace.json")
    from studio.scene_io import load_scene
    sc = load_scene(scene_dir)
    p = DetectParams(quality="analytic")
    from_file = prepare(sc, p)
    assert from_file.workspace.box.size_m == (2.0, 2.0, 0.3)
    T2 = T.copy()
    T2[:3, 3] = (-0.3, 0.0, 1.0)  # a small box left of the object (cols 60:110 ~ x -0.1..0.15)
    left = Workspace(box=Box(T2, (0.1, 2.0, 0.3)), source="edited")
    edited = prepare(sc, p, workspace=left)
    assert edited.workspace is left and "workspace: edited" in edited.messages
    assert from_file.quality[40:80, 60:110].max() > 0.5  # the object is graspable with the file
    assert edited.quality[:, 40:].max() == 0  # ... and outside the edited box
    assert prepare(sc, p, workspace=Workspace()).workspace_mask is None  # empty: no restriction
