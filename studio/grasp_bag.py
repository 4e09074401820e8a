"""Grasps -> a ROS bag for RViz / Foxglove (``studio detect --out-bag``), written with rosbags.

Per detected scene, at the scene's ``stamp_ns`` (a converted bag frame) or 0.1 s apart:

- ``/studio/grasps``: geometry_msgs/PoseArray, the tool poses in the camera frame (frame_id =
  the scene's ``frame_id``, else ``camera``), best first;
- ``/studio/grasps_base``: the same in the robot base frame (frame_id ``base``), when the
  grasps have ``position_base`` (a camera pose was given);
- ``/studio/grasp_markers``: visualization_msgs/MarkerArray in the camera frame: an arrow from
  each grasp's pre-grasp point to the grasp (the approach) and its rank and score as text.

The format follows OUT: ``*.bag`` = ROS 1, ``*.mcap`` = a ROS 2 bag folder of that name with
MCAP storage, anything else = a ROS 2 bag folder with sqlite3 storage.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .errors import StudioError

__all__ = ["write_grasp_bag", "GRASP_TOPICS"]

GRASP_TOPICS = ("/studio/grasps", "/studio/grasps_base", "/studio/grasp_markers")
_NUMPY = {"float64": "f8", "float32": "f4", "int8": "i1", "uint8": "u1", "byte": "u1",
          "char": "u1", "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
          "int64": "i8", "uint64": "u8"}
_NS = 1_000_000_000


def _default(ts: Any, node: tuple) -> Any:
    """The zero value of one rosbags field type (base, message, array or sequence)."""
    kind, detail = node
    if kind == 1:  # base type
        name = detail[0]
        return "" if name == "string" else False if name == "bool" else \
            0.0 if name.startswith("float") else 0
    if kind == 2:  # nested message
        return build(ts, detail)
    inner, n = detail
    if inner[0] == 1 and inner[1][0] in _NUMPY:
        return np.zeros(n if kind == 3 else 0, _NUMPY[inner[1][0]])
    return [_default(ts, inner) for _ in range(n if kind == 3 else 0)]


def build(ts: Any, typename: str, **values: Any) -> Any:
    """A message of ``typename`` with ``values`` and every other field zero (ROS 1 or 2)."""
    _, fields = ts.fielddefs[typename]
    args = {name: values[name] if name in values else _default(ts, node)
            for name, node in fields}
    return ts.types[typename](**args)


def _header(ts: Any, stamp_ns: int, frame_id: str) -> Any:
    """A std_msgs/Header (seq 0 on ROS 1)."""
    stamp = build(ts, "builtin_interfaces/msg/Time", sec=stamp_ns // _NS, nanosec=stamp_ns % _NS)
    return build(ts, "std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)


def _pose(ts: Any, position: Sequence[float], q: Sequence[float]) -> Any:
    """A geometry_msgs/Pose (quaternion x, y, z, w)."""
    p = build(ts, "geometry_msgs/msg/Point", x=float(position[0]), y=float(position[1]),
              z=float(position[2]))
    o = build(ts, "geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]),
              w=float(q[3]))
    return build(ts, "geometry_msgs/msg/Pose", position=p, orientation=o)


def _markers(ts: Any, grasps: Sequence[Any], header: Any) -> Any:
    """Approach arrows and rank/score labels of ``grasps`` (camera frame)."""
    out = []
    for rank, g in enumerate(grasps):
        start = g.pre_grasp["position"] if g.pre_grasp else g.position
        pts = [build(ts, "geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2]))
               for p in (start, g.position)]
        green = max(0.0, min(1.0, float(g.score)))
        color = build(ts, "std_msgs/msg/ColorRGBA", r=1.0 - green, g=green, b=0.2, a=1.0)
        scale = build(ts, "geometry_msgs/msg/Vector3", x=0.004, y=0.008, z=0.012)
        out.append(build(ts, "visualization_msgs/msg/Marker", header=header, ns="approach",
                         id=rank, type=0, action=0, pose=_pose(ts, (0, 0, 0), (0, 0, 0, 1)),
                         scale=scale, color=color, points=pts))
        out.append(build(ts, "visualization_msgs/msg/Marker", header=header, ns="label",
                         id=rank, type=9, action=0, pose=_pose(ts, start, (0, 0, 0, 1)),
                         scale=build(ts, "geometry_msgs/msg/Vector3", z=0.015), color=color,
                         text=f"#{rank + 1} {g.gripper} {g.score:.2f}"))
    return build(ts, "visualization_msgs/msg/MarkerArray", markers=out)


def _writer(path: Path) -> tuple[Any, Any, bool]:
    """(rosbags writer, type store, is ROS 1) for OUT's suffix."""
    from rosbags.typesys import Stores, get_typestore

    if path.exists():
        raise StudioError("output bag exists already (bags are never overwritten)", file=path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".bag":
        from rosbags.rosbag1 import Writer as Writer1

        return Writer1(path), get_typestore(Stores.ROS1_NOETIC), True
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if path.suffix == ".mcap" else StoragePlugin.SQLITE3
    return Writer(path, version=9, storage_plugin=plugin), get_typestore(Stores.ROS2_HUMBLE), False


def write_grasp_bag(path: str | os.PathLike[str],
                    results: Iterable[tuple[dict[str, Any], Sequence[Any]]]) -> Path:
    """Write (scene meta, grasps) pairs as PoseArray + MarkerArray messages; return OUT."""
    out = Path(path)
    writer, ts, ros1 = _writer(out)
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    conns: dict[str, Any] = {}
    with writer:
        for k, (meta, grasps) in enumerate(results):
            stamp = int(meta.get("stamp_ns") or (k + 1) * _NS // 10)
            frame = str(meta.get("frame_id") or "camera")
            header = _header(ts, stamp, frame)
            msgs = [(GRASP_TOPICS[0], build(ts, "geometry_msgs/msg/PoseArray", header=header,
                     poses=[_pose(ts, g.position, g.quaternion) for g in grasps]))]
            if grasps and all(g.position_base is not None for g in grasps):
                msgs.append((GRASP_TOPICS[1], build(
                    ts, "geometry_msgs/msg/PoseArray", header=_header(ts, stamp, "base"),
                    poses=[_pose(ts, g.position_base, g.quaternion_base) for g in grasps])))
            msgs.append((GRASP_TOPICS[2], _markers(ts, grasps, header)))
            for topic, msg in msgs:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=ts)
                writer.write(conns[topic], stamp, serialize(msg, msg.__msgtype__))
    return out
