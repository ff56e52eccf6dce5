"""The stride of a periodic bound of the planar model (docs/stride.md, docs/model.md section 9).

:func:`~flexspine.stride.map.stride_map` takes a section state (just after a back touch-down impact) and the
stride's parameters through back stance, flight, front touch-down, front stance, flight
and back touch-down to the next section state, with the stride's record.
:class:`~flexspine.stride.map.StrideMap` is the same map under :mod:`flexspine.numerics.periodic`'s
``ReturnMap`` protocol. :func:`~flexspine.stride.periodic.find_periodic_stride` solves for a
periodic stride (a fixed point of the map) at a given average speed.
"""

from .periodic import DEFAULT_EQUATIONS, DEFAULT_FREE, InfeasibleStride, PeriodicStride, design_guess, find_periodic_stride
from .map import BELOW_GROUND_TOL, DT_RANGE, FLIGHT_CAP, SPINE_MODES, StrideMap, stride_map
from .record import ACTUATORS, EnergyBook, ImpactRecord, PhaseRecord, StanceRecord, StrideRecord
from .state import SECTION_TOL, SectionState, StrideParams
from .robot_path import interpolate_robot, robot_continuation

__all__ = ["stride_map", "StrideMap", "SectionState", "StrideParams", "StrideRecord", "PhaseRecord",
           "ImpactRecord", "StanceRecord", "EnergyBook", "ACTUATORS", "SPINE_MODES", "FLIGHT_CAP",
           "BELOW_GROUND_TOL", "DT_RANGE", "SECTION_TOL", "find_periodic_stride", "PeriodicStride", "InfeasibleStride", "design_guess",
           "DEFAULT_FREE", "DEFAULT_EQUATIONS", "robot_continuation", "interpolate_robot"]
