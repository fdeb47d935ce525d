"""The simulated hand: a spring-damper towards an intended plan, riding on the tool.

Force applied at the grasp point each control step (world frame) [N]::

    F_h = K (p_plan + c - p) + B (v_plan - v) + m_hat a_plan + n       (x, y)
    F_h,z = K (z_surface - F_press / K - z) - B v_z + n_z              (keeps the marker down)

- ``K, B``: hand endpoint stiffness and damping (``B = 0.05 s K``).
- ``m_hat a_plan``: feedforward from the demonstrator's internal model of the felt inertia;
  ``m_hat`` is adapted after every repetition from what the hand felt (least-squares ratio of
  applied force to the tool acceleration it sensed, low-passed at the noise bandwidth), so the
  internal model improves.
- In z the hand is the same spring-damper, aimed ``F_press / K`` below the paper surface: the
  marker is pressed with ``F_press`` when it touches, and pulled back if it lifts.
- ``c``: delayed visual correction. The hand sees the tip ``visual_delay`` late; the lateral
  deviation from the intended polyline beyond a dead-band is integrated with
  ``correction_gain`` into an offset of the target. The offset belongs to the line being drawn:
  it starts from zero on every stroke (an offset learned on one side of the square would push
  the opposite side the wrong way).
- ``n``: signal-dependent motor noise, SD ``cv |F| + floor``, band-limited (first-order, 5 Hz).
- The hand's own weight is carried by the human (an upward force ``-m_h g`` on the hand body);
  its inertia rides with the tool.

When the robot moves on its own (an assisted IAKT demonstration) the hand *follows* instead of
running on a clock: the person goes with the robot's progress and holds the path they intend.
Their target is the point of their intended path at the robot's progress — the projection of
where the robot is pulling (its commanded point, which the person feels through the tool) onto
the intended path (:func:`iakt_cli.human.plans.follow_target`, monotone) — but never behind the
tool's own progress and never past the corner ahead of the tool until the tool has reached it.
Along the path the hand thus helps the robot move as fast as it wants to; across it, the spring
pulls the tool back onto the intended path, and corners are drawn as corners. No inertial
feedforward is used then.

Nothing here knows the outcome: what is drawn is what this force and the robot produce.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from iakt_cli.human.plans import (
    Plan,
    arc_lengths,
    follow_target,
    nearest_on_polyline,
    point_at,
    square_plan,
)
from iakt_cli.human.profiles import HumanParams

NOISE_BANDWIDTH = 5.0  # [Hz] motor noise is low-frequency (est.; Jones et al. 2002)
# An assisted demonstration is over when the tool is back within this distance of the end point
# (est.: about the 4 mm marker tip) and the robot's primitive has run its course.
END_TOLERANCE = 0.003  # [m]
# ... or when it has come to rest (below REST_SPEED) within END_REST_DISTANCE of it (est.).
END_REST_DISTANCE, REST_SPEED = 0.015, 0.002  # [m], [m/s]


@numba.njit(cache=True)
def _hand_kernel(
    pd: np.ndarray,
    vd: np.ndarray,
    ad: np.ndarray,
    c: np.ndarray,
    tip: np.ndarray,
    tip_vel: np.ndarray,
    tip_acc: np.ndarray,
    K: float,
    B: float,
    m_hat: float,
    z_surface: float,
    press: float,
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
    for i in range(2):
        F[i] = K * (pd[i] + c[i] - tip[i]) + B * (vd[i] - tip_vel[i]) + m_hat * ad[i]
    F[2] = K * (z_surface - tip[2]) - press - B * tip_vel[2]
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
        self._cum = np.zeros(1)
        self.z_surface = 0.0  # [m] height of the tip centre when it touches the paper
        self._rho = float(np.exp(-2 * np.pi * NOISE_BANDWIDTH * control_dt))
        self.follow = False  # True: follow the robot's progress (assisted demonstration)
        self.reset_state()

    def reset_state(self) -> None:
        self._seg = 0
        self._seg_guide = 0
        self._q_guide = np.zeros(3)
        self._speed = 0.0
        self._s_tool = 0.0
        self._n_delay = max(1, int(round(self.p.visual_delay / self.dt)))
        self._seen = np.zeros((self._n_delay, 3))  # ring buffer of what the eye saw
        self._k = 0
        self.c = np.zeros(3)
        self._stroke = 0
        self._noise = np.zeros(3)
        self._acc = np.zeros(3)  # sensed (low-passed) tool acceleration
        self._fa = 0.0  # sum F.a along the path
        self._aa = 0.0  # sum a.a
        self.work = 0.0  # mechanical work done by the hand on the tool [J]
        self.work_positive = 0.0

    def new_square(self, template: np.ndarray, z: float) -> Plan:
        """Plan this repetition's square: noisy corner targets, variable stroke durations."""
        p = self.p
        corners = template.copy()
        corners[:, 2] = z
        corners[:, :2] += self.rng.normal(0.0, p.planning_sd, size=(4, 2))
        corners[0] = template[0]  # the start point is where the robot placed the tip
        corners[0, 2] = z
        self.z_surface = z
        T = p.side_duration * (1.0 + p.duration_cv * self.rng.standard_normal(4))
        T = np.clip(T, 0.4 * p.side_duration, 3.0 * p.side_duration)
        self.plan = square_plan(corners, T, p.dwell)
        self._cum = arc_lengths(self.plan.knots)
        self.reset_state()
        return self.plan

    def use_plan(self, plan: Plan, z_surface: float) -> None:
        self.plan = plan
        self._cum = arc_lengths(plan.knots)
        self.z_surface = z_surface
        self.reset_state()

    def force(
        self,
        t: float,
        tip: np.ndarray,
        tip_vel: np.ndarray,
        tip_acc: np.ndarray,
        guide: np.ndarray | None = None,
    ) -> np.ndarray:
        """Hand force ``(3,)`` [N] on the grasp point at time ``t`` (without weight support).

        ``guide``: where the robot is pulling (its commanded point), for a following hand."""
        assert self.plan is not None
        p = self.p
        if self.follow:
            kn, cum = self.plan.knots, self._cum
            self._seg, q, _u = follow_target(kn, self._seg, tip)
            self._s_tool = float(cum[self._seg] + np.linalg.norm(q - kn[self._seg]))
            g = tip if guide is None else guide
            self._seg_guide, qg, ug = follow_target(kn, self._seg_guide, g)
            s_guide = float(cum[self._seg_guide] + np.linalg.norm(qg - kn[self._seg_guide]))
            s_target = max(self._s_tool, s_guide)  # go with the robot, never drag it back
            corner = kn[self._seg + 1]
            if float(np.linalg.norm((tip - corner)[:2])) > END_TOLERANCE:
                s_target = min(s_target, float(cum[self._seg + 1]))  # the corner first
            pd, ut = point_at(kn, cum, s_target)
            v_guide = (g - self._q_guide) / self.dt if self._k > 0 else np.zeros(3)
            self._q_guide = g.copy()
            vd = max(float(ug @ v_guide), 0.0) * ut  # the robot's pace, along the intended stroke
            self._speed = float(np.linalg.norm(tip_vel[:2]))
            ad = np.zeros(3)
            m_hat = 0.0
        else:
            pd, vd, ad = self.plan.sample(t)
            m_hat = self.m_hat
        # delayed visual correction of the lateral deviation from the intended path
        stroke = self._seg if self.follow else int(np.searchsorted(self.plan.t_end, t, side="left"))
        if stroke != self._stroke:
            self._stroke = stroke
            self.c[:] = 0.0
        i = self._k % self._n_delay
        seen = self._seen[i].copy() if self._k >= self._n_delay else tip
        self._seen[i] = tip
        self._k += 1
        near = nearest_on_polyline(self.plan.knots, seen)
        ex, ey = seen[0] - near[0], seen[1] - near[1]
        ne = math.hypot(ex, ey)
        if ne > p.deadband:
            gain = self.dt * p.correction_gain * (1.0 - p.deadband / ne)
            self.c[0] -= gain * ex
            self.c[1] -= gain * ey
        F, pw, fa, aa = _hand_kernel(
            pd,
            vd,
            ad,
            self.c,
            tip,
            tip_vel,
            tip_acc,
            p.stiffness,
            p.damping_ratio_s * p.stiffness,
            m_hat,
            self.z_surface,
            p.press_force,
            p.noise_cv,
            p.noise_floor,
            self._rho,
            self._noise,
            self._acc,
            self.rng.standard_normal(3),
            self.dt,
        )
        self._fa += fa
        self._aa += aa
        self.work += pw
        self.work_positive += max(pw, 0.0)
        return F

    def at_end(self, tip: np.ndarray) -> bool:
        """The person sees the tool at the end of the last stroke, or come to rest close to it:
        the task is drawn."""
        assert self.plan is not None
        last = len(self.plan.knots) - 2
        dist = float(np.linalg.norm((tip - self.plan.knots[-1])[:2]))
        near = dist < END_TOLERANCE or (dist < END_REST_DISTANCE and self._speed < REST_SPEED)
        return self._seg == last and near and self._s_tool > 0.5 * float(self._cum[-1])

    def end_repetition(self) -> float:
        """Adapt the internal model from what this repetition felt; returns the felt mass.

        Only repetitions where the person drove the tool update the model of its inertia."""
        felt = self._fa / self._aa if self._aa > 1e-12 else self.m_hat
        felt = max(felt, 0.0)
        if not self.follow:
            self.m_hat += self.p.learning_rate * (felt - self.m_hat)
        self.repetition += 1
        return felt
