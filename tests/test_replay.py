"""Reenactment of learned DMPs through the impedance controller (paper A and B's hybrid z), the
phase coupling at real speed, and how a replay fails."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from iakt_cli.config import LearnConfig, ReplayConfig
from iakt_cli.contract import utc_ns
from iakt_cli.errors import RunFailed
from iakt_cli.procedures.learn import learn_files
from iakt_cli.procedures.replay import replay
from iakt_cli.recordings import Demo, read_demo, write_csv
from iakt_cli.tasks.square import SquareTask, square_template

# the square's hybrid z switch [N]: on from, off below (replays here are on the square)
FORCE_THRESHOLD, FORCE_RELEASE = SquareTask.force_switch

SURFACE_Z = 0.0002 + 0.002


def square_demo(path: Path, fz: float | None = None, T_side: float = 1.5) -> Path:
    """Minimum-jerk square at 1 kHz from the upper-right corner, as a recorded CSV."""
    C = square_template()
    C = np.vstack([C, C[:1]])
    pts = [C[0]]
    for a, b in zip(C[:-1], C[1:], strict=True):
        s = np.linspace(0, 1, int(T_side * 1000) + 1)[1:]
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        pts.extend(a + (b - a) * m for m in mj)
    P = np.array(pts)
    P[:, 2] = SURFACE_Z
    n = len(P)
    cols = ["x", "y", "z"]
    V = P
    if fz is not None:
        cols.append("fz")
        V = np.column_stack([P, np.full(n, fz)])
    write_csv(path, Demo("syn", np.arange(n) * 0.001, cols, V))
    return path


def dmp_and_tip(log: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    des, tip, phase = [], [], []
    with open(log, "rb") as fh:
        for _s, ch, m in make_reader(fh).iter_messages(topics=["/dmp/state", "/tcp/pose"]):
            d = json.loads(m.data)
            if ch.topic == "/dmp/state":
                des.append(d["desired"][:3])
                phase.append(d["phase"])
            else:
                p = d["pose"]["position"]
                tip.append([p["x"], p["y"], p["z"]])
    return np.array(des), np.array(tip), np.array(phase)


@pytest.fixture(scope="module")
def square_model(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sq")
    demo = square_demo(tmp / "square.csv")
    model = tmp / "model.json"
    learn_files(LearnConfig((demo,), 3, True, 300, 2000.0, 1.1, "amplitude", "x,y,z"), model)
    return tmp, model


def test_replay_at_4000_follows_the_model_within_the_controller_lag(square_model):
    tmp, model = square_model
    info = replay(ReplayConfig(model, stiffness=4000.0), tmp / "replay.mcap").to_dict()
    des, tip, _ = dmp_and_tip(tmp / "replay.mcap")
    err = np.linalg.norm(des[:, :2] - tip[:, :2], axis=1)
    # The controller's lag: the impedance damps the measured velocity, so a tip following a moving
    # target trails it by (D v + m a + f) / k, D = 2 d_c sqrt(k m). Upper values: m = 8 kg
    # (test_robot), f = 0.6 N tip friction + 4 N joint friction at the TCP (PHYSICAL.md).
    k, m, f = 4000.0, 8.0, 4.6
    v = np.linalg.norm(np.gradient(des[:, :2], 0.001, axis=0), axis=1)
    a = np.linalg.norm(np.gradient(np.gradient(des[:, :2], 0.001, axis=0), 0.001, axis=0), axis=1)
    lag = (2 * 0.7 * np.sqrt(k * m) * v + m * a + f) / k
    # the error at t comes from the recent motion: bound it by the largest lag of the last
    # 2 D / k = 2.8 sqrt(m / k) s (two damping time constants)
    from scipy.ndimage import maximum_filter1d

    w = int(2.8 * np.sqrt(m / k) / 0.001)
    lag = maximum_filter1d(lag, size=w, origin=(w - 1) // 2)
    print(
        f"in-plane tracking error: rmse {np.sqrt(np.mean(err**2)) * 1e3:.2f} mm, "
        f"max {err.max() * 1e3:.2f} mm (lag bound max {lag.max() * 1e3:.2f} mm); "
        f"template distance {info['template_mean_mm']:.2f} mm"
    )
    assert np.all(err <= lag)
    assert info["template_mean_mm"] < 1.0


def test_hybrid_z_presses_with_the_learned_force(tmp_path):
    demo = square_demo(tmp_path / "press.csv", fz=6.0, T_side=1.0)
    model = tmp_path / "m.json"
    learn_files(LearnConfig((demo,), 3, True, 200, 2000.0, 1.1, "amplitude", "x,y,z,fz"), model)
    replay(ReplayConfig(model, stiffness=2000.0), tmp_path / "press.mcap")
    d = read_demo(tmp_path / "press.mcap")
    k = []
    with open(tmp_path / "press.mcap", "rb") as fh:
        for _s, _c, m in make_reader(fh).iter_messages(topics=["/controller/state"]):
            k.append(json.loads(m.data)["stiffness"][2])
    assert 6.0 > FORCE_THRESHOLD
    np.testing.assert_array_equal(np.array(k[5:]), 0.0)  # z is force-controlled throughout
    fz = d.col("fz")[500:-500]
    # impulse balance in z: the tool does not accelerate on average, so the time-averaged contact
    # force equals the commanded push. The sliding tip chatters (friction-induced, see README),
    # so single samples scatter; the LWR4+ itself is accurate to 1-3 N (paper B).
    assert np.mean(fz) == pytest.approx(6.0, abs=1.5)


# --- a fast recorded motion: a minimum-jerk reach of 1 m in 3.6 s (peak 0.52 m/s) --------------
# Above the table (z = 0.2 m), tool pointing down, across the front of the robot: 0.67 m from the
# base at both ends, inside the LWR4+'s 0.79 m shoulder-to-wrist reach.
REACH_A, REACH_B, REACH_T = np.array([0.45, -0.5, 0.2]), np.array([0.45, 0.5, 0.2]), 3.6
ROOT = Path(__file__).resolve().parents[1]


def reach_csv(path: Path, a=REACH_A, b=REACH_B, T=REACH_T, hz=100.0) -> Path:
    t = np.arange(int(round(T * hz)) + 1) / hz
    s = t / T
    P = a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    write_csv(path, Demo("reach", t, ["x", "y", "z"], P))
    return path


def replay_log(log: Path) -> dict[str, np.ndarray]:
    out: dict[str, list] = {"t": [], "des": [], "phase": [], "C_c": [], "tip": [], "q": [], "qd": []}
    with open(log, "rb") as fh:
        topics = ["/dmp/state", "/tcp/pose", "/joint_states"]
        reader = make_reader(fh)
        run = next(r.metadata for r in reader.iter_metadata() if r.name == "iakt")
        start = utc_ns(run["start_time"])  # simulation time = log time - the log's start
        for _s, ch, m in reader.iter_messages(topics=topics):
            d = json.loads(m.data)
            if ch.topic == "/dmp/state":
                out["t"].append((m.log_time - start) * 1e-9)
                out["des"].append(d["desired"][:3])
                out["phase"].append(d["phase"])
                out["C_c"].append(d["C_c"])
            elif ch.topic == "/tcp/pose":
                p = d["pose"]["position"]
                out["tip"].append([p["x"], p["y"], p["z"]])
            else:
                out["q"].append([j["position"] for j in d["joints"]])
                out["qd"].append([j["velocity"] for j in d["joints"]])
    return {k: np.array(v) for k, v in out.items()}


def status_of(log: Path) -> dict[str, str]:
    with open(log, "rb") as fh:
        for rec in make_reader(fh).iter_metadata():
            if rec.name == "iakt.status":
                return dict(rec.metadata)
    raise AssertionError(f"{log} has no iakt.status")


def friction_at_tcp_brute(q: np.ndarray, qd: np.ndarray) -> float:
    """Largest TCP force [N] the joints' residual friction (Coulomb + viscous, either sign per
    joint) holds in the posture ``q`` moving with ``qd``: brute force over the 2^7 signs."""
    import itertools

    import mujoco

    from iakt_cli.procedures.workcell import make_workcell
    from iakt_cli.tasks.registry import make_task

    cell = friction_at_tcp_brute.__dict__.get("cell") or make_workcell(make_task("square"), 0.0, "tool")
    friction_at_tcp_brute.cell = cell
    m = cell.scene.model
    d = mujoco.MjData(m)
    d.qpos[:7] = q
    mujoco.mj_forward(m, d)
    J = np.zeros((6, m.nv))
    mujoco.mj_jacSite(m, d, J[:3], J[3:], cell.tcp)
    P = np.linalg.pinv(J[:, :7].T)[:3]
    tau = m.dof_frictionloss[:7] + m.dof_damping[:7] * np.abs(qd)
    S = np.array(list(itertools.product([-1.0, 1.0], repeat=7)))
    return float(np.linalg.norm((S * tau) @ P.T, axis=1).max())


@pytest.fixture(scope="module")
def reach_model(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reach")
    model = tmp / "reach.json"
    cfg = LearnConfig((reach_csv(tmp / "reach.csv"),), 3, True, 100, 2000.0, 1.1, "amplitude", "x,y,z")
    learn_files(cfg, model)
    return tmp, model


@pytest.mark.parametrize("k", [4000.0, 2000.0])
def test_fast_reach_completes_with_the_coupling_quiet_and_the_error_inside_the_lag(reach_model, k):
    tmp, model = reach_model
    info = replay(ReplayConfig(model, stiffness=k), tmp / f"reach_{k:.0f}.mcap").to_dict()
    L = replay_log(tmp / f"reach_{k:.0f}.mcap")
    # the phase reaches its end (x = exp(-alpha_x)) within 10 % of tau
    assert REACH_T - 0.002 <= info["phase_end_s"] <= 1.1 * REACH_T
    i_end = np.searchsorted(L["t"], 1.1 * REACH_T)
    assert L["phase"][i_end] <= np.exp(-1.1) * (1 + 1e-6)
    # the coupling stays quiet: the controller's own lag of centimetres is not a perturbation
    stop = 1.1 * L["phase"]  # C_c that would stop the phase
    assert np.mean(L["C_c"] > 0) < 0.01 and np.max(L["C_c"] / stop) < 0.05
    # tracking error inside the lag the controller model predicts, (D v + m a + f) / k with upper
    # values: m the largest apparent mass along the path (8 kg: test_robot), D = 2 d_c sqrt(k m),
    # f the joints' residual friction at the TCP (brute force over signs, every 50 ms, maximum)
    dt = 0.001
    des, tip = L["des"], L["tip"]
    err = np.linalg.norm(des - tip, axis=1)
    m = 8.0
    f = max(friction_at_tcp_brute(L["q"][i], L["qd"][i]) for i in range(0, len(L["q"]), 50))
    v = np.linalg.norm(np.gradient(des, dt, axis=0), axis=1)
    a = np.linalg.norm(np.gradient(np.gradient(des, dt, axis=0), dt, axis=0), axis=1)
    lag = (2 * 0.7 * np.sqrt(k * m) * v + m * a + f) / k
    from scipy.ndimage import maximum_filter1d

    w = int(2.8 * np.sqrt(m / k) / dt)  # two damping time constants of the recent motion
    lag = maximum_filter1d(lag, size=w, origin=(w - 1) // 2)
    print(
        f"k = {k:.0f} N/m: phase end at {info['phase_end_s']:.3f} s (tau {REACH_T} s), C_c > 0 in "
        f"{np.mean(L['C_c'] > 0):.1%} of ticks; tracking error max {err.max() * 1e3:.1f} mm, "
        f"rmse {np.sqrt(np.mean(err**2)) * 1e3:.1f} mm; max error / predicted lag "
        f"{np.max(err / lag):.2f} (f = {f:.1f} N)"
    )
    assert err.max() > 0.02  # centimetres of lag: the old 5/10 mm coupling would have held it
    assert np.all(err <= lag)
    assert np.linalg.norm(tip[-1] - REACH_B) < 0.005  # and it got to the goal


class Push:
    """An external force [N] on the tool from t0 to t1 (xfrc_applied), e.g. a person holding it."""

    def __init__(self, F, t0: float, t1: float) -> None:
        self.F, self.t0, self.t1, self.tool = np.asarray(F, dtype=float), t0, t1, None

    def initialize(self, sim) -> None:
        self.tool = sim.model.body("tool").id

    def before_step(self, sim) -> None:
        # the tool body's own applied force (the square task puts its nib force on the nib body)
        sim.data.xfrc_applied[self.tool, :3] = self.F if self.t0 <= sim.t < self.t1 else 0.0

    def after_step(self, sim) -> None:
        pass


def with_push(monkeypatch, push: Push) -> None:
    import iakt_cli.procedures.replay as rp

    real = rp.Simulation
    monkeypatch.setattr(rp, "Simulation", lambda model, period, hooks: real(model, period, [*hooks, push]))


def test_a_held_push_stops_the_phase_and_the_reach_resumes_and_completes(reach_model, monkeypatch):
    tmp, model = reach_model
    # 60 N against the motion (-y) from 1.0 to 2.5 s: a person stopping the tool mid-reach
    with_push(monkeypatch, Push([0.0, -60.0, 0.0], 1.0, 2.5))
    info = replay(ReplayConfig(model, stiffness=4000.0), tmp / "held.mcap").to_dict()
    L = replay_log(tmp / "held.mcap")
    t, ph = L["t"], L["phase"]
    i1, i2, i3 = (np.searchsorted(t, s) for s in (1.0, 1.5, 2.49))
    assert np.ptp(ph[i2:i3]) == 0.0  # stopped while held
    assert np.all(L["C_c"][i2:i3] > 0)
    nominal = ph[i1] * (1 - np.exp(-1.1 * 1.5 / REACH_T))  # the drop over 1.5 s unhindered
    assert ph[i1] - ph[i3] < 0.1 * nominal
    # released: it resumes and completes, 1.5 s late at most (the hold), at the goal
    assert ph[-1] <= np.exp(-1.1) * (1 + 1e-6)
    assert REACH_T + 1.0 < info["phase_end_s"] < REACH_T + 1.5 + 0.1 * REACH_T
    assert np.linalg.norm(L["tip"][-1] - REACH_B) < 0.005


def test_a_replay_that_hits_its_time_cap_fails_and_says_so(tmp_path, monkeypatch, cli):
    # a short reach (0.1 m in 0.5 s) held for good: the phase never reaches its end
    model = tmp_path / "short.json"
    csv = reach_csv(tmp_path / "short.csv", REACH_A, REACH_A + [0.0, 0.1, 0.0], 0.5)
    learn_files(LearnConfig((csv,), 3, True, 50, 2000.0, 1.1, "amplitude", "x,y,z"), model)
    with_push(monkeypatch, Push([0.0, -60.0, 0.0], 0.15, 1e9))
    out = tmp_path / "r.mcap"
    code, stdout, err = cli("replay", str(model), "--out", str(out))
    assert code == 1, err
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "did not reach its end" in lines[0] and "time cap" in lines[0], err
    assert not out.exists()  # no log that looks complete
    st = status_of(tmp_path / "r.incomplete.mcap")
    assert st["complete"] == "false" and "time cap" in st["reason"]
    assert float(st["t"]) == pytest.approx(3 * 0.5 + 0.5, abs=0.01)  # 3 tau + settle
    with pytest.raises(RunFailed):
        replay(ReplayConfig(model), tmp_path / "r2.mcap")


def test_issue12_item7_a_pull_is_not_force_controlled_and_leaving_the_paper_fails(tmp_path, cli):
    # the reproduction: the example recordings' f_z turns negative (the hand below the sensor
    # lifts), which the old |f_z| > 1 N switch commanded as an upward push with zero z stiffness
    model = tmp_path / "m.json"
    # the recordings shipped in data/ when the issue was filed (rigid nib), kept as its input
    data = sorted((ROOT / "tests" / "data" / "issue12_item7").glob("*.csv"))
    assert cli("learn", *map(str, data), "--out", str(model), "--n-weights", "100")[0] == 0
    code, _, err = cli("replay", str(model), "--out", str(tmp_path / "r.mcap"))
    log = tmp_path / "r.incomplete.mcap"
    fz, kz, ffz = [], [], []
    with open(log, "rb") as fh:
        for _s, ch, m in make_reader(fh).iter_messages(topics=["/dmp/state", "/controller/state"]):
            d = json.loads(m.data)
            if ch.topic == "/dmp/state":
                fz.append(d["desired"][-1])
            else:
                kz.append(d["stiffness"][2])
                ffz.append(d["f_fwd"][2])
    fz, kz, ffz = np.array(fz), np.array(kz), np.array(ffz)
    assert fz.min() < -FORCE_THRESHOLD  # the learned pull is there
    # z is force-controlled only while the learned force presses (one tick of delay for the log)
    n = min(len(fz), len(kz))
    forced = kz[1:n] == 0.0
    assert np.all(fz[: n - 1][forced] > FORCE_RELEASE)
    assert ffz.max() <= 0.0  # never a commanded push upwards
    # the replay lifts off the paper for good (its recordings do for 0.5 s) and fails, saying why
    assert code == 1 and "left the surface" in err and len(err.strip().splitlines()) == 1, err
    st = status_of(log)
    assert st["complete"] == "false" and "left the task" in st["reason"]


def test_issue12_item8_unstable_control_rates_are_refused(tmp_path, cli, reach_model):
    _, model = reach_model
    # impedance at 125 Hz: the wrist's rotational mode (omega ~265 rad/s) gives d_c omega T ~1.5
    code, _, err = cli("replay", str(model), "--out", str(tmp_path / "r.mcap"), "--rate", "125")
    assert code == 2 and "d_c omega T" in err and len(err.strip().splitlines()) == 1, err
    assert not any(tmp_path.iterdir())
    # VTD at 250 Hz: the feedforward loop's pole is -1.50
    out = tmp_path / "teach"
    code, _, err = cli("teach", "--mode", "vtd", "--rate", "250", "--out", str(out))
    assert code == 2 and "-1.50" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("compiled", [False, True])
def test_an_interrupted_or_stopped_replay_says_why_as_a_demonstration_does(
    reach_model, monkeypatch, tmp_path, compiled
):
    """The log's reason: ``interrupted (SIGINT)`` for an interruption and the fault's own
    message for a safety stop, as iakt teach's logs say them (it was ``Interrupted: ...`` and
    ``SimulationFault: ...``); the same whether the ticks ran compiled or through the hooks."""
    import iakt_cli.sim as sim_module
    from iakt_cli import signals
    from iakt_cli.errors import SimulationFault

    _, model = reach_model
    calls = {"n": 0}
    real = signals.check
    limit = 3 if compiled else 300  # the compiled loop checks once per run of up to 100 ticks

    def interrupt_later() -> None:
        calls["n"] += 1
        if calls["n"] > limit:
            raise KeyboardInterrupt
        real()

    monkeypatch.setattr(signals, "check", interrupt_later)
    with pytest.raises(KeyboardInterrupt):
        replay(ReplayConfig(model, stiffness=4000.0), tmp_path / "i.mcap", compiled=compiled)
    assert status_of(tmp_path / "i.incomplete.mcap")["reason"] == "interrupted (SIGINT)"
    monkeypatch.setattr(signals, "check", real)
    monkeypatch.setattr(sim_module, "VEL_LIMIT", np.full(7, 0.05))  # [rad/s]: the reach exceeds it
    with pytest.raises(SimulationFault) as exc:
        replay(ReplayConfig(model, stiffness=4000.0), tmp_path / "s.mcap", compiled=compiled)
    reason = status_of(tmp_path / "s.incomplete.mcap")["reason"]
    assert reason.startswith("safety stop at t = ")
    assert str(exc.value) == f"{reason}; log kept at {tmp_path / 's.incomplete.mcap'}"


def _lost_verdict(ticks: list[tuple[bool, float]], force_on: bool = True) -> tuple[float, int]:
    """The contact-lost clock of a model with a contact force (``fz``) at 500 Hz, on a task that
    lifts between strokes (counted only while the learned force presses: ``force_on``), over
    ``ticks`` of (the robot's detector, the task's physical contact: 1.0, 0.0, -1.0 cannot
    tell); returns the time off the surface [s] and the replay's end rule's verdict after them."""
    from iakt_cli.procedures.dmp_drive import DMP_STATE, contact_lost_tick
    from iakt_cli.procedures.replay import CONTACT_LOST_MAX
    from iakt_cli.sim import END_PHASE, EndRule, end_rule

    st = np.zeros(1, dtype=DMP_STATE)
    st["dt"], st["ifz"], st["lwp"], st["force_on"] = 0.002, 3, True, force_on
    for contact, touch in ticks:
        contact_lost_tick(st, contact, touch)
    rule = EndRule(END_PHASE, 10.0, 0.5, CONTACT_LOST_MAX)  # the phase far from its end
    lost = float(st["lost"][0])
    z3 = np.zeros(3)
    return lost, end_rule(rule.v, rule.kind, 1.5, (1.0, lost), (0.0, 0.0, z3, z3, 0.0))


def test_the_contact_lost_verdict_rests_on_the_physical_contact_not_on_the_detector():
    """1.5 s (750 ticks at 500 Hz) after touching: the tool on the wood with the detector off
    (a learned press below its threshold) is not lost; the tool off it with the detector on is
    lost after CONTACT_LOST_MAX (1 s); a task that cannot tell falls back to the detector."""
    from iakt_cli.sim import END_LOST

    n = 750
    lost, verdict = _lost_verdict([(True, 1.0)] + [(False, 1.0)] * n)
    assert lost == 0.0 and verdict != END_LOST
    lost, verdict = _lost_verdict([(True, 1.0)] + [(True, 0.0)] * n)
    assert lost == pytest.approx(n * 0.002, abs=1e-9) and verdict == END_LOST
    lost, verdict = _lost_verdict([(True, -1.0)] + [(False, -1.0)] * n)  # the detector's word
    assert lost == pytest.approx(n * 0.002, abs=1e-9) and verdict == END_LOST
    # never touched (the detector on throughout): no clock; off while not pressing (a plane
    # lifted on the way back): no clock
    assert _lost_verdict([(True, 0.0)] * n)[0] == 0.0
    assert _lost_verdict([(True, 1.0)] + [(False, 0.0)] * n, force_on=False)[0] == 0.0
