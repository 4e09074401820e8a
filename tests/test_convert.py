"""``studio convert`` round trips: a project scene is written into each source format with the
real libraries (tests/convert_sources.py), converted back, and must give the same grasps.

Tolerance (pixel rounding): the same number of grasps, and each source grasp has a converted
grasp of the same footprint within 1 px and 1 mm, with a score within 0.01. Exact encodings
(32FC1 metres, 0.1 mm PNGs, float clouds) are used for these; the 16UC1 millimetre path is
checked against the 0.5 mm rounding it must introduce.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from studio import detect
from studio.cli import main
from studio.convert import convert, detect_format
from studio.convert.common import ConvertOptions
from studio.resources import sample_scenes_dir
from studio.scene_io import Intrinsics, Scene, load_scene

from . import convert_sources as cs
from .conftest import REAL_SCENES

SAMPLE = sample_scenes_dir() / "typical_0000"
REAL_ARC = REAL_SCENES / "arc_input-0"
PX_TOL, MM_TOL, SCORE_TOL = 1.0, 1.0, 0.01


def grasps(scene) -> list:
    """Grasps of a scene folder or Scene with the analytic quality (fast, deterministic)."""
    return detect(scene, quality="analytic", top_k=20).grasps


def assert_same_grasps(src: Path | Scene, converted: Path, *, background: bool = False) -> None:
    """Same count; every grasp of the source scene as the format carries it (depth, colour,
    intrinsics; the empty-bin depth only where ``background``) has a converted twin within the
    stated tolerance."""
    s = src if isinstance(src, Scene) else load_scene(src)
    carried = replace(s, background_depth_m=s.background_depth_m if background else None,
                      instances=None, quality_gt=None)
    a, b = grasps(carried), grasps(converted)
    assert len(a) == len(b) and len(a) > 0
    for g in a:
        twins = [h for h in b if (h.gripper, h.activation_group) == (g.gripper, g.activation_group)
                 and np.hypot(*np.subtract(h.pixel, g.pixel)) <= PX_TOL
                 and np.linalg.norm(np.subtract(h.position, g.position)) * 1e3 <= MM_TOL
                 and abs(h.score - g.score) <= SCORE_TOL]
        assert twins, f"no converted grasp near {g.gripper} at {g.pixel}"


def assert_same_images(src: Path, out: Path, *, depth_tol_m: float = 1e-6,
                       color: bool = True) -> None:
    """Converted depth (and colour, intrinsics) equal the source's."""
    s, c = load_scene(src), load_scene(out)
    assert c.shape == s.shape
    np.testing.assert_allclose(c.depth_m, s.depth_m, atol=depth_tol_m)
    for k in ("fx", "fy", "cx", "cy"):
        assert getattr(c.intrinsics, k) == pytest.approx(getattr(s.intrinsics, k), abs=1e-3)
    if color:
        np.testing.assert_array_equal(c.color, s.color)


@pytest.fixture(scope="module")
def sample():
    """The bundled typical_0000 sample scene."""
    return load_scene(SAMPLE)


# ------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_bag_round_trip(tmp_path, sample, kind):
    """ROS 1 bag, ROS 2 sqlite3 and MCAP bags (32FC1 m + rgb8 + CameraInfo) -> same grasps."""
    bag = cs.scene_bag(sample, tmp_path / ("in.bag" if kind == "ros1" else "in"), kind=kind)
    assert detect_format(bag) == "bag"
    assert main(["convert", str(bag), str(tmp_path / "out"), "--quiet"]) == 0
    assert_same_images(SAMPLE, tmp_path / "out")
    assert_same_grasps(SAMPLE, tmp_path / "out")


@pytest.mark.skipif(not REAL_ARC.is_dir(), reason="shared real scenes not available")
def test_real_scene_bag_round_trip(tmp_path):
    """A real RealSense scene through a ROS 2 MCAP bag, CameraInfo recorded after the images."""
    real = load_scene(REAL_ARC)
    bag = cs.scene_bag(real, tmp_path / "real", kind="mcap", info_after=True)
    out = convert(bag, tmp_path / "out", ConvertOptions(progress=False))
    assert out == [tmp_path / "out"]
    assert_same_images(REAL_ARC, out[0])
    assert_same_grasps(REAL_ARC, out[0])


@pytest.mark.parametrize("suffix,organised", [(".pcd", True), (".ply", False), (".ply", True)])
def test_cloud_round_trip(tmp_path, sample, suffix, organised):
    """Organised PCD (intrinsics fitted), unorganised PLY (projected), organised PLY."""
    cloud = cs.write_cloud(sample, tmp_path / f"in{suffix}", organised=organised)
    h, w = sample.shape
    i = sample.intrinsics
    args = ["convert", str(cloud), str(tmp_path / "out"), "--quiet"]
    if not (organised and suffix == ".pcd"):
        args += ["--intrinsics", f"{i.fx},{i.fy},{i.cx},{i.cy},{w},{h}"]
    assert main(args) == 0
    assert_same_images(SAMPLE, tmp_path / "out", color=organised)
    if not organised:  # a cloud has no colour where there was no depth
        ok = sample.depth_m > 0
        np.testing.assert_array_equal(load_scene(tmp_path / "out").color[ok], sample.color[ok])
    assert_same_grasps(SAMPLE, tmp_path / "out")


def test_arc_round_trip(tmp_path, sample):
    """The ARC dataset layout (0.1 mm depth, text intrinsics, depth-background)."""
    root = cs.write_arc(sample, tmp_path / "arc" / "data")
    assert detect_format(tmp_path / "arc") == "arc"
    assert main(["convert", str(tmp_path / "arc"), str(tmp_path / "out"), "--quiet"]) == 0
    assert_same_images(SAMPLE, tmp_path / "out")
    np.testing.assert_allclose(load_scene(tmp_path / "out").background_depth_m,
                               sample.background_depth_m, atol=1e-6)
    assert_same_grasps(SAMPLE, tmp_path / "out", background=True)
    assert root.is_dir()


@pytest.mark.skipif(not REAL_ARC.is_dir(), reason="shared real scenes not available")
def test_arc_demo_layout(tmp_path):
    """The parallel-jaw demo layout (input-0.*, background-0.*, camera-0.*) of a real scene."""
    import cv2

    real = load_scene(REAL_ARC)
    d = tmp_path / "demo"
    d.mkdir()
    cv2.imwrite(str(d / "input-0.depth.png"), np.rint(real.depth_m / 1e-4).astype(np.uint16))
    cv2.imwrite(str(d / "input-0.color.png"), cv2.cvtColor(real.color, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(d / "background-0.depth.png"),
                np.rint(real.background_depth_m / 1e-4).astype(np.uint16))
    np.savetxt(d / "camera-0.intrinsics.txt", real.intrinsics.K)
    pose = np.eye(4)
    pose[:3, 3] = [0.1, 0.2, 0.7]
    np.savetxt(d / "camera-0.pose.txt", pose)
    assert main(["convert", str(d), str(tmp_path / "out"), "--quiet"]) == 0
    assert_same_images(REAL_ARC, tmp_path / "out")
    assert load_scene(tmp_path / "out").meta["T_base_camera"][2][3] == pytest.approx(0.7)
    assert_same_grasps(REAL_ARC, tmp_path / "out", background=True)


def test_graspnet_round_trip(tmp_path, sample):
    """scenes/scene_0000/realsense/...: depth, rgb, label -> instances, camK, table pose."""
    cs.write_graspnet(sample, tmp_path / "graspnet")
    assert detect_format(tmp_path / "graspnet") == "graspnet"
    assert main(["convert", str(tmp_path / "graspnet"), str(tmp_path / "out"), "--quiet"]) == 0
    out = load_scene(tmp_path / "out")
    assert_same_images(SAMPLE, tmp_path / "out")
    np.testing.assert_array_equal(out.instances, sample.instances)
    assert out.meta["T_base_camera"][2][3] == pytest.approx(0.8)
    assert_same_grasps(SAMPLE, tmp_path / "out")


def test_bop_round_trip(tmp_path, sample):
    """A BOP split folder with one scene: depth_scale 0.1, rgb, mask_visib -> instances."""
    cs.write_bop(sample, tmp_path / "bop")
    assert detect_format(tmp_path / "bop") == "bop"
    assert main(["convert", str(tmp_path / "bop"), str(tmp_path / "out"), "--quiet"]) == 0
    out = load_scene(tmp_path / "out")
    assert_same_images(SAMPLE, tmp_path / "out")
    ids = [i for i in np.unique(sample.instances) if i]
    for gt, obj in enumerate(ids):  # the same regions, renumbered gt + 1
        np.testing.assert_array_equal(out.instances == gt + 1, sample.instances == obj)
    assert out.meta["T_base_camera"][2][3] == pytest.approx(-0.9)
    assert_same_grasps(SAMPLE, tmp_path / "out")


# ------------------------------------------------------------------------- bags: the details


def test_bag_16uc1_millimetres(tmp_path, sample):
    """16UC1 depth is millimetres: the converted depth is the source rounded to 0.5 mm."""
    bag = cs.scene_bag(sample, tmp_path / "mm.bag", kind="ros1", depth_encoding="16UC1",
                       color=False)
    (out,) = convert(bag, tmp_path / "out", ConvertOptions(progress=False))
    d = load_scene(out).depth_m
    ok = sample.depth_m > 0
    assert np.abs(d[ok] - sample.depth_m[ok]).max() <= 0.5e-3 + 1e-6
    assert load_scene(out).color is None
    assert len(grasps(out)) > 0


def test_bag_from_an_unknown_script(tmp_path, sample):
    """Odd topic names, empty frame ids, zero header stamps, CameraInfo after the image, padded
    rows, mono16 depth: converts into one scene folder, and `studio detect` runs on it."""
    ts = cs.typestore(False)
    raw = np.rint(sample.depth_m * 1000).astype(np.uint16)
    msgs = [("/sensor0/z", 5_000, cs.image_msg(ts, raw, "mono16", 0, "", False, pad=6)),
            ("/sensor0/cal", 9_000, cs.info_msg(ts, sample, 0, "", False))]
    bag = cs.write_bag(tmp_path / "capture", msgs, kind="sqlite3")
    db3 = next(bag.glob("*.db3"))
    renamed = tmp_path / "capture.data"  # a bare storage file without its usual suffix
    renamed.write_bytes(db3.read_bytes())
    out = tmp_path / "scene"
    assert main(["convert", str(renamed), str(out), "--quiet"]) == 0
    assert load_scene(out).intrinsics.to_dict() == pytest.approx(sample.intrinsics.to_dict())
    np.testing.assert_allclose(load_scene(out).depth_m, raw * np.float32(1e-3), atol=1e-6)
    assert main(["detect", str(out), "--quality", "analytic", "--out",
                 str(tmp_path / "g.json"), "--quiet"]) == 0
    assert (tmp_path / "g.json").stat().st_size > 100


def test_compressed_images(tmp_path, sample):
    """CompressedImage: compressedDepth PNG (16-bit mm behind its 12-byte header) + JPEG colour."""
    import cv2
    import struct

    ts = cs.typestore(False)
    mm = np.rint(sample.depth_m * 1000).astype(np.uint16)
    depth = cs.compressed_msg(ts, mm, "16UC1; compressedDepth png", ".png", 10, "cam", False)
    depth.data = np.concatenate([np.frombuffer(struct.pack("<iff", 0, 0, 0), np.uint8),
                                 depth.data])
    color = cs.compressed_msg(ts, cv2.cvtColor(sample.color, cv2.COLOR_RGB2BGR),
                              "rgb8; jpeg compressed bgr8", ".jpg", 11, "cam", False)
    msgs = [("/cam/info", 1, cs.info_msg(ts, sample, 1, "cam", False)),
            ("/cam/depth/compressedDepth", 10, depth), ("/cam/color/compressed", 11, color)]
    bag = cs.write_bag(tmp_path / "c", msgs, kind="mcap")
    (out,) = convert(bag, tmp_path / "out", ConvertOptions(progress=False))
    s = load_scene(out)
    np.testing.assert_allclose(s.depth_m, mm * np.float32(1e-3), atol=1e-6)
    assert np.abs(s.color.astype(int) - sample.color).mean() < 6  # JPEG
    (depth_only,) = convert(bag, tmp_path / "d", ConvertOptions(color_topic="none",
                                                                progress=False))
    assert load_scene(depth_only).color is None
    assert_same_grasps(Scene(depth_m=mm * np.float32(1e-3), intrinsics=sample.intrinsics),
                       depth_only)


def test_frames_time_range_and_pairing(tmp_path, sample):
    """10 frames at 10 Hz: --start/--end, --every, --max-frames; colour beyond --sync-tol is
    left out (depth-only)."""
    bag = cs.scene_bag(sample, tmp_path / "seq.bag", kind="ros1", frames=10, color=True)
    o = ConvertOptions(start_s=0.15, end_s=0.75, every=2, progress=False)
    out = convert(bag, tmp_path / "a", o)
    assert [p.name for p in out] == ["seq_000002", "seq_000004", "seq_000006"]
    assert all(load_scene(p).color is not None for p in out)  # colour 3 ms later: paired
    out = convert(bag, tmp_path / "b", ConvertOptions(sync_tol_s=0.001, max_frames=2,
                                                      progress=False))
    assert [p.name for p in out] == ["seq_000000", "seq_000001"]
    assert all(load_scene(p).color is None for p in out)
    one = convert(bag, tmp_path / "c", ConvertOptions(max_frames=1, progress=False),
                  folders=True)
    assert one == [tmp_path / "c" / "seq_000000"]


def test_camera_info_of_another_resolution_is_scaled(tmp_path, sample):
    """CameraInfo calibrated at twice the image size (same aspect) -> halved intrinsics."""
    ts = cs.typestore(True)
    h, w = sample.shape
    info = cs.info_msg(ts, sample, 0, "c", True, size=(2 * w, 2 * h))
    depth = cs.image_msg(ts, np.nan_to_num(sample.depth_m), "32FC1", 0, "c", True)
    bag = cs.write_bag(tmp_path / "s.bag", [("/i", 1, info), ("/d", 2, depth)], kind="ros1")
    (out,) = convert(bag, tmp_path / "out", ConvertOptions(progress=False))
    assert load_scene(out).intrinsics.fx == pytest.approx(sample.intrinsics.fx / 2)


# ------------------------------------------------------------------------- bad input


def _err(capsys, args) -> str:
    """Run ``studio`` expecting exit 2; return the one error line."""
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def test_bad_bags_name_the_topic_or_field(tmp_path, sample, capsys):
    """Missing CameraInfo, ambiguous depth, wrong encoding, sizes, units: one clear error."""
    ts = cs.typestore(False)
    d32 = np.nan_to_num(sample.depth_m).astype(np.float32)
    img = lambda arr, enc: cs.image_msg(ts, arr, enc, 1, "c", False)  # noqa: E731
    info = cs.info_msg(ts, sample, 1, "c", False)
    out = str(tmp_path / "out")

    no_info = cs.write_bag(tmp_path / "a", [("/d", 1, img(d32, "32FC1"))], kind="mcap")
    err = _err(capsys, ["convert", str(no_info), out])
    assert "missing CameraInfo" in err and "--intrinsics" in err

    two = cs.write_bag(tmp_path / "b", [("/d1", 1, img(d32, "32FC1")),
                                        ("/d2", 1, img(d32, "32FC1")), ("/i", 1, info)],
                       kind="mcap")
    err = _err(capsys, ["convert", str(two), out])
    assert "several depth topics" in err and "/d1" in err and "/d2" in err

    rgb = cs.write_bag(tmp_path / "c", [("/d", 1, img(d32, "32FC1")), ("/rgb", 1,
                       img(sample.color, "rgb8")), ("/i", 1, info)], kind="mcap")
    err = _err(capsys, ["convert", str(rgb), out, "--depth-topic", "/rgb"])
    assert "--depth-topic" in err and "/rgb" in err

    small = cs.write_bag(tmp_path / "d", [("/d", 1, img(d32, "32FC1")), ("/rgb", 1,
                         img(sample.color[::2, ::2].copy(), "rgb8")), ("/i", 1, info)],
                         kind="mcap")
    err = _err(capsys, ["convert", str(small), out, "--color-topic", "/rgb"])
    assert "sizes differ" in err and "/rgb" in err

    mm_as_m = cs.write_bag(tmp_path / "e", [("/d", 1, img(d32 * 1000, "32FC1")), ("/i", 1, info)],
                           kind="mcap")
    err = _err(capsys, ["convert", str(mm_as_m), out])
    assert "depth units look wrong" in err and "/d" in err and "--depth-unit" in err

    wide = cs.write_bag(tmp_path / "f", [("/d", 1, img(d32, "32FC1")), ("/i", 1, cs.info_msg(
        ts, sample, 1, "c", False, size=(640, 640)))], kind="mcap")
    err = _err(capsys, ["convert", str(wide), out])
    assert "CameraInfo size does not match" in err and "/i" in err


def test_bad_files_name_the_file(tmp_path, sample, capsys):
    """Datasets and clouds: the file or field at fault is named."""
    out = str(tmp_path / "out")
    root = cs.write_arc(sample, tmp_path / "arc")
    (root / "camera-intrinsics" / "000000-0.txt").unlink()
    assert "000000-0.png: missing camera intrinsics" in _err(capsys, ["convert", str(root), out])

    bop = cs.write_bop(sample, tmp_path / "bop") / "000001"
    (bop / "scene_camera.json").write_text('{"0": {"cam_K": [1,0,0,0,1,0,0,0,1], '
                                           '"depth_scale": -1}}')
    assert "0.depth_scale" in _err(capsys, ["convert", str(bop), out])

    cloud = cs.write_cloud(sample, tmp_path / "u.ply", organised=False)
    assert "--intrinsics" in _err(capsys, ["convert", str(cloud), out])

    bag = cs.scene_bag(sample, tmp_path / "cut.bag", kind="ros1")
    bag.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])
    assert "cut.bag: cannot read bag" in _err(capsys, ["convert", str(bag), out])

    assert "already a scene folder" in _err(capsys, ["convert", str(SAMPLE), out])

    (tmp_path / "junk").mkdir()
    assert "unknown source format" in _err(capsys, ["convert", str(tmp_path / "junk"), out])

    g = cs.write_graspnet(sample, tmp_path / "gn")
    cam = g / "scenes" / "scene_0000" / "realsense"
    import cv2
    cv2.imwrite(str(cam / "depth" / "0000.png"), np.zeros((8, 8, 3), np.uint8))
    assert "depth must be a single-channel image" in _err(capsys, ["convert", str(g), out])


def test_existing_output_is_not_overwritten(tmp_path, sample, capsys):
    """A non-empty OUT is refused unless --overwrite."""
    bag = cs.scene_bag(sample, tmp_path / "x.bag", kind="ros1", color=False)
    assert main(["convert", str(bag), str(tmp_path / "out"), "--quiet"]) == 0
    assert "not empty" in _err(capsys, ["convert", str(bag), str(tmp_path / "out")])
    assert main(["convert", str(bag), str(tmp_path / "out"), "--quiet", "--overwrite"]) == 0


def test_intrinsics_option_forms(tmp_path):
    """--intrinsics: a list, a JSON object, a ROS camera_calibration YAML, a 3x3 text file."""
    from studio.convert.common import parse_intrinsics

    want = Intrinsics(500.0, 510.0, 320.0, 240.0)
    assert parse_intrinsics("500,510,320,240,640,480") == (want, (640, 480))
    (tmp_path / "i.json").write_text('{"fx": 500, "fy": 510, "cx": 320, "cy": 240}')
    assert parse_intrinsics(str(tmp_path / "i.json")) == (want, None)
    (tmp_path / "c.yaml").write_text(
        "image_width: 640\nimage_height: 480\ncamera_matrix:\n"
        "  rows: 3\n  cols: 3\n  data: [500, 0, 320, 0, 510, 240, 0, 0, 1]\n")
    assert parse_intrinsics(str(tmp_path / "c.yaml")) == (want, (640, 480))
    np.savetxt(tmp_path / "k.txt", want.K)
    assert parse_intrinsics(str(tmp_path / "k.txt")) == (want, None)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_pairing_uses_header_stamps(tmp_path, sample, kind):
    """Colour stamped 3 ms after the depth but received 80 ms later is paired by its header
    stamp (read from the raw bytes, ROS 1 and CDR alike); stamp_ns is the depth's header."""
    ros1 = kind == "ros1"
    ts = cs.typestore(ros1)
    t = 1_600_000_000 * cs.NS + 123_456_789
    d = cs.image_msg(ts, np.nan_to_num(sample.depth_m), "32FC1", t, "c", ros1)
    c = cs.image_msg(ts, sample.color, "rgb8", t + 3_000_000, "c", ros1)
    msgs = [("/i", t, cs.info_msg(ts, sample, t, "c", ros1)), ("/d", t + 40_000_000, d),
            ("/rgb", t + 120_000_000, c)]
    bag = cs.write_bag(tmp_path / ("h.bag" if ros1 else "h"), msgs, kind=kind)
    (out,) = convert(bag, tmp_path / "out", ConvertOptions(progress=False))
    s = load_scene(out)
    assert s.color is not None and s.meta["stamp_ns"] == t


def test_empty_frames_among_several_are_skipped(tmp_path, sample, capsys):
    """A first frame without depth (camera warming up) is skipped with a note; a single empty
    frame is an error naming the topic."""
    ts = cs.typestore(True)
    d = np.nan_to_num(sample.depth_m).astype(np.float32)
    frames = [("/i", 1, cs.info_msg(ts, sample, 1, "c", True))]
    frames += [("/d", 10 + k, cs.image_msg(ts, d * (k > 0), "32FC1", 10 + k, "c", True))
               for k in range(3)]
    bag = cs.write_bag(tmp_path / "w.bag", frames, kind="ros1")
    assert main(["convert", str(bag), str(tmp_path / "out")]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["w_000001", "w_000002"]
    assert "frame 0 of /d has no valid depth: skipped" in capsys.readouterr().err
    err = _err(capsys, ["convert", str(bag), str(tmp_path / "one"), "--max-frames", "1"])
    assert "/d (frame 0): depth has no valid measurement" in err
