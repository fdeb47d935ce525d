"""Reading logs back: truncated MCAP recovery, Foxglove SDK files (protobuf and JSON), bad
timestamps, the task topics and the demonstration's interval."""

from __future__ import annotations

import io
import json
import os
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zstandard
from mcap.reader import NonSeekingReader

from iakt_cli.errors import InputFileError
from iakt_cli.logs import McapLog
from iakt_cli.mcap_writer import FastMcapWriter
from iakt_cli.recordings import read_demo, read_policy
from iakt_cli.tasks.base import log_task_state

N_TICKS = 3000


def _x(i: int) -> list[float]:
    return [0.5 + 1e-4 * i, 0.02 * np.sin(0.01 * i), 0.002]


def _write_log(path: Path, n: int = N_TICKS) -> Path:
    rng = np.random.default_rng(2)
    log = McapLog(path, {"seed": 4}, extra_topics=("/task/state",))
    for i in range(n):
        t = 1_000_000 * i
        log.pose("/tcp/pose", t, np.array(_x(i)), np.array([0.0, 1.0, 0.0, 0.0]))
        log.pose("/tcp/desired", t, np.array(_x(i)), np.array([0.0, 1.0, 0.0, 0.0]))
        log.wrench("/ft/wrench", t, rng.normal(size=6))
        log.joints(t, '["a","b"]', *rng.normal(size=(4, 2)))
        log.controller(t, "vtd", np.ones(6), np.ones(6), np.zeros(6), True)
        log_task_state(log, t, i % 10 != 0, 2.0 + 1e-3 * i, 1e-4)
    return log.close(True)


def _complete_chunks(raw: bytes) -> tuple[int, int]:
    """(messages, messages on channel 0 = /tcp/pose) in the chunks wholly inside ``raw``,
    counted by walking the records as the MCAP spec lays them out."""
    pos, n_all, n_pose = 8, 0, 0
    while pos + 9 <= len(raw):
        op, length = struct.unpack_from("<BQ", raw, pos)
        if pos + 9 + length > len(raw):
            break
        if op == 0x06:
            b = pos + 9 + 24 + 4
            (name_len,) = struct.unpack_from("<I", raw, b)
            (csize,) = struct.unpack_from("<Q", raw, b + 4 + name_len)
            comp = raw[b + 12 + name_len : b + 12 + name_len + csize]
            data = zstandard.ZstdDecompressor().decompress(comp, max_output_size=64 << 20)
            q = 0
            while q < len(data):
                iop, ilen = struct.unpack_from("<BQ", data, q)
                if iop == 0x05:
                    n_all += 1
                    n_pose += struct.unpack_from("<H", data, q + 9)[0] == 0
                q += 9 + ilen
        pos += 9 + length
    return n_all, n_pose


def _official_streaming_count(raw: bytes) -> int:
    n = 0
    try:
        for _ in NonSeekingReader(io.BytesIO(raw), validate_crcs=True).iter_messages(log_time_order=False):
            n += 1
    except Exception:
        pass
    return n


@pytest.fixture(scope="module")
def full_log(tmp_path_factory) -> bytes:
    return _write_log(tmp_path_factory.mktemp("full") / "full.mcap").read_bytes()


@pytest.mark.parametrize("cut", ["50%", "90%", "-100", "-8"])
def test_truncated_log_recovers_every_complete_chunk(full_log, tmp_path, cut):
    n = len(full_log)
    end = {"50%": n // 2, "90%": int(n * 0.9), "-100": n - 100, "-8": n - 8}[cut]
    raw = full_log[:end]
    path = tmp_path / "cut.mcap"
    path.write_bytes(raw)
    n_all, n_pose = _complete_chunks(raw)
    assert n_all == _official_streaming_count(raw)  # the official streaming reader agrees
    notes: list[str] = []
    d = read_demo(path, on_note=notes.append)
    assert d.metadata["recovered"] == {"messages": n_all, "complete": False}
    assert len(d.t) == n_pose and n_pose > 0
    # %.9g in the JSON: 9 significant digits
    np.testing.assert_allclose(d.positions, [_x(i) for i in range(n_pose)], rtol=6e-9, atol=1e-15)
    assert notes == [f"{path}: truncated MCAP, recovered {n_all} messages up to t = {d.t[-1]:.3f} s"]
    assert d.metadata["seed"] == 4  # the run's metadata record comes first in the file
    if cut in ("-100", "-8"):  # only the summary (or the trailing magic) is missing
        assert n_pose == N_TICKS and d.metadata["status.complete"] == "true"
    with pytest.raises(InputFileError, match="cut.mcap: truncated"):
        read_demo(path, strict=True)
    with read_policy(strict=True), pytest.raises(InputFileError, match="truncated"):
        read_demo(path)


def test_part_file_after_sigkill_is_readable(tmp_path):
    out = tmp_path / "demo_01.mcap"
    code = (
        "import os, signal, sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_recordings import _write_log\n"
        "import iakt_cli.logs as L\n"
        "L.McapLog.close = lambda self, *a, **k: os.kill(os.getpid(), signal.SIGKILL)\n"
        f"_write_log(__import__('pathlib').Path({str(out)!r}))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True)
    assert r.returncode == -signal.SIGKILL
    part = tmp_path / "demo_01.mcap.part"
    assert not out.exists() and part.exists()
    raw = part.read_bytes()
    n_all, n_pose = _complete_chunks(raw)
    d = read_demo(part)
    assert d.metadata["recovered"]["messages"] == n_all == _official_streaming_count(raw)
    assert 0 < len(d.t) == n_pose <= N_TICKS
    np.testing.assert_allclose(d.positions[-1], _x(n_pose - 1), rtol=6e-9, atol=1e-15)


def test_task_state_columns_and_interval_on_the_demo_time_base(tmp_path):
    log = McapLog(tmp_path / "t.mcap", {}, ["/tcp/pose"], extra_topics=["/task/state"])
    t0 = 500_000_000  # the first pose at 0.5 s log time: Demo.t starts there at 0
    for i in range(100):
        t = t0 + 2_000_000 * i
        log.pose("/tcp/pose", t, np.array([1e-3 * i, 0, 0]), np.array([1.0, 0, 0, 0]))
        log_task_state(log, t, 20 <= i < 70, 0.01 * i, 1e-5 * i, {"ink": 1.0})
    log.interval(t0 + 40_000_000, t0 + 140_000_000)
    d = read_demo(log.close(True))
    assert d.metadata["interval"] == pytest.approx((0.040, 0.140), abs=1e-12)
    i = np.arange(100)
    np.testing.assert_array_equal(d.col("drawing"), ((i >= 20) & (i < 70)).astype(float))
    np.testing.assert_allclose(d.col("nib_force"), 0.01 * i, rtol=1e-9)


def _foxglove_log(path: Path, encoding: str, with_orientation: bool, bare_pose: bool = False) -> list:
    import foxglove
    from foxglove.channels import PoseChannel, PoseInFrameChannel
    from foxglove.messages import Pose, PoseInFrame, Quaternion, Timestamp, Vector3

    ctx = foxglove.Context()
    w = foxglove.open_mcap(path, context=ctx)
    sent = []
    if encoding == "protobuf":
        ch = (PoseChannel if bare_pose else PoseInFrameChannel)("/tcp/pose", context=ctx)
    else:
        ch = foxglove.Channel("/tcp/pose", message_encoding="json", context=ctx)
    for i in range(20):
        p, q = [0.1 * i, -0.2, 0.003 * i], [0.0, 0.6, 0.0, 0.8]  # x, y, z, w
        if encoding == "protobuf":
            o = {"orientation": Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])} if with_orientation else {}
            pose = Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), **o)
            msg = pose if bare_pose else PoseInFrame(timestamp=Timestamp(sec=i), frame_id="world", pose=pose)
        else:
            pd = {"position": dict(zip("xyz", p, strict=True))}
            if with_orientation:
                pd["orientation"] = dict(zip("xyzw", q, strict=True))
            msg = {"timestamp": {"sec": i, "nsec": 0}, "frame_id": "world", "pose": pd}
        ch.log(msg, log_time=1_000_000_000 * i)
        sent.append(p + ([q[3], *q[:3]] if with_orientation else [1.0, 0.0, 0.0, 0.0]))
    w.close()
    return sent


@pytest.mark.parametrize(
    "encoding, with_orientation, bare",
    [("protobuf", True, False), ("protobuf", False, False), ("protobuf", True, True), ("json", False, False)],
)
def test_poses_written_by_the_foxglove_sdk(tmp_path, encoding, with_orientation, bare):
    path = tmp_path / "fox.mcap"
    sent = _foxglove_log(path, encoding, with_orientation, bare)
    d = read_demo(path)
    np.testing.assert_array_equal(d.values[:, :7], np.array(sent))
    np.testing.assert_allclose(d.t, np.arange(20.0))


@pytest.mark.parametrize(
    "times, what", [([0, 1000, 1000, 3000], "duplicate"), ([0, 2000, 1000], "decreasing")]
)
def test_non_increasing_timestamps_are_a_named_error(tmp_path, times, what):
    path = tmp_path / "dup.mcap"
    with open(path, "wb") as fh:
        w = FastMcapWriter(fh)
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        cid = w.register_channel("/tcp/pose", "json", sid)
        for t in times:
            m = {"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}}}
            w.add_message(cid, t, json.dumps(m).encode(), t)
        w.finish()
    t_bad = times[[i for i in range(1, len(times)) if times[i] <= times[i - 1]][0]]
    with pytest.raises(InputFileError, match=rf"dup.mcap: /tcp/pose has a {what} timestamp .*{t_bad} ns"):
        read_demo(path)


def test_cli_strict_refuses_and_default_notes_one_line(full_log, tmp_path, capsys):
    from iakt_cli.cli import main

    path = tmp_path / "cut.mcap"
    path.write_bytes(full_log[: len(full_log) // 2])
    args = ["evaluate", str(path), "--template", "0.5,0,0.002;0.8,0,0.002;0.8,0.1,0.002", "--json"]
    with pytest.raises(SystemExit) as e:
        main([*args, "--strict"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "truncated MCAP" in err
    with pytest.raises(SystemExit) as e:
        main(args)
    captured = capsys.readouterr()
    assert e.value.code == 0
    notes = [ln for ln in captured.err.splitlines() if ln.startswith("note:")]
    assert len(notes) == 1 and "recovered" in notes[0]
    n_pose = _complete_chunks(full_log[: len(full_log) // 2])[1]
    assert json.loads(captured.out)["logs"][0]["samples"] == n_pose


def test_truncated_before_the_first_chunk_is_a_named_error(full_log, tmp_path):
    from mcap.reader import SeekingReader

    first = SeekingReader(io.BytesIO(full_log)).get_summary().chunk_indexes[0]
    raw = full_log[: first.chunk_start_offset + first.chunk_length - 1]  # the first chunk less a byte
    path = tmp_path / "head.mcap"
    path.write_bytes(raw)
    assert _complete_chunks(raw) == (0, 0)
    with pytest.raises(InputFileError, match="head.mcap: truncated MCAP; its complete chunks hold 0"):
        read_demo(path)


def test_non_finite_and_malformed_messages_are_named_errors(tmp_path):
    def write(name, payloads):
        path = tmp_path / name
        with open(path, "wb") as fh:
            w = FastMcapWriter(fh)
            cid = w.register_channel(
                "/tcp/pose", "json", w.register_schema("foxglove.Pose", "jsonschema", b"{}")
            )
            for i, m in enumerate(payloads):
                w.add_message(cid, 1000 * (i + 1), m.encode(), 1000 * (i + 1))
            w.finish()
        return path

    ok = '{"position":{"x":0,"y":0,"z":0}}'
    with pytest.raises(InputFileError, match=r"nan.mcap: /tcp/pose has NaN or inf at log time 2000 ns"):
        read_demo(write("nan.mcap", [ok, '{"position":{"x":NaN,"y":0,"z":0}}', ok]))
    with pytest.raises(InputFileError, match=r"bad.mcap: /tcp/pose message at log time 3000 ns is malformed"):
        read_demo(write("bad.mcap", [ok, ok, '{"position":{"x":0,"y":0,"z":0}']))
    with pytest.raises(InputFileError, match=r"nopos.mcap: /tcp/pose message at log time 1000 ns .*position"):
        read_demo(write("nopos.mcap", ['{"orientation":{"x":0,"y":0,"z":0,"w":1}}', ok]))


def test_protobuf_pose_topic_with_another_schema_is_a_named_error(tmp_path):
    import foxglove
    from foxglove.channels import Vector3Channel
    from foxglove.messages import Vector3

    path = tmp_path / "vec.mcap"
    ctx = foxglove.Context()
    w = foxglove.open_mcap(path, context=ctx)
    ch = Vector3Channel("/tcp/pose", context=ctx)
    for i in range(3):
        ch.log(Vector3(x=1.0, y=2.0, z=3.0), log_time=i)
    w.close()
    with pytest.raises(InputFileError, match=r"vec.mcap: /tcp/pose has schema 'foxglove.Vector3'"):
        read_demo(path)


def test_a_log_read_twice_is_decoded_once_and_a_changed_one_again(tmp_path, monkeypatch):
    """read_demo keeps decoded logs by file identity: the second read returns an equal, separate
    copy without decoding; a rewritten file is decoded anew; a log read with a note (truncated)
    is not kept, so the note is said on every read."""
    import iakt_cli.mcap_read as mr
    from iakt_cli.recordings import Demo, read_demo, write_demo_mcap

    calls = []
    real = mr.read_mcap_demo
    monkeypatch.setattr(mr, "read_mcap_demo", lambda *a: (calls.append(a[0]), real(*a))[1])
    t = np.arange(20000) * 0.001
    P = np.column_stack([0.4 + 0.01 * t, 0.001 * t, np.full_like(t, 0.1)])
    p = tmp_path / "d.mcap"
    write_demo_mcap(p, Demo("d", t, ["x", "y", "z"], P), {"source": "test"})
    a = read_demo(p)
    b = read_demo(p)
    assert len(calls) == 1 and a is not b and np.array_equal(a.values, b.values) and a.columns == b.columns
    b.values[0, 0] = 99.0  # a caller's change stays in its copy
    b.metadata["x"] = 1
    c = read_demo(p)
    assert c.values[0, 0] == P[0, 0] and "x" not in c.metadata and len(calls) == 1
    write_demo_mcap(p, Demo("d", t, ["x", "y", "z"], P + 0.01), {"source": "test"})  # rewritten
    d = read_demo(p)
    assert len(calls) == 2 and np.allclose(d.positions, P + 0.01, atol=1e-9)
    # a truncated copy: recovered, with its note, on every read
    q = tmp_path / "cut.mcap"
    raw = p.read_bytes()
    q.write_bytes(raw[: len(raw) * 2 // 3])
    notes: list[str] = []
    for _ in range(2):
        e = read_demo(q, strict=False, on_note=notes.append)
        assert 0 < len(e.t) < len(t)
    assert len(calls) == 4 and len(notes) == 2 and "truncated" in notes[0]


def _json_log(path: Path, poses: list[bytes], extra: bytes | None = None) -> Path:
    """A log of JSON messages given as text: /tcp/pose's, /ft/wrench, /task/state and
    /controller/state in this project's layout (``extra``: one more /ft/wrench message)."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        ch = {
            t: w.register_channel(t, "json", sid)
            for t in ("/tcp/pose", "/ft/wrench", "/task/state", "/controller/state")
        }
        for i, text in enumerate(poses):
            t = 1_000_000 * (i + 1)
            stamp = b'{"timestamp":{"sec":0,"nsec":%d}' % t
            w.add_message(ch["/tcp/pose"], t, text % stamp, t)
            w.add_message(
                ch["/ft/wrench"], t,
                stamp + b',"frame_id":"world","force":{"x":0,"y":1E+2,"z":-0.0},'
                b'"torque":{"x":3,"y":4.5e-1,"z":-6}}', t,
            )  # fmt: skip
            w.add_message(
                ch["/task/state"], t,
                stamp + b',"drawing":%s,"nib_force":%d,"nib_compression":0,"extra":{"a b":1}}'
                % (b"true" if i % 2 else b"false", i), t,
            )  # fmt: skip
            w.add_message(
                ch["/controller/state"], t,
                stamp + b',"mode":"vtd","stiffness":[],"damping":[1,-2.5],"f_fwd":[0],"contact":%s}'
                % (b"true" if i % 3 else b"false"), t,
            )  # fmt: skip
        if extra is not None:
            w.add_message(ch["/ft/wrench"], 10**9, extra, 10**9)
        w.finish()
    return path


_POSE = (
    b'%s,"frame_id":"world","pose":{"position":{"x":%s,"y":%s,"z":%s},'
    b'"orientation":{"x":%s,"y":%s,"z":%s,"w":%s}}}'
)
_AWKWARD = [
    b"1e-300", b"-0.0", b"5e-324", b"1.7976931348623157e308", b"1", b"-7", b"0", b"-0.0e0",
    b"2.5E-3", b"1e+05", b"-1.5e0", b"0.1000000000000000055511151231257827021181583404541015625",
    b"123456789012345678901234567890", b"4.9406564584124654e-324", b"2.2250738585072011e-308",
    b"-0e5", b"9007199254740993", b"1" * 300, b"0.30000000000000004", b"1e-400",
]  # fmt: skip


def _awkward_poses() -> list[bytes]:
    n = len(_AWKWARD)
    return [
        _POSE.replace(b"%s", b"%%s", 1) % tuple(_AWKWARD[(i + k) % n] for k in range(7)) for i in range(n)
    ]


def _read_both(path: Path, monkeypatch) -> tuple:
    """(the reader's Demo, the Demo of every message decoded by json.loads and extract)."""
    import iakt_cli.mcap_read as mr

    fast = mr.read_mcap_demo(path, False, None)
    with monkeypatch.context() as m:
        m.setattr(mr, "_read_plain", lambda *a: None)
        general = mr.read_mcap_demo(path, False, None)
    return fast, general


def _same_demo(a, b) -> bool:
    return (
        a.columns == b.columns
        and np.array_equal(a.t, b.t)
        and np.array_equal(a.values, b.values)
        and np.array_equal(np.signbit(a.values), np.signbit(b.values))
        and a.metadata == b.metadata
    )


def test_plain_json_is_read_as_json_loads_reads_it(tmp_path, monkeypatch):
    """Messages in this project's layout are read by matching them (one pass per topic), and give
    the very floats json.loads + extract give: on a log this project wrote and on awkward
    numbers (subnormals, the largest double, -0.0, ints without a dot, a 300-digit int, digits
    past a double's precision, underflow to 0)."""
    import iakt_cli.mcap_read as mr

    logged = _write_log(tmp_path / "log.mcap", 400)
    odd = _json_log(tmp_path / "odd.mcap", _awkward_poses())
    for p in (logged, odd):
        assert mr._read_plain(p.read_bytes(), True, {}) is not None  # the matching path read it
        fast, general = _read_both(p, monkeypatch)
        assert _same_demo(fast, general)
    fast, _ = _read_both(odd, monkeypatch)
    x = fast.values[:, fast.columns.index("x")]
    assert x[1] == 0.0 and np.signbit(x[1]) and x[6] == 0.0 and not np.signbit(x[6])  # "-0.0", "0"
    assert x[2] == 5e-324 and x[3] == np.finfo(float).max and x[12] == 123456789012345678901234567890
    assert x[19] == 0.0 and x[16] == 9007199254740992.0  # round half to even


@pytest.mark.parametrize(
    "extra",
    [
        b'{"timestamp":{"sec":0,"nsec":0}, "frame_id":"w","force":{"x":1,"y":2,"z":3},'
        b'"torque":{"x":1,"y":2,"z":3}}',
        b'{"force":{"x":1,"y":2,"z":3},"torque":{"x":1,"y":2,"z":3},"timestamp":{"sec":0,"nsec":0}}',
        b'{"timestamp":{"sec":0,"nsec":0},"frame_id":"w","force":{"x":1,"y":2,"z":NaN},"torque":{"x":1,"y":2,"z":3}}',
        b'{"timestamp":{"sec":0,"nsec":0},"frame_id":"w","force":{"x":1,"y":2,"z":3},"torque":{"x":1,"y":2,"z":3}}\n'
        b'{"timestamp":{"sec":0,"nsec":0},"frame_id":"w","force":{"x":1,"y":2,"z":3},"torque":{"x":1,"y":2,"z":3}}',
    ],
    ids=["white-space", "key-order", "nan", "two-in-one"],
)
def test_json_in_another_layout_is_read_the_general_way(tmp_path, monkeypatch, extra):
    """One message the matcher does not know sends the whole file the general way: the same
    Demo, or the same error, as json.loads of every message."""
    import iakt_cli.mcap_read as mr

    p = _json_log(tmp_path / "x.mcap", _awkward_poses()[:3], extra)
    assert mr._read_plain(p.read_bytes(), True, {}) is None
    try:
        fast, general = _read_both(p, monkeypatch)
    except InputFileError as exc:
        with monkeypatch.context() as m:
            m.setattr(mr, "_read_plain", lambda *a: None)
            with pytest.raises(InputFileError) as again:
                mr.read_mcap_demo(p, False, None)
        assert str(again.value) == str(exc)
    else:
        assert _same_demo(fast, general)


def test_numbers_float_would_read_otherwise_than_json_are_not_matched(tmp_path, monkeypatch):
    """The int -0 (json: 0, so 0.0; float("-0") is -0.0) and a 400-digit int (json: an int
    float() cannot convert: the message is malformed) in messages otherwise laid out as this
    project writes them: not matched, read the general way."""
    import iakt_cli.mcap_read as mr

    def pose(x: bytes) -> bytes:
        return _POSE.replace(b"%s", b"%%s", 1) % (x, b"0", b"0", b"0", b"0", b"0", b"1")

    p = _json_log(tmp_path / "zero.mcap", [pose(b"-0")] * 3)
    assert mr._read_plain(p.read_bytes(), True, {}) is None
    fast, general = _read_both(p, monkeypatch)
    assert _same_demo(fast, general) and not np.signbit(fast.values[:, 0]).any()
    p = _json_log(tmp_path / "big.mcap", [pose(b"1" * 400)] * 3)
    assert mr._read_plain(p.read_bytes(), True, {}) is None
    with pytest.raises(
        InputFileError, match=r"/tcp/pose message at log time 1000000 ns is malformed \(OverflowError"
    ):
        mr.read_mcap_demo(p, False, None)


def test_a_log_time_beyond_int64_is_one_named_error():
    """MCAP log times are unsigned 64-bit; a time at or above 2^63 ns (the int64 nanoseconds the
    reader keeps) is an InputFileError naming the topic and the time, not an OverflowError."""
    from pathlib import Path

    from iakt_cli import mcap_read
    from iakt_cli.errors import InputFileError

    rows = [(1_000, [0.0]), (2**64 - 5, [0.0])]
    with pytest.raises(InputFileError, match=r"/tcp/pose has a log time of 18446744073709551611 ns"):
        mcap_read._times(Path("x.mcap"), "/tcp/pose", rows)
    assert list(mcap_read._times(Path("x.mcap"), "/tcp/pose", [(1, [0.0]), (2**63 - 1, [0.0])])) == [
        1,
        2**63 - 1,
    ]


def test_a_wrench_with_no_time_in_common_with_the_pose_is_refused(tmp_path):
    """The wrench is sampled onto the pose's times (sample and hold); one recorded entirely after
    the pose ends would give every row the same invented value: one InputFileError naming it."""
    from iakt_cli.errors import InputFileError
    from iakt_cli.logs import McapLog

    log = McapLog(tmp_path / "far.mcap", {"seed": 0})
    for i in range(50):
        log.pose("/tcp/pose", 1_000_000 * (i + 1), np.array([0.6, 0.0, 0.1]), np.array([1.0, 0.0, 0.0, 0.0]))
    for i in range(50):
        log.wrench("/ft/wrench", 10**15 + 1_000_000 * i, np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0]))
    path = log.close(True)
    with pytest.raises(InputFileError, match="/ft/wrench spans log time .* no common time"):
        read_demo(path)
