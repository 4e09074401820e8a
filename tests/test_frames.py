"""studio.frames: camera poses in the robot base frame, pre-grasp poses, pose files, scene.json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.errors import StudioError
from studio.frames import (add_frames, load_pose_file, parse_pose, pose_from_xyz_quaternion,
                           pre_grasp, pre_grasp_position, to_base)
from studio.pipeline import DetectParams, detect
from studio.poses import Grasp, quaternion_to_rotation, rotation_to_quaternion, tool_rotation
from studio.scene_io import load_scene, save_scene
from tests.conftest import box_scene

#: Camera 1.2 m above the base origin + 0.5 m in x, looking straight down (180 deg about x).
T_DOWN = np.array([[1, 0, 0, 0.5], [0, -1, 0, 0], [0, 0, -1, 1.2], [0, 0, 0, 1]], np.float64)


def _random_rigid(rng: np.random.Generator) -> np.ndarray:
    """A random rotation (QR of a Gaussian, det +1) and a translation within 2 m."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = q, rng.uniform(-2, 2, 3)
    return T


def _same_rotation(qa, qb) -> None:
    """Two quaternions (x, y, z, w) give the same rotation."""
    np.testing.assert_allclose(quaternion_to_rotation(np.asarray(qa)),
                               quaternion_to_rotation(np.asarray(qb)), atol=1e-9)


def test_known_transform_camera_looking_down() -> None:
    """The point 1.2 m in front of the camera is the base point (0.5, 0, 0); z points down."""
    q_cam = rotation_to_quaternion(np.eye(3))
    p, q = to_base(T_DOWN, [0.0, 0.0, 1.2], q_cam)
    np.testing.assert_allclose(p, [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(quaternion_to_rotation(np.asarray(q))[:, 2], [0, 0, -1], atol=1e-12)
    p, _ = to_base(T_DOWN, [0.1, 0.2, 1.0], q_cam)  # camera x = base x, camera y = -base y
    np.testing.assert_allclose(p, [0.6, -0.2, 0.2], atol=1e-12)


def test_round_trip_through_random_rigid_transforms() -> None:
    """Base pose then the inverse transform gives the camera pose back (position and rotation)."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        T = _random_rigid(rng)
        R = tool_rotation(rng.normal(size=3), float(rng.uniform(0, 180)))
        p, q = rng.uniform(-1, 1, 3), rotation_to_quaternion(R)
        pb, qb = to_base(T, p, q)
        np.testing.assert_allclose(np.asarray(pb), T[:3, :3] @ p + T[:3, 3], atol=1e-12)
        back_p, back_q = to_base(np.linalg.inv(T), pb, qb)
        np.testing.assert_allclose(back_p, p, atol=1e-9)
        _same_rotation(back_q, q)


def test_xyz_quaternion_form_equals_the_matrix() -> None:
    """{"xyz", "quaternion_xyzw"} and the 4x4 matrix of the same pose parse to one transform."""
    q = rotation_to_quaternion(T_DOWN[:3, :3])
    a = parse_pose({"xyz": [0.5, 0, 1.2], "quaternion_xyzw": q.tolist()})
    np.testing.assert_allclose(a, T_DOWN, atol=1e-12)
    np.testing.assert_allclose(pose_from_xyz_quaternion([0.5, 0, 1.2], q), T_DOWN, atol=1e-12)
    np.testing.assert_allclose(parse_pose(T_DOWN.tolist()), T_DOWN, atol=1e-12)


def test_pre_grasp_is_approach_back_along_tool_z() -> None:
    """Pre-grasp: D mm back along the tool z axis, same orientation, both frames consistent."""
    q = rotation_to_quaternion(np.eye(3))  # tool z = camera z: back = towards the camera
    np.testing.assert_allclose(pre_grasp_position([0.0, 0.0, 1.0], q, 100.0), [0, 0, 0.9],
                               atol=1e-12)
    R = tool_rotation(np.array([0.3, -0.2, -1.0]), 40.0)
    qt = rotation_to_quaternion(R)
    pg = pre_grasp([0.1, 0.0, 1.1], qt, 75.0, T_DOWN)
    d = np.asarray([0.1, 0.0, 1.1]) - np.asarray(pg["position"])
    assert np.linalg.norm(d) == pytest.approx(0.075, abs=1e-12)
    np.testing.assert_allclose(d / np.linalg.norm(d), R[:, 2], atol=1e-12)
    assert pg["approach_mm"] == 75.0 and pg["quaternion"] == [float(x) for x in qt]
    pb, qb = to_base(T_DOWN, pg["position"], qt)
    np.testing.assert_allclose(pg["position_base"], pb, atol=1e-12)
    _same_rotation(pg["quaternion_base"], qb)
    assert "position_base" not in pre_grasp([0.1, 0.0, 1.1], qt, 75.0, None)


def _grasp(position, quaternion) -> Grasp:
    """A grasp with only a pose."""
    return Grasp(list(position), list(quaternion), [0, 0], "g", "all", ["a"], 0.0, 1.0, 1.0)


def test_add_frames_and_json_keys() -> None:
    """Without a pose only pre_grasp is added; with one, the *_base keys too; old keys kept."""
    g = _grasp([0.0, 0.0, 1.2], rotation_to_quaternion(np.eye(3)))
    old = set(g.to_dict())
    assert not old & {"position_base", "quaternion_base", "pre_grasp"}
    add_frames([g], None, 100.0)
    assert set(g.to_dict()) == old | {"pre_grasp"}
    add_frames([g], T_DOWN, 100.0)
    d = json.loads(json.dumps(g.to_dict()))
    assert set(d) == old | {"pre_grasp", "position_base", "quaternion_base"}
    np.testing.assert_allclose(d["position_base"], [0.5, 0, 0], atol=1e-12)
    np.testing.assert_allclose(d["pre_grasp"]["position_base"], [0.5, 0, 0.1], atol=1e-12)


@pytest.mark.parametrize("content, field, problem", [
    ('{"xyz": [0.5, 0, 1.2]}', "T_base_camera", "missing ['quaternion_xyzw']"),
    ('{"xyz": [0.5, 0, 1.2], "quaternion_xyzw": [0, 0, 0, 1], "frame": "base"}',
     "T_base_camera", "unknown keys"),
    ('{"xyz": [500, 0, 1200], "quaternion_xyzw": [0, 0, 0, 1]}', "T_base_camera.xyz",
     "millimetres given"),
    ('{"xyz": [0.5, 0, 1.2], "quaternion_xyzw": [0, 0, 0, 2]}',
     "T_base_camera.quaternion_xyzw", "not a unit quaternion"),
    ('{"xyz": [0.5, NaN, 1.2], "quaternion_xyzw": [0, 0, 0, 1]}', "T_base_camera.xyz",
     "finite"),
    ('{"xyz": [0.5, 0], "quaternion_xyzw": [0, 0, 0, 1]}', "T_base_camera.xyz", "3 numbers"),
    ("[[2,0,0,0],[0,2,0,0],[0,0,2,0],[0,0,0,1]]", "T_base_camera", "not a rigid transform"),
    ("[[-1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]", "T_base_camera", "not a rigid transform"),
    ("[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]", "T_base_camera", "not a rigid transform"),
    ("[[1,0,0,0],[0,1,0,0],[0,0,1,0]]", "T_base_camera", "4x4 matrix"),
    ('{"T_base_camera": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,"x",1]]}', "T_base_camera[3]",
     "numbers"),
    ("[[1,0,0,1500],[0,1,0,0],[0,0,1,0],[0,0,0,1]]", "T_base_camera", "translation"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0", "T_base_camera", "16 numbers"),
    ("1 0 0 0 zero", "T_base_camera", "not JSON and not 16 numbers"),
    ('{"xyz": [0.5, 0, 1.2],', None, "invalid JSON"),
])
def test_bad_pose_files_name_file_and_field(tmp_path: Path, content: str, field: str | None,
                                            problem: str) -> None:
    """Each broken pose file is one StudioError naming the file and the field."""
    path = tmp_path / "pose.json"
    path.write_text(content)
    with pytest.raises(StudioError) as exc:
        load_pose_file(path)
    assert exc.value.file == path and exc.value.field == field, str(exc.value)
    assert problem in str(exc.value)


def test_missing_pose_file(tmp_path: Path) -> None:
    """A missing file is named."""
    with pytest.raises(StudioError, match="camera pose file not found"):
        load_pose_file(tmp_path / "nope.json")


def test_pose_file_forms(tmp_path: Path) -> None:
    """Text matrix (numpy.savetxt), bare JSON matrix, xyz/quaternion and a T_base_camera field."""
    np.savetxt(tmp_path / "T.txt", T_DOWN, header="T_base_camera, metres")
    (tmp_path / "m.json").write_text(json.dumps(T_DOWN.tolist()))
    q = rotation_to_quaternion(T_DOWN[:3, :3]).tolist()
    (tmp_path / "xq.json").write_text(json.dumps({"xyz": [0.5, 0, 1.2], "quaternion_xyzw": q}))
    (tmp_path / "f.json").write_text(json.dumps({"T_base_camera": T_DOWN.tolist(), "note": "x"}))
    for name in ("T.txt", "m.json", "xq.json", "f.json"):
        np.testing.assert_allclose(load_pose_file(tmp_path / name), T_DOWN, atol=1e-12)


def test_detect_params_check_the_pose_early() -> None:
    """A bad T_base_camera is refused when the parameters are made, before any work."""
    with pytest.raises(StudioError, match="not a rigid transform"):
        DetectParams(T_base_camera=np.diag([1.0, 1.0, 2.0, 1.0]))
    p = DetectParams().replace(T_base_camera=T_DOWN)
    assert p.T_base_camera == tuple(map(tuple, T_DOWN.tolist())) and hash(p)


def _check_base(det, T: np.ndarray) -> None:
    """Every grasp's base pose is T applied to its camera pose; pre-grasp D mm back."""
    assert det.grasps
    D = det.params.collision.approach_mm
    for g in det.grasps:
        pb, qb = to_base(T, g.position, g.quaternion)
        np.testing.assert_allclose(g.position_base, pb, atol=1e-12)
        _same_rotation(g.quaternion_base, qb)
        assert g.pre_grasp["approach_mm"] == D
        back = np.asarray(g.position) - np.asarray(g.pre_grasp["position"])
        assert np.linalg.norm(back) * 1000 == pytest.approx(D, rel=1e-9)


def test_scene_json_field_and_override(tmp_path: Path) -> None:
    """scene.json's T_base_camera is used; the parameter overrides it; a bad one names the file."""
    sc = box_scene()
    sc.meta["T_base_camera"] = {"xyz": [0.5, 0.0, 1.2],
                                "quaternion_xyzw": rotation_to_quaternion(T_DOWN[:3, :3]).tolist()}
    folder = save_scene(sc, tmp_path / "box")
    det = detect(folder, quality="analytic", top_k=3, approach_mm=60.0)
    _check_base(det, T_DOWN)
    for g in det.grasps:  # the box top is 0.9 m from the camera: 0.3 m above the base
        assert g.position_base[2] == pytest.approx(0.3, abs=2e-3)
        assert g.pre_grasp["position_base"][2] == pytest.approx(0.36, abs=3e-3)
    other = np.eye(4)
    other[:3, 3] = [0.0, 0.0, 2.0]
    _check_base(detect(folder, quality="analytic", top_k=3, T_base_camera=other), other)
    meta = json.loads((folder / "scene.json").read_text())
    meta["T_base_camera"] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1200], [0, 0, 0, 1]]
    (folder / "scene.json").write_text(json.dumps(meta))
    with pytest.raises(StudioError) as exc:
        detect(load_scene(folder), quality="analytic", top_k=3)
    assert exc.value.file == folder / "scene.json" and exc.value.field == "T_base_camera"


def test_cli_camera_pose(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--camera-pose`` adds the base keys; a bad file is exit 2 with file and field."""
    folder = save_scene(box_scene(), tmp_path / "box")
    (tmp_path / "pose.txt").write_text("\n".join(" ".join(map(str, r)) for r in T_DOWN))
    out = tmp_path / "grasps.json"
    assert main(["detect", str(folder), "--quality", "analytic", "--top", "2", "--quiet",
                 "--approach-mm", "80", "--camera-pose", str(tmp_path / "pose.txt"),
                 "--out", str(out)]) == 0
    grasps = json.loads(out.read_text())
    assert grasps and all({"position_base", "quaternion_base"} <= set(g) for g in grasps)
    assert all(g["pre_grasp"]["approach_mm"] == 80.0 for g in grasps)
    assert all(math.isclose(g["position_base"][2], 0.3, abs_tol=2e-3) for g in grasps)
    (tmp_path / "bad.json").write_text('{"xyz": [0, 0, 1], "quaternion_xyzw": [0, 0, 0]}')
    assert main(["detect", str(folder), "--camera-pose", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'bad.json'}: T_base_camera.quaternion_xyzw: must have 4 numbers" in err
