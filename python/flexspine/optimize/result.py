"""The one result record of :mod:`flexspine.optimize`: :class:`OptimizationResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Tuple

from .._repr import short_repr

__all__ = ["OptimizationResult", "KKT_TOLERANCE", "VIOLATION_TOLERANCE", "RESIMULATION_TOLERANCE",
           "START_AGREEMENT"]

#: Largest relative KKT residual of an accepted optimum.
KKT_TOLERANCE = 1e-6
#: Largest constraint violation of an accepted optimum (constraints in the units of docs/optimize.md).
VIOLATION_TOLERANCE = 1e-8
#: Largest relative difference between the objective and its independent re-simulation.
RESIMULATION_TOLERANCE = 1e-3
#: Starts whose optima lie within this relative spread agree.
START_AGREEMENT = 0.01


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
        the model's validity).
    infeasible_reason : str
        Why not ("" when feasible; the solver's reason when no start converged).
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
    detail: Any = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        """Converged, re-simulated within :data:`RESIMULATION_TOLERANCE`, and feasible: a result
        that may enter a table, a figure or a claim."""
        return bool(self.converged and self.feasible and math.isfinite(self.value)
                    and self.resimulation_error <= RESIMULATION_TOLERANCE)

    def __repr__(self) -> str:
        return short_repr(self, ok=self.ok)
