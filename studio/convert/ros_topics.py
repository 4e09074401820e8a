"""Which topics of a bag to read: every image / CameraInfo topic classified from its first
message (depth, colour, info), and the choice of the depth, CameraInfo and colour topics (named
by the user, or found; ambiguity is an error listing the candidates)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import StudioError
from . import ros_images as ri
from .common import ConvertOptions

__all__ = ["IMAGE", "COMPRESSED", "INFO", "Topic", "survey", "pick_depth", "pick_info",
           "pick_color"]

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
INFO = "sensor_msgs/msg/CameraInfo"

@dataclass
class Topic:
    """One image or CameraInfo topic: its connections, kind and first message's facts."""

    name: str
    msgtype: str
    conns: list[Any]
    count: int
    kind: str = "other"          # depth | color | info | other
    frame_id: str = ""
    size: tuple[int, int] = (0, 0)

    @property
    def compressed(self) -> bool:
        """Whether it carries sensor_msgs/CompressedImage."""
        return self.msgtype == COMPRESSED


def _first(reader: Any, topic: Topic) -> Any:
    """The first message of ``topic``, deserialised (None if it has none)."""
    for conn, _, raw in reader.messages(connections=topic.conns):
        return reader.deserialize(raw, conn.msgtype)
    return None


def survey(reader: Any, path: Path) -> dict[str, Topic]:
    """Every image and CameraInfo topic of the bag, classified from its first message."""
    topics: dict[str, Topic] = {}
    for name, info in reader.topics.items():
        if info.msgtype not in (IMAGE, COMPRESSED, INFO):
            continue
        t = Topic(name, info.msgtype, list(info.connections), int(info.msgcount))
        msg = _first(reader, t)
        if msg is None:
            continue
        t.frame_id = str(getattr(msg.header, "frame_id", "")).lstrip("/")
        if t.msgtype == INFO:
            t.kind, t.size = "info", (int(msg.width), int(msg.height))
        else:
            try:
                t.kind = ri.image_kind(msg, t.compressed)
            except StudioError:
                t.kind = "other"
            if t.kind != "other":
                t.size = _image_size(msg, t, path)
        topics[name] = t
    return topics


def _image_size(msg: Any, topic: Topic, path: Path) -> tuple[int, int]:
    """(w, h) of an image message (compressed ones are decoded)."""
    if not topic.compressed:
        return (int(msg.width), int(msg.height))
    img = (ri.decode_depth(msg, True, topic.name, None) if topic.kind == "depth"
           else ri.decode_color(msg, True, topic.name))
    return (img.shape[1], img.shape[0])


def _named(topics: dict[str, Topic], name: str, kinds: tuple[str, ...], opt: str,
           path: Path) -> Topic:
    """The topic the user named (a leading '/' optional); raise listing the candidates."""
    t = topics.get(name) or topics.get("/" + name.lstrip("/"))
    if t is None or t.kind not in kinds:
        cands = [n for n, x in topics.items() if x.kind in kinds]
        raise StudioError("no such topic of the right type in the bag", file=path, field=opt,
                          expected=cands or f"a {'/'.join(kinds)} topic", actual=name)
    return t


def pick_depth(topics: dict[str, Topic], opts: ConvertOptions, path: Path) -> Topic:
    """The depth topic: named, or the single depth-encoded image topic."""
    if opts.depth_topic:
        return _named(topics, opts.depth_topic, ("depth",), "--depth-topic", path)
    cands = [t for t in topics.values() if t.kind == "depth"]
    if not cands:
        raise StudioError("no depth image topic (sensor_msgs/Image 16UC1/32FC1/mono16 or a "
                          "16-bit CompressedImage)", file=path, field="--depth-topic",
                          actual=[f"{t.name} ({t.kind})" for t in topics.values()] or "no images")
    if len(cands) > 1:
        raise StudioError("several depth topics: choose one with --depth-topic", file=path,
                          field="--depth-topic", expected=[t.name for t in cands])
    return cands[0]


def _namespace(topic: str) -> str:
    """The topic's namespace ('/cam/depth/image_raw' -> '/cam/depth')."""
    return topic.rsplit("/", 1)[0]


def pick_info(topics: dict[str, Topic], depth: Topic, opts: ConvertOptions,
               path: Path) -> Topic | None:
    """The CameraInfo topic: named, or the one beside the depth topic (None with --intrinsics)."""
    if opts.info_topic:
        return _named(topics, opts.info_topic, ("info",), "--info-topic", path)
    cands = [t for t in topics.values() if t.kind == "info"]
    if opts.intrinsics is not None:
        return None
    if not cands:
        raise StudioError("missing CameraInfo: the bag has no sensor_msgs/CameraInfo topic "
                          "(give --intrinsics fx,fy,cx,cy)", file=path, field="--info-topic")
    for rule in (lambda t: t.frame_id == depth.frame_id and t.size == depth.size,
                 lambda t: _namespace(t.name) == _namespace(depth.name),
                 lambda t: t.frame_id == depth.frame_id, lambda t: True):
        hits = [t for t in cands if rule(t)]
        if len(hits) == 1:
            return hits[0]
    raise StudioError(f"several CameraInfo topics: choose the one of {depth.name} with "
                      "--info-topic", file=path, field="--info-topic",
                      expected=[t.name for t in cands])


def pick_color(topics: dict[str, Topic], depth: Topic, opts: ConvertOptions,
                path: Path, notes: list[str]) -> Topic | None:
    """The colour topic: named ("none" = off), or the pixel-aligned one if it is clear."""
    if opts.color_topic and opts.color_topic.lower() == "none":
        return None
    if opts.color_topic:
        t = _named(topics, opts.color_topic, ("color",), "--color-topic", path)
        if t.size != depth.size:
            raise StudioError("colour is not pixel-aligned with depth: sizes differ", file=path,
                              field=f"--color-topic {t.name}",
                              expected=f"{depth.size[0]}x{depth.size[1]} ({depth.name})",
                              actual=f"{t.size[0]}x{t.size[1]}")
        return t
    cands = [t for t in topics.values() if t.kind == "color" and t.size == depth.size]
    same_frame = [t for t in cands if t.frame_id == depth.frame_id]
    pick = same_frame if len(same_frame) == 1 else cands
    if len(pick) == 1:
        return pick[0]
    others = [t.name for t in topics.values() if t.kind == "color"]
    if others:
        notes.append(f"no colour: none of {others} is clearly pixel-aligned with {depth.name} "
                     "(name one with --color-topic)")
    return None
