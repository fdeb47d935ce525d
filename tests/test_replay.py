"""Reenactment of learned DMPs through the impedance controller (paper A and B's hybrid z)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from iakt_cli.experiments.learn import learn_files
from iakt_cli.experiments.replay import E_STOP, FORCE_THRESHOLD, replay
from iakt_cli.recordings import Demo, read_demo, write_csv
from iakt_cli.tasks.square import square_template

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
    learn_files([demo], model, 3, True, 300, 2000.0, 1.1, "amplitude", "x,y,z")
    return tmp, model


def test_replay_at_4000_follows_the_model_within_the_controller_lag(square_model):
    tmp, model = square_model
    info = replay(model, tmp / "replay.mcap", stiffness=4000.0)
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


def test_coupling_stops_the_phase_while_held_and_resumes(square_model, monkeypatch):
    tmp, model = square_model
    import iakt_cli.experiments.replay as rp
    from iakt_cli.sim import Hook

    class Hold(Hook):
        """Pushes the tool with 60 N against the motion from 1.0 to 2.5 s (a person stopping it)."""

        def __init__(self, *a, **k):
            self.tool = None

        def before_step(self, sim):
            d = sim.data
            if self.tool is None:
                self.tool = sim.model.body("tool").id
            d.xfrc_applied[self.tool, :3] = [60.0, 0.0, 0.0] if 1.0 <= sim.t < 2.5 else 0.0

    real = rp.Simulation

    def sim_with_hold(model_, period, hooks):
        return real(model_, period, [Hold(), *hooks])

    monkeypatch.setattr(rp, "Simulation", sim_with_hold)
    replay(model, tmp / "held.mcap", stiffness=4000.0)
    des, tip, phase = dmp_and_tip(tmp / "held.mcap")
    # while held, the error grows past E_SLOW, the phase slows, and it stops once e reaches E_STOP
    i0, i1 = int(2.0 * 1000), int(2.45 * 1000)
    assert np.ptp(phase[i0:i1]) == 0.0
    assert np.linalg.norm(des[i1] - tip[i1]) >= E_STOP * 0.95
    nominal = phase[1000] * (1 - np.exp(-1.1 * 1.5 / 6.0))  # phase drop over 1.5 s unhindered
    assert phase[1000] - phase[2500] < 0.1 * nominal
    assert phase[-1] < phase[i1] * 0.6  # resumed after release
    T = square_template()
    assert np.linalg.norm(tip[-1, :2] - T[0, :2]) < 0.005  # and got back to the goal


def test_hybrid_z_presses_with_the_learned_force(tmp_path):
    demo = square_demo(tmp_path / "press.csv", fz=6.0, T_side=1.0)
    model = tmp_path / "m.json"
    learn_files([demo], model, 3, True, 200, 2000.0, 1.1, "amplitude", "x,y,z,fz")
    replay(model, tmp_path / "press.mcap", stiffness=2000.0)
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
