"""MCAP writing and reading (against the official mcap reader), CSV round trips, bad files."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, SeekingReader

from iakt_cli.errors import InputFileError
from iakt_cli.logs import McapLog
from iakt_cli.mcap_writer import FastMcapWriter
from iakt_cli.recordings import Demo, read_demo, write_csv
from iakt_cli.tasks.base import log_task_state

NAMES7 = json.dumps([f"j{i}" for i in range(1, 8)])  # seven joints


def test_fast_writer_reads_back_with_official_reader_seeking_and_streaming():
    buf = io.BytesIO()
    w = FastMcapWriter(buf, chunk_size=1000)
    sid = w.register_schema("s", "jsonschema", b"{}")
    a = w.register_channel("/a", "json", sid)
    b = w.register_channel("/b", "json", sid)
    sent = []
    for i in range(500):
        ch = a if i % 3 else b
        data = json.dumps({"i": i}).encode()
        w.add_message(ch, 1000 * i, data, 1000 * i, i)
        sent.append((ch, 1000 * i, data))
    w.add_metadata("meta", {"k": "v"})
    w.finish()
    raw = buf.getvalue()
    for Reader in (SeekingReader, NonSeekingReader):
        r = Reader(io.BytesIO(raw))
        got = [(c.id, m.log_time, m.data) for _, c, m in r.iter_messages()]
        assert got == sent
    r = SeekingReader(io.BytesIO(raw))
    s = r.get_summary()
    assert s.statistics.message_count == 500
    assert s.statistics.channel_message_counts == {a: 333, b: 167}
    assert len(s.chunk_indexes) > 1
    assert [(m.name, m.metadata) for m in r.iter_metadata()] == [("meta", {"k": "v"})]
    # time-range query through the chunk and message indexes
    part = [m.log_time for _, _, m in r.iter_messages(topics=["/b"], starting_at=30000, ending_before=60000)]
    assert part == [t for c, t, _ in sent if c == b and 30000 <= t < 60000]


def test_incomplete_log_is_valid_and_named_incomplete(tmp_path):
    log = McapLog(tmp_path / "demo_01.mcap", {"seed": 3}, ["/tcp/pose"])
    for i in range(10):
        log.pose("/tcp/pose", i * 1_000_000, np.array([0.1 * i, 0, 0]), np.array([1.0, 0, 0, 0]))
    path = log.close(False, "interrupted", 0.009)
    assert path.name == "demo_01.incomplete.mcap"
    assert not (tmp_path / "demo_01.mcap").exists() and not list(tmp_path.glob("*.part"))
    d = read_demo(path)
    assert d.metadata["status.complete"] == "false" and d.metadata["status.reason"] == "interrupted"
    np.testing.assert_allclose(d.positions[:, 0], 0.1 * np.arange(10))


def test_csv_round_trip_keeps_columns_and_precision(tmp_path):
    rng = np.random.default_rng(0)
    cols = ["x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz", "extra"]
    V = rng.normal(size=(50, len(cols)))
    d = Demo("mem", np.cumsum(rng.uniform(0.001, 0.002, 50)), cols, V)
    write_csv(tmp_path / "a.csv", d)
    e = read_demo(tmp_path / "a.csv")
    assert e.columns == cols
    np.testing.assert_array_equal(e.values, V)
    np.testing.assert_array_equal(e.t, d.t)


def test_bad_files_give_named_errors(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_demo(tmp_path / "nope.mcap")
    (tmp_path / "t.txt").write_text("x")
    with pytest.raises(InputFileError, match="unknown file type"):
        read_demo(tmp_path / "t.txt")
    (tmp_path / "m.csv").write_text("t,x,y\n0,1,2\n1,2,3\n")
    with pytest.raises(InputFileError, match="missing column"):
        read_demo(tmp_path / "m.csv")
    (tmp_path / "n.csv").write_text("t,x,y,z\n0,1,2,nan\n1,2,3,4\n")
    with pytest.raises(InputFileError, match="NaN"):
        read_demo(tmp_path / "n.csv")
    log = McapLog(tmp_path / "ok.mcap", {}, ["/tcp/pose", "/ft/wrench"])
    for i in range(2000):
        log.pose("/tcp/pose", i, np.array([i * 1e-3, 0, 0]), np.array([1.0, 0, 0, 0]))
    log.close(True)
    raw = (tmp_path / "ok.mcap").read_bytes()
    (tmp_path / "trunc.mcap").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(InputFileError, match="trunc.mcap.*truncated"):
        read_demo(tmp_path / "trunc.mcap", strict=True)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(InputFileError, match="junk.mcap.*not an MCAP"):
        read_demo(tmp_path / "junk.mcap")
    log = McapLog(tmp_path / "nopose.mcap", {}, ["/ft/wrench"])
    log.wrench("/ft/wrench", 0, np.zeros(6))
    log.close(True)
    with pytest.raises(InputFileError, match="/tcp/pose"):
        read_demo(tmp_path / "nopose.mcap")


def _real_log(path, n_ticks=1500):
    """A log as teach writes it: every default topic at each tick, realistic magnitudes."""
    rng = np.random.default_rng(11)
    log = McapLog(path, {"seed": 1})
    names = json.dumps([f"j{i}" for i in range(7)])
    for i in range(n_ticks):
        t = 1_000_000 * i
        x = np.array([0.5 + 1e-4 * i, 0.1 * np.sin(1e-3 * i), 0.002])
        q = np.array([0.0, 1.0, 0.0, 0.0])
        log.pose("/tcp/pose", t, x + rng.normal(0, 1e-5, 3), q)
        log.pose("/tcp/desired", t, x, q)
        log.wrench("/ft/wrench", t, rng.normal(0, 1, 6))
        log.wrench("/human/wrench", t, rng.normal(0, 1, 6))
        q_, qd, qdd, tau = rng.normal(0, 1, 7), rng.normal(0, 1, 7), rng.normal(0, 10, 7), rng.normal(0, 5, 7)
        log.joints(t, names, q_, qd, qdd, tau)
        log.controller(t, "vtd", np.full(6, 4000.0), np.full(6, 40.0), rng.normal(0, 1, 6), True)
        if i % 20 == 0:
            log.tf(t, [("world", "tool", x, q)])
    return log.close(True)


def test_crcs_are_written_as_the_spec_defines_them(tmp_path):
    import struct
    import zlib

    import zstandard

    raw = _real_log(tmp_path / "r.mcap").read_bytes()
    for Reader in (SeekingReader, NonSeekingReader):  # the official reader, CRCs checked
        n = sum(1 for _ in Reader(io.BytesIO(raw), validate_crcs=True).iter_messages())
        assert n == 1500 * 6 + 75
    s = SeekingReader(io.BytesIO(raw)).get_summary()
    for ci in s.chunk_indexes:  # chunk CRC = crc32 of the decompressed records
        rec = raw[ci.chunk_start_offset : ci.chunk_start_offset + ci.chunk_length]
        crc = struct.unpack_from("<I", rec, 9 + 24)[0]
        comp = rec[len(rec) - ci.compressed_size :]
        data = zstandard.ZstdDecompressor().decompress(comp, max_output_size=ci.uncompressed_size)
        assert crc == zlib.crc32(data) != 0
    footer = len(raw) - 8 - (9 + 20)
    summary_start, _, summary_crc = struct.unpack_from("<QQI", raw, footer + 9)
    assert summary_crc == zlib.crc32(raw[summary_start : footer + 9 + 16])
    data_end = summary_start - (9 + 4)
    assert raw[data_end] == 0x0F
    assert struct.unpack_from("<I", raw, data_end + 9)[0] == zlib.crc32(raw[:data_end])


def test_single_bit_flips_in_compressed_chunks_are_detected(tmp_path):
    import zstandard
    from mcap.stream_reader import CRCValidationError

    path = _real_log(tmp_path / "r.mcap", 600)
    raw = path.read_bytes()
    chunks = SeekingReader(io.BytesIO(raw)).get_summary().chunk_indexes
    rng = np.random.default_rng(5)
    bad = tmp_path / "flipped.mcap"
    for _ in range(50):
        ci = chunks[int(rng.integers(len(chunks)))]
        end = ci.chunk_start_offset + ci.chunk_length
        pos = int(rng.integers(end - ci.compressed_size, end))
        flipped = bytearray(raw)
        flipped[pos] ^= 1 << int(rng.integers(8))
        # either the CRC of the decompressed records or zstd's own frame checks catch it
        with pytest.raises((CRCValidationError, zstandard.ZstdError)):
            for _ in SeekingReader(io.BytesIO(bytes(flipped)), validate_crcs=True).iter_messages():
                pass
        bad.write_bytes(flipped)
        with pytest.raises(InputFileError, match="flipped.mcap"):
            read_demo(bad)


def test_log_as_context_manager_is_incomplete_when_the_block_raises(tmp_path):
    with pytest.raises(RuntimeError), McapLog(tmp_path / "c.mcap", {}, ["/tcp/pose"]) as log:
        for i in range(3):
            log.pose("/tcp/pose", i, np.zeros(3), np.array([1.0, 0, 0, 0]))
        raise RuntimeError("boom")
    d = read_demo(tmp_path / "c.incomplete.mcap")
    assert d.metadata["status.reason"] == "stopped by RuntimeError" and len(d.t) == 3
    with McapLog(tmp_path / "ok.mcap", {}, ["/tcp/pose"]) as log:
        for i in range(3):
            log.pose("/tcp/pose", i, np.zeros(3), np.array([1.0, 0, 0, 0]))
    assert read_demo(tmp_path / "ok.mcap").metadata["status.complete"] == "true"


def test_bulk_formatting_gives_python_percent_g_bytes():
    """The compiled %.Pg (iakt_cli.msgfmt) against Python's own % on edge cases and random
    values; an ambiguous value (a tie, NaN, inf, beyond 1e+-300) is left to Python."""
    from iakt_cli.msgfmt import format_g

    out = np.zeros(64, dtype=np.uint8)
    rng = np.random.default_rng(3)
    edge = [0.0, -0.0, 1.0, -1.0, 0.1, 1e-4, 1e-5, 9.99999999995e-5, 123456789.0, 999999999.4,
            1e9, 1e16, 1e22, 1e100, 1e-100, 4000.0, 2.5, 0.5, 1.5e-7, 5e-324, 1e300, 1e-300]  # fmt: skip
    values = edge + list(rng.standard_normal(3000) * 10.0 ** rng.integers(-25, 25, 3000))
    values += list(rng.integers(0, 2**63, 3000, dtype=np.int64).view(np.float64))
    decided = 0
    for x in values:
        for p in (6, 7, 9):
            n = format_g(float(x), p, out, 0)
            if n >= 0:
                decided += 1
                assert bytes(out[:n]).decode() == "%.*g" % (p, x), (x, p)
    assert decided > 0.9 * 3 * len(values)
    for x, p in ((1234567895.0, 9), (float("nan"), 9), (float("inf"), 6), (2e-301, 9)):
        assert format_g(x, p, out, 0) == -1  # a tie (half-even), NaN, inf, tiny: Python decides


def test_log_messages_are_the_percent_formatted_json(tmp_path):
    """Messages read back are byte for byte the JSON %-formatting gives, ambiguous values too."""
    log = McapLog(tmp_path / "b.mcap", {}, ["/tcp/pose", "/ft/wrench"], extra_topics=["/task/state"])
    rng = np.random.default_rng(8)
    want = []
    for i in range(1500):
        t = 1_000_000 * i + 7
        x = rng.normal(size=3) * 10.0 ** rng.integers(-6, 6)
        q = np.array([1.0, 0.0, -0.0, 1234567895.0]) if i == 700 else rng.normal(size=4)
        F = np.array([np.nan, np.inf, -np.inf, 2.5e-301, 0.0, 1e305]) if i == 900 else rng.normal(size=6)
        log.pose("/tcp/pose", t, x, q)
        log.wrench("/ft/wrench", t, F)
        log_task_state(log, t, i % 3 == 0, float(x[0]), 1e-4, {"ink": float(x[1]), "k": 2})
        s, n = divmod(946_684_800 * 10**9 + t, 1_000_000_000)  # the log starts at 2000-01-01T00:00:00Z
        stamp = '{"timestamp":{"sec":%d,"nsec":%d}' % (s, n)
        want.append(
            stamp + ',"frame_id":"world","pose":{"position":{"x":%.9g,"y":%.9g,"z":%.9g},"orientation":'
            '{"x":%.9g,"y":%.9g,"z":%.9g,"w":%.9g}}}' % (*x, q[1], q[2], q[3], q[0])
        )
        want.append(
            stamp + ',"frame_id":"world","force":{"x":%.6g,"y":%.6g,"z":%.6g},"torque":'
            '{"x":%.6g,"y":%.6g,"z":%.6g}}' % tuple(F)
        )
        want.append(
            stamp
            + ',"drawing":%s,"nib_force":%.9g,"nib_compression":%.9g,"extra":{"ink":%.9g,"k":%.9g}}'
            % ("true" if i % 3 == 0 else "false", x[0], 1e-4, x[1], 2)
        )
    raw = log.close(True).read_bytes()
    got = [m.data.decode() for _, _, m in SeekingReader(io.BytesIO(raw)).iter_messages(log_time_order=False)]
    assert got == want
    seqs = [m.sequence for _, _, m in SeekingReader(io.BytesIO(raw)).iter_messages(log_time_order=False)]
    assert seqs == list(range(1, len(want) + 1))


def test_a_row_of_a_group_writes_what_the_single_calls_write(tmp_path):
    """McapLog.row (one call per tick for a group of topics) against the per-topic methods."""
    rng = np.random.default_rng(4)
    ticks = [(1_000_000 * i, rng.normal(size=3), rng.normal(size=4), rng.normal(size=6), rng.normal(size=7))
             for i in range(700)]  # fmt: skip

    def read(path):
        with open(path, "rb") as fh:
            msgs = SeekingReader(fh).iter_messages(log_time_order=False)
            return [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in msgs]

    a = McapLog(tmp_path / "a.mcap", {}, ["/tcp/pose", "/ft/wrench", "/joint_states"])
    for t, x, q, F, j in ticks:
        a.pose("/tcp/pose", t, x, q)
        a.wrench("/ft/wrench", t, F)
        a.joints(t, NAMES7, j, j, -j, j)
        if t % 7 == 0:
            a.wrench("/ft/wrench", t, -F)
    b = McapLog(tmp_path / "b.mcap", {}, ["/tcp/pose", "/ft/wrench", "/joint_states"])
    g = b.group([("pose", "/tcp/pose"), ("wrench", "/ft/wrench"), ("joints", NAMES7, 7)])
    for t, x, q, F, j in ticks:
        b.row(g, t, (x, q, F, j, j, -j), tuple(j.tolist()))
        if t % 7 == 0:
            b.wrench("/ft/wrench", t, -F)
    assert read(a.close(True)) == read(b.close(True))


def test_the_readers_own_chunk_parsing_yields_what_the_official_reader_yields(tmp_path):
    """mcap_read parses a clean file's chunks itself (twice as fast): the same schema, channel
    and message (times, sequence, bytes) in the same order as the official SeekingReader's
    iter_messages; a chunk it cannot vouch for (a flipped bit, lz4) leaves it to the official."""
    from iakt_cli.mcap_read import _chunk_messages, read_topics

    raw = _real_log(tmp_path / "r.mcap", 1500).read_bytes()
    reader = SeekingReader(io.BytesIO(raw), validate_crcs=True)
    summary = reader.get_summary()
    assert len(summary.chunk_indexes) > 1
    for topics in (frozenset(read_topics()), frozenset({"/ft/wrench"}), frozenset({"/tf"})):
        fast = _chunk_messages(raw, summary, topics)
        official = reader.iter_messages(topics=list(topics), log_time_order=False)

        def rows(msgs):
            return [(s.id if s else None, c.id, c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for s, c, m in msgs]  # fmt: skip

        assert fast is not None and rows(fast) == rows(official) and len(fast) >= 75
    ci = summary.chunk_indexes[1]
    flipped = bytearray(raw)
    flipped[ci.chunk_start_offset + ci.chunk_length - 10] ^= 4  # inside the compressed records
    assert _chunk_messages(bytes(flipped), summary, frozenset(read_topics())) is None


def _pose_log(path, threaded: bool, n: int = 4000) -> McapLog:
    log = McapLog(path, {"seed": 1}, topics=["/tcp/pose"])
    log.threaded = threaded
    rng = np.random.default_rng(3)
    for i in range(n):
        log.pose("/tcp/pose", 1_000_000 * i, rng.normal(0, 1, 3), np.array([1.0, 0.0, 0.0, 0.0]))
    return log


def test_the_writer_thread_writes_the_bytes_the_caller_would(tmp_path):
    """Encoding and writing on the log's writer thread (what the compiled loop turns on) gives
    the file the caller's own thread gives, and every message reads back."""
    a = _pose_log(tmp_path / "a.mcap", False).close(True)
    b = _pose_log(tmp_path / "b.mcap", True).close(True)
    assert a.read_bytes() == b.read_bytes()
    with open(b, "rb") as fh:
        assert sum(1 for _ in SeekingReader(fh).iter_messages()) == 4000


def test_a_writer_thread_error_reaches_the_caller_and_the_thread_ends(tmp_path):
    log = McapLog(tmp_path / "e.mcap", {}, topics=["/tcp/pose"])
    log.threaded = True
    real = log.w.write_chunk
    calls = {"n": 0}

    def failing(data, index):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(28, "No space left on device")
        return real(data, index)

    log.w.write_chunk = failing
    q = np.array([1.0, 0.0, 0.0, 0.0])
    with pytest.raises(OSError, match="No space left"):
        for i in range(200_000):  # raised at a later call, once the thread's job has failed
            log.pose("/tcp/pose", 1_000_000 * i, np.array([0.5, 0.0, 0.1]), q)
        log.close(True)
    thread = log._thread
    log.close(False, "stopped")  # the earlier chunks and the status: a valid, incomplete log
    assert thread is None or not thread.is_alive()
    assert read_demo(tmp_path / "e.incomplete.mcap").metadata["status.reason"] == "stopped"
