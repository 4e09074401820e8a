"""``studio detect --out-bag``: grasps as PoseArray + MarkerArray, read back with rosbags."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.resources import sample_scenes_dir

from . import convert_sources as cs
from studio.scene_io import load_scene

SAMPLE = sample_scenes_dir() / "typical_0000"


def read_bag(path: Path) -> list[tuple[str, int, object]]:
    """Every message of a bag: (topic, time ns, message)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return [(c.topic, t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages()]


def _xyz(p) -> list[float]:
    """A geometry_msgs/Point as a list."""
    return [p.x, p.y, p.z]


@pytest.mark.parametrize("name", ["grasps.bag", "grasps.mcap", "grasps_db3"])
def test_out_bag_holds_the_grasps(tmp_path, name):
    """Camera-frame and base-frame PoseArrays equal the JSON; one arrow + label per grasp."""
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps({"xyz": [0.5, 0.0, 1.2], "quaternion_xyzw": [1, 0, 0, 0]}))
    out = tmp_path / name
    assert main(["detect", str(SAMPLE), "--quality", "analytic", "--quiet", "--camera-pose",
                 str(pose), "--out", str(tmp_path / "g.json"), "--out-bag", str(out)]) == 0
    grasps = json.loads((tmp_path / "g.json").read_text())
    msgs = {topic: msg for topic, _, msg in read_bag(out)}
    cam, base, markers = (msgs["/studio/grasps"], msgs["/studio/grasps_base"],
                          msgs["/studio/grasp_markers"])
    assert len(cam.poses) == len(base.poses) == len(grasps) > 0
    for g, p, b in zip(grasps, cam.poses, base.poses):
        np.testing.assert_allclose(_xyz(p.position), g["position"])
        np.testing.assert_allclose(_xyz(b.position), g["position_base"])
        q = b.orientation
        np.testing.assert_allclose([q.x, q.y, q.z, q.w], g["quaternion_base"])
    assert base.header.frame_id == "base"
    arrows = [m for m in markers.markers if m.ns == "approach"]
    assert len(arrows) == len(grasps)
    np.testing.assert_allclose(_xyz(arrows[0].points[0]), grasps[0]["pre_grasp"]["position"])
    np.testing.assert_allclose(_xyz(arrows[0].points[1]), grasps[0]["position"])


def test_bag_in_grasps_out_keeps_stamps_and_frame(tmp_path):
    """bag -> studio convert -> studio detect --out-bag: one message set per frame, at the
    depth frames' stamps, in the depth topic's frame."""
    bag = cs.scene_bag(load_scene(SAMPLE), tmp_path / "in.bag", kind="ros1", frames=3,
                       color=False, frame_id="cam_optical")
    assert main(["convert", str(bag), str(tmp_path / "scenes"), "--quiet"]) == 0
    out = tmp_path / "grasps.mcap"
    assert main(["detect", str(tmp_path / "scenes"), "--quality", "analytic", "--quiet",
                 "--out", str(tmp_path / "res"), "--out-bag", str(out)]) == 0
    arrays = [(t, m) for topic, t, m in read_bag(out) if topic == "/studio/grasps"]
    want = [1_700_000_000 * cs.NS + k * cs.NS // 10 for k in range(3)]
    assert [t for t, _ in arrays] == want
    assert {m.header.frame_id for _, m in arrays} == {"cam_optical"}
    assert all(len(m.poses) > 0 for _, m in arrays)


def test_out_bag_refuses_an_existing_bag_and_watch(tmp_path, capsys):
    """An existing OUT is never overwritten; --watch has no end to write a bag at."""
    (tmp_path / "x.bag").write_bytes(b"")
    assert main(["detect", str(SAMPLE), "--out-bag", str(tmp_path / "x.bag")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["detect", "--watch", str(tmp_path), "--out", str(tmp_path / "o"),
                 "--out-bag", str(tmp_path / "y.bag")]) == 2
    assert "--watch" in capsys.readouterr().err
