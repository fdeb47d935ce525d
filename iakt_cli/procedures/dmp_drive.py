"""A learned DMP driving the Cartesian impedance controller, one step per control tick: the
hook (:class:`DMPHook`: desired pose, stiffness, hybrid z force, the phase coupling) and the
compiled form of its free-phase tick (:func:`free_tick`, for the compiled tick loop,
:mod:`iakt_cli.procedures.tickloop`), on the same state. Used by ``iakt replay``
(:mod:`iakt_cli.procedures.replay`, which describes the rules) and by IAKT's assisted
demonstrations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numba
import numpy as np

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
from iakt_cli.dmp import DMP, DMPRunner, phase_toward, transform_into
from iakt_cli.dmp_quat import QuatDMP, QuatRunner, _runner_kernel
from iakt_cli.procedures.workcell import RobotHook
from iakt_cli.robot import blas, mjc
from iakt_cli.sim import Hook, Simulation

FORCE_THRESHOLD = 1.0  # [N] the LWR4+ exerts forces to about 1-3 N (paper B): below is "no force"
# [N] back to position control below half the threshold (est.): 8 x the F/T noise SD (0.06 N),
# so neither the noise nor the DMP's ripple around 1 N toggles the z mode every tick
FORCE_RELEASE = 0.5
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

    # --- the compiled loop's view of this hook (iakt_cli.procedures.tickloop) --------------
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
