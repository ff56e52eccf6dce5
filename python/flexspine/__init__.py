"""flexspine: planar multi-body dynamics of quadruped robots with a flexible spine, and
the gallop take-off / flight analysis of Jiang et al.

Layers (see docs/architecture.md):

- :class:`Robot` - parameters (Table 4) and the 12-DOF dynamics of eq. 7-8 (Rust core)
- :mod:`flexspine.constraints` - held toes, locked and prescribed joints (docs/model.md section 5)
- :mod:`flexspine.models` - the mass point (eq. 1-2) and single rigid body (eq. 3-6)
- :mod:`flexspine.paper` - the paper's flight-phase parameterisation and experiments
- :mod:`flexspine.takeoff` - a take-off the full robot can perform: whole-robot plan and CoM tracking
- :mod:`flexspine.stride` - a stride the robot can repeat: the stride map of a periodic bound
- :mod:`flexspine.numerics` - periodic orbits of return maps (shooting, Floquet multipliers, continuation)
- :mod:`flexspine.limits`, :mod:`flexspine.feasibility` - joint ranges, motors, friction, and the
  check of a run against them
- :mod:`flexspine.sweep` - design-space sweeps on Dask into Parquet (``flexspine.sweep(grid, ...)``)

``pip install flexspine`` brings numpy alone, enough for all of the above but the figures
(:mod:`flexspine.plots`, :mod:`flexspine.animation`: the ``plot`` extra) and the sweeps
(the ``sweep`` extra); a missing extra is named in the ImportError of the call that needs
it. Importing the package loads none of them and changes nothing in the host process
(no matplotlib backend switch, no signal handler).
"""

from ._core import ConstraintError, ContactError, SimulationError, __version__
from .constraints import COORDINATE_NAMES, TOE_NAMES, FrictionContact, JointLock, JointTrajectory, ToeContact
from .robot import BQR3, Robot
from .trajectory import Trajectory
from .takeoff import TakeoffPlan, TakeoffRun, open_loop_takeoff, plan_takeoff, track_takeoff
from .limits import JointLimits, Limits, LimitsError, Motor
from .feasibility import Feasibility, check_feasibility
from . import numerics
from .numerics import InfeasibleStep, PeriodicOrbit, PeriodicOrbitError, find_periodic_orbit
from .stride import PeriodicStride, SectionState, StrideMap, StrideParams, StrideRecord, find_periodic_stride, stride_map
from .optimize import OptimizationResult, optimize_stride, optimize_takeoff
from .studies.consistent import plan_takeoff_for_case  # noqa: E402  (a Table 5 case's take-off: a study)
from . import sweep  # noqa: E402  (callable: flexspine.sweep(grid, ...) runs a sweep)
from .sweep import Grid as sweep_grid  # noqa: E402

BODY_NAMES = ("bB", "bF", "thigh_FL", "shank_FL", "thigh_FR", "shank_FR",
              "thigh_BL", "shank_BL", "thigh_BR", "shank_BR")

__all__ = [
    "Robot", "BQR3", "Trajectory", "ToeContact", "JointLock", "JointTrajectory", "FrictionContact", "ContactError",
    "ConstraintError", "SimulationError", "COORDINATE_NAMES", "TOE_NAMES", "BODY_NAMES",
    "__version__", "sweep", "sweep_grid", "plot_sweep", "plan_takeoff", "plan_takeoff_for_case",
    "track_takeoff", "open_loop_takeoff", "TakeoffPlan", "TakeoffRun",
    "Limits", "JointLimits", "Motor", "LimitsError", "Feasibility", "check_feasibility",
    "numerics", "find_periodic_orbit", "PeriodicOrbit", "PeriodicOrbitError", "InfeasibleStep",
    "stride_map", "StrideMap", "SectionState", "StrideParams", "StrideRecord", "find_periodic_stride",
    "PeriodicStride", "optimize_takeoff", "optimize_stride", "OptimizationResult",
]


def plot_sweep(*args, **kwargs):
    """Maps of a sweep folder: :func:`flexspine.sweep.plot.plot_sweep`.

    Parameters
    ----------
    *args, **kwargs
        As for :func:`flexspine.sweep.plot.plot_sweep` (``data``, ``x``, ``y``, ``z``,
        ``method``, ``where``, ``mu``, ``kind``, ``out``, ``dpi``).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"case_id": [0, 1], "method": "full", "status": "ok", "speed": [2.5, 3.5],
    ...                    "phi_s0": [-15.0, -15.0], "flight_distance": [0.3, 0.5]})
    >>> fig = flexspine.plot_sweep(df, z="flight_distance")
    >>> fig.sweep_map["values"].shape
    (1, 2)
    """
    from .sweep.plot import plot_sweep as _plot

    return _plot(*args, **kwargs)
