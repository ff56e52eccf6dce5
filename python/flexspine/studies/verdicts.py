"""Each run of the flight-phase experiment against the model's validity and the robot's limits.

docs/model.md section 10: a run that leaves the model's validity (a toe below the ground,
no lift-off, a ground that pulls, friction beyond mu, a joint beyond its range, a torque
beyond its motor's envelope) is marked infeasible with its reason, and no number of it
enters a claim, a direction, an average or a design comparison as if it were valid.
:func:`method_verdict` gives a method's result of one case and trunk its verdict, stored
in its summary under the sweep's names (``feasible``, ``infeasible_reason``; docs/outputs.md):

* **full model** (``full``): :attr:`~flexspine.paper.fullmodel.FullModelResult.infeasible_reason`
  (a front toe below the ground, no lift-off, a toe below the ground in the flight, a
  capped flight) and :func:`flexspine.feasibility.check_feasibility` of its take-off (the
  phase's rows: toes held, front legs locked, spine prescribed or locked) and of its
  locked flight against the robot's limits;
* **consistent take-offs** (``consistent_*``): the run's own ``infeasible_reason`` and
  ``check_feasibility`` of the run (take-off and flight);
* **the paper's method** (``paper``): it has no simulated joints, so its ground force is
  checked -- lambda_y < 0 (the ground pulls) and a friction demand beyond mu -- and a
  flexed trunk's rows, synthesised from the full model's take-off force, carry the full
  take-off's toes below the ground. Its numbers stay the paper's method's.

A robot without limits (``limits=None``) is checked for the model's validity alone: toes
below the ground, no lift-off, a ground that pulls, an unbounded friction demand.

"mu needed" (``friction_ratio``) is reported as a number only where it is finite and does
not depend on the step: exactly for the analytic forces (the rigid plan's Fourier fits,
the consistent plans' forces), and for a sampled force only when its supremum is attained
in the loaded part of the stance, where lambda_y is at least :data:`LOADED_SHARE` of its
peak. Where the supremum sits at a vanishing lambda_y with lambda_x != 0 the true value is
unbounded and the sampled one grows as dt shrinks: ``friction_bounded`` is False and
``friction_note`` says why; an unbounded demand is itself a reason (it exceeds every mu).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any, Dict, List, Tuple

import numpy as np

from ..takeoff.forces import sampled_friction_demand

__all__ = ["method_verdict", "full_reasons", "friction_bound", "compact_reasons", "short_reason", "reason_names",
           "LOADED_SHARE", "set_verdict"]

#: A sampled friction supremum is step-independent where lambda_y >= this share of its peak.
LOADED_SHARE = 0.1


def friction_bound(t: np.ndarray, force: np.ndarray, mu: float, t_mu: float) -> Tuple[bool, str]:
    """Whether a sampled force's friction supremum ``mu`` (at ``t_mu``) is finite and step-independent.

    Parameters
    ----------
    t : numpy.ndarray
        (n,) sample times [s].
    force : numpy.ndarray
        (n, 2) ground force (lambda_x, lambda_y) [N].
    mu, t_mu : float
        The supremum of |lambda_x| / lambda_y and where it is attained
        (:func:`flexspine.takeoff.forces.sampled_friction_demand`).

    Returns
    -------
    (bool, str)
        True and "" where it is bounded; False and the reason otherwise.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> f = np.column_stack([np.full(11, 10.0), 100.0 * (1.0 - t) + 1e-9])   # lambda_y -> 0, lambda_x does not
    >>> friction_bound(t, f, 1e10, 1.0)[0]
    False
    >>> friction_bound(t, np.column_stack([0.5 * f[:, 1], f[:, 1]]), 0.5, 0.0)
    (True, '')
    """
    t = np.asarray(t, dtype=float)
    f = np.asarray(force, dtype=float)
    if f.ndim != 2 or f.shape[0] != t.size or t.size == 0:
        raise ValueError(f"force must have shape ({t.size}, 2) for t of {t.size} samples, got {f.shape}")
    if not math.isfinite(mu):
        return False, ("unbounded: lambda_y reaches 0 with lambda_x != 0" if math.isinf(mu)
                       else "unbounded: the ground force never pushes")
    top = float(np.max(f[:, 1]))
    ly = float(np.interp(t_mu, t, f[:, 1])) if math.isfinite(t_mu) else math.nan
    if not (top > 0.0 and ly >= LOADED_SHARE * top):
        return False, (f"unbounded: the supremum {mu:.3g} of |lambda_x| / lambda_y is at t = {t_mu:.4g} s, where "
                       f"lambda_y = {ly:.4g} N is below {LOADED_SHARE:g} of its peak {top:.4g} N: it grows as the "
                       "step shrinks")
    return True, ""


def _limits(robot: Any) -> Any:
    return getattr(robot, "limits", None)


def _full_phases(full: Any) -> List[Any]:
    """The full model's take-off and flight as phases of :func:`check_feasibility`."""
    from ..constraints import JointLock
    from ..paper.fullmodel import _LOCKED_IN_FLIGHT

    tk, fl = full.takeoff, full.flight
    phases = [SimpleNamespace(t=tk.t, q=tk.q, qd=tk.qd, u=tk.u, toe_forces=tk.toe_forces, multipliers=tk.multipliers,
                              constraints=tuple(full.plan.constraints), event="liftoff")]
    if len(fl.t):
        q_lo = fl.q[0]
        locks = tuple(JointLock(i, angle=float(q_lo[i])) for i in _LOCKED_IN_FLIGHT)
        mult = np.asarray(fl.multipliers, dtype=float)
        if mult.ndim != 2 or mult.shape[1] != len(locks):      # no lock torques recorded: the ranges and the toes only
            locks, mult = (), np.zeros((len(fl.t), 0))
        phases.append(SimpleNamespace(t=fl.t, q=fl.q, qd=fl.qd, u=fl.u, toe_forces=fl.toe_forces, multipliers=mult,
                                      constraints=locks, event=str(full.flight_end)))
    return phases


def _limit_reasons(robot: Any, run: Any) -> List[str]:
    """check_feasibility's reasons; without limits, a ground that pulls alone (the model's validity)."""
    from ..feasibility import check_feasibility

    if _limits(robot) is None:
        return _pull_reasons(run)
    return compact_reasons(check_feasibility(robot, run).reasons)


def _pull_reasons(run: Any) -> List[str]:
    """lambda_y < 0 on a held toe (beyond check_feasibility's force tolerance), for a robot without limits."""
    from ..feasibility import FORCE_RTOL, _held_toes, _phases
    from ..constraints import TOE_NAMES

    phases = _phases(run)
    forces = [ph.toe_forces[np.isfinite(ph.toe_forces)] for ph in phases]
    tol = FORCE_RTOL * max([1.0] + [float(np.max(np.abs(f))) for f in forces if f.size])
    worst: Dict[str, Tuple[float, float]] = {}
    for ph in phases:
        for i in _held_toes(ph):
            fy = ph.toe_forces[:, i, 1]
            bad = np.flatnonzero(fy < -tol)
            if bad.size:
                k = int(bad[np.argmin(fy[bad])])
                if TOE_NAMES[i] not in worst or fy[k] < worst[TOE_NAMES[i]][0]:
                    worst[TOE_NAMES[i]] = (float(fy[k]), float(ph.t[k]))
    if not worst:
        return []
    toe = min(worst, key=lambda n: worst[n][0])
    return [f"ground_pulls {', '.join(worst)}: lambda_y {worst[toe][0]:.4g} N < 0 N (worst at {worst[toe][1]:.4g} s"
            + (f" at {toe})" if len(worst) > 1 else ")")]


def compact_reasons(violations: Any) -> List[str]:
    """One line per kind of :class:`~flexspine.feasibility.Violation`: every joint or toe of that
    kind, and the worst of them described (value, limit, times).

    Parameters
    ----------
    violations : sequence of flexspine.feasibility.Violation
        The reasons of a :class:`~flexspine.feasibility.Feasibility`.

    Returns
    -------
    list of str
        One line per kind, in the order the kinds first appear.

    Examples
    --------
    >>> from flexspine.feasibility import Violation
    >>> compact_reasons([Violation("ground_pulls", "BL", -2.0, 0.0, 0.1, 0.2, 0.2, 0.1),
    ...                  Violation("ground_pulls", "BR", -3.0, 0.0, 0.1, 0.2, 0.2, 0.1)])
    ['ground_pulls BL, BR: lambda_y -3 N < 0 N, t = 0.1 to 0.2 s (worst at 0.2 s) at BR']
    """
    by_kind: Dict[str, List[Any]] = {}
    for v in violations:
        by_kind.setdefault(v.kind, []).append(v)
    out = []
    for kind, vs in by_kind.items():
        worst = max(vs, key=lambda v: v.severity)
        wheres = ", ".join(dict.fromkeys(v.where for v in vs))
        text = worst.describe()[len(f"{kind} {worst.where}: "):]
        out.append(f"{kind} {wheres}: {text}" + (f" at {worst.where}" if len(vs) > 1 else ""))
    return out


def _force_reasons(summary: Any, robot: Any, m0g: float) -> List[str]:
    """The ground-force reasons of a method without simulated joints (the paper's)."""
    out = []
    lo = float(summary.min_lambda_y)
    if lo < 0.0:
        out.append(f"ground_pulls: lambda_y {lo * m0g:.4g} N < 0 N")
    lim = _limits(robot)
    mu = float(summary.friction_ratio)
    if lim is not None and summary.get("friction_bounded", True) and math.isfinite(mu) and mu > lim.mu:
        out.append(f"friction: |lambda_x| / lambda_y {mu:.4g} > mu {lim.mu:.4g}")
    return out


def full_reasons(full: Any) -> List[str]:
    """The reasons a full-model run (:class:`~flexspine.paper.fullmodel.FullModelResult`) is
    infeasible: its own ``infeasible_reason`` and its take-off and flight against its robot's limits.

    Parameters
    ----------
    full : flexspine.paper.fullmodel.FullModelResult
        The run.

    Returns
    -------
    list of str
        Empty for a feasible run (the friction bound aside: :func:`friction_bound`).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5, flexible_flight
    >>> full = flexible_flight(table5()[0], math.radians(-15), dt=2e-3).full.detail
    >>> [r.split(" ")[0] for r in full_reasons(full)]
    ['ground_pulls', 'friction']
    """
    reasons = [full.infeasible_reason] if full.infeasible_reason else []
    return reasons + _limit_reasons(full.plan.robot, _full_phases(full))


def method_verdict(method: Any, run: Any, robot: Any) -> Tuple[bool, str]:
    """The verdict of one method's result of one case and trunk (module docstring).

    Parameters
    ----------
    method : flexspine.paper.flexible.MethodResult
        ``paper``, ``full`` or a ``consistent_*`` result; its summary must hold
        ``friction_bounded`` and ``friction_note`` (:func:`set_verdict` sets them first).
    run : flexspine.paper.flexible.FlexibleFlightResult
        The case and trunk it belongs to.
    robot : flexspine.Robot
        The experiment's robot (its limits; the simulated runs check against their own
        robot, which has the same limits).

    Returns
    -------
    (bool, str)
        ``(feasible, infeasible_reason)``; the reason is "" for a feasible run, else the
        reasons joined by "; ".

    Examples
    --------
    >>> import math, flexspine
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment([table5()[0]], [math.radians(-15)], dt=2e-3, workers=1, consistent=False,
    ...                  compare_variants=False)
    >>> rigid = res.run(1, None)
    >>> method_verdict(rigid.paper, rigid, flexspine.Robot.bqr3())
    (True, '')
    """
    s = method.summary
    m0g = float(robot.m0) * float(robot.g)
    reasons: List[str] = []
    if method.method == "paper":
        if run.phi_s0 is not None:
            from ..sweep.methods import takeoff_verdict

            below = takeoff_verdict(run.full.detail.takeoff.t, run.full.detail.takeoff.toe_height)
            if below:
                reasons.append(f"its force is the full take-off's, where {below}")
        reasons += _force_reasons(s, robot, m0g)
    elif method.method == "full":
        reasons += full_reasons(method.detail)
    else:
        detail = method.detail
        if getattr(detail, "infeasible_reason", ""):
            reasons.append(str(detail.infeasible_reason))
        reasons += _limit_reasons(getattr(detail, "robot", robot), detail)
    if not s.get("friction_bounded", True):
        reasons.append(f"mu needed {s.get('friction_note', 'unbounded')}")
    return (not reasons), "; ".join(reasons)


def set_verdict(method: Any, run: Any, robot: Any, exact_friction: bool) -> None:
    """Store the verdict and the friction bound in ``method.summary`` (the sweep's names).

    Sets ``friction_bounded`` (bool), ``friction_note`` (str, "" where bounded),
    ``feasible`` (bool) and ``infeasible_reason`` (str, "" where feasible).

    Parameters
    ----------
    method : flexspine.paper.flexible.MethodResult
        The method's result (its summary is updated in place).
    run : flexspine.paper.flexible.FlexibleFlightResult
        Its case and trunk.
    robot : flexspine.Robot
        The experiment's robot.
    exact_friction : bool
        True where ``friction_ratio`` is the analytic force's exact supremum.

    Examples
    --------
    >>> import math, flexspine
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment([table5()[0]], [math.radians(-15)], dt=2e-3, workers=1, consistent=False,
    ...                  compare_variants=False)      # experiment() has set every verdict already
    >>> run = res.run(1, math.radians(-15))
    >>> set_verdict(run.full, run, flexspine.Robot.bqr3(), exact_friction=False)
    >>> run.full.summary.feasible, run.full.summary.infeasible_reason.split(":")[0]
    (False, 'ground_pulls BL, BR')
    """

    s = method.summary
    mu = float(s.friction_ratio)
    if exact_friction:
        bounded, note = (True, "") if math.isfinite(mu) else (False, "unbounded: lambda_y reaches 0 with lambda_x != 0")
    else:
        t = np.asarray(method.takeoff.t, dtype=float)
        force = np.asarray(method.takeoff.force, dtype=float)
        d = sampled_friction_demand(t, force)
        bounded, note = friction_bound(t, force, float(d.mu), float(d.t_mu))
    s.friction_bounded, s.friction_note = bool(bounded), note
    ok, reason = method_verdict(method, run, robot)
    s.feasible, s.infeasible_reason = bool(ok), reason


def short_reason(reason: str) -> str:
    """The reasons of an ``infeasible_reason`` by name only (each part's text before its first colon).

    Parameters
    ----------
    reason : str
        An ``infeasible_reason`` (reasons joined by "; ").

    Returns
    -------
    str
        The names joined by "; ", each once.

    Examples
    --------
    >>> short_reason("no lift-off: the back toes move into the ground; friction BL, BR: |lambda_x| / lambda_y 9 > 0.8")
    'no lift-off; friction BL, BR'
    >>> short_reason("")
    ''
    """
    parts = [p.strip() for p in str(reason).split("; ") if p.strip()]
    names = []
    for p in parts:
        name = p.split(":", 1)[0].strip()
        if name.startswith("its force is the full take-off's"):
            name = "the full take-off's toes below the ground"
        elif name == "take-off":
            name = "toes below the ground (take-off)"
        elif name == "flight" and "below the ground" in p:
            name = "toes below the ground (flight)"
        elif name == "flight":
            name = "flight capped"
        names.append(name)
    return "; ".join(dict.fromkeys(names))


def reason_names(reason: str) -> List[str]:
    """The reasons of an ``infeasible_reason`` by kind: a limit's kind without its joints or toes
    (``torque``, ``friction``, ...), the model's reasons by name (:func:`short_reason`).

    Parameters
    ----------
    reason : str
        An ``infeasible_reason``.

    Returns
    -------
    list of str
        The names, each once, in order.

    Examples
    --------
    >>> reason_names("torque a_hBL, a_hBR: |tau| 254 N m > 208 N m; take-off: toes FL, FR below the ground")
    ['torque', 'toes below the ground (take-off)']
    """
    from ..feasibility import KINDS

    out = []
    for p in short_reason(reason).split("; "):
        if p:
            head = p.split(" ")[0]
            out.append(head if head in KINDS else p)
    return list(dict.fromkeys(out))
