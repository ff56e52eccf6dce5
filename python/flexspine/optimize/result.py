"""The one result record of :mod:`flexspine.optimize`: :class:`OptimizationResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Tuple

from .._repr import short_repr

__all__ = ["OptimizationResult", "KKT_TOLERANCE", "VIOLATION_TOLERANCE", "RESIMULATION_TOLERANCE",
           "START_AGREEMENT", "REAL_CONTACT", "real_contact_reason"]

#: Largest relative KKT residual of an accepted optimum.
KKT_TOLERANCE = 1e-6
#: Largest constraint violation of an accepted optimum (constraints in the units of docs/optimize.md).
VIOLATION_TOLERANCE = 1e-8
#: Largest relative difference between the objective and its independent re-simulation.
RESIMULATION_TOLERANCE = 1e-3
#: Starts whose optima lie within this relative spread agree.
START_AGREEMENT = 0.01
#: The real-contact model every optimum is re-simulated on: unilateral Coulomb toes of the
#: robot's ``limits.mu`` with frictional plastic touch-downs (docs/contact.md, docs/optimize.md).
REAL_CONTACT = "friction"


@dataclass(frozen=True)
class OptimizationResult:
    """The best motion of one design under the limits (docs/optimize.md).

    Attributes
    ----------
    problem : str
        ``"takeoff"`` or ``"stride"``.
    design : str
        ``"rigid"``, ``"passive"`` or ``"actuated"``.
    objective : str
        The objective's name (``"distance"``, ``"apex"``, ``"speed"``, ``"cot"``).
    value : float
        The objective at the optimum, in its unit (m, m/s, or dimensionless); nan when no
        start converged.
    variables : dict of str to float
        The optimal variables in their own units.
    status : str
        IPOPT's return status of the best start (or the reason no start converged).
    converged : bool
        IPOPT succeeded and the optimum meets :data:`KKT_TOLERANCE` and
        :data:`VIOLATION_TOLERANCE`.
    kkt_residual, constraint_violation : float
        Computed at the optimum (:func:`flexspine.optimize.nlp.solve_nlp`).
    iterations, evaluations : int
        IPOPT iterations and model runs of the best start.
    start_values : tuple of float
        The optimum of each start (nan: that start did not converge).
    start_spread : float
        ``(max - min) / |best|`` over the converged starts (0 for one).
    starts_agree : bool
        ``start_spread <= START_AGREEMENT``.
    resimulated : float
        The objective of the optimum re-simulated independently (docs/optimize.md).
    resimulation_error : float
        ``|resimulated - value| / max(|value|, 1e-12)``.
    feasible : bool
        The re-simulated run passes :func:`flexspine.feasibility.check_feasibility` (and
        the model's validity), and the real-contact re-simulation agrees with it where the
        pinned rows are inside mu (:func:`real_contact_reason`).
    infeasible_reason : str
        Why not ("" when feasible; the solver's reason when no start converged).
    contact_value : float
        The objective of the optimum run once more on the real-contact model
        (:data:`REAL_CONTACT`: Coulomb toes of ``limits.mu``; docs/optimize.md, "Re-simulation on
        the real contact"); nan when it was not run (no start converged) or did not finish.
    contact_error : float
        ``|contact_value - value| / max(|value|, 1e-12)`` (inf when the real-contact run did not
        finish, nan when it was not run).
    contact_residual : float
        A stride's periodicity on the real contact, ``|P_friction(z*) - z*|_inf`` from the pinned
        optimum's section state z* (nan for a take-off, and when not run).
    contact_event : str
        What the real contact raised ("" for none): a toe that slides, lifts off early, or a
        contact without a unique answer. It makes the optimum infeasible (a reason in
        ``infeasible_reason``, beside a disagreement of the objective beyond
        :data:`RESIMULATION_TOLERANCE`) where the pinned model's own rows put it inside mu
        (:func:`real_contact_reason`); outside, the pinned model's rows or flags already do.
    energy : float
        Touch-down (or section) total energy, kinetic + potential + spring [J].
    gradient : str
        The gradient source (``"central"`` or the callable's name).
    seconds : float
        Wall time of all starts [s].
    detail : Any
        The optimal plan / stride record and its re-simulation.
    """

    problem: str
    design: str
    objective: str
    value: float
    variables: Dict[str, float]
    status: str
    converged: bool
    kkt_residual: float
    constraint_violation: float
    iterations: int
    evaluations: int
    start_values: Tuple[float, ...]
    start_spread: float
    starts_agree: bool
    resimulated: float
    resimulation_error: float
    feasible: bool
    infeasible_reason: str
    energy: float
    gradient: str
    seconds: float
    contact_value: float = math.nan
    contact_error: float = math.nan
    contact_residual: float = math.nan
    contact_event: str = ""
    detail: Any = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        """Converged, re-simulated within :data:`RESIMULATION_TOLERANCE`, and feasible: a result
        that may enter a table, a figure or a claim."""
        return bool(self.converged and self.feasible and math.isfinite(self.value)
                    and self.resimulation_error <= RESIMULATION_TOLERANCE)

    def __repr__(self) -> str:
        return short_repr(self, ok=self.ok)


def real_contact_reason(*, inside: bool, event: str, error: float, residual: float = math.nan,
                        residual_tolerance: float = math.inf) -> str:
    """Why the real-contact re-simulation makes an optimum infeasible, or "" (docs/optimize.md,
    "Re-simulation on the real contact").

    The optimum was found on held toes and pinned touch-downs, whose rows keep every friction
    demand inside mu. Where those rows say it is inside (``inside``), the Coulomb toes must give
    the same motion: an event of the real contact, an objective that differs by more than
    :data:`RESIMULATION_TOLERANCE`, or (a stride) a periodicity residual above
    ``residual_tolerance`` is a disagreement of the two models, and the reason. Where the rows
    say it is outside, the pinned model's own rows or flags mark the optimum already, and the
    real contact's event is reported only (``OptimizationResult.contact_event``).

    Parameters
    ----------
    inside : bool
        The pinned model's friction rows (stances and touch-down impulses) are within mu and
        its normal forces push.
    event : str
        The real contact's event ("" for none).
    error : float
        The relative difference of the real-contact objective to the reported one (inf or nan:
        the real-contact run did not finish).
    residual : float
        A stride's periodicity residual on the real contact (nan: none).
    residual_tolerance : float
        Its largest accepted value.

    Returns
    -------
    str

    Examples
    --------
    >>> real_contact_reason(inside=True, event="", error=1e-12)
    ''
    >>> real_contact_reason(inside=True, event="slide BL, BR: ...", error=0.2)
    'real contact (mu inside the pinned rows): slide BL, BR: ...'
    >>> real_contact_reason(inside=False, event="slide BL, BR: ...", error=0.2)
    ''
    """
    if not inside:
        return ""
    if event:
        return f"real contact (mu inside the pinned rows): {event}"
    if not (error <= RESIMULATION_TOLERANCE):
        return (f"real contact (mu inside the pinned rows): the objective differs from the pinned model's "
                f"by {error:.3g} (relative; tolerance {RESIMULATION_TOLERANCE:g})")
    if residual > residual_tolerance:
        return (f"real contact (mu inside the pinned rows): not periodic, residual {residual:.3g} "
                f"> {residual_tolerance:g}")
    return ""
