"""``flexspine.Robot``: the parameters of the planar 12-DOF quadruped (paper Table 4)
and the dynamics of eq. 7-8 / Appendix A, computed by the Rust core.

Every state method accepts one state (``q`` of shape ``(12,)``) or a stack (``(N, 12)``)
and returns the matching shape; stacks run in Rust with the GIL released, on all cores.
The dynamics methods take ``out=``, a preallocated array to fill.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, cast

import numpy as np

from . import _core, robot_file
from ._validate import InputTypeError, as_array, as_bool, as_count, as_finite, as_tolerance
from .constraints import Constraint, as_constraint_list, specs, toe_index
from .limits import Limits
from .sensitivities import ALL_DIRECTIONS, DIRECTIONS, RunSensitivities
from .trajectory import Trajectory

_PARAMETERS = ("m_bB", "m_bF", "m1", "m2", "l_bB", "l_bF", "l1", "l2", "g", "k_s",
               "c_bB", "c_bF", "c1", "c2", "J_bB", "J_bF", "J1", "J2")
#: Parameters beyond the eighteen of Table 4 and of the parameter derivatives: the spine
#: damper ``c_s`` (docs/damper.md). ``to_dict`` lists one only when it is not zero.
_OPTIONAL_PARAMETERS = ("c_s",)
_ALL_PARAMETERS = _PARAMETERS + _OPTIONAL_PARAMETERS

#: Default largest constraint error of a state given to the constrained dynamics
#: [m for toe rows, rad for joint rows; per second for the rates].
CONSTRAINT_TOL = 1e-6

#: Default relative tolerance of a simulation's energy balance (see ``Robot.simulate``).
ENERGY_TOL = 1e-2

#: BQR3, paper Table 4 (read from the shipped robot file ``robots/bqr3.toml``).
_BQR3_FILE = robot_file.parameters_from_toml(robot_file.bundled_path("bqr3"))
#: BQR3's limits, the ``[limits]`` table of ``robots/bqr3.toml`` (docs/limits.md).
_BQR3_LIMITS = robot_file.limits_from_toml(robot_file.bundled_path("bqr3"))
#: Default of ``Robot.bqr3(limits=...)``: the robot file's limits.
_FILE_LIMITS: Any = object()
BQR3 = {k: _BQR3_FILE[0][k] for k in ("m_bB", "m_bF", "m1", "m2", "l_bB", "l_bF", "l1", "l2")}


@dataclass(frozen=True)
class Robot:
    """Planar quadruped with a torsion-spring spine (paper Table 4 notation, SI units).

    An immutable value object: the parameters are checked on construction (``ValueError``
    naming the parameter and the valid range) and the Rust model is built once.

    Parameters
    ----------
    m_bB, m_bF : float
        Rear and front trunk masses [kg].
    m1, m2 : float
        Thigh and shank masses [kg] (each of the four legs).
    l_bB, l_bF : float
        Rear (H_B -> S) and front (S -> H_F) trunk lengths [m].
    l1, l2 : float
        Thigh and shank lengths [m].
    g : float, default 9.81
        Gravity [m/s^2] along -y.
    k_s : float, default 0
        Spine torsion-spring stiffness [N m / rad], potential ``k_s phi_S^2 / 2``.
    c_bB, c_bF, c1, c2 : float, optional
        CoM distance from the body's proximal joint along the body [m] (default: half
        the length, a uniform rod).
    J_bB, J_bF, J1, J2 : float, optional
        Inertia about the CoM [kg m^2] (default ``m l^2 / 12``).
    c_s : float, default 0
        Spine damper [N m s / rad]: the generalised force ``c_s qd_3`` in row 3 beside the
        spring's ``k_s phi_S``, dissipating ``c_s qd_3^2`` (docs/damper.md). Not among the
        eighteen parameters of the parameter derivatives; :meth:`to_dict` lists it only
        when it is not zero.
    name, description : str, optional
        Text carried into robot files and URDF / MJCF exports (not compared).
    limits : flexspine.limits.Limits or None, default None
        Joint ranges, motors and toe friction (docs/limits.md); None: no limits, which a
        robot made from its parameters alone has. ``Robot.bqr3()`` and robot files with a
        ``[limits]`` table carry theirs. Carried by ``replace`` and robot files, not
        compared by ``==`` (compare ``a.limits == b.limits``) except for the motors' rotor
        inertias, which are dynamics: added to M's diagonal (:attr:`armature`, docs/limits.md
        "Rotor inertia"), so two robots that differ in them differ. ``simulate(limits=...)``
        applies the ranges and envelopes; :func:`flexspine.feasibility.check_feasibility`
        checks a run against them.

    Examples
    --------
    >>> robot = Robot.bqr3(k_s=120.0)
    >>> round(robot.total_mass, 2), robot.k_s
    (40.44, 120.0)
    >>> robot.limits.mu, Robot.bqr3(limits=None).limits is None
    (0.8, True)
    """

    m_bB: float
    m_bF: float
    m1: float
    m2: float
    l_bB: float
    l_bF: float
    l1: float
    l2: float
    g: float = 9.81
    k_s: float = 0.0
    c_bB: Optional[float] = None
    c_bF: Optional[float] = None
    c1: Optional[float] = None
    c2: Optional[float] = None
    J_bB: Optional[float] = None
    J_bF: Optional[float] = None
    J1: Optional[float] = None
    J2: Optional[float] = None
    c_s: float = 0.0
    _model: Any = field(default=None, init=False, repr=False, compare=False)
    name: str = field(default="robot", compare=False)
    description: str = field(default="", repr=False, compare=False)
    limits: Optional[Limits] = field(default=None, repr=False, compare=False)
    #: The nine joints' reflected rotor inertias [kg m^2] from ``limits`` (docs/limits.md,
    #: "Rotor inertia"); they are dynamics, so they enter ``==``.
    _armature: Tuple[float, ...] = field(default=(0.0,) * 9, init=False, repr=False, compare=True)

    def __post_init__(self) -> None:
        for key in ("name", "description"):
            if not isinstance(getattr(self, key), str):
                raise ValueError(f"{key} must be a string, got {getattr(self, key)!r}")
        if self.limits is not None and not isinstance(self.limits, Limits):
            raise InputTypeError(f"limits must be a flexspine.limits.Limits or None (no limits), got "
                                 f"{type(self.limits).__name__}")
        for name in _PARAMETERS[:8]:
            object.__setattr__(self, name, as_finite(name, getattr(self, name), positive=True))
        object.__setattr__(self, "g", as_finite("g", self.g))
        object.__setattr__(self, "k_s", as_finite("k_s", self.k_s, nonnegative=True))
        object.__setattr__(self, "c_s", as_finite("c_s", self.c_s, nonnegative=True))
        pairs = (("c_bB", "J_bB", "m_bB", "l_bB"), ("c_bF", "J_bF", "m_bF", "l_bF"),
                 ("c1", "J1", "m1", "l1"), ("c2", "J2", "m2", "l2"))
        for c, j, m, l in pairs:
            length, mass = getattr(self, l), getattr(self, m)
            cv = getattr(self, c)
            object.__setattr__(self, c, length / 2 if cv is None else as_finite(c, cv))
            jv = getattr(self, j)
            object.__setattr__(self, j, mass * length * length / 12 if jv is None else as_finite(j, jv, positive=True))
        armature = (0.0,) * 9 if self.limits is None else tuple(float(a) for a in self.limits.rotor_inertia)
        object.__setattr__(self, "_armature", armature)
        params = {k: getattr(self, k) for k in _ALL_PARAMETERS}
        if any(a != 0.0 for a in armature):
            model = _core.Model(**params, armature=list(armature))
        else:
            model = _core.Model(**params)
        object.__setattr__(self, "_model", model)

    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]:
        """Pickled as its parameters, name, description and limits; the core model is built anew
        (worker processes and Dask tasks receive the whole robot, its limits included)."""
        return (_rebuild, (self.to_dict(), self.name, self.description, self.limits))

    # ----------------------------------------------------------------- construction
    @classmethod
    def bqr3(cls, *, limits: Any = _FILE_LIMITS, **overrides: float) -> "Robot":
        """BQR3 of the paper's Table 4 (k_s = 0, g = 9.81), any parameter overridden.

        The numbers are those of the shipped robot file ``robots/bqr3.toml``, its limits
        too (docs/limits.md: joint ranges, motors of the MIT Cheetah 3's class, mu = 0.8).

        Parameters
        ----------
        limits : flexspine.limits.Limits or None, optional
            Default: the robot file's. None: no limits (unlimited, the explicit choice);
            or other Limits.
        **overrides : float
            Any of the eighteen parameters of :class:`Robot` (e.g. ``k_s=120.0``), or the
            spine damper ``c_s``.

        Returns
        -------
        Robot

        Raises
        ------
        ValueError
            On an unknown parameter name or an invalid value.

        Examples
        --------
        >>> robot = Robot.bqr3(k_s=120.0)
        >>> robot.m_bB, robot.l_bF, robot.k_s
        (10.72, 0.36, 120.0)
        """
        unknown = set(overrides) - set(_ALL_PARAMETERS)
        if unknown:
            raise ValueError(f"unknown Robot parameter(s) {sorted(unknown)}; valid: {_ALL_PARAMETERS}")
        params, name, description = _BQR3_FILE
        chosen = _BQR3_LIMITS if limits is _FILE_LIMITS else limits
        return cls(**{**params, **overrides}, name=name, description=description, limits=chosen)

    @classmethod
    def from_toml(cls, source) -> "Robot":
        """A robot from a robot file (path) or its TOML text (``docs/robot-files.md``).

        Which one ``source`` is: an ``os.PathLike`` (``pathlib.Path``) is always a path;
        a ``str`` is TOML text when it contains a newline and a path otherwise (no valid
        robot file fits on one line; a path may hold ``=``, ``[`` or spaces). For text
        only use :meth:`from_toml_text`; for paths only ``flexspine.robot_file.load``.

        Parameters
        ----------
        source : str or path-like
            A path, or the TOML text itself (a ``str`` with a newline).

        Returns
        -------
        Robot
            With ``name`` and ``description`` from the file.

        Raises
        ------
        flexspine.robot_file.RobotFileError
            (a ValueError) naming the file, the line and the key of a bad entry; also
            for a path that is not a regular file (FIFO, device, directory) or a file
            of more than ``flexspine.robot_file.MAX_FILE_BYTES`` bytes.

        Examples
        --------
        >>> from flexspine.robot_file import bundled_path
        >>> Robot.from_toml(bundled_path("bqr3")) == Robot.bqr3()
        True
        """
        return robot_file.loads(source)

    @classmethod
    def from_toml_text(cls, text: str) -> "Robot":
        """A robot from robot-file TOML text (never read as a path).

        Parameters
        ----------
        text : str
            The text of a robot file (``docs/robot-files.md``).

        Returns
        -------
        Robot

        Raises
        ------
        flexspine.robot_file.RobotFileError
            (a ValueError) naming the line and the key of a bad entry.

        Examples
        --------
        >>> Robot.from_toml_text(Robot.bqr3().to_toml()) == Robot.bqr3()
        True
        """
        return robot_file.load_text(text)

    def to_toml(self) -> str:
        """This robot as robot-file TOML text (SI units, numbers in ``repr`` form).

        Returns
        -------
        str
            ``Robot.from_toml(r.to_toml()) == r`` exactly.

        Examples
        --------
        >>> r = Robot.bqr3(k_s=120.0)
        >>> Robot.from_toml(r.to_toml()) == r
        True
        """
        return robot_file.dumps(self)

    def to_urdf(self) -> str:
        """URDF text of this robot: the planar base as slide x, slide z, hinge, joint ``qNN``
        = coordinate NN, hinges about -y (``flexspine.export``).

        Returns
        -------
        str
            The URDF document (the spine spring only as a comment: URDF has none).

        Examples
        --------
        >>> Robot.bqr3().to_urdf().count("<joint ")
        16
        """
        from . import export

        return export.to_urdf(self)

    def to_mjcf(self, ground: bool = False, **options: Any) -> str:
        """MJCF text of this robot (``flexspine.export.to_mjcf``), the spine spring as joint
        stiffness.

        Parameters
        ----------
        ground : bool
            Add a floor and toe contact spheres.
        **options
            ``friction``, ``toe_radius``, ``timestep``, ``contact_timeconst`` of
            ``flexspine.export.to_mjcf``.

        Returns
        -------
        str
            The MJCF document.

        Examples
        --------
        >>> 'name="floor"' in Robot.bqr3().to_mjcf(ground=True)
        True
        """
        from . import export

        return export.to_mjcf(self, ground=ground, **options)

    @classmethod
    def from_dict(cls, d: Dict[str, float]) -> "Robot":
        """A robot from the parameters of :meth:`to_dict` (the inverse of it).

        Parameters
        ----------
        d : dict of str to float
            Parameter names and values (missing optional ones take their defaults).

        Returns
        -------
        Robot

        Raises
        ------
        ValueError
            On an unknown parameter name, a missing mass or length, or an invalid value
            (``InputTypeError``, also a ``TypeError``, when ``d`` is not a mapping).

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> Robot.from_dict(robot.to_dict()) == robot
        True
        """
        if not isinstance(d, Mapping):
            raise InputTypeError(f"d must be a dict of Robot parameters, got {type(d).__name__}")
        bad = [k for k in d if not isinstance(k, str)]
        if bad:
            raise InputTypeError(f"d: parameter names must be strings, got {bad[0]!r}; valid: {_PARAMETERS}")
        unknown = set(d) - set(_ALL_PARAMETERS)
        if unknown:
            raise ValueError(f"unknown Robot parameter(s) {sorted(unknown)}; valid: {_ALL_PARAMETERS}")
        missing = [k for k in _PARAMETERS[:8] if k not in d]
        if missing:
            raise ValueError(f"d: missing required Robot parameter(s) {missing}; required: {_PARAMETERS[:8]}, "
                             f"optional: {_ALL_PARAMETERS[8:]}")
        return cls(**cast(Dict[str, Any], d))

    def to_dict(self) -> Dict[str, float]:
        """All eighteen parameters, defaults resolved, and the spine damper ``c_s`` when it is not zero.

        Returns
        -------
        dict of str to float

        Examples
        --------
        >>> d = Robot.bqr3().to_dict()
        >>> len(d), d["c_bB"], round(d["J_bB"], 6)
        (18, 0.12, 0.051456)
        >>> Robot.bqr3(c_s=2.0).to_dict()["c_s"]
        2.0
        """
        d = {k: getattr(self, k) for k in _PARAMETERS}
        for k in _OPTIONAL_PARAMETERS:
            if getattr(self, k) != 0.0:
                d[k] = getattr(self, k)
        return d

    def replace(self, **changes: Any) -> "Robot":
        """A copy with some parameters (or the limits) changed; name, description and limits kept.

        Changing a mass or length does not keep a previously derived default CoM offset or
        inertia: give those again if needed.

        Parameters
        ----------
        **changes : float
            New values of any of the parameters, or ``limits`` (a
            :class:`~flexspine.limits.Limits`, or None for no limits).

        Returns
        -------
        Robot

        Raises
        ------
        ValueError
            On an unknown parameter name or an invalid value.

        Examples
        --------
        >>> Robot.bqr3().replace(k_s=50.0).k_s
        50.0
        >>> Robot.bqr3().replace(limits=None).limits is None
        True
        """
        unknown = set(changes) - set(_ALL_PARAMETERS) - {"limits"}
        if unknown:
            raise ValueError(f"unknown Robot parameter(s) {sorted(unknown)}; valid: {_ALL_PARAMETERS} and limits")
        limits = changes.pop("limits", self.limits)
        return Robot(**{**self.to_dict(), **changes}, name=self.name, description=self.description, limits=limits)

    # ----------------------------------------------------------------- derived constants
    @property
    def m0(self) -> float:
        """Trunk mass m0 = m_bB + m_bF (eq. 1) [kg].

        Examples
        --------
        >>> round(Robot.bqr3().m0, 6)
        26.8
        """
        return self.m_bB + self.m_bF

    @property
    def total_mass(self) -> float:
        """Whole-robot mass, legs included [kg].

        Examples
        --------
        >>> round(Robot.bqr3().total_mass, 6)
        40.44
        """
        return self.m0 + 4 * (self.m1 + self.m2)

    @property
    def armature(self) -> np.ndarray:
        """(12,) reflected rotor inertia of each coordinate [kg m^2], MuJoCo's ``armature``.

        ``N^2 J_rotor`` of the motor of each joint (``robot.limits``,
        :attr:`flexspine.limits.Motor.rotor_inertia`), 0 for the base coordinates, for a
        passive joint and for a robot without limits. Added to the diagonal of M, so
        inverse dynamics gains ``a_k qdd_k`` and the kinetic energy ``a_k qd_k^2 / 2``
        (docs/limits.md, "Rotor inertia").

        Examples
        --------
        >>> float(Robot.bqr3().armature.max())          # BQR3's default: no rotors (the paper's model)
        0.0
        """
        return np.concatenate([np.zeros(3), np.asarray(self._armature, dtype=float)])

    @property
    def d_c(self) -> float:
        """Distance from H_B to the trunk CoM r_c with a straight spine [m].

        Examples
        --------
        >>> round(Robot.bqr3().d_c, 6)
        0.3
        """
        c_bB, c_bF = cast(float, self.c_bB), cast(float, self.c_bF)  # resolved in __post_init__
        return (self.m_bB * c_bB + self.m_bF * (self.l_bB + c_bF)) / self.m0

    # ----------------------------------------------------------------- dynamics (eq. 8)
    def mass_matrix(self, q, out: Optional[np.ndarray] = None) -> np.ndarray:
        """M(q) of eq. 8, symmetric positive definite.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        out : ndarray, optional
            C-contiguous float64 array of the result's shape to write into (no allocation).

        Returns
        -------
        ndarray, shape (12, 12) or (N, 12, 12)
            [kg, kg m, kg m^2].

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> M = robot.mass_matrix(np.zeros(12))
        >>> M.shape, round(float(M[0, 0]), 2)           # the whole mass on x_hB
        ((12, 12), 40.44)
        >>> robot.mass_matrix(np.zeros((5, 12))).shape
        (5, 12, 12)
        """
        return self._model.mass_matrix(as_array("q", q), out)

    def coriolis(self, q, qd, out: Optional[np.ndarray] = None) -> np.ndarray:
        """C(q, qd): the Coriolis and centrifugal vector of eq. 8; C(q, 0) = 0.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].
        out : ndarray, optional
            C-contiguous float64 array of the result's shape to write into (no allocation).

        Returns
        -------
        ndarray, shape (12,) or (N, 12)
            [N, N m].

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> bool(robot.coriolis(np.zeros(12), np.zeros(12)).any())
        False
        """
        return self._model.coriolis(as_array("q", q), as_array("qd", qd), out)

    def gravity(self, q, out: Optional[np.ndarray] = None) -> np.ndarray:
        """G(q) = dV/dq with V = sum m g y + k_s phi_S^2 / 2.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        out : ndarray, optional
            C-contiguous float64 array of the result's shape to write into (no allocation).

        Returns
        -------
        ndarray, shape (12,) or (N, 12)
            [N, N m]; row 3 holds k_s phi_S.

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> G = Robot.bqr3().gravity(np.zeros(12))
        >>> round(float(G[1]), 4)                        # total weight on y_hB: 40.44 * 9.81
        396.7164
        """
        return self._model.gravity(as_array("q", q), out)

    def dynamics_terms(self, q, qd, out: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None
                       ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, G) of eq. 8 in one pass.

        C and G are those of eq. 8 alone: a spine damper's ``c_s qd_3`` (:attr:`c_s`,
        docs/damper.md) is in neither, so ``M qdd + C + G + c_s qd_3 e_3`` is the generalised
        force of :meth:`inverse_dynamics`. Kinematics once, four states at a time in Rust: the fastest way to get all three for a
        stack. Equal to the separate calls to round-off (the sums are grouped differently).

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].
        out : tuple of three ndarray, optional
            Arrays of the shapes of M, C and G to write into.

        Returns
        -------
        M : ndarray, shape (12, 12) or (N, 12, 12)
        C, G : ndarray, shape (12,) or (N, 12)

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> Q = np.random.default_rng(0).uniform(-1, 1, (8, 12))
        >>> M, C, G = Robot.bqr3().dynamics_terms(Q, Q)
        >>> M.shape, C.shape, G.shape
        ((8, 12, 12), (8, 12), (8, 12))
        """
        if out is not None and (not isinstance(out, tuple) or len(out) != 3):
            raise ValueError("argument out: expected a tuple of three arrays (M, C, G)")
        return self._model.dynamics_terms(as_array("q", q), as_array("qd", qd), out)

    def inverse_dynamics(self, q, qd, qdd, toe_forces=None, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Generalised force ``M qdd + C + G - sum_i J_i^T lambda_i`` (eq. 8), plus ``c_s qd_3`` in row 3 with a spine damper.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].
        qdd : array_like, shape of q
            Generalised accelerations [m/s^2, rad/s^2].
        toe_forces : array_like, shape (4, 2) or (N, 4, 2), optional
            Ground forces lambda_i on the toes FL, FR, BL, BR [N]; zero rows for toes off the
            ground (default: none).
        out : ndarray, optional
            C-contiguous float64 array of the result's shape to write into (no allocation).

        Returns
        -------
        ndarray, shape (12,) or (N, 12)
            Rows 4..11 are the joint torques u [N m] that produce qdd; rows 0..3 the residual on
            the base (x_hB, y_hB, phi_B) and the spine, zero only if the toe forces and the spine
            torque are consistent with the motion.

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> q = np.zeros(12)
        >>> tau = robot.inverse_dynamics(q, q, q)       # holding still against gravity
        >>> np.allclose(tau, robot.gravity(q))
        True
        """
        f = None if toe_forces is None else as_array("toe_forces", toe_forces)
        return self._model.inverse_dynamics(as_array("q", q), as_array("qd", qd), as_array("qdd", qdd), f, out)

    def forward_dynamics(self, q, qd, u, toe_forces=None, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Accelerations of the unconstrained model: ``qdd = M^-1 (B u + sum J^T lambda - C - G)``.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].
        u : array_like, shape (8,) or (N, 8)
            Joint torques [N m] in the order of coordinates 4..11.
        toe_forces : array_like, shape (4, 2) or (N, 4, 2), optional
            Ground forces on the toes FL, FR, BL, BR [N].
        out : ndarray, optional
            C-contiguous float64 array of the result's shape to write into (no allocation).

        Returns
        -------
        ndarray, shape (12,) or (N, 12)
            [m/s^2, rad/s^2].

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> qdd = robot.forward_dynamics(np.zeros(12), np.zeros(12), np.zeros(8))
        >>> round(float(qdd[1]), 6)                      # free fall
        -9.81
        """
        f = None if toe_forces is None else as_array("toe_forces", toe_forces)
        return self._model.forward_dynamics(as_array("q", q), as_array("qd", qd), as_array("u", u), f, out)

    def constrained_dynamics(self, q, qd, u, constraints: Sequence[Constraint], t: float = 0.0,
                             stabilization: float = 0.0, tolerance: float = CONSTRAINT_TOL
                             ) -> Tuple[np.ndarray, np.ndarray]:
        """One KKT solve (docs/model.md section 5): accelerations and multipliers.

        ``M qdd + C + G = B u + sum A_k^T mu_k`` with the rows of ``constraints`` imposed at
        acceleration level.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            State(s). ``q`` must satisfy the position constraints: ``|Phi(q, t)| <=
            tolerance`` for every row (a toe within ``tolerance`` m of its point, a joint
            within ``tolerance`` rad of its angle).
        u : array_like, shape (8,) or (N, 8)
            Joint torques [N m].
        constraints : sequence of Constraint
            :class:`~flexspine.constraints.ToeContact`, :class:`~flexspine.constraints.JointLock`
            and :class:`~flexspine.constraints.JointTrajectory` rows.
        t : float, default 0
            Time [s] (for prescribed joint motions).
        stabilization : float, default 0
            Baumgarte natural frequency [rad/s] (0 = none).
        tolerance : float, default 1e-6
            Largest constraint error accepted in ``q`` [m, rad]; ``math.inf`` turns the check
            off (e.g. to evaluate the Baumgarte-stabilised dynamics off the constraints).

        Returns
        -------
        qdd : ndarray, shape (12,) or (N, 12)
            Accelerations.
        multipliers : ndarray, shape (m,) or (N, m)
            In the order of ``constraints`` (2 per toe: the ground force on it; 1 per joint: the
            extra torque the joint needs).

        Raises
        ------
        flexspine.ConstraintError
            If ``q`` violates a row by more than ``tolerance`` (the row and the error are
            named), or the rows are dependent at ``q`` (a singular set, tested relative to the
            rows' scale); a ``ValueError``. On a stack the message names the state.
        ValueError
            For a malformed argument, or a result that is not finite.

        Examples
        --------
        >>> from flexspine import ToeContact
        >>> robot = Robot.bqr3()
        >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> P = robot.toe_positions(q)
        >>> qdd, mu = robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [ToeContact("BL", P[2])])
        >>> mu.shape, np.allclose(robot.toe_jacobians(q)[2] @ qdd, 0.0)   # the toe does not move
        ((2,), True)
        """
        return self._model.constrained_dynamics(as_array("q", q), as_array("qd", qd), as_array("u", u),
                                                specs(constraints), as_finite("t", t),
                                                as_finite("stabilization", stabilization, nonnegative=True),
                                                as_tolerance("tolerance", tolerance))

    def impact(self, q, qd, constraints: Sequence[Constraint], t: float = 0.0,
               tolerance: float = CONSTRAINT_TOL) -> np.ndarray:
        """Plastic impact onto ``constraints``: qd projected M-orthogonally onto ``A qd = db/dt``.

        Momentum of the base is kept for joint rows; kinetic energy is lost.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            State just before the impact; ``q`` must satisfy the position constraints to
            ``tolerance``.
        constraints : sequence of Constraint
            The rows that hold after the impact.
        t : float, default 0
            Time [s].
        tolerance : float, default 1e-6
            Largest constraint error accepted in ``q`` [m, rad].

        Returns
        -------
        ndarray, shape (12,) or (N, 12)
            The velocities just after the impact.

        Raises
        ------
        flexspine.ConstraintError
            If ``q`` violates a row by more than ``tolerance`` (named), or the rows are dependent.

        Examples
        --------
        >>> from flexspine import JointLock
        >>> robot = Robot.bqr3()
        >>> qd = np.zeros(12); qd[0] = 1.0; qd[3] = 2.0
        >>> after = robot.impact(np.zeros(12), qd, [JointLock("phi_S", 0.0)])
        >>> abs(float(after[3])) < 1e-12                 # the spine stopped
        True
        >>> np.allclose(robot.momentum(np.zeros(12), after), robot.momentum(np.zeros(12), qd))
        True
        """
        qd_plus, _ = self._model.impact(as_array("q", q), as_array("qd", qd), specs(constraints), as_finite("t", t),
                                        as_tolerance("tolerance", tolerance))
        return qd_plus

    # ----------------------------------------------------------------- kinematics
    def _kin(self, what: str, q, qd=None) -> np.ndarray:
        return self._model.kinematics(what, as_array("q", q), None if qd is None else as_array("qd", qd))

    def toe_positions(self, q) -> np.ndarray:
        """Toe positions P_i in the order FL, FR, BL, BR.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].

        Returns
        -------
        ndarray, shape (4, 2) or (N, 4, 2)
            [m]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> Robot.bqr3().toe_positions(np.zeros(12))[0]      # straight legs, level robot
        array([1.44, 0.  ])
        """
        return self._kin("toe_positions", q)

    def toe_velocities(self, q, qd) -> np.ndarray:
        """Toe velocities J_i qd.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        ndarray, shape (4, 2) or (N, 4, 2)
            [m/s]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> qd = np.zeros(12); qd[0] = 1.0
        >>> Robot.bqr3().toe_velocities(np.zeros(12), qd)[3]
        array([1., 0.])
        """
        return self._kin("toe_velocities", q, qd)

    def toe_jacobians(self, q) -> np.ndarray:
        """J_i = dP_i/dq (Appendix A, eq. f).

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].

        Returns
        -------
        ndarray, shape (4, 2, 12) or (N, 4, 2, 12)
            [m/m, m/rad]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> J = Robot.bqr3().toe_jacobians(np.zeros(12))
        >>> J.shape, J[0, :, :2].tolist()
        ((4, 2, 12), [[1.0, 0.0], [0.0, 1.0]])
        """
        return self._kin("toe_jacobians", q)

    def toe_jdot_qd(self, q, qd) -> np.ndarray:
        """Jdot_i qd: the toe accelerations at qdd = 0.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        ndarray, shape (4, 2) or (N, 4, 2)
            [m/s^2]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> qd = np.zeros(12); qd[2] = 1.0                 # pitching at 1 rad/s
        >>> Robot.bqr3().toe_jdot_qd(np.zeros(12), qd)[2]     # centripetal toward H_B
        array([-0.84,  0.  ])
        """
        return self._kin("toe_jdot_qd", q, qd)

    def body_positions(self, q) -> np.ndarray:
        """CoM x, y and absolute angle of each body, in the order of ``flexspine.BODY_NAMES``.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].

        Returns
        -------
        ndarray, shape (10, 3) or (N, 10, 3)
            [m, m, rad]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> Robot.bqr3().body_positions(np.zeros(12))[1]     # the front trunk
        array([0.42, 0.  , 0.  ])
        """
        return self._kin("body_positions", q)

    def body_velocities(self, q, qd) -> np.ndarray:
        """CoM vx, vy and angular velocity of each body (``flexspine.BODY_NAMES``).

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        ndarray, shape (10, 3) or (N, 10, 3)
            [m/s, m/s, rad/s]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> qd = np.zeros(12); qd[0] = 1.0
        >>> Robot.bqr3().body_velocities(np.zeros(12), qd)[0]
        array([1., 0., 0.])
        """
        return self._kin("body_velocities", q, qd)

    def joint_positions(self, q) -> np.ndarray:
        """Proximal joint of each body: H_B, S, H_F, K_FL, H_F, K_FR, H_B, K_BL, H_B, K_BR.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].

        Returns
        -------
        ndarray, shape (10, 2) or (N, 10, 2)
            [m]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> Robot.bqr3().joint_positions(np.zeros(12))[:3]   # H_B, S, H_F
        array([[0.  , 0.  ],
               [0.24, 0.  ],
               [0.6 , 0.  ]])
        """
        return self._kin("joint_positions", q)

    def trunk_com(self, q) -> np.ndarray:
        """Trunk CoM r_c of eq. 1 (the two trunk segments only).

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].

        Returns
        -------
        ndarray, shape (2,) or (N, 2)
            [m]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> Robot.bqr3().trunk_com(np.zeros(12))              # d_c = 0.30 m ahead of H_B
        array([0.3, 0. ])
        """
        return self._kin("trunk_com", q)

    def trunk_com_velocity(self, q, qd) -> np.ndarray:
        """Velocity of the trunk CoM, d r_c / dt.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        ndarray, shape (2,) or (N, 2)
            [m/s]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> qd = np.zeros(12); qd[1] = -1.0
        >>> Robot.bqr3().trunk_com_velocity(np.zeros(12), qd)
        array([ 0., -1.])
        """
        return self._kin("trunk_com_velocity", q, qd)

    def com(self, q) -> np.ndarray:
        """Whole-robot CoM (legs included).

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].

        Returns
        -------
        ndarray, shape (2,) or (N, 2)
            [m]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> Robot.bqr3().com(np.zeros(12))
        array([0.404481, 0.      ])
        """
        return self._kin("com", q)

    def com_velocity(self, q, qd) -> np.ndarray:
        """Whole-robot CoM velocity.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        ndarray, shape (2,) or (N, 2)
            [m/s]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> qd = np.zeros(12); qd[0] = 2.0
        >>> Robot.bqr3().com_velocity(np.zeros(12), qd)
        array([2., 0.])
        """
        return self._kin("com_velocity", q, qd)

    def momentum(self, q, qd) -> np.ndarray:
        """Linear momentum (p_x, p_y) and angular momentum L about the whole-robot CoM.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        ndarray, shape (3,) or (N, 3)
            [N s, N s, N m s]

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value.

        Examples
        --------
        >>> qd = np.zeros(12); qd[0] = 1.0
        >>> Robot.bqr3().momentum(np.zeros(12), qd)          # total mass 40.44 kg
        array([40.44,  0.  ,  0.  ])
        """
        return self._kin("momentum", q, qd)

    def energy_terms(self, q, qd) -> Dict[str, Union[float, np.ndarray]]:
        """Translational and rotational kinetic, gravitational and spring energy.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        dict of str to float or ndarray
            ``translational``, ``rotational``, ``gravity``, ``spring`` [J]: floats for one state,
            (N,) arrays for a stack. ``rotational`` holds the rotors' ``a_k qd_k^2 / 2``
            too (:attr:`armature`).

        Examples
        --------
        >>> q = np.zeros(12); q[3] = 0.1
        >>> round(Robot.bqr3(k_s=100.0).energy_terms(q, np.zeros(12))["spring"], 6)     # k_s phi_S^2 / 2
        0.5
        """
        e = self._kin("energy_terms", q, qd)
        keys = ("translational", "rotational", "gravity", "spring")
        if e.ndim == 1:
            return {k: float(e[i]) for i, k in enumerate(keys)}
        return {k: e[:, i] for i, k in enumerate(keys)}

    def _motion_samples(self, q, qd) -> Dict[str, np.ndarray]:
        """The trunk CoM and its velocity, the toe positions and velocities and the energy
        terms of a stack of states, from one kinematics pass per state (what a take-off
        record reads; the same numbers, to the bit, as :meth:`trunk_com`,
        :meth:`trunk_com_velocity`, :meth:`toe_positions`, :meth:`toe_velocities` and
        :meth:`energy_terms`).

        Parameters
        ----------
        q, qd : array_like, shape (N, 12)
            Coordinates [m, rad] and velocities [m/s, rad/s].

        Returns
        -------
        dict of str to ndarray
            ``trunk_com``, ``trunk_com_velocity`` (N, 2); ``toe_positions``,
            ``toe_velocities`` (N, 4, 2); ``translational``, ``rotational``, ``gravity``,
            ``spring`` (N,) [m, m/s, J].
        """
        s = self._kin("motion_samples", q, qd).reshape(-1, 24)
        return {"trunk_com": s[:, 0:2], "trunk_com_velocity": s[:, 2:4],
                "toe_positions": s[:, 4:12].reshape(-1, 4, 2), "toe_velocities": s[:, 12:20].reshape(-1, 4, 2),
                "translational": s[:, 20], "rotational": s[:, 21], "gravity": s[:, 22], "spring": s[:, 23]}

    def energy(self, q, qd):
        """Kinetic and potential energy: T of Appendix A eq. a and V of eq. b.

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates (docs/model.md section 2) [m, rad].
        qd : array_like, shape of q
            Generalised velocities [m/s, rad/s].

        Returns
        -------
        kinetic, potential : float or ndarray, shape (N,)
            [J].

        Examples
        --------
        >>> q = np.zeros(12); q[1] = 1.0
        >>> T, V = Robot.bqr3().energy(q, np.zeros(12))
        >>> T, round(V, 4)                                      # m g y of 40.44 kg at 1 m
        (0.0, 396.7164)
        """
        e = self._kin("energy_terms", q, qd)
        if e.ndim == 1:
            return float(e[0] + e[1]), float(e[2] + e[3])
        return e[:, 0] + e[:, 1], e[:, 2] + e[:, 3]

    # ----------------------------------------------------------------- simulation
    def simulate(self, q0, qd0, *, t_end: float, dt: float = 1e-4, t0: float = 0.0,
                 constraints: Sequence[Constraint] = (), torques=None,
                 events: Sequence[str] = (), event_toes: Sequence = ("FL", "FR", "BL", "BR"),
                 stabilization: Optional[float] = None, project: bool = True, record_every: int = 1,
                 constraint_tol: float = CONSTRAINT_TOL, energy_tol: float = ENERGY_TOL,
                 limits: Optional[Limits] = None, apply_limits: Sequence[str] = ("stops", "torques"),
                 held_stops: Optional[Mapping[Any, str]] = None, contact: Any = None, sensitivities=None):
        """Fixed-step RK4 of the constrained system (docs/model.md section 5), from ``t0`` to ``t_end``.

        Parameters
        ----------
        q0, qd0 : array_like, shape (12,) or (N, 12)
            Initial state(s); a stack of N runs in parallel and returns a list (with
            torques that are a function of time, four runs at a time: see
            :meth:`simulate_many`).
        t_end : float
            End of the phase [s] (unless an event comes first).
        dt : float, default 1e-4
            Largest step [s]; shrunk so that a whole number of steps ends on ``t_end``.
        t0 : float, default 0
            Start time [s].
        constraints : sequence of Constraint, default ()
            :class:`~flexspine.constraints.ToeContact`, :class:`~flexspine.constraints.JointLock`
            and :class:`~flexspine.constraints.JointTrajectory` rows (default: free motion).
        torques : tuple, optional
            None (u = 0), or ``(times (K,), values (K, 8))`` [s, N m], interpolated linearly in
            Rust and held constant outside the table. A kink of the table inside an RK4 step
            lowers the step's order: put the samples on the step times to keep fourth order.
        events : sequence of str, default ()
            Any of ``"touchdown"`` (a toe of ``event_toes`` that is not held and has been higher
            than 1e-6 m during the phase crosses height 0 downwards) and ``"liftoff"`` (the
            normal force lambda_y of a held toe of ``event_toes`` falls to 0; at ``t0`` already
            if it is <= 0 there, a one-sample phase). The event step is refined to hit the
            event to ~1e-12.
        event_toes : str or int or sequence of them, default ("FL", "FR", "BL", "BR")
            The toes the events watch.
        stabilization : float, optional
            Baumgarte natural frequency [rad/s]; None = 0 with projection,
            ``min(0.025 / h, 50)`` without.
        project : bool, default True
            After every step, project positions and rates back onto the constraints (drift at
            round-off, ~1e-15); False leaves drift control to the Baumgarte terms.
        record_every : int, default 1
            Record every k-th step (the first and last always), an integer in [1, 2**53].
        constraint_tol : float, default 1e-6
            Largest constraint error [m, rad; m/s, rad/s for the rates] accepted in the start
            state and, with ``project``, after every projection; ``math.inf`` turns both off.
        energy_tol : float, default 1e-2
            Relative tolerance of the energy balance ``E(t) - E(t0) = W(t)`` (W: work of the
            joint torques and constraint forces), checked after every step; ``math.inf``
            turns it off.
        limits : Limits, optional
            Joint ranges and motors to apply inside the integrator (e.g. ``robot.limits``;
            default None: none, every result as without limits). With them the run uses the
            scalar integrator and returns a :class:`flexspine.limits_sim.LimitedTrajectory`:
            a free joint reaching an end of its range ends the phase with the event
            ``"stop"`` (``event_joint``, ``event_end``), and a joint of ``held_stops`` whose
            stop would pull ends it with ``"release"``; the torques ``u`` are clipped to the
            motors' envelopes at every evaluation (``u_demand``, ``saturation``).
            :func:`flexspine.limits_sim.simulate_with_stops` chains the phases through the
            stops' impacts.
        apply_limits : sequence of str, default ("stops", "torques")
            What of ``limits`` to apply: the ranges as stops, the motors' envelopes.
        held_stops : mapping, optional
            Joints (name or index 3..11) held at a stop, ``"lo"`` or ``"hi"``; each needs a
            :class:`~flexspine.constraints.JointLock` at exactly that end among ``constraints``.
        contact : FrictionContact, optional
            Toes in unilateral contact with Coulomb friction on the ground y = 0
            (docs/contact.md): each is free, sticking or slipping as the complementarity
            conditions choose, with lift-off, stick-slip, slip-stick and touch-down (a
            frictional plastic impact) as events refined in time; the run goes on through
            them to ``t_end`` and returns a ``ContactTrajectory`` (per-state ``modes``,
            ``toe_forces``, ``contact_events``). One start state; torques a time table or
            None; not with ``events``, ``held_stops`` or a ``ToeContact`` of the same toe.
            With ``limits`` the run also has the joint stops (a free joint reaching an end
            of its range: the event ``"joint_stop"``, a plastic impact onto the stop, the
            joint held while the stop pushes, ``"joint_release"`` when it would pull;
            ``stops``, ``stop_torque``) and the motors' envelopes (``u_demand``,
            ``saturation``), as ``limits`` alone gives them. A contact problem without a
            unique answer (Painleve's paradox, chattering) raises
            :class:`flexspine.ContactError`.
        sensitivities : True or sequence of str, optional
            Also the exact derivatives of the run (:meth:`simulate_sensitivities`, the same
            computation): True for every direction, or the directions of its ``wrt``. The
            run is then recorded at every step (``record_every`` must be 1, no ``limits``),
            and ``torques`` may also be a drive (per-stage torques or a toe-force law,
            :func:`flexspine.stance.stance_drive`).

        Returns
        -------
        Trajectory or list of Trajectory
            One per initial state. With ``sensitivities``, the pair ``(trajectory,
            RunSensitivities)`` (for a stack: the list of trajectories and the list of
            records).

        Raises
        ------
        TypeError
            For an argument of the wrong type (complex, bool, string arrays; None or a single
            constraint as ``constraints``; a non-bool ``project`` ...), naming it.
        ValueError
            On bad input (shapes, non-finite values, unknown events or toes), or a step ``dt``
            too large for the fastest rate of the model at the start state (spine spring,
            Baumgarte frequency, harmonic trajectories: ``h omega <= 0.25``; body angular
            speeds: ``h omega <= 0.1``); the message gives the largest stable dt.
        flexspine.ConstraintError
            If the start state does not satisfy the constraints (positions, or rates
            ``A qd0 = db/dt``) to ``constraint_tol`` (the row and the error are named; start
            velocities are never corrected silently: apply :meth:`impact` first to start from
            a plastic impact, and book its energy loss), or the rows are dependent.
        flexspine.SimulationError
            If the run diverges: a non-finite state, a state beyond 1e8 (m, rad, m/s, rad/s),
            an energy balance off by more than ``energy_tol`` of the run's energy scale, or a
            projection that does not bring the state back onto the constraints. The message
            gives the time.

        Notes
        -----
        Without a ``"liftoff"`` event a ground that pulls a held toe is flagged by
        ``Trajectory.ground_pulls``. With a ``"touchdown"`` event, a watched toe that is not
        held and is below the ground (by more than 1e-6 m) at a recorded state marks the
        run infeasible: ``Trajectory.infeasible_reason`` names it (``Trajectory.feasible``
        is False). The event arms a toe only once it has been higher than 1e-6 m in the
        phase, so a toe that starts on or below the ground can sink through it; the check
        is one vectorised pass over the recorded toe heights, kept as
        ``Trajectory.toe_height``.

        Examples
        --------
        A level robot dropped from 0.5 m hits the ground with its front toes first:

        >>> robot = Robot.bqr3()
        >>> q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, 4.0, -1.0, 4.0, -1.0])
        >>> traj = robot.simulate(q0, np.zeros(12), t_end=1.0, dt=1e-3, events=("touchdown",))
        >>> traj.event, traj.event_toe in ("FL", "FR"), traj.feasible
        ('touchdown', True, True)
        >>> bool(abs(robot.toe_positions(traj.q[-1])[0, 1]) < 1e-9)
        True

        Started with its front toes on the ground and moving down, it sinks through the
        ground without an event; the run says so:

        >>> q1 = q0.copy(); q1[1] -= robot.toe_positions(q0)[0, 1]
        >>> qd1 = np.zeros(12); qd1[1] = -1.0
        >>> sunk = robot.simulate(q1, qd1, t_end=0.02, dt=1e-3, events=("touchdown",))
        >>> sunk.event, sunk.feasible, sunk.infeasible_reason[:42]
        ('t_end', False, 'phase: toes FL, FR below the ground from t')
        """
        if sensitivities is not None:
            if contact is not None:
                raise ValueError("sensitivities: a run with friction contact (contact=) is not differentiated (its "
                                 "mode changes are not); simulate it without sensitivities")
            if limits is not None or held_stops:
                raise ValueError("sensitivities: joint stops and motor envelopes (limits=, held_stops=) are not "
                                 "differentiated; simulate without them")
            if record_every != 1:
                raise ValueError(f"record_every must be 1 with sensitivities (the run is replayed step by step), "
                                 f"got {record_every!r}")
            wrt = DIRECTIONS if sensitivities is True else sensitivities
            return self._simulate_with_sensitivities(
                q0, qd0, t_end=t_end, dt=dt, t0=t0, constraints=constraints, torques=torques, events=events,
                event_toes=event_toes, stabilization=stabilization, project=project, constraint_tol=constraint_tol,
                energy_tol=energy_tol, wrt=wrt, impact=False)
        events, stab, record_every = _common_simulation_options(events, record_every, stabilization)
        times, values = _torque_table(torques)
        cons = as_constraint_list(constraints)
        spec = specs(cons)
        if contact is not None:
            return self._simulate_contact(q0, qd0, contact, t_end, dt, t0, cons, (times, values), events, stab,
                                          project, record_every, constraint_tol, energy_tol, limits, held_stops,
                                          apply_limits)
        limit_args: Dict[str, Any] = {}
        if limits is not None:
            from .limits_sim import core_limit_args

            limit_args, held = core_limit_args(limits, apply_limits, held_stops)
            if tuple(float(a) for a in limits.rotor_inertia) != self._armature:
                raise ValueError("limits: its motors' rotor inertias differ from the robot's (robot.armature[3:]); "
                                 "the rotors are the robot's dynamics: simulate robot.replace(limits=...) instead")
        elif held_stops:
            raise ValueError("held_stops needs limits= (the ranges of the stops)")
        out = self._model.simulate(
            as_array("q0", q0), as_array("qd0", qd0), spec, times, values,
            as_finite("t0", t0), as_finite("t_end", t_end), as_finite("dt", dt, positive=True), stab,
            "touchdown" in events, "liftoff" in events, _event_toes(event_toes), record_every,
            as_bool("project", project), as_tolerance("constraint_tol", constraint_tol),
            as_tolerance("energy_tol", energy_tol), **limit_args,
        )
        trajs: List[Trajectory]
        if limits is not None:
            from .limits_sim import LimitedTrajectory

            trajs = [LimitedTrajectory._from_core_limited(d, cons, held) for d in (out if isinstance(out, list) else [out])]
        else:
            trajs = [Trajectory._from_core(d, cons) for d in (out if isinstance(out, list) else [out])]
        if "touchdown" in events:           # a free toe that never rose above the ground is not armed
            toes = _event_toes(event_toes)
            trajs = [tr._checked_for_touchdown(self, toes) for tr in trajs]
        return trajs if isinstance(out, list) else trajs[0]

    def _simulate_contact(self, q0, qd0, contact, t_end, dt, t0, cons, torques, events, stab, project, record_every,
                          constraint_tol, energy_tol, limits, held_stops, apply_limits=("stops", "torques")):
        """:meth:`simulate` with ``contact=`` (flexspine._contact)."""
        from ._contact import simulate_contact
        from .constraints import FrictionContact

        if not isinstance(contact, FrictionContact):
            raise InputTypeError(f"contact must be a flexspine.FrictionContact or None, got {type(contact).__name__}")
        if events:
            raise ValueError("events: a run with contact= watches its contact events itself (touch-down, lift-off, "
                             "slip, stick) and goes on through them; pass events=()")
        if held_stops:
            raise ValueError("held_stops: a run with contact= holds and releases its joint stops itself; start "
                             "with every joint inside its range and pass held_stops=None")
        q, qd = as_array("q0", q0), as_array("qd0", qd0)
        if q.shape != (12,) or qd.shape != (12,):
            raise ValueError(f"q0 and qd0 must have shape (12,) with contact= (one run), got {q.shape} and {qd.shape}")
        return simulate_contact(self, q, qd, contact, t_end=as_finite("t_end", t_end),
                                dt=as_finite("dt", dt, positive=True), t0=as_finite("t0", t0), constraints=cons,
                                torques=torques, stabilization=stab, project=as_bool("project", project),
                                record_every=record_every, constraint_tol=as_tolerance("constraint_tol", constraint_tol),
                                energy_tol=as_tolerance("energy_tol", energy_tol), limits=limits,
                                apply_limits=apply_limits)

    def simulate_many(self, runs: Sequence[Dict[str, Any]], *, dt: float = 1e-4, events: Sequence[str] = (),
                      event_toes: Sequence = ("FL", "FR", "BL", "BR"), stabilization: Optional[float] = None,
                      project: bool = True, record_every: int = 1, constraint_tol: float = CONSTRAINT_TOL,
                      energy_tol: float = ENERGY_TOL, limits: Optional[Limits] = None,
                      apply_limits: Sequence[str] = ("stops", "torques"), contact: Any = None
                      ) -> List[Trajectory]:
        """Independent simulations in parallel in Rust, each with its own constraints, torques, state and times.

        For parameter sweeps; the step, events and drift control are shared (see
        :meth:`simulate` for their meaning). Runs whose torques are a function of time
        (none, a constant, a time table, a per-stage table) are integrated four at a
        time (the four-lane RK4 of the core, every check of :meth:`simulate` kept per
        run): each run gives the same bits whichever runs share the call, and agrees
        with the same run simulated alone by :meth:`simulate` to round-off.

        Parameters
        ----------
        runs : sequence of dict
            Each with keys ``q0``, ``qd0`` ((12,) each), ``t_end`` and optionally ``t0`` (0),
            ``constraints`` (none) and ``torques`` (None).
        dt, events, event_toes, stabilization, project, record_every, constraint_tol, energy_tol : see :meth:`simulate`
            As in :meth:`simulate` (with its checks of every run).
        limits, apply_limits : see :meth:`simulate`
            With ``limits`` every run is :meth:`simulate` with them, one after the other
            (the scalar integrator: stops are events, torques saturate), and returns a
            :class:`flexspine.limits_sim.LimitedTrajectory`; chain a run through its stops
            with :func:`flexspine.limits_sim.simulate_with_stops`. With ``contact`` too,
            every run is the friction run with stops and envelopes of :meth:`simulate`.
        contact : FrictionContact, optional
            Unilateral Coulomb toes for every run, as in :meth:`simulate` (docs/contact.md);
            the runs are then simulated in parallel in Rust, one run per task (each a
            ``ContactTrajectory``, the bits of the same run simulated alone).

        Returns
        -------
        list of Trajectory
            In the order of ``runs``; with a ``"touchdown"`` event each run is checked for
            a watched free toe below the ground as :meth:`simulate` checks it
            (``Trajectory.infeasible_reason``).

        Raises
        ------
        ValueError
            On a bad run (the message names its index, ``runs[i]``, also for the
            ``TypeError``, ``ConstraintError`` and ``SimulationError`` of a run) or a bad
            shared option.

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> runs = [dict(q0=q0, qd0=np.zeros(12), t_end=t) for t in (0.01, 0.02)]
        >>> [round(float(tr.t[-1]), 6) for tr in robot.simulate_many(runs, dt=1e-3)]
        [0.01, 0.02]
        """
        if runs is None or isinstance(runs, (dict, str, bytes)) or not hasattr(runs, "__iter__"):
            raise InputTypeError(f"runs must be a sequence of dicts (one per run), got {type(runs).__name__}")
        if contact is not None:
            return self._simulate_many_contact(list(runs), contact, dt=dt, events=events, stabilization=stabilization,
                                               project=project, record_every=record_every,
                                               constraint_tol=constraint_tol, energy_tol=energy_tol, limits=limits,
                                               apply_limits=apply_limits)
        if limits is not None:
            return self._simulate_many_limited(list(runs), dict(
                dt=dt, events=events, event_toes=event_toes, stabilization=stabilization, project=project,
                record_every=record_every, constraint_tol=constraint_tol, energy_tol=energy_tol, limits=limits,
                apply_limits=apply_limits))
        events, stab, record_every = _common_simulation_options(events, record_every, stabilization)
        allowed = {"q0", "qd0", "t_end", "t0", "constraints", "torques"}
        packed, cons_per_run = [], []
        for i, run in enumerate(runs):
            if not isinstance(run, dict):
                raise ValueError(f"runs[{i}] must be a dict with keys q0, qd0, t_end (and t0, constraints, torques)")
            unknown, missing = set(run) - allowed, {"q0", "qd0", "t_end"} - set(run)
            if unknown or missing:
                raise ValueError(f"runs[{i}]: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}"
                                 if unknown else f"runs[{i}]: missing keys {sorted(missing)}")
            try:
                times, values = _torque_table(run.get("torques"))
                cons = as_constraint_list(run.get("constraints", ()))
                packed.append((as_array("q0", run["q0"]), as_array("qd0", run["qd0"]), specs(cons), times, values,
                               as_finite("t0", run.get("t0", 0.0)), as_finite("t_end", run["t_end"])))
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"runs[{i}]: {exc}") from None
            cons_per_run.append(cons)
        out = self._model.simulate_many(packed, as_finite("dt", dt, positive=True), stab, "touchdown" in events,
                                        "liftoff" in events, _event_toes(event_toes), record_every,
                                        as_bool("project", project), as_tolerance("constraint_tol", constraint_tol),
                                        as_tolerance("energy_tol", energy_tol))
        trajs = [Trajectory._from_core(d, c) for d, c in zip(out, cons_per_run)]
        if "touchdown" in events:           # as in simulate: a watched free toe below the ground marks the run
            toes = _event_toes(event_toes)
            trajs = [tr._checked_for_touchdown(self, toes) for tr in trajs]
        return trajs

    def _simulate_many_contact(self, runs: List[Any], contact: Any, *, dt, events, stabilization, project,
                               record_every, constraint_tol, energy_tol, limits, apply_limits) -> List[Trajectory]:
        """:meth:`simulate_many` with ``contact=``: every run checked as :meth:`simulate` checks it, then all
        in parallel in Rust (flexspine._contact.simulate_contact_many)."""
        from ._contact import simulate_contact_many
        from .constraints import FrictionContact

        if not isinstance(contact, FrictionContact):
            raise InputTypeError(f"contact must be a flexspine.FrictionContact or None, got {type(contact).__name__}")
        events, stab, record_every = _common_simulation_options(events, record_every, stabilization)
        if events:
            raise ValueError("events: a run with contact= watches its contact events itself (touch-down, lift-off, "
                             "slip, stick) and goes on through them; pass events=()")
        packed = []
        for i, run in enumerate(runs):
            if not isinstance(run, dict) or {"q0", "qd0", "t_end"} - set(run) or \
                    set(run) - {"q0", "qd0", "t_end", "t0", "constraints", "torques"}:
                raise ValueError(f"runs[{i}] must be a dict with keys q0, qd0, t_end (and t0, constraints, torques)")
            try:
                times, values = _torque_table(run.get("torques"))
                q, qd = as_array("q0", run["q0"]), as_array("qd0", run["qd0"])
                if q.shape != (12,) or qd.shape != (12,):
                    raise ValueError(f"q0 and qd0 must have shape (12,) with contact= (one run), got {q.shape} and "
                                     f"{qd.shape}")
                packed.append((q, qd, as_constraint_list(run.get("constraints", ())), times, values,
                               as_finite("t0", run.get("t0", 0.0)), as_finite("t_end", run["t_end"])))
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"runs[{i}]: {exc}") from None
        return list(simulate_contact_many(
            self, packed, contact, dt=as_finite("dt", dt, positive=True), stabilization=stab,
            project=as_bool("project", project), record_every=record_every,
            constraint_tol=as_tolerance("constraint_tol", constraint_tol),
            energy_tol=as_tolerance("energy_tol", energy_tol), limits=limits, apply_limits=apply_limits))

    def _simulate_many_limited(self, runs: List[Any], options: Dict[str, Any]) -> List[Trajectory]:
        """:meth:`simulate_many` with limits: each run by :meth:`simulate`, errors named by run."""
        out: List[Trajectory] = []
        allowed = {"q0", "qd0", "t_end", "t0", "constraints", "torques"}
        for i, run in enumerate(runs):
            if not isinstance(run, dict):
                raise ValueError(f"runs[{i}] must be a dict with keys q0, qd0, t_end (and t0, constraints, torques)")
            unknown, missing = set(run) - allowed, {"q0", "qd0", "t_end"} - set(run)
            if unknown or missing:
                raise ValueError(f"runs[{i}]: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}"
                                 if unknown else f"runs[{i}]: missing keys {sorted(missing)}")
            try:
                tr = self.simulate(run["q0"], run["qd0"], t_end=run["t_end"], t0=run.get("t0", 0.0),
                                   constraints=run.get("constraints", ()), torques=run.get("torques"), **options)
            except (TypeError, ValueError, _core.SimulationError) as exc:
                raise type(exc)(f"runs[{i}]: {exc}") from None
            out.append(cast(Trajectory, tr))
        return out

    # ----------------------------------------------------- exact derivatives (eq. 8)
    def inverse_dynamics_derivatives(self, q, qd, qdd, toe_forces=None,
                                     out: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None
                                     ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact derivatives of :meth:`inverse_dynamics`: ``d tau / d(q, qd, qdd)``.

        ``tau = M(q) qdd + C(q, qd) + G(q) - sum_i J_i(q)^T lambda_i``, the spine spring
        ``k_s phi_S`` included in G, the toe forces lambda_i held fixed. Computed by one
        forward-mode tangent Newton-Euler pass in Rust (``docs/derivatives.md``): exact to
        round-off, no step size.

        Parameters
        ----------
        q, qd, qdd : array_like, shape (12,) or (N, 12)
            The state and accelerations, as for :meth:`inverse_dynamics`.
        toe_forces : array_like, shape (4, 2) or (N, 4, 2), optional
            Ground forces on the toes FL, FR, BL, BR [N] (default: none).
        out : tuple of 3 ndarray, optional
            Float64 C-contiguous writeable arrays of the shapes returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout, or an array
            shared with an input or another output, raises ValueError naming ``out[k]``.

        Returns
        -------
        dtau_dq, dtau_dqd, dtau_dqdd : ndarray, shape (12, 12) or (N, 12, 12)
            ``[..., i, k] = d tau_i / d x_k``; ``dtau_dqdd`` is M(q).

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> robot = Robot.bqr3(k_s=50.0)
        >>> dq, dqd, dqdd = robot.inverse_dynamics_derivatives(np.zeros(12), np.zeros(12), np.zeros(12))
        >>> float(dq[3, 3])                              # the spring, k_s, plus gravity's moment
        50.0
        >>> bool(np.array_equal(dqdd, robot.mass_matrix(np.zeros(12)))), bool(dqd.any())
        (True, False)
        """
        f = None if toe_forces is None else as_array("toe_forces", toe_forces)
        return self._model.inverse_dynamics_derivatives(as_array("q", q), as_array("qd", qd), as_array("qdd", qdd), f,
                                                        out)

    def forward_dynamics_derivatives(self, q, qd, u=None, toe_forces=None,
                                     out: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None
                                     ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact derivatives of :meth:`forward_dynamics`: ``d qdd / d(q, qd, u)``.

        From ``ID(q, qd, FD(q, qd, u)) = B u``: ``dqdd/dq = -M^-1 dtau/dq``,
        ``dqdd/dqd = -M^-1 dtau/dqd`` (``dtau`` of :meth:`inverse_dynamics_derivatives` at
        the state's qdd) and ``dqdd/du = M^-1 B``; the toe forces are held fixed.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            The state [m, rad; m/s, rad/s].
        u : array_like, shape (8,) or (N, 8), optional
            Joint torques [N m] (default: zero).
        toe_forces : array_like, shape (4, 2) or (N, 4, 2), optional
            Ground forces on the toes FL, FR, BL, BR [N] (default: none).
        out : tuple of 3 ndarray, optional
            Float64 C-contiguous writeable arrays of the shapes returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout, or an array
            shared with an input or another output, raises ValueError naming ``out[k]``.

        Returns
        -------
        dqdd_dq, dqdd_dqd : ndarray, shape (12, 12) or (N, 12, 12)
        dqdd_du : ndarray, shape (12, 8) or (N, 12, 8)

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument), or a
            mass matrix that is not positive definite.

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> dq, dqd, du = robot.forward_dynamics_derivatives(np.zeros(12), np.zeros(12))
        >>> dq.shape, du.shape
        ((12, 12), (12, 8))
        >>> bool(np.allclose(du, np.linalg.inv(robot.mass_matrix(np.zeros(12)))[:, 4:]))
        True
        """
        q_arr = as_array("q", q)
        u_arr = np.zeros(q_arr.shape[:-1] + (8,)) if u is None else as_array("u", u)
        f = None if toe_forces is None else as_array("toe_forces", toe_forces)
        return self._model.forward_dynamics_derivatives(q_arr, as_array("qd", qd), u_arr, f, out)

    def bias_derivatives(self, q, qd) -> Tuple[np.ndarray, np.ndarray]:
        """Exact ``d(C + G)/dq`` and ``dC/dqd`` (the spine spring included in G).

        These are the first two blocks of :meth:`inverse_dynamics_derivatives` at
        ``qdd = 0``.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            The state [m, rad; m/s, rad/s].

        Returns
        -------
        dh_dq, dC_dqd : ndarray, shape (12, 12) or (N, 12, 12)

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> dh_dq, dc_dqd = Robot.bqr3().bias_derivatives(np.zeros(12), np.zeros(12))
        >>> bool(dc_dqd.any())                           # C is quadratic in qd
        False
        """
        q_arr = as_array("q", q)
        dq, dqd, _ = self._model.inverse_dynamics_derivatives(q_arr, as_array("qd", qd), np.zeros(q_arr.shape), None)
        return dq, dqd

    def inverse_dynamics_parameter_derivatives(self, q, qd, qdd, toe_forces=None,
                                               out: Optional[np.ndarray] = None) -> np.ndarray:
        """Exact ``d tau / d(parameters)`` of :meth:`inverse_dynamics` (toe forces fixed).

        Columns in the order of :meth:`to_dict`'s keys: m_bB, m_bF, m1, m2, l_bB, l_bF, l1,
        l2, g, k_s, c_bB, c_bF, c1, c2, J_bB, J_bF, J1, J2. Each parameter is independent:
        a length moves the joint or toe it places and leaves the CoM offsets and the
        inertias as they are (and a mass leaves the inertias).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (12,) or (N, 12)
            The state and accelerations.
        toe_forces : array_like, shape (4, 2) or (N, 4, 2), optional
            Ground forces on the toes FL, FR, BL, BR [N].
        out : ndarray, optional
            A float64 C-contiguous writeable array of the shape returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout raises
            ValueError naming ``out``.

        Returns
        -------
        ndarray, shape (12, 18) or (N, 12, 18)

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> q = np.zeros(12); q[3] = 0.2
        >>> d = Robot.bqr3().inverse_dynamics_parameter_derivatives(q, np.zeros(12), np.zeros(12))
        >>> round(float(d[3, 9]), 12)                    # d tau_3 / d k_s = phi_S
        0.2
        """
        f = None if toe_forces is None else as_array("toe_forces", toe_forces)
        return self._model.parameter_derivatives(False, as_array("q", q), as_array("qd", qd), as_array("qdd", qdd), f,
                                                 out)

    def forward_dynamics_parameter_derivatives(self, q, qd, u=None, toe_forces=None,
                                               out: Optional[np.ndarray] = None) -> np.ndarray:
        """Exact ``d qdd / d(parameters)`` of :meth:`forward_dynamics`: ``-M^-1 d tau/d(parameters)``.

        Columns as in :meth:`inverse_dynamics_parameter_derivatives`.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            The state.
        u : array_like, shape (8,) or (N, 8), optional
            Joint torques [N m] (default: zero).
        toe_forces : array_like, shape (4, 2) or (N, 4, 2), optional
            Ground forces on the toes FL, FR, BL, BR [N].
        out : ndarray, optional
            A float64 C-contiguous writeable array of the shape returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout raises
            ValueError naming ``out``.

        Returns
        -------
        ndarray, shape (12, 18) or (N, 12, 18)

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument), or a
            mass matrix that is not positive definite.

        Examples
        --------
        >>> d = Robot.bqr3().forward_dynamics_parameter_derivatives(np.zeros(12), np.zeros(12))
        >>> round(float(d[1, 8]), 12)                    # free fall: d y_hB'' / d g = -1
        -1.0
        """
        q_arr = as_array("q", q)
        u_arr = np.zeros(q_arr.shape[:-1] + (8,)) if u is None else as_array("u", u)
        f = None if toe_forces is None else as_array("toe_forces", toe_forces)
        return self._model.parameter_derivatives(True, q_arr, as_array("qd", qd), u_arr, f, out)

    def constrained_dynamics_derivatives(self, q, qd, u, constraints: Sequence[Constraint], t: float = 0.0,
                                         stabilization: float = 0.0, tolerance: float = CONSTRAINT_TOL,
                                         out: Optional[Tuple[np.ndarray, ...]] = None
                                         ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                    np.ndarray]:
        """Exact derivatives of :meth:`constrained_dynamics`: ``d(qdd, mu) / d(q, qd, u)``.

        The KKT solution satisfies ``M qdd + C + G - A^T mu = B u`` and the rows at
        acceleration level (Baumgarte terms included); differentiating both at the solution
        gives one KKT system per direction with the same matrix (``docs/derivatives.md``).
        The toe rows' multipliers enter as toe forces, so ``dqdd/dq`` includes how
        ``J^T lambda`` turns with the legs.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            State(s); ``q`` must satisfy the position rows to ``tolerance``.
        u : array_like, shape (8,) or (N, 8)
            Joint torques [N m].
        constraints : sequence of Constraint
            The rows, as for :meth:`constrained_dynamics`.
        t : float, default 0
            Time [s] (for prescribed joint motions).
        stabilization : float, default 0
            Baumgarte natural frequency [rad/s].
        tolerance : float, default 1e-6
            Largest constraint error accepted in ``q``; ``math.inf`` turns the check off.
        out : tuple of 6 ndarray, optional
            Float64 C-contiguous writeable arrays of the shapes returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout, or an array
            shared with an input or another output, raises ValueError naming ``out[k]``.

        Returns
        -------
        dqdd_dq, dqdd_dqd : ndarray, shape (12, 12) or (N, 12, 12)
        dqdd_du : ndarray, shape (12, 8) or (N, 12, 8)
        dmu_dq, dmu_dqd : ndarray, shape (m, 12) or (N, m, 12)
            ``m`` multipliers in the order of :meth:`constrained_dynamics`.
        dmu_du : ndarray, shape (m, 8) or (N, m, 8)

        Raises
        ------
        flexspine.ConstraintError
            As :meth:`constrained_dynamics` (a violated or singular set).
        ValueError
            For a malformed argument, or a result that is not finite.

        Examples
        --------
        >>> from flexspine import ToeContact
        >>> robot = Robot.bqr3()
        >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> held = [ToeContact("BL", robot.toe_positions(q)[2])]
        >>> d = robot.constrained_dynamics_derivatives(q, np.zeros(12), np.zeros(8), held)
        >>> [x.shape for x in d]
        [(12, 12), (12, 12), (12, 8), (2, 12), (2, 12), (2, 8)]
        >>> bool(np.allclose(robot.toe_jacobians(q)[2] @ d[2], 0.0))   # torques cannot move the held toe
        True
        """
        return self._model.constrained_dynamics_derivatives(
            as_array("q", q), as_array("qd", qd), as_array("u", u), specs(constraints), as_finite("t", t),
            as_finite("stabilization", stabilization, nonnegative=True), as_tolerance("tolerance", tolerance), out)

    def drive_dynamics_derivatives(self, q, qd, drive, constraints: Sequence[Constraint], t: float = 0.0,
                                   stabilization: float = 0.0) -> Tuple[np.ndarray, ...]:
        """A toe-force law's torques and constrained accelerations at a state, with their exact derivatives.

        The law (``ToeForceLaw``: docs/derivatives.md, "The toe-force law at one state")
        sets the stance torques ``u_s`` so that the KKT solution's stance-toe multipliers
        equal ``lambda_des / 2`` each, ``lambda_des = lambda(t) + m (k_p (r_ref - r_G) +
        k_d (v_ref - v_G))``, on top of its swing servos and feed-forward ``u_g``. This is
        the evaluation of one RK4 stage of ``simulate(..., torques=drive)`` and the same
        derivative the run sensitivities take per stage.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            State(s).
        drive : tuple
            A toe-force law, as ``simulate(..., torques=drive)`` takes it:
            :func:`flexspine.stance.stance_drive` or a take-off plan's ``plan.drive(kp, kd)``.
        constraints : sequence of Constraint
            The rows (they must hold the law's stance toes).
        t : float, default 0
            Time on the law's clock [s].
        stabilization : float, default 0
            Baumgarte natural frequency [rad/s].

        Returns
        -------
        u : ndarray, shape (8,) or (N, 8)
            Joint torques ``u_g + u_s`` [N m] (a swing law's spine servo acts on
            ``phi_S`` and is not among them).
        qdd : ndarray, shape (12,) or (N, 12)
        du_dq, du_dqd : ndarray, shape (8, 12) or (N, 8, 12)
        dqdd_dq, dqdd_dqd : ndarray, shape (12, 12) or (N, 12, 12)
        du_dt : ndarray, shape (8,) or (N, 8)
        dqdd_dt : ndarray, shape (12,) or (N, 12)
            Derivatives in ``t`` at a fixed state.

        Raises
        ------
        ValueError
            For a malformed argument (naming it), a drive that is not a toe-force law, or
            constraints that do not hold the law's stance toes.
        flexspine.ConstraintError
            Where the stance legs cannot set the toe forces (a singular stance Jacobian).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.paper import table5
        >>> plan = flexspine.plan_takeoff_for_case(table5()[1])
        >>> k = 100
        >>> u, qdd, du_dq, *rest = plan.robot.drive_dynamics_derivatives(
        ...     plan.q[k], plan.qd[k], plan.drive(625.0, 50.0), plan.constraints, t=float(plan.t[k]))
        >>> u.shape, qdd.shape, du_dq.shape, [x.shape for x in rest]
        ((8,), (12,), (8, 12), [(8, 12), (12, 12), (12, 12), (8,), (12,)])
        """
        if not (isinstance(drive, tuple) and drive and drive[0] == "toe_force"):
            raise ValueError("drive must be a toe-force law ('toe_force', ...): flexspine.stance.stance_drive(...) "
                             f"or a take-off plan's plan.drive(kp, kd); got {type(drive).__name__}")
        return tuple(_core.law_dynamics_derivatives(
            self._model, as_array("q", q), as_array("qd", qd), drive, specs(as_constraint_list(constraints)),
            as_finite("t", t), as_finite("stabilization", stabilization, nonnegative=True)))

    def mass_matrix_derivative(self, q, v, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Exact ``d(M(q) v)/dq``: the derivative of the mass matrix contracted with ``v``.

        ``[..., i, k] = sum_j dM_ij/dq_k v_j``; with ``v = qdd`` it is the ``M qdd`` part of
        ``d tau/dq`` (:meth:`inverse_dynamics_derivatives`). One tangent Newton-Euler pass
        at ``qd = 0`` without gravity and spring (``docs/derivatives.md``).

        Parameters
        ----------
        q : array_like, shape (12,) or (N, 12)
            Generalised coordinates [m, rad].
        v : array_like, shape of q
            The vector M is applied to.
        out : ndarray, optional
            A float64 C-contiguous writeable array of the shape returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout raises
            ValueError naming ``out``.

        Returns
        -------
        ndarray, shape (12, 12) or (N, 12, 12)

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value (the message names the argument).

        Examples
        --------
        >>> robot = Robot.bqr3()
        >>> D = robot.mass_matrix_derivative(np.zeros(12), np.ones(12))
        >>> D.shape, bool(D[:, :2].any())                # M does not depend on x_hB, y_hB
        ((12, 12), False)
        """
        return self._model.mass_matrix_derivative(as_array("q", q), as_array("v", v), out)

    def constrained_dynamics_parameter_derivatives(self, q, qd, u, constraints: Sequence[Constraint], t: float = 0.0,
                                                   stabilization: float = 0.0, tolerance: float = CONSTRAINT_TOL,
                                                   out: Optional[Tuple[np.ndarray, np.ndarray]] = None
                                                   ) -> Tuple[np.ndarray, np.ndarray]:
        """Exact ``d(qdd, mu) / d(parameters)`` of :meth:`constrained_dynamics`.

        The linearised KKT system of :meth:`constrained_dynamics_derivatives` along the 18
        parameter directions (columns as in :meth:`inverse_dynamics_parameter_derivatives`);
        the ground points, joint targets and torques are held fixed.

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            State(s); ``q`` must satisfy the position rows to ``tolerance``.
        u : array_like, shape (8,) or (N, 8)
            Joint torques [N m].
        constraints : sequence of Constraint
            The rows, as for :meth:`constrained_dynamics`.
        t : float, default 0
            Time [s].
        stabilization : float, default 0
            Baumgarte natural frequency [rad/s].
        tolerance : float, default 1e-6
            Largest constraint error accepted in ``q``; ``math.inf`` turns the check off.
        out : tuple of 2 ndarray, optional
            Float64 C-contiguous writeable arrays of the shapes returned, written in place
            and returned (numpy's ``out=``); a wrong shape, dtype or layout, or an array
            shared with an input or another output, raises ValueError naming ``out[k]``.

        Returns
        -------
        dqdd_dp : ndarray, shape (12, 18) or (N, 12, 18)
        dmu_dp : ndarray, shape (m, 18) or (N, m, 18)

        Raises
        ------
        flexspine.ConstraintError
            As :meth:`constrained_dynamics`.
        ValueError
            For a malformed argument, or a result that is not finite.

        Examples
        --------
        >>> from flexspine import ToeContact
        >>> robot = Robot.bqr3()
        >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> held = [ToeContact("BL", robot.toe_positions(q)[2])]
        >>> dqdd, dmu = robot.constrained_dynamics_parameter_derivatives(q, np.zeros(12), np.zeros(8), held)
        >>> dqdd.shape, dmu.shape
        ((12, 18), (2, 18))
        """
        return self._model.constrained_dynamics_parameter_derivatives(
            as_array("q", q), as_array("qd", qd), as_array("u", u), specs(constraints), as_finite("t", t),
            as_finite("stabilization", stabilization, nonnegative=True), as_tolerance("tolerance", tolerance), out)

    def simulate_sensitivities(self, q0, qd0, *, t_end: float, dt: float = 1e-4, t0: float = 0.0,
                               constraints: Sequence[Constraint] = (), torques=None,
                               events: Sequence[str] = (), event_toes: Sequence = ("FL", "FR", "BL", "BR"),
                               stabilization: Optional[float] = None, project: bool = True,
                               constraint_tol: float = CONSTRAINT_TOL, energy_tol: float = ENERGY_TOL,
                               wrt: Sequence[str] = DIRECTIONS,
                               impact: bool = False) -> Union[RunSensitivities, List[RunSensitivities]]:
        """The final state of a :meth:`simulate` run and its exact derivatives.

        The run is simulated as :meth:`simulate` does (same arguments, same checks, same
        final state), then replayed with every quantity carrying its derivatives: the
        Jacobian of the discrete run (its RK4 steps, projections and event step), exact to
        round-off, through the event that ends the phase (the event time moves with the
        inputs: ``dt_e = -(dg/dx dx + dg/dp) / (dg/dx dx/ds)``, and the final state gets the
        saltation term ``dx/ds dt_e``). docs/derivatives.md ("Run sensitivities") gives the
        equations.

        Parameters
        ----------
        q0, qd0 : array_like, shape (12,) or (N, 12)
            The start state, or a stack of N start states (the runs in parallel; a list of
            records is returned).
        t_end, dt, t0, constraints, torques, events, event_toes, stabilization, project, constraint_tol, energy_tol : see simulate
            As for :meth:`simulate`. ``torques`` is None (u = 0), a table ``(times, values)``
            (one row: constant torques), or a drive: per-stage torques ``("stages", values)``
            (``1 + 4 n`` rows, a phase without events) or a toe-force law
            (:func:`flexspine.stance.stance_drive`, ``TakeoffPlan.drive()``).
        wrt : sequence of str, default ("x0", "torques", "params", "points", "targets", "law", "t_end")
            The directions: the start state ``(q0, qd0)``, every entry of the torque table's
            values, the 18 robot parameters (``flexspine.PARAMETER_NAMES``), the ground
            points of the held toes (the ``ToeContact`` points, x and y, in the order of
            ``constraints``), the targets of the joint rows (a ``JointLock``'s angle, a
            harmonic ``JointTrajectory``'s offset, amplitude, omega and phase, a tabulated
            one's knot angles then knot rates, in the order of ``constraints``), a
            toe-force law's numbers (``"law"``: its force series' coefficients, the
            reference's start CoM and velocity, the gains), the end time (at a fixed
            number of steps: the step ``h = (t_end - t0) / n`` stretches). With a drive,
            ``"torques"`` are the per-stage table's entries or the law's feed-forward's.
            ``"omega"`` (not among the defaults): a toe-force law's frequency, its force
            series' ``omega`` (docs/derivatives.md).
        impact : bool, default False
            If the phase ends in a touchdown, follow it by the plastic impact
            (:meth:`impact`) onto ``constraints`` plus the landed toe held where it landed;
            the final rates and their derivatives are then those after the impact.

        Returns
        -------
        RunSensitivities or list of RunSensitivities
            One per start state. ``dx[name]``: ``d(q, qd)/d(name)``, shape ``(24,) + shape of the direction``;
            ``dt_event[name]``: the derivative of the event time; after a touchdown
            ``landing_point`` and ``dlanding[name]``; ``feasible`` and
            ``infeasible_reason`` as :meth:`simulate` marks the same run.

        Raises
        ------
        ValueError
            As :meth:`simulate`; for an unknown drive or direction in ``wrt``, a per-stage
            table of the wrong length or with events.
        flexspine.ConstraintError, flexspine.SimulationError
            As :meth:`simulate`, and a SimulationError for a grazing event (the event
            function does not change along the event step: its time is not differentiable).

        Notes
        -----
        The derivative of a torque table with a knot exactly on a stage time (``t0 + k h``
        or ``t0 + (k + 1/2) h``) is that of the segment the table evaluates there (the
        later one): the run has a kink in the end time there.

        Examples
        --------
        A free fall of the locked robot: the final height moves one for one with the start
        height, and the touch-down time with the start height as ``-1 / v_y(t_e)``:

        >>> from flexspine import JointLock
        >>> robot = Robot.bqr3()
        >>> q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, 4.0, -1.0, 4.0, -1.0])
        >>> locks = [JointLock(k, q0[k]) for k in range(3, 12)]
        >>> s = robot.simulate_sensitivities(q0, np.zeros(12), t_end=0.1, dt=1e-3, constraints=locks, wrt=("x0",))
        >>> s.dx["x0"].shape, round(float(s.dx["x0"][1, 1]), 12)
        ((24, 24), 1.0)
        >>> s = robot.simulate_sensitivities(q0, np.zeros(12), t_end=1.0, dt=1e-3, constraints=locks,
        ...                                  events=("touchdown",), wrt=("x0",))
        >>> s.event, bool(np.isclose(s.dt_event["x0"][1], -1.0 / s.qd[1]))
        ('touchdown', True)
        """
        return self._simulate_with_sensitivities(
            q0, qd0, t_end=t_end, dt=dt, t0=t0, constraints=constraints, torques=torques, events=events,
            event_toes=event_toes, stabilization=stabilization, project=project, constraint_tol=constraint_tol,
            energy_tol=energy_tol, wrt=wrt, impact=impact)[1]

    def _simulate_with_sensitivities(self, q0, qd0, *, t_end, dt, t0, constraints, torques, events, event_toes,
                                     stabilization, project, constraint_tol, energy_tol, wrt, impact):
        """The run of :meth:`simulate` (recorded at every step) and its :class:`RunSensitivities`, from one
        core call: ``(trajectory, record)``, or the two lists for a stack of start states."""
        events, stab, _ = _common_simulation_options(events, 1, stabilization)
        names = _names("wrt", wrt)
        for name in names:
            if name not in ALL_DIRECTIONS:
                raise ValueError(f"wrt: unknown direction {name!r}; expected any of {', '.join(ALL_DIRECTIONS)}")
        drive = None
        if isinstance(torques, tuple) and torques and isinstance(torques[0], str):
            if torques[0] not in ("stages", "toe_force"):
                raise ValueError(f"torques: unknown drive {torques[0]!r}; a drive is ('stages', values (K, 8)) or a "
                                 f"toe-force law (flexspine.stance.stance_drive)")
            drive, times, values = torques, None, None
        else:
            times, values = _torque_table(torques)
        q0, qd0 = as_array("q0", q0), as_array("qd0", qd0)
        cons = as_constraint_list(constraints)
        out = _core.simulate_sensitivities(
            self._model, q0, qd0, specs(cons), times, values,
            as_finite("t0", t0), as_finite("t_end", t_end), as_finite("dt", dt, positive=True), stab,
            "touchdown" in events, "liftoff" in events, _event_toes(event_toes), as_bool("project", project),
            as_tolerance("constraint_tol", constraint_tol), as_tolerance("energy_tol", energy_tol),
            list(dict.fromkeys(names)), as_bool("impact", impact), drive, True,
        )
        toes = _event_toes(event_toes)

        def one(pair: Any) -> Tuple[Trajectory, RunSensitivities]:
            d, run = pair
            tr = Trajectory._from_core(run, cons)
            if len(run.get("stage_u", ())):  # a toe-force law's torques of every evaluation (as the take-off plan keeps them)
                object.__setattr__(tr, "stage_u", run["stage_u"])
            if "touchdown" in events:       # a free toe that never rose above the ground is not armed
                tr = tr._checked_for_touchdown(self, toes)
            return tr, RunSensitivities._from_core(d, tr.infeasible_reason, tr.ground_pulls)

        if isinstance(out, list):
            pairs = [one(p) for p in out]
            return [p[0] for p in pairs], [p[1] for p in pairs]
        return one(out)

    def impact_derivatives(self, q, qd, constraints: Sequence[Constraint], t: float = 0.0,
                           tolerance: float = CONSTRAINT_TOL) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact derivatives of the plastic impact of :meth:`impact`.

        ``qd+ = qd - M^-1 A^T (A M^-1 A^T)^-1 (A qd - b')`` is the KKT system
        ``[M -A^T; A 0] [z; y] = [0; A qd - b']``, ``qd+ = qd - z``, impulses ``-y``;
        differentiated as that system, with ``d(M z)`` and ``d(A z)`` from tangent
        Newton-Euler passes (docs/derivatives.md, "Run sensitivities").

        Parameters
        ----------
        q, qd : array_like, shape (12,) or (N, 12)
            The state(s) before the impact; ``q`` must satisfy the position rows to
            ``tolerance``.
        constraints : sequence of Constraint
            The rows the impact lands on, as for :meth:`impact`.
        t : float, default 0
            Time [s] (the rates of a joint trajectory).
        tolerance : float, default 1e-6
            Largest position error accepted in ``q``; ``math.inf`` turns the check off.

        Returns
        -------
        dqd_dq, dqd_dqd : ndarray, shape (12, 12) or (N, 12, 12)
            ``d qd+ / dq`` and ``d qd+ / dqd``.
        dimpulses_dq, dimpulses_dqd : ndarray, shape (m, 12) or (N, m, 12)
            The derivatives of the impulses (the second output of the core's impact, one
            per row of ``constraints``).

        Raises
        ------
        flexspine.ConstraintError
            As :meth:`impact`.
        ValueError
            For a malformed argument, or derivatives that are not finite.

        Examples
        --------
        The rates after the impact satisfy the rows whatever the rates before: ``A dqd+/dqd = 0``.

        >>> from flexspine import ToeContact
        >>> robot = Robot.bqr3()
        >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> held = [ToeContact("BL", robot.toe_positions(q)[2])]
        >>> dv_dq, dv_dqd, di_dq, di_dqd = robot.impact_derivatives(q, np.ones(12), held)
        >>> bool(np.abs(robot.toe_jacobians(q)[2] @ dv_dqd).max() < 1e-12), di_dqd.shape
        (True, (2, 12))
        """
        return _core.impact_derivatives(self._model, as_array("q", q), as_array("qd", qd), specs(constraints),
                                        as_finite("t", t), as_tolerance("tolerance", tolerance))


def _names(name: str, value, indices: bool = False) -> tuple:
    """A string or a sequence of them (or of indices) as a tuple; InputTypeError otherwise."""
    if isinstance(value, str) or (indices and isinstance(value, (int, np.integer)) and not isinstance(value, bool)):
        return (value,)
    if value is None or isinstance(value, (dict, bytes)) or not hasattr(value, "__iter__"):
        raise InputTypeError(f"{name} must be a name or a sequence of names, got {value!r} ({type(value).__name__})")
    return tuple(value)


def _event_toes(event_toes) -> list:
    """Toe indices of ``event_toes`` (names or indices)."""
    return [toe_index(t) for t in _names("event_toes", event_toes, indices=True)]


def _common_simulation_options(events, record_every, stabilization):
    """Validate the options every simulation call shares."""
    events = _names("events", events)
    for ev in events:
        if ev not in ("touchdown", "liftoff"):
            raise ValueError(f"events: unknown event {ev!r}; expected 'touchdown' and/or 'liftoff'")
    if isinstance(record_every, (int, np.integer)) and not isinstance(record_every, bool) and record_every < 1:
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    record_every = as_count("record_every", record_every)
    stab = None if stabilization is None else as_finite("stabilization", stabilization, nonnegative=True)
    return events, stab, record_every


def _torque_table(torques):
    """``None`` or a validated ``(times (K,), values (K, 8))`` pair."""
    if torques is None:
        return None, None
    try:
        times, values = torques
    except (TypeError, ValueError):
        raise ValueError("torques must be None or a pair (times (K,), values (K, 8))") from None
    times, values = as_array("torques times", times), as_array("torques values", values)
    if times.ndim != 1 or values.shape != (times.shape[0], 8):
        raise ValueError(f"torques: times must be (K,) and values (K, 8); got {times.shape} and {values.shape}")
    return times, values


def _rebuild(params: Dict[str, float], name: str, description: str, limits: Optional[Limits]) -> Robot:
    """:meth:`Robot.__reduce__`'s inverse."""
    return Robot(**cast(Dict[str, Any], params), name=name, description=description, limits=limits)
