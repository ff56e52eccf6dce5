"""Each design's best motion under equal limits (docs/optimize.md, docs/model.md section 10).

- :mod:`~flexspine.optimize.nlp` - the nonlinear program, IPOPT through CasADi Callbacks,
  pluggable gradients (central differences of whole runs, or exact ones), the KKT check
- :mod:`~flexspine.optimize.takeoff` - :func:`optimize_takeoff`: the consistent take-off
  (docs/model.md 8) that flies farthest (or highest, or fastest) from a touch-down of given
  total energy, for the rigid, passive and actuated trunks
- :mod:`~flexspine.optimize.stride` - :func:`optimize_stride`: the periodic stride
  (docs/model.md 9) of least cost of transport at a speed
- :mod:`~flexspine.optimize.top_speed` - :func:`top_speed`: the highest speed of a periodic stride
  inside every limit, by continuation in the speed (docs/top-speed.md)
- :mod:`~flexspine.optimize.rigid_limit` - :func:`rigid_limit_gap`: the rigid trunk as the
  limit of a stiff passive spine, for the periodic stride
- :mod:`~flexspine.optimize.result` - :class:`OptimizationResult`, the one result record
"""

from .nlp import NLProblem, NLPSolution, OptimizationError, solve_nlp
from .result import OptimizationResult
from .takeoff import DESIGNS, TAKEOFF_OBJECTIVES, TakeoffProblem, design_robot, optimize_takeoff
from .stride import STRIDE_DESIGNS, StrideOrbit, StrideProblem, optimize_stride, spine_law
from .rigid_limit import rigid_limit_gap, rigid_limit_order, rigid_limit_stiffness
from .top_speed import TopSpeed, top_speed

__all__ = ["NLProblem", "NLPSolution", "OptimizationError", "solve_nlp", "OptimizationResult", "DESIGNS",
           "TAKEOFF_OBJECTIVES", "TakeoffProblem", "design_robot", "optimize_takeoff", "STRIDE_DESIGNS", "StrideProblem",
           "optimize_stride", "StrideOrbit", "spine_law", "TopSpeed", "top_speed",
           "rigid_limit_gap", "rigid_limit_order", "rigid_limit_stiffness"]
