"""The exact Jacobian of the stride map (docs/stride.md, "Exact Jacobian").

``dP/dz`` is chained from the core's run sensitivities and impact derivatives; it is
checked against central differences of whole stride maps (which it did not compute), at
the 3.5 m/s rigid orbit of find_periodic_stride (the default "retract" swing law, half-wave
force shapes) and on the "hermite" swing law of a hand-made stride, with a rigid and with a
passive spine (its spring's angle and rate free at the section). Per block (section angles and rates, rows and columns):
``||exact - central|| / ||central|| <= 1e-6``, the differences Richardson-extrapolated from
relative steps 1e-6 and 5e-7 (plain central differences at 1e-6 are off by 3.6e-5 on the
passive spine, shrinking as h^2: their truncation error, not the Jacobian's).

The columns of ``dP/dp`` are checked the same way (Richardson-extrapolated central differences
of whole maps), the stance durations' and the frequency's among them for both force shapes,
half-wave and not, at the rigid orbit and at a passive one (eq. 21's spring).
"""

import math

import numpy as np
import pytest

import flexspine as fs
from flexspine import JointTrajectory
from flexspine.gait import gait_laws
from flexspine.paper.spine import spine_stiffness
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride
from flexspine.stride.jacobian import (_force_tangent, _stride_jacobian, exact_parameters, stride_jacobian,
                                       stride_state_jacobian)
from flexspine.takeoff.forces import planned_force

ROBOT = fs.Robot.bqr3()
# the hand-made stride of stride_map's example (Table 5 case 2's take-off), "hermite" swing law
HAND_Z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
HAND_P = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
                      -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)


@pytest.fixture(scope="module")
def orbit(bqr3_orbit_3_5):
    return bqr3_orbit_3_5          # find_periodic_stride(ROBOT, 3.5), solved once (conftest.py)


def _central(m, z, p, step=1e-6):
    """Central differences at steps h and h / 2, Richardson-extrapolated (the h^2 term of the
    truncation error removed: a touch-down's event time curves the map strongly)."""
    C = np.zeros((2, len(z), len(z)))
    for k, s in enumerate((step, 0.5 * step)):
        for j in range(len(z)):
            h = s * max(1.0, abs(z[j]))
            a, b = z.copy(), z.copy()
            a[j] += h
            b[j] -= h
            C[k, :, j] = (m(a, p) - m(b, p)) / (2.0 * h)
    return (4.0 * C[1] - C[0]) / 3.0


def _blocks(m, A, C):
    ang = [k for k, f in enumerate(m.fields) if not f.startswith("d")]
    rat = [k for k, f in enumerate(m.fields) if f.startswith("d")]
    out = {}
    for rn, r in (("angles", ang), ("rates", rat)):
        for cn, c in (("angles", ang), ("rates", rat)):
            ref = C[np.ix_(r, c)]
            out[(rn, cn)] = float(np.linalg.norm(A[np.ix_(r, c)] - ref) / max(np.linalg.norm(ref), 1e-12))
    return out


def _check(m, z, p):
    m.book = False
    P, A = stride_state_jacobian(m, z, p)
    assert np.array_equal(P, m(z, p))                   # the replay's value is the map's
    C = _central(m, z, p)
    err = _blocks(m, A, C)
    assert max(err.values()) <= 1e-6, err
    return A, C


def test_exact_state_jacobian_matches_central_differences_at_the_rigid_orbit(orbit):
    m = StrideMap(ROBOT, spine="rigid", swing=orbit.swing, retraction=orbit.retraction, half_wave=orbit.half_wave,
                  lift=orbit.lift)
    A, _ = _check(m, m.vector(orbit.state), orbit.params.to_vector())
    # the multipliers the solve reports (central differences) are those of the exact Jacobian
    lam = np.sort_complex(np.linalg.eigvals(A))
    assert np.allclose(lam, np.sort_complex(orbit.multipliers), rtol=0, atol=1e-5)


def test_exact_state_jacobian_on_a_passive_spine():
    # a stiff spring (k_s = 1000 N m/rad) keeps the hand-made stride below feasible on a free spine
    m = StrideMap(fs.Robot.bqr3(k_s=1000.0), spine="passive")
    assert len(m.fields) == 12           # phi_S and its rate are free: the spring's columns
    _check(m, m.vector(HAND_Z), HAND_P.to_vector())


def test_exact_state_jacobian_on_an_actuated_spine():
    # a harmonic spine law in stride time (its phase moves with each phase's start)
    law = JointTrajectory.harmonic("phi_S", amplitude=0.05, omega=2 * math.pi / 0.7, phase=-math.pi / 2)
    m = StrideMap(ROBOT, spine=law)
    assert len(m.fields) == 10
    _check(m, m.vector(HAND_Z), HAND_P.to_vector())


def test_exact_state_jacobian_on_the_hermite_swing_law():
    m = StrideMap(ROBOT, spine="rigid")
    _check(m, m.vector(HAND_Z), HAND_P.to_vector())


def _central_p(m, z, p, names, step):
    C = np.zeros((2, len(z), len(names)))
    for k, s in enumerate((step, 0.5 * step)):
        for c, nm in enumerate(names):
            j = StrideParams.FIELDS.index(nm)
            h = s * max(1.0, abs(p[j]))
            a, b = p.copy(), p.copy()
            a[j] += h
            b[j] -= h
            C[k, :, c] = (m(z, a) - m(z, b)) / (2.0 * h)
    return (4.0 * C[1] - C[0]) / 3.0


@pytest.mark.parametrize("case", ["orbit", "hermite"])
def test_exact_parameter_columns_match_central_differences(orbit, case):
    """The parameter columns chained exactly (impulses, touch-down angles, swing times, folds),
    against central differences at relative steps 1e-4 and 5e-5, Richardson-extrapolated
    (measured: 4e-11 to 1.5e-10, and 1.8e-7 for the swing times at the hermite stride). Not
    smaller steps: a swing time moves the knots that split the runs, and a run's step count
    (its length over dt, rounded up) makes the map jump by ~1e-11 there, which smaller steps
    amplify (plain central differences of the hermite stride's swing time: 1.3e-6 at 1e-5,
    1.3e-5 at 1e-6, 1.3e-4 at 1e-7)."""
    if case == "orbit":
        m = StrideMap(ROBOT, spine="rigid", swing=orbit.swing, half_wave=orbit.half_wave)
        z, p = m.vector(orbit.state), orbit.params.to_vector()
    else:
        m = StrideMap(ROBOT, spine="rigid")
        z, p = m.vector(HAND_Z), HAND_P.to_vector()
    m.book = False
    names = exact_parameters(m)
    assert names == StrideParams.FIELDS
    _, B = stride_jacobian(m, z, p, parameters=names)
    cols = [StrideParams.FIELDS.index(nm) for nm in names]
    C = _central_p(m, z, p, names, 1e-4)
    ang = [k for k, f in enumerate(m.fields) if not f.startswith("d")]
    rat = [k for k, f in enumerate(m.fields) if f.startswith("d")]
    groups = [("impulse",), ("_td",), ("swing_time", "swing_fold"), ("duration",)]
    if m.half_wave:     # the half-wave stances do not read the frequency: its column is zero
        j = StrideParams.FIELDS.index("frequency")
        assert not np.any(B[:, j]) and not np.any(C[:, names.index("frequency")])
    else:
        groups[-1] = ("duration", "frequency")
    for group in groups:
        c = [k for k, nm in enumerate(names) if any(g in nm for g in group)]
        for rows in (ang, rat):
            ref = C[np.ix_(rows, c)]
            err = np.linalg.norm(B[:, cols][np.ix_(rows, c)] - ref) / np.linalg.norm(ref)
            assert err <= 1e-6, (group, err)


def test_the_planned_force_is_linear_in_the_impulse():
    # what the impulse columns' chain rests on
    for shape in ("proportional", "fourier"):
        one = planned_force(shape, 2.2686, 0.1714, [51.97, 160.36]).spec()
        two = planned_force(shape, 2.2686, 0.1714, [2 * 51.97, 2 * 160.36]).spec()
        assert one[0] == two[0]
        for a, b in zip(one[1:], two[1:]):
            assert np.allclose(2 * np.asarray(a), b, rtol=1e-12, atol=1e-9)


def test_other_parameter_columns_are_central_differences_and_unnamed_ones_zero(orbit):
    # the "retract" swing law with lift < 1: its swing times are central differences
    m = StrideMap(ROBOT, spine="rigid", swing="retract", half_wave=orbit.half_wave, lift=0.5)
    m.book = False
    assert "back_swing_time" not in exact_parameters(m) and "back_duration" in exact_parameters(m)
    z, p = m.vector(orbit.state), orbit.params.to_vector()
    _, B = stride_jacobian(m, z, p, parameters=("back_swing_time",))
    j = StrideParams.FIELDS.index("back_swing_time")
    h = 1e-6
    pp, pm = p.copy(), p.copy()
    pp[j] += h
    pm[j] -= h
    assert np.array_equal(B[:, j], (m(z, pp) - m(z, pm)) / (2 * h))
    assert not np.any(np.delete(B, j, axis=1))


# --------------------------------------------------------------------------- durations, frequency
_TIMES = ("back_duration", "front_duration", "frequency")
# the passive orbit of tests/test_stride_passive.py, rounded to four decimals, its back stance
# moved by 1.3e-4 s off 199 steps of dt = 5e-4 s (at a whole number of steps the map has a kink
# in the duration: a run's step count is its length over dt rounded up)
_Z_PASSIVE = [0.1044, 0.2674, 4.1495, 1.9051, -0.7702, -1.3934, 3.0188, 1.5395, 0.0, -0.0, -2.8672, -10.0415]
_P_PASSIVE = [0.0995 - 1.3e-4, 8.9929, 79.4321, 0.0969, -8.9865, 79.6247, 5.0, 4.1495, 1.0421, -0.7582, -1.3934,
              0.1702, 0.2839, 0.8631, 0.9096]


def _timing_case(orbit, case):
    spine, shape, half = case
    if spine == "rigid":
        m = StrideMap(ROBOT, spine="rigid", swing=orbit.swing, retraction=orbit.retraction, half_wave=half,
                      lift=orbit.lift, force_shape=shape)
        z, p = m.vector(orbit.state), orbit.params.to_vector()
        if not half:    # a frequency whose two stances are feasible (beta 0.41-0.48)
            p[StrideParams.FIELDS.index("frequency")] = 4.4 if shape == "proportional" else 4.55
    elif spine == "actuated":     # the hand-made hermite stride under a harmonic spine law in stride time
        law = JointTrajectory.harmonic("phi_S", amplitude=0.05, omega=2 * math.pi / 0.7, phase=-math.pi / 2)
        m = StrideMap(ROBOT, spine=law, force_shape=shape)
        z, p = m.vector(HAND_Z), HAND_P.to_vector()
        p[StrideParams.FIELDS.index("front_duration")] += 1.3e-4     # off 148 steps of dt
    else:
        laws = gait_laws(3.5)
        robot = ROBOT.replace(k_s=spine_stiffness(laws.f, laws.beta, ROBOT))
        m = StrideMap(robot, spine="passive", swing="retract", half_wave=half, force_shape=shape)
        z, p = m.vector(SectionState.from_vector(_Z_PASSIVE)), np.array(_P_PASSIVE)
        if not half:
            p[StrideParams.FIELDS.index("frequency")] = 4.9
    m.book = False
    return m, z, p


@pytest.mark.parametrize("case", [("rigid", "proportional", True), ("rigid", "fourier", True),
                                  ("rigid", "proportional", False), ("rigid", "fourier", False),
                                  ("passive", "proportional", True), ("passive", "proportional", False),
                                  ("actuated", "proportional", False)])
def test_duration_and_frequency_columns_match_central_differences(orbit, case):
    """The stance durations' and the frequency's columns (the law's omega direction, the
    planned force's fit, the stance's end time, the later events' shift) against central
    differences at relative steps 1e-4 and 5e-5, Richardson-extrapolated; each column on its
    own: ``||exact - central|| / ||central|| <= 1e-6`` (measured 7e-12 to 3e-8; plain central
    differences at 1e-4 are off by 7e-8 to 4e-5, shrinking as h^2). The frequency is a
    half-wave map's dead parameter: its column is zero, and so are its differences."""
    m, z, p = _timing_case(orbit, case)
    _, B = stride_jacobian(m, z, p, parameters=_TIMES)
    C = _central_p(m, z, p, _TIMES, 1e-4)
    for c, nm in enumerate(_TIMES):
        col = B[:, StrideParams.FIELDS.index(nm)]
        if m.half_wave and nm == "frequency":
            assert not np.any(col) and not np.any(C[:, c])
            continue
        ref = C[:, c]
        assert np.linalg.norm(ref) > 1.0
        err = np.linalg.norm(col - ref) / np.linalg.norm(ref)
        assert err <= 1e-6, (case, nm, err)


def test_duration_columns_with_the_lifted_retract_law(orbit):
    # lift < 1: the lift pieces' interior knots, which the durations shift as a whole
    m = StrideMap(ROBOT, spine="rigid", swing="retract", half_wave=True, lift=0.5)
    m.book = False
    z, p = m.vector(orbit.state), orbit.params.to_vector()
    names = ("back_duration", "front_duration")
    _, B = stride_jacobian(m, z, p, parameters=names)
    C = _central_p(m, z, p, names, 1e-4)
    for c, nm in enumerate(names):
        ref = C[:, c]
        assert np.linalg.norm(B[:, StrideParams.FIELDS.index(nm)] - ref) <= 1e-6 * np.linalg.norm(ref), nm


@pytest.mark.parametrize("shape", ["proportional", "fourier"])
@pytest.mark.parametrize("half", [True, False])
def test_the_planned_force_tangent_in_duration_and_frequency(shape, half):
    # the fit's derivatives (its linear conditions differentiated) against central differences
    # of planned_force; a half-wave stance's series scales as 1 / T with omega = pi / T
    T, f, imp = 0.1714, 2.2686, np.array([51.97, 160.36])
    freq = (lambda T, f: 0.5 / T) if half else (lambda T, f: f)
    e = np.eye(2)
    zero = np.zeros(2)
    force = planned_force(shape, freq(T, f), T, imp)
    dS, dC, dw = _force_tangent(shape, freq(T, f), T, force, zero, zero, e[0], e[1], half)
    for k, (dT, df) in enumerate(((1.0, 0.0), (0.0, 1.0))):
        h = 1e-6
        up = planned_force(shape, freq(T + h * dT, f + h * df), T + h * dT, imp).spec()
        down = planned_force(shape, freq(T - h * dT, f - h * df), T - h * dT, imp).spec()
        ref = (np.asarray(up[1]) - np.asarray(down[1])) / (2 * h)
        assert np.max(np.abs(dS[:len(ref), :, k] - ref)) <= 1e-7 * np.max(np.abs(ref)) if np.any(ref) else \
            not np.any(dS[:, :, k])
        assert dw[k] == pytest.approx((up[0] - down[0]) / (2 * h), rel=1e-8, abs=1e-9)
        assert not np.any(dC[:, :, k])      # eq. 15's cosine term is 0 (b5 = 0)
    if half:
        assert dw[0] == pytest.approx(-math.pi / T**2, rel=1e-14) and dw[1] == 0.0
    else:
        assert dw[0] == 0.0 and dw[1] == pytest.approx(2 * math.pi, rel=1e-14)


def test_the_half_wave_fourier_force_is_smooth_in_the_duration():
    # at beta = 1/2 the lambda(T) = 0 row of eq. 15's fit is its limit lambda'(T) = 0: the
    # series times T is the same at every duration (it depended on sin(n pi)'s round-off),
    # and tends to it as beta -> 1/2
    ref = None
    for T in np.linspace(0.08, 0.2, 13):
        s = np.asarray(planned_force("fourier", 0.5 / T, T, [10.0, 50.0]).spec()[1]) * T
        ref = s if ref is None else ref
        assert np.allclose(s, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    T = 0.15
    for d in (1e-6, -1e-6, 1e-9):
        s = np.asarray(planned_force("fourier", (0.5 + d) / T, T, [10.0, 50.0]).spec()[1]) * T
        assert np.max(np.abs(s - ref)) <= 10 * abs(d) * np.max(np.abs(ref))


def test_the_stride_time_and_length_gradients_match_central_differences(orbit):
    # the extra equations' derivatives of find_periodic_stride(jacobian="exact")
    m = StrideMap(ROBOT, spine="rigid", swing=orbit.swing, half_wave=orbit.half_wave)
    m.book = False
    z, p = m.vector(orbit.state), orbit.params.to_vector()
    _, _, gT, gL = _stride_jacobian(m, z, p, StrideParams.FIELDS, 1e-6)
    x, n = np.r_[z, p], len(z)

    def time_length(v):
        m(v[:n], v[n:])
        return np.array([m.last_record.stride_time, m.last_record.stride_length])

    C = np.zeros((2, len(x)))
    for j in range(len(x)):
        h = 1e-5 * max(1.0, abs(x[j]))
        a, b = x.copy(), x.copy()
        a[j] += h
        b[j] -= h
        C[:, j] = (time_length(a) - time_length(b)) / (2 * h)
    for g, c in ((gT, C[0]), (gL, C[1])):
        assert np.linalg.norm(g - c) <= 1e-6 * np.linalg.norm(c)        # measured 3e-7, 7e-8


@pytest.mark.parametrize("free", [None, ("back_duration", "front_duration")])
def test_exact_and_central_shooting_find_the_same_orbit(orbit, free):
    # shooting (the square problem: one root) from a guess moved off the orbit; with the stance
    # durations free their exact columns carry the Newton steps
    z = orbit.state.to_vector()
    z[2] += 2e-3
    z[8] -= 5e-2
    guess = (SectionState.from_vector(z), orbit.params)
    kw = dict(method="homotopy", guess=guess, homotopy_steps=0)
    if free is not None:
        kw["free"] = free
    ex = find_periodic_stride(ROBOT, 3.5, jacobian="exact", **kw)
    ce = find_periodic_stride(ROBOT, 3.5, jacobian="central", **kw)
    assert ex.orbit.jacobian_method == "exact" and ce.orbit.jacobian_method == "central"
    assert np.max(np.abs(ex.state.to_vector() - ce.state.to_vector())) <= 1e-9
    scale = np.maximum(1.0, np.abs(ce.params.to_vector()))
    assert np.max(np.abs(ex.params.to_vector() - ce.params.to_vector()) / scale) <= 1e-9
    assert ex.residual <= 1e-9 and ce.residual <= 1e-9


def test_bad_arguments_raise_errors_naming_them(orbit):
    m = StrideMap(ROBOT, spine="rigid")
    z, p = m.vector(orbit.state), orbit.params.to_vector()
    with pytest.raises(ValueError, match="jacobian"):
        find_periodic_stride(ROBOT, 3.5, jacobian="complex-step")
    with pytest.raises(ValueError, match="parameters"):
        stride_jacobian(m, z, p, parameters=("stance_time",))
    with pytest.raises(ValueError, match="fd_step"):
        stride_jacobian(m, z, p, fd_step=0.5)
    with pytest.raises(TypeError, match="smap"):
        stride_state_jacobian(lambda z, p: z, z, p)
    with pytest.raises(ValueError, match="z must have shape"):
        stride_state_jacobian(m, z[:5], p)
    with pytest.raises(ValueError, match="p must have shape"):
        stride_state_jacobian(m, z, p[:3])
