"""Stride-to-stride feedback: a periodic bound the robot keeps repeating (docs/stride-feedback.md).

A periodic stride (:func:`flexspine.stride.find_periodic_stride`) with a Floquet multiplier
outside the unit circle (the rigid BQR3 bound at 3.5 m/s has 15.1) is lost within two or
three strides open loop. Between two sections the controller changes the stance impulses
and the touch-down angles (:data:`DEFAULT_INPUTS`), from the stride map's linearisation at
the orbit (:func:`flexspine.numerics.feedback.linearize`, central differences):

    dz_(k+1) = A dz_k + B du_k,  du_k = -K dz_k     (K: discrete LQR or deadbeat)

The robot is weighed (its total mass is known; how the mass is distributed is not): the
impulses it commands are the orbit's per kilogram times the weighed mass. With a world
robot other than the model (``world=``), the feedback is offset-free: after each stride
the model's prediction of it is subtracted from what happened, and the loop regulates
about the fixed point the inputs can hold under that disturbance
(:func:`flexspine.numerics.feedback.offset_target`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from .._validate import as_count
from ..numerics.feedback import FeedbackRun, LinearFeedback, deadbeat_gain, dlqr, feedback_returns, linearize
from .map import StrideMap
from .state import SectionState, StrideParams

__all__ = ["DEFAULT_INPUTS", "FEEDBACK_METHODS", "StrideController", "StrideFeedbackRun", "stride_controller",
           "run_strides", "touchdown_faster"]

#: The stride parameters the feedback changes: the two stances' impulses [N s] and the hips'
#: touch-down angles [rad].
DEFAULT_INPUTS = ("back_impulse_x", "back_impulse_y", "front_impulse_x", "front_impulse_y", "a_hF_td", "a_hB_td")
#: The gains :func:`stride_controller` designs.
FEEDBACK_METHODS = ("lqr", "deadbeat")
#: Default LQR weights: Q = DEFAULT_ANGLE_WEIGHT on the section's angles [rad] and 1 on its rates [rad/s],
#: R = DEFAULT_INPUT_WEIGHT I on the inputs [N s, rad].
DEFAULT_ANGLE_WEIGHT = 10.0
DEFAULT_INPUT_WEIGHT = 1e-4
_IMPULSES = ("back_impulse_x", "back_impulse_y", "front_impulse_x", "front_impulse_y")


@dataclasses.dataclass(frozen=True, repr=False)
class StrideController:
    """The stride-to-stride feedback about one periodic stride.

    Attributes
    ----------
    orbit : PeriodicStride
        The orbit.
    robot : flexspine.Robot
        The model robot (the orbit's).
    map : StrideMap
        The model's stride map (the orbit's options).
    z, p : ndarray
        z* (the map's fields) and p* (``StrideParams.FIELDS``).
    inputs : tuple of str
        The parameters the feedback changes.
    gain : flexspine.numerics.feedback.LinearFeedback
        K, with the linearisation A (n x n), B (n x m) and the closed-loop multipliers.
    """

    orbit: Any
    robot: Any
    map: StrideMap
    z: np.ndarray
    p: np.ndarray
    inputs: Tuple[str, ...]
    gain: LinearFeedback

    def __repr__(self) -> str:
        return (f"StrideController({self.gain.method}, inputs={self.inputs}, open-loop |lambda|max="
                f"{float(np.max(np.abs(np.linalg.eigvals(self.gain.A)))):.4g}, closed loop "
                f"{self.gain.spectral_radius:.4g})")

    def params_for(self, z: Any) -> StrideParams:
        """The parameters the feedback gives for section state ``z`` (no disturbance estimate).

        Parameters
        ----------
        z : SectionState or array_like
            The section state (or its vector of the map's fields).

        Returns
        -------
        StrideParams

        Examples
        --------
        At the orbit the feedback gives the orbit's parameters (the solve takes seconds):

        >>> ctrl.params_for(ctrl.orbit.state) == ctrl.orbit.params       # doctest: +SKIP
        True
        """
        v = self.map.vector(z) if isinstance(z, SectionState) else np.asarray(z, dtype=float)
        idx = [StrideParams.FIELDS.index(n) for n in self.inputs]
        p = self.p.copy()
        p[idx] = p[idx] - self.gain.K @ (v - self.z)
        return StrideParams.from_vector(p)


@dataclasses.dataclass(frozen=True, repr=False)
class StrideFeedbackRun:
    """Strides under the feedback (:func:`run_strides`).

    Attributes
    ----------
    controller : StrideController
        The feedback.
    world : flexspine.Robot
        The robot that ran.
    mass_scale : float
        Weighed mass / model mass: the impulses' scale.
    returns : flexspine.numerics.feedback.FeedbackRun
        States (k + 1, n), inputs (k, m) as the model's parameters (the world's impulses are
        ``mass_scale`` times these), deviations ``|z_i - z*|``, changes ``|z_(i+1) - z_i|``.
    speeds : ndarray, shape (k,)
        Average speed of each stride [m/s].
    fields : tuple of str
        The section fields of ``returns.states``.
    stopped : str or None
        Why the strides stopped early (an infeasible stride), or None.
    """

    controller: StrideController
    world: Any
    mass_scale: float
    returns: FeedbackRun
    speeds: np.ndarray
    fields: Tuple[str, ...]
    stopped: Optional[str]

    def __repr__(self) -> str:
        r = self.returns
        return (f"StrideFeedbackRun({r.returns} strides, |z - z*| {r.deviations[0]:.3g} -> {r.deviations[-1]:.3g}, "
                f"last change {r.changes[-1] if r.changes.size else float('nan'):.3g}, "
                f"stopped={self.stopped!r})")

    @property
    def deviations(self) -> np.ndarray:
        """(k + 1,) ``|z_i - z*|`` [rad, rad/s]."""
        return self.returns.deviations


class _Weighed:
    """The world's stride map with the commanded impulses scaled by the weighed mass."""

    def __init__(self, inner: StrideMap, scale: float):
        self.inner, self.scale = inner, float(scale)
        self.fields, self.parameters = inner.fields, inner.parameters
        self._idx = [StrideParams.FIELDS.index(n) for n in _IMPULSES]
        self.speeds: list = []

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        q = np.array(p, dtype=float)
        q[self._idx] *= self.scale
        out = self.inner(z, q)
        rec = self.inner.last_record
        self.speeds.append(float(rec.average_speed) if rec is not None else float("nan"))
        return out


def _orbit_parts(orbit: Any) -> Tuple[Any, Any, Any]:
    for name in ("state", "params", "map_options"):
        if not hasattr(orbit, name):
            raise ValueError(f"orbit must be a PeriodicStride (flexspine.find_periodic_stride), got "
                             f"{type(orbit).__name__}")
    return orbit.state, orbit.params, orbit.map_options


def stride_controller(orbit: Any, *, robot: Any = None, inputs: Sequence[str] = DEFAULT_INPUTS, method: str = "lqr",
                      Q: Any = None, R: Any = None, fd_step: float = 1e-6) -> StrideController:
    """The stride-to-stride feedback about ``orbit``: linearise the stride map there, design K.

    Parameters
    ----------
    orbit : PeriodicStride
        The periodic stride (:func:`flexspine.find_periodic_stride`).
    robot : flexspine.Robot, optional
        The model robot (default BQR3, the robot ``find_periodic_stride`` was given is not
        kept by the orbit: pass it when it is another).
    inputs : sequence of str
        StrideParams fields the feedback changes (default :data:`DEFAULT_INPUTS`).
    method : {"lqr", "deadbeat"}
        The gain (:func:`flexspine.numerics.feedback.dlqr` / ``deadbeat_gain``).
    Q, R : array_like, optional
        LQR weights (default: ``DEFAULT_ANGLE_WEIGHT`` = 10 on the angles, 1 on the rates; and
        ``DEFAULT_INPUT_WEIGHT`` = 1e-4 on every input).
    fd_step : float
        Relative step of the central differences of the linearisation.

    Returns
    -------
    StrideController

    Raises
    ------
    ValueError
        A malformed orbit, an unknown input or method.
    flexspine.numerics.feedback.FeedbackError
        If the inputs cannot stabilise the orbit.
    flexspine.numerics.periodic.InfeasibleStep
        If a difference point of the linearisation is an infeasible stride.

    Examples
    --------
    The rigid bound at 3.5 m/s (a few seconds to solve and linearise; docs/stride-feedback.md runs it):

    >>> import flexspine
    >>> from flexspine.stride import find_periodic_stride
    >>> robot = flexspine.Robot.bqr3()
    >>> orbit = find_periodic_stride(robot, 3.5, spine="rigid")            # doctest: +SKIP
    >>> ctrl = stride_controller(orbit, robot=robot)                        # doctest: +SKIP
    >>> ctrl.gain.spectral_radius < 1.0 < orbit.spectral_radius             # doctest: +SKIP
    True
    >>> stride_controller("orbit")
    Traceback (most recent call last):
    ...
    ValueError: orbit must be a PeriodicStride (flexspine.find_periodic_stride), got str
    """
    from ..robot import Robot

    state, params, options = _orbit_parts(orbit)
    model = Robot.bqr3() if robot is None else robot
    if not hasattr(model, "total_mass"):
        raise ValueError(f"robot must be a flexspine.Robot, got {type(model).__name__}")
    if method not in FEEDBACK_METHODS:
        raise ValueError(f"method must be one of {FEEDBACK_METHODS}, got {method!r}")
    names = (inputs,) if isinstance(inputs, str) else tuple(inputs)
    for n in names:
        if n not in StrideParams.FIELDS:
            raise ValueError(f"inputs: unknown stride parameter {n!r}; the parameters are {StrideParams.FIELDS}")
    if not names or len(set(names)) != len(names):
        raise ValueError(f"inputs must name distinct stride parameters, got {inputs!r}")
    smap = StrideMap(model, **options)
    z = smap.vector(state)
    p = params.to_vector()
    A, B = linearize(smap, z, p, list(names), fd_step=fd_step)
    if method == "lqr":
        if Q is None:
            Q = np.diag([1.0 if f.startswith("d") else DEFAULT_ANGLE_WEIGHT for f in smap.fields])
        gain = dlqr(A, B, Q, DEFAULT_INPUT_WEIGHT * np.eye(len(names)) if R is None else R)
    else:
        gain = deadbeat_gain(A, B)
    return StrideController(orbit=orbit, robot=model, map=smap, z=z, p=p, inputs=names, gain=gain)


def touchdown_faster(robot: Any, state: SectionState, dv: float = -0.2) -> SectionState:
    """The section state with the whole-robot CoM moving ``dv`` faster upwards (negative: downwards).

    The back toes stay at rest and the trunk's pitch rate and the front legs' rates are
    kept: the back hip and knee rates change so that ``v_G`` changes by ``(0, dv)`` (a 2 x 2
    solve of the linear map from the two rates to v_G).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    state : SectionState
        The section state (the orbit's).
    dv : float
        Change of the vertical CoM velocity [m/s] (-0.2: touch-down 0.2 m/s faster downwards).

    Returns
    -------
    SectionState

    Examples
    --------
    >>> import flexspine
    >>> robot = flexspine.Robot.bqr3()
    >>> z = SectionState(0.0, 0.0, 3.49, 2.44, -0.07, -1.46, 0.0, 0.0, 0.0, 0.0, 2.75, -11.29)
    >>> z2 = touchdown_faster(robot, z)
    >>> v = [robot.com_velocity(*s.to_q(robot)) for s in (z, z2)]
    >>> np.round(v[1] - v[0], 9)
    array([ 0. , -0.2])
    """
    if not isinstance(state, SectionState):
        raise ValueError(f"state must be a SectionState, got {type(state).__name__}")
    try:
        dv = float(dv)
    except (TypeError, ValueError):
        raise ValueError(f"dv must be a velocity [m/s], got {dv!r}") from None
    if not np.isfinite(dv):
        raise ValueError(f"dv must be finite, got {dv}")
    base = state.to_vector()
    cols = [SectionState.FIELDS.index("da_hB"), SectionState.FIELDS.index("da_kB")]

    def vG(v: np.ndarray) -> np.ndarray:
        q, qd = SectionState.from_vector(v).to_q(robot)
        return np.asarray(robot.com_velocity(q, qd), dtype=float)

    v0 = vG(base)
    J = np.empty((2, 2))
    for c, j in enumerate(cols):         # v_G is linear in the rates: one-sided differences are exact
        e = base.copy()
        e[j] += 1.0
        J[:, c] = vG(e) - v0
    d = np.linalg.solve(J, np.array([0.0, dv]))
    out = base.copy()
    out[cols] += d
    return SectionState.from_vector(out)


def run_strides(controller: StrideController, n: int = 20, *, z0: Optional[SectionState] = None, world: Any = None,
                weigh: bool = True, disturbance: Optional[bool] = None) -> StrideFeedbackRun:
    """``n`` strides of ``world`` under the feedback, from ``z0``.

    Parameters
    ----------
    controller : StrideController
        The feedback (:func:`stride_controller`).
    n : int
        Strides, 1 to 10000.
    z0 : SectionState, optional
        The start (default the orbit's section state).
    world : flexspine.Robot, optional
        The robot that runs (default the model): e.g. trunk masses +10 %.
    weigh : bool
        Scale the commanded impulses by world mass / model mass (the robot is weighed).
    disturbance : bool, optional
        Offset-free feedback (default: when ``world`` is given).

    Returns
    -------
    StrideFeedbackRun
        Ends early (``stopped``) at an infeasible stride.

    Raises
    ------
    ValueError
        Bad arguments.

    Examples
    --------
    Twenty strides from a touch-down 0.2 m/s faster downwards (``ctrl`` from :func:`stride_controller`):

    >>> run = run_strides(ctrl, 20, z0=touchdown_faster(robot, orbit.state))   # doctest: +SKIP
    >>> run.deviations[-1] < 1e-6                                              # doctest: +SKIP
    True
    >>> run_strides("ctrl")
    Traceback (most recent call last):
    ...
    ValueError: controller must be a StrideController (stride_controller), got str
    """
    if not isinstance(controller, StrideController):
        raise ValueError(f"controller must be a StrideController (stride_controller), got {type(controller).__name__}")
    count = as_count("n", n, lo=1, hi=10000)
    if not isinstance(weigh, (bool, np.bool_)):
        raise ValueError(f"weigh must be True or False, got {weigh!r}")
    robot = controller.robot if world is None else world
    if not hasattr(robot, "total_mass"):
        raise ValueError(f"world must be a flexspine.Robot, got {type(robot).__name__}")
    use_d = (world is not None) if disturbance is None else disturbance
    if not isinstance(use_d, (bool, np.bool_)):
        raise ValueError(f"disturbance must be True or False (or None), got {disturbance!r}")
    if z0 is not None and not isinstance(z0, SectionState):
        raise ValueError(f"z0 must be a SectionState, got {type(z0).__name__}")
    scale = float(robot.total_mass) / float(controller.robot.total_mass) if weigh else 1.0
    m = controller.map
    wmap = _Weighed(StrideMap(robot, **controller.orbit.map_options), scale)
    start = controller.z if z0 is None else m.vector(z0)
    ret = feedback_returns(m, controller.z, controller.p, list(controller.inputs), controller.gain, start, count,
                           world=wmap, disturbance=bool(use_d))
    return StrideFeedbackRun(controller=controller, world=robot, mass_scale=scale, returns=ret,
                             speeds=np.array(wmap.speeds[:ret.returns]), fields=m.fields, stopped=ret.stopped)
