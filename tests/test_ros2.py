"""ROS 2 bags: ``iakt export --ros2`` read back by rosbags itself, and align/learn/evaluate reading
bags written here with rosbags (MCAP and db3 storage) as they read the same data as CSV."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from iakt_cli.logs import McapLog
from iakt_cli.recordings import Demo, read_demo, write_csv

STORE = get_typestore(Stores.ROS2_HUMBLE)  # another distro's definitions than the exporter's
T = STORE.types
N = 300  # samples of the bag recordings [1 kHz]


def one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# --- export ------------------------------------------------------------------------------------


def _log(path: Path, n: int = 400, complete: bool = True) -> Path:
    """A log of every exported topic (and /controller/state, which is not exported), random values;
    closed as a finished run's, or (``complete`` False) as a run's that stopped at 0.3 s."""
    rng = np.random.default_rng(7)
    log = McapLog(path, {"seed": 3, "template": [[0.6, -0.05, 0.0], [0.5, -0.05, 0.0], [0.5, 0.05, 0.0]]})
    frames = [("world", "link1"), ("world", "tool")]
    for i in range(n):
        t = 1_000_000 * (i + 1)
        for topic in ("/tcp/pose", "/tcp/desired"):
            q = rng.normal(size=4)
            log.pose(topic, t, rng.normal(0.5, 0.1, 3), q / np.linalg.norm(q))
        log.wrench("/ft/wrench", t, rng.normal(0, 5, 6))
        log.wrench("/human/wrench", t, rng.normal(0, 5, 6))
        log.joints(t, '["j1","j2","j3"]', *rng.normal(size=(4, 3)))
        log.controller(t, "vtd", np.ones(6), np.ones(6), np.zeros(6), True)
        if i % 20 == 0:
            log.tf(t, [(p, c, rng.normal(size=3), rng.normal(size=4)) for p, c in frames])
    log.interval(n // 8 * 1_000_000, n * 7 // 8 * 1_000_000)
    return log.close(True) if complete else log.close(False, "safety stop", 0.3)


def _log_messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    """Every message of the log by topic, read by the mcap library and json.loads."""
    out: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as fh:
        for _s, ch, m in make_reader(fh).iter_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)))
    return out


def _bag_messages(path: Path) -> tuple[dict[str, list[tuple[int, object]]], dict[str, str]]:
    """Every message of the bag by topic (bag time, deserialized) and each topic's type."""
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(path) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        assert {c.ext.serialization_format for c in r.connections} == {"cdr"}
        for c, t, data in r.messages():
            out.setdefault(c.topic, []).append((t, STORE.deserialize_cdr(data, c.msgtype)))
    return out, types


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _xyz(v) -> list[float]:
    return [v["x"], v["y"], v["z"]]


def _xyzw(v) -> list[float]:
    return [v["x"], v["y"], v["z"], v["w"]]


def test_export_round_trips_through_rosbags(cli, tmp_path):
    log = _log(tmp_path / "demo.mcap")
    code, out, err = cli("export", str(log), "--ros2", str(tmp_path / "bag"))
    assert code == 0, err
    want = _log_messages(log)
    got, types = _bag_messages(tmp_path / "bag")
    assert types == {
        "/tcp/pose": "geometry_msgs/msg/PoseStamped",
        "/tcp/desired": "geometry_msgs/msg/PoseStamped",
        "/ft/wrench": "geometry_msgs/msg/WrenchStamped",
        "/human/wrench": "geometry_msgs/msg/WrenchStamped",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/tf": "tf2_msgs/msg/TFMessage",
    }
    assert {t: len(m) for t, m in got.items()} == {t: len(want[t]) for t in types}
    close = {"rtol": 0, "atol": 1e-12}
    for topic in types:
        for (t_log, d), (t_bag, m) in zip(want[topic], got[topic], strict=True):
            assert t_bag == t_log
            if topic == "/tf":
                assert len(m.transforms) == len(d["transforms"])
                for tr, e in zip(m.transforms, d["transforms"], strict=True):
                    assert _ns(tr.header.stamp) == t_log
                    assert (tr.header.frame_id, tr.child_frame_id) == (
                        e["parent_frame_id"],
                        e["child_frame_id"],
                    )
                    tt = tr.transform
                    np.testing.assert_allclose(
                        [tt.translation.x, tt.translation.y, tt.translation.z],
                        _xyz(e["translation"]),
                        **close,
                    )
                    r = tt.rotation
                    np.testing.assert_allclose([r.x, r.y, r.z, r.w], _xyzw(e["rotation"]), **close)
                continue
            assert _ns(m.header.stamp) == t_log
            if topic == "/joint_states":  # foxglove.JointStates: one object per joint
                assert list(m.name) == [j["name"] for j in d["joints"]]
                for k in ("position", "velocity", "effort"):
                    np.testing.assert_allclose(getattr(m, k), [j[k] for j in d["joints"]], **close)
            elif "pose" in topic or "desired" in topic:
                assert m.header.frame_id == d["frame_id"]
                p, q = m.pose.position, m.pose.orientation
                np.testing.assert_allclose([p.x, p.y, p.z], _xyz(d["pose"]["position"]), **close)
                np.testing.assert_allclose([q.x, q.y, q.z, q.w], _xyzw(d["pose"]["orientation"]), **close)
            else:
                assert m.header.frame_id == d["frame_id"]
                f, tq = m.wrench.force, m.wrench.torque
                np.testing.assert_allclose(
                    [f.x, f.y, f.z, tq.x, tq.y, tq.z], _xyz(d["force"]) + _xyz(d["torque"]), **close
                )
    # the message counts it prints are the bag's
    assert f"/tcp/pose {len(want['/tcp/pose'])}" in " ".join(out.split())


def _with_old_joint_states(log: Path, out: Path) -> Path:
    """``log`` rewritten by the mcap library as logs before foxglove.JointStates were: its
    /joint_states in the schema ``iakt.JointState`` (arrays name, position, velocity, effort), the
    other channels, messages and metadata as they are."""
    from mcap.writer import Writer as McapWriter

    from iakt_cli.contract import OLD_JOINT_STATE, message_schema

    arr = {"type": "array", "items": {"type": "number"}}
    names = {"type": "array", "items": {"type": "string"}}
    old = message_schema(name=names, position=arr, velocity=arr, effort=arr)
    keys = ("position", "velocity", "effort")
    with open(log, "rb") as fh, open(out, "wb") as fo:
        r = make_reader(fh)
        w = McapWriter(fo)
        w.start()
        ids: dict[int, int] = {}
        for sch, ch, m in r.iter_messages(log_time_order=False):
            data = m.data
            if ch.topic == "/joint_states":
                d = json.loads(data)
                js = d.pop("joints")
                d.update(name=[j["name"] for j in js], **{k: [j[k] for j in js] for k in keys})
                data = json.dumps(d, separators=(",", ":")).encode()
            if ch.id not in ids:
                joints = ch.topic == "/joint_states"
                name, sdata = (OLD_JOINT_STATE, json.dumps(old).encode()) if joints else (sch.name, sch.data)
                sid = w.register_schema(name, "jsonschema", sdata)
                ids[ch.id] = w.register_channel(ch.topic, "json", sid)
            w.add_message(ids[ch.id], m.log_time, data, m.publish_time, m.sequence)
        for rec in r.iter_metadata():
            w.add_metadata(rec.name, dict(rec.metadata))
        w.finish()
    return out


def test_a_log_with_the_old_joint_states_exports_as_the_new_one(cli, tmp_path):
    log = _log(tmp_path / "demo.mcap")
    old = _with_old_joint_states(log, tmp_path / "old.mcap")
    with open(old, "rb") as fh:
        summary = make_reader(fh).get_summary()
    joints = [c for c in summary.channels.values() if c.topic == "/joint_states"]
    assert [summary.schemas[c.schema_id].name for c in joints] == ["iakt.JointState"]
    bags = {}
    for name, src in (("new", log), ("old", old)):
        code, _out, err = cli("export", str(src), "--ros2", str(tmp_path / name))
        assert code == 0, err
        bags[name] = _bag_messages(tmp_path / name)[0]["/joint_states"]
    assert len(bags["old"]) == len(bags["new"]) == 400
    for (t_old, a), (t_new, b) in zip(bags["old"], bags["new"], strict=True):
        assert t_old == t_new and list(a.name) == list(b.name) == ["j1", "j2", "j3"]
        for k in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert read_demo(old).metadata["status.complete"] == "true"  # and it reads as a demonstration


def test_an_exported_log_reads_and_learns_as_the_log_does(cli, tmp_path):
    log = _log(tmp_path / "demo.mcap")
    models = {}
    for rec in (log, tmp_path / "bag", tmp_path / "bag.mcap"):
        if rec != log:
            code, _out, err = cli("export", str(log), "--ros2", str(rec))
            assert code == 0, err
        out = tmp_path / f"{rec.name}.json"
        code, _out, err = cli("learn", str(rec), "--out", str(out), "--n-weights", "30", "--no-align")
        assert code == 0, err
        models[rec.name] = json.loads(out.read_text())
        d = read_demo(rec)  # the task interval and the template travel in the bag's custom data
        assert d.metadata["interval"] == pytest.approx(
            (0.049, 0.349), abs=1e-12
        )  # from the first pose at 1 ms
        assert d.metadata["template"] == [[0.6, -0.05, 0.0], [0.5, -0.05, 0.0], [0.5, 0.05, 0.0]]
    ref = models["demo.mcap"]
    assert ref["tau"] == pytest.approx(0.3, abs=1e-12)  # learned on the interval alone
    for name in ("bag", "bag.mcap"):
        assert models[name]["dims"] == ref["dims"] and models[name]["tau"] == ref["tau"]
        np.testing.assert_array_equal(models[name]["weights"], ref["weights"])


def test_export_to_one_mcap_file_is_a_ros2_profile_file_and_deterministic(cli, tmp_path):
    log = _log(tmp_path / "demo.mcap", 60)
    a, b = tmp_path / "a" / "bag.mcap", tmp_path / "b" / "bag.mcap"
    for f in (a, b):
        code, _out, err = cli("export", str(log), "--ros2", str(f))
        assert code == 0, err
    assert a.read_bytes() == b.read_bytes()  # same log -> same bytes
    with open(a, "rb") as fh:
        assert make_reader(fh).get_header().profile == "ros2"
    assert sorted(p.name for p in a.parent.iterdir()) == ["bag.mcap"]  # no temporary left
    got, _types = _bag_messages(a)
    assert len(got["/tcp/pose"]) == 60
    # an existing export is kept unless --overwrite
    code, _out, err = cli("export", str(log), "--ros2", str(a))
    assert code == 2 and "--overwrite" in one_line(err)
    assert a.read_bytes() == b.read_bytes()


def test_export_refuses_what_is_no_iakt_log(cli, tmp_path):
    rec = tmp_path / "d.csv"
    write_csv(rec, Demo("d", np.arange(3) * 0.01, ["x", "y", "z"], np.zeros((3, 3))))
    code, _out, err = cli("export", str(rec), "--ros2", str(tmp_path / "bag"))
    assert code == 2 and "takes an iakt MCAP log" in one_line(err)
    assert not (tmp_path / "bag").exists()  # the claimed directory is removed again


# --- reading bags ------------------------------------------------------------------------------


def _arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t [s], positions, unit quaternions (w, x, y, z), wrenches: a smooth stroke with a push."""
    t = np.arange(N) * 1e-3
    s = t / t[-1]
    P = np.column_stack(
        [0.5 + 0.1 * (10 * s**3 - 15 * s**4 + 6 * s**5), 0.02 * np.sin(3 * s), 0.2 - 0.01 * s]
    )
    a = 0.2 * s
    Q = np.column_stack([np.cos(a), np.zeros(N), np.sin(a), np.zeros(N)])
    W = np.column_stack([np.sin(5 * s), np.cos(4 * s), -10 - 3 * s, 0.1 * s, -0.2 * s, 0.05 * np.ones(N)])
    return t, P, Q, W


def _header(t_ns: int, frame: str = "base"):
    stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def _pose_msg(t_ns, p, q):
    Pt, Qt = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    pose = T["geometry_msgs/msg/Pose"](
        position=Pt(x=p[0], y=p[1], z=p[2]), orientation=Qt(x=q[1], y=q[2], z=q[3], w=q[0])
    )
    return T["geometry_msgs/msg/PoseStamped"](header=_header(t_ns), pose=pose)


def _wrench_msg(t_ns, w):
    V = T["geometry_msgs/msg/Vector3"]
    wr = T["geometry_msgs/msg/Wrench"](force=V(x=w[0], y=w[1], z=w[2]), torque=V(x=w[3], y=w[4], z=w[5]))
    return T["geometry_msgs/msg/WrenchStamped"](header=_header(t_ns, "ft_sensor"), wrench=wr)


def _joints_msg(t_ns):
    z = np.zeros(7)
    return T["sensor_msgs/msg/JointState"](
        header=_header(t_ns), name=[f"a{i}" for i in range(7)], position=z, velocity=z, effort=z
    )


def _tf_msg(t_ns):
    V, Qt = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    tr = T["geometry_msgs/msg/Transform"](
        translation=V(x=0.0, y=0.0, z=1.0), rotation=Qt(x=0.0, y=0.0, z=0.0, w=1.0)
    )
    ts = T["geometry_msgs/msg/TransformStamped"](header=_header(t_ns), child_frame_id="tool0", transform=tr)
    return T["tf2_msgs/msg/TFMessage"](transforms=[ts])


T0_NS = 1_700_000_000_000_000_000  # a wall-clock epoch, as a lab's recording has


def received_ns(i: int) -> int:
    """How long after its stamp the bag records message ``i`` (a varying transport delay)."""
    return 3_000_000 + 100_000 * (i % 3)


def write_bag(
    path: Path,
    storage: StoragePlugin = StoragePlugin.MCAP,
    topics: tuple[str, ...] = ("/ee_pose", "/ft_sensor/wrench", "/joint_states", "/tf"),
    stamped: bool = True,
) -> Path:
    """A bag of :func:`_arrays` as a lab's driver records it: the pose and wrench under common
    names (not iakt's), joint states and /tf beside; stamps T0_NS + t (0 when not ``stamped``),
    bag times :func:`received_ns` later."""
    t, P, Q, W = _arrays()
    kinds = {"pose": "geometry_msgs/msg/PoseStamped", "wrench": "geometry_msgs/msg/WrenchStamped",
             "joint": "sensor_msgs/msg/JointState", "tf": "tf2_msgs/msg/TFMessage"}  # fmt: skip
    with Writer(path, version=8, storage_plugin=storage) as w:
        conns = {}
        for topic in topics:
            kind = next(k for k in kinds if k in topic)
            conns[topic] = (kind, w.add_connection(topic, kinds[kind], typestore=STORE))
        for i in range(N):
            t_ns = T0_NS + round(t[i] * 1e9)
            s_ns = t_ns if stamped else 0
            msgs = {
                "pose": _pose_msg(s_ns, P[i], Q[i]),
                "wrench": _wrench_msg(s_ns, W[i]),
                "joint": _joints_msg(s_ns),
                "tf": _tf_msg(s_ns),
            }
            for kind, conn in conns.values():
                w.write(conn, t_ns + received_ns(i), STORE.serialize_cdr(msgs[kind], conn.msgtype))
    return path


def write_equivalent_csv(path: Path) -> Path:
    t, P, Q, W = _arrays()
    cols = ["x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz", "tx", "ty", "tz"]
    write_csv(path, Demo("csv", t, cols, np.hstack([P, Q, W])))
    return path


def test_a_bag_reads_as_the_csv_of_the_same_arrays(tmp_path):
    bag = read_demo(write_bag(tmp_path / "bag"))
    csv = read_demo(write_equivalent_csv(tmp_path / "d.csv"))
    assert bag.columns == csv.columns
    np.testing.assert_allclose(bag.t, csv.t, rtol=0, atol=1e-12)  # header stamps, from 0 [s]
    np.testing.assert_array_equal(bag.values, csv.values)
    assert bag.metadata["ros2"] == {
        "pose_topic": "/ee_pose",
        "wrench_topic": "/ft_sensor/wrench",
        "time": "header",
    }


def test_db3_bag_reads_as_the_mcap_bag_does(tmp_path):
    mcap_dir = write_bag(tmp_path / "mcap_bag", StoragePlugin.MCAP)
    db3_dir = write_bag(tmp_path / "db3_bag", StoragePlugin.SQLITE3)
    assert (db3_dir / "db3_bag.db3").is_file() and (mcap_dir / "mcap_bag.mcap").is_file()
    ref = read_demo(mcap_dir)
    # the directories, and the storage files alone
    for p in (db3_dir, db3_dir / "db3_bag.db3", mcap_dir / "mcap_bag.mcap"):
        d = read_demo(p)
        assert d.columns == ref.columns and d.source == "ros2"
        np.testing.assert_array_equal(d.t, ref.t)
        np.testing.assert_array_equal(d.values, ref.values)


def test_learn_on_a_bag_gives_the_model_learned_on_the_csv(cli, tmp_path):
    models = {}
    for name, rec in (
        ("bag", write_bag(tmp_path / "bag")),
        ("csv", write_equivalent_csv(tmp_path / "d.csv")),
    ):
        out = tmp_path / f"{name}.json"
        code, _out, err = cli("learn", str(rec), "--out", str(out), "--n-weights", "40", "--last", "all")
        assert code == 0, err
        models[name] = json.loads(out.read_text())
    a, b = models["bag"], models["csv"]
    assert a["dims"] == b["dims"] == ["x", "y", "z", "qw", "qx", "qy", "qz", "fz"]
    W_a, W_b = np.array(a["weights"]), np.array(b["weights"])
    assert W_a.shape == (40, 8)
    np.testing.assert_allclose(W_a, W_b, rtol=1e-9, atol=1e-9 * np.abs(W_b).max())
    for k in ("y0", "goal", "tau"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12)
    assert len(a["sources"][0]["sha256"]) == 64  # a directory's files hashed


def test_a_bag_without_the_pose_topic_is_one_line_naming_the_topics_found(cli, tmp_path):
    bag = write_bag(tmp_path / "bag", topics=("/joint_states", "/tf"))
    code, _out, err = cli("learn", str(bag), "--out", str(tmp_path / "m.json"))
    line = one_line(err)
    assert code == 2
    assert "geometry_msgs/msg/PoseStamped" in line and "--pose-topic" in line
    assert "/joint_states (sensor_msgs/msg/JointState)" in line and "/tf (tf2_msgs/msg/TFMessage)" in line
    assert not (tmp_path / "m.json").exists()


def test_topic_options_choose_and_name_what_is_wrong(cli, tmp_path):
    # two pose topics, neither a default name: the bag's only PoseStamped rule does not apply
    bag = write_bag(tmp_path / "bag", topics=("/arm/pose", "/arm2/pose", "/ft_sensor/wrench"))
    out = str(tmp_path / "m.json")
    code, _o, err = cli("learn", str(bag), "--out", out)
    assert code == 2 and "choose one with --pose-topic" in one_line(err) and "/arm2/pose" in err
    code, _o, err = cli("learn", str(bag), "--out", out, "--pose-topic", "/nope")
    assert code == 2 and "--pose-topic /nope is not in the bag" in one_line(err)
    code, _o, err = cli("learn", str(bag), "--out", out, "--pose-topic", "/ft_sensor/wrench")
    assert code == 2 and "is geometry_msgs/msg/WrenchStamped, not geometry_msgs/msg/PoseStamped" in one_line(
        err
    )
    code, _o, err = cli(
        "learn",
        str(bag),
        "--out",
        out,
        "--pose-topic",
        "/arm2/pose",
        "--wrench-topic",
        "none",
        "--n-weights",
        "40",
    )
    assert code == 0, err
    assert json.loads(Path(out).read_text())["dims"] == ["x", "y", "z", "qw", "qx", "qy", "qz"]  # no fz


def test_unset_header_stamps_fall_back_to_the_bag_times(tmp_path):
    d = read_demo(write_bag(tmp_path / "bag", stamped=False))
    t, P, _Q, _W = _arrays()
    assert d.metadata["ros2"]["time"] == "receive"
    t_rx = t + np.array([received_ns(i) - received_ns(0) for i in range(N)]) * 1e-9
    np.testing.assert_allclose(d.t, t_rx, rtol=0, atol=1e-12)  # the receive times, from 0
    np.testing.assert_array_equal(d.positions, P)


def test_evaluate_and_align_read_bags_with_the_topic_options(cli, tmp_path):
    a = write_bag(tmp_path / "a", topics=("/arm/pose", "/wrench"))
    b = write_bag(tmp_path / "b", topics=("/arm/pose", "/wrench"))
    csv = write_equivalent_csv(tmp_path / "ref.csv")
    # two worker processes: the option reaches them
    code, out, err = cli("evaluate", str(a), str(b), "--reference", str(csv), "--workers", "2", "--json",
                         "--pose-topic", "/arm/pose")  # fmt: skip
    assert code == 0, err
    rows = json.loads(out)["logs"]
    assert [r["path"] for r in rows] == [str(a), str(b)]
    for r in rows:  # the same arrays as the reference
        assert r["rmse"]["unaligned"]["position_m"] < 1e-12
    code, _out, err = cli("align", str(a), str(b), "--out", str(tmp_path / "al"), "--pose-topic", "/arm/pose")
    assert code == 0, err
    aligned = read_demo(tmp_path / "al" / "a.csv")
    np.testing.assert_allclose(aligned.positions, read_demo(csv).positions, rtol=0, atol=1e-12)


def test_without_rosbags_a_bag_is_one_line_naming_the_extra(cli, tmp_path, monkeypatch):
    bag = write_bag(tmp_path / "bag")
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags raises ImportError
    code, _out, err = cli("learn", str(bag), "--out", str(tmp_path / "m.json"))
    assert code == 2 and "pip install 'iakt_cli[ros2]'" in one_line(err)


def test_planing_refuses_a_bag_it_cannot_keep_beside_its_results(cli, tmp_path):
    bag = write_bag(tmp_path / "bag", StoragePlugin.SQLITE3)
    for demo in (bag, bag / "bag.db3"):
        out = tmp_path / "out"
        code, _out, err = cli("planing", "--demo", str(demo), "--out", str(out))
        assert code == 2 and "a ROS 2 bag's .mcap file" in one_line(err)
        assert not out.exists()


@pytest.mark.parametrize("kind", ["failed", "truncated"])
def test_a_bag_of_an_unfinished_log_says_so_and_strict_refuses_it(cli, tmp_path, kind):
    """A log its run marked incomplete, and a truncated log (cut inside its data), export to a
    bag whose custom data says it is incomplete: read, a note; with --strict, refused (exit 2),
    as the log itself is."""
    log = _log(tmp_path / "demo.mcap", complete=kind != "failed")
    if kind == "truncated":
        raw = log.read_bytes()
        log = tmp_path / "cut.mcap"
        log.write_bytes(raw[: len(raw) * 2 // 3])
    bag = tmp_path / "bag"
    code, _out, err = cli("export", str(log), "--ros2", str(bag))
    assert code == 0, err
    notes: list[str] = []
    read_demo(bag, on_note=notes.append)
    assert len(notes) == 1 and "incomplete" in notes[0], notes
    code, _out, err = cli(
        "learn", str(bag), "--out", str(tmp_path / "m.json"), "--strict", "--n-weights", "20"
    )
    assert code == 2 and "refused in strict mode" in one_line(err)
    assert not (tmp_path / "m.json").exists()


def test_an_interrupted_export_leaves_no_bag_and_exits_130(cli, tmp_path, monkeypatch):
    """A SIGINT or SIGTERM during the export (the signals' flag, checked after every message
    written) stops it: exit 130, no bag at the output, no temporary beside it."""
    from iakt_cli import ros2, signals
    from iakt_cli.errors import Interrupted

    log = _log(tmp_path / "demo.mcap")
    calls = [0]

    def check() -> None:
        calls[0] += 1
        if calls[0] == 50:
            raise Interrupted("SIGTERM")

    monkeypatch.setattr(ros2.signals, "check", check)
    assert ros2.signals is signals
    out = tmp_path / "out"
    out.mkdir()
    code, _out, err = cli("export", str(log), "--ros2", str(out / "bag"))
    assert code == 130 and calls[0] == 50, err
    assert sorted(p.name for p in out.iterdir()) == [], sorted(out.iterdir())
