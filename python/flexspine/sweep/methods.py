"""The methods a sweep can run, by name: one function per method from a prepared case.

A method turns a :class:`CaseContext` (the case's rigid plan, take-off plan and, where
``needs_simulation``, the full model's simulated take-off and flight) into the scalar
summary of ``flexspine reproduce``'s ``results.csv`` summary rows.  Adding a method is
one :func:`register` call::

    register(Method("consistent", "consistent take-off", needs_simulation=False,
                    run=lambda ctx: my_summary(ctx)))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Optional, Tuple

import numpy as np

__all__ = ["Method", "CaseContext", "METHODS", "register", "method_names"]


@dataclass
class CaseContext:
    """Everything the methods of one case share.

    ``row`` the grid row; ``case`` the Table5Case; ``robot`` the case's robot (before
    k_s); ``rigid`` the RigidFlight; ``phi`` [rad] or None (rigid trunk); ``plan`` the
    TakeoffPlan; ``full`` the FullModelResult (None until simulated); ``dt`` [s];
    ``cache`` per-chunk values shared by the cases of one rigid plan.
    """

    row: Dict[str, Any]
    case: Any
    robot: Any
    rigid: Any
    phi: Optional[float]
    plan: Any
    dt: float
    knee: str = "forward"
    full: Any = None
    cache: Dict[Any, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Method:
    """A named method: ``run(ctx) -> dict`` of scalar metrics (see store.METRICS).

    ``status(ctx, metrics)`` returns ``(status, reason)`` of a result that exists but is
    not a regular one (``("ok", "")`` when omitted); ``needs_simulation``: the method uses
    ``ctx.full`` (the simulated take-off and flight).
    """

    name: str
    label: str
    run: Callable[[CaseContext], Dict[str, Any]]
    needs_simulation: bool = True
    status: Optional[Callable[[CaseContext, Dict[str, Any]], Tuple[str, str]]] = None


METHODS: Dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (its name must be new)."""
    if method.name in METHODS:
        raise ValueError(f"method {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def method_names() -> Tuple[str, ...]:
    """Names of the registered methods, in registration order."""
    return tuple(METHODS)


def _paper(ctx: CaseContext) -> Dict[str, Any]:
    from flexspine.paper.coordinates import rigid_coordinates
    from flexspine.paper.flexible import paper_rigid, paper_synthesis
    from flexspine.paper.torques import rigid_torques

    plan = ctx.plan
    if ctx.phi is None:
        key = ("paper_rigid", id(ctx.rigid), plan.torques)
        if key not in ctx.cache:
            ctx.cache[key] = paper_rigid(ctx.rigid, torques=plan.torques, robot=ctx.robot)
        return dict(ctx.cache[key].summary)
    t = np.asarray(ctx.full.takeoff.t, dtype=float)
    key = ("grid", id(ctx.rigid), plan.torques, len(t), float(t[-1]))
    if key not in ctx.cache:
        ctx.cache[key] = (rigid_coordinates(ctx.rigid, t=t, knee=ctx.knee),
                          rigid_torques(ctx.rigid, variant=plan.torques, t=t, knee=ctx.knee))
    rg, tg = ctx.cache[key]
    return paper_synthesis(ctx.rigid, ctx.full, plan.spine_motion, plan.start, dt=ctx.dt, robot=ctx.robot,
                           rigid_grid=rg, torque_grid=tg).summary


def _full(ctx: CaseContext) -> Dict[str, Any]:
    from flexspine.paper.flexible import full_method

    s = full_method(ctx.full, ctx.plan.robot).summary
    u = np.asarray(ctx.full.takeoff.u, dtype=float)
    s["peak_back_hip_torque"] = float(np.max(np.abs(u[:, [4, 6]]))) if u.size else float("nan")
    s["peak_back_knee_torque"] = float(np.max(np.abs(u[:, [5, 7]]))) if u.size else float("nan")
    return s


register(Method("paper", "paper's method (eq. 24-26, eq. 9; the rigid plan for the rigid trunk)", _paper))
def _full_status(ctx: CaseContext, metrics: Dict[str, Any]) -> Tuple[str, str]:
    if not ctx.full.left_ground:
        return "no_liftoff", "the lift-off impact leaves the back toes moving into the ground: no flight"
    return "ok", ""


register(Method("full", "full 12-DOF model (simulated take-off, plastic lift-off, free flight)", _full,
                status=_full_status))
