"""Type stubs of the Rust extension ``flexspine._core`` (see rust/python/src/lib.rs).

Use :class:`flexspine.Robot`; ``Model`` is its engine. Every state method takes one
state (``(12,)``) or a stack (``(N, 12)``) of C-contiguous float64 arrays.
"""

from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt
from typing_extensions import final

__all__ = ["Model", "ConstraintError", "SimulationError", "NQ", "NU", "COORDINATE_NAMES", "BODY_NAMES", "TOE_NAMES", "PARAMETER_NAMES", "__version__", "simulate_sensitivities", "simulate_seeded", "impact_derivatives", "liftoff_derivatives", "toe_velocity_derivative", "com_derivatives", "ContactError", "simulate_friction", "simulate_friction_many", "contact_modes", "friction_impact", "law_dynamics_derivatives"]

__version__: str
NQ: int
NU: int
COORDINATE_NAMES: List[str]
BODY_NAMES: List[str]
TOE_NAMES: List[str]
PARAMETER_NAMES: List[str]

_Array = npt.NDArray[np.float64]

class ConstraintError(ValueError): ...
class SimulationError(RuntimeError): ...
class ContactError(SimulationError):
    kind: str
    t: float
    toe: Optional[str]
    q: _Array
    qd: _Array
    modes: List[str]
    candidates: List[List[str]]

@final
class Model:
    def __new__(
        cls,
        *,
        m_bB: float, m_bF: float, m1: float, m2: float, l_bB: float, l_bF: float,
        l1: float, l2: float, g: float, k_s: float, c_bB: float, c_bF: float,
        c1: float, c2: float, J_bB: float, J_bF: float, J1: float, J2: float,
        armature: Optional[Sequence[float]] = None, c_s: float = 0.0,
    ) -> "Model": ...
    @property
    def total_mass(self) -> float: ...
    @property
    def armature(self) -> List[float]: ...
    @property
    def c_s(self) -> float: ...
    def mass_matrix(self, q: _Array, out: Optional[_Array] = None) -> _Array: ...
    def coriolis(self, q: _Array, qd: _Array, out: Optional[_Array] = None) -> _Array: ...
    def gravity(self, q: _Array, out: Optional[_Array] = None) -> _Array: ...
    def dynamics_terms(
        self, q: _Array, qd: _Array, out: Optional[Tuple[_Array, _Array, _Array]] = None
    ) -> Tuple[_Array, _Array, _Array]: ...
    def kinematics(self, what: str, q: _Array, qd: Optional[_Array] = None) -> _Array: ...
    def inverse_dynamics(
        self, q: _Array, qd: _Array, qdd: _Array, toe_forces: Optional[_Array] = None, out: Optional[_Array] = None
    ) -> _Array: ...
    def forward_dynamics(
        self, q: _Array, qd: _Array, u: _Array, toe_forces: Optional[_Array] = None, out: Optional[_Array] = None
    ) -> _Array: ...
    def inverse_dynamics_derivatives(
        self, q: _Array, qd: _Array, qdd: _Array, toe_forces: Optional[_Array] = None, out: Any = None
    ) -> Tuple[_Array, _Array, _Array]: ...
    def forward_dynamics_derivatives(
        self, q: _Array, qd: _Array, u: _Array, toe_forces: Optional[_Array] = None, out: Any = None
    ) -> Tuple[_Array, _Array, _Array]: ...
    def parameter_derivatives(
        self, forward: bool, q: _Array, qd: _Array, x: _Array, toe_forces: Optional[_Array] = None,
        out: Any = None,
    ) -> _Array: ...
    def mass_matrix_derivative(self, q: _Array, v: _Array, out: Any = None) -> _Array: ...
    def constrained_dynamics_parameter_derivatives(
        self, q: _Array, qd: _Array, u: _Array, constraints: Sequence[tuple], t: float = 0.0,
        stabilization: float = 0.0, tolerance: float = 1e-6, out: Any = None,
    ) -> Tuple[_Array, _Array]: ...
    def constrained_dynamics_derivatives(
        self, q: _Array, qd: _Array, u: _Array, constraints: Sequence[tuple], t: float = 0.0,
        stabilization: float = 0.0, tolerance: float = 1e-6, out: Any = None,
    ) -> Tuple[_Array, _Array, _Array, _Array, _Array, _Array]: ...
    def constrained_dynamics(
        self, q: _Array, qd: _Array, u: _Array, constraints: Sequence[tuple], t: float = 0.0,
        stabilization: float = 0.0, tolerance: float = 1e-6,
    ) -> Tuple[_Array, _Array]: ...
    def impact(
        self, q: _Array, qd: _Array, constraints: Sequence[tuple], t: float = 0.0, tolerance: float = 1e-6
    ) -> Tuple[_Array, _Array]: ...
    def simulate(
        self,
        q0: _Array,
        qd0: _Array,
        constraints: Optional[Sequence[tuple]] = None,
        torque_times: Optional[_Array] = None,
        torque_values: Optional[_Array] = None,
        t0: float = 0.0,
        t_end: float = 1.0,
        dt: float = 1e-4,
        stabilization: Optional[float] = None,
        touchdown: bool = False,
        liftoff: bool = False,
        event_toes: Optional[Sequence[int]] = None,
        record_every: int = 1,
        project: bool = True,
        constraint_tol: float = 1e-6,
        energy_tol: float = 0.01,
        stop_ranges: Optional[Sequence[Sequence[float]]] = None,
        stop_held: Optional[Sequence[int]] = None,
        motors: Optional[Sequence[Optional[Tuple[float, float, Optional[float]]]]] = None,
    ) -> Union[dict[str, Any], List[dict[str, Any]]]: ...
    def simulate_driven(
        self,
        q0: _Array,
        qd0: _Array,
        constraints: Sequence[tuple],
        drive: tuple,
        t0: float,
        t_end: float,
        dt: float,
        stabilization: Optional[float] = None,
        project: bool = True,
        motors: Optional[Sequence[Optional[Tuple[float, float, Optional[float]]]]] = None,
    ) -> dict[str, Any]:
        """One phase under ``drive`` (no events); the dict has ``stage_u`` too.

        With ``motors`` (eight entries as in ``simulate``) every evaluation clips the
        torques to the envelopes; the dict then has ``u_demand``, ``saturated`` and
        ``saturation_time``.

        ``drive`` is one of

        * ``("stages", values (K, 8))``: the torques of every RK4 evaluation, in order;
        * ``("toe_force", omega, sin (H, 2), cos (H, 2), r0 (2,), v0 (2,), mass, g, kp, kd
          [, stance [, swing]])``: the toe-force law (rust/core/force_control.rs).
          ``stance`` is None (the back pair BL, BR, the default), ``"held"`` (the two toes
          the constraints hold) or two toe indices 0..3; ``swing`` is None or
          ``(servos, ff_times | None, ff_values (K, 8) | None)``, each servo
          ``(target, kp, kd)`` with ``target`` a joint spec (``JointLock(...).spec()`` or
          ``JointTrajectory(...).spec()``): ``tau = kp (theta(t) - q) + kd (theta'(t) - qd)``
          on that coordinate (3..11, not a stance leg's), plus the piecewise-linear
          feed-forward (zero in the stance legs' columns). Built and checked by
          :func:`flexspine.stance.stance_drive`;
        * ``("toe_loads", torque_times | None, torque_values | None, force_times (K,),
          forces (K, 8))``: time-based torques plus toe forces applied from outside.
        """
    def simulate_many(
        self,
        runs: Sequence[tuple],
        dt: float = 1e-4,
        stabilization: Optional[float] = None,
        touchdown: bool = False,
        liftoff: bool = False,
        event_toes: Optional[Sequence[int]] = None,
        record_every: int = 1,
        project: bool = True,
        constraint_tol: float = 1e-6,
        energy_tol: float = 0.01,
    ) -> List[dict[str, Any]]: ...

def simulate_sensitivities(
    model: Model,
    q0: _Array,
    qd0: _Array,
    constraints: Optional[Sequence[Tuple[Any, ...]]] = None,
    torque_times: Optional[_Array] = None,
    torque_values: Optional[_Array] = None,
    t0: float = 0.0,
    t_end: float = 1.0,
    dt: float = 1e-4,
    stabilization: Optional[float] = None,
    touchdown: bool = False,
    liftoff: bool = False,
    event_toes: Optional[Sequence[int]] = None,
    project: bool = True,
    constraint_tol: float = 1e-6,
    energy_tol: float = 1e-2,
    wrt: Optional[Sequence[str]] = None,
    impact: bool = False,
    drive: Optional[Tuple[Any, ...]] = None,
    trajectory: bool = False,
) -> Any: ...

def simulate_seeded(
    model: Model,
    q0: _Array,
    qd0: _Array,
    constraints: Optional[Sequence[Tuple[Any, ...]]],
    drive: Tuple[Any, ...],
    seed: Dict[str, Any],
    t0: float = 0.0,
    t_end: float = 1.0,
    dt: float = 1e-4,
    stabilization: Optional[float] = None,
    project: bool = True,
    constraint_tol: float = 1e-6,
    energy_tol: float = 1e-2,
    every_step: bool = True,
) -> Dict[str, Any]: ...

def impact_derivatives(
    model: Model,
    q: _Array,
    qd: _Array,
    constraints: Sequence[Tuple[Any, ...]],
    t: float = 0.0,
    tolerance: float = 1e-6,
) -> Tuple[_Array, _Array, _Array, _Array]: ...

def simulate_friction(
    model: Model,
    q0: Sequence[float],
    qd0: Sequence[float],
    constraints: Optional[Sequence[Tuple[Any, ...]]],
    toes: Sequence[int],
    mu: float,
    torque_times: Optional[_Array] = None,
    torque_values: Optional[_Array] = None,
    t0: float = 0.0,
    t_end: float = 1.0,
    dt: float = 1e-4,
    stabilization: Optional[float] = None,
    record_every: int = 1,
    project: bool = True,
    constraint_tol: float = 1e-6,
    energy_tol: float = 1e-2,
    max_events: int = 1000,
    drive: Optional[Tuple[Any, ...]] = None,
    stop_ranges: Optional[Sequence[Sequence[float]]] = None,
    motors: Optional[Sequence[Optional[Tuple[float, float, Optional[float]]]]] = None,
) -> Dict[str, Any]: ...
def simulate_friction_many(
    model: Model,
    runs: Sequence[Tuple[Any, ...]],
    toes: Sequence[int],
    mu: float,
    dt: float = 1e-4,
    stabilization: Optional[float] = None,
    record_every: int = 1,
    project: bool = True,
    constraint_tol: float = 1e-6,
    energy_tol: float = 1e-2,
    max_events: int = 1000,
    stop_ranges: Optional[Sequence[Sequence[float]]] = None,
    motors: Optional[Sequence[Optional[Tuple[float, float, Optional[float]]]]] = None,
) -> List[Dict[str, Any]]: ...
def contact_modes(
    model: Model,
    q: Sequence[float],
    qd: Sequence[float],
    u: Sequence[float],
    constraints: Optional[Sequence[Tuple[Any, ...]]],
    toes: Sequence[int],
    mu: float,
    modes: Optional[Sequence[str]] = None,
    points: Optional[Sequence[float]] = None,
    t: float = 0.0,
    y_tol: float = 1e-6,
) -> Tuple[List[str], _Array, _Array]: ...
def friction_impact(
    model: Model,
    q: Sequence[float],
    qd: Sequence[float],
    constraints: Optional[Sequence[Tuple[Any, ...]]],
    toes: Sequence[int],
    mu: float,
    modes: Optional[Sequence[str]] = None,
    t: float = 0.0,
    y_tol: float = 1e-6,
) -> Tuple[_Array, List[str], _Array, float]: ...

def liftoff_derivatives(
    model: Model, q: _Array, qd: _Array, flight_time: float
) -> Tuple[_Array, _Array, float, _Array, float]: ...

def toe_velocity_derivative(model: Model, q: _Array, qd: _Array) -> _Array: ...

def com_derivatives(model: Model, q: _Array, qd: _Array) -> Tuple[_Array, _Array]: ...
def law_dynamics_derivatives(
    model: Model,
    q: _Array,
    qd: _Array,
    drive: Tuple[Any, ...],
    constraints: Sequence[Tuple[Any, ...]],
    t: float = 0.0,
    stabilization: float = 0.0,
) -> Tuple[_Array, _Array, _Array, _Array, _Array, _Array, _Array, _Array]: ...
