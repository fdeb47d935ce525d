"""The simulated hand: a spring-damper towards an intended plan, riding on the tool.

Force applied at the grasp point each control step (world frame) [N]::

    F_h = K (p_plan + c - p) + B (v_plan - v) + m_hat a_plan + P (1 + e / |P|) + n

- ``K, B``: hand endpoint stiffness and damping (``B = 0.05 s K``), the same on every axis.
- ``p_plan``: the task's plan (:meth:`iakt_cli.tasks.base.Task.plan`), on the surface where the
  task works (the paper), so the z spring holds the tool down there.
- ``m_hat a_plan``: feedforward from the demonstrator's internal model of the felt inertia;
  ``m_hat`` is adapted after every repetition from what the hand felt (least-squares ratio of
  applied force to the tool acceleration it sensed, low-passed at the noise bandwidth), so the
  internal model improves.
- ``P``: the pressing wrench the plan intends (the marker pressed with ``F_press``); ``e``: the
  extra press of a person who sees the result fail. The person sees the task's visible result
  (a line appearing) ``visual_delay`` late; while they intend to press and see no result they
  press harder (``PRESS_RAISE_RATE``, up to ``PRESS_EXTRA_MAX``), and relax back
  (``PRESS_RELAX_TIME``) once it appears.
- ``c``: delayed visual correction. The hand sees the tip ``visual_delay`` late; its deviation
  from the line the stroke under way aims at (:meth:`Plan.aim`: that side of the square, so a tip
  left short of a corner is off the next side and is pulled to it) beyond a dead-band is integrated with
  ``correction_gain`` into an offset of the target. The offset belongs to the line being drawn:
  it starts from zero on every stroke (an offset learned on one side of the square would push
  the opposite side the wrong way).
- ``n``: signal-dependent motor noise, SD ``cv |F| + floor``, band-limited (first-order, 5 Hz).
- The hand's own weight is carried by the human (an upward force ``-m_h g`` on the hand body);
  its inertia rides with the tool.

When the robot moves on its own (an assisted IAKT demonstration) the person keeps their own
timing plan but goes with the robot: they feel the robot's pull as the force their own hand
exerts on the tool (the only signal a person has; nothing of the controller's state is read).
Their plan's clock runs at ``1 + f_t / F_FOLLOW`` (at least ``FOLLOW_RATE_MIN``, at most
``FOLLOW_RATE_MAX``)
where ``f_t`` is the component of the hand's force on the tool *against* the intended stroke
direction: a robot pulling ahead makes them hurry, a robot lagging or pulling back slows them,
but a person does not wait for the robot indefinitely: their own pace never drops below
``FOLLOW_RATE_MIN`` of the plan's. No inertial
feedforward is used then.

Nothing here knows the outcome: what is drawn is what this force and the robot produce.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from iakt_cli.human.plans import Plan, nearest_on_polyline
from iakt_cli.human.profiles import HumanParams

NOISE_BANDWIDTH = 5.0  # [Hz] motor noise is low-frequency (est.; Jones et al. 2002)
# An assisted demonstration is over when the tool is back within this distance of the end point
# (est.: about the 4 mm marker tip) and the person's plan has run its course.
END_TOLERANCE = 0.003  # [m]
# ... or when it has come to rest (below REST_SPEED) within END_REST_DISTANCE of it (est.).
END_REST_DISTANCE, REST_SPEED = 0.015, 0.002  # [m], [m/s]
# A person who sees the marker skip presses harder (PHYSICAL.md, "Drawing with a marker"):
# about 4 N more per second of a missing line (est.: a 2 N press doubles within half a second
# after the visual delay), at most 8 N extra (est.: writers' forces stay below ~10 N), relaxing
# with a 1 s time constant once the line is back (est.).
PRESS_RAISE_RATE = 4.0  # [N/s]
PRESS_EXTRA_MAX = 8.0  # [N]
PRESS_RELAX_TIME = 1.0  # [s]
# Following a robot that moves on its own: 2 N of felt pull along the stroke doubles the
# person's pace (est.: the force of a light guiding touch), at most three times their own pace.
F_FOLLOW = 2.0  # [N]
FOLLOW_RATE_MAX = 3.0
# ... and held back they slow to half their pace at most (est.): a teacher leads; with a floor of 0
# a robot holding its goal while the person is mid-square deadlocked the two (seed 3, 150 N/m).
FOLLOW_RATE_MIN = 0.5


@numba.njit(cache=True)
def _hand_kernel(
    pd: np.ndarray,
    vd: np.ndarray,
    ad: np.ndarray,
    c: np.ndarray,
    press: np.ndarray,
    tip: np.ndarray,
    tip_vel: np.ndarray,
    tip_acc: np.ndarray,
    K: float,
    B: float,
    m_hat: float,
    cv: float,
    floor: float,
    rho: float,
    noise: np.ndarray,
    acc: np.ndarray,
    xi: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, float, float, float]:  # pragma: no cover
    """The force law of the module docstring. Updates ``noise`` and ``acc`` in place; returns
    the force ``(3,)``, the work increment and the internal-model sums ``F.a``, ``a.a``."""
    F = np.empty(3)
    for i in range(3):
        F[i] = K * (pd[i] + c[i] - tip[i]) + B * (vd[i] - tip_vel[i]) + m_hat * ad[i] + press[i]
    s = np.sqrt(1.0 - rho * rho)
    fa = 0.0
    aa = 0.0
    pw = 0.0
    for i in range(3):
        sd = cv * abs(F[i]) + floor
        noise[i] = rho * noise[i] + s * xi[i]
        F[i] += sd * noise[i]
        acc[i] = rho * acc[i] + (1.0 - rho) * tip_acc[i]
        pw += F[i] * tip_vel[i] * dt
    for i in range(2):
        fa += F[i] * acc[i]
        aa += acc[i] * acc[i]
    return F, pw, fa, aa


class SimulatedHand:
    """State of one demonstrator across repetitions; ``force`` is called every control step."""

    def __init__(
        self, params: HumanParams, rng: np.random.Generator, apparent_mass: float, control_dt: float
    ) -> None:
        self.p = params
        self.rng = rng
        self.dt = control_dt
        self.m_hat = params.model_fraction0 * apparent_mass
        self.repetition = 0
        self.plan: Plan | None = None
        self._rho = float(np.exp(-2 * np.pi * NOISE_BANDWIDTH * control_dt))
        self.follow = False  # True: go with a robot that moves on its own (assisted demonstration)
        self.reset_state()

    def reset_state(self) -> None:
        self._clock = 0.0  # the person's plan time [s]
        self._n_delay = max(1, int(round(self.p.visual_delay / self.dt)))
        self._seen = np.zeros((self._n_delay, 3))  # ring buffer of what the eye saw: the tip
        self._seen_ok = np.ones(self._n_delay, dtype=bool)  # ... and whether a result appeared
        self._k = 0
        self.c = np.zeros(3)
        self._stroke = 0
        self._noise = np.zeros(3)
        self._acc = np.zeros(3)  # sensed (low-passed) tool acceleration
        self._fa = 0.0  # sum F.a along the path
        self._aa = 0.0  # sum a.a
        self._F = np.zeros(3)
        self._speed = 0.0
        self.extra_press = 0.0  # [N] pressing added after seeing the result fail
        self.work = 0.0  # mechanical work done by the hand on the tool [J]
        self.work_positive = 0.0

    def use_plan(self, plan: Plan) -> None:
        """Start a repetition with this plan (the task's, see Task.plan)."""
        self.plan = plan
        self.reset_state()

    @property
    def clock(self) -> float:
        """The person's plan time [s] (equal to the simulation time unless following)."""
        return self._clock

    def force(
        self, t: float, tip: np.ndarray, tip_vel: np.ndarray, tip_acc: np.ndarray, visible: bool = True
    ) -> np.ndarray:
        """Hand wrench ``(6,)`` [N, Nm] on the grasp point at time ``t`` (without weight
        support). ``visible``: the task's visible result now (the eye sees it after its delay)."""
        assert self.plan is not None
        p, plan, dt = self.p, self.plan, self.dt
        if self.follow:
            k = plan.stroke(self._clock)
            u = plan.knots[k + 1] - plan.knots[k]
            L = math.sqrt(u[:2].dot(u[:2]))
            f_t = -float(self._F[:2] @ u[:2]) / L if L > 1e-9 else 0.0
            rate = min(max(1.0 + f_t / F_FOLLOW, FOLLOW_RATE_MIN), FOLLOW_RATE_MAX)
            self._clock += rate * dt
            pd, vd, _ = plan.sample(self._clock)
            vd = rate * vd
            ad = np.zeros(3)
            m_hat = 0.0
        else:
            self._clock = t
            pd, vd, ad = plan.sample(t)
            m_hat = self.m_hat
        vxy = tip_vel[:2]
        self._speed = math.sqrt(vxy.dot(vxy))  # np.linalg.norm's own arithmetic, without its checks
        # what the eye sees now happened visual_delay ago
        i = self._k % self._n_delay
        full = self._k >= self._n_delay
        seen = self._seen[i].copy() if full else tip
        seen_ok = bool(self._seen_ok[i]) if full else True
        self._seen[i] = tip
        self._seen_ok[i] = visible
        self._k += 1
        # delayed visual correction of the lateral deviation from the intended path
        stroke = plan.stroke(self._clock)
        if stroke != self._stroke:
            self._stroke = stroke
            self.c[:] = 0.0
        near = nearest_on_polyline(plan.aim(stroke), seen)
        ex, ey = seen[0] - near[0], seen[1] - near[1]
        ne = math.hypot(ex, ey)
        if ne > p.deadband:
            gain = dt * p.correction_gain * (1.0 - p.deadband / ne)
            self.c[0] -= gain * ex
            self.c[1] -= gain * ey
        # pressing, harder while the result is seen to fail
        W = plan.press_at(self._clock)
        W3 = W[:3]
        Pn = math.sqrt(W3.dot(W3))
        if Pn > 0.0 and not seen_ok:
            self.extra_press = min(self.extra_press + PRESS_RAISE_RATE * dt, PRESS_EXTRA_MAX)
        else:
            self.extra_press -= self.extra_press * dt / PRESS_RELAX_TIME
        press = W3 * (1.0 + self.extra_press / Pn) if Pn > 0.0 else W3
        F, pw, fa, aa = _hand_kernel(
            pd,
            vd,
            ad,
            self.c,
            press,
            tip,
            tip_vel,
            tip_acc,
            p.stiffness,
            p.damping_ratio_s * p.stiffness,
            m_hat,
            p.noise_cv,
            p.noise_floor,
            self._rho,
            self._noise,
            self._acc,
            self.rng.standard_normal(3),
            dt,
        )
        self._F = F
        self._fa += fa
        self._aa += aa
        self.work += pw
        self.work_positive += max(pw, 0.0)
        out = np.empty(6)
        out[:3] = F
        out[3:] = W[3:]
        return out

    def at_end(self, tip: np.ndarray) -> bool:
        """The person's plan has run its course and they see the tool at its end point, or come
        to rest close to it: the task is done."""
        assert self.plan is not None
        dist = float(np.linalg.norm((tip - self.plan.knots[-1])[:2]))
        near = dist < END_TOLERANCE or (dist < END_REST_DISTANCE and self._speed < REST_SPEED)
        return self._clock >= self.plan.duration and near

    def end_repetition(self) -> float:
        """Adapt the internal model from what this repetition felt; returns the felt mass.

        Only repetitions where the person drove the tool update the model of its inertia."""
        felt = self._fa / self._aa if self._aa > 1e-12 else self.m_hat
        felt = max(felt, 0.0)
        if not self.follow:
            self.m_hat += self.p.learning_rate * (felt - self.m_hat)
        self.repetition += 1
        return felt
