"""Reproductions from a hostile user's pass over every command (after issue 12): each bad input
is one line and exit 2, nothing is written over what is read, nothing silently wrong."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest
from test_cli import one_line_error, write_demo_csv

from iakt_cli.mcap_writer import FastMcapWriter
from iakt_cli.recordings import read_demo

SQ = "0.6,-0.05,0;0.5,-0.05,0;0.5,0.05,0;0.6,0.05,0"


def _pose_log(path, n, drop_x_at=None, chunk=None):
    """A JSON /tcp/pose log of ``n`` messages (one chunk per ``chunk`` messages)."""
    with open(path, "wb") as fh:
        w = FastMcapWriter(fh, chunk_size=chunk * 120 if chunk else 256 * 1024)
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        cid = w.register_channel("/tcp/pose", "json", sid)
        for i in range(n):
            pos = {"x": 0.5 + 1e-4 * i, "y": 0.0, "z": 0.002}
            if i == drop_x_at:
                del pos["x"]
            t = 1_000_000 * (i + 1)
            w.add_message(cid, t, json.dumps({"pose": {"position": pos}}).encode(), t)
        w.finish()
    return path


def test_a_pose_without_x_is_named_not_read_as_zero(tmp_path):
    p = _pose_log(tmp_path / "miss.mcap", 50, drop_x_at=20)
    with pytest.raises(Exception, match=r"/tcp/pose message at log time 21000000 ns is malformed \(KeyError"):
        read_demo(p)


def test_a_damaged_chunk_of_a_complete_log_is_said_not_hidden(tmp_path, cli):
    p = _pose_log(tmp_path / "d.mcap", 400, chunk=40)
    raw = bytearray(p.read_bytes())
    mid = len(raw) // 3
    raw[mid : mid + 2000] = bytes(2000)  # zero a stretch inside the data section
    p.write_bytes(bytes(raw))
    notes: list[str] = []
    d = read_demo(p, on_note=notes.append)
    assert len(d.t) < 400 and len(notes) == 1 and "could be read" in notes[0], notes
    code, _o, err = cli("evaluate", str(p), "--template", SQ, "--strict")
    assert code == 2 and "corrupt MCAP" in err


def test_a_path_timed_in_microseconds_is_refused_before_any_log(cli, tmp_path):
    t = np.linspace(0.0, 7.6e-6, 200)
    s = np.linspace(0, 1, 200)
    df = pd.DataFrame(
        {"t": t, "x": 0.55 + 0.05 * np.cos(2 * np.pi * s), "y": 0.05 * np.sin(2 * np.pi * s), "z": 0.0022}
    )
    f = tmp_path / "tiny.csv"
    df.to_csv(f, index=False)
    one_line_error(*cli("teach", "--path", str(f), "--out", str(tmp_path / "o"))[::2], "a hand draws at most")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "spec, expect", [("", "is empty"), ("DIR", "is a directory"), ("BIN", "not a readable")]
)
def test_bad_template_files_are_usage_errors(cli, tmp_path, spec, expect):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    if spec == "DIR":
        spec = str(tmp_path)
    elif spec == "BIN":
        (tmp_path / "b.csv").write_bytes(bytes(range(256)))
        spec = str(tmp_path / "b.csv")
    one_line_error(*cli("evaluate", str(a), "--template", spec)[::2], expect)


def test_positions_beyond_any_reach_are_refused_with_one_line(cli, tmp_path):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    df = pd.read_csv(a)
    df[["x", "y", "z"]] *= 1e200
    huge = tmp_path / "huge.csv"
    df.to_csv(huge, index=False)
    one_line_error(
        *cli("learn", str(huge), "--n-weights", "20", "--out", str(tmp_path / "m.json"))[::2],
        "beyond any arm",
    )
    code, _o, err = cli("evaluate", str(a), "--reference", str(huge), "--csv", str(tmp_path / "e.csv"))
    one_line_error(code, err, "beyond any arm")
    assert not (tmp_path / "e.csv").exists() and not (tmp_path / "m.json").exists()


@pytest.mark.parametrize(
    "edit, expect",
    [
        (lambda o: o.update(dims=["a", "b", "c"]), "valid choices"),
        (lambda o: o.update(tau="8"), "tau must be a number"),
        (lambda o: o.update(weights=(np.asarray(o["weights"]) * 1e300).tolist()), "rollout reaches"),
    ],
)
def test_models_learn_would_not_write_are_refused_on_reading(cli, tmp_path, edit, expect):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    m = tmp_path / "m.json"
    assert cli("learn", str(a), "--n-weights", "20", "--dims", "x,y,z", "--out", str(m))[0] == 0
    obj = json.loads(m.read_text())
    edit(obj)
    m.write_text(json.dumps(obj))
    out = tmp_path / "ol.csv"
    one_line_error(*cli("replay", str(m), "--open-loop", "--out", str(out))[::2], expect)
    assert not out.exists()


def test_replay_options_without_effect_in_open_loop_are_refused(cli, tmp_path):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    m = tmp_path / "m.json"
    assert cli("learn", str(a), "--n-weights", "20", "--out", str(m))[0] == 0
    args = ("replay", str(m), "--open-loop", "--stiffness", "-5", "--out", str(tmp_path / "ol.csv"))
    one_line_error(*cli(*args)[::2], "only for a simulated replay")


def test_no_command_and_an_uncreatable_out_and_too_many_demos(cli, tmp_path):
    one_line_error(*cli()[::2], "no command given; valid: teach")
    (tmp_path / "f").write_text("x")
    one_line_error(
        *cli("teach", "--demos", "99999999999", "--out", str(tmp_path / "o"))[::2], "teach.demos must be in"
    )


def test_a_group_named_twice_and_a_directory_as_log_are_named(cli, tmp_path):
    for k in range(2):
        write_demo_csv(tmp_path / f"a{k}.csv", 300, 1.0, k)
    g = f"A={tmp_path}/a*.csv"
    one_line_error(*cli("evaluate", "--template", SQ, "--group", g, "--group", g)[::2], "given twice")
    one_line_error(*cli("evaluate", str(tmp_path), "--template", SQ)[::2], "is a directory")


# --- second hostile pass (typed configs, compiled per-tick kernels) ---------------------------
def _path_csv(path, rows):
    path.write_text("t,x,y,z\n" + "".join(f"{t!r},{x},{y},0.0022\n" for t, x, y in rows))
    return path


@pytest.mark.parametrize("t_end", [1e-300, 0.0005])
def test_a_path_shorter_than_one_control_tick_is_refused_before_any_log(cli, tmp_path, t_end):
    # a recorded path lasting less than one control period simulated no task interval: the log's
    # interval came out with its end before its start (ValueError, exit 1, a .mcap.part left)
    p = _path_csv(tmp_path / "p.csv", [(0.0, 0.6, -0.05), (t_end, 0.6, -0.05)])
    out = tmp_path / "o"
    one_line_error(*cli("teach", "--mode", "gravity", "--path", str(p), "--out", str(out))[::2], "lasts")
    assert not out.exists()


@pytest.mark.parametrize("rate", ["10", "100", "125"])
def test_teach_refuses_a_control_rate_its_orientation_lock_is_unstable_at(cli, tmp_path, rate):
    # gravity mode's 300 Nm/rad orientation lock sampled below ~180 Hz: d_c omega T >= 1, and the
    # run blew up (a safety stop at j6/j7 or NaN, exit 1) after writing; replay refused the same
    out = tmp_path / "o"
    args = ("teach", "--mode", "gravity", "--rate", rate, "--out", str(out))
    one_line_error(*cli(*args)[::2], "d_c omega T")
    assert not out.exists()


def test_a_planing_session_of_a_billion_strokes_is_refused_before_any_work(cli, tmp_path):
    # the plan of 10^9 strokes was built in Python lists before the first tick: 24 GB, and a
    # SIGTERM waited for a tick that never came
    out = tmp_path / "p"
    one_line_error(*cli("planing", "--strokes", "1000000000", "--out", str(out))[::2], "[1, 100]")
    assert not out.exists()


@pytest.mark.parametrize(
    "spec_a, spec_b, expect",
    [
        ("test=A", "B=B", "the group test's own key"),  # the group vanished under the test's result
        ("=A", "B=B", "has no name"),  # printed as "group : ..."
        ("A=A", "B=A", "a log belongs to one group"),  # a group compared with itself, p = 1
    ],
)
def test_group_names_and_members_a_comparison_cannot_hold_are_refused(cli, tmp_path, spec_a, spec_b, expect):
    for g in "AB":
        for k in range(2):
            write_demo_csv(tmp_path / f"{g}{k}.csv", 300, 1.0 + 0.1 * k, k)

    def spec(s):
        name, g = s.split("=")
        return f"{name}={tmp_path}/{g}*.csv"

    csv = tmp_path / "e.csv"
    args = ("evaluate", "--template", SQ, "--group", spec(spec_a), "--group", spec(spec_b), "--csv", str(csv))
    one_line_error(*cli(*args)[::2], expect)
    assert not csv.exists()


def test_a_model_with_part_of_a_quaternion_is_refused_not_an_internal_error(cli, tmp_path):
    # learn --dims auto on a recording with only qw, qx wrote a model replay crashed on
    # (ValueError: 'qy' is not in list, exit 1); a hand-edited model did the same
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    pd.read_csv(a).drop(columns=["qy", "qz"]).to_csv(tmp_path / "q.csv", index=False)
    m = tmp_path / "q.json"
    q = tmp_path / "q.csv"
    one_line_error(*cli("learn", str(q), "--n-weights", "20", "--out", str(m))[::2], "but not qy, qz")
    assert not m.exists()
    assert cli("learn", str(a), "--n-weights", "20", "--out", str(m))[0] == 0
    obj = json.loads(m.read_text())
    keep = [i for i, d in enumerate(obj["dims"]) if d not in ("qy", "qz")]
    for k in ("y0", "goal", "amplitude", "yd0"):
        obj[k] = [obj[k][i] for i in keep]
    obj["weights"] = [[r[i] for i in keep] for r in obj["weights"]]
    obj["dims"] = [obj["dims"][i] for i in keep]
    m.write_text(json.dumps(obj))
    out = tmp_path / "r.mcap"
    one_line_error(*cli("replay", str(m), "--out", str(out))[::2], "whole quaternion")
    assert not out.exists()


def test_a_nan_torque_command_stops_the_run_as_unstable_at_its_tick(tmp_path, monkeypatch):
    # MuJoCo replaces a NaN control by zero (mjWARN_BADCTRL) and goes on: a tiny-tau model's NaN
    # torque let the arm drop unpowered for 0.2 s until the safety monitor caught the fall
    from iakt_cli.errors import SimulationFault
    from iakt_cli.procedures.workcell import make_workcell
    from iakt_cli.sim import Hook, Simulation
    from iakt_cli.tasks.square import SquareTask

    monkeypatch.chdir(tmp_path)  # where MuJoCo's own warning handler would write MUJOCO_LOG.TXT
    cell = make_workcell(SquareTask(), 0.0, "tool")

    class NanAt(Hook):
        def before_step(self, sim: Simulation) -> None:
            sim.data.ctrl[:] = 0.0
            if sim.tick == 3:
                sim.data.ctrl[1] = float("nan")

    sim = Simulation(cell.scene.model, 1e-3, [NanAt()], safety=False)
    sim.reset(cell.q_start)
    with pytest.raises(SimulationFault, match=r"unstable .* at t = 0\.004 s"):
        with pytest.warns(RuntimeWarning, match="MuJoCo: Nan, Inf or huge value in CTRL"):
            sim.run(0.05)
    # MuJoCo's own warning handler would have left MUJOCO_LOG.TXT in the working directory
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_primitive_shorter_than_one_physics_step_is_refused(cli, tmp_path):
    # learned from a recording lasting 1e-300 s: tau = 1e-300, and replay's NaN torque put
    # MuJoCo's warning on stderr (and MUJOCO_LOG.TXT in the working directory)
    p = _path_csv(tmp_path / "p.csv", [(0.0, 0.6, -0.05), (1e-300, 0.6, -0.05)])
    m = tmp_path / "m.json"
    one_line_error(*cli("learn", str(p), "--n-weights", "2", "--out", str(m))[::2], "shorter than the 1 ms")
    assert not m.exists()


@pytest.mark.parametrize("tf_rate", ["1e-310", "5e-324"])
def test_a_vanishing_tf_rate_logs_no_tf_instead_of_an_internal_error(cli, tmp_path, tf_rate):
    from mcap.reader import make_reader

    p = _path_csv(tmp_path / "p.csv", [(0.0, 0.6, -0.05), (0.3, 0.59, -0.05)])
    (tmp_path / "c.toml").write_text(f"[sim]\ntf_rate = {tf_rate}\nsettle_time = 0.1\n")
    out, c = tmp_path / "o", tmp_path / "c.toml"
    code, _o, err = cli("teach", "--mode", "gravity", "--path", str(p), "--config", str(c), "--out", str(out))
    assert code == 0, err
    with open(out / "demo_01.mcap", "rb") as fh:
        msgs = [(ch.topic, m.log_time) for _s, ch, m in make_reader(fh).iter_messages()]
    assert "/tcp/pose" in {topic for topic, _t in msgs}
    # no /tf after the start posture's (log time 0 of the run: 2000-01-01T00:00:00Z)
    assert [t for topic, t in msgs if topic == "/tf"] == [946_684_800 * 10**9]


def test_a_participant_for_the_expert_is_refused_not_recorded(cli, tmp_path):
    # the expert ran unchanged while the logs recorded participant 3: evaluate paired them by
    # (seed, participant) with novice 3's logs
    out = tmp_path / "o"
    one_line_error(*cli("teach", "--participant", "3", "--out", str(out))[::2], "--demonstrator novice")
    assert not out.exists()


def test_a_recorded_planing_demonstration_of_no_duration_is_refused_before_any_file(cli, tmp_path):
    # it was copied into DIR and its summary written before learning refused the model's tau
    d = tmp_path / "d.csv"
    d.write_text("t,x,y,z,fx,fy,fz\n0,0.6,0,0.1,0,0,0\n1e-300,0.6,0,0.1,1,0,-5\n")
    out = tmp_path / "p"
    args = ("planing", "--demo", str(d), "--condition", "fixed", "--n-weights", "2", "--out", str(out))
    one_line_error(*cli(*args)[::2], "less than the 1 ms physics step")
    assert not out.exists()


def test_a_failed_planing_demonstration_is_refused_before_any_file(cli, tmp_path):
    # a demonstration stopped by the safety monitor (its log marked incomplete) was learned and
    # reenacted with exit 0, its copy named demo.mcap and the summary "complete"
    import numpy as np

    from iakt_cli.logs import McapLog

    log = McapLog(tmp_path / "demo.incomplete.mcap", {"seed": 0})
    for i in range(200):
        t = 1_000_000 * (i + 1)
        log.pose("/tcp/pose", t, np.array([0.6 + 1e-4 * i, 0.0, 0.06]), np.array([0.0, 0.0, 1.0, 0.0]))
        log.wrench("/ft/wrench", t, np.array([-20.0, 0.0, 30.0, 0.0, 0.0, 0.0]))
    d = log.close(False, "safety stop at t = 0.2 s", 0.2)
    out = tmp_path / "p"
    args = ("planing", "--demo", str(d), "--condition", "fixed", "--n-weights", "20", "--out", str(out))
    one_line_error(*cli(*args)[::2], "marked incomplete (safety stop")
    assert not out.exists()


def test_an_empty_path_in_a_config_file_is_named(cli, tmp_path):
    # it was read as the directory '.': ".: cannot read as CSV (IsADirectoryError)"
    (tmp_path / "c.toml").write_text('[teach]\npath = ""\n')
    out = tmp_path / "o"
    one_line_error(*cli("teach", "--config", str(tmp_path / "c.toml"), "--out", str(out))[::2], "teach.path")
    assert not out.exists()


def test_a_bug_after_the_simulation_leaves_a_closed_log_and_a_summary_saying_why(cli, tmp_path, monkeypatch):
    # an internal error between the last tick and the log's close left demo_01.mcap.part and no
    # summary.json at all (teach's summary named IaktError and interrupts only; iakt's every error)
    from iakt_cli.logs import McapLog

    def broken(self, start_ns, end_ns):
        raise RuntimeError("a bug")

    monkeypatch.setattr(McapLog, "interval", broken)
    p = _path_csv(tmp_path / "p.csv", [(0.0, 0.6, -0.05), (0.3, 0.59, -0.05)])
    out = tmp_path / "o"
    code, _o, err = cli("teach", "--mode", "gravity", "--path", str(p), "--out", str(out))
    assert code == 1 and "internal error (RuntimeError: a bug)" in err and len(err.strip().splitlines()) == 1
    assert sorted(f.name for f in out.iterdir()) == ["demo_01.incomplete.mcap", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped: RuntimeError: a bug"


def test_iakt_refuses_an_unstable_vtd_rate_before_its_summary_is_written(cli, tmp_path):
    # refused with exit 2 only when demonstration 1's controller was built: DIR/summary.json
    # ("stopped: ConfigError ...") was left for a run that never started
    out = tmp_path / "o"
    args = ("teach", "--mode", "iakt", "--demos", "2", "--rate", "500", "--alpha", "5", "--out", str(out))
    one_line_error(*cli(*args)[::2], "unstable for VTD")
    assert not out.exists()


def test_planing_refuses_more_basis_functions_than_any_model_can_hold_before_simulating(cli, tmp_path):
    # --n-weights 10^12 was refused only after the demonstration had been simulated and written
    # (exit 2 with demo.mcap, plank_demo.npy and summary.json in DIR); beyond sqrt(2e7) = 4472 no
    # demonstration gives a model model_file accepts (a basis per sample, samples x weights <= 2e7)
    out = tmp_path / "p"
    args = ("planing", "--strokes", "1", "--condition", "fixed", "--n-weights", "4473", "--out", str(out))
    one_line_error(*cli(*args)[::2], "[2, 4472]")
    assert not out.exists()


_INTERRUPTED_POOL = """
import sys, time
from pathlib import Path
import iakt_cli.procedures.evaluate as ev
from iakt_cli.errors import UsageError

marks = Path(sys.argv[1])

def stuck(p):  # a worker marks the log it is on; a log never finishes, the log 'bad' is refused
    (marks / p.name).touch()
    if p.name == "bad":  # once the other worker is on its log
        while not any(m.name != "bad" for m in marks.iterdir()):
            time.sleep(0.01)
        raise UsageError("bad log")
    time.sleep(3600)

ev.evaluate_log = stuck  # the forked workers inherit it
try:
    ev._map_logs([Path(n) for n in sys.argv[2].split(",")], {}, 2)
except (UsageError, KeyboardInterrupt) as exc:
    print("raised", type(exc).__name__, flush=True)
"""


@pytest.mark.parametrize(
    "logs, send, raised",
    [
        ("bad,a,b,c", None, "UsageError"),  # a log refused while the other worker is on its log
        ("a,b,c,d", "pid", "KeyboardInterrupt"),  # kill -INT of the process, both workers busy
        ("a,b,c,d", "group", "KeyboardInterrupt"),  # Ctrl-C: SIGINT for the process group
    ],
)
def test_evaluate_workers_stop_when_a_log_fails_or_the_run_is_interrupted(tmp_path, logs, send, raised):
    # a refused log on one worker, or SIGINT while the pool waited for its workers' logs: the
    # process printed its one line and then hung at exit (ProcessPoolExecutor's shutdown
    # interrupted, its workers waiting for work). Its workers' logs never finish, so only the
    # refusal or the interrupt ends it; the signal is sent once both workers are on a log.
    import os
    import signal
    import subprocess
    import sys

    from conftest import HANG_S, ROOT, wait_for

    marks = tmp_path / "marks"
    marks.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", _INTERRUPTED_POOL, str(marks), logs]
    p = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    try:
        if send is not None:  # both workers on a log, the parent waiting
            wait_for(p, "both workers on a log", lambda: len(list(marks.iterdir())) >= 2)
            if send == "pid":
                os.kill(p.pid, signal.SIGINT)
            else:
                os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=HANG_S)
    except BaseException as exc:
        os.killpg(p.pid, signal.SIGKILL)  # the hung process and its workers
        p.communicate()
        if isinstance(exc, subprocess.TimeoutExpired):
            pytest.fail("the interrupted pool did not end")
        raise
    assert p.returncode == 0 and out == f"raised {raised}\n", (out, err)
    assert "Traceback" not in err, err


def _foreign_log(path, topics):
    """An MCAP recorded by another tool: Foxglove PoseInFrame on ``topics[0]`` (x = 0.5 + k / 1e4
    plus the topic's index / 10), a force/torque wrench on the topic named "wrench" if any."""
    with open(path, "wb") as fh:
        w = FastMcapWriter(fh)
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        ids = {t: w.register_channel(t, "json", sid) for t in topics}
        for k in range(200):
            t = 1_000_000 * (k + 1)
            for j, topic in enumerate(topics):
                if "wrench" in topic:
                    msg = {
                        "force": {"x": 0.0, "y": 0.0, "z": 2.0 + k / 100},
                        "torque": {"x": 0, "y": 0, "z": 0},
                    }
                else:
                    msg = {"pose": {"position": {"x": 0.5 + k / 1e4 + j / 10, "y": 0.0, "z": 0.002}}}
                w.add_message(ids[topic], t, json.dumps(msg).encode(), t)
        w.finish()
    return path


def test_the_topic_options_choose_an_mcap_recordings_pose_and_wrench(cli, tmp_path):
    # another tool's MCAP with its own topic names: the options name them as for a ROS 2 bag
    p = _foreign_log(tmp_path / "arm.mcap", ["/tcp/pose", "/arm/pose", "/arm/wrench"])
    d = read_demo(p)  # no options: the contract's /tcp/pose, no wrench
    np.testing.assert_allclose(d.col("x"), 0.5 + np.arange(200) / 1e4, rtol=0, atol=1e-12)
    assert "fz" not in d.columns
    from iakt_cli.mcap_read import BagTopics

    d = read_demo(p, topics=BagTopics("/arm/pose", "/arm/wrench"))
    np.testing.assert_allclose(d.col("x"), 0.6 + np.arange(200) / 1e4, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.col("fz"), 2.0 + np.arange(200) / 100, rtol=0, atol=1e-12)
    topics = ["--pose-topic", "/arm/pose", "--wrench-topic", "/arm/wrench"]
    code, _o, err = cli("learn", str(p), *topics, "--dims", "x,y,z,fz", "--n-weights", "20",
                        "--out", str(tmp_path / "m.json"))  # fmt: skip
    assert code == 0, err
    model = json.loads((tmp_path / "m.json").read_text())
    assert model["dims"] == ["x", "y", "z", "fz"], model["dims"]
    code, _o, err = cli("evaluate", str(p), "--pose-topic", "/arm/pos", "--template", SQ)
    one_line_error(code, err, "--pose-topic /arm/pos: no such topic with messages; topics found: /arm/pose")


def test_the_topic_options_are_refused_for_csv_recordings_alone(cli, tmp_path):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    b = write_demo_csv(tmp_path / "b.csv", 300, 1.1, 1)
    for args in (["--pose-topic", "/arm/pose"], ["--wrench-topic", "none"]):
        code, _o, err = cli("evaluate", str(a), *args, "--template", SQ)
        one_line_error(code, err, f"{' '.join(args)}: the input is a CSV recording, with columns, not topics")
    code, _o, err = cli("align", str(a), str(b), "--pose-topic", "/p", "--out", str(tmp_path / "al"))
    one_line_error(code, err, "--pose-topic /p: the inputs are CSV recordings, with columns")
    assert not (tmp_path / "al").exists()
    # beside an MCAP recording a CSV one (the reference here) is read as it is
    p = _foreign_log(tmp_path / "arm.mcap", ["/arm/pose"])
    code, out, err = cli("evaluate", str(p), "--pose-topic", "/arm/pose", "--reference", str(a), "--json")
    assert code == 0, err


def test_a_zero_quaternion_learned_is_named_by_file_and_time(cli, tmp_path):
    a = write_demo_csv(tmp_path / "a.csv", 600, 1.0, 0)
    df = pd.read_csv(a)
    df.loc[100, ["qw", "qx", "qy", "qz"]] = 0.0
    df.to_csv(a, index=False, float_format="%.17g")
    code, _o, err = cli("learn", str(a), "--out", str(tmp_path / "m.json"))
    one_line_error(code, err, f"{a}: the orientation at t = 0.2 s (sample 101) is a zero quaternion")
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("flag, value", [("contact", 2.0), ("contact", 0.5), ("drawing", -1.0)])
def test_a_0_1_column_with_another_value_is_refused(cli, tmp_path, flag, value):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    df = pd.read_csv(a)
    df[flag] = 1.0
    df.loc[5, flag] = value
    df.to_csv(a, index=False)
    code, _o, err = cli("evaluate", str(a), "--template", SQ)
    one_line_error(code, err, f"{a}: {flag} = {value:g} in row 7; {flag} is 0 or 1")


@pytest.mark.parametrize(
    "args",
    [["export", "LOG", "--ros2", "x.mcap/"], ["export", "LOG", "--ros2=x.mcap/"],
     ["learn", "A", "--out", "m.json/"], ["evaluate", "A", "--template", SQ, "--csv", "r.csv/"]],
)  # fmt: skip
def test_a_file_output_named_as_a_directory_is_refused(cli, tmp_path, args, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    args = [{"LOG": "a.csv", "A": "a.csv"}.get(a, a) for a in args]
    code, _o, err = cli(*args)
    one_line_error(code, err, "a file to write, named as a directory (the trailing '/')")
    assert sorted(os.listdir(tmp_path)) == ["a.csv"]


def test_planing_refuses_strokes_for_a_recorded_demo_and_a_square_demo_before_any_file(cli, tmp_path):
    from iakt_cli.logs import McapLog

    log = McapLog(tmp_path / "demo.mcap", {"seed": 0, "task": "square"})
    for i in range(200):
        t = 1_000_000 * (i + 1)
        log.pose("/tcp/pose", t, np.array([0.6 + 1e-4 * i, 0.0, 0.06]), np.array([0.0, 0.0, 1.0, 0.0]))
        log.wrench("/ft/wrench", t, np.array([-20.0, 0.0, 30.0, 0.0, 0.0, 0.0]))
    d = log.close(True)
    out = tmp_path / "p"
    args = ("planing", "--demo", str(d), "--n-weights", "20", "--out", str(out))
    one_line_error(*cli(*args, "--strokes", "5")[::2], "--strokes 5 is for the simulated demonstration")
    one_line_error(*cli(*args)[::2], "a demonstration of task 'square' (its log's metadata)")
    assert not out.exists()


def test_other_task_without_another_task_is_refused(cli, tmp_path):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    m = tmp_path / "m.json"
    assert cli("learn", str(a), "--n-weights", "50", "--out", str(m))[0] == 0
    code, _o, err = cli("replay", str(m), "--other-task", "--out", str(tmp_path / "r.mcap"))
    one_line_error(code, err, "--other-task: ")
    assert "the option is for --task naming another" in err and sorted(os.listdir(tmp_path)) == [
        "a.csv",
        "m.json",
    ]
