"""Bags that rosbags did not write: a ROS 2 MCAP from the ``mcap_ros2`` writer (as a recording
script of someone else's would make it), with bare topic names, CameraInfo after the image and
message definitions spelled out by hand; ``--list``; a rosbag2 folder named by its
metadata.yaml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.resources import sample_scenes_dir
from studio.scene_io import load_scene

from . import convert_sources as cs

SAMPLE = sample_scenes_dir() / "typical_0000"
SEP = "=" * 80
TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
DEPS = f"{SEP}\nMSG: std_msgs/Header\n{HEADER}{SEP}\nMSG: builtin_interfaces/Time\n{TIME}"
IMAGE = ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
         "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + DEPS)
INFO = ("std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nRegionOfInterest roi\n" + DEPS +
        f"{SEP}\nMSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\n"
        "uint32 height\nuint32 width\nbool do_rectify\n")


def write_foreign_mcap(path: Path, depth_mm: np.ndarray, fx, fy, cx, cy) -> Path:
    """One 16UC1 depth image on 'depth', then its CameraInfo on 'camera_info'."""
    from mcap_ros2.writer import Writer

    h, w = depth_mm.shape
    header = {"stamp": {"sec": 12, "nanosec": 5}, "frame_id": "tof"}
    with open(path, "wb") as f:
        writer = Writer(f)
        image = writer.register_msgdef("sensor_msgs/msg/Image", IMAGE)
        info = writer.register_msgdef("sensor_msgs/msg/CameraInfo", INFO)
        writer.write_message("depth", image, {
            "header": header, "height": h, "width": w, "encoding": "16UC1", "is_bigendian": 0,
            "step": 2 * w, "data": depth_mm.astype("<u2").tobytes()},
            log_time=12_000_000_005, publish_time=12_000_000_005)
        writer.write_message("camera_info", info, {
            "header": header, "height": h, "width": w, "distortion_model": "plumb_bob",
            "d": [0.0] * 5, "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            "p": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}},
            log_time=12_200_000_000, publish_time=12_200_000_000)
        writer.finish()
    return path


def test_mcap_from_another_writer_converts_and_detects(tmp_path, capsys):
    """The foreign MCAP converts without options and `studio detect` finds grasps on it."""
    pytest.importorskip("mcap_ros2", reason="test extra mcap-ros2-support not installed")
    s = load_scene(SAMPLE)
    mm = np.rint(s.depth_m * 1000).astype(np.uint16)
    i = s.intrinsics
    bag = write_foreign_mcap(tmp_path / "rec.mcap", mm, i.fx, i.fy, i.cx, i.cy)
    assert main(["convert", str(bag), "--list"]) == 0
    listing = capsys.readouterr().out
    assert "depth  Image  1 msgs  depth  512x320  frame_id=tof" in listing
    assert "camera_info  CameraInfo  1 msgs  info" in listing
    out = tmp_path / "scene"
    assert main(["convert", str(bag), str(out), "--quiet"]) == 0
    c = load_scene(out)
    np.testing.assert_allclose(c.depth_m, mm * np.float32(1e-3), atol=1e-6)
    assert c.intrinsics.to_dict() == pytest.approx(i.to_dict())
    assert c.meta["frame_id"] == "tof" and c.meta["stamp_ns"] == 12_000_000_005
    assert main(["detect", str(out), "--quality", "analytic", "--quiet",
                 "--out", str(tmp_path / "g.json")]) == 0
    assert '"position"' in (tmp_path / "g.json").read_text()


def test_rosbag2_folder_by_its_metadata_yaml(tmp_path):
    """SRC = the metadata.yaml of a ROS 2 bag folder is read as the folder."""
    bag = cs.scene_bag(load_scene(SAMPLE), tmp_path / "b", kind="sqlite3", color=False)
    assert main(["convert", str(bag / "metadata.yaml"), str(tmp_path / "out"), "--quiet"]) == 0
    assert load_scene(tmp_path / "out").shape == (320, 512)
