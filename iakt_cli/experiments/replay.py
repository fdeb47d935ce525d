"""``iakt replay``: reenactment of a learned DMP through the Cartesian impedance controller.

The DMP is integrated online, one step per control tick, inside the simulation loop.

- Position: ``x_des`` from the DMP's x, y, z; orientation from its quaternion (renormalized)
  when the model holds one, else the start orientation; ``--fixed-orientation`` keeps the start
  orientation with the rotational stiffness raised to the highest value paper B names.
- Hybrid z (paper B, II-C): when the model's ``f_z`` presses the tool onto the surface with
  more than ``FORCE_THRESHOLD`` the z stiffness is 0 and the controller commands
  ``f_des = (0, 0, -f_z)`` (``f_z`` is the environment's force on the tool as the F/T sensor
  logged it, positive when the surface pushes back; the robot pushes the opposite way to reproduce
  it); it returns to position control below ``FORCE_RELEASE`` (hysteresis). A negative ``f_z``
  (a pull) is never force-controlled: with zero z stiffness it would lift the tool off.
- Coupling (paper B, II-D): the tracking error beyond the lag the controller predicts for the
  commanded motion slows and stops the phase (:mod:`iakt_cli.coupling`).
  - The run ends when the DMP's own clock has covered tau, plus a settle time. It has failed (log
  ``complete: false`` with the reason, :class:`RunFailed`) if the phase did not reach its end by
  the time cap (3 tau + settle), if the task's own status reports a failure, or if a model with a
  contact force (``fz``: learned in contact), once on the surface, leaves it for longer than
  ``CONTACT_LOST_MAX``: the replay has left its task. For a task whose demonstrations lift the
  tool on purpose (``Task.lifts_between_strokes``: a plane lifted on the way back) only the time
  off the surface while the learned ``f_z`` presses (z force-controlled) counts. A position-only
  model is not held to this (a free-space reach never touches the surface; whether a drawing left
  its paper is the task's judgement).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import mujoco
import numba
import numpy as np

from iakt_cli import __version__
from iakt_cli.config import ReplayConfig, check_joint_friction
from iakt_cli.controller import D_C, ControllerConfig, check_impedance_rate
from iakt_cli.coupling import (
    F_SLOW,
    F_STOP,
    F_TIP,
    compiled_loop_model,
    coupling_between,
    coupling_term,
    envelope_decay,
    loop_model,
    perturbation_tick,
)
from iakt_cli.dmp import DMP, DMPRunner, phase_toward, rollout, transform_into
from iakt_cli.dmp_quat import QuatDMP, QuatRunner, _runner_kernel, rollout_quat
from iakt_cli.errors import RunFailed, SimulationFault, UsageError
from iakt_cli.experiments.workcell import (
    LogHook,
    Recorder,
    RobotHook,
    TaskHook,
    controller_for,
    make_workcell,
)
from iakt_cli.logs import McapLog
from iakt_cli.model_file import load_model, load_quat_block
from iakt_cli.recordings import Demo, write_csv, write_demo_mcap
from iakt_cli.robot import blas, mjc
from iakt_cli.robot.ft import FTSensor
from iakt_cli.robot.lwr4 import RESIDUAL_FRACTION
from iakt_cli.signals import stop_reason
from iakt_cli.sim import END_PHASE, EndRule, Hook, Simulation
from iakt_cli.tasks.base import Task
from iakt_cli.tasks.registry import make_task

FORCE_THRESHOLD = 1.0  # [N] the LWR4+ exerts forces to about 1-3 N (paper B): below is "no force"
# [N] back to position control below half the threshold (est.): 8 x the F/T noise SD (0.06 N),
# so neither the noise nor the DMP's ripple around 1 N toggles the z mode every tick
FORCE_RELEASE = 0.5
# [s] the tool off the surface this long after touching it: the replay has left its task (est.:
# 2/3 of the 1.5 s the expert takes for a 10 cm side, so most of a side is left undrawn; far above
# the 0.05-0.15 s a 1-3 N push needs to bring a 2-7 kg tool back through the 1.5 mm contact
# hysteresis, h = F t^2 / 2 m)
CONTACT_LOST_MAX = 1.0
ROT_STIFFNESS = (400.0, 400.0, 300.0)  # [Nm/rad] paper B: orthogonal, transversal, longitudinal
ROT_STIFFNESS_FIXED = 400.0  # [Nm/rad] the highest rotational stiffness paper B names


class DMPHook(Hook):
    """Steps the DMP each tick and sets the controller's desired pose, stiffness and force.

    Keeps what the termination needs: ``f_u`` [N] (the perturbation force the coupling sees),
    ``lost_for`` [s] (how long the tool has been off the surface since it touched it; with
    ``lost_while_pressing`` only while the learned force presses; only for a model with a contact
    force ``fz``, i.e. learned in contact).
    """

    def __init__(
        self,
        dmp: DMP,
        robot: RobotHook,
        dt: float,
        stiffness: float | np.ndarray,
        fixed: bool,
        coupling: bool = True,
        quat: QuatDMP | None = None,
        rot_stiffness: tuple[float, float, float] = ROT_STIFFNESS,
        lost_while_pressing: bool = False,
        f_tip: Callable[[bool], float] | None = None,
    ) -> None:
        self.dmp, self.robot, self.dt = dmp, robot, dt
        self.runner = DMPRunner(dmp, dt)
        d = list(dmp.dims)
        self.ip: list[int] | slice = [d.index(c) for c in ("x", "y", "z")]
        if self.ip == list(range(self.ip[0], self.ip[0] + 3)):  # the usual x, y, z in a row:
            self.ip = slice(self.ip[0], self.ip[0] + 3)  # a view instead of a gathered copy
        self.iq = [d.index(c) for c in ("qw", "qx", "qy", "qz")] if "qw" in d and not fixed else None
        self.ifz = d.index("fz") if "fz" in d else None
        self.k = self.stiffness(stiffness, fixed, rot_stiffness)
        self.k_now = self.k.copy()  # stiffness commanded on the last tick (z is 0 under force)
        self.coupling = coupling
        self.C_c = 0.0
        self.y = dmp.y0.copy()
        self.qrun = QuatRunner(quat, dt) if quat is not None and not fixed else None
        # commanded motion [m/s], [m/s^2], the lag bound [m] and the perturbation force [N]
        self.v_des = dmp.yd0[self.ip].copy() if dmp.yd0.size else np.zeros(3)
        self.a_des = np.zeros(3)
        self.lag = 0.0
        self.f_u = 0.0
        self.force_on = False
        self.touched = False  # the tool has been on the surface (the task has begun)
        self.lost_for = 0.0
        self.lost_while_pressing = lost_while_pressing
        # [N] the resistance the task expects at the tool tip, on the surface or off it (coupling)
        self.f_tip = f_tip if f_tip is not None else (lambda contact: F_TIP)
        # the coupling's loop model, kept while the controller's Lambda and k stay the same
        self._model_at: tuple[Any, Any] = (None, None)
        self._model: Any = None

    @staticmethod
    def stiffness(
        lin: float | np.ndarray, fixed: bool, rot_stiffness: tuple[float, float, float] = ROT_STIFFNESS
    ) -> np.ndarray:
        """Commanded stiffness ``(6,)`` [N/m, Nm/rad]: translational ``lin``, angular
        ``rot_stiffness`` about world x, y, z (paper B's values; a task may name its own axes),
        all at paper B's highest with ``fixed``."""
        rot = (ROT_STIFFNESS_FIXED,) * 3 if fixed else rot_stiffness
        return np.concatenate([np.broadcast_to(np.asarray(lin, dtype=np.float64), (3,)), rot])

    def loop_model_now(self) -> tuple[np.ndarray, np.ndarray, float | None]:
        """The coupling's loop model (:func:`iakt_cli.coupling.loop_model`: ``D``, ``Lam`` and
        the lag envelope's decay per tick, None: no axis position-controlled) for the
        controller's current ``Lambda`` and the stiffness commanded on the last tick; kept
        while both stay the same."""
        ctrl = self.robot.ctrl
        key = self.k_now.tolist()
        if ctrl.lam_sqrt is not self._model_at[0] or key != self._model_at[1]:  # a new Lambda or k
            D, Lam, decay = model_arrays(self.k_now, ctrl.lam_sqrt, ctrl.cfg.d_c, self.dt)
            self._model = (D, Lam, None if np.isnan(decay) else decay)
            self._model_at = (ctrl.lam_sqrt, key)
        return self._model

    def _perturbation(self, sim: Simulation) -> float:
        """The perturbation force [N] behind the current tracking error (iakt_cli.coupling)."""
        ctrl = self.robot.ctrl
        if sim.tick == 0:
            return 0.0
        m = sim.model
        n = m.nu  # the arm's joints (a tool's own passive joints are not the robot's)
        D, Lam, decay = self.loop_model_now()
        if decay is None:  # no axis position-controlled: nothing to compare with
            return 0.0
        f_u, self.lag = perturbation_tick(
            ctrl.x_des, sim.data.site_xpos[ctrl.site], self.v_des, self.a_des, self.k_now, D, Lam,
            decay, ctrl.J, n, m.dof_frictionloss, m.dof_damping, sim.data.qvel, self.lag,
            self.f_tip(bool(ctrl.state.contact)),
        )  # fmt: skip
        return f_u

    def before_step(self, sim: Simulation) -> None:
        ctrl = self.robot.ctrl
        p = self.dmp.params
        contact = bool(ctrl.state.contact)
        self.touched |= contact and self.ifz is not None  # a model with a contact force
        # off the surface (with lost_while_pressing: while the model pressed on the last tick)
        off = self.touched and not contact and (self.force_on or not self.lost_while_pressing)
        self.lost_for = self.lost_for + self.dt if off else 0.0
        self.f_u = self._perturbation(sim)
        if self.coupling:
            self.C_c = coupling_term(self.f_u, self.runner.x, p.alpha_x)
        s = min(max(1.0 - self.C_c / (p.alpha_x * max(self.runner.x, 1e-300)), 0.0), 1.0)  # as np.clip
        vn_prev = self.runner.z[self.ip] / self.runner.tau  # nominal velocity (DMP clock) [m/s]
        self.y = self.runner.step(self.C_c, copy=False)
        vn = self.runner.z[self.ip] / self.runner.tau
        # the commanded motion on the wall clock: v = s v_n, a = s^2 dv_n/dt_dmp = s dv_n / dt.
        # The change of s itself (the coupling's own braking) is left out: a set-point that slows
        # shortens the lag, and the held envelope already covers the tool running on.
        self.v_des = s * vn
        self.a_des = s * (vn - vn_prev) / self.dt
        ctrl.x_des = self.y[self.ip].copy()
        q = None
        if self.qrun is not None:
            q = self.qrun.step(s)
        elif self.iq is not None:
            q = self.y[self.iq] / np.linalg.norm(self.y[self.iq])
        if q is not None:
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, q)
            ctrl.R_des = R.reshape(3, 3)
        k = self.k.copy()
        f = np.zeros(6)
        if self.ifz is not None:
            self.force_on = presses(float(self.y[self.ifz]), self.force_on)
        if self.force_on:
            k[2] = 0.0
            f[2] = -self.y[self.ifz]
        ctrl.k_override = k
        ctrl.f_des = f
        self.k_now = k

    # --- the compiled loop's view of this hook (iakt_cli.experiments.tickloop) --------------
    def compilable(self) -> bool:
        """Whether :func:`free_tick` can stand for :meth:`before_step`: position from x, y, z in a
        row (the orientation from components or from a quaternion primitive)."""
        return isinstance(self.ip, slice)

    def orientation_args(self) -> tuple[Any, ...]:
        """The orientation primitive's arrays for :func:`free_tick`: its ``q``, ``eta (4,)``
        (stepped in place) and model (:func:`iakt_cli.dmp_quat._model`); placeholders of the same
        types without one."""
        if self.qrun is None:
            return _NO_QUAT
        return self.qrun.q, self.qrun.eta, self.qrun._model

    def free_state(self) -> tuple[np.ndarray, np.ndarray]:
        """This hook's numbers for :func:`free_tick`: floats and ints (``DF_*``, ``DI_*``)."""
        r, p = self.runner, self.dmp.params
        fl = np.zeros(N_DF)
        fl[DF_X], fl[DF_TPHASE], fl[DF_LAG], fl[DF_FU] = r.x, r.t_phase, self.lag, self.f_u
        fl[DF_CC], fl[DF_LOST], fl[DF_AX], fl[DF_DECAY] = self.C_c, self.lost_for, p.alpha_x, r._decay
        fl[DF_DT], fl[DF_TAU] = self.dt, r.tau
        fl[DF_TIP_ON], fl[DF_TIP_OFF] = self.f_tip(True), self.f_tip(False)
        fl[DF_DC] = self.robot.ctrl.cfg.d_c
        it = np.zeros(N_DI, dtype=np.int64)
        it[DI_TOUCHED], it[DI_FORCE_ON], it[DI_COUPLING] = self.touched, self.force_on, self.coupling
        it[DI_QW : DI_QW + 4] = -1 if self.iq is None else self.iq
        if self.qrun is not None:
            fl[DF_QT], it[DI_QSUB] = self.qrun.t, self.qrun.sub
        it[DI_LWP], it[DI_IFZ] = self.lost_while_pressing, -1 if self.ifz is None else self.ifz
        assert isinstance(self.ip, slice)
        it[DI_IP], it[DI_NU] = self.ip.start, self.robot.ctrl.m.nu
        return fl, it

    def take_free_state(self, fl: np.ndarray, it: np.ndarray) -> None:
        """Back from :func:`free_tick`'s arrays (the runner's ``y``, ``z`` were changed in place)."""
        r = self.runner
        r.x, r.t_phase = float(fl[DF_X]), float(fl[DF_TPHASE])
        self.lag, self.f_u, self.C_c = float(fl[DF_LAG]), float(fl[DF_FU]), float(fl[DF_CC])
        self.lost_for = float(fl[DF_LOST])
        self.touched, self.force_on = bool(it[DI_TOUCHED]), bool(it[DI_FORCE_ON])
        if self.qrun is not None:  # its q and eta were stepped in place
            self.qrun.t = float(fl[DF_QT])
        self.y = r.y


def model_arrays(
    k: np.ndarray, lam_sqrt: np.ndarray, d_c: float, dt: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """The coupling's loop model for the stiffness ``k (6,)`` and ``lam_sqrt (6, 6)``:
    :func:`iakt_cli.coupling.loop_model`'s ``D``, ``Lam`` ``(3, 3)`` (the views it gives) and the
    lag envelope's decay over a tick of ``dt`` [s] (NaN: no axis position-controlled); compiled
    (:func:`compiled_model_arrays`) where NumPy's BLAS is at hand."""
    if blas.AVAILABLE:
        k_c = np.ascontiguousarray(k, dtype=np.float64)
        return compiled_model_arrays(k_c, np.ascontiguousarray(lam_sqrt, dtype=np.float64), d_c, dt)
    D, Lam, t_dec = loop_model(k, lam_sqrt, d_c)
    return D, Lam, (np.nan if t_dec is None else envelope_decay(dt, t_dec))


@numba.njit(cache=True)
def compiled_model_arrays(
    k: np.ndarray, lam_sqrt: np.ndarray, d_c: float, dt: float
) -> tuple[np.ndarray, np.ndarray, float]:  # pragma: no cover
    """:func:`model_arrays` of C-contiguous ``k``, ``lam_sqrt`` in compiled code, with NumPy's own
    BLAS, LAPACK and exp (:mod:`iakt_cli.robot.blas`): the same numbers."""
    D, Lam, t_dec, positioned = compiled_loop_model(k, lam_sqrt, d_c)
    return D, Lam, (blas.exp(-dt / t_dec) if positioned else np.nan)  # envelope_decay's


# DMPHook's state and constants for the compiled loop (DMPHook.free_state), by index
(
    DF_X,
    DF_TPHASE,
    DF_LAG,
    DF_FU,
    DF_CC,
    DF_LOST,
    DF_AX,
    DF_DECAY,
    DF_DT,
    DF_TAU,
    DF_ENV,
    DF_TIP_ON,
    DF_TIP_OFF,
    DF_DC,
    DF_QT,
) = range(15)
N_DF = DF_QT + 1
# ... and its ints: DI_QW the index of the orientation's qw in the DMP's dims (-1: none), its qx,
# qy, qz at DI_QW + 1 ... DI_QW + 3; DI_QSUB the orientation primitive's sub-steps per tick (0:
# none; its clock at DF_QT)
DI_TOUCHED, DI_FORCE_ON, DI_COUPLING, DI_LWP, DI_IFZ, DI_IP, DI_MODEL, DI_NU, DI_QW = range(9)
DI_QSUB = DI_QW + 4
N_DI = DI_QSUB + 1


@numba.njit(cache=True)
def free_tick(
    first: bool,
    contact: bool,
    x: np.ndarray,
    qvel: np.ndarray,
    J: np.ndarray,
    frictionloss: np.ndarray,
    viscous: np.ndarray,
    fl: np.ndarray,
    it: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    u: np.ndarray,
    Phi: np.ndarray,
    Gam: np.ndarray,
    k_base: np.ndarray,
    k_now: np.ndarray,
    v_des: np.ndarray,
    a_des: np.ndarray,
    D: np.ndarray,
    Lam: np.ndarray,
    x_des: np.ndarray,
    R_des: np.ndarray,
    k_out: np.ndarray,
    f_out: np.ndarray,
    qq: np.ndarray,
    qeta: np.ndarray,
    qmodel: tuple[Any, ...],
) -> int:  # pragma: no cover
    """:meth:`DMPHook.before_step` for a tick on which the phase runs freely (``C_c = 0``), in
    place on the hook's state ``fl``/``it`` (:meth:`DMPHook.free_state`), the runner's ``y``,
    ``z (n_dims,)``, the commanded ``v_des``, ``a_des``, ``k_now`` and the controller's
    ``x_des (3,)``, ``R_des (3, 3)`` (with an orientation: its components, or the primitive
    ``qq``, ``qeta``, ``qmodel``, :meth:`DMPHook.orientation_args`), ``k_out``, ``f_out (6,)``;
    ``u (n_dims,)``: the step's input
    (:meth:`iakt_cli.dmp.DMPRunner.free_inputs`), ``Phi``, ``Gam``: the step's matrices at full
    speed; ``first``: the simulation's first tick (no perturbation, as in the hook);
    ``contact``: the controller's on the last tick; ``x``: the TCP [m]. Returns 1, with nothing
    changed, when the coupling would act (that tick is the hooks'), else 0, or 2 when the
    commanded stiffness changed."""
    dt = fl[DF_DT]
    ifz = it[DI_IFZ]
    touched = it[DI_TOUCHED] != 0 or (contact and ifz >= 0)
    off = touched and not contact and (it[DI_FORCE_ON] != 0 or it[DI_LWP] == 0)
    lost = fl[DF_LOST] + dt if off else 0.0
    f_u = 0.0
    lag = fl[DF_LAG]
    if not first and it[DI_MODEL] != 0:
        f_u, lag = perturbation_tick(
            x_des, x, v_des, a_des, k_now, D, Lam, fl[DF_ENV], J, it[DI_NU], frictionloss, viscous,
            qvel, lag, fl[DF_TIP_ON] if contact else fl[DF_TIP_OFF],
        )  # fmt: skip
    C_c = fl[DF_CC]
    if it[DI_COUPLING] != 0:
        C_c = coupling_between(f_u, fl[DF_X], fl[DF_AX], F_SLOW, F_STOP)
    if C_c != 0.0:
        return 1
    ax, xph, tau = fl[DF_AX], fl[DF_X], fl[DF_TAU]
    s = min(max(1.0 - C_c / (ax * max(xph, 1e-300)), 0.0), 1.0)
    ip = it[DI_IP]
    # element by element, the operations of the hook's array expressions (no temporaries)
    vp0, vp1, vp2 = z[ip] / tau, z[ip + 1] / tau, z[ip + 2] / tau  # the nominal velocity before
    if s > 0.005:  # DMPRunner.step, in place
        x_new = phase_toward(xph, C_c, ax, fl[DF_DECAY])
        transform_into(Phi, Gam, y, z, u, y, z)
        fl[DF_X] = x_new
        fl[DF_TPHASE] += dt * s
    for i, vp in ((0, vp0), (1, vp1), (2, vp2)):
        vn = z[ip + i] / tau
        v_des[i] = s * vn
        a_des[i] = s * (vn - vp) / dt
        x_des[i] = y[ip + i]
    iq = it[DI_QW]
    sub = it[DI_QSUB]
    if sub > 0:  # the orientation primitive, its clock slowed as the phase (QuatRunner.step)
        fl[DF_QT] = _runner_kernel(qq, qeta, fl[DF_QT], qmodel, s * dt / sub, sub if s > 0 else 0)
        mjc.mju_quat2Mat(R_des.ctypes, qq.ctypes)
    elif iq >= 0:  # the orientation from the DMP's quaternion components, renormalized
        q = np.empty(4)
        for j in range(4):
            q[j] = y[it[DI_QW + j]]
        q = q / np.sqrt(blas.dot(q, q))
        mjc.mju_quat2Mat(R_des.ctypes, q.ctypes)
    force_on = it[DI_FORCE_ON] != 0
    if ifz >= 0:
        force_on = presses(y[ifz], force_on)
    changed = False
    for i in range(6):  # k: k_base with z at 0 under force; f: the force commanded in z
        ki = 0.0 if force_on and i == 2 else k_base[i]
        changed |= ki != k_now[i]
        k_out[i] = ki
        k_now[i] = ki
        f_out[i] = -y[ifz] if force_on and i == 2 else 0.0
    fl[DF_LAG], fl[DF_FU], fl[DF_CC], fl[DF_LOST] = lag, f_u, C_c, lost
    it[DI_TOUCHED], it[DI_FORCE_ON] = touched, force_on
    return 2 if changed else 0


_NO_QUAT = (
    np.zeros(4),
    np.zeros(4),
    (np.zeros(4), np.zeros((1, 3)), np.zeros(1), np.zeros(1), 0.0, 0.0, 0.0, 0.0, 1.0),
)


@numba.njit(cache=True)
def presses(f_z: float, on: bool) -> bool:
    """Hybrid z switch with hysteresis: is z force-controlled for the learned ``f_z`` [N]?

    ``f_z`` is the environment's force on the tool along world z (F/T convention): positive when
    the surface below pushes back, i.e. when the tool presses onto it. Only such a force can be
    reproduced by pushing (``f_des = -f_z``, down); a negative ``f_z`` (a pull off the surface, as
    a demonstrator's hand lifting the tool leaves in the recording) would lift the tool with zero
    z stiffness, so it is never force-controlled. On from ``FORCE_THRESHOLD``, off below
    ``FORCE_RELEASE``.
    """
    return f_z > FORCE_RELEASE if on else f_z >= FORCE_THRESHOLD


def open_loop(model_path: Path, out: Path, command: str = "iakt replay --open-loop") -> dict[str, Any]:
    dmp, obj = load_model(model_path)
    t, Y, x = rollout(dmp)
    qdmp = load_quat_block(obj, dmp, model_path)
    if qdmp is not None:  # the orientation comes from the quaternion DMP
        _, Q = rollout_quat(qdmp, dmp.dt, float(t[-1]))
        dmp = replace(dmp, dims=(*dmp.dims, "qw", "qx", "qy", "qz"))
        Y = np.hstack([Y, Q[: len(t)]])
    demo = Demo(str(model_path), t, list(dmp.dims) + ["phase"], np.column_stack([Y, x]), {}, "model")
    suffix = out.suffix.lower()
    if suffix == ".csv":
        write_csv(out, demo)
    elif suffix == ".mcap":
        cols = list(dmp.dims)
        P = np.column_stack([Y[:, cols.index(c)] if c in cols else np.zeros(len(t)) for c in "xyz"])
        parts = [P]
        names = ["x", "y", "z"]
        if "qw" in cols:
            parts.append(Y[:, [cols.index(c) for c in ("qw", "qx", "qy", "qz")]])
            names += ["qw", "qx", "qy", "qz"]
        if "fz" in cols:
            parts.append(np.column_stack([np.zeros(len(t)), np.zeros(len(t)), Y[:, cols.index("fz")]]))
            names += ["fx", "fy", "fz"]
        write_demo_mcap(
            out,
            Demo(str(model_path), t, names, np.hstack(parts), {}, "model"),
            {
                "version": __version__,
                "command": command,
                "model": str(model_path),
                "open_loop": "true",
            },
        )
    else:
        raise UsageError(f"--out must end in .csv or .mcap, got {out.name!r}")
    return {"samples": len(t), "duration": float(t[-1]), "out": str(out)}


@dataclass(frozen=True)
class ReplayResult:
    """A finished reenactment: the log ``out``; its ``duration`` [s] and when the phase ran out
    (``phase_end_s``); the share of control ticks with the phase coupling on
    (``coupling_fraction``); the tracking error of the tip against the DMP's desired point
    (``tracking_rmse_mm``, ``tracking_max_mm``); the share of ticks the controller saw contact;
    and the task's own metrics (:meth:`iakt_cli.tasks.base.Task.metrics`, e.g. the square's
    template distance and coverage)."""

    out: str
    duration: float
    phase_end_s: float
    coupling_fraction: float
    tracking_rmse_mm: float
    tracking_max_mm: float
    contact_fraction: float
    task_metrics: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """Flat, as the summaries and ``iakt replay``'s table show it."""
        head = {k: getattr(self, k) for k in ("out", "duration", "phase_end_s", "coupling_fraction")}
        track = {"tracking_rmse_mm": self.tracking_rmse_mm, "tracking_max_mm": self.tracking_max_mm}
        return {**head, **track, **self.task_metrics, "contact_fraction": self.contact_fraction}


def replay(
    cfg: ReplayConfig,
    out: Path,
    *,
    task: Task | None = None,
    metadata: dict[str, Any] | None = None,
    command: str = "iakt replay",
    compiled: bool = True,
) -> ReplayResult:
    """Reenact ``cfg.model`` on the simulated robot into the log ``out`` (.mcap).

    ``metadata`` is added to the log's ``iakt`` record (e.g. the teach run it replicates).
    ``task``: an instance of ``cfg.task`` to work on (e.g. a planing task on a plank of a given
    seed, whose final state the caller reads); by default a fresh one of the registered name
    (unknown names: one line listing the registered tasks). ``compiled``: run the ticks through
    the compiled loop where it applies (:mod:`iakt_cli.experiments.tickloop`; False: the hooks
    every tick; the same bytes)."""
    model_path, stiffness, fixed_orientation = cfg.model, cfg.stiffness, cfg.fixed_orientation
    rate, seed, settle = cfg.rate, cfg.seed, cfg.settle
    the_task = make_task(cfg.task) if task is None else task
    if the_task.name != cfg.task:
        raise UsageError(f"replay: the task given is {the_task.name!r} but the config names {cfg.task!r}")
    if out.suffix.lower() != ".mcap":
        raise UsageError(f"--out must end in .mcap for a simulated replay, got {out.name!r}")
    dmp, obj = load_model(model_path)
    taught_on = obj.get("task")
    if isinstance(taught_on, str) and taught_on != cfg.task:
        raise UsageError(
            f"{model_path}: the model was taught on task {taught_on!r} (its demonstrations' logs), "
            f"not {cfg.task!r}: replay it with --task {taught_on}"
        )
    joint_friction_fraction = cfg.joint_friction_fraction
    if joint_friction_fraction is None:  # the robot the model's demonstrations were taught on
        robot = obj.get("robot")
        taught = robot.get("joint_friction_fraction") if isinstance(robot, dict) else None
        joint_friction_fraction = (
            RESIDUAL_FRACTION
            if taught is None
            else check_joint_friction(taught, f"{model_path}: robot.joint_friction_fraction")
        )
    for c in ("x", "y", "z"):
        if c not in dmp.dims:
            raise UsageError(f"{model_path}: the model holds no {c!r} dimension; replay needs x, y, z")
    start = dmp.y0[[list(dmp.dims).index(c) for c in "xyz"]]
    cell = make_workcell(the_task, 0.0, "tool", start, friction_fraction=joint_friction_fraction)
    dt = 1.0 / rate
    q0 = cell.q_start
    # the task names its axes in the world frame (planing: the plank along x is longitudinal)
    rot = getattr(the_task, "rot_stiffness", ROT_STIFFNESS)
    k_start = DMPHook.stiffness(stiffness, fixed_orientation, rot)
    check_impedance_rate(k_start, cell.inertia_at(q0), D_C, dt)  # before any file is written
    ctrl = controller_for(cell, ControllerConfig(mode="impedance", control_period=dt), 0.0)
    rng = np.random.default_rng(seed)
    robot = RobotHook(cell, ctrl, FTSensor(cell.scene.model, cell.scene.tool, rng))
    quat = load_quat_block(obj, dmp, model_path)
    dh = DMPHook(
        dmp,
        robot,
        dt,
        stiffness,
        fixed_orientation,
        quat=quat,
        rot_stiffness=rot,
        lost_while_pressing=the_task.lifts_between_strokes,
        f_tip=the_task.expected_tip_force,
    )
    rec = Recorder()
    md = {
        "version": __version__,
        "command": command,
        "mode": "replay",
        **cell.task.metadata(),
        "seed": seed,
        "model": str(model_path),
        "stiffness": stiffness,
        "fixed_orientation": fixed_orientation,
        "control_rate": rate,
        "config": {**cfg.to_dict(), "joint_friction_fraction": joint_friction_fraction},
    }
    if obj.get("template"):
        md["template"] = obj["template"]
    md.update(metadata or {})
    log = McapLog(out, md, extra_topics=cell.task.extra_topics)
    lh = LogHook(cell, log, robot, None, "replay", 50.0, rec)
    dims = "[" + ",".join(f'"{c}"' for c in dmp.dims) + "]"
    lh.extra = lambda sim, lg: lg.dmp(sim.t_ns, dh.runner.x, dh.y, dims, dh.C_c)
    track: list[float] = []
    lh2 = _TrackHook(robot, track)
    th = TaskHook(cell.task, rng)
    sim = Simulation(cell.scene.model, dt, [th, dh, robot, lh, lh2])
    sim.reset(q0)
    # run until the DMP's own clock has covered tau (a held phase delays the end), plus the
    # settle time; at most 3 tau in all
    cap = 3.0 * dmp.tau + settle
    rule = EndRule(END_PHASE, dmp.tau, settle, CONTACT_LOST_MAX)
    failure: list[str] = []
    n_coupled = [0]

    def finished(s: Simulation) -> bool:
        n_coupled[0] += dh.C_c > 0.0
        if rule.done_at is None and dh.runner.t_phase >= dmp.tau:
            rule.done_at = s.t
        reason = cell.task.status(s)
        if reason is not None:
            failure.append(reason)
            return True
        if dh.lost_for > CONTACT_LOST_MAX:
            pressing = " while the learned force pressed" if dh.lost_while_pressing else ""
            failure.append(
                f"the tool left the surface for more than {CONTACT_LOST_MAX:g} s after touching it{pressing} "
                f"(t = {s.t:.2f} s, phase at {dh.runner.t_phase / dmp.tau:.0%} of tau): it left the task"
            )
            return True
        return rule.done_at is not None and s.t >= rule.done_at + settle

    def fast(s: Simulation) -> Any:
        """The compiled loop for these hooks (iakt_cli.experiments.tickloop), where it applies."""
        from iakt_cli.experiments.tickloop import compiled_for

        return compiled_for(
            s,
            cell.task,
            robot,
            None,
            lh,
            driver=dh,
            end=rule,
            track=track,
            dmp_dims=dims,
            covers=(th, dh, lh2),
            asks_status=True,
        )

    try:
        sim.run(cap, until=finished, compiled=fast if compiled else None)
    except BaseException as exc:
        # as a demonstration's log says it (experiments/teach.py): a fault's own message, an
        # interruption's signal, another exception by its class and message
        log.close(False, str(exc) if isinstance(exc, SimulationFault) else stop_reason(exc), sim.t)
        raise
    if not failure and rule.done_at is None:
        failure.append(
            f"the phase did not reach its end: {dh.runner.t_phase / dmp.tau:.0%} of tau "
            f"({dh.runner.t_phase:.2f} of {dmp.tau:.2f} s) when the time cap of {cap:.2f} s "
            f"(3 tau + settle) ran out"
        )
    if failure:
        path = log.close(False, failure[0], sim.t)
        raise RunFailed(f"replay failed: {failure[0]}; log marked incomplete: {path}")
    path = log.close(True)
    contact = np.array(rec.contact, dtype=bool)
    tr = np.array(track)
    assert rule.done_at is not None  # else the failure above
    return ReplayResult(
        out=str(path),
        duration=float(rec.t[-1]),
        phase_end_s=float(rule.done_at),
        coupling_fraction=n_coupled[0] / max(sim.tick, 1),
        tracking_rmse_mm=float(np.sqrt(np.mean(tr**2)) * 1e3),
        tracking_max_mm=float(tr.max() * 1e3),
        contact_fraction=float(contact.mean()),
        task_metrics=cell.task.metrics(np.array(rec.t), np.array(rec.tip), np.array(rec.working, dtype=bool)),
    )


class _TrackHook(Hook):
    def __init__(self, robot: RobotHook, out: list[float]) -> None:
        self.robot, self.out = robot, out

    def after_step(self, sim: Simulation) -> None:
        c = self.robot.ctrl
        self.out.append(float(np.linalg.norm(c.x_des - sim.data.site_xpos[c.site])))
