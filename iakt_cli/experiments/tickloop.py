"""The workcell's hooks as one compiled loop over a run of control ticks.

:class:`CompiledTicks` does, tick for tick, what :class:`~iakt_cli.experiments.workcell.TaskHook`,
:class:`~iakt_cli.experiments.workcell.HandHook`, :class:`~iakt_cli.experiments.workcell.RobotHook`
and :class:`~iakt_cli.experiments.workcell.LogHook` do through Python, with the same compiled
steps (the hand's, the F/T read, the controller's) called from one kernel, :func:`_ticks`, that
also calls MuJoCo (``mj_step1``, ``mj_step2``, ``mj_step``) and the task's compiled part
(:mod:`iakt_cli.compiled`). The numbers are the same bit for bit (tests/test_tickloop.py compares
the logs byte for byte).

A run of ticks ends where Python has work to do: before the controller's operational inertia is
refreshed (every ``lambda_every`` ticks; NumPy's ``inv`` rounds differently from compiled code),
at a fault, or at the run's end. The random numbers of the run's ticks (the hand's motor noise
and the F/T noise, in the order the hooks draw them) are drawn beforehand in one call; a run cut
short by a fault gives the stream back to where the hooks would have left it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from iakt_cli.compiled import (
    AFTER,
    BEFORE,
    CONTACT,
    IO_CONTACT,
    IO_F,
    IO_LOG,
    IO_SIZE,
    IO_VISIBLE,
    IO_WORKING,
    IO_X,
    call_part,
)
from iakt_cli.controller import _control_step, inertia_sqrt
from iakt_cli.experiments.workcell import _apply_hand, _tip_motion
from iakt_cli.human.hand import _hand_step
from iakt_cli.robot import blas, mjc
from iakt_cli.robot.ft import _read_kernel
from iakt_cli.rotations import mat_to_quat
from iakt_cli.sim import _tick_checks

if TYPE_CHECKING:
    from iakt_cli.experiments.workcell import HandHook, LogHook, RobotHook
    from iakt_cli.sim import Simulation
    from iakt_cli.tasks.base import Task, TickPart

RUN = 100  # ticks per kernel call at most (with the inertia refreshed inside)

# the int64 settings of _ticks (``iv``), by index
(
    I_TCP, I_HAND_BODY, I_FT_SITE, I_ADR_F, I_ADR_T, I_TOOL, I_NSUB, I_TF_EVERY, I_TICK0, I_LOG,
    I_ACTIVE, I_FT_NOISE, I_FREE, I_VTD, I_HOLD, I_USE_HAND, I_IMPEDANCE, I_CODE_GROUP,
    I_CODE_TASK, I_CODE_TF, I_NLOG, I_KIND, I_HAS_PRESS, I_FOLLOW, I_PER, I_INSIDE, I_N, I_EVERY,
    I_NCTRL,
) = range(29)  # fmt: skip


@numba.njit(cache=True)
def _ticks(
    mp: int,
    dp: int,
    iv: NDArray[np.int64],
    fv: NDArray[np.float64],
    dat: tuple[Any, ...],
    ctl: tuple[Any, ...],
    hnd: tuple[Any, ...],
    ft: tuple[Any, ...],
    part: tuple[Any, ...],
    chk: tuple[Any, ...],
    tf_ids: NDArray[np.int64],
    xi: NDArray[np.float64],
    rec: NDArray[np.float64],
    vals: NDArray[np.float64],
    codes: NDArray[np.int64],
) -> tuple[int, int, int, int, float, int, int, int]:  # pragma: no cover
    """Up to ``iv[I_N]`` control ticks; with ``iv[I_INSIDE]`` each from ``mj_step1`` and the
    controller's inertia refreshed at every ``iv[I_EVERY]``-th controller step (counted from
    ``iv[I_NCTRL]``) into ``lam_sqrt``, else the first tick's ``mj_step1`` and refresh done. ``fv`` =
    (control period, physics step, the time at the start [s], hand m_hat [kg]); ``fv[2]`` is left
    at the time reached (MuJoCo's own sum of physics steps, checked against ``d.time``). Per tick
    ``xi[i]``: the hand's 3 normals (if active) then the F/T's 6 (with noise). Writes a
    :class:`~iakt_cli.experiments.workcell.Recorder` row per tick into ``rec`` and, with a log,
    the messages' values into ``vals`` and their (template code, time [ns]) into ``codes``.

    Returns (ticks done, fault, jv, js, the last tick's start time [s], values written, codes
    written, messages written): fault as :func:`iakt_cli.sim._tick_checks` (the faulting tick is
    counted, nothing of it is recorded or logged)."""
    site_xpos, site_xmat, xpos, xquat, xfrc, qpos, qvel, ctrl, sensordata, qfrc_bias = dat
    (
        J,
        Jh,
        lam_sqrt,
        X,
        x_des0,
        R_des,
        k0,
        f_des,
        F_filt,
        cpar,
        w_hand,
        hi,
        k_out,
        D_out,
        f_out,
        tau,
        qR,
        x_imp,
    ) = ctl
    (knots, t_start, t_end, press_start, press_end, hpar, clock, seen, seen_ok, c, noise, acc, hst,
     hist, handF, Jp, v_prev, support) = hnd  # fmt: skip
    g, com, sd, m_tool = ft
    addr, ip, fpp, io = part
    (max_speed, warnings, bad, bad0, safety, n_arm, vel_limit, over, tau_max, sat, period,
     vel_persist, sat_persist) = chk  # fmt: skip
    tcp = iv[I_TCP]
    hb = iv[I_HAND_BODY]
    fts = iv[I_FT_SITE]
    n_sub = iv[I_NSUB]
    n_log = iv[I_NLOG]
    has_log = iv[I_LOG] != 0
    active = iv[I_ACTIVE] != 0
    off_ft = 3 if active else 0
    dt, step, t, m_hat = fv[0], fv[1], fv[2], fv[3]
    tick = iv[I_TICK0]
    inside = iv[I_INSIDE] != 0
    every = iv[I_EVERY]
    nctrl = iv[I_NCTRL]
    nvv = 0
    nc = 0
    nmsg = 0
    t_tick = t
    for i in range(iv[I_N]):
        if i > 0 or inside:
            mjc.mj_step1(mp, dp)
        if inside and nctrl % every == 0:  # CartesianImpedance.refresh
            lam_sqrt[:, :] = inertia_sqrt(mp, dp, tcp, J, X)
        nctrl += 1
        t_tick = t
        call_part(addr, BEFORE, mp, dp, ip.ctypes, fpp.ctypes, io.ctypes)
        # the hand (HandHook)
        v, a = _tip_motion(mp, dp, tcp, Jp, qvel, v_prev, dt)
        v_prev[:] = v
        if active:
            _hand_step(
                iv[I_KIND], knots, t_start, t_end, press_start, press_end, iv[I_HAS_PRESS] != 0,
                iv[I_FOLLOW] != 0, t, site_xpos[tcp], v, a, io[IO_VISIBLE] != 0.0, xi[i, :3], hpar,
                m_hat, clock, seen, seen_ok, c, noise, acc, hst, hist, handF,
            )  # fmt: skip
        else:
            handF[:] = 0.0
        _apply_hand(xfrc, hb, handF, support)
        # the robot (RobotHook): F/T, the task's contact detector, the controller
        x = site_xpos[tcp]
        xs = xi[i, off_ft : off_ft + 6] if iv[I_FT_NOISE] != 0 else sd
        F_ext, F_tcp = _read_kernel(
            sensordata, iv[I_ADR_F], iv[I_ADR_T], site_xmat[fts], m_tool, g, com, sd, xs,
            iv[I_FT_NOISE] != 0, site_xpos[fts], x,
        )  # fmt: skip
        io[IO_X : IO_X + 3] = x
        io[IO_F : IO_F + 6] = F_ext
        call_part(addr, CONTACT, mp, dp, ip.ctypes, fpp.ctypes, io.ctypes)
        contact = io[IO_CONTACT] != 0.0
        _control_step(
            mp, dp, tcp, hb, J, Jh, qvel, site_xpos[tcp], site_xmat[tcp], x_des0, R_des, k0,
            lam_sqrt, f_des, F_filt, F_tcp, cpar, iv[I_FREE] != 0, iv[I_VTD] != 0,
            iv[I_HOLD] != 0 and contact, qfrc_bias, w_hand, iv[I_USE_HAND] != 0, hi, k_out, D_out,
            f_out, tau,
        )  # fmt: skip
        ctrl[:] = tau
        mjc.mj_step2(mp, dp)
        t = t + step
        for _ in range(n_sub - 1):
            mjc.mj_step(mp, dp)
            t = t + step
        tick += 1
        fault, jv, js = _tick_checks(
            qvel, max_speed, warnings, bad, bad0, safety, ctrl, n_arm, vel_limit, over, tau_max,
            sat, period, vel_persist, sat_persist,
        )  # fmt: skip
        if fault != 0:
            fv[2] = t
            return i + 1, fault, jv, js, t_tick, nvv, nc, nmsg
        call_part(addr, AFTER, mp, dp, ip.ctypes, fpp.ctypes, io.ctypes)
        # the log (LogHook)
        r = rec[i]
        r[0] = t
        r[1:4] = site_xpos[tcp]
        r[4] = 1.0 if contact else 0.0
        r[5] = 1.0 if io[IO_WORKING] != 0.0 else 0.0
        r[6:9] = handF[:3]
        r[9:15] = F_ext
        if not has_log:
            continue
        tn = np.int64(np.rint(t * 1e9))
        codes[nc, 0] = iv[I_CODE_GROUP]
        codes[nc, 1] = tn
        codes[nc + 1, 0] = iv[I_CODE_TASK]
        codes[nc + 1, 1] = tn
        nc += 2
        nmsg += 7
        p = nvv
        vals[p : p + 3] = site_xpos[tcp]
        vals[p + 3 : p + 7] = xquat[iv[I_TOOL]]
        vals[p + 7 : p + 10] = x_imp if iv[I_IMPEDANCE] != 0 else site_xpos[tcp]
        vals[p + 10 : p + 14] = qR
        vals[p + 14 : p + 20] = F_ext
        vals[p + 20 : p + 26] = handF
        p += 26
        for src in (qpos, qvel, tau, k_out, D_out, f_out):
            vals[p : p + src.size] = src
            p += src.size
        vals[p] = 1.0 if contact else 0.0
        p += 1
        vals[p : p + n_log] = io[IO_LOG : IO_LOG + n_log]
        p += n_log
        if tick % iv[I_TF_EVERY] == 0:
            codes[nc, 0] = iv[I_CODE_TF]
            codes[nc, 1] = tn
            nc += 1
            nmsg += 1
            for b in tf_ids:
                vals[p : p + 3] = xpos[b]
                vals[p + 3 : p + 7] = xquat[b]
                p += 7
        nvv = p
    fv[2] = t
    return iv[I_N], 0, 0, 0, t_tick, nvv, nc, nmsg


def _draws(rng: np.random.Generator | None, n: int, k: int) -> tuple[Any, NDArray[np.float64]]:
    """The state of ``rng`` (to give draws back) and ``n x k`` standard normals from it, in the
    order of ``n`` calls ``rng.standard_normal(k)``."""
    if rng is None or k == 0:
        return None, np.zeros((n, k))
    state = rng.bit_generator.state
    return state, rng.standard_normal(n * k).reshape(n, k)


def _give_back(rng: np.random.Generator | None, state: Any, n: int, k: int) -> None:
    """Leave ``rng`` as ``n`` calls ``rng.standard_normal(k)`` from ``state`` leave it."""
    if rng is not None and state is not None:
        rng.bit_generator.state = state
        rng.standard_normal(n * k)


class CompiledTicks:
    """The compiled form of one demonstration's hooks (module docstring), bound to ``sim``'s
    data after the hooks' ``initialize``: :meth:`span` ticks at a time through :meth:`run`."""

    def __init__(
        self, sim: Simulation, task: Task, part: TickPart, robot: RobotHook, hh: HandHook, lh: LogHook
    ) -> None:
        m, d = sim.model, sim.data
        self.sim, self.task, self.part, self.robot, self.hh, self.lh = sim, task, part, robot, hh, lh
        ctrl, ft, hand = robot.ctrl, robot.ft, hh.hand
        cell = robot.cell
        assert hand.plan is not None
        self.every = ctrl.cfg.lambda_every
        # the inertia refreshed inside the kernel where NumPy's BLAS is at hand (runs of up to
        # RUN ticks); else by Python before every run (runs up to the next refresh)
        self.inside = blas.AVAILABLE
        self.max_run = RUN if self.inside else self.every
        self.lam = np.zeros((6, 6))
        self.ft_noise = bool(ft.noise and ft.rng is not None)
        self.active = bool(hh.active)
        self.shared = self.active and self.ft_noise and hand.rng is ft.rng
        ps, pe, has = hand._press
        plan = hand.plan
        log = lh.log
        iv = np.zeros(29, dtype=np.int64)
        iv[I_TCP], iv[I_HAND_BODY], iv[I_FT_SITE] = cell.tcp, cell.hand_body, ft.site
        iv[I_ADR_F], iv[I_ADR_T], iv[I_TOOL] = ft.adr_f, ft.adr_t, lh.tool_body
        iv[I_NSUB], iv[I_TF_EVERY] = sim.n_sub, lh.tf_every
        iv[I_LOG], iv[I_ACTIVE], iv[I_FT_NOISE] = log is not None, self.active, self.ft_noise
        iv[I_FREE], iv[I_VTD] = ctrl._free, ctrl._vtd
        iv[I_HOLD] = ctrl._vtd_hold and ctrl.contact_z is not None
        iv[I_USE_HAND], iv[I_IMPEDANCE] = ctrl._use_hand, ctrl.cfg.mode == "impedance"
        iv[I_NLOG], iv[I_KIND], iv[I_HAS_PRESS], iv[I_FOLLOW] = part.n_log, plan.kind_code, has, hand.follow
        iv[I_PER] = 3 * self.active + 6 * self.ft_noise
        iv[I_INSIDE], iv[I_EVERY] = self.inside, self.every
        self.iv = iv
        self.fv = np.array([sim.control_period, float(m.opt.timestep), 0.0, hand.m_hat])
        self.dat = (
            d.site_xpos, d.site_xmat, d.xpos, d.xquat, d.xfrc_applied, d.qpos, d.qvel, d.ctrl,
            d.sensordata, d.qfrc_bias,
        )  # fmt: skip
        self.handF = np.zeros(6)
        self.hnd0 = (plan.knots, plan.t_start, plan.t_end, ps, pe, hand._par)
        self.ft_args = (ft.g, ft.com_local, ft._sd, float(ft.m_tool))
        self.io = np.zeros(IO_SIZE)
        self.part_args = (part.address, part.ints, part.floats, self.io)
        self.tf_ids = np.array(lh.tf_ids, dtype=np.int64)
        n = self.max_run
        self.rec = np.empty((n, 15))
        per_tick = 0
        if log is not None:
            code = lh.row_group(log, d)
            iv[I_CODE_GROUP] = code
            iv[I_CODE_TASK] = log.template_code(part.log_key)
            iv[I_CODE_TF] = log.template_code(lh.tf_key())
            per_tick = log.group_values(code) + part.n_log + 7 * len(self.tf_ids)
            expect = 26 + m.nq + 2 * m.nv + 19
            if log.group_values(code) != expect:
                raise RuntimeError(
                    f"the log row takes {log.group_values(code)} values, the loop writes {expect}"
                )
        self.vals = np.empty(max(1, n * per_tick))
        self.codes = np.empty((3 * n, 2), dtype=np.int64)

    def span(self, remaining: int) -> int:
        """Ticks in the next run: at most ``RUN``, or up to the controller's next inertia
        refresh where Python does it."""
        if self.inside:
            return min(remaining, self.max_run)
        return min(remaining, self.every - self.robot.ctrl._n % self.every)

    def run(self, n: int, checks: tuple[Any, ...]) -> tuple[int, int, int, int, float]:
        """``n`` ticks (at most :meth:`span`); ``checks``: the kernel's arguments of
        :func:`iakt_cli.sim._tick_checks` after ``qvel`` and without ``ctrl``. Returns (ticks
        done, fault, jv, js, the last tick's start time [s])."""
        sim, robot, hh, lh = self.sim, self.robot, self.hh, self.lh
        m, d = sim.model, sim.data
        ctrl, ft, hand = robot.ctrl, robot.ft, hh.hand
        n0 = ctrl._n
        if not self.inside:
            mujoco.mj_step1(m, d)
            ctrl.refresh(d)
        lam = self.lam
        lam[:] = ctrl.lam_sqrt
        st = ctrl.state
        k0 = ctrl._k_cfg if ctrl.k_override is None else ctrl.k_override
        ctl = (
            ctrl.J, ctrl.Jh, lam, ctrl._X, ctrl.x_des, ctrl.R_des, k0, ctrl.f_des, ctrl.F_filt,
            ctrl._par, ctrl._w_hand, ctrl._hi, st.stiffness, st.damping, st.f_fwd, ctrl.tau,
            mat_to_quat(ctrl.R_des), ctrl.x_des,
        )  # fmt: skip
        hnd = (
            *self.hnd0, hand._clock, hand._seen, hand._seen_ok, hand.c, hand._noise, hand._acc,
            hand._st, hand._ist, self.handF, hh._Jp, hh._v_prev, hh.support,
        )  # fmt: skip
        self.iv[I_N], self.iv[I_TICK0], self.iv[I_NCTRL] = n, sim.tick, n0
        self.fv[2] = float(d.time)
        if self.shared:
            s_h, xi = _draws(hand.rng, n, 9)
            s_f = None
        else:
            s_h, xh = _draws(hand.rng if self.active else None, n, 3 if self.active else 0)
            s_f, xf = _draws(ft.rng if self.ft_noise else None, n, 6 if self.ft_noise else 0)
            xi = np.ascontiguousarray(np.concatenate([xh, xf], axis=1)) if n else np.zeros((0, 9))
        mp, dp = mjc.pointers(m, d)
        done, fault, jv, js, t_tick, nv, nc, nmsg = _ticks(
            mp, dp, self.iv, self.fv, self.dat, ctl, hnd, self.ft_args, self.part_args, checks,
            self.tf_ids, xi, self.rec, self.vals, self.codes,
        )  # fmt: skip
        if done < n:  # the draws of the ticks not run go back to the stream
            if self.shared:
                _give_back(hand.rng, s_h, done, 9)
            else:
                _give_back(hand.rng if self.active else None, s_h, done, 3)
                _give_back(ft.rng if self.ft_noise else None, s_f, done, 6)
        ctrl._n += done
        if self.inside and done and (n0 + done - 1) // self.every * self.every >= n0:
            ctrl.lam_sqrt = lam.copy()  # refreshed in the run: a new array, as refresh() makes
        st.contact = bool(self.io[IO_CONTACT] != 0.0)
        robot.F_ext = self.io[IO_F : IO_F + 6].copy()
        robot.tau = ctrl.tau
        hh.F = self.handF.copy()
        self.part.sync()
        if float(d.time) != self.fv[2]:
            raise RuntimeError(
                f"the compiled loop's clock {self.fv[2]!r} s is not MuJoCo's {float(d.time)!r} s"
            )
        lh.rec.extend(self.rec[: done - 1 if fault else done])
        if lh.log is not None and nc:
            lh.log.rows(self.codes[:nc], self.vals[:nv], nmsg)
        return done, fault, jv, js, t_tick
