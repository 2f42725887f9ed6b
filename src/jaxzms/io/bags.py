"""ROS 1 / ROS 2 bags (RealSense Viewer .bag too), read without a ROS installation through the
pure-Python `rosbags` library: depth images with their camera info, each posed from /tf and
/tf_static at its stamp (interpolated as tf2 does), or PointCloud2 clouds.

Every reader raises ValueError naming the file, topic or frame that is wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxzms.common.rotations import quat_xyzw_to_matrix, slerp
from jaxzms.io.captures import DepthViews
from jaxzms.kernels.camera import Intrinsics

# ----------------------------------------------------------------------------- bags


class TfBuffer:
    """/tf and /tf_static from a bag: parent <- child transforms, static or stamped.

    `lookup(target, source, stamp)` gives the 4x4 source -> target transform at a stamp
    (nanoseconds), walking the frame tree; stamped links are taken at an exact stamp or
    interpolated (linear position, slerp rotation) between the two around it, as tf2 does.
    """

    def __init__(self):
        self.static: dict[str, tuple[str, np.ndarray]] = {}  # child -> (parent, T parent<-child)
        self.dynamic: dict[str, tuple[str, list]] = {}  # child -> (parent, [(stamp, t, q)])

    def add(self, msg, static: bool) -> None:
        for tr in msg.transforms:
            parent = tr.header.frame_id.lstrip("/")
            child = tr.child_frame_id.lstrip("/")
            t = np.array([tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z])
            q = np.array(
                [
                    tr.transform.rotation.x,
                    tr.transform.rotation.y,
                    tr.transform.rotation.z,
                    tr.transform.rotation.w,
                ]
            )
            if static:
                m = np.eye(4)
                m[:3, :3] = quat_xyzw_to_matrix(q)
                m[:3, 3] = t
                self.static[child] = (parent, m)
            else:
                stamp = tr.header.stamp.sec * 1_000_000_000 + tr.header.stamp.nanosec
                self.dynamic.setdefault(child, (parent, []))[1].append((stamp, t, q))

    def _link(self, child: str, stamp: int):
        if child in self.static:
            return self.static[child]
        parent, samples = self.dynamic[child]
        samples.sort(key=lambda s: s[0])
        stamps = [s[0] for s in samples]
        i = int(np.searchsorted(stamps, stamp))
        if i < len(stamps) and stamps[i] == stamp:
            t, q = samples[i][1], samples[i][2]
        elif 0 < i < len(stamps):
            (s0, t0, q0), (s1, t1, q1) = samples[i - 1], samples[i]
            a = (stamp - s0) / (s1 - s0)
            t, q = (1 - a) * t0 + a * t1, slerp(q0, q1, a)
        else:
            span = f"[{stamps[0]}, {stamps[-1]}]" if stamps else "none"
            raise ValueError(f"no transform {parent} <- {child} at stamp {stamp} ns (have {span})")
        m = np.eye(4)
        m[:3, :3] = quat_xyzw_to_matrix(q)
        m[:3, 3] = t
        return parent, m

    def _chain(self, frame: str, stamp: int) -> tuple[list[str], np.ndarray]:
        """Frames from `frame` up to its root, and the frame -> root transform."""
        frames, m = [frame], np.eye(4)
        while frame in self.static or frame in self.dynamic:
            frame, link = self._link(frame, stamp)
            m = link @ m
            frames.append(frame)
            if len(frames) > 64:
                raise ValueError(f"tf cycle through {frames[-3:]}")
        return frames, m

    def lookup(self, target: str, source: str, stamp: int) -> np.ndarray:
        target, source = target.lstrip("/"), source.lstrip("/")
        src_frames, src_to_root = self._chain(source, stamp)
        tgt_frames, tgt_to_root = self._chain(target, stamp)
        if src_frames[-1] != tgt_frames[-1]:
            known = sorted(set(self.static) | set(self.dynamic))
            raise ValueError(f"no tf path from {source!r} to {target!r} (frames with a parent: {known})")
        return np.linalg.inv(tgt_to_root) @ src_to_root


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _image_depth(msg, depth_scale: float, where: str) -> np.ndarray:
    enc = msg.encoding.lower()
    raw = np.frombuffer(bytes(msg.data), np.uint8)
    big = bool(msg.is_bigendian)
    if enc in ("32fc1", "32fc"):
        dt, scale = np.dtype(">f4" if big else "<f4"), None
    elif enc in ("16uc1", "mono16", "16uc"):
        dt, scale = np.dtype(">u2" if big else "<u2"), depth_scale
    else:
        raise ValueError(
            f"{where}: depth encoding {msg.encoding!r} in unknown units (expected 16UC1 or 32FC1)"
        )
    row = msg.step // dt.itemsize
    arr = raw.view(dt).reshape(msg.height, row)[:, : msg.width]
    if scale is None:
        return arr.astype(np.float32)
    return (arr.astype(np.float64) * scale).astype(np.float32)


def _cloud_points(msg, where: str) -> np.ndarray:
    fields = {f.name: f for f in msg.fields}
    if not all(k in fields for k in "xyz"):
        raise ValueError(f"{where}: PointCloud2 without x, y, z fields (has {sorted(fields)})")
    if any(fields[k].datatype != 7 for k in "xyz"):  # FLOAT32
        raise ValueError(f"{where}: x, y, z must be FLOAT32")
    n = msg.width * msg.height
    raw = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.row_step)[
        :, : msg.width * msg.point_step
    ]
    raw = raw.reshape(n, msg.point_step)
    dt = np.dtype(">f4" if msg.is_bigendian else "<f4")
    return np.stack(
        [raw[:, fields[k].offset : fields[k].offset + 4].copy().view(dt).ravel() for k in "xyz"], 1
    ).astype(np.float32)


IMAGE, INFO, CLOUD = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/PointCloud2"


class _Bag:
    """An open bag: its topics, its tf tree and its messages."""

    def __init__(self, path: Path, reader):
        self.path, self.reader = path, reader
        self.topics = {c.topic: c.msgtype for c in reader.connections}
        self.tf = TfBuffer()
        for m, topic in self.messages("/tf", "/tf_static"):
            self.tf.add(m, topic == "/tf_static")

    def pick(self, wanted, kind):
        """`wanted` checked to be a topic of `kind`, or the only topic of that kind (or None)."""
        if wanted is not None:
            if wanted not in self.topics:
                raise ValueError(f"{self.path}: no topic {wanted!r} (topics: {sorted(self.topics)})")
            if self.topics[wanted] != kind:
                raise ValueError(f"{self.path}: topic {wanted!r} is {self.topics[wanted]}, not {kind}")
            return wanted
        found = [t for t, k in self.topics.items() if k == kind]
        return found[0] if len(found) == 1 else None

    def messages(self, *topics):
        """[(message, topic)] of the topics, in bag order."""
        conns = [c for c in self.reader.connections if c.topic in topics]
        return [
            (self.reader.deserialize(raw, c.msgtype), c.topic)
            for c, _, raw in self.reader.messages(connections=conns)
        ]

    def pose(self, base_frame: str, m, where: str) -> np.ndarray:
        try:
            return self.tf.lookup(base_frame, m.header.frame_id, _stamp(m))
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None


def _bag_clouds(bag: _Bag, topic: str, base_frame: str) -> list[np.ndarray]:
    """Every PointCloud2 of `topic`, moved into base_frame at its stamp."""
    views = []
    for m, _ in bag.messages(topic):
        where = f"{bag.path}:{topic}@{_stamp(m)}"
        pts, pose = _cloud_points(m, where), bag.pose(base_frame, m, where)
        views.append((pts.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32))
    if not views:
        raise ValueError(f"{bag.path}: topic {topic!r} has no messages")
    return views


def _bag_intrinsics(bag: _Bag, info_topic: str | None) -> tuple[Intrinsics, str]:
    info_t = bag.pick(info_topic, INFO)
    if info_t is None:
        raise ValueError(
            f"{bag.path}: name --info-topic (CameraInfo topics: "
            f"{[t for t, k in bag.topics.items() if k == INFO]})"
        )
    infos = bag.messages(info_t)
    if not infos:
        raise ValueError(f"{bag.path}: topic {info_t!r} has no messages")
    info = infos[0][0]
    kk = np.asarray(info.k if hasattr(info, "k") else info.K, float).reshape(3, 3)  # ROS 2 / ROS 1
    return Intrinsics(
        width=int(info.width),
        height=int(info.height),
        fx=float(kk[0, 0]),
        fy=float(kk[1, 1]),
        cx=float(kk[0, 2]),
        cy=float(kk[1, 2]),
    ), info_t


def _bag_depth(bag: _Bag, topic: str, info_topic: str | None, base_frame: str, depth_scale: float):
    """Every Image of `topic` with its pose at its stamp -> DepthViews."""
    k, info_t = _bag_intrinsics(bag, info_topic)
    depth, poses, sources = [], [], []
    for m, _ in bag.messages(topic):
        where = f"{bag.path}:{topic}@{_stamp(m)}"
        if (m.width, m.height) != (k.width, k.height):
            raise ValueError(
                f"{where}: image is {m.width} x {m.height} but {info_t} says {k.width} x {k.height}"
            )
        depth.append(_image_depth(m, depth_scale, where))
        poses.append(bag.pose(base_frame, m, where))
        sources.append(where)
    if not depth:
        raise ValueError(f"{bag.path}: topic {topic!r} has no messages")
    return DepthViews(np.stack(depth), np.stack(poses), k, sources)


def read_bag(
    path,
    *,
    depth_topic: str | None = None,
    info_topic: str | None = None,
    cloud_topic: str | None = None,
    base_frame: str = "base_link",
    depth_scale: float = 0.001,
):
    """Views from a ROS 1 or ROS 2 bag.

    Depth: sensor_msgs/Image (16UC1 x depth_scale, or 32FC1 metres) on `depth_topic` with
    sensor_msgs/CameraInfo on `info_topic`, each image's pose from /tf + /tf_static at its stamp
    -> DepthViews. Clouds: sensor_msgs/PointCloud2 on `cloud_topic`, each moved into base_frame
    at its stamp -> list of (N, 3) arrays. Without topics given, the only Image (or PointCloud2)
    topic is used.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: bag not found")
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        bag = _Bag(path, reader)
        cloud_t = bag.pick(cloud_topic, CLOUD) if cloud_topic else None
        depth_t = None if cloud_t else bag.pick(depth_topic, IMAGE)
        if depth_t is None and cloud_t is None:
            cloud_t = bag.pick(None, CLOUD)
            if cloud_t is None:
                raise ValueError(
                    f"{path}: name --depth-topic or --cloud-topic (topics: {sorted(bag.topics)})"
                )
        if cloud_t is not None:
            return _bag_clouds(bag, cloud_t, base_frame)
        return _bag_depth(bag, depth_t, info_topic, base_frame, depth_scale)


__all__ = ["TfBuffer", "read_bag"]
