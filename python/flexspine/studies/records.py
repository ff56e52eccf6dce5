"""The summary record of the consistent take-off (docs/model.md section 8).

:class:`ConsistentSummary` is what the consistent take-off gives of a case: the sweep's
``"consistent"`` rows (``flexspine.sweep.methods``) and the ``consistent_*`` methods of
``flexspine reproduce`` (``flexspine.studies.consistent.consistent_method``).  It extends
the full model's record (a consistent run is a simulated 12-DOF run too) with the plan's
numbers; the fields only the reproduction fills are not columns of the sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..numerics.records import quantity
from ..paper.records import FullModelSummary

__all__ = ["ConsistentSummary"]


@dataclass(repr=False, eq=True)
class ConsistentSummary(FullModelSummary):
    """The consistent take-off (whole-robot plan, docs/model.md section 8) and its flight.

    Examples
    --------
    >>> s = ConsistentSummary(v_GLOy=1.4, spine_work=2.0)
    >>> s.as_dict(), ConsistentSummary.units()["v_GLOy"]
    ({'spine_work': 2.0, 'v_GLOy': 1.4}, 'm/s')
    """

    spine_work: float = quantity("J", "work of the spine actuator beyond the spring")
    leg_work: float = quantity("J", "work of the four back-leg torques")
    c_planned: float = quantity("m", "the planned back-toe position c")
    mu_high_force: float = quantity("1", "friction needed over lambda_y >= half its peak")
    base_residual_force: float = quantity("N", "largest residual force on the floating base of the plan")
    # the reproduction's own numbers of a consistent run (not sweep columns)
    v_GLOx: float = quantity("m/s", "whole-robot CoM velocity at lift-off, x", column=False)
    v_GLOy: float = quantity("m/s", "whole-robot CoM velocity at lift-off, y", column=False)
    target_v_GLOx: float = quantity("m/s", "the plan's target lift-off velocity, x", column=False)
    target_v_GLOy: float = quantity("m/s", "the plan's target lift-off velocity, y", column=False)
    y_G_ST: float = quantity("m", "whole-robot CoM at touch-down, y", column=False)
    y_G_LO: float = quantity("m", "whole-robot CoM at lift-off, y", column=False)
    apex_G: float = quantity("m", "whole-robot CoM apex of the ballistic flight", column=False)
    toe_c: float = quantity("m", "the plan's back-toe position c", column=False)
    theta_LA_deg: float = quantity("deg", "the plan's landing angle theta_LA", column=False)
    phi_B_LA_deg: float = quantity("deg", "the plan's rear trunk pitch at landing", column=False)
    min_lambda_y_N: float = quantity("N", "smallest lambda_y of the run", column=False)
    ground_pull_time: float = quantity("s", "time with lambda_y < 0", column=False)
    ground_max_pull: float = quantity("N", "largest pull of the ground", column=False)
    tracking_error: float = quantity("m", "largest tracking error of the planned motion", column=False)
    knee_margin_deg: float = quantity("deg", "smallest knee margin from straight", column=False)
    spine_min_deg: float = quantity("deg", "smallest spine angle of the take-off", column=False)
    spine_max_deg: float = quantity("deg", "largest spine angle of the take-off", column=False)
    plan_mu_needed: float = quantity("1", "the plan's exact friction demand", column=False)
    plan_mu_high_force: float = quantity("1", "the plan's friction demand over the high-force part", column=False)
    stop_count: int = quantity("1", "joint-stop impacts of the take-off (open loop against the stops)", column=False)
    stop_impact_loss: float = quantity("J", "kinetic energy the joint-stop impacts dissipated", column=False)
    stop_events: str = quantity("", "the joint stops reached: joint, end, time, loss, release", column=False)
