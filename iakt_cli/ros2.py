"""ROS 2 bags in and out, through the pure-Python ``rosbags`` library (no ROS install; the
optional extra ``ros2``).

In (:func:`read_bag`): a rosbag2 directory (``metadata.yaml`` beside db3 or MCAP storage), a
single ``.db3`` file, or a single ``.mcap`` file with the ``ros2`` profile. The tool pose
(``geometry_msgs/msg/PoseStamped``) gives ``x, y, z, qw..qz``, the F/T sensor's
``geometry_msgs/msg/WrenchStamped`` (if any) ``fx..tz``; they become the rows an MCAP log's
``/tcp/pose`` and ``/ft/wrench`` give, and :func:`iakt_cli.mcap_read.to_decoded` makes the same
recording of them as of a log (the wrench sampled onto the pose's times). The topics are found
by name (:data:`POSE_TOPICS`, :data:`WRENCH_TOPICS`), else as the bag's only topic of that
type, or named by :class:`~iakt_cli.mcap_read.BagTopics`. Time is each message's ``header.stamp``; where every
message of a topic read carries the same stamp (a driver that leaves it unset), the bag's
receive times of every topic read instead. Joint states and ``/tf`` are not read: the pipeline
works on the tool's Cartesian path, and a bag holding only those is refused, naming its topics.

Out (:func:`write_bag`): an iakt MCAP log as a rosbag2 (MCAP storage, zstd chunks, profile
``ros2``, CDR, metadata version 8 as ROS 2 Jazzy writes it) with the topic contract's names:
``/tcp/pose`` and ``/tcp/desired`` as PoseStamped, ``/ft/wrench`` and ``/human/wrench`` as
WrenchStamped, ``/joint_states`` as ``sensor_msgs/msg/JointState`` (from foxglove.JointStates,
or an earlier log's ``iakt.JointState``; ROS's message has no acceleration), ``/tf`` as
``tf2_msgs/msg/TFMessage``; every stamp (header and bag time) the message's log time; the log's
metadata records (its run's, status, task interval) as the bag's custom data, which the reader
takes back (so an exported log learns and evaluates as the log does). The controller's, DMP's
and task's topics have no standard message type and are left out.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from iakt_cli import signals
from iakt_cli.contract import META_INTERVAL, META_RUN, META_STATUS
from iakt_cli.errors import InputFileError, UsageError
from iakt_cli.mcap_read import (
    MAGIC,
    NO_WRENCH,
    POSE_TOPIC,
    WRENCH_TOPIC,
    BagTopics,
    Decoded,
    decoded_messages,
    extract,
    is_complete,
    metadata_into,
    read_bytes,
    to_decoded,
)

INSTALL_HINT = "pip install 'iakt_cli[ros2]'"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
JOINTS_TYPE = "sensor_msgs/msg/JointState"
TF_TYPE = "tf2_msgs/msg/TFMessage"
# the names looked for, in this order: iakt's own (an exported log), then common drivers'
POSE_TOPICS = ("/tcp/pose", "/tool_pose", "/ee_pose", "/tcp_pose")
WRENCH_TOPICS = ("/ft/wrench", "/wrench", "/ft_sensor/wrench")
# what write_bag writes: a log's topic -> its ROS 2 message type
EXPORTS = {
    "/tcp/pose": POSE_TYPE,
    "/tcp/desired": POSE_TYPE,
    "/ft/wrench": WRENCH_TYPE,
    "/human/wrench": WRENCH_TYPE,
    "/joint_states": JOINTS_TYPE,
    "/tf": TF_TYPE,
}
BAG_VERSION = 8  # rosbag2 metadata version: ROS 2 Jazzy's


def _rosbags() -> Any:
    """The ``rosbags`` package, or a one-line :class:`UsageError` saying how to install it."""
    try:
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError:
        raise UsageError(f"ROS 2 bags need the 'rosbags' package: {INSTALL_HINT}") from None
    return rosbags


def _typestore() -> Any:
    rb = _rosbags()
    return rb.typesys.get_typestore(rb.typesys.Stores.ROS2_JAZZY)


def mcap_profile(raw: bytes) -> str | None:
    """The profile of the MCAP file whose bytes are ``raw`` (its Header record: ``ros2`` for a
    ROS 2 bag, empty for iakt's logs); None when ``raw`` starts with no Header record."""
    head = len(MAGIC)
    if not raw.startswith(MAGIC) or len(raw) < head + 13 or raw[head] != 0x01:
        return None
    n = int.from_bytes(raw[head + 9 : head + 13], "little")
    try:
        return raw[head + 13 : head + 13 + n].decode()
    except UnicodeDecodeError:
        return None


def is_bag(p: Path) -> bool:
    """``p`` is a ROS 2 bag: a directory holding ``metadata.yaml``, a ``.db3`` file, or an MCAP
    file with the ``ros2`` profile."""
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    suffix = p.suffix.lower()
    if suffix == ".db3":
        return True
    if suffix != ".mcap":
        return False
    try:
        with open(p, "rb") as fh:
            return mcap_profile(fh.read(4096)) == "ros2"
    except OSError:
        return False


def _listing(found: dict[str, str]) -> str:
    """A bag's topics and their types, for an error's line."""
    return ", ".join(f"{t} ({ty})" for t, ty in found.items()) or "none"


def _choose(
    p: Path, found: dict[str, str], given: str | None, names: tuple[str, ...], msgtype: str, option: str
) -> str | None:
    """The topic to read: ``given`` (it must be in the bag with type ``msgtype``), else the first
    of ``names`` the bag has with that type, else the bag's only topic of that type; None when
    it has none. One-line errors name the topics found."""
    listing = "; topics found: " + _listing(found)
    if given is not None:
        if given not in found:
            raise InputFileError(f"{p}: {option} {given} is not in the bag{listing}")
        if found[given] != msgtype:
            raise InputFileError(f"{p}: {option} {given} is {found[given]}, not {msgtype}{listing}")
        return given
    named = [t for t in names if found.get(t) == msgtype]
    if named:
        return named[0]
    typed = [t for t, ty in found.items() if ty == msgtype]
    if len(typed) > 1:
        raise InputFileError(
            f"{p}: {len(typed)} {msgtype} topics ({', '.join(typed)}), none named {', '.join(names)}; "
            f"choose one with {option}"
        )
    return typed[0] if typed else None


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose_values(m: Any) -> list[float]:
    q, x = m.pose.orientation, m.pose.position
    return [x.x, x.y, x.z, q.w, q.x, q.y, q.z]


def _wrench_values(m: Any) -> list[float]:
    f, t = m.wrench.force, m.wrench.torque
    return [f.x, f.y, f.z, t.x, t.y, t.z]


def read_bag(p: Path, topics: BagTopics | None = None) -> Decoded:
    """The recording in the ROS 2 bag ``p`` (module docstring). Named errors only."""
    rb = _rosbags()
    topics = topics or BagTopics()
    store = _typestore()
    try:
        with rb.rosbag2.Reader(p) as reader:
            meta = _metadata(p, reader)
            found = {t: info.msgtype or "(several types)" for t, info in reader.topics.items()}
            pose = _choose(p, found, topics.pose, POSE_TOPICS, POSE_TYPE, "--pose-topic")
            if pose is None:
                raise InputFileError(
                    f"{p}: no {POSE_TYPE} topic of the tool pose (looked for {', '.join(POSE_TOPICS)}; "
                    f"topics found: {_listing(found)}); a recording needs the tool pose (joint states and "
                    "/tf alone are not read): record it, or name its topic with --pose-topic"
                )
            wrench = (
                None
                if topics.wrench == NO_WRENCH
                else _choose(p, found, topics.wrench, WRENCH_TOPICS, WRENCH_TYPE, "--wrench-topic")
            )
            read: dict[str, tuple[str, Callable[[Any], list[float]]]] = {
                pose: (POSE_TOPIC, _pose_values),
                **({wrench: (WRENCH_TOPIC, _wrench_values)} if wrench is not None else {}),
            }
            stamped: dict[str, list[tuple[int, list[float]]]] = {t: [] for t in read}
            received: dict[str, list[int]] = {t: [] for t in read}
            conns = [c for c in reader.connections if c.topic in read]
            for conn, t_bag, data in reader.messages(connections=conns):
                try:
                    m = store.deserialize_cdr(data, conn.msgtype)
                    stamped[conn.topic].append((_stamp_ns(m.header), read[conn.topic][1](m)))
                except Exception as exc:
                    raise InputFileError(
                        f"{p}: {conn.topic} message at bag time {t_bag} ns is malformed "
                        f"({exc.__class__.__name__}: {exc})"
                    ) from None
                received[conn.topic].append(t_bag)
    except (InputFileError, UsageError):
        raise
    except Exception as exc:  # rosbags' own errors: a bad metadata.yaml, a damaged file
        raise InputFileError(f"{p}: unreadable ROS 2 bag ({exc.__class__.__name__}: {exc})") from None
    if len(stamped[pose]) < 2:
        raise InputFileError(f"{p}: {pose} has {len(stamped[pose])} message(s), at least 2 are needed")
    unset = [t for t, r in stamped.items() if len(r) > 1 and len({s for s, _ in r}) == 1]
    time_base = "receive" if unset else "header"
    if unset:  # every topic on one clock: the bag's
        stamped = {
            t: [(tb, v) for tb, (_, v) in zip(received[t], r, strict=True)] for t, r in stamped.items()
        }
    meta["ros2"] = {"pose_topic": pose, "wrench_topic": wrench, "time": time_base}
    rows = {read[t][0]: r for t, r in stamped.items()}
    return to_decoded(p, rows, meta, {read[t][0]: t for t in read})


# --- writing ----------------------------------------------------------------------------------


def _get(d: Any, key: str, default: Any = None) -> Any:
    """``d[key]`` of a JSON object, the attribute of a protobuf message; ``default`` when absent."""
    return d.get(key, default) if isinstance(d, dict) else getattr(d, key, default)


class _Builder:
    """ROS 2 messages of a log's decoded messages (:data:`EXPORTS`), from the type store."""

    def __init__(self, store: Any) -> None:
        self.T = store.types

    def header(self, t_ns: int, frame: str) -> Any:
        T = self.T
        stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def vec(self, x: float, y: float, z: float) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def quat(self, w: float, x: float, y: float, z: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)

    def build(self, msgtype: str, t_ns: int, d: Any) -> Any:
        T = self.T
        frame = str(_get(d, "frame_id", "") or "world")
        if msgtype == POSE_TYPE:
            v = extract(POSE_TOPIC, d)  # x, y, z, qw, qx, qy, qz
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2]), orientation=self.quat(*v[3:])
            )
            return T[POSE_TYPE](header=self.header(t_ns, frame), pose=pose)
        if msgtype == WRENCH_TYPE:
            v = extract(WRENCH_TOPIC, d)
            wrench = T["geometry_msgs/msg/Wrench"](force=self.vec(*v[:3]), torque=self.vec(*v[3:]))
            return T[WRENCH_TYPE](header=self.header(t_ns, frame), wrench=wrench)
        if msgtype == JOINTS_TYPE:
            import numpy as np

            keys = ("position", "velocity", "effort")
            joints = _get(d, "joints")
            if joints is not None:  # foxglove.JointStates: one object per joint
                names = [str(_get(j, "name", "")) for j in joints]
                cols = {k: [float(_get(j, k, 0.0)) for j in joints] for k in keys}
            else:  # an earlier log's iakt.JointState: one array per quantity
                names = [str(n) for n in _get(d, "name", [])]
                cols = {k: list(_get(d, k, [])) for k in keys}
            return T[JOINTS_TYPE](
                header=self.header(t_ns, ""),
                name=names,
                **{k: np.asarray(v, dtype=np.float64) for k, v in cols.items()},
            )
        transforms = []
        for tr in _get(d, "transforms", []):
            p, q = _get(tr, "translation"), _get(tr, "rotation")
            transform = T["geometry_msgs/msg/Transform"](
                translation=self.vec(*(float(_get(p, k, 0.0)) for k in "xyz")),
                rotation=self.quat(*(float(_get(q, k, 1.0 if k == "w" else 0.0)) for k in "wxyz")),
            )
            transforms.append(
                T["geometry_msgs/msg/TransformStamped"](
                    header=self.header(t_ns, str(_get(tr, "parent_frame_id", ""))),
                    child_frame_id=str(_get(tr, "child_frame_id", "")),
                    transform=transform,
                )
            )
        return T[TF_TYPE](transforms=transforms)


def _custom_data(meta: dict[str, Any]) -> dict[str, str]:
    """A log's metadata records (as :func:`~iakt_cli.mcap_read.metadata_into` put them into
    ``meta``) as the bag's custom data, ``RECORD.KEY``: the run's (``iakt.template``, ...), its
    status (``iakt.status.complete``, ...) and task interval (``iakt.interval.start_ns``, ...)."""
    out: dict[str, str] = {}
    for k, v in meta.items():
        if k == "_interval_ns":
            out.update(
                zip((f"{META_INTERVAL}.start_ns", f"{META_INTERVAL}.end_ns"), map(str, v), strict=True)
            )
        elif k.startswith("status."):
            out[f"{META_STATUS}.{k.removeprefix('status.')}"] = str(v)
        elif not k.startswith("_"):
            out[f"{META_RUN}.{k}"] = str(v)
    return out


def _metadata(p: Path, reader: Any) -> dict[str, Any]:
    """The iakt metadata an exported bag carries in its custom data (:func:`_custom_data`), as an
    MCAP log's records give it; empty for any other bag. A rosbag2 directory holds it in its
    metadata.yaml, a single MCAP file in its ``rosbag2`` metadata record (which rosbags does not
    read); a .db3 file alone has none."""
    custom: dict[str, Any] = {}
    if p.is_dir():
        custom = dict(getattr(reader.storage.metadata, "custom", None) or {})
    elif p.suffix.lower() == ".mcap":
        from mcap.reader import make_reader
        from ruamel.yaml import YAML

        with open(p, "rb") as fh:
            for rec in make_reader(fh).iter_metadata():
                if rec.name == "rosbag2":
                    info = YAML(typ="safe").load(rec.metadata.get("serialized_metadata", "")) or {}
                    custom = dict(info.get("custom_data") or {})
    records: dict[str, dict[str, str]] = {}
    for k, v in custom.items():
        name, _, key = str(k).rpartition(".")
        records.setdefault(name, {})[key] = str(v)
    meta: dict[str, Any] = {}
    for name, data in records.items():
        metadata_into(meta, name, data)
    return meta


def write_bag(log: Path, out: Path) -> dict[str, int]:
    """Write the iakt MCAP log ``log`` as the ROS 2 bag ``out`` (module docstring): a rosbag2
    directory, or for a name ending in ``.mcap`` the bag's single MCAP file. ``out`` is claimed
    by the caller; the bag is written beside it and moved in when complete. Returns the messages
    written per topic. Named errors only."""
    rb = _rosbags()
    raw = read_bytes(log)
    store = _typestore()
    build = _Builder(store)
    single = out.suffix.lower() == ".mcap"
    name = out.stem if single else out.name
    tmp = Path(tempfile.mkdtemp(prefix=".export-", dir=out.parent))
    counts: dict[str, int] = {}
    try:
        writer = rb.rosbag2.Writer(
            tmp / name, version=BAG_VERSION, storage_plugin=rb.rosbag2.StoragePlugin.MCAP
        )
        writer.set_compression(rb.rosbag2.CompressionMode.STORAGE, rb.rosbag2.CompressionFormat.ZSTD)
        conns: dict[str, Any] = {}
        meta: dict[str, Any] = {}
        with writer:
            for topic, t_ns, d in decoded_messages(log, raw, tuple(EXPORTS), meta):
                msgtype = EXPORTS[topic]
                try:
                    data = store.serialize_cdr(build.build(msgtype, t_ns, d), msgtype)
                except Exception as exc:
                    raise InputFileError(
                        f"{log}: {topic} message at log time {t_ns} ns cannot be a {msgtype} "
                        f"({exc.__class__.__name__}: {exc})"
                    ) from None
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(conns[topic], t_ns, data)
                counts[topic] = counts.get(topic, 0) + 1
                signals.check()  # SIGINT or SIGTERM: stop, and the partial bag is removed below
            if not is_complete(raw) and meta.get("status.complete") != "false":
                # a truncated log: the bag says so, as the log's reader does, and --strict refuses it
                meta["status.complete"] = "false"
                meta["status.reason"] = "exported from a truncated log (up to its last complete chunk)"
            for k, v in _custom_data(meta).items():
                writer.set_custom_data(k, v)
        files = (
            [tmp / name / f"{name}.mcap"]
            if single
            else [tmp / name / f"{name}.mcap", tmp / name / "metadata.yaml"]
        )
        for f in files:  # on disk before they take the bag's name; metadata.yaml, which opens it, last
            with open(f, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(f, out if single else out / f.name)
    except OSError as exc:
        if exc.filename is None:  # a write's error names no file
            exc.add_note(f"while writing {out}")
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return counts
