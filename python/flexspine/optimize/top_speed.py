"""The highest speed the limits allow: a continuation in the average speed (docs/top-speed.md,
docs/model.md section 10).

:func:`top_speed` walks one design's periodic stride up in speed. At each speed it asks for a
stride inside every limit of the robot file (``find_periodic_stride(..., within_limits=True)``:
the motors' torque-speed envelopes, the joint ranges, the stances' mu, the touch-down cones),
warm-started from the last one it found (natural continuation: the minimum-norm search goes from
it to the nearest orbit at the new speed, every stride parameter free). A speed reached is kept and the next one
is ``step`` higher; a speed that fails halves the step (and a failed speed is tried again from a
nearer start when the shorter steps reach it) until the step falls below ``min_step``. The answer
is a bracket ``[speed, failed_speed]``: the highest speed at which a stride inside every limit was
found, and the speed whose failure ended the continuation (less than ``2 min_step`` above it, tried
from the stride at ``speed``), with the reason: the limit that binds there
(:class:`flexspine.stride.InfeasibleStride`'s ``limit``, in
:func:`flexspine.stride.motors.binding_limit`'s words), or that the solver found no periodic
stride at all (which is the continuation's reach, not a limit of the robot).

``nlp=True`` then poses the speed problem (:func:`flexspine.optimize.optimize_stride` with
``objective="speed"``) from the last stride inside every limit: its optimum is taken only if it
is ``ok`` (KKT residual and constraint violation within :data:`~flexspine.optimize.result.KKT_TOLERANCE`
and :data:`~flexspine.optimize.result.VIOLATION_TOLERANCE`, re-simulated at half the step within
1e-3, no limit flag in either record) and faster than the bracket's lower end. What the number
is, is said by :attr:`TopSpeed.source`: ``"continuation"``, a lower bound of the design's highest
speed (a stride inside every limit exists there; faster ones may exist on other branches or with
other parameters), or ``"optimisation"``, a local maximum of the speed NLP (first-order optimal,
not proved global).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

from .._repr import short_repr
from .._validate import as_bool, as_count, as_finite
from ..numerics.periodic import InfeasibleStep, PeriodicOrbitError
from ..stride.family import ACTUATED_AMPLITUDE, actuated_stride, k_s_law
from ..stride.periodic import SPEED_RANGE, InfeasibleStride, PeriodicStride, find_periodic_stride
from .result import OptimizationResult
from .stride import optimize_stride

__all__ = ["top_speed", "TopSpeed", "SpeedTrial", "TOP_SPEED_DESIGNS", "TRIAL_STATUSES", "DEFAULT_STEP",
           "DEFAULT_MIN_STEP", "WARM_MAX_ITER", "FIXED_OPTIONS"]

#: The designs :func:`top_speed` continues: the rigid trunk, the passive spine (eq. 21's k_s at each
#: speed, or one given k_s), the actuated spine (the harmonic law of :func:`flexspine.stride.family.actuated_stride`).
TOP_SPEED_DESIGNS = ("rigid", "passive", "actuated")
#: The outcome of one speed tried: ``"ok"`` (a stride inside every limit), ``"limit"`` (periodic strides
#: found, none inside every limit: :attr:`SpeedTrial.limit` binds), ``"no orbit"`` (the solver found no
#: periodic stride from the warm start).
TRIAL_STATUSES = ("ok", "limit", "no orbit")
#: The first speed step [m/s].
DEFAULT_STEP = 0.25
#: The smallest speed step tried [m/s]: the bracket ends narrower than twice this.
DEFAULT_MIN_STEP = 1.0 / 32.0
#: Iterations of a warm solve (the stride family's: a continuation step converges in a few, a failing
#: one is cut short).
WARM_MAX_ITER = 12
#: ``find_periodic_stride`` options :func:`top_speed` sets itself (not allowed in ``options``).
FIXED_OPTIONS = ("spine", "guess", "within_limits", "initial_jacobian")

_SOLVE_ERRORS = (PeriodicOrbitError, InfeasibleStep, ValueError)


@dataclasses.dataclass(frozen=True)
class SpeedTrial:
    """One speed of the continuation.

    Attributes
    ----------
    speed : float
        The average speed tried [m/s].
    status : str
        One of :data:`TRIAL_STATUSES`.
    limit : str
        With ``status == "limit"``: the binding limit in words (``InfeasibleStride.limit``); else "".
    reason : str
        Why it failed (the solver's or the active-set rule's words); "" when ok.
    start : float
        The speed of the stride it was warm-started from [m/s] (nan: the given or designed start).
    cost_of_transport : float
        The stride's (positive work, docs/model.md 9) when ok, else nan.
    k_s : float
        The passive spine's k_s at this speed [N m/rad] (nan for the other designs).
    seconds : float
        Wall time of the solve [s].
    """

    speed: float
    status: str
    limit: str
    reason: str
    start: float
    cost_of_transport: float
    k_s: float
    seconds: float

    @property
    def ok(self) -> bool:
        """A stride inside every limit was found at this speed."""
        return self.status == "ok"


@dataclasses.dataclass(frozen=True)
class TopSpeed:
    """The highest speed of one design's periodic stride the limits allow (docs/top-speed.md).

    Attributes
    ----------
    design : str
        ``"rigid"``, ``"passive"`` or ``"actuated"``.
    k_s : str
        The passive spine's stiffness: ``"eq. 21"`` (eq. 21's law at each speed) or the value
        [N m/rad] as text; "" for the other designs.
    value : float
        The reported highest speed [m/s]: the NLP's optimum when :attr:`source` is
        ``"optimisation"``, else :attr:`speed`; nan when the start speed has no stride inside every limit.
    source : str
        ``"continuation"`` (a lower bound: a stride inside every limit at :attr:`value`),
        ``"optimisation"`` (a local maximum of the speed NLP, KKT-converged and ``ok``) or ``""`` (none).
    speed : float
        The bracket's lower end: the highest speed the continuation reached with a stride inside
        every limit [m/s] (nan: none, not even at the start).
    failed_speed : float
        The bracket's upper end: the failed speed that ended the continuation, tried from the stride
        at :attr:`speed` [m/s] (nan: none failed, the continuation stopped at ``max_speed``). Speeds
        that failed earlier from farther starts are in :attr:`trials`.
    failure : str
        The status of the failed speed (:data:`TRIAL_STATUSES`: ``"limit"`` or ``"no orbit"``);
        ``"max_speed"`` when none failed; ``"start"`` when the start speed itself failed.
    limit : str
        The limit that binds at :attr:`failed_speed` (``InfeasibleStride.limit``); "" when the
        failure is not a limit (``"no orbit"``, ``"max_speed"``).
    reason : str
        The failed speed's reason in full.
    stride : PeriodicStride or None
        The last stride inside every limit (at :attr:`speed`).
    failed_stride : PeriodicStride or None
        At :attr:`failed_speed` with ``failure == "limit"``: the periodic stride beyond the limit
        (``InfeasibleStride.stride``, its flags and numbers), else None.
    trials : tuple of SpeedTrial
        Every speed tried, in order.
    optimum : OptimizationResult or None
        With ``nlp=True``: the speed NLP from :attr:`stride` (accepted or not; its ``status`` and
        ``infeasible_reason`` say why not).
    start_speed, step, min_step, max_speed : float
        The continuation's settings [m/s].
    seconds : float
        Wall time of the continuation and the NLP [s].
    nlp_note : str
        With ``nlp=True``: why the NLP did not start ("" when it ran; its record says how it ended).
    """

    design: str
    k_s: str
    value: float
    source: str
    speed: float
    failed_speed: float
    failure: str
    limit: str
    reason: str
    stride: Any
    failed_stride: Any
    trials: Tuple[SpeedTrial, ...]
    optimum: Optional[OptimizationResult]
    start_speed: float
    step: float
    min_step: float
    max_speed: float
    seconds: float
    nlp_note: str = ""

    @property
    def ok(self) -> bool:
        """The start speed has a stride inside every limit: :attr:`value` is a result (of the kind
        :attr:`source` says)."""
        return bool(math.isfinite(self.value) and self.stride is not None and not self.stride.flags)

    @property
    def bracket(self) -> Tuple[float, float]:
        """``(speed, failed_speed)`` [m/s]: the continuation's highest feasible speed and the failed one
        that ended it."""
        return (self.speed, self.failed_speed)

    def summary(self) -> Dict[str, Any]:
        """The record as plain values (JSON-ready): a study's row or a command's output.

        Returns
        -------
        dict
            ``design``, ``k_s``, ``ok``, ``value``, ``source``, ``speed``, ``failed_speed``,
            ``failure``, ``limit``, ``reason``, the stride's ``cost_of_transport`` and ``phi_s0_deg``,
            the NLP's ``nlp_status`` (IPOPT's, or ``nlp_note``) / ``nlp_ok``, the settings, ``seconds``,
            and ``trials``: one dict per speed tried (the :class:`SpeedTrial` fields).

        Examples
        --------
        >>> empty = TopSpeed("rigid", "", math.nan, "", math.nan, math.nan, "start", "", "no orbit", None, None,
        ...                  (), None, 3.5, 0.25, 0.03125, 10.0, 0.0)
        >>> row = empty.summary()
        >>> row["ok"], row["failure"], row["trials"]
        (False, 'start', [])
        """
        s = self.stride
        opt = self.optimum
        return {"design": self.design, "k_s": self.k_s, "ok": self.ok, "value": self.value, "source": self.source,
                "speed": self.speed, "failed_speed": self.failed_speed, "failure": self.failure, "limit": self.limit,
                "reason": self.reason,
                "cost_of_transport": float(s.cost_of_transport) if s is not None else math.nan,
                "phi_s0_deg": math.degrees(float(s.phi_s0)) if s is not None else math.nan,
                "nlp_status": opt.status if opt is not None else self.nlp_note, "nlp_ok": bool(opt is not None and opt.ok),
                "start_speed": self.start_speed, "step": self.step, "min_step": self.min_step,
                "max_speed": self.max_speed, "seconds": self.seconds,
                "trials": [dataclasses.asdict(t) for t in self.trials]}

    def __repr__(self) -> str:
        return short_repr(self, ok=self.ok)


def _k_s(design: str, k_s: Any) -> Optional[float]:
    if k_s is None:
        return None
    if design != "passive":
        raise ValueError(f"k_s is the passive spine's stiffness: with design={design!r} leave it None, got {k_s!r}")
    return as_finite("k_s", k_s, positive=True)


#: The stride map's options a start orbit carries (``map_options``) that its continuation keeps.
_MAP_KEYS = ("dt", "swing", "retraction", "half_wave", "lift", "clearance", "motor_margin", "contact")


def _start(orbit: Any, opts: Dict[str, Any]) -> Any:
    """The first solve's guess from ``orbit``; a start that carries its stride map's options
    (a PeriodicStride, an optimum's StrideOrbit) fills those not in ``opts`` (in place)."""
    if orbit is None or isinstance(orbit, tuple):
        return orbit
    if not all(hasattr(orbit, a) for a in ("state", "params", "map_options")):
        raise ValueError(f"orbit must be None, a PeriodicStride, a StrideOrbit or a (SectionState, StrideParams) "
                         f"pair, got {type(orbit).__name__}")
    for key, value in dict(orbit.map_options).items():
        if key in _MAP_KEYS:
            opts.setdefault(key, value)
    return orbit if isinstance(orbit, PeriodicStride) else (orbit.state, orbit.params)


def _options(options: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a mapping of find_periodic_stride's keyword options, got "
                         f"{type(options).__name__}")
    clash = sorted(k for k in options if k in FIXED_OPTIONS)
    if clash:
        raise ValueError(f"options: {clash} are set by top_speed itself ({FIXED_OPTIONS}); pass the start as orbit=")
    return dict(options)


class _Continuation:
    """One design's stride at a speed, warm-started from the last (the rigid orbit beside an actuated one)."""

    def __init__(self, robot: Any, design: str, k_s: Optional[float], amplitude: float, options: Dict[str, Any],
                 warm_max_iter: int = 0):
        self.robot, self.design, self.k_fixed, self.amplitude = robot, design, k_s, amplitude
        self.options, self.warm_max_iter = options, warm_max_iter
        self.rigid: Any = None          # the actuated design's rigid orbit at the last speed reached

    def k_s(self, v: float) -> float:
        if self.design != "passive":
            return math.nan
        return self.k_fixed if self.k_fixed is not None else k_s_law(self.robot, v)

    def _opts(self, warm: bool) -> Dict[str, Any]:
        opts = dict(self.options)
        if warm:
            opts["max_iter"] = self.warm_max_iter
        return opts

    def solve(self, v: float, guess: Any, warm: bool) -> Tuple[Any, Any]:
        """(the stride inside every limit at v, the rigid orbit beside it or None); raises the solver's errors."""
        opts = self._opts(warm)
        if self.design == "rigid":
            return find_periodic_stride(self.robot, v, spine="rigid", guess=guess, within_limits=True, **opts), None
        if self.design == "passive":
            springy = self.robot.replace(k_s=self.k_s(v))
            return find_periodic_stride(springy, v, spine="passive", guess=guess, within_limits=True, **opts), None
        # actuated: the rigid orbit at v (continued from the last one), then the law of period T_rigid from it
        rigid_guess = self.rigid if warm else guess
        rigid = find_periodic_stride(self.robot, v, spine="rigid", guess=rigid_guess, **opts)
        return actuated_stride(self.robot, v, amplitude=self.amplitude, rigid=rigid, within_limits=True, **opts), rigid


def top_speed(robot: Any, *, design: str = "rigid", start_speed: float = 3.5, step: float = DEFAULT_STEP,
              min_step: float = DEFAULT_MIN_STEP, max_speed: float = SPEED_RANGE[1], k_s: Optional[float] = None,
              orbit: Any = None, options: Optional[Mapping[str, Any]] = None, amplitude: float = ACTUATED_AMPLITUDE,
              warm_max_iter: int = WARM_MAX_ITER, nlp: bool = False, nlp_max_iter: int = 150,
              progress: Optional[Callable[..., None]] = None) -> TopSpeed:
    """The highest average speed of ``design``'s periodic stride inside every limit (module docstring).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot, with limits (``robot.limits``).
    design : {"rigid", "passive", "actuated"}
        The trunk. The passive spine takes ``k_s`` (default: eq. 21's law at each speed,
        :func:`flexspine.stride.family.k_s_law`); the actuated spine the harmonic law
        ``A cos(2 pi t / T - pi / 2)`` of amplitude ``amplitude`` with T the rigid orbit's stride
        time at the same speed (:func:`flexspine.stride.family.actuated_stride`; the rigid orbit is
        continued beside it).
    start_speed : float
        The first speed [m/s], in ``SPEED_RANGE``.
    step : float
        The first speed step [m/s], > 0.
    min_step : float
        The smallest step tried [m/s], in (0, step].
    max_speed : float
        The continuation stops there [m/s], in [start_speed, SPEED_RANGE[1]].
    k_s : float, optional
        The passive spine's fixed k_s [N m/rad], > 0 (the RK4 step ``dt`` of ``options`` must resolve
        its spring: the core refuses ``dt omega > 0.25``); only with ``design="passive"``.
    orbit : PeriodicStride, StrideOrbit or (SectionState, StrideParams), optional
        The start speed's guess (default the designed guess; an actuated design's: a rigid one). A
        PeriodicStride or an optimum's :class:`~flexspine.optimize.stride.StrideOrbit`
        (``optimize_stride``'s ``detail["optimum_orbit"]``) also gives the stride map's options
        (swing law, ``dt``, ...) that ``options`` does not.
    options : mapping, optional
        Keyword options of :func:`flexspine.stride.find_periodic_stride` for every solve (the swing
        law: ``lift``, ``clearance``, ``motor_margin``; ``dt``, ``tol``, ``max_iter``, ``cone_halvings``,
        ``n_returns``, ...); not :data:`FIXED_OPTIONS`. Its ``max_iter`` is the first solve's.
    amplitude : float
        The actuated spine's law's amplitude A [rad].
    warm_max_iter : int
        Iterations of each warm solve (``find_periodic_stride``'s ``max_iter`` for the steps), 1 to 10000.
    nlp : bool
        Also the speed NLP (``optimize_stride(..., objective="speed")``) from the last stride
        inside every limit; taken only when ``ok`` and faster than that stride.
    nlp_max_iter : int
        IPOPT iterations of that NLP (one start).
    progress : callable, optional
        ``progress(done, total, label)``: ``done`` the step's halvings so far, ``total`` those that
        end the continuation (``floor(log2(step / min_step)) + 1``); the label has the speeds.

    Returns
    -------
    TopSpeed

    Raises
    ------
    ValueError
        Bad input (named, with its valid range), a robot without limits, or an option
        ``find_periodic_stride`` refuses.
    TypeError
        ``robot`` not a :class:`flexspine.Robot`, an unknown option.

    Examples
    --------
    >>> import flexspine
    >>> top = top_speed(flexspine.Robot.bqr3(), start_speed=3.5, step=0.25, min_step=0.25,
    ...                 max_speed=4.0)                                                # doctest: +SKIP
    >>> top.bracket, top.failure                                                      # doctest: +SKIP
    ((3.75, 4.0), 'no orbit')
    """
    from ..robot import Robot

    t0 = time.perf_counter()
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    if robot.limits is None:
        raise ValueError("top_speed measures strides against robot.limits, but the robot has none "
                         "(give it limits, e.g. flexspine.Limits.uniform(..., mu=0.8))")
    if not isinstance(design, str) or design not in TOP_SPEED_DESIGNS:
        raise ValueError(f"design must be one of {TOP_SPEED_DESIGNS}, got {design!r}")
    v0 = as_finite("start_speed", start_speed)
    if not SPEED_RANGE[0] <= v0 <= SPEED_RANGE[1]:
        raise ValueError(f"start_speed must lie in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, got {v0}")
    h0 = as_finite("step", step, positive=True)
    h_min = as_finite("min_step", min_step, positive=True)
    if h_min > h0:
        raise ValueError(f"min_step must lie in (0, step] = (0, {h0:g}] m/s, got {h_min:g}")
    v_max = as_finite("max_speed", max_speed)
    if not v0 <= v_max <= SPEED_RANGE[1]:
        raise ValueError(f"max_speed must lie in [start_speed, {SPEED_RANGE[1]}] = [{v0:g}, {SPEED_RANGE[1]:g}] m/s, "
                         f"got {v_max:g}")
    k_fixed = _k_s(design, k_s)
    amp = as_finite("amplitude", amplitude)
    if not 0.0 < amp < 1.0:
        raise ValueError(f"amplitude must lie in (0, 1) rad, got {amp:g}")
    warm_iter = as_count("warm_max_iter", warm_max_iter, lo=1, hi=10000)
    use_nlp = as_bool("nlp", nlp)
    nlp_iter = as_count("nlp_max_iter", nlp_max_iter, lo=1, hi=100000)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be None or a callable progress(done, total, label), got {progress!r}")
    opts = _options(options)
    orbit = _start(orbit, opts)
    run = _Continuation(robot, design, k_fixed, amp, opts, warm_iter)
    # the continuation ends when the step falls below min_step: its halvings are the progress
    total = int(math.floor(math.log2(h0 / h_min) + 1e-9)) + 1
    halvings = 0

    def report(label: str) -> None:
        if progress is not None:
            progress(min(halvings, total), total, label)

    trials: List[SpeedTrial] = []

    def attempt(v: float, guess: Any, warm: bool, start: float) -> Tuple[Optional[Any], Optional[Any], Any]:
        """(stride or None, rigid or None, the InfeasibleStride or error) at v; appends the trial."""
        ts = time.perf_counter()
        try:
            stride, rigid = run.solve(v, guess, warm)
        except InfeasibleStride as exc:
            trials.append(SpeedTrial(v, "limit", exc.limit, exc.reason, start, math.nan, run.k_s(v),
                                     time.perf_counter() - ts))
            return None, None, exc
        except _SOLVE_ERRORS as exc:
            if not warm and not isinstance(exc, PeriodicOrbitError) and not isinstance(exc, InfeasibleStep):
                raise           # the first solve validates the options: a ValueError there is bad input
            trials.append(SpeedTrial(v, "no orbit", "", getattr(exc, "reason", str(exc)), start, math.nan,
                                     run.k_s(v), time.perf_counter() - ts))
            return None, None, exc
        trials.append(SpeedTrial(v, "ok", "", "", start, float(stride.cost_of_transport), run.k_s(v),
                                 time.perf_counter() - ts))
        return stride, rigid, None

    report(f"{design}: {v0:g} m/s")
    best, rigid, err = attempt(v0, orbit, False, math.nan)
    hi, failed_err = math.inf, err
    if best is None:
        return _result(design, k_fixed, math.nan, math.inf, "start", err, None, trials, None, v0, h0, h_min, v_max,
                       time.perf_counter() - t0, progress, total)
    lo, h = v0, h0
    run.rigid = rigid
    while h >= h_min and lo < v_max:
        v = min(round(lo + h, 12), v_max)      # 3.7 + 0.1 is tried as 3.8
        report(f"{design}: {lo:g} m/s reached" + (f", {hi:g} failed" if math.isfinite(hi) else "") + f", trying {v:g}")
        stride, rigid, err = attempt(v, best, True, lo)
        if stride is not None:
            best, lo = stride, v
            if rigid is not None:
                run.rigid = rigid
        else:
            hi, failed_err = v, err
            h *= 0.5
            halvings += 1
    if lo >= v_max:         # reached: earlier failures below it are in the trials
        hi, failed_err = math.inf, None
    optimum, note = None, ""
    if use_nlp:
        try:
            optimum = _speed_nlp(robot, design, best, lo, k_fixed, run, nlp_iter, progress, total)
        except (PeriodicOrbitError, ValueError) as exc:     # no orbit at the start's parameters, a design not posed
            note = f"the speed NLP did not start: {type(exc).__name__}: {exc}"
    out = _result(design, k_fixed, lo, hi, "", failed_err if math.isfinite(hi) else None, best, trials, optimum,
                  v0, h0, h_min, v_max, time.perf_counter() - t0, progress, total)
    return dataclasses.replace(out, nlp_note=note) if note else out


def _speed_nlp(robot: Any, design: str, best: Any, v: float, k_fixed: Optional[float], run: _Continuation,
               max_iter: int, progress: Optional[Callable[..., None]], total: int) -> OptimizationResult:
    """``optimize_stride(objective="speed")`` from the last stride inside every limit (the passive spine's
    k_s held at that stride's: eq. 21's at its speed unless given)."""
    if progress is not None:
        progress(total, total, f"{design}: the speed NLP from {v:g} m/s")
    kw: Dict[str, Any] = dict(design=design, objective="speed", orbit=best, starts=1, max_iter=max_iter)
    if design == "passive":
        kw["k_s"] = k_fixed if k_fixed is not None else run.k_s(v)
        robot = robot.replace(k_s=kw["k_s"])
    return optimize_stride(robot, v, **kw)


def _accepted(optimum: Optional[OptimizationResult], v: float) -> bool:
    """The speed NLP's optimum counts: ``ok``, no flag in its record, faster than the continuation's."""
    if optimum is None or not optimum.ok:
        return False
    detail = optimum.detail if isinstance(optimum.detail, dict) else {}
    rec = detail.get("record")
    return bool(rec is not None and not rec.flags and optimum.value > v)


def _result(design: str, k_fixed: Optional[float], lo: float, hi: float, failure: str, err: Any, best: Any,
            trials: List[SpeedTrial], optimum: Optional[OptimizationResult], v0: float, h0: float, h_min: float,
            v_max: float, seconds: float, progress: Optional[Callable[..., None]], total: int) -> TopSpeed:
    last = trials[-1] if trials else None
    failed = next((t for t in reversed(trials) if t.speed == hi and not t.ok), None) if math.isfinite(hi) else None
    if failure == "start":
        failed = last
        hi = v0
    if failed is None:
        failure, limit, reason = "max_speed", "", f"reached max_speed = {v_max:g} m/s with a stride inside every limit"
    else:
        failure = failure or failed.status
        limit, reason = failed.limit, failed.reason
    failed_stride = getattr(err, "stride", None) if isinstance(err, InfeasibleStride) else None
    if _accepted(optimum, lo):
        assert optimum is not None
        value, source = float(optimum.value), "optimisation"
    elif best is not None:
        value, source = lo, "continuation"
    else:
        value, source = math.nan, ""
    ks = "" if design != "passive" else ("eq. 21" if k_fixed is None else f"{k_fixed:g}")
    if progress is not None:
        progress(total, total, f"{design}: highest {value:.4g} m/s ({source or 'none'})")
    return TopSpeed(design=design, k_s=ks, value=value, source=source, speed=lo if best is not None else math.nan,
                    failed_speed=hi if math.isfinite(hi) else math.nan, failure=failure, limit=limit, reason=reason,
                    stride=best, failed_stride=failed_stride, trials=tuple(trials), optimum=optimum, start_speed=v0,
                    step=h0, min_step=h_min, max_speed=v_max, seconds=seconds)
