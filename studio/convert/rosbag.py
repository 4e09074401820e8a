"""ROS 1 bags, ROS 2 bags (sqlite3 or MCAP) and bare .mcap/.db3 files -> scene folders, through
the pure-Python ``rosbags`` library (no ROS install).

The depth topic (sensor_msgs/Image or CompressedImage), its CameraInfo and an optional colour
topic are chosen by the user or found: the single depth-encoded image topic, the CameraInfo
beside it (same frame_id, else same namespace, else the only one), a colour topic of the same
size (same frame_id first). CameraInfo may arrive before or after the images: the one nearest
in time to each depth frame is used. Colour is paired with depth by the nearest timestamp
(header stamps, else the bag's receive times) within ``sync_tol_s``.
"""

from __future__ import annotations

import bisect
import os
import struct
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from ..errors import StudioError
from ..scene_io import Scene
from . import ros_images as ri
from .common import ConvertOptions, SceneSource, check_depth, select_frames
from .ros_topics import Topic, pick_color, pick_depth, pick_info, survey

__all__ = ["is_bag", "open_bag_source", "list_topics"]

_MAGIC = {b"#ROSBAG V2.0": ".bag", b"\x89MCAP0\r\n": ".mcap", b"SQLite format 3\x00": ".db3"}


def _magic_suffix(path: Path) -> str | None:
    """The bag suffix that a file's first bytes announce, or None."""
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return None
    return next((s for m, s in _MAGIC.items() if head.startswith(m)), None)


def is_bag(path: Path) -> bool:
    """A ROS 1 bag, a rosbag2 folder (or its metadata.yaml), or an .mcap/.db3 file (by suffix
    or by magic bytes)."""
    if path.name == "metadata.yaml":
        return True
    if path.is_dir():
        return (path / "metadata.yaml").is_file() or bool(_storage_files(path))
    return path.suffix.lower() in (".bag", ".mcap", ".db3") or _magic_suffix(path) is not None


def _storage_files(folder: Path) -> list[Path]:
    """The .db3 / .mcap files of a rosbag2 folder."""
    return sorted(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap") and p.is_file())


@contextmanager
def _reader(path: Path) -> Iterator[Any]:
    """An open rosbags AnyReader for ``path`` (a file of any suffix, or a rosbag2 folder)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with tempfile.TemporaryDirectory(prefix="studio-bag-") as tmp:
        path = path.parent if path.name == "metadata.yaml" else path
        target = path
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            files = _storage_files(path)
            if len(files) != 1:
                raise StudioError("rosbag2 folder without metadata.yaml must hold one .db3 or "
                                  ".mcap file", file=path, actual=[f.name for f in files])
            target = files[0]
        elif path.is_file():
            suffix = _magic_suffix(path) or path.suffix.lower()
            if suffix != path.suffix:
                target = Path(tmp) / f"bag{suffix}"
                os.symlink(path.resolve(), target)
        try:
            reader = AnyReader([target], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
        except StudioError:
            raise
        except Exception as exc:  # rosbags, sqlite, lz4, zstd: several error types on open
            raise StudioError(f"cannot read bag: {exc}", file=path) from None
        try:
            yield reader
        except _rosbags_errors() as exc:  # a damaged chunk or message met while reading
            raise StudioError(f"cannot read bag: {exc}", file=path) from None
        finally:
            reader.close()


def _rosbags_errors() -> tuple[type[BaseException], ...]:
    """The exception types rosbags raises for unreadable bags and messages."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as ReaderError1
    from rosbags.rosbag2 import ReaderError as ReaderError2
    from rosbags.serde import SerdeError

    return (AnyReaderError, ReaderError1, ReaderError2, SerdeError)


def list_topics(path: Path) -> list[str]:
    """One line per image / CameraInfo topic: name, type, count, kind, size, frame_id."""
    with _reader(path) as reader:
        topics = survey(reader, path)
    return [f"{t.name}  {t.msgtype.split('/')[-1]}  {t.count} msgs  {t.kind}  "
            f"{t.size[0]}x{t.size[1]}  frame_id={t.frame_id or '-'}" for t in topics.values()]


@dataclass
class _Stamps:
    """Timestamps (ns) of one topic's messages, in bag order, and the stamp used for pairing."""

    bag_ns: list[int] = field(default_factory=list)
    header_ns: list[int] = field(default_factory=list)

    @property
    def stamped(self) -> bool:
        """Whether every message has a header stamp."""
        return bool(self.header_ns) and all(self.header_ns)

    def times(self) -> list[int]:
        """Header stamps when every message has one, else the bag's receive times."""
        return self.header_ns if self.stamped else self.bag_ns


def _clock(a: _Stamps, b: _Stamps) -> tuple[list[int], list[int]]:
    """Both topics' header stamps if both have them, else both topics' receive times."""
    both = a.stamped and b.stamped
    return (a.header_ns, b.header_ns) if both else (a.bag_ns, b.bag_ns)


def _collect(reader: Any, topics: list[Topic]) -> tuple[dict[str, _Stamps], dict[str, list]]:
    """Stamps of every message on ``topics``; CameraInfo messages are kept (they are small)."""
    stamps = {t.name: _Stamps() for t in topics}
    infos: dict[str, list] = {t.name: [] for t in topics if t.kind == "info"}
    conns = [c for t in topics for c in t.conns]
    for conn, bag_ns, raw in reader.messages(connections=conns):
        s = stamps[conn.topic]
        s.bag_ns.append(bag_ns)
        if conn.topic in infos:
            msg = reader.deserialize(raw, conn.msgtype)
            infos[conn.topic].append(msg)
            s.header_ns.append(ri.stamp_ns(msg))
        else:  # images: the stamp without decoding megabytes of pixels
            s.header_ns.append(_raw_stamp(raw, reader.is2))
    return stamps, infos


def _raw_stamp(raw: bytes | memoryview, is2: bool) -> int:
    """header.stamp (ns) of a serialised message that starts with a std_msgs/Header:
    CDR (4-byte encapsulation, int32 sec, uint32 nanosec) or ROS 1 (uint32 seq, sec, nsec)."""
    b = bytes(raw[:12])
    if len(b) < 12:
        return 0
    if is2:
        order = "<" if b[1] == 1 else ">"
        sec, nsec = struct.unpack(order + "iI", b[4:12])
    else:
        sec, nsec = struct.unpack("<II", b[4:12])
    return sec * 1_000_000_000 + nsec


def _pair(times: list[int], targets: list[int], tol_ns: float) -> list[int]:
    """For each target time, the index into ``times`` of the nearest one within ``tol_ns``
    (-1 if none)."""
    order = sorted(range(len(times)), key=times.__getitem__)
    ordered = [times[k] for k in order]
    out = []
    for t in targets:
        j = bisect.bisect_left(ordered, t)
        best = min((k for k in (j - 1, j) if 0 <= k < len(ordered)),
                   key=lambda k: abs(ordered[k] - t), default=None)
        ok = best is not None and abs(ordered[best] - t) <= tol_ns
        out.append(order[best] if ok else -1)
    return out


def _window(times: list[int], opts: ConvertOptions) -> list[int]:
    """Indices of depth frames inside [start_s, end_s] (seconds after the first depth frame)."""
    t0 = min(times)
    lo = -float("inf") if opts.start_s is None else t0 + opts.start_s * 1e9
    hi = float("inf") if opts.end_s is None else t0 + opts.end_s * 1e9
    return [i for i, t in enumerate(times) if lo <= t <= hi]


@dataclass
class _Plan:
    """What to read: depth frame indices, each one's colour index (or -1) and CameraInfo."""

    depth: Topic
    info: Topic | None
    color: Topic | None
    frames: list[int]
    color_of: dict[int, int]
    info_of: dict[int, Any]
    times: list[int]


def _plan(reader: Any, path: Path, opts: ConvertOptions, notes: list[str]) -> _Plan:
    """Choose topics, frames and pairs (one pass over the chosen topics' messages)."""
    topics = survey(reader, path)
    depth = pick_depth(topics, opts, path)
    info = pick_info(topics, depth, opts, path)
    color = pick_color(topics, depth, opts, path, notes)
    stamps, infos = _collect(reader, [t for t in (depth, info, color) if t is not None])
    dtimes = stamps[depth.name].times()
    window = _window(dtimes, opts)
    frames = [window[i] for i in select_frames(len(window), opts)]
    color_of: dict[int, int] = {}
    if color is not None:
        dt, ct = _clock(stamps[depth.name], stamps[color.name])
        pairs = _pair(ct, [dt[i] for i in frames], opts.sync_tol_s * 1e9)
        color_of = {i: j for i, j in zip(frames, pairs) if j >= 0}
        if len(color_of) < len(frames):
            notes.append(f"{len(frames) - len(color_of)} of {len(frames)} depth frames have no "
                         f"colour within {opts.sync_tol_s * 1e3:.0f} ms on {color.name}: "
                         "written depth-only")
    info_of: dict[int, Any] = {}
    if info is not None:
        dt, it = _clock(stamps[depth.name], stamps[info.name])
        pairs = _pair(it, [dt[i] for i in frames], float("inf"))
        info_of = {i: infos[info.name][j] for i, j in zip(frames, pairs)}
        if frames and ri.camera_model(info_of[frames[0]], info.name).distorted:
            notes.append(f"{info.name} has lens distortion: depth is used as recorded "
                         "(pinhole); record a rectified topic for exact 3-D")
    return _Plan(depth, info, color, frames, color_of, info_of, dtimes)


def _scene(plan: _Plan, i: int, depth_msg: Any, color_msg: Any, path: Path,
           opts: ConvertOptions) -> Scene:
    """One depth frame (and its colour) as a Scene."""
    where = plan.depth.name
    depth = ri.decode_depth(depth_msg, plan.depth.compressed, where, opts.depth_unit_m)
    check_depth(depth, file=path, field=f"{where} (frame {i})")
    h, w = depth.shape
    if opts.intrinsics is not None:
        intr = opts.intrinsics
        if opts.size is not None and opts.size != (w, h):
            raise StudioError("--intrinsics size does not match the depth image", field=where,
                              expected=f"{w}x{h}", actual=f"{opts.size[0]}x{opts.size[1]}")
    else:
        assert plan.info is not None
        model = ri.camera_model(plan.info_of[i], plan.info.name)
        intr = ri.fit_to_image(model, w, h, plan.info.name)
    color = None
    if color_msg is not None:
        assert plan.color is not None
        color = ri.decode_color(color_msg, plan.color.compressed, plan.color.name)
        if color.shape[:2] != depth.shape:
            raise StudioError("colour is not pixel-aligned with depth: sizes differ", file=path,
                              field=plan.color.name, expected=f"{w}x{h} ({where})",
                              actual=f"{color.shape[1]}x{color.shape[0]}")
    source = f"{path.name}: {where}" + (f" + {plan.color.name}" if color is not None else "")
    meta = {"camera": plan.depth.frame_id or "ROS camera", "license": "", "source": source,
            "description": f"frame {i} of {where}", "stamp_ns": plan.times[i],
            "frame_id": plan.depth.frame_id}
    return Scene(depth_m=depth, intrinsics=intr, color=color, meta=meta)


def _scene_or_skip(plan: _Plan, i: int, depth_msg: Any, color_msg: Any, path: Path,
                   opts: ConvertOptions, notes: list[str]) -> Scene | None:
    """:func:`_scene`, or None (noted) for an empty frame among several."""
    try:
        return _scene(plan, i, depth_msg, color_msg, path, opts)
    except StudioError as exc:
        if len(plan.frames) == 1 or not exc.problem.startswith("depth has no"):
            raise
        notes.append(f"frame {i} of {plan.depth.name} has no valid depth: skipped")
        return None


def _iter_scenes(path: Path, plan: _Plan, opts: ConvertOptions,
                 notes: list[str]) -> Iterator[tuple[str, Scene]]:
    """Decode the planned frames in bag order, pairing colour as it arrives; of several
    frames, one without any valid depth (a camera warming up) is skipped with a note."""
    stem = _stem(path)
    with _reader(path) as reader:
        topics = reader.topics
        names = [plan.depth.name] + ([plan.color.name] if plan.color else [])
        conns = [c for n in names for c in topics[n].connections]
        wanted = set(plan.frames)
        uses: dict[int, int] = {}  # colour index -> depth frames still to pair with it
        for j in plan.color_of.values():
            uses[j] = uses.get(j, 0) + 1
        counters = dict.fromkeys(names, -1)
        pending: dict[int, Any] = {}
        colors: dict[int, Any] = {}
        for conn, _, raw in reader.messages(connections=conns):
            counters[conn.topic] += 1
            k = counters[conn.topic]
            if conn.topic == plan.depth.name and k in wanted:
                pending[k] = reader.deserialize(raw, conn.msgtype)
            elif conn.topic != plan.depth.name and k in uses:
                colors[k] = reader.deserialize(raw, conn.msgtype)
            for i in sorted(pending):
                j = plan.color_of.get(i, -1)
                if j < 0 or j in colors:
                    scene = _scene_or_skip(plan, i, pending.pop(i), colors.get(j), path, opts,
                                           notes)
                    if scene is not None:
                        yield f"{stem}_{i:06d}", scene
                    if j >= 0:
                        uses[j] -= 1
                        if not uses[j]:
                            del colors[j]  # keep only colour frames still to be paired


def _stem(path: Path) -> str:
    """A scene-name prefix from the bag's file or folder name."""
    name = path.name
    for suffix in (".bag", ".mcap", ".db3"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    return name or "bag"


def open_bag_source(path: Path, opts: ConvertOptions) -> SceneSource:
    """Plan a bag conversion (topics, frames, pairs); the scenes are read when iterated."""
    notes: list[str] = []
    with _reader(path) as reader:
        plan = _plan(reader, path, opts, notes)
    stem = _stem(path)
    chosen = f"depth {plan.depth.name}" + (f", colour {plan.color.name}" if plan.color else "") \
        + (f", CameraInfo {plan.info.name}" if plan.info else ", --intrinsics")
    notes.insert(0, chosen)
    return SceneSource("bag", [f"{stem}_{i:06d}" for i in plan.frames],
                       lambda: _iter_scenes(path, plan, opts, notes), notes)
