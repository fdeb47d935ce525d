"""The robot's safety monitor (issue 12, item 9): joint speeds above the LWR4+'s velocity limits
or persistent torque saturation stop the run as a fault; the log says why and when."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli import write_demo_csv

from iakt_cli.errors import SimulationFault
from iakt_cli.procedures.workcell import make_workcell
from iakt_cli.recordings import read_demo
from iakt_cli.robot.lwr4 import TORQUE_LIMIT, VEL_LIMIT_DEG
from iakt_cli.sim import SAT_PERSIST, VEL_PERSIST, Hook, Simulation
from iakt_cli.tasks.square import SquareTask


@pytest.fixture(scope="module")
def cell():
    return make_workcell(SquareTask(), 0.0, "tool")


class Drive(Hook):
    """Holds the arm at rest except for one joint: a prescribed speed or a prescribed torque."""

    def __init__(self, joint: int, speed: float = 0.0, torque: float = 0.0) -> None:
        self.j, self.speed, self.torque = joint, speed, torque

    def before_step(self, sim: Simulation) -> None:
        d = sim.data
        d.qvel[:] = 0.0
        d.qvel[self.j] = self.speed
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = 0.0
        d.ctrl[self.j] = self.torque


def run_until_fault(cell, hook: Hook, rate: float = 1000.0) -> str:
    sim = Simulation(cell.scene.model, 1.0 / rate, [hook])
    sim.reset(cell.q_start)
    with pytest.raises(SimulationFault) as e:
        sim.run(1.0)
    return str(e.value)


@pytest.mark.parametrize("joint", [0, 4, 6])
def test_speed_above_the_limit_stops_after_the_persistence(cell, joint):
    lim = np.deg2rad(VEL_LIMIT_DEG[joint])
    msg = run_until_fault(cell, Drive(joint, speed=1.2 * lim))
    # above the limit on every tick: the fault comes on the first tick past VEL_PERSIST
    t_fault = (round(VEL_PERSIST / 1e-3) + 1) * 1e-3
    assert f"t = {t_fault:.3f} s" in msg and f"joint j{joint + 1}" in msg, msg
    assert f"velocity limit {lim:.3g} rad/s ({VEL_LIMIT_DEG[joint]} deg/s)" in msg, msg


def test_speed_just_below_the_limit_runs(cell):
    sim = Simulation(cell.scene.model, 1e-3, [Drive(6, speed=0.98 * np.deg2rad(VEL_LIMIT_DEG[6]))])
    sim.reset(cell.q_start)
    sim.run(0.2)
    assert sim.tick == 200


# j1, j2: heavy enough that one 1 ms step at full torque stays far below the velocity limit (a
# light wrist joint would trip the velocity monitor first, as it should)
@pytest.mark.parametrize("joint", [0, 1])
def test_torque_held_at_the_limit_stops_after_the_persistence(cell, joint):
    msg = run_until_fault(cell, Drive(joint, torque=TORQUE_LIMIT[joint]))
    t_fault = (round(SAT_PERSIST / 1e-3) + 1) * 1e-3
    assert f"t = {t_fault:.3f} s" in msg and f"joint j{joint + 1} torque" in msg, msg
    assert f"limit {TORQUE_LIMIT[joint]:.4g} Nm" in msg, msg


def test_torque_at_the_limit_for_less_than_the_persistence_runs(cell):
    class Pulse(Drive):
        def before_step(self, sim):
            self.torque = TORQUE_LIMIT[1] if (sim.tick // 40) % 2 == 0 else 0.0
            super().before_step(sim)

    sim = Simulation(cell.scene.model, 1e-3, [Pulse(1)])
    sim.reset(cell.q_start)
    sim.run(0.3)
    assert sim.tick == 300


@pytest.mark.parametrize("factor", [1e9, 30.0])
def test_runaway_replay_is_a_fault_with_the_reason_in_the_log(cli, tmp_path, factor):
    """The reproduction: weights x 1e9 reached 34 rad/s and exited 0. Now a model whose own
    rollout leaves any workspace is refused on reading; one within it that moves faster than the
    arm can (x 30) is stopped by the safety monitor."""
    a = write_demo_csv(tmp_path / "a.csv", 600, 1.0, 0)
    m = tmp_path / "m.json"
    assert cli("learn", str(a), "--out", str(m), "--n-weights", "30", "--dims", "x,y,z")[0] == 0
    obj = json.loads(m.read_text())
    obj["weights"] = (np.asarray(obj["weights"]) * factor).tolist()
    m.write_text(json.dumps(obj))
    code, _, err = cli("replay", str(m), "--out", str(tmp_path / "r.mcap"))
    if factor > 1e6:
        assert code == 2 and "rollout reaches" in err and len(err.strip().splitlines()) == 1, err
        assert not list(tmp_path.glob("r*.mcap*"))
        return
    assert code == 1 and "safety stop" in err and len(err.strip().splitlines()) == 1, err
    log = read_demo(tmp_path / "r.incomplete.mcap")
    assert log.metadata["status.complete"] == "false"
    assert "safety stop" in log.metadata["status.reason"]
    assert float(log.metadata["status.t"]) == pytest.approx(log.t[-1], abs=2e-3)
    assert not (tmp_path / "r.mcap").exists()
