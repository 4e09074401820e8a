"""Test inputs for ``studio convert``, written from a project scene with the real libraries:
rosbags (ROS 1 bags, ROS 2 sqlite3 / MCAP bags), open3d (PLY / PCD), and the ARC, GraspNet and
BOP folder layouts (OpenCV PNGs, numpy, scipy .mat, JSON) as their public tools write them."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from studio.scene_io import Scene

NS = 1_000_000_000


def _u16(depth_m: np.ndarray, unit_m: float) -> np.ndarray:
    """Metres -> uint16 in ``unit_m`` (0 = none)."""
    return np.rint(np.nan_to_num(depth_m) / unit_m).astype(np.uint16)


def _bgr(scene: Scene) -> np.ndarray:
    """The scene's colour as OpenCV BGR."""
    return cv2.cvtColor(scene.color, cv2.COLOR_RGB2BGR)


# ---------------------------------------------------------------------------- ROS bags


def typestore(ros1: bool):
    """The rosbags type store for ROS 1 (Noetic) or ROS 2 (Humble)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def header(ts, stamp_ns: int, frame_id: str, ros1: bool):
    """A std_msgs/Header."""
    T = ts.types
    stamp = T["builtin_interfaces/msg/Time"](sec=stamp_ns // NS, nanosec=stamp_ns % NS)
    if ros1:
        return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame_id)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def image_msg(ts, arr: np.ndarray, encoding: str, stamp_ns: int, frame_id: str, ros1: bool,
              pad: int = 0):
    """A sensor_msgs/Image of ``arr`` (rows padded by ``pad`` bytes to exercise ``step``)."""
    h, w = arr.shape[:2]
    row = arr.reshape(h, -1).view(np.uint8).reshape(h, -1)
    if pad:
        row = np.concatenate([row, np.zeros((h, pad), np.uint8)], axis=1)
    return ts.types["sensor_msgs/msg/Image"](
        header=header(ts, stamp_ns, frame_id, ros1), height=h, width=w, encoding=encoding,
        is_bigendian=0, step=row.shape[1], data=np.ascontiguousarray(row).reshape(-1))


def compressed_msg(ts, img: np.ndarray, fmt: str, ext: str, stamp_ns: int, frame_id: str,
                   ros1: bool):
    """A sensor_msgs/CompressedImage of ``img`` encoded as ``ext`` (".png", ".jpg")."""
    ok, buf = cv2.imencode(ext, img)
    assert ok
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=header(ts, stamp_ns, frame_id, ros1), format=fmt, data=buf.reshape(-1))


def info_msg(ts, scene: Scene, stamp_ns: int, frame_id: str, ros1: bool, *,
             size: tuple[int, int] | None = None):
    """A sensor_msgs/CameraInfo of the scene's intrinsics (ROS 1 K/D/R/P or ROS 2 k/d/r/p)."""
    T = ts.types
    i = scene.intrinsics
    h, w = scene.shape
    w, h = size or (w, h)
    K = np.array([i.fx, 0, i.cx, 0, i.fy, i.cy, 0, 0, 1], np.float64)
    P = np.array([i.fx, 0, i.cx, 0, 0, i.fy, i.cy, 0, 0, 0, 1, 0], np.float64)
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    names = ("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p")
    arrays = dict(zip(names, (np.zeros(5), K, np.eye(3).reshape(-1), P)))
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(ts, stamp_ns, frame_id, ros1), height=h, width=w,
        distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **arrays)


def write_bag(path: Path, messages: list[tuple[str, int, object]], *, kind: str) -> Path:
    """Write (topic, bag time ns, message) triples: kind = ros1 | sqlite3 | mcap."""
    ros1 = kind == "ros1"
    ts = typestore(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
    conns: dict[str, object] = {}
    with writer:
        for topic, t_ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=ts)
            data = ts.serialize_ros1(msg, msg.__msgtype__) if ros1 else \
                ts.serialize_cdr(msg, msg.__msgtype__)
            writer.write(conns[topic], t_ns, data)
    return path


def scene_bag(scene: Scene, path: Path, *, kind: str, depth_encoding: str = "32FC1",
              color: bool = True, frames: int = 1, t0_ns: int = 1_700_000_000 * NS,
              period_ns: int = NS // 10, info_after: bool = False,
              depth_topic: str = "/camera/depth/image_rect_raw",
              info_topic: str = "/camera/depth/camera_info",
              color_topic: str = "/camera/color/image_raw",
              frame_id: str = "camera_depth_optical_frame", pad: int = 0) -> Path:
    """A bag with ``frames`` copies of the scene: depth (32FC1 m or 16UC1 mm), CameraInfo
    (before or after the images) and rgb8 colour stamped 3 ms after each depth frame."""
    ros1 = kind == "ros1"
    ts = typestore(ros1)
    if depth_encoding == "32FC1":
        raw = np.nan_to_num(scene.depth_m).astype(np.float32)
    else:
        raw = _u16(scene.depth_m, 1e-3)
    msgs = []
    for k in range(frames):
        t = t0_ns + k * period_ns
        msgs.append((depth_topic, t, image_msg(ts, raw, depth_encoding, t, frame_id, ros1, pad)))
        if color and scene.color is not None:
            tc = t + 3_000_000
            msgs.append((color_topic, tc, image_msg(ts, scene.color, "rgb8", tc, frame_id, ros1)))
    info = (info_topic, t0_ns + (frames * period_ns if info_after else -1),
            info_msg(ts, scene, t0_ns, frame_id, ros1))
    msgs = msgs + [info] if info_after else [info] + msgs
    return write_bag(path, sorted(msgs, key=lambda m: m[1]), kind=kind)


# ---------------------------------------------------------------------------- point clouds


def scene_points(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel 3-D points (H*W, 3), NaN where there is no depth, and colours in [0, 1]."""
    h, w = scene.shape
    i = scene.intrinsics
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    z = scene.depth_m.astype(np.float64)
    pts = np.stack([(u - i.cx) * z / i.fx, (v - i.cy) * z / i.fy, z], axis=-1).reshape(-1, 3)
    pts[(z <= 0).reshape(-1)] = np.nan
    colors = scene.color.reshape(-1, 3).astype(np.float64) / 255.0
    return pts, colors


def write_cloud(scene: Scene, path: Path, *, organised: bool, seed: int = 0) -> Path:
    """An open3d PLY/PCD: organised (every pixel, NaN kept; a PCD gets WIDTH/HEIGHT) or
    unorganised (valid points only, shuffled)."""
    import open3d as o3d

    pts, colors = scene_points(scene)
    if not organised:
        keep = np.isfinite(pts).all(axis=1)
        order = np.random.default_rng(seed).permutation(int(keep.sum()))
        pts, colors = pts[keep][order], colors[keep][order]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    cloud.colors = o3d.utility.Vector3dVector(colors)
    assert o3d.io.write_point_cloud(str(path), cloud)
    if organised and path.suffix == ".pcd":  # as PCL writes organised clouds
        h, w = scene.shape
        data = path.read_bytes()
        data = data.replace(f"WIDTH {h * w}\nHEIGHT 1\n".encode(),
                            f"WIDTH {w}\nHEIGHT {h}\n".encode(), 1)
        path.write_bytes(data)
    return path


# ---------------------------------------------------------------------------- datasets


def write_arc(scene: Scene, root: Path, name: str = "000000-0") -> Path:
    """The ARC suction dataset layout (depth in 0.1 mm, 3x3 text intrinsics)."""
    for sub in ("color-input", "depth-input", "camera-intrinsics", "depth-background"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(root / "color-input" / f"{name}.png"), _bgr(scene))
    cv2.imwrite(str(root / "depth-input" / f"{name}.png"), _u16(scene.depth_m, 1e-4))
    if scene.background_depth_m is not None:
        cv2.imwrite(str(root / "depth-background" / f"{name}.png"),
                    _u16(scene.background_depth_m, 1e-4))
    np.savetxt(root / "camera-intrinsics" / f"{name}.txt", scene.intrinsics.K, fmt="%.6f",
               delimiter="\t")
    (root / "test-split.txt").write_text(name + "\n")
    return root


def write_graspnet(scene: Scene, root: Path, *, factor_depth: float = 10000.0) -> Path:
    """scenes/scene_0000/realsense/{rgb,depth,label,meta}/0000.* + camK.npy (+ poses)."""
    import scipy.io

    cam = root / "scenes" / "scene_0000" / "realsense"
    for sub in ("rgb", "depth", "label", "meta"):
        (cam / sub).mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(cam / "rgb" / "0000.png"), _bgr(scene))
    cv2.imwrite(str(cam / "depth" / "0000.png"), _u16(scene.depth_m, 1.0 / factor_depth))
    if scene.instances is not None:
        cv2.imwrite(str(cam / "label" / "0000.png"), scene.instances.astype(np.uint8))
    scipy.io.savemat(str(cam / "meta" / "0000.mat"),
                     {"intrinsic_matrix": scene.intrinsics.K,
                      "factor_depth": np.array([[factor_depth]])})
    np.save(cam / "camK.npy", scene.intrinsics.K)
    np.save(cam / "camera_poses.npy", np.eye(4)[None])
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.8]
    np.save(cam / "cam0_wrt_table.npy", T)
    return root


def write_bop(scene: Scene, root: Path, *, depth_scale: float = 0.1) -> Path:
    """A BOP scene folder 000001/ (depth in depth_scale mm, rgb/, mask_visib/ per instance)."""
    d = root / "000001"
    for sub in ("depth", "rgb", "mask_visib"):
        (d / sub).mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(d / "depth" / "000000.png"), _u16(scene.depth_m, depth_scale * 1e-3))
    cv2.imwrite(str(d / "rgb" / "000000.png"), _bgr(scene))
    ids = [] if scene.instances is None else [int(i) for i in np.unique(scene.instances) if i]
    for gt, obj in enumerate(ids):
        mask = (scene.instances == obj).astype(np.uint8) * 255
        cv2.imwrite(str(d / "mask_visib" / f"000000_{gt:06d}.png"), mask)
    cam = {"0": {"cam_K": scene.intrinsics.K.reshape(-1).tolist(), "depth_scale": depth_scale,
                 "cam_R_w2c": np.eye(3).reshape(-1).tolist(), "cam_t_w2c": [0.0, 0.0, 900.0]}}
    (d / "scene_camera.json").write_text(json.dumps(cam))
    gt = {"0": [{"obj_id": k + 1} for k in range(len(ids))]}
    (d / "scene_gt.json").write_text(json.dumps(gt))
    return root
