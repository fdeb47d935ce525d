"""Reading an MCAP log into columns (:class:`Decoded`, which :func:`iakt_cli.recordings.read_demo`
makes a :class:`~iakt_cli.recordings.Demo`): the topic contract's topics, the columns the tasks'
topics declare (:attr:`iakt_cli.tasks.base.TaskTopic.columns`), Foxglove's own pose schemas
(JSON or protobuf), and truncated files.

A complete file (ending in the MCAP magic) is read through its summary with CRCs checked. A file
without its footer (a ``.part`` left by a killed run, a cut copy) is read by the streaming
reader up to its last complete record: every message of every complete chunk is recovered.
Messages are decoded with the schema the file carries; protobuf schemas are FileDescriptorSets.
"""

from __future__ import annotations

import dataclasses
import io
import json
import re
import struct
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from iakt_cli.contract import (
    FORCE_COLS,
    META_INTERVAL,
    META_RUN,
    META_STATUS,
    POSE_COLS,
    POSE_SCHEMAS,
    QUAT_COLS,
    TORQUE_COLS,
)
from iakt_cli.errors import EmptyLogError, InputFileError
from iakt_cli.msgfmt import RE_ARR, RE_NUM, RE_STAMP, RE_STR
from iakt_cli.tasks import registry
from iakt_cli.tasks.base import TaskTopic

MAGIC = b"\x89MCAP0\r\n"
POSE_TOPIC, WRENCH_TOPIC, CONTROLLER_TOPIC = ("/tcp/pose", "/ft/wrench", "/controller/state")
_OWN = (POSE_TOPIC, WRENCH_TOPIC, CONTROLLER_TOPIC)


def _task_reads() -> dict[str, TaskTopic]:
    """The registered tasks' topics that give columns, by name."""
    return {n: t for n, t in registry.task_topics().items() if t.columns and n not in _OWN}


def read_topics() -> tuple[str, ...]:
    """The topics a recording is read from: the contract's, then the tasks' with columns."""
    return (*_OWN, *_task_reads())


NO_WRENCH = "none"  # BagTopics.wrench: read no wrench (no force columns)
_HIDDEN = ""  # a file's topic read as none (the contract's name, when another topic stands for it)


class BagTopics(NamedTuple):
    """The topics the tool pose and the F/T sensor's wrench are read from, as the options
    ``--pose-topic`` and ``--wrench-topic`` name them: for a ROS 2 bag (:mod:`iakt_cli.ros2`) and
    an MCAP recording (another tool's topic names, Foxglove's schemas); None: found as usual."""

    pose: str | None = None
    wrench: str | None = None  # NO_WRENCH: none


def renames(topics: BagTopics | None) -> dict[str, str]:
    """The file's topic -> the read topic it is read as, for an MCAP recording read with
    ``topics``: the topic given for the pose read as ``/tcp/pose`` (the file's own
    ``/tcp/pose``, if any, then read as none), likewise the wrench; ``none`` hides the wrench."""
    chosen = topics or BagTopics()
    out: dict[str, str] = {}
    for given, own in (chosen.pose, POSE_TOPIC), (chosen.wrench, WRENCH_TOPIC):
        if given is None or given == own:
            continue
        out[own] = _HIDDEN
        if given != NO_WRENCH or own != WRENCH_TOPIC:
            out[given] = own
    return out


def _file_topics(reads: tuple[str, ...], rename: dict[str, str]) -> tuple[str, ...]:
    """The file's topics read as ``reads`` under ``rename``."""
    return tuple(dict.fromkeys(f for f in (*reads, *rename) if rename.get(f, f) in reads))


_JSON_KEYS = (
    "template", "config", "teach_config", "demonstrator", "seed", "demo_index", "learned_dims", "task_options"
)  # fmt: skip


_EXPECTED = "_expected_counts"  # the summary's message counts per read topic (internal)


class Decoded(NamedTuple):
    """A log's recording: time ``t (n,)`` [s] from its first ``/tcp/pose`` message, the named
    ``columns`` of ``values (n, c)``, and its ``metadata``."""

    t: np.ndarray
    columns: list[str]
    values: np.ndarray
    metadata: dict[str, Any]


def read_bytes(p: Path) -> bytes:
    """The file's bytes; :class:`InputFileError` naming it when it cannot be read."""
    try:
        return p.read_bytes()
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read ({exc.strerror or exc.__class__.__name__})") from None


def read_mcap_demo(
    p: Path,
    strict: bool,
    on_note: Callable[[str], None] | None,
    raw: bytes | None = None,
    topics: BagTopics | None = None,
) -> Decoded:
    """Read ``p`` (its bytes ``raw`` if the caller has them), the pose and wrench from the
    ``topics`` given (:func:`renames`); a truncated file is recovered (or, ``strict``, refused).
    Named errors only."""
    raw = read_bytes(p) if raw is None else raw
    rename = renames(topics)
    shown = {r: f for f, r in rename.items() if r != _HIDDEN}  # a read topic's name in the file
    pose_name = shown.get(POSE_TOPIC, POSE_TOPIC)
    if not raw.startswith(MAGIC):
        raise InputFileError(f"{p}: not an MCAP file (no MCAP magic at the start)")
    complete = is_complete(raw)
    if not complete and strict:
        raise InputFileError(f"{p}: truncated MCAP (no footer); refused in strict mode")
    if complete and not _summary_intact(raw):
        raise InputFileError(
            f"{p}: corrupt MCAP: the summary section's CRC does not match (a channel, schema, "
            "statistics or index record was changed after the file was written)"
        )
    meta: dict[str, Any] = {}
    plain = _read_plain(raw, complete, meta, rename)
    if plain is not None:
        rows, n_msgs = plain
    else:  # read again the general way: the same rows, or the first message's or record's error
        meta = {}
        rows, n_msgs = _read_general(p, raw, complete, meta, rename)
    chosen = topics or BagTopics()
    for given, own, option in (
        (chosen.pose, POSE_TOPIC, "--pose-topic"),
        (chosen.wrench, WRENCH_TOPIC, "--wrench-topic"),
    ):
        if given not in (None, NO_WRENCH) and not rows[own]:
            found = ", ".join(meta.get(_FOUND, ())) or "none"
            raise InputFileError(f"{p}: {option} {given}: no such topic with messages; topics found: {found}")
    if not complete and len(rows[POSE_TOPIC]) < 2:
        raise InputFileError(
            f"{p}: truncated MCAP; its complete chunks hold {len(rows[POSE_TOPIC])} {pose_name} "
            "message(s), at least 2 are needed"
        )
    expected = meta.pop(_EXPECTED, {})
    short = {t: (len(rows[t]), n) for t, n in expected.items() if len(rows[t]) < n}
    if short:  # a damaged chunk the reader skipped: never a silently shorter recording
        t, (got, n) = next(iter(short.items()))
        what = f"its summary lists {n} {shown.get(t, t)} messages, {got} could be read (a damaged chunk)"
        if strict:
            raise InputFileError(f"{p}: corrupt MCAP: {what}; refused in strict mode")
        if on_note is not None:
            on_note(f"{p}: corrupt MCAP: {what}; using what was read")
    if meta.get("status.complete") == "false" and len(rows[POSE_TOPIC]) < 2:
        reason = meta.get("status.reason") or "no reason recorded"
        raise EmptyLogError(
            f"{p}: the log is marked incomplete ({reason}) and holds no recorded path "
            f"({len(rows[POSE_TOPIC])} {pose_name} messages)"
        )
    if complete and not short and not _data_section_intact(raw):
        raise InputFileError(
            f"{p}: corrupt MCAP: the data section's CRC does not match though every chunk's does "
            "(a metadata, schema or channel record was changed after the file was written)"
        )
    meta.pop(_FOUND, None)
    demo = to_decoded(p, rows, meta, shown)
    check_status(p, demo.metadata, strict, on_note)
    if short or not complete:
        demo.metadata["recovered"] = {"messages": n_msgs, "complete": False}
    if not complete and on_note is not None:
        on_note(f"{p}: truncated MCAP, recovered {n_msgs} messages up to t = {demo.t[-1]:.3f} s")
    return demo


def incomplete(meta: dict[str, Any]) -> str | None:
    """What a recording's metadata ``meta`` (an iakt log's or an exported bag's) says when its run
    said it failed (``status.complete`` false): "the log is marked incomplete (reason at t)"; else
    None."""
    if meta.get("status.complete") != "false":
        return None
    reason = meta.get("status.reason") or "no reason recorded"
    at = meta.get("status.t")
    return f"the log is marked incomplete ({reason}{f' at t = {at} s' if at else ''})"


def check_status(p: Path, meta: dict[str, Any], strict: bool, on_note: Callable[[str], None] | None) -> None:
    """A recording whose run said it failed (:func:`incomplete`): refused with ``strict``, else a
    note."""
    what = incomplete(meta)
    if what is None:
        return
    if strict:
        raise InputFileError(f"{p}: {what}; refused in strict mode")
    if on_note is not None:
        on_note(f"{p}: {what}; using what it holds")


_FOOTER = struct.Struct("<BQQQI")  # opcode 0x02, length 20, summary start, summary offset start, CRC
_DATA_END = struct.Struct("<BQI")  # opcode 0x0F, length 4, data section CRC


def _footer(raw: bytes) -> tuple[int, int, int] | None:
    """The Footer record's position, summary start and summary CRC; None where the bytes before
    the closing magic are no Footer record."""
    foot = len(raw) - len(MAGIC) - _FOOTER.size
    if foot < len(MAGIC):
        return None
    op, _n, summary_start, _offsets, crc = _FOOTER.unpack_from(raw, foot)
    return (foot, summary_start, crc) if op == 0x02 else None


def _data_section_intact(raw: bytes) -> bool:
    """The DataEnd record's CRC-32 of everything before it (the leading magic and the data
    section, as the MCAP spec defines it) matches, is 0 (not computed by the writer), or the file
    has no DataEnd where the footer says: only a match that fails is False."""
    footer = _footer(raw)
    if footer is None:
        return True
    foot, summary_start, _crc = footer
    end = (summary_start if summary_start else foot) - _DATA_END.size
    if end < len(MAGIC):
        return True
    op, n, crc = _DATA_END.unpack_from(raw, end)
    if op != 0x0F or n != 4 or crc == 0:
        return True
    return zlib.crc32(memoryview(raw)[:end]) == crc


def _summary_intact(raw: bytes) -> bool:
    """The footer's CRC-32 of the summary section and the footer up to it (as the MCAP spec
    defines it; its channels name the topics read) matches, or is 0 (not computed): only a match
    that fails is False."""
    footer = _footer(raw)
    if footer is None or footer[2] == 0:
        return True
    foot, summary_start, crc = footer
    start = summary_start if len(MAGIC) <= summary_start <= foot else foot
    return zlib.crc32(memoryview(raw)[start : len(raw) - len(MAGIC) - 4]) == crc


def is_complete(raw: bytes) -> bool:
    """The file ends in a footer and the closing magic; else it is truncated."""
    return len(raw) >= 2 * len(MAGIC) + 9 and raw.endswith(MAGIC)


def _decoding(
    p: Path,
    raw: bytes,
    complete: bool,
    meta: dict[str, Any],
    topics: tuple[str, ...],
    rename: dict[str, str] | None = None,
) -> Iterator[tuple[Any, Any, Callable[[bytes], Any] | None]]:
    """(channel, message, its channel's decoder) of each message :func:`_messages` yields (its
    topics as ``rename`` reads them); the decoder is None for a topic not in ``topics``. Named
    errors only."""
    decoders: dict[int, Callable[[bytes], Any]] = {}
    try:
        for schema, channel, msg in _messages(raw, complete, meta, topics, rename):
            if channel.topic not in topics:
                yield channel, msg, None
                continue
            dec = decoders.get(channel.id)
            if dec is None:
                dec = decoders[channel.id] = _decoder(p, schema, channel)
            yield channel, msg, dec
    except InputFileError:
        raise
    except Exception as exc:
        raise InputFileError(f"{p}: unreadable or corrupt MCAP ({exc.__class__.__name__}: {exc})") from None


def _decoded(p: Path, channel: Any, msg: Any, dec: Callable[[bytes], Any], numbers: bool = False) -> Any:
    """``dec(msg.data)`` (``numbers``: the numbers :func:`extract` takes of it); an error of either
    (decoding, a missing or mistyped field) names the message."""
    try:
        return extract(channel.topic, dec(msg.data)) if numbers else dec(msg.data)
    except Exception as exc:
        raise InputFileError(
            f"{p}: {_file_name(channel)} message at log time {msg.log_time} ns is malformed "
            f"({exc.__class__.__name__}: {exc})"
        ) from None


def _read_general(
    p: Path, raw: bytes, complete: bool, meta: dict[str, Any], rename: dict[str, str] | None = None
) -> tuple[dict[str, list[tuple[int, list[float]]]], int]:
    """The rows of the read topics and the number of messages read, every message decoded with
    its channel's decoder (json.loads, protobuf) and :func:`extract`. Named errors only."""
    rows: dict[str, list[tuple[int, list[float]]]] = {t: [] for t in read_topics()}
    n_msgs = 0
    for channel, msg, dec in _decoding(p, raw, complete, meta, tuple(rows), rename):
        n_msgs += 1
        if dec is not None:
            rows[channel.topic].append((msg.log_time, _decoded(p, channel, msg, dec, numbers=True)))
    return rows, n_msgs


def decoded_messages(
    p: Path, raw: bytes, topics: tuple[str, ...], meta: dict[str, Any]
) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time [ns], decoded message: a JSON object or a protobuf message) of each
    message of ``topics`` in the MCAP file ``p`` (its bytes ``raw``), in file order; a truncated
    file's up to its last complete record. Its metadata records go into ``meta`` as
    :func:`metadata_into` puts them (all of them once the iteration is done). Named errors only."""
    for channel, msg, dec in _decoding(p, raw, is_complete(raw), meta, topics):
        if dec is not None:
            yield channel.topic, msg.log_time, _decoded(p, channel, msg, dec)
    meta.pop(_FOUND, None)


# JSON messages laid out as iakt's logs write them (no white space, these keys in this order,
# printable ASCII strings; iakt_cli.msgfmt's patterns), each matched whole: json.loads would
# give the same objects, and extract of them exactly the numbers captured here, converted by
# float() as json.loads and extract convert them. Anything else, however valid, is read the
# general way.
_START = rb"(?:^|(?<=\n))"
_STAMP = _START + RE_STAMP
_XYZ = rb'\{"x":(%s),"y":(%s),"z":(%s)' % (RE_NUM, RE_NUM, RE_NUM)
_PLAIN: dict[str, re.Pattern[bytes]] = {
    POSE_TOPIC: re.compile(
        _STAMP
        + rb',"frame_id":%s,"pose":\{"position":%s\},"orientation":%s,"w":(%s)\}\}\}\n'
        % (RE_STR, _XYZ, _XYZ, RE_NUM)
    ),
    WRENCH_TOPIC: re.compile(
        _STAMP + rb',"frame_id":%s,"force":%s\},"torque":%s\}\}\n' % (RE_STR, _XYZ, _XYZ)
    ),
    CONTROLLER_TOPIC: re.compile(
        _STAMP
        + rb',"mode":%s,"stiffness":%s,"damping":%s,"f_fwd":%s,"contact":(true|false)\}\n'
        % (RE_STR, RE_ARR, RE_ARR, RE_ARR)
    ),
}


def _plain(topic: str) -> re.Pattern[bytes]:
    """The pattern of ``topic``'s messages, as iakt writes them, one after the other."""
    own = _PLAIN.get(topic)
    return own if own is not None else re.compile(_START + _task_reads()[topic].plain + rb"\n")


def _plain_values(topic: str, found: list[Any]) -> list[Any]:
    """The numbers :func:`extract` takes from each message, from ``_PLAIN[topic]``'s groups."""
    f = float
    if topic == POSE_TOPIC:  # position x, y, z; orientation x, y, z, w -> x y z w qx qy qz
        return [[f(g[0]), f(g[1]), f(g[2]), f(g[6]), f(g[3]), f(g[4]), f(g[5])] for g in found]
    if topic == WRENCH_TOPIC:
        return [list(map(f, g)) for g in found]
    if topic == CONTROLLER_TOPIC:
        return [[1.0 if g == b"true" else 0.0] for g in found]
    kinds = [k for _c, _f, k in _task_reads()[topic].columns]
    return [
        [(1.0 if v == b"true" else 0.0) if k == "bool" else f(v) for k, v in zip(kinds, g, strict=True)]
        for g in (x if isinstance(x, tuple) else (x,) for x in found)
    ]


def _read_plain(
    raw: bytes, complete: bool, meta: dict[str, Any], rename: dict[str, str] | None = None
) -> tuple[dict[str, list[tuple[int, list[float]]]], int] | None:
    """What :func:`_read_general` returns, for a file whose every message on the read topics is
    JSON as :data:`_PLAIN` lays it out, each topic's messages matched in one pass over them
    joined by newlines (no message holds one); None for any other file, or any error."""
    try:
        msgs = list(_messages(raw, complete, meta, rename=rename))
    except Exception:
        return None
    got: dict[str, tuple[list[int], list[bytes]]] = {t: ([], []) for t in read_topics()}
    for _schema, channel, msg in msgs:
        into = got.get(channel.topic)
        if into is not None:
            if channel.message_encoding != "json":
                return None
            into[0].append(msg.log_time)
            into[1].append(msg.data)
    rows: dict[str, list[tuple[int, list[float]]]] = {}
    for topic, (times, datas) in got.items():
        text = b"\n".join(datas) + b"\n" if datas else b""
        if text.count(b"\n") != len(datas):
            return None
        found = _plain(topic).findall(text)
        if len(found) != len(datas):
            return None
        rows[topic] = list(zip(times, _plain_values(topic, found), strict=True))
    return rows, len(msgs)


_FOUND = "_topics_found"  # the file's topics, for an error naming a topic given (internal)
_FILE_TOPIC = "iakt.file_topic"  # a renamed channel's metadata key: its topic in the file


def _file_name(channel: Any) -> str:
    """``channel``'s topic as the file names it (:func:`_messages` may read it as another)."""
    return str((channel.metadata or {}).get(_FILE_TOPIC, channel.topic))


def _messages(
    raw: bytes,
    complete: bool,
    meta: dict[str, Any],
    topics: tuple[str, ...] | None = None,
    rename: dict[str, str] | None = None,
) -> Iterator[tuple[Any, Any, Any]]:
    """(schema, channel, message) in file order, of ``topics`` (default :func:`read_topics`; a
    truncated file's of every topic); metadata records go into ``meta``. ``rename`` (file topic
    -> read topic, :func:`renames`): each channel as the topic it is read as, its own name in its
    metadata (:func:`_file_name`)."""
    reads = read_topics() if topics is None else topics
    if not rename:
        yield from _file_messages(raw, complete, meta, reads)
        return
    as_read: dict[int, Any] = {}
    for schema, ch, msg in _file_messages(raw, complete, meta, _file_topics(reads, rename)):
        read = as_read.get(ch.id)
        if read is None:
            topic = rename.get(ch.topic, ch.topic)
            md = {**(ch.metadata or {}), _FILE_TOPIC: ch.topic}
            read = as_read[ch.id] = dataclasses.replace(ch, topic=topic, metadata=md) if topic else ch
        yield schema, read, msg
    if _EXPECTED in meta:
        counts = {rename.get(t, t): n for t, n in meta[_EXPECTED].items()}
        meta[_EXPECTED] = {t: n for t, n in counts.items() if t in reads}


def _file_messages(
    raw: bytes, complete: bool, meta: dict[str, Any], reads: tuple[str, ...]
) -> Iterator[tuple[Any, Any, Any]]:
    """:func:`_messages` of the file's own topics ``reads``; the file's topics listed in ``meta``."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import SeekingReader
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    if complete:
        reader = SeekingReader(io.BytesIO(raw), validate_crcs=True)
        for meta_rec in reader.iter_metadata():
            metadata_into(meta, meta_rec.name, meta_rec.metadata)
        summary = reader.get_summary()
        if summary is not None:
            meta[_FOUND] = sorted({ch.topic for ch in summary.channels.values()})
        if summary is not None and summary.statistics is not None:
            counts = summary.statistics.channel_message_counts
            meta[_EXPECTED] = {
                ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items() if ch.topic in reads
            }
        fast = _chunk_messages(raw, summary, frozenset(reads)) if summary is not None else None
        if fast is not None:
            yield from fast
            return
        yield from reader.iter_messages(topics=list(reads), log_time_order=False)
        return
    end = _last_complete_record_end(raw)
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    stream = StreamReader(io.BytesIO(raw[:end]), validate_crcs=True)
    try:
        for rec in stream.records:
            if isinstance(rec, Message):
                ch = channels[rec.channel_id]
                yield schemas.get(ch.schema_id), ch, rec
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
                meta[_FOUND] = sorted({*meta.get(_FOUND, ()), rec.topic})
            elif isinstance(rec, Metadata):
                metadata_into(meta, rec.name, rec.metadata)
    except EndOfFile:
        return  # the expected end: the cut after the last complete record


class _Message(NamedTuple):
    """A Message record's fields (what :func:`read_mcap_demo` reads of the official one)."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


_CHUNK_HEAD = struct.Struct("<QQQII")  # message start and end time, uncompressed size and CRC, len
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U64 = struct.Struct("<Q")
_NO_SCHEMA = object()  # a channel's schema id the summary lacks


def _chunk_messages(raw: bytes, summary: Any, topics: frozenset[str]) -> list[Any] | None:
    """The messages of ``topics`` in a complete, indexed file, as the official seeking reader
    yields them out of log-time order (its chunks matching the topics in index order, each in
    record order), parsed here without its per-field stream reads (about twice as fast for a
    demonstration). None (the caller uses the official reader) for anything but clean zstd or
    uncompressed chunks: a failed CRC, a record running past its chunk, an unknown channel, no
    chunk index (an unchunked file's messages lie in the data section itself)."""
    import zstandard

    if not summary.chunk_indexes:
        return None

    out: list[Any] = []
    channels, schemas = summary.channels, summary.schemas
    wanted = {  # the read channels and their schemas (None: schema id 0)
        cid: (None if ch.schema_id == 0 else schemas.get(ch.schema_id, _NO_SCHEMA), ch)
        for cid, ch in channels.items()
        if ch.topic in topics
    }
    try:
        for ci in summary.chunk_indexes:
            if ci.message_index_offsets and not any(
                channels[c].topic in topics for c in ci.message_index_offsets
            ):
                continue  # the official reader's _chunks_matching_topics
            pos = ci.chunk_start_offset + 9
            _, _, size, crc, n_comp = _CHUNK_HEAD.unpack_from(raw, pos)
            pos += _CHUNK_HEAD.size
            compression = raw[pos : pos + n_comp].decode()
            pos += n_comp
            (n_data,) = _U64.unpack_from(raw, pos)
            pos += 8
            if pos + n_data > len(raw):
                return None
            data = raw[pos : pos + n_data]
            if compression == "zstd":
                data = zstandard.decompress(data, size)
            elif compression:
                return None
            if crc != 0 and zlib.crc32(data) != crc:
                return None
            i, n = 0, len(data)
            while i < n:
                op = data[i]
                (length,) = _U64.unpack_from(data, i + 1)
                start = i + 9
                i = start + length
                if i > n or (op == 0x05 and length < _MESSAGE_HEAD.size):
                    return None
                if op != 0x05:  # schemas and channels inside chunks: the summary's are used
                    continue
                cid = data[start] | data[start + 1] << 8
                sel = wanted.get(cid)
                if sel is None:
                    if cid not in channels:
                        return None
                    continue
                schema, ch = sel
                if schema is _NO_SCHEMA:
                    return None
                _, seq, t_log, t_pub = _MESSAGE_HEAD.unpack_from(data, start)
                out.append((schema, ch, _Message(cid, seq, t_log, t_pub, data[start + 22 : i])))
    except (KeyError, struct.error, UnicodeDecodeError, zstandard.ZstdError):
        return None
    return out


def _last_complete_record_end(raw: bytes) -> int:
    """Offset just past the last top-level record that lies wholly inside ``raw``."""
    pos, n = len(MAGIC), len(raw)
    while pos + 9 <= n:
        length = int.from_bytes(raw[pos + 1 : pos + 9], "little")
        if pos + 9 + length > n:
            break
        pos += 9 + length
    return pos


def metadata_into(meta: dict[str, Any], name: str, data: dict[str, str]) -> None:
    """The metadata record ``name`` (:mod:`iakt_cli.contract`) into ``meta``: the run's keys as
    they are, ``iakt.status``'s as ``status.KEY``, ``iakt.interval`` as ``_interval_ns``."""
    if name == META_RUN:  # "interval" is reserved: only the iakt.interval record sets it
        meta.update({k: v for k, v in data.items() if k != "interval"})
    elif name == META_STATUS:
        meta.update({f"status.{k}": v for k, v in data.items()})
    elif name == META_INTERVAL:
        meta["_interval_ns"] = (data.get("start_ns"), data.get("end_ns"))


def _decoder(p: Path, schema: Any, channel: Any) -> Callable[[bytes], Any]:
    enc = channel.message_encoding
    # protobuf decodes by the schema's name; JSON is read by its field names, whatever the schema
    foreign = schema is not None and schema.name not in POSE_SCHEMAS
    if channel.topic == POSE_TOPIC and enc == "protobuf" and foreign:
        raise InputFileError(
            f"{p}: {_file_name(channel)} has schema {schema.name!r}; readable: {', '.join(POSE_SCHEMAS)}"
        )
    if enc == "json":
        return json.loads
    if enc == "protobuf":
        if schema is None or schema.encoding != "protobuf":
            raise InputFileError(f"{p}: {_file_name(channel)} is protobuf but has no protobuf schema")
        return _protobuf_class(p, schema.name, schema.data).FromString
    raise InputFileError(f"{p}: {_file_name(channel)} has message encoding {enc!r}; readable: json, protobuf")


def _protobuf_class(p: Path, name: str, fds_bytes: bytes) -> Any:
    """The message class ``name`` built from the schema record's FileDescriptorSet."""
    try:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    except ImportError:
        raise InputFileError(f"{p}: reading protobuf messages needs the 'protobuf' package") from None
    try:
        files = list(descriptor_pb2.FileDescriptorSet.FromString(fds_bytes).file)
        pool = descriptor_pool.DescriptorPool()
        added: set[str] = set()
        while files:  # add each file after the files it imports
            ready = [f for f in files if all(d in added for d in f.dependency)]
            if not ready:
                missing = sorted({d for f in files for d in f.dependency} - added - {f.name for f in files})
                raise InputFileError(f"{p}: protobuf schema {name} lacks file(s) {', '.join(missing)}")
            for f in ready:
                pool.Add(f)
                added.add(f.name)
                files.remove(f)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    except InputFileError:
        raise
    except Exception as exc:
        raise InputFileError(f"{p}: bad protobuf schema {name} ({exc.__class__.__name__})") from None


def _field(obj: Any, key: str) -> Any:
    """``obj[key]`` of a JSON object or a protobuf message; None when absent."""
    if isinstance(obj, dict):
        return obj.get(key)
    return getattr(obj, key) if obj.HasField(key) else None


def _num(obj: Any, key: str, default: float | None) -> float:
    """A number of a JSON object (``default`` when absent; None: it must be there) or of a
    protobuf message (proto3: an absent number is 0)."""
    if isinstance(obj, dict):
        if key not in obj and default is None:
            raise KeyError(key)
        v = obj.get(key, default)
        if not isinstance(v, int | float) or isinstance(v, bool):
            raise TypeError(f"{key} is not a number")
        return float(v)
    return float(getattr(obj, key))


def extract(topic: str, d: Any) -> list[float]:
    """The numbers a Demo keeps from one decoded message of ``topic``."""
    if topic == POSE_TOPIC:
        pose = _field(d, "pose") if _has(d, "pose") else d  # PoseInFrame or a bare Pose
        pos = _field(pose, "position")
        if pos is None:
            raise KeyError("position")
        o = _field(pose, "orientation")
        q = [1.0, 0.0, 0.0, 0.0] if o is None else [_num(o, k, 1.0 if k == "w" else 0.0) for k in "wxyz"]
        return [_num(pos, "x", None), _num(pos, "y", None), _num(pos, "z", None), *q]
    if topic == WRENCH_TOPIC:
        f, tq = d["force"], d["torque"]
        return [_num(f, k, 0.0) for k in "xyz"] + [_num(tq, k, 0.0) for k in "xyz"]
    if topic == CONTROLLER_TOPIC:
        return [1.0 if d.get("contact") else 0.0]
    return [
        (1.0 if d[key] else 0.0) if kind == "bool" else _num(d, key, 0.0)
        for _col, key, kind in _task_reads()[topic].columns
    ]


def _has(d: Any, key: str) -> bool:
    if isinstance(d, dict):
        return key in d
    return key in d.DESCRIPTOR.fields_by_name


def _times(p: Path, topic: str, rows: list[tuple[int, list[float]]]) -> np.ndarray:
    try:
        t = np.array([r[0] for r in rows], dtype=np.int64)
    except OverflowError:  # MCAP's log time is unsigned 64-bit; ours are int64 nanoseconds
        big = next(r[0] for r in rows if r[0] >= 2**63)
        raise InputFileError(
            f"{p}: {topic} has a log time of {big} ns, beyond the 2^63 ns this reader takes"
        ) from None
    if t.size and t.min() < 0:
        raise InputFileError(f"{p}: {topic} has a negative time of {int(t.min())} ns")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "duplicate" if t[i] == t[i - 1] else "decreasing"
        raise InputFileError(
            f"{p}: {topic} has a {what} timestamp at t = {(t[i] - t[0]) * 1e-9:.6f} s "
            f"(log time {t[i]} ns); time must increase strictly"
        )
    return t


def _values(p: Path, topic: str, rows: list[tuple[int, list[float]]]) -> np.ndarray:
    V = np.array([r[1] for r in rows], dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(V).all(axis=1))
    if bad.size:
        raise InputFileError(f"{p}: {topic} has NaN or inf at log time {rows[int(bad[0])][0]} ns")
    return V


def to_decoded(
    p: Path,
    rows: dict[str, list[tuple[int, list[float]]]],
    meta: dict[str, Any],
    shown: dict[str, str] | None = None,
) -> Decoded:
    """The recording of the read topics' ``rows`` (t [ns], numbers as :func:`extract` gives
    them): the pose's times, the other topics sampled onto them. ``shown``: the name an error
    gives a topic (a ROS 2 bag's own topic names), by read topic."""
    name = (shown or {}).get
    pose = rows[POSE_TOPIC]
    if len(pose) < 2:
        raise InputFileError(
            f"{p}: topic {name(POSE_TOPIC, POSE_TOPIC)} missing or has fewer than 2 messages"
        )
    t_ns = _times(p, name(POSE_TOPIC, POSE_TOPIC), pose)
    cols = list(POSE_COLS + QUAT_COLS)
    blocks = [_values(p, name(POSE_TOPIC, POSE_TOPIC), pose)]
    for topic, names in (
        (WRENCH_TOPIC, FORCE_COLS + TORQUE_COLS),
        (CONTROLLER_TOPIC, ("contact",)),
        *((n, tuple(c for c, _f, _k in t.columns)) for n, t in _task_reads().items()),
    ):
        if rows.get(topic):
            ts = _times(p, name(topic, topic), rows[topic])
            if ts[0] > t_ns[-1] or ts[-1] < t_ns[0]:  # sample-and-hold would invent every value
                raise InputFileError(
                    f"{p}: {name(topic, topic)} spans log time {ts[0]}..{ts[-1]} ns and the pose "
                    f"{t_ns[0]}..{t_ns[-1]} ns: no common time to sample it at"
                )
            V = _values(p, name(topic, topic), rows[topic])
            idx = np.clip(np.searchsorted(ts, t_ns), 0, len(ts) - 1)  # sample and hold
            blocks.append(V[idx])
            cols += list(names)
    for k in _JSON_KEYS:
        if k in meta:
            try:
                meta[k] = json.loads(meta[k])
            except (TypeError, json.JSONDecodeError):
                pass
    if "_interval_ns" in meta:
        start, end = meta.pop("_interval_ns")
        try:
            a, b = int(start), int(end)
        except (TypeError, ValueError):
            raise InputFileError(f"{p}: metadata {META_INTERVAL} has bad start_ns/end_ns") from None
        meta["interval"] = ((a - int(t_ns[0])) * 1e-9, (b - int(t_ns[0])) * 1e-9)
    return Decoded((t_ns - t_ns[0]) * 1e-9, cols, np.hstack(blocks), meta)
