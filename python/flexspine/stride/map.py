"""The stride map P(z, p) of a periodic bound of the planar model (docs/stride.md).

Phases (docs/model.md section 9), each one RK4 run of the core:

1. back stance: BL, BR held; the core's toe-force law sets their total force to the
   planned ``lambda_B(t)`` (the back impulse over T_B, zero gains); the front legs swing;
2. flight A: no toe held, until a toe touches down (it must be FL / FR);
3. front touch-down: plastic impact onto FL, FR (``Robot.impact``);
4. front stance: FL, FR held under the toe-force law on the front pair; back legs swing;
5. flight B, until a toe touches down (it must be BL / BR);
6. back touch-down impact onto BL, BR: the next section state.

Swing law: every swinging joint follows, exactly (an ideal position servo, the stiff
limit of a PD servo), a cubic Hermite path from its angle and rate at the start of a
swing piece to its touch-down angle at rest ``s`` seconds later, held after. Pieces start
at the section (the front legs) and at each lift-off (the lifting pair). The servos hold
their joints' rates through the impacts (their rows are part of the impact's set). The
servo torque is the joint row's constraint multiplier.

Spine: ``"passive"`` (the robot's spring k_s alone), ``"rigid"`` (locked at 0 for the
whole stride) or actuated (a prescribed path in stride time, the spring beside it).

Everything outside the model's validity raises
:class:`flexspine.numerics.periodic.InfeasibleStep` naming the reason.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from ..constraints import JointLock, JointTrajectory, ToeContact, specs
from ..numerics.periodic import InfeasibleStep
from ..numerics.integrals import cumulative_integral
from ..takeoff.forces import FORCE_SHAPES, HIGH_FORCE_SHARE, FrictionDemand, friction_demand, planned_force, series_minimum
from ..trajectory import Trajectory
from .record import ACTUATORS, EnergyBook, ImpactRecord, PhaseRecord, StanceRecord, StrideRecord
from .state import SectionState, StrideParams

__all__ = ["stride_map", "StrideMap", "SPINE_MODES", "FLIGHT_CAP", "BELOW_GROUND_TOL", "DT_RANGE", "SWING_LAWS",
           "RETRACTION_RANGE", "CLEARANCE_RANGE", "LIFT_MIN_TIME", "MOTOR_MARGIN_RANGE", "IMPACT_SPINE"]

#: Spine modes given by name (an actuated spine is given by its law, a JointTrajectory on phi_S).
SPINE_MODES = ("passive", "rigid")
#: The passive spine in the touch-down impacts (docs/stride.md, "The spine in the impacts"):
#: ``"free"`` (no spine row: the spring gives no impulse, the spine's rate jumps with the
#: impact) and ``"locked"`` (a velocity row ``qd_3+ = 0`` in the impact's set, as the rigid
#: trunk's lock is: the stiff spine with a damper faster than the impact).
IMPACT_SPINE = ("free", "locked")
#: Longest flight [s] before the stride is infeasible (no touch-down).
FLIGHT_CAP = 2.0
#: A toe lower than this [m] is below the ground.
BELOW_GROUND_TOL = 1e-6
#: Accepted range of the RK4 step dt [s].
DT_RANGE = (1e-6, 5e-3)
#: Smallest |sin a_k| of a knee: closer to straight the stride is infeasible.
MIN_KNEE_SIN = 1e-3
#: Swing laws (docs/stride.md, "The swing law"): ``"hermite"`` (one piece per swing, from the
#: lift-off to the touch-down angles at rest, held after) and ``"retract"`` (a lift piece that
#: folds the knee from the lift-off, then a reach piece that ends with leg retraction).
SWING_LAWS = ("hermite", "retract")
#: Accepted range of the retraction factor kappa of the ``"retract"`` swing law.
RETRACTION_RANGE = (0.0, 2.0)
#: Accepted range of the lift-off clearance [m] of the ``"retract"`` swing law.
CLEARANCE_RANGE = (1e-4, 0.1)
#: Shortest knee-tuck time of a lift piece [s] (a clearance never asks for less).
LIFT_MIN_TIME = 0.005
#: Accepted range of the motor margin m of the motor-aware swing (the share of a motor's
#: no-load speed and peak torque a swing path may use).
MOTOR_MARGIN_RANGE = (0.1, 1.0)

#: Knots closer than this [s] to a run's boundary are merged with it.
_KNOT_MERGE = 1e-9

_PAIR_TOES = {"front": (0, 1), "back": (2, 3)}
_PAIR_JOINTS = {"front": (4, 5, 6, 7), "back": (8, 9, 10, 11)}
_TOE_NAMES = ("FL", "FR", "BL", "BR")


# --------------------------------------------------------------------------- paths
class _Path:
    """Joint paths through common knots ``t`` (stride time): C1 cubic Hermite between the
    knots, ``y[j]``, ``yd[j]`` the angles and rates of coordinate ``dofs[j]``; after the last
    knot a lock at the last angle (last rate 0) or the straight line of the last rate.

    The phases are integrated in runs that never cross a knot (:func:`_knots`); each run
    gets the one cubic it lies on (:meth:`rows`), written as a four-knot table whose outer
    knots make the core evaluate that cubic's own acceleration at both ends of the run."""

    def __init__(self, dofs: Sequence[int], t: ArrayLike, y: Sequence[Union[Sequence[float], np.ndarray]],
                 yd: Sequence[Union[Sequence[float], np.ndarray]]):
        self.dofs = tuple(int(j) for j in dofs)
        self.t = np.asarray(t, dtype=float)
        self.y = [tuple(float(v) for v in row) for row in y]
        self.yd = [tuple(float(v) for v in row) for row in yd]

    def knots(self) -> Tuple[float, ...]:
        """The knot times after the first (stride time) [s]."""
        return tuple(float(v) for v in self.t[1:])

    def rows(self, shift: float, at: Optional[float] = None) -> List[Any]:
        """The path rows of a run that starts at stride time ``at`` (default ``shift``) and
        does not cross a knot, in the local time of a phase that starts at ``shift``."""
        at = shift if at is None else at
        n = len(self.t)
        i = int(np.searchsorted(self.t, at + _KNOT_MERGE, side="right")) - 1
        out: List[Any] = []
        if i >= n - 1:
            tl = float(self.t[-1]) - shift
            for j, y, yd in zip(self.dofs, self.y, self.yd):
                if yd[-1] == 0.0:
                    out.append(JointLock(j, angle=y[-1]))
                else:    # the line of the last rate (the core extrapolates a table with it)
                    out.append(JointTrajectory.table(j, [tl - 1.0, tl], [y[-1] - yd[-1], y[-1]], [yd[-1], yd[-1]]))
            return out
        i = max(i, 0)
        ta, tb = float(self.t[i]) - shift, float(self.t[i + 1]) - shift
        h = tb - ta
        for j, y, yd in zip(self.dofs, self.y, self.yd):
            y0, y1, m0, m1 = y[i], y[i + 1], yd[i] * h, yd[i + 1] * h
            acc_end = (6.0 * y0 + 2.0 * m0 - 6.0 * y1 + 4.0 * m1) / (h * h)
            # a knot before (so that ta is inside the table) and one after whose cubic starts at
            # tb with the left cubic's acceleration (the run's last stage sits on tb)
            pre = (y0 - yd[i], yd[i])
            post = (y1 + yd[i + 1] + acc_end / 6.0, yd[i + 1])
            out.append(JointTrajectory.table(j, [ta - 1.0, ta, tb, tb + 1.0], [pre[0], y0, y1, post[0]],
                                             [pre[1], yd[i], yd[i + 1], post[1]]))
        return out


class _Piece(_Path):
    """One swing piece of a pair (stride time): a C1 cubic Hermite from (angle, rate) at
    ``t0`` through the mid-point ``(theta_0 + theta_td) / 2`` (the knee bent further by
    ``fold`` in its own direction) with rate ``(theta_td - theta_0) / s`` at ``t0 + s / 2``,
    to the touch-down angles at rest at ``t0 + s``, held after."""

    def __init__(self, pair: str, t0: float, q: np.ndarray, qd: np.ndarray, target: Tuple[float, float], s: float,
                 fold: float = 0.0):
        self.pair = pair
        dofs = _PAIR_JOINTS[pair]
        y, yd = [], []
        th4 = (float(target[0]), float(target[1]), float(target[0]), float(target[1]))
        for k, (j, th) in enumerate(zip(dofs, th4)):
            a, w = float(q[j]), float(qd[j])
            mid = 0.5 * (a + th)
            if k % 2 == 1:
                mid += float(fold) * (1.0 if math.sin(a) >= 0.0 else -1.0)
            y.append((a, mid, th))
            yd.append((w, (th - a) / float(s), 0.0))
        super().__init__(dofs, [float(t0), float(t0) + 0.5 * float(s), float(t0) + float(s)], y, yd)


class _Lift(_Path):
    """The lift piece of the ``"retract"`` swing law (stride time), knee first: the knees
    reach the tucked angle (touch-down knee + fold, in the knee's bend direction) at rest at
    ``t0 + share s`` (``share`` in (0, 1]) and hold it, while the hips follow one C1 cubic
    from (angle, rate) at ``t0`` to their touch-down angle at rest at ``t0 + s`` (an interior
    knot on the same cubic when ``share < 1``).

    With a ``clearance`` c [m] (docs/stride.md, "Lift-off clearance"): the knees tuck by
    ``t0 + tau_k`` (:func:`_tuck_time`: the leg lengthens by at most c), the hips first come
    to rest relative to the trunk at ``t0 + tau_h``, ``a + w tau_h / 2``, with ``tau_h`` such
    that their rotation lowers the toe by at most c, then follow a C1 cubic to the touch-down
    angle at rest at ``t0 + s``."""

    def __init__(self, pair: str, t0: float, q: np.ndarray, qd: np.ndarray, target: Tuple[float, float], s: float,
                 fold: float, share: float = 1.0, clearance: Optional[float] = None,
                 legs: Tuple[float, float] = (1.0, 1.0), motor: Optional["_SwingMotors"] = None):
        self.pair = pair
        dofs = _PAIR_JOINTS[pair]
        s = float(s)
        if motor is not None:
            self._motored(pair, t0, q, qd, target, s, fold, clearance, legs, motor)
            return
        if clearance is not None:
            self._cleared(pair, t0, q, qd, target, s, fold, share, clearance, legs)
            return
        one = share >= 1.0
        y, yd = [], []
        for k, j in enumerate(dofs):
            a, w = float(q[j]), float(qd[j])
            if k % 2 == 0:
                th = float(target[0])
                mid, rate = _hermite(np.array([0.0, s]), np.array([a, th]), np.array([w, 0.0]), share * s)
                y.append((a, th) if one else (a, mid, th))
                yd.append((w, 0.0) if one else (w, rate, 0.0))
            else:
                tuck = float(target[1]) + float(fold) * (1.0 if math.sin(a) >= 0.0 else -1.0)
                y.append((a, tuck) if one else (a, tuck, tuck))
                yd.append((w, 0.0) if one else (w, 0.0, 0.0))
        knots = [float(t0), float(t0) + s] if one else [float(t0), float(t0) + share * s, float(t0) + s]
        super().__init__(dofs, knots, y, yd)

    def _cleared(self, pair: str, t0: float, q: np.ndarray, qd: np.ndarray, target: Tuple[float, float], s: float,
                 fold: float, share: float, clearance: float, legs: Tuple[float, float]) -> None:
        dofs = _PAIR_JOINTS[pair]
        l1, l2 = legs
        floor = min(LIFT_MIN_TIME, 0.5 * s)
        pitch = float(q[2] + (q[3] if pair == "front" else 0.0))
        tables = []
        for leg in range(2):
            jh, jk = dofs[2 * leg], dofs[2 * leg + 1]
            ah, wh, ak, wk = float(q[jh]), float(qd[jh]), float(q[jk]), float(qd[jk])
            tuck = float(target[1]) + float(fold) * (1.0 if math.sin(ak) >= 0.0 else -1.0)
            tau_k = min(share * s, max(_tuck_time(ak, wk, tuck, clearance, legs), floor))
            # the toe's horizontal offset from the hip: the toe's height changes by r_x per rad of hip
            psi1 = pitch + ah
            rx = l1 * math.cos(psi1) + l2 * math.cos(psi1 + ak)
            lowers = rx * wh < 0.0
            tau_h = min(tau_k, max(2.0 * clearance / max(abs(rx * wh), 1e-12), floor)) if lowers else tau_k
            hold = ah + 0.5 * wh * tau_h
            th = float(target[0])
            tables.append(([0.0, tau_h, s], [ah, hold, th], [wh, 0.0, 0.0]))
            tables.append(([0.0, tau_k, s], [ak, tuck, tuck], [wk, 0.0, 0.0]))
        self.tuck_time = max(tb[0][1] for tb in tables)
        self._join(dofs, t0, tables)

    def _motored(self, pair: str, t0: float, q: np.ndarray, qd: np.ndarray, target: Tuple[float, float], s: float,
                 fold: float, clearance: Optional[float], legs: Tuple[float, float], motor: "_SwingMotors") -> None:
        """The motor-aware lift piece (docs/stride.md, "The motor-aware swing"): each joint
        first brakes to rest at a constant deceleration no larger than the motor's share
        allows (a joint already moving toward its end angle is not braked), then a rest-to-rest
        cubic takes it to its end angle (the knee's tuck, the hip's touch-down angle) no faster
        than ``m`` times the no-load speed and with its acceleration inside the same bound."""
        dofs = _PAIR_JOINTS[pair]
        l1, l2 = legs
        tables = []
        for leg in range(2):
            jh, jk = dofs[2 * leg], dofs[2 * leg + 1]
            ah, wh, ak, wk = float(q[jh]), float(qd[jh]), float(q[jk]), float(qd[jk])
            tuck = float(target[1]) + float(fold) * (1.0 if math.sin(ak) >= 0.0 else -1.0)
            alpha_h, alpha_k = motor.accelerations(ak)
            # the knee brakes in the shortest time its motor allows, or gentler when the clearance lets it
            # (a constant deceleration from w over tau overshoots by |w| tau / 2: at most the clearance's delta)
            brake_k = abs(wk) / alpha_k
            if clearance is not None and wk * (tuck - ak) < 0.0:
                eps = clearance * math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(ak)) / \
                    max(l1 * l2 * abs(math.sin(ak)), 1e-9)
                brake_k = max(brake_k, 2.0 * eps / max(abs(wk), 1e-12))
            knee = _brake_then_move(ak, wk, tuck, brake_k, motor.knee_speed, alpha_k)
            th = float(target[0])
            tables.append(_brake_then_move(ah, wh, th, abs(wh) / alpha_h, motor.hip_speed, alpha_h, s))
            tables.append(knee)
        self.tuck_time = max(tb[0][-1] for tb in tables[1::2])
        self._join(dofs, t0, tables)

    def _join(self, dofs: Tuple[int, ...], t0: float, tables: List[Any]) -> None:
        """One path of the pair through the union of its joints' knots (each joint's own cubics re-sampled
        there exactly); ``tables`` in ``dofs`` order."""
        knots = sorted({float(v) for tb in tables for v in tb[0]})
        merged: List[float] = []
        for v in knots:
            if not merged or v - merged[-1] > _KNOT_MERGE:
                merged.append(v)
        y, yd = [], []
        for tk, yk, ydk in tables:
            tt, yy, dd = np.array(tk), np.array(yk), np.array(ydk)
            # after a table's last knot the joint is held there (its last rate is 0)
            vals = [_hermite(tt, yy, dd, v) if v <= tt[-1] + _KNOT_MERGE else (float(yy[-1]), 0.0) for v in merged]
            y.append(tuple(val for val, _ in vals))
            yd.append(tuple(rate for _, rate in vals))
        _Path.__init__(self, dofs, [float(t0) + v for v in merged], y, yd)


class _SwingMotors:
    """The bounds of the motor-aware swing (docs/stride.md, "The motor-aware swing"): a share
    ``m`` of each leg motor's no-load speed and of the acceleration its peak torque gives the
    swinging segments, estimated on the leg alone (a fixed hip):

        alpha_k = m min(tau_peak,k / I_k, tau_peak,h / (2 C_hk)),   alpha_h = m tau_peak,h / (2 I_h)

    with I_k = J2 + m2 c2^2 the shank about the knee, I_h = J1 + m1 c1^2 + J2 + m2 (l1^2 + c2^2
    + 2 l1 c2 cos a_k) the leg about the hip and C_hk = J2 + m2 (c2^2 + l1 c2 |cos a_k|) their
    coupling (the knee's braking torque reacts on the hip, which keeps half of its peak for
    its own joint). The map's limit flags check the torques the stride then really asks."""

    def __init__(self, robot: Any, margin: float):
        lim = getattr(robot, "limits", None)
        if lim is None or lim["a_hFL"].motor is None or lim["a_kFL"].motor is None:
            raise ValueError("motor_margin needs the robot's leg motors (its limits), and this robot has none")
        hip, knee = lim["a_hFL"].motor, lim["a_kFL"].motor
        self.margin = float(margin)
        self.hip_speed = self.margin * float(hip.no_load_speed)
        self.knee_speed = self.margin * float(knee.no_load_speed)
        self._tau = (float(hip.peak_torque), float(knee.peak_torque))
        d = robot.to_dict()
        self._m = (float(d["m1"]), float(d["m2"]), float(d["c1"]), float(d["c2"]), float(d["J1"]), float(d["J2"]),
                   float(d["l1"]))

    def accelerations(self, a_k: float) -> Tuple[float, float]:
        """(alpha_h, alpha_k) [rad/s^2] with the knee at ``a_k``."""
        m1, m2, c1, c2, J1, J2, l1 = self._m
        Ik = J2 + m2 * c2 * c2
        Ih = J1 + m1 * c1 * c1 + J2 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * math.cos(a_k))
        C = J2 + m2 * (c2 * c2 + l1 * c2 * abs(math.cos(a_k)))
        th, tk = self._tau
        return self.margin * th / (2.0 * Ih), self.margin * min(tk / Ik, th / (2.0 * C))


def _brake_then_move(a: float, w: float, end: float, brake: float, speed: float, alpha: float,
                     at_least: float = 0.0) -> Tuple[List[float], List[float], List[float]]:
    """A joint's table (times from the lift-off, angles, rates) of the motor-aware lift piece.

    Moving away from ``end`` (or faster toward it than ``speed``), the joint first brakes at a
    constant deceleration to rest over ``brake`` seconds (the cubic from (a, w) to
    (a + w brake / 2, 0) is that parabola); then a rest-to-rest cubic to ``end`` over
    ``tau = max(1.5 |D| / speed, sqrt(6 |D| / alpha))`` (its largest rate 1.5 |D| / tau, its
    largest acceleration 6 |D| / tau^2), ending no earlier than ``at_least``. Moving toward
    ``end`` slower than ``speed``, one cubic from (a, w) to (end, 0) whose largest rate and
    starting acceleration keep inside the bounds (its time grown by 5 % until they do)."""
    toward = w * (end - a) > 0.0
    if toward and abs(w) <= speed:
        tau = max(1.5 * abs(end - a) / speed, 1e-3)
        x = np.linspace(0.0, 1.0, 65)
        for _ in range(200):
            rate = (6 * x * x - 6 * x) * (a - end) / tau + (3 * x * x - 4 * x + 1) * w
            acc0 = abs(6.0 * (end - a) / tau ** 2 - 4.0 * w / tau)
            if np.max(np.abs(rate)) <= speed and acc0 <= alpha:
                break
            tau *= 1.05
        tau = max(tau, at_least)
        return [0.0, tau], [a, end], [w, 0.0]
    brake = max(float(brake), 1e-4)
    rest = a + 0.5 * w * brake
    D = abs(end - rest)
    tau = max(1.5 * D / speed, math.sqrt(6.0 * D / alpha), 1e-3)
    t_end = max(brake + tau, at_least)
    return [0.0, brake, t_end], [a, rest, end], [w, 0.0, 0.0]


def _overshoot(u: float) -> float:
    """Largest overshoot, in units of |D|, of the cubic Hermite on x in [0, 1] from (0, rate
    -u |D|) to (D, 0) in the direction opposite D (u >= 0): at x* = u / (6 + 3 u) it is
    ``u x* (1 - x*)^2 - x*^2 (3 - 2 x*)`` (increasing in u)."""
    x = u / (6.0 + 3.0 * u)
    return u * x * (1.0 - x) ** 2 - x * x * (3.0 - 2.0 * x)


def _tuck_time(a: float, w: float, tuck: float, clearance: float, legs: Tuple[float, float]) -> float:
    """The longest knee-tuck time tau of a lift piece whose knee cubic, from its lift-off
    angle ``a`` and rate ``w`` to ``tuck`` at rest, overshoots ``a`` away from the tuck by at
    most ``delta = clearance / |dL/da_k|`` (``L`` the hip-to-toe length of legs l1, l2, so
    that the leg lengthens by at most ``clearance`` after the lift-off): a knee still
    extending at lift-off keeps extending for a while on the cubic, and the toe goes back to
    the ground (docs/stride.md, "Lift-off clearance"). inf when the knee does not overshoot."""
    D = tuck - a
    if w * D >= 0.0 or D == 0.0:
        return math.inf
    l1, l2 = legs
    length = math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * math.cos(a))
    slope = max(l1 * l2 * abs(math.sin(a)) / length, 1e-9)
    eps = clearance / slope / abs(D)
    lo, hi = 0.0, 1.0
    while _overshoot(hi) < eps:
        hi *= 2.0
        if hi > 1e6:
            return math.inf
    for _ in range(80):     # the overshoot is increasing in u: bisection to round-off
        mid = 0.5 * (lo + hi)
        if _overshoot(mid) < eps:
            lo = mid
        else:
            hi = mid
    return lo * abs(D) / abs(w)


class _Reach(_Path):
    """The reach piece of the ``"retract"`` swing law (stride time): a C1 cubic Hermite from
    (angle, rate) at ``t0`` to the touch-down angles at ``t0 + s``, arriving with the hip
    rate ``hip_rate`` (the retraction) and the knee at rest; after ``t0 + s`` the hip
    continues on the line of that rate, the knee is held."""

    def __init__(self, pair: str, t0: float, q: np.ndarray, qd: np.ndarray, target: Tuple[float, float], s: float,
                 hip_rate: float):
        self.pair = pair
        dofs = _PAIR_JOINTS[pair]
        th4 = (float(target[0]), float(target[1]), float(target[0]), float(target[1]))
        end_rate = (float(hip_rate), 0.0, float(hip_rate), 0.0)
        y = [(float(q[j]), th) for j, th in zip(dofs, th4)]
        yd = [(float(qd[j]), w) for j, w in zip(dofs, end_rate)]
        super().__init__(dofs, [float(t0), float(t0) + float(s)], y, yd)


def _retraction_rate(robot: Any, pair: str, q: np.ndarray, qd: np.ndarray, target: Tuple[float, float],
                     impulse_x: float, kappa: float, limit: Optional[float] = None) -> float:
    """The hip rate at the end of a reach piece (the ``"retract"`` law, docs/stride.md):
    the leg at its touch-down angles, turning about its hip at the absolute rate
    ``w = kappa v_x / r_y`` (``r`` the toe from the hip at the trunk pitch of the reach's
    start), moves its toe backwards relative to the hip at ``kappa v_x``; ``v_x`` is the CoM's
    horizontal velocity at the reach's start plus ``impulse_x / m_tot``, the planned horizontal
    impulse of the stance in between. The hip rate is ``w`` less the trunk segment's pitch rate
    predicted at the touch-down, ``-omega_0``: a bound's pitch rate reverses between consecutive
    touch-downs (nose up at the back one, nose down at the front one). With ``limit`` (the
    motor-aware swing) the rate is clipped to +-limit."""
    if kappa == 0.0:
        return 0.0
    v = float(np.asarray(robot.com_velocity(q, qd))[0]) + impulse_x / float(robot.total_mass)
    front = pair == "front"
    pitch = float(q[2] + (q[3] if front else 0.0))
    rate = float(qd[2] + (qd[3] if front else 0.0))
    psi1 = pitch + float(target[0])
    psi2 = psi1 + float(target[1])
    ry = float(robot.l1) * math.sin(psi1) + float(robot.l2) * math.sin(psi2)
    if ry > -1e-3:
        raise InfeasibleStep(f"the {pair} leg's touch-down angles do not put the toe below the hip "
                             f"(toe {ry:.4g} m from the hip vertically): no retraction can be planned")
    out = kappa * v / ry + rate
    return out if limit is None else max(-limit, min(limit, out))


class _Spine:
    """The spine for the whole stride: ``"passive"`` (no row), ``"rigid"`` (locked at 0) or
    ``"actuated"`` (a JointTrajectory on phi_S in stride time, its torque the row's
    multiplier)."""

    def __init__(self, mode: str, law: Any = None):
        self.mode, self.law = mode, law
        self.path: Optional[_Path] = None
        if law is not None and law.kind == "table":
            t, y, yd = (np.asarray(v, dtype=float) for v in law.params)
            self.path = _Path((3,), t, [y], [yd])

    @property
    def dofs(self) -> Tuple[int, ...]:
        return () if self.mode == "passive" else (3,)

    def knots(self) -> Tuple[float, ...]:
        return self.path.knots() if self.path is not None else ()

    def rows(self, shift: float, at: Optional[float] = None) -> List[Any]:
        if self.mode == "passive":
            return []
        if self.mode == "rigid":
            return [JointLock("phi_S", angle=0.0)]
        if self.path is not None:
            return self.path.rows(shift, at)
        off, amp, om, ph = self.law.params
        return [JointTrajectory.harmonic("phi_S", offset=off, amplitude=amp, omega=om, phase=ph + om * shift)]

    def impact_rows(self, t: float, q: np.ndarray, locked: bool) -> List[Any]:
        """The spine's rows of a touch-down impact at stride time ``t`` and configuration ``q``:
        its stride rows, and for a passive spine with ``locked`` the lock of its rate
        (``JointLock`` at its angle: ``qd_3+ = 0``)."""
        if self.mode == "passive":
            return [JointLock("phi_S", angle=float(q[3]))] if locked else []
        return self.rows(t)

    def impact_dofs(self, locked: bool) -> Tuple[int, ...]:
        """The coordinates of :meth:`impact_rows`."""
        return (3,) if (locked or self.mode != "passive") else ()

    def start(self) -> Tuple[float, float]:
        """Angle and rate of the law at t = 0."""
        if self.path is not None:
            return self.path.y[0][0], self.path.yd[0][0]
        off, amp, om, ph = self.law.params
        return off + amp * math.cos(ph), -amp * om * math.sin(ph)


# --------------------------------------------------------------------------- helpers
class _Segments:
    """The RK4 runs of one phase, split at the swing paths' knots (where the paths'
    accelerations jump) so that every run keeps RK4's order; the phase record
    concatenates them (a knot's time appears twice: the torque jumps there)."""

    def __init__(self) -> None:
        self.runs: List[Trajectory] = []

    def add(self, traj: Trajectory) -> None:
        self.runs.append(traj)

    @property
    def last(self) -> Trajectory:
        return self.runs[-1]

    def cat(self, attr: str) -> np.ndarray:
        return np.concatenate([getattr(tr, attr) for tr in self.runs], axis=0)


def _knots(pieces: Sequence[Union["_Path", "_Spine"]], shift: float, end: float) -> List[float]:
    """The pieces' knot times inside (0, end) in the local time of a phase starting at ``shift``."""
    out: List[float] = []
    for k in sorted(k - shift for pc in pieces for k in pc.knots()):
        if _KNOT_MERGE < k < end - _KNOT_MERGE and (not out or k - out[-1] > _KNOT_MERGE):
            out.append(float(k))
    return out


def _torques(traj: Trajectory) -> np.ndarray:
    """Actuator torques (n, 9): the law's u plus the joint rows' multipliers."""
    from ..constraints import coordinate_index

    n = len(traj)
    tau = np.zeros((n, 9))
    tau[:, :8] = traj.u
    col = 0
    for row in traj.constraints:
        if isinstance(row, ToeContact):
            col += 2
            continue
        dof = coordinate_index(row.joint)
        tau[:, 8 if dof == 3 else dof - 4] += traj.multipliers[:, col]
        col += 1
    return tau


def _work(t: np.ndarray, power: np.ndarray) -> np.ndarray:
    """Work per column of ``power`` (n, k) over the samples (cubic quadrature)."""
    if len(t) < 2:
        return np.zeros(power.shape[1])
    return np.array([cumulative_integral(t, power[:, k])[-1] for k in range(power.shape[1])])


def _rates(qd: np.ndarray) -> np.ndarray:
    """Actuated coordinates' rates (n, 9) in ACTUATORS order."""
    return np.concatenate([qd[:, 4:12], qd[:, 3:4]], axis=1)


def _motors(robot: Any, spine_mode: str) -> Optional[List[Any]]:
    """The motors of the nine actuators (ACTUATORS order; the spine's only when it is
    actuated, else None there), or None without limits or with a leg motor missing."""
    lim = getattr(robot, "limits", None)
    if lim is None:
        return None
    motors = [lim[name].motor for name in ACTUATORS[:8]]
    if any(mo is None for mo in motors):
        return None
    return motors + [lim["phi_S"].motor if spine_mode == "actuated" else None]


def _electrical(robot: Any, spine_mode: str, t: np.ndarray, tau: np.ndarray, omega: np.ndarray) -> float:
    """Positive electrical energy of the motors over one run [J]; nan without a model (an
    actuated spine without a motor: nan too)."""
    motors = _motors(robot, spine_mode)
    if motors is None or (spine_mode == "actuated" and motors[8] is None):
        return math.nan
    used = [(k, mo) for k, mo in enumerate(motors) if mo is not None]
    if not all(mo.has_electrical_model for _, mo in used):
        return math.nan
    p = np.stack([mo.electrical_power(tau[:, k], omega[:, k]) for k, mo in used], axis=1)
    return float(np.sum(_work(t, np.maximum(p, 0.0))))


def _phase(robot: Any, name: str, t0: float, seg: _Segments, spine_mode: str,
           book: bool = True) -> Tuple[PhaseRecord, float, float, float, float]:
    """The phase record, its positive, absolute and electrical actuator work and the spine
    damper's work ``-int c_s qd_3^2 dt`` (docs/damper.md) [J]. Without ``book`` (a solver's
    evaluation, docs/stride.md) the work and energy are nan."""
    taus, works, pos, ab, el, damp = [], [], 0.0, 0.0, 0.0, 0.0
    c_s = float(getattr(robot, "c_s", 0.0))
    if not book:
        q, qd = seg.cat("q"), seg.cat("qd")
        nan = math.nan
        rec = PhaseRecord(name=name, t=t0 + seg.cat("t"), q=q, qd=qd,
                          torques=np.concatenate([_torques(tr) for tr in seg.runs], axis=0),
                          toe_forces=seg.cat("toe_forces"), energy=np.full(len(q), nan), work=np.full(9, nan))
        return rec, nan, nan, nan, nan
    for tr in seg.runs:
        tau = _torques(tr)
        rates = _rates(tr.qd)
        power = tau * rates
        taus.append(tau)
        works.append(_work(tr.t, power))
        pos += float(np.sum(_work(tr.t, np.maximum(power, 0.0))))
        ab += float(np.sum(_work(tr.t, np.abs(power))))
        el += _electrical(robot, spine_mode, tr.t, tau, rates)
        if c_s != 0.0:
            damp -= float(_work(tr.t, c_s * np.asarray(tr.qd)[:, 3:4] ** 2)[0])
    q, qd = seg.cat("q"), seg.cat("qd")
    kin, pot = robot.energy(q, qd)
    rec = PhaseRecord(name=name, t=t0 + seg.cat("t"), q=q, qd=qd, torques=np.concatenate(taus, axis=0),
                      toe_forces=seg.cat("toe_forces"), energy=np.asarray(kin) + np.asarray(pot),
                      work=np.sum(works, axis=0))
    return rec, pos, ab, el, damp


def _check_heights(robot: Any, q: np.ndarray, t: np.ndarray, toes: Sequence[int], phase: str,
                   touching_is_footfall: bool) -> None:
    """InfeasibleStep if a toe of ``toes`` is below the ground (or, for a stance's swing
    toes, touches it), or a joint (hip, spine, knee) is, at a recorded state."""
    toes = list(toes)
    if toes:
        P = np.asarray(robot.toe_positions(q))[:, toes, 1]
        k = np.unravel_index(int(np.argmin(P)), P.shape)
        h = float(P[k])
        toe = _TOE_NAMES[toes[k[1]]]
        if h < -BELOW_GROUND_TOL:
            raise InfeasibleStep(f"toe {toe} below the ground during the {phase}: {h:.4g} m at t = {t[k[0]]:.6g} s")
        if touching_is_footfall and h <= 0.0:
            raise InfeasibleStep(f"wrong footfall: toe {toe} reaches the ground during the {phase} at "
                                 f"t = {t[k[0]]:.6g} s")
    J = np.asarray(robot.joint_positions(q))[:, :, 1]
    k = np.unravel_index(int(np.argmin(J)), J.shape)
    if J[k] < 0.0:
        names = ("H_B", "S", "H_F", "K_FL", "H_F", "K_FR", "H_B", "K_BL", "H_B", "K_BR")
        raise InfeasibleStep(f"joint {names[k[1]]} below the ground during the {phase}: {J[k]:.4g} m at "
                             f"t = {t[k[0]]:.6g} s")


def _check_attitude(q: np.ndarray, t: np.ndarray, phase: str) -> None:
    """InfeasibleStep if either trunk segment turns past vertical (|pitch| > pi/2)."""
    pitch = np.stack([q[:, 2], q[:, 2] + q[:, 3]], axis=1)
    k = np.unravel_index(int(np.argmax(np.abs(pitch))), pitch.shape)
    if abs(pitch[k]) > 0.5 * math.pi:
        seg = ("rear", "front")[k[1]]
        raise InfeasibleStep(f"the {seg} trunk turned past vertical during the {phase}: pitch "
                             f"{math.degrees(pitch[k]):.4g} deg at t = {t[k[0]]:.6g} s")


def _check_knees(q: np.ndarray, signs: np.ndarray, phase: str, t: np.ndarray) -> None:
    """InfeasibleStep if a knee reaches straight or bends the other way."""
    knees = q[:, [5, 7, 9, 11]]
    s = np.sin(knees) * signs
    k = np.unravel_index(int(np.argmin(s)), s.shape)
    if s[k] < MIN_KNEE_SIN:
        name = ("a_kFL", "a_kFR", "a_kBL", "a_kBR")[k[1]]
        raise InfeasibleStep(f"knee {name} past straight during the {phase}: {q[k[0], [5, 7, 9, 11][k[1]]]:.4g} rad "
                             f"at t = {t[k[0]]:.6g} s (sin a_k must keep the sign it has at the section)")


def _check_phase(robot: Any, ph: PhaseRecord, signs: np.ndarray, phase: str, toes: Sequence[int],
                 touching_is_footfall: bool, heights: bool = True) -> None:
    """The knees, the heights (unless ``heights`` is False: a flight's own check,
    :func:`_flight`, covered every toe and joint at these states) and the attitude."""
    _check_knees(ph.q, signs, phase, ph.t)
    if heights:
        _check_heights(robot, ph.q, ph.t, toes, phase, touching_is_footfall)
    _check_attitude(ph.q, ph.t, phase)


#: Most force plans :func:`_planned` keeps.
_PLAN_CACHE_SIZE = 64
_plans: "dict[Tuple[str, bytes], Tuple[Any, float, float, float, Any]]" = {}


def _forget_oldest(store: dict) -> None:
    """Drop the oldest entry of an insertion-ordered store (nothing if another thread emptied it)."""
    try:
        store.pop(next(iter(store)), None)
    except (StopIteration, RuntimeError):
        pass


def _planned(shape: str, frequency: float, duration: float, impulse: np.ndarray) -> Tuple[Any, float, float, float, Any]:
    """A stance's force plan: the planned force (:func:`planned_force`), the least normal force
    inside the stance and its time, the peak normal force and the friction demand.

    They depend on the shape and on (f, T_TO, I_x, I_y) alone, so they are kept by the exact
    bits of those numbers (a stride's tangent records and finite differences change one
    parameter at a time: the other stance's plan is the same). A plan that cannot be made is
    not kept (its ValueError is raised each time)."""
    key = (str(shape), np.array([frequency, duration, impulse[0], impulse[1]], dtype=float).tobytes())
    hit = _plans.get(key)
    if hit is not None:
        return hit
    force = planned_force(shape, frequency, duration, impulse)
    lmin, tmin = series_minimum(force.y, duration, interior=True)
    top, t_peak = series_minimum(-force.y, duration)
    out = (force, lmin, tmin, -top, _friction(force, duration, t_peak))
    if len(_plans) >= _PLAN_CACHE_SIZE:
        _forget_oldest(_plans)
    _plans[key] = out
    return out


def _stance(robot: Any, pair: str, t_start: float, q0: np.ndarray, qd0: np.ndarray, duration: float,
            impulse: np.ndarray, frequency: float, shape: str, swing: "_Path", spine: "_Spine",
            dt: float, mu: Optional[float] = None) -> Tuple[_Segments, StanceRecord]:
    from .. import ConstraintError, SimulationError
    from ..stance import stance_drive

    phase = f"{pair} stance"
    try:
        force, lmin, tmin, peak, friction = _planned(shape, frequency, duration, impulse)
    except ValueError as exc:
        raise InfeasibleStep(f"the {phase}'s force cannot be planned: {exc}") from None
    if lmin < -1e-9 * peak:
        raise InfeasibleStep(f"a ground that pulls: the {phase}'s planned normal force is {lmin:.4g} N at "
                             f"t = {t_start + tmin:.6g} s")
    toes = _PAIR_TOES[pair]
    P = np.asarray(robot.toe_positions(q0))
    contacts: List[Any] = [ToeContact(_TOE_NAMES[i], point=(float(P[i, 0]), 0.0)) for i in toes]
    m, g = float(robot.total_mass), float(robot.g)
    r0 = np.asarray(robot.com(q0), dtype=float)
    v0 = np.asarray(robot.com_velocity(q0, qd0), dtype=float)
    drive = stance_drive(force, r0, v0, m, g, stance=tuple(_TOE_NAMES[i] for i in toes))
    bounds = [0.0] + _knots([swing, spine], t_start, duration) + [float(duration)]
    seg = _Segments()
    q, qd = np.ascontiguousarray(q0, dtype=float), np.ascontiguousarray(qd0, dtype=float)
    for a, b in zip(bounds[:-1], bounds[1:]):
        rows = contacts + swing.rows(t_start, t_start + a) + spine.rows(t_start, t_start + a)
        if mu is not None:
            # Coulomb toes instead of the two ToeContact rows (docs/stride.md, "Ground contact")
            tr = _coulomb_run(robot, phase, toes, q, qd, rows[len(contacts):], drive, a, b, dt, mu, t_start, duration)
        else:
            try:
                # the law's clock is the stance's: a run from a knot starts at t0 = a
                d = robot._model.simulate_driven(q, qd, specs(rows), drive, a, b, float(dt), None, True)
            except (ConstraintError, SimulationError) as exc:
                raise InfeasibleStep(f"the {phase} cannot be simulated under the planned force: {exc}") from None
            tr = Trajectory._from_core(d, rows)
        seg.add(tr)
        q, qd = np.ascontiguousarray(tr.q[-1]), np.ascontiguousarray(tr.qd[-1])
        pulls = tr.pulling_toes
        if pulls:
            k = int(np.argmin(tr.toe_forces[:, list(toes), 1].min(axis=1)))
            raise InfeasibleStep(f"a ground that pulls: toe(s) {', '.join(pulls)} in the {phase} (lambda_y = "
                                 f"{tr.toe_forces[k, list(toes), 1].min():.4g} N at t = {t_start + tr.t[k]:.6g} s)")
    demand, t_demand = _measured_demand(seg, toes)
    rec = StanceRecord(pair=pair, t_touchdown=float(t_start), t_liftoff=float(t_start + seg.last.t[-1]),
                       impulse=np.asarray(impulse, dtype=float).copy(), planned=force,
                       friction=friction, peak_normal_force=float(peak),
                       contact="bilateral" if mu is None else "friction", demand=demand,
                       t_demand=float(t_start + t_demand), stuck=None if mu is None else _stuck(seg, toes))
    return seg, rec


#: Ground contact models of the stance toes and the touch-down impacts (docs/stride.md,
#: "Ground contact"): ``"bilateral"`` (the pair held by ToeContact rows, the touch-down a
#: plastic impact onto two pins) and ``"friction"`` (unilateral Coulomb toes of
#: ``robot.limits.mu``, the touch-down the frictional plastic impact).
STRIDE_CONTACTS = ("bilateral", "friction")
#: A stance toe that lifts off earlier than this before the planned end [s] makes the stride infeasible.
LIFTOFF_TOL = 1e-6
#: A toe whose normal force is below this share of the stance's largest is not counted in the
#: measured friction demand (its ratio is round-off over round-off as the force ends).
DEMAND_FLOOR = 1e-6


def _measured_demand(seg: _Segments, toes: Sequence[int]) -> Tuple[float, float]:
    """The largest |lambda_x| / lambda_y of the stance toes over the recorded states (the
    force the ground gave, held or Coulomb) and its time (stance time) [s]."""
    t = seg.cat("t")
    f = seg.cat("toe_forces")[:, list(toes), :]
    fy, fx = f[:, :, 1], f[:, :, 0]
    floor = DEMAND_FLOOR * max(float(np.max(fy)), 0.0)
    on = fy > floor
    if not np.any(on):
        return math.nan, math.nan
    ratio = np.where(on, np.abs(fx) / np.where(on, fy, 1.0), -1.0)
    k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return float(ratio[k]), float(t[k[0]])


def _stuck(seg: _Segments, toes: Sequence[int]) -> bool:
    """True if every stance toe was in the stick mode at every recorded state at which the
    ground pushed it (the last state of the stance, at lambda_y = 0, not counted)."""
    codes = np.concatenate([np.asarray(tr.mode_codes) for tr in seg.runs], axis=0)[:, list(toes)]  # type: ignore[attr-defined]
    fy = seg.cat("toe_forces")[:, list(toes), 1]
    floor = DEMAND_FLOOR * max(float(np.max(fy)), 0.0)
    pushed = fy > floor
    return bool(np.all(codes[pushed] == 1))


def _coulomb_run(robot: Any, phase: str, toes: Sequence[int], q: np.ndarray, qd: np.ndarray, rows: List[Any],
                 drive: Optional[tuple], a: float, b: float, dt: float, mu: float, t_start: float,
                 duration: float) -> Any:
    """One run of a stance from stance time ``a`` to ``b`` with the pair's toes in unilateral
    Coulomb contact (``rust/core/friction.rs``) under the toe-force law ``drive`` (evaluated
    as if the toes were held where they are): InfeasibleStep if a toe slides
    (:func:`flexspine.feasibility.slide_reason`), lifts off more than ``LIFTOFF_TOL``
    before the planned end, touches down again, or if the rigid contact problem has no
    unique answer (Painleve's cases, chattering)."""
    from .. import ConstraintError, ContactError, SimulationError
    from .._contact import simulate_contact
    from ..constraints import FrictionContact
    from ..feasibility import slide_reason

    contact = FrictionContact(tuple(_TOE_NAMES[i] for i in toes), float(mu))
    try:
        tr = simulate_contact(robot, q, qd, contact, t_end=float(b), dt=float(dt), t0=float(a), constraints=rows,
                              torques=(None, None), stabilization=None, project=True, record_every=1,
                              constraint_tol=1e-6, energy_tol=1e-2, drive=drive)
    except ContactError as exc:
        raise InfeasibleStep(f"painleve: the {phase}'s Coulomb contact (mu = {mu:g}) has no unique answer "
                             f"({exc.kind}) at t = {t_start + float(exc.t):.6g} s: {exc}") from None
    except (ConstraintError, SimulationError) as exc:
        raise InfeasibleStep(f"the {phase} cannot be simulated under the planned force: {exc}") from None
    slid = slide_reason(robot, tr, phase)
    if slid:
        raise InfeasibleStep(f"{slid} (stance time; the stance starts at t = {t_start:.6g} s of the stride)")
    # a toe free before the planned end: a lift-off event, or a run (from a knot) that starts with it free
    free = np.any(np.asarray(tr.mode_codes)[:, list(toes)] == 0, axis=1) & (np.asarray(tr.t) < duration - LIFTOFF_TOL)
    if np.any(free):
        k = int(np.argmax(free))
        toe = _TOE_NAMES[toes[int(np.argmax(np.asarray(tr.mode_codes)[k, list(toes)] == 0))]]
        raise InfeasibleStep(f"lift-off: toe {toe} leaves the ground in the {phase} at t = {t_start + tr.t[k]:.6g} s, "
                             f"{duration - tr.t[k]:.4g} s before the planned lift-off (mu = {mu:g})")
    for e in tr.contact_events[1:]:
        if e.kind == "touchdown":
            raise InfeasibleStep(f"lift-off: toe {e.toe} left the ground and touches down again in the {phase} at "
                                 f"t = {t_start + e.t:.6g} s (mu = {mu:g})")
    return tr


def _friction(force: Any, duration: float, t_peak: float) -> Any:
    """The planned force's friction demand: exact by :func:`friction_demand`; for the
    proportional shape ``lambda_x = (I_x / I_y) lambda_y`` the ratio is ``|I_x / I_y|``
    wherever the force pushes (attained everywhere; reported at the peak)."""
    if force.shape != "proportional":
        return friction_demand(force.x, force.y, duration)
    ratio = abs(float(force.impulse[0]) / float(force.impulse[1]))
    return FrictionDemand(ratio, float(t_peak), ratio, float(t_peak), HIGH_FORCE_SHARE)


def _flight(robot: Any, name: str, arriving: str, t_start: float, q0: np.ndarray, qd0: np.ndarray,
            pieces: Sequence["_Path"], spine: "_Spine", dt: float) -> _Segments:
    from .. import ConstraintError, SimulationError

    phase = f"flight {name}"
    bounds = [0.0] + _knots(list(pieces) + [spine], t_start, FLIGHT_CAP) + [FLIGHT_CAP]
    seg = _Segments()
    q, qd = q0, qd0
    for a, b in zip(bounds[:-1], bounds[1:]):
        rows: List[Any] = []
        for pc in pieces:
            rows += pc.rows(t_start, t_start + a)
        rows += spine.rows(t_start, t_start + a)
        try:
            tr = robot.simulate(q, qd, t0=a, t_end=b, dt=dt, constraints=rows, events=("touchdown",))
        except (ConstraintError, SimulationError) as exc:
            raise InfeasibleStep(f"the {phase} cannot be simulated: {exc}") from None
        seg.add(tr)
        q, qd = tr.q[-1], tr.qd[-1]
        if tr.event == "touchdown":
            break
        # a toe that starts a run on the ground is not watched by the event until it has risen
        if float(np.asarray(robot.toe_positions(q))[:, 1].min()) <= BELOW_GROUND_TOL:
            break
    tr = seg.last
    _check_heights(robot, seg.cat("q"), t_start + seg.cat("t"), range(4), phase, touching_is_footfall=False)
    if tr.event != "touchdown":
        raise InfeasibleStep(f"no touch-down within {FLIGHT_CAP} s of the {phase}")
    toe = tr.event_toe
    if _TOE_NAMES.index(toe) not in _PAIR_TOES[arriving]:
        raise InfeasibleStep(f"wrong footfall: toe {toe} touches down first in the {phase} "
                             f"(t = {t_start + tr.event_time:.6g} s), not the {arriving} pair")
    P = np.asarray(robot.toe_positions(tr.q[-1]))
    dep = _PAIR_TOES["back" if arriving == "front" else "front"]
    if float(P[list(dep), 1].min()) <= BELOW_GROUND_TOL:
        raise InfeasibleStep(f"wrong footfall: all four toes reach the ground together at the end of the {phase} "
                             f"(t = {t_start + tr.event_time:.6g} s)")
    return seg


def _impact(robot: Any, pair: str, t: float, q: np.ndarray, qd: np.ndarray, pieces: Sequence[_Path],
            spine: "_Spine", mu: Optional[float] = None, locked: bool = False) -> ImpactRecord:
    """The plastic touch-down impact onto the arriving pair, with the swing servos' rows and the
    spine's (:meth:`_Spine.impact_rows`; ``locked``: a passive spine's rate is stopped)."""
    from .. import ConstraintError

    toes = _PAIR_TOES[pair]
    P = np.asarray(robot.toe_positions(q))
    rows: List[Any] = [ToeContact(_TOE_NAMES[i], point=(float(P[i, 0]), 0.0)) for i in toes]
    for pc in pieces:
        rows += pc.rows(t)
    rows += spine.impact_rows(t, q, locked)
    try:
        qd_plus = np.asarray(robot.impact(q, qd, rows, t=0.0), dtype=float)
    except ConstraintError as exc:
        raise InfeasibleStep(f"the {pair} touch-down impact at t = {t:.6g} s cannot be made: {exc}") from None
    coulomb: Optional[Tuple[np.ndarray, Tuple[str, ...], bool]] = None
    if mu is not None:
        coulomb = _coulomb_impact(robot, pair, t, q, qd, rows[len(toes):], mu, qd_plus)
        qd_plus = coulomb[0]
    # impulses: M (qd+ - qd-) = A^T Lambda
    M = np.asarray(robot.mass_matrix(q), dtype=float)
    J = np.asarray(robot.toe_jacobians(q), dtype=float)
    blocks = [J[i] for i in toes]
    dofs = []
    for pc in pieces:
        dofs += list(pc.dofs)
    n_servo = len(dofs)
    dofs += list(spine.impact_dofs(locked))
    for j in dofs:
        e = np.zeros((1, 12))
        e[0, j] = 1.0
        blocks.append(e)
    A = np.vstack(blocks)
    lam = np.linalg.lstsq(A.T, M @ (qd_plus - qd), rcond=None)[0]
    toe_imp = lam[0:2] + lam[2:4]
    kin0, pot0 = robot.energy(q, qd)
    kin1, pot1 = robot.energy(q, qd_plus)
    dE = float(kin1 - kin0)
    # each row's impulse does lam (v- + v+) / 2 (the impact's energy identity): a servo holds
    # its rate (lam v+), a ground pin and a passive spine's lock stop theirs (lam v- / 2)
    servo = float(sum(lam[4 + k] * qd_plus[j] for k, j in enumerate(dofs[:n_servo])))
    lock = 0.0
    if spine.mode == "passive" and locked:
        lock = float(0.5 * lam[4 + n_servo] * (qd[3] + qd_plus[3]))
    elif spine.mode != "passive":
        servo += float(lam[4 + n_servo] * qd_plus[3])
    if toe_imp[1] < 0.0:
        raise InfeasibleStep(f"a ground that pulls: the {pair} touch-down impulse is {toe_imp[1]:.4g} N s "
                             f"upwards at t = {t:.6g} s")
    if coulomb is not None and dE - servo - lock > IMPACT_GAIN_TOL * max(float(kin0), 1.0):
        # the ground's impulses never do positive work (docs/contact.md, "Energy"): a gain is an error of the solve
        raise RuntimeError(f"the frictional {pair} touch-down impact at t = {t:.6g} s gains {dE - servo - lock:.4g} J "
                           f"from the ground (kinetic energy {float(kin0):.6g} J before)")
    extra: dict = {} if coulomb is None else dict(contact="friction", modes=coulomb[1], slid=coulomb[2])
    return ImpactRecord(pair=pair, t=float(t), q=np.asarray(q, dtype=float).copy(), qd_minus=np.asarray(qd).copy(),
                        qd_plus=qd_plus, toe_impulse=toe_imp, energy_change=dE, toe_work=dE - servo - lock,
                        servo_work=servo, spine_work=lock, friction_ratio=float(abs(toe_imp[0]) / toe_imp[1]) if toe_imp[1] > 0
                        else math.inf, **extra)


#: A toe slower than this [m/s] along the ground after a frictional touch-down is at rest (the
#: friction run's tangential rest threshold, docs/contact.md "Mode selection"; the section's tolerance).
REST_SPEED = 1e-7
#: The largest work [J] of the ground impulses of a frictional touch-down accepted as round-off,
#: relative to the kinetic energy before it (the ground never gives energy).
IMPACT_GAIN_TOL = 1e-9


def _coulomb_impact(robot: Any, pair: str, t: float, q: np.ndarray, qd: np.ndarray, rows: List[Any], mu: float,
                    pinned: np.ndarray) -> Tuple[np.ndarray, Tuple[str, ...], bool]:
    """The arriving pair's frictional plastic impact (``FrictionContact.impact``, the one
    the core's friction run makes at a touch-down; docs/contact.md) with the other rows of
    the impact (the swing servos, the spine): the velocities after it, the pair's modes in
    the impact's last segment, and whether the toes slid during it (the result differs from
    the pinned impact ``pinned``, whose impulse the cone does not hold). InfeasibleStep if
    a toe of the pair takes no impulse, the impact has no unique answer, or the toes still
    slide at its end faster than ``REST_SPEED`` (the stance would start sliding)."""
    from .. import ConstraintError, ContactError
    from ..constraints import FrictionContact

    toes = _PAIR_TOES[pair]
    contact = FrictionContact(tuple(_TOE_NAMES[i] for i in toes), float(mu))
    try:
        qd_plus, modes, _, _ = contact.impact(robot, q, qd, constraints=rows, t=0.0)
    except ContactError as exc:
        raise InfeasibleStep(f"painleve: the {pair} touch-down's frictional impact (mu = {mu:g}) has no unique "
                             f"answer ({exc.kind}) at t = {t:.6g} s: {exc}") from None
    except ConstraintError as exc:
        raise InfeasibleStep(f"the {pair} touch-down impact at t = {t:.6g} s cannot be made: {exc}") from None
    qd_plus = np.asarray(qd_plus, dtype=float)
    pair_modes = tuple(modes[i] for i in toes)
    if "free" in pair_modes:
        raise InfeasibleStep(f"wrong footfall: a {pair} toe takes no impulse at the frictional touch-down at "
                             f"t = {t:.6g} s (modes {pair_modes})")
    v = np.asarray(robot.toe_velocities(q, qd_plus), dtype=float)[list(toes), 0]
    if float(np.max(np.abs(v))) > REST_SPEED:
        raise InfeasibleStep(f"slide: the {pair} toes still slide at {float(np.max(np.abs(v))):.4g} m/s at the end of "
                             f"their frictional touch-down at t = {t:.6g} s (mu = {mu:g}; modes {pair_modes})")
    slid = bool(np.max(np.abs(qd_plus - pinned)) > 1e-9 * (1.0 + float(np.max(np.abs(pinned)))))
    return qd_plus, pair_modes, slid


# --------------------------------------------------------------------------- validation
def _check_options(robot: Any, spine: Any, force_shape: Any, dt: Any) -> Tuple[Any, str, float]:
    from ..constraints import coordinate_index
    from ..robot import Robot

    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    if isinstance(spine, JointTrajectory):
        if coordinate_index(spine.joint) != 3:
            raise ValueError(f"spine: an actuated spine's law is a JointTrajectory on phi_S, got one on {spine.joint!r}")
    elif not isinstance(spine, str) or spine not in SPINE_MODES:
        raise ValueError(f"spine must be one of {SPINE_MODES} or a JointTrajectory on phi_S (an actuated spine, "
                         f"in stride time), got {spine!r}")
    if force_shape not in FORCE_SHAPES:
        raise ValueError(f"force_shape must be one of {FORCE_SHAPES}, got {force_shape!r}")
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) or not math.isfinite(float(dt)):
        raise ValueError(f"dt must be a finite number in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got {dt!r}")
    dt = float(dt)
    if not DT_RANGE[0] <= dt <= DT_RANGE[1]:
        raise ValueError(f"dt must be in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got {dt}")
    return spine, force_shape, dt


def _check_lift(lift: Any) -> float:
    if isinstance(lift, bool) or not isinstance(lift, (int, float, np.floating, np.integer)) \
            or not 0.05 <= float(lift) <= 1.0:
        raise ValueError(f"lift must be a number in [0.05, 1] (a share of the swing time), got {lift!r}")
    return float(lift)


def _check_clearance(clearance: Any) -> Optional[float]:
    if clearance is None:
        return None
    if isinstance(clearance, bool) or not isinstance(clearance, (int, float, np.floating, np.integer)) \
            or not CLEARANCE_RANGE[0] <= float(clearance) <= CLEARANCE_RANGE[1]:
        raise ValueError(f"clearance must be None or a number in [{CLEARANCE_RANGE[0]:g}, {CLEARANCE_RANGE[1]:g}] m "
                         f"(the lifting leg's largest lengthening after its lift-off), got {clearance!r}")
    return float(clearance)


def _check_motor_margin(margin: Any) -> Optional[float]:
    if margin is None:
        return None
    if isinstance(margin, bool) or not isinstance(margin, (int, float, np.floating, np.integer)) \
            or not MOTOR_MARGIN_RANGE[0] <= float(margin) <= MOTOR_MARGIN_RANGE[1]:
        raise ValueError(f"motor_margin must be None or a number in [{MOTOR_MARGIN_RANGE[0]:g}, "
                         f"{MOTOR_MARGIN_RANGE[1]:g}] (the share of the motors' no-load speed and peak torque a "
                         f"swing may use), got {margin!r}")
    return float(margin)


def _swing_motors(robot: Any, margin: Any, swing: str) -> Optional[_SwingMotors]:
    margin = _check_motor_margin(margin)
    if margin is None:
        return None
    if swing != "retract":
        raise ValueError(f"motor_margin is an option of swing='retract' only, got swing={swing!r}")
    return _SwingMotors(robot, margin)


def _check_contact(robot: Any, contact: Any) -> Tuple[str, Optional[float]]:
    """``contact`` checked, and the toes' mu of ``"friction"`` (``robot.limits.mu``; None for ``"bilateral"``)."""
    if not isinstance(contact, str) or contact not in STRIDE_CONTACTS:
        raise ValueError(f"contact must be one of {STRIDE_CONTACTS}, got {contact!r}")
    if contact == "bilateral":
        return contact, None
    lim = getattr(robot, "limits", None)
    if lim is None:
        raise ValueError("contact='friction' takes the toes' mu from robot.limits, but the robot has no limits "
                         "(give it limits, e.g. flexspine.Limits.uniform(..., mu=0.8))")
    return contact, float(lim.mu)


def _check_impact_spine(impact_spine: Any, spine: Any) -> str:
    """``impact_spine`` checked against the spine (an actuated spine's law sets its rate through the impacts)."""
    if not isinstance(impact_spine, str) or impact_spine not in IMPACT_SPINE:
        raise ValueError(f"impact_spine must be one of {IMPACT_SPINE} (the passive spine in the touch-down impacts), "
                         f"got {impact_spine!r}")
    if impact_spine != "free" and isinstance(spine, JointTrajectory):
        raise ValueError(f"impact_spine={impact_spine!r} is an option of a passive (or rigid) spine: an actuated "
                         "spine's law holds its rate through the impacts (impact_spine='free')")
    return impact_spine


def _check_swing(swing: Any, retraction: Any) -> Tuple[str, float]:
    if not isinstance(swing, str) or swing not in SWING_LAWS:
        raise ValueError(f"swing must be one of {SWING_LAWS}, got {swing!r}")
    if isinstance(retraction, bool) or not isinstance(retraction, (int, float, np.floating, np.integer)) \
            or not RETRACTION_RANGE[0] <= float(retraction) <= RETRACTION_RANGE[1]:
        raise ValueError(f"retraction must be a number in [{RETRACTION_RANGE[0]:g}, {RETRACTION_RANGE[1]:g}], "
                         f"got {retraction!r}")
    return swing, float(retraction)


def _spine_for(spine: Any, z: Optional[SectionState]) -> _Spine:
    """The stride's spine, checked against the section state."""
    if isinstance(spine, JointTrajectory):
        if spine.kind == "table" and float(np.asarray(spine.params[0])[0]) > 0.0:
            raise ValueError(f"spine: the table must start at t = 0 (the section) or before, got t[0] = "
                             f"{float(np.asarray(spine.params[0])[0])}")
        sp = _Spine("actuated", spine)
        if sp.path is not None and float(sp.path.t[0]) < 0.0:
            # evaluate the table at the section: cut it there
            t, y, yd = sp.path.t, np.array(sp.path.y[0]), np.array(sp.path.yd[0])
            ang, rate = _hermite(t, y, yd, 0.0)
            keep = t > _KNOT_MERGE
            sp.path = _Path((3,), np.r_[0.0, t[keep]], [np.r_[ang, y[keep]]], [np.r_[rate, yd[keep]]])
        ang, rate = sp.start()
        if z is not None and (abs(ang - z.phi_S) > 1e-9 or abs(rate - z.dphi_S) > 1e-9):
            raise ValueError(f"spine: the law starts at phi_S = {ang:.6g} rad, rate {rate:.6g} rad/s, but the section "
                             f"state has phi_S = {z.phi_S:.6g} rad, dphi_S = {z.dphi_S:.6g} rad/s")
        return sp
    if spine == "rigid" and z is not None and (z.phi_S != 0.0 or z.dphi_S != 0.0):
        raise ValueError(f"spine='rigid' locks phi_S at 0: z must have phi_S = 0 and dphi_S = 0, got "
                         f"{z.phi_S} rad and {z.dphi_S} rad/s")
    return _Spine(spine)


def _hermite(t: np.ndarray, y: np.ndarray, yd: np.ndarray, s: float) -> Tuple[float, float]:
    """Angle and rate of the cubic Hermite table at time ``s`` (inside the table)."""
    k = min(max(int(np.searchsorted(t, s, side="right")) - 1, 0), len(t) - 2)
    h = t[k + 1] - t[k]
    x = (s - t[k]) / h
    y0, y1, m0, m1 = y[k], y[k + 1], yd[k] * h, yd[k + 1] * h
    val = (2 * x ** 3 - 3 * x ** 2 + 1) * y0 + (x ** 3 - 2 * x ** 2 + x) * m0 + (-2 * x ** 3 + 3 * x ** 2) * y1 + (x ** 3 - x ** 2) * m1
    der = ((6 * x * x - 6 * x) * y0 + (3 * x * x - 4 * x + 1) * m0 + (-6 * x * x + 6 * x) * y1 + (3 * x * x - 2 * x) * m1) / h
    return float(val), float(der)


def _as_state(z: Any) -> SectionState:
    if isinstance(z, SectionState):
        return z
    return SectionState.from_vector(z)


def _as_params(p: Any) -> StrideParams:
    if isinstance(p, StrideParams):
        return p
    return StrideParams.from_vector(p)


# --------------------------------------------------------------------------- the map
def stride_map(robot: Any, z: Any, params: Any, *, spine: str = "passive", force_shape: str = "proportional",
               dt: float = 5e-4, swing: str = "hermite", retraction: float = 1.0,
               half_wave: bool = False, lift: float = 1.0,
               clearance: Optional[float] = None,
               motor_margin: Optional[float] = None, contact: str = "bilateral",
               impact_spine: str = "free") -> Tuple[SectionState, StrideRecord]:
    """One stride from the section state ``z``: the next section state and the record.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its k_s is the passive spine's spring).
    z : SectionState or array_like, shape (12,)
        Section state (the state just after a back touch-down impact).
    params : StrideParams or array_like, shape (15,)
        The stride's parameters.
    spine : str or JointTrajectory, default "passive"
        ``"passive"`` (spring only), ``"rigid"`` (locked at 0; ``z`` must have
        phi_S = 0 and dphi_S = 0), or an actuated spine: a
        :class:`~flexspine.constraints.JointTrajectory` on phi_S in stride time (0 at the
        section; a table must start at or before 0), followed exactly, its actuator torque
        beyond the spring the row's multiplier; it must start at ``z``'s phi_S and rate.
    force_shape : str, default "proportional"
        Shape of both stances' planned force (``"fourier"`` or ``"proportional"``,
        :func:`flexspine.takeoff.forces.planned_force`).
    dt : float, default 5e-4
        Largest RK4 step [s], in :data:`DT_RANGE`.
    swing : str, default "hermite"
        The swing law (:data:`SWING_LAWS`, docs/stride.md): ``"hermite"``, one piece from
        each lift-off to the touch-down angles at rest (and one from the section for the
        front legs); ``"retract"``, a lift piece from each lift-off that folds the knee by
        the pair's ``swing_fold`` toward its touch-down hip angle, and a reach piece started
        at the other pair's touch-down (the section for the front legs) that arrives at the
        touch-down angles after the pair's ``swing_time`` with the hip retracting.
    retraction : float, default 1
        ``"retract"`` only: the factor kappa (in :data:`RETRACTION_RANGE`) of the planned
        toe speed backwards relative to the hip at the end of a reach piece, in units of the
        CoM's predicted horizontal speed (1: the toe arrives at about zero ground speed).
    half_wave : bool, default False
        If True each stance's force shape takes ``f = 1 / (2 T)`` from its own duration T (one
        half-wave of eq. 14, the planned normal force never negative) and ``params.frequency``
        is not used; the durations can then change freely.
    lift : float, default 1
        ``"retract"`` only: the share (in (0, 1]) of the swing time at which a lift piece's
        knee is tucked (knee first: smaller values fold the knee faster after the lift-off,
        so that the toe clears the ground at once; 1: knee and hip on one cubic each).
    clearance : float or None, default None
        ``"retract"`` only, opt-in: a lift piece's knee-tuck time is shortened (below
        ``lift`` times the swing time, to at least :data:`LIFT_MIN_TIME`) so that a knee
        still extending at the lift-off overshoots its lift-off angle by no more than what
        lengthens the leg by ``clearance`` [m], and the hips first come to rest so that their
        rotation lowers the toe by at most ``clearance`` (in :data:`CLEARANCE_RANGE`;
        docs/stride.md, "Lift-off clearance"). None: the tuck time is ``lift`` times the swing time.
    motor_margin : float or None, default None
        The motor-aware swing (``swing="retract"`` only, opt-in; in :data:`MOTOR_MARGIN_RANGE`):
        a lift piece brakes each joint to rest no faster than this share of its motor's peak
        torque allows and then moves it at most at this share of the no-load speed; the
        reach's retraction rate is clipped to the same share of the hip's no-load speed
        (docs/stride.md, "The motor-aware swing"). Needs the robot's leg motors. With a
        ``clearance`` the knee brakes no faster than the clearance asks.
    contact : {"bilateral", "friction"}, default "bilateral"
        The ground (``STRIDE_CONTACTS``, docs/stride.md "Ground contact"):
        ``"bilateral"`` holds each stance's toes with ToeContact rows and makes the
        touch-downs plastic impacts onto two pins; ``"friction"`` runs the stances with
        unilateral Coulomb toes of ``robot.limits.mu`` (``FrictionContact``) under the same
        toe-force law and makes the touch-downs the frictional plastic impact. A toe that
        slides, lifts off before the planned end, or a contact without a unique answer
        (Painleve) makes such a stride infeasible.
    impact_spine : {"free", "locked"}, default "free"
        The passive spine in the two touch-down impacts (:data:`IMPACT_SPINE`, docs/stride.md
        "The spine in the impacts"): ``"free"``, no spine row (the spring gives no impulse, the
        spine's rate jumps with the impact); ``"locked"``, the row ``qd_3+ = 0`` is part of
        each impact's set, as the rigid trunk's lock is (a stiff spine whose damper is faster
        than the impact; the spine's stopped motion is impact loss). A rigid spine's impacts
        are the same under both; an actuated spine's law holds its rate through the impacts
        and takes ``"free"`` only.

    Returns
    -------
    z_next : SectionState
        The state just after the next back touch-down impact.
    record : StrideRecord

    Raises
    ------
    TypeError, ValueError
        For a bad argument (named, with its valid range).
    flexspine.numerics.periodic.InfeasibleStep
        If the stride leaves the model's validity: a wrong footfall, a toe below the
        ground, a ground that pulls (planned, simulated or at an impact), a knee past
        straight, no touch-down, a stance the toe-force law cannot hold; with
        ``contact="friction"`` also a slide (reason ``"slide ..."``), an early lift-off
        (``"lift-off ..."``) or Painleve's cases (``"painleve ..."``). ``reason`` says which.

    Examples
    --------
    A hand-made stride of BQR3 with a rigid trunk (the touch-down of Table 5 case 2, its
    consistent take-off as the back stance):

    >>> import flexspine
    >>> from flexspine.stride import SectionState, StrideParams
    >>> z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
    >>> p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
    ...                  -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)
    >>> z1, rec = stride_map(flexspine.Robot.bqr3(), z, p, spine="rigid")
    >>> round(rec.stride_length, 3), round(rec.stride_time, 3), round(z1.phi_B, 3)
    (3.138, 0.725, 0.026)
    >>> abs(rec.energy.residual) < 1e-8 * rec.energy.scale       # the energy book closes
    True
    """
    return _stride_map(robot, z, params, spine=spine, force_shape=force_shape, dt=dt, swing=swing,
                       retraction=retraction, half_wave=half_wave, lift=lift, clearance=clearance,
                       motor_margin=motor_margin, contact=contact, impact_spine=impact_spine)


def _stride_map(robot: Any, z: Any, params: Any, *, spine: Any = "passive", force_shape: str = "proportional",
                dt: float = 5e-4, swing: str = "hermite", retraction: float = 1.0,
                half_wave: bool = False, lift: float = 1.0, book: bool = True,
                clearance: Optional[float] = None,
                motor_margin: Optional[float] = None, contact: str = "bilateral",
                impact_spine: str = "free") -> Tuple[SectionState, StrideRecord]:
    """:func:`stride_map`; without ``book`` the energy book's work terms, the peak torques,
    the motor usage and the limit flags are left out (nan, no flags): the cheaper
    evaluation the periodic solves iterate on (their orbit is re-evaluated with the book)."""
    spine, force_shape, dt = _check_options(robot, spine, force_shape, dt)
    swing, kappa = _check_swing(swing, retraction)
    lift = _check_lift(lift)
    clearance = _check_clearance(clearance)
    if clearance is not None and swing != "retract":
        raise ValueError(f"clearance is an option of swing='retract' only, got swing={swing!r}")
    motor = _swing_motors(robot, motor_margin, swing)
    contact, mu = _check_contact(robot, contact)
    locked = _check_impact_spine(impact_spine, spine) == "locked"
    legs = (float(robot.l1), float(robot.l2))
    z = _as_state(z)
    p = _as_params(params)
    spine_law = _spine_for(spine, z)
    q0, qd0 = z.to_q(robot)
    signs = np.sign(np.sin(q0[[5, 7, 9, 11]]))
    if np.any(np.abs(np.sin(q0[[5, 7, 9, 11]])) < MIN_KNEE_SIN):
        raise InfeasibleStep("a knee is straight at the section (|sin a_k| < 1e-3)")
    P0 = np.asarray(robot.toe_positions(q0))
    if float(P0[:2, 1].min()) <= 0.0:
        raise InfeasibleStep(f"wrong footfall: the front toes are at height {P0[0, 1]:.4g} m at the section "
                             f"(they must be in the air)")
    front_td = (p.a_hF_td, p.a_kF_td)
    back_td = (p.a_hB_td, p.a_kB_td)

    retract = swing == "retract"

    def lift_piece(pair: str, t0: float, q: np.ndarray, qd: np.ndarray) -> _Path:
        td, s, fold = (front_td, p.front_swing_time, p.front_swing_fold) if pair == "front" else \
            (back_td, p.back_swing_time, p.back_swing_fold)
        if not retract:
            return _Piece(pair, t0, q, qd, td, s, fold)
        return _Lift(pair, t0, q, qd, td, s, fold, lift, clearance, legs, motor)

    def reach(pair: str, t0: float, q: np.ndarray, qd: np.ndarray, impulse_x: float) -> _Path:
        td, s = (front_td, p.front_swing_time) if pair == "front" else (back_td, p.back_swing_time)
        if not retract:
            return _Piece(pair, t0, q, qd, td, s)
        limit = None if motor is None else motor.hip_speed
        return _Reach(pair, t0, q, qd, td, s, _retraction_rate(robot, pair, q, qd, td, impulse_x, kappa, limit))

    # 1. back stance
    if not isinstance(half_wave, (bool, np.bool_)):
        raise ValueError(f"half_wave must be True or False, got {half_wave!r}")
    freq_b = 0.5 / p.back_duration if half_wave else p.frequency
    freq_f = 0.5 / p.front_duration if half_wave else p.frequency
    f1 = reach("front", 0.0, q0, qd0, p.back_impulse_x)
    s1, st_b = _stance(robot, "back", 0.0, q0, qd0, p.back_duration, np.array([p.back_impulse_x, p.back_impulse_y]),
                       freq_b, force_shape, f1, spine_law, dt, mu)
    ph1, *w1 = _phase(robot, "back_stance", 0.0, s1, spine_law.mode, book)
    _check_phase(robot, ph1, signs, "back stance", _PAIR_TOES["front"], touching_is_footfall=True)
    t = float(ph1.t[-1])
    # 2. flight A
    qa, qda = ph1.q[-1], ph1.qd[-1]
    b1 = lift_piece("back", t, qa, qda)
    s2 = _flight(robot, "A", "front", t, qa, qda, (f1, b1), spine_law, dt)
    ph2, *w2 = _phase(robot, "flight_a", t, s2, spine_law.mode, book)
    _check_phase(robot, ph2, signs, "flight A", (), touching_is_footfall=False, heights=False)
    t = float(ph2.t[-1])
    # 3. front touch-down
    imp_f = _impact(robot, "front", t, ph2.q[-1], ph2.qd[-1], (b1,), spine_law, mu, locked)
    # 4. front stance (with "retract", the back legs' reach piece starts at the front touch-down)
    b2 = reach("back", t, imp_f.q, imp_f.qd_plus, p.front_impulse_x) if retract else b1
    s3, st_f = _stance(robot, "front", t, imp_f.q, imp_f.qd_plus, p.front_duration,
                       np.array([p.front_impulse_x, p.front_impulse_y]), freq_f, force_shape, b2, spine_law, dt, mu)
    ph3, *w3 = _phase(robot, "front_stance", t, s3, spine_law.mode, book)
    _check_phase(robot, ph3, signs, "front stance", _PAIR_TOES["back"], touching_is_footfall=True)
    t = float(ph3.t[-1])
    # 5. flight B
    qb, qdb = ph3.q[-1], ph3.qd[-1]
    f2 = lift_piece("front", t, qb, qdb)
    s4 = _flight(robot, "B", "back", t, qb, qdb, (b2, f2), spine_law, dt)
    ph4, *w4 = _phase(robot, "flight_b", t, s4, spine_law.mode, book)
    _check_phase(robot, ph4, signs, "flight B", (), touching_is_footfall=False, heights=False)
    t = float(ph4.t[-1])
    # 6. back touch-down: the next section
    imp_b = _impact(robot, "back", t, ph4.q[-1], ph4.qd[-1], (f2,), spine_law, mu, locked)
    try:
        z_next = SectionState.from_q(robot, imp_b.q, imp_b.qd_plus)
    except ValueError as exc:
        raise InfeasibleStep(f"the state after the back touch-down is not a section state: {exc}") from None

    phases = (ph1, ph2, ph3, ph4)
    length = float(np.asarray(robot.toe_positions(imp_b.q))[2, 0] - P0[2, 0])
    T = float(t)
    if not book:
        nan = math.nan
        light = EnergyBook(E_start=nan, E_end=nan, actuator_work=np.full(9, nan), positive_work=nan, absolute_work=nan,
                           impact_servo_work=float(imp_f.servo_work + imp_b.servo_work),
                           impact_loss=float(imp_f.toe_work + imp_b.toe_work + imp_f.spine_work + imp_b.spine_work),
                           damping=0.0, spring_start=nan,
                           spring_end=nan, residual=nan, cost_of_transport=nan, cost_of_transport_absolute=nan,
                           electrical_work=nan, cost_of_transport_electrical=nan,
                           impact_spine_loss=float(imp_f.spine_work + imp_b.spine_work))
        return z_next, StrideRecord(z_start=z, z_end=z_next, phases=phases, impacts=(imp_f, imp_b),
                                    stances=(st_b, st_f), energy=light, stride_length=length, stride_time=T,
                                    average_speed=length / T, peak_torques=np.full(9, nan), spine=spine_law.mode,
                                    dt=dt, torque_usage=np.full(9, nan), flags=(), contact=contact)
    work = np.sum([ph.work for ph in phases], axis=0)
    pos_abs = [w1, w2, w3, w4]
    kin0, pot0 = robot.energy(q0, qd0)
    kin1, pot1 = robot.energy(imp_b.q, imp_b.qd_plus)
    E0, E1 = float(kin0 + pot0), float(kin1 + pot1)
    servo = imp_f.servo_work + imp_b.servo_work
    spine_loss = imp_f.spine_work + imp_b.spine_work
    loss = imp_f.toe_work + imp_b.toe_work + spine_loss
    spring = lambda phi: 0.5 * float(robot.k_s) * phi * phi  # noqa: E731
    weight = float(robot.total_mass) * float(robot.g)
    pos = float(sum(w[0] for w in pos_abs))
    ab = float(sum(w[1] for w in pos_abs))
    el = float(sum(w[2] for w in pos_abs))
    damping = float(sum(w[3] for w in pos_abs))
    cot = pos / (weight * length) if length > 0 else math.inf
    cot_abs = ab / (weight * length) if length > 0 else math.inf
    cot_el = (el / (weight * length) if length > 0 else math.inf) if math.isfinite(el) else math.nan
    energy_book = EnergyBook(E_start=E0, E_end=E1, actuator_work=work, positive_work=pos, absolute_work=ab,
                      impact_servo_work=float(servo), impact_loss=float(loss), damping=damping,
                      spring_start=spring(z.phi_S), spring_end=spring(z_next.phi_S),
                      residual=float(E1 - E0 - (float(np.sum(work)) + servo + loss + damping)),
                      cost_of_transport=cot, cost_of_transport_absolute=cot_abs, electrical_work=el,
                      cost_of_transport_electrical=cot_el, impact_spine_loss=float(spine_loss))
    peak = np.max(np.abs(np.vstack([ph.torques for ph in phases])), axis=0)
    flags: List[str] = []
    mu = getattr(getattr(robot, "limits", None), "mu", None)
    if mu is not None:
        for st in (st_b, st_f):
            if st.friction.mu > mu:
                flags.append(f"{st.pair} stance needs mu = {st.friction.mu:.3g} > the toes' mu = {mu:.3g}")
        for im in (imp_f, imp_b):        # a pinned touch-down's impulse outside the cone: the toes would slide
            if contact == "bilateral" and im.friction_ratio > mu:
                flags.append(f"{im.pair} touch-down impulse needs mu = {im.friction_ratio:.3g} > the toes' "
                             f"mu = {mu:.3g}")
    if length <= 0.0:
        flags.append(f"the stride does not advance (length {length:.4g} m)")
    usage = np.full(9, math.nan)
    motors = _motors(robot, spine_law.mode)
    if motors is not None:
        tau_all = np.vstack([ph.torques for ph in phases])
        rate_all = np.vstack([_rates(ph.qd) for ph in phases])
        for k, mo in enumerate(motors):
            if mo is None:
                continue
            usage[k] = float(np.max(mo.usage(tau_all[:, k], rate_all[:, k])))
            if math.isinf(usage[k]):     # driving at or past the no-load speed
                flags.append(f"{ACTUATORS[k]} drives past its motor's no-load speed {mo.no_load_speed:.4g} rad/s, "
                             "where its torque-speed envelope is zero")
            elif usage[k] > 1.0:
                flags.append(f"{ACTUATORS[k]} asks {usage[k]:.4g} x its motor's torque-speed envelope")
    lim = getattr(robot, "limits", None)
    if lim is not None:
        q_all = np.vstack([ph.q for ph in phases])
        for jl in lim:
            col = q_all[:, jl.index]
            lo, hi = float(col.min()), float(col.max())
            if lo < jl.lo or hi > jl.hi:
                flags.append(f"{jl.joint} leaves its range [{jl.lo:.4g}, {jl.hi:.4g}] rad (reaches "
                             f"{lo:.4g} .. {hi:.4g} rad)")
    rec = StrideRecord(z_start=z, z_end=z_next, phases=phases, impacts=(imp_f, imp_b), stances=(st_b, st_f),
                       energy=energy_book, stride_length=length, stride_time=T, average_speed=length / T,
                       peak_torques=peak, spine=spine_law.mode, dt=dt, torque_usage=usage, flags=tuple(flags),
                       contact=contact)
    return z_next, rec


#: Strides a :class:`StrideMap` keeps (by the exact bits of z, p and its options).
_MEMO_SIZE = 4


class StrideMap:
    """The stride map as a :class:`flexspine.numerics.periodic.ReturnMap`.

    ``StrideMap(robot, spine=..., force_shape=..., dt=...)(z, p)`` is
    ``stride_map(robot, z, p, ...)[0]`` as a vector of ``fields``, with ``p`` in
    ``StrideParams.FIELDS`` order. With a passive spine ``fields`` are all twelve
    ``SectionState.FIELDS``; with a rigid or an actuated spine the spine's angle and rate
    are not free at the section (0, or the law's start) and ``fields`` leave them out (ten
    coordinates, so that ``I - dP/dz`` has no identically zero rows). An actuated spine's
    orbit is periodic only if its law is: the next section's spine state is the law's at the
    stride time (``last_record.z_end``).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    spine : str or JointTrajectory, default "passive"
        As in :func:`stride_map`.
    force_shape : str, default "proportional"
        As in :func:`stride_map`.
    dt : float, default 5e-4
        As in :func:`stride_map` [s].
    swing : str, default "hermite"
        As in :func:`stride_map`.
    retraction : float, default 1
        As in :func:`stride_map`.
    half_wave : bool, default False
        As in :func:`stride_map`.
    lift : float, default 1
        As in :func:`stride_map`.
    clearance : float or None, default None
        As in :func:`stride_map` [m].
    motor_margin : float or None, default None
        As in :func:`stride_map`.
    contact : {"bilateral", "friction"}, default "bilateral"
        As in :func:`stride_map`.
    impact_spine : {"free", "locked"}, default "free"
        As in :func:`stride_map`.

    Attributes
    ----------
    fields : tuple of str
        The section coordinates, in vector order.
    parameters : tuple of str
        ``StrideParams.FIELDS``.
    robot : flexspine.Robot
        The robot.
    spine : str or JointTrajectory
        The spine option.
    force_shape : str
        The force shape.
    dt : float
        The RK4 step [s].
    contact : str
        The ground of the stances and touch-downs.
    impact_spine : str
        The passive spine in the touch-down impacts.
    last_record : StrideRecord or None
        The record of the last successful evaluation.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.numerics.periodic import ReturnMap
    >>> m = StrideMap(flexspine.Robot.bqr3(), spine="rigid")
    >>> isinstance(m, ReturnMap), len(m.fields), len(m.parameters)
    (True, 10, 15)
    """

    parameters = StrideParams.FIELDS

    def __init__(self, robot: Any, *, spine: Any = "passive", force_shape: str = "proportional", dt: float = 5e-4,
                 swing: str = "hermite", retraction: float = 1.0, half_wave: bool = False, lift: float = 1.0,
                 clearance: Optional[float] = None, motor_margin: Optional[float] = None,
                 contact: str = "bilateral", impact_spine: str = "free"):
        self.spine, self.force_shape, self.dt = _check_options(robot, spine, force_shape, dt)
        self.contact = _check_contact(robot, contact)[0]
        self.impact_spine = _check_impact_spine(impact_spine, self.spine)
        self.swing, self.retraction = _check_swing(swing, retraction)
        if not isinstance(half_wave, (bool, np.bool_)):
            raise ValueError(f"half_wave must be True or False, got {half_wave!r}")
        self.half_wave = bool(half_wave)
        self.lift = _check_lift(lift)
        self.clearance = _check_clearance(clearance)
        if self.clearance is not None and self.swing != "retract":
            raise ValueError(f"clearance is an option of swing='retract' only, got swing={self.swing!r}")
        _swing_motors(robot, motor_margin, self.swing)
        self.motor_margin = _check_motor_margin(motor_margin)
        #: Whether each evaluation computes the energy book and the limit flags (``last_record``);
        #: the periodic solves set it to False while they iterate (about a third cheaper).
        self.book = True
        self.robot = robot
        self.last_record: Optional[StrideRecord] = None
        self._memo: "dict[tuple, Tuple[np.ndarray, StrideRecord]]" = {}
        if isinstance(self.spine, str) and self.spine == "passive":
            self._spine_start: Optional[Tuple[float, float]] = None
        elif isinstance(self.spine, str):
            self._spine_start = (0.0, 0.0)
        else:
            sp = _spine_for(self.spine, None)
            self._spine_start = sp.start()
        keep = [n for n in SectionState.FIELDS if self._spine_start is None or n not in ("phi_S", "dphi_S")]
        self.fields: Tuple[str, ...] = tuple(keep)
        self._index = [SectionState.FIELDS.index(n) for n in keep]

    def state(self, z: Any) -> SectionState:
        """The section state of a vector of ``fields``.

        Parameters
        ----------
        z : array_like, shape (len(fields),)
            Section coordinates.

        Returns
        -------
        SectionState

        Examples
        --------
        >>> import flexspine
        >>> m = StrideMap(flexspine.Robot.bqr3(), spine="rigid")
        >>> m.state(np.arange(10.0)).phi_S, m.state(np.arange(10.0)).a_hF
        (0.0, 1.0)
        """
        v = np.asarray(z, dtype=float)
        if v.shape != (len(self.fields),):
            raise ValueError(f"z must have shape ({len(self.fields)},) (fields {self.fields}), got {v.shape}")
        full = np.zeros(len(SectionState.FIELDS))
        full[self._index] = v
        if self._spine_start is not None:
            full[1], full[7] = self._spine_start
        return SectionState.from_vector(full)

    def vector(self, z: SectionState) -> np.ndarray:
        """The vector of ``fields`` of a section state.

        Parameters
        ----------
        z : SectionState
            Section state.

        Returns
        -------
        ndarray, shape (len(fields),)

        Examples
        --------
        >>> import flexspine
        >>> m = StrideMap(flexspine.Robot.bqr3(), spine="rigid")
        >>> m.vector(m.state(np.arange(10.0))).tolist() == list(range(10))
        True
        """
        return z.to_vector()[self._index]

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        # the same (z, p) and options again (a periodic solve's last iterate, then its record
        # and its Jacobian's replay) give the same stride: kept by their exact bits
        key = (np.asarray(z, dtype=float).tobytes(), np.asarray(p, dtype=float).tobytes(), bool(self.book),
               self.dt, self.force_shape, self.swing, self.retraction, self.half_wave, self.lift, self.clearance,
               self.motor_margin, self.contact, self.impact_spine, id(self.spine), id(self.robot))
        hit = self._memo.get(key)
        if hit is not None:
            self.last_record = hit[1]
            return hit[0].copy()
        z_next, rec = _stride_map(self.robot, self.state(z), StrideParams.from_vector(p), book=self.book,
                                 spine=self.spine, force_shape=self.force_shape, dt=self.dt, swing=self.swing,
                                 retraction=self.retraction, half_wave=self.half_wave, lift=self.lift,
                                 clearance=self.clearance, motor_margin=self.motor_margin, contact=self.contact,
                                 impact_spine=self.impact_spine)
        self.last_record = rec
        out = self.vector(z_next)
        if len(self._memo) >= _MEMO_SIZE:
            _forget_oldest(self._memo)
        self._memo[key] = (out.copy(), rec)
        return out

    def __repr__(self) -> str:
        return (f"StrideMap(robot={self.robot.name!r}, spine={self.spine!r}, force_shape={self.force_shape!r}, "
                f"dt={self.dt:g}, swing={self.swing!r}, retraction={self.retraction:g}"
                + (f", impact_spine={self.impact_spine!r})" if self.impact_spine != "free" else ")"))
