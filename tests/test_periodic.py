"""Periodic orbits of return maps (flexspine.numerics, docs/periodic-orbits.md): shooting,
Floquet multipliers, perturbed returns and continuation, checked on textbook hybrid
systems whose orbits and multipliers are published:

- the rimless wheel (McGeer 1990; Coleman, Chatterjee and Ruina 1997): closed-form fixed
  point omega* = cot(2 alpha) sqrt(4 (g/l) sin(alpha) sin(gamma)) and multiplier
  cos^2(2 alpha);
- the simplest walking model (Garcia, Chatterjee, Ruina and Coleman 1998, J. Biomech.
  Eng. 120:281): the two period-one gaits at gamma = 0.009, their eigenvalues, the
  stable range 0 < gamma < 0.015 and the scaling theta* ~ gamma^(1/3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("scipy")

from flexspine.numerics import (InfeasibleStep, PeriodicOrbit, PeriodicOrbitError, ReturnMap,  # noqa: E402
                                ReturnMapWithJacobian, as_return_map, find_periodic_orbit, floquet_multipliers)
from flexspine.numerics.continuation import continue_orbits  # noqa: E402
from flexspine.numerics.examples import GARCIA_1998, RimlessWheel, SimplestWalker  # noqa: E402

LONG, SHORT = GARCIA_1998["long_period"], GARCIA_1998["short_period"]


@pytest.fixture(scope="module")
def walker():
    return SimplestWalker()


@pytest.fixture(scope="module")
def long_gait(walker):
    # from the published values rounded to 3 digits: the solve does the rest
    return find_periodic_orbit(walker, [0.200, -0.200], [0.009], jacobian="exact", tol=1e-11)


@pytest.fixture(scope="module")
def short_gait(walker):
    return find_periodic_orbit(walker, [0.194, -0.204], [0.009], jacobian="exact", tol=1e-11)


def quadratic():
    """x -> x^2 + c: fixed points x = (1 -+ sqrt(1 - 4c)) / 2, a fold (saddle-node) at
    c = 1/4, x = 1/2, where the multiplier 2x passes +1."""
    return as_return_map(lambda z, p: z ** 2 + p[0], fields=("x",), parameters=("c",),
                         jacobian=lambda z, p: (np.diag(2 * z), np.ones((1, 1))))


# ------------------------------------------------------------------------- the rimless wheel
@pytest.mark.parametrize("alpha, gamma", [(np.pi / 8, 0.08), (0.3, 0.1), (0.5, 0.2)])
def test_rimless_wheel_fixed_point_and_multiplier_are_the_closed_form(alpha, gamma):
    wheel = RimlessWheel(alpha)
    orbit = find_periodic_orbit(wheel, [wheel.fixed_point(gamma) * 1.3], [gamma], tol=1e-13)
    omega = math.sqrt(4 * math.sin(alpha) * math.sin(gamma)) / math.tan(2 * alpha)    # Coleman et al. 1997
    assert orbit.z[0] == pytest.approx(omega, rel=1e-12)
    assert orbit.multipliers[0].real == pytest.approx(math.cos(2 * alpha) ** 2, rel=1e-12)
    assert orbit.multipliers[0].imag == 0.0
    assert orbit.stable and orbit.jacobian_method == "exact"
    central = find_periodic_orbit(wheel, [omega * 1.3], [gamma], jacobian="central", tol=1e-13)
    assert central.z[0] == pytest.approx(omega, rel=1e-12)
    assert central.multipliers[0].real == pytest.approx(math.cos(2 * alpha) ** 2, rel=1e-7)


def test_an_infeasible_trial_step_is_stepped_back_from_and_counted():
    # from omega = 5 the full Newton step lands at omega ~ 0.06, too slow to pass the spoke
    wheel = RimlessWheel(np.pi / 8)
    with pytest.raises(InfeasibleStep, match="rocks back"):
        wheel(np.array([0.06]), np.array([0.08]))
    orbit = find_periodic_orbit(wheel, [5.0], [0.08])
    assert orbit.infeasible_trials >= 1
    assert orbit.z[0] == pytest.approx(wheel.fixed_point(0.08), rel=1e-12)
    assert orbit.residual_norm <= orbit.tol


def test_an_infeasible_initial_guess_is_reported_not_swallowed():
    wheel = RimlessWheel(np.pi / 8)
    with pytest.raises(PeriodicOrbitError, match="initial guess is infeasible: .*rocks back") as info:
        find_periodic_orbit(wheel, [0.05], [0.08])
    assert info.value.z is not None and info.value.z[0] == 0.05


def test_a_map_infeasible_around_its_fixed_point_raises_with_the_reason():
    # P(x) = x/2 + 1 has its fixed point at 2, but the model ends at x = 1.5
    def capped(z, p):
        if z[0] > 1.5:
            raise InfeasibleStep("x beyond the model's end at 1.5")
        return 0.5 * z + 1.0

    with pytest.raises(PeriodicOrbitError, match="trial points were infeasible .*beyond the model's end") as info:
        find_periodic_orbit(as_return_map(capped, fields=("x",)), [0.0], max_iter=20)
    assert info.value.residual_norm > 0.1                    # never presented as converged


# ------------------------------------------------------------------------- the simplest walker
def test_simplest_walker_gaits_match_garcia_1998(long_gait, short_gait):
    # the fixed points to the 1e-10 the published values are given to
    assert long_gait.z == pytest.approx([LONG["theta"], LONG["theta_dot"]], abs=2e-10)
    assert short_gait.z == pytest.approx([SHORT["theta"], SHORT["theta_dot"]], abs=3e-10)
    # eigenvalues: long-period gait -0.19 +- 0.56i (stable), short-period 4.0 and 0.46 (unstable);
    # the published 12-digit values are finite-difference estimates, good to about 1e-3
    lam = long_gait.multipliers
    assert np.sort_complex(lam) == pytest.approx(np.sort_complex(np.array(LONG["multipliers"])), abs=2e-3)
    assert (round(lam[0].real, 2), round(abs(lam[0].imag), 2)) == (-0.19, 0.56)
    assert long_gait.stable and long_gait.spectral_radius == pytest.approx(0.589, abs=1e-3)
    lam = short_gait.multipliers
    assert np.all(lam.imag == 0.0)
    assert lam.real == pytest.approx([4.000, 0.459], abs=5e-3)
    assert (round(lam[0].real, 1), round(lam[1].real, 2)) == (4.0, 0.46)
    assert not short_gait.stable
    assert short_gait.state == {"theta": short_gait.z[0], "theta_dot": short_gait.z[1]}
    assert short_gait.parameter_values == {"gamma": 0.009}


def test_exact_jacobian_and_central_differences_give_the_same_orbit(walker, short_gait):
    central = find_periodic_orbit(walker, [0.194, -0.204], [0.009], jacobian="central", tol=1e-11)
    assert central.jacobian_method == "central" and short_gait.jacobian_method == "exact"
    assert central.z == pytest.approx(short_gait.z, abs=1e-11)
    assert central.jacobian == pytest.approx(short_gait.jacobian, abs=1e-6)
    assert central.multipliers == pytest.approx(short_gait.multipliers, abs=1e-6)
    # the variational equations with the saltation at the heel strike (eq. 20-21) are
    # the derivative of the map, slope included
    z, p, h = short_gait.z, np.array([0.009]), 1e-6
    a, b = walker.jacobian(z, p)
    fd_z = np.column_stack([(walker(z + h * e, p) - walker(z - h * e, p)) / (2 * h) for e in np.eye(2)])
    fd_g = (walker(z, p + h) - walker(z, p - h)) / (2 * h)
    assert a == pytest.approx(fd_z, abs=1e-6)
    assert b[:, 0] == pytest.approx(fd_g, abs=1e-6)


def test_perturbation_growth_over_20_returns_is_the_largest_multiplier(short_gait, long_gait):
    sim = short_gait.simulate_returns(20, 1e-6)
    assert sim.returns == 20 and sim.stopped is None and sim.renormalized
    assert sim.growth_rate == pytest.approx(short_gait.spectral_radius, rel=0.10)
    assert sim.growth_rate == pytest.approx(short_gait.spectral_radius, rel=1e-3)     # in fact much closer
    assert sim.states.shape == (21, 2) and sim.amplification.shape == (20,)
    # the stable gait: plain iteration, the deviation decays at about |lambda| = 0.589
    sim = long_gait.simulate_returns(20, 1e-3, renormalize=False)
    assert sim.deviations[-1] < 1e-3 * sim.deviations[0]
    assert sim.growth_rate == pytest.approx(long_gait.spectral_radius, rel=0.10)


def test_plain_returns_from_an_unstable_gait_stop_when_the_walker_falls(short_gait):
    # along the unstable eigenvector the deviation grows ~4x per step until the walker falls
    unstable = np.linalg.eig(short_gait.jacobian)[1][:, 0].real
    for sign in (1.0, -1.0):
        sim = short_gait.simulate_returns(60, sign * 1e-4 * unstable, renormalize=False)
        assert sim.returns < 12 and "infeasible: the walker falls" in sim.stopped
    assert sim.deviations.size == sim.returns + 1


def test_continuation_in_slope_traces_the_published_family(walker, long_gait):
    fam = continue_orbits(walker, long_gait, "gamma", np.round(np.arange(0.010, 0.01651, 0.0005), 6))
    assert fam.completed, fam.stop_reason
    g, stable = fam.table["gamma"], fam.table["stable"]
    assert np.all(np.diff(fam.table["theta"]) > 0)                 # longer steps on steeper slopes
    # stable for gamma < 0.015, lost through a multiplier crossing -1 (period doubling) just above
    assert np.all(stable[g <= 0.015]) and not np.any(stable[g >= 0.0155])
    lead = fam.table["multipliers"][g >= 0.0155][:, 0]
    assert lead.size == 3 and np.all(lead.imag == 0.0) and np.all(lead.real < -1.0)
    assert np.all(fam.table["spectral_radius"][g >= 0.0155] < 1.5)         # still this family, not the 4.8 one
    assert all(o.residual_norm <= o.tol for o in fam.orbits)
    # theta* ~ gamma^(1/3) towards small slopes (the paper's scaling law)
    small = continue_orbits(walker, long_gait, "gamma", [0.004, 0.002, 0.001], jacobian="central")
    assert small.completed, small.stop_reason
    slope = np.diff(np.log(small.table["theta"])) / np.diff(np.log(small.table["gamma"]))
    assert slope == pytest.approx(1 / 3, abs=0.01)


def test_arclength_on_the_walker_stays_on_the_stable_family(walker, long_gait):
    fam = continue_orbits(walker, long_gait, "gamma", [0.009, 0.012], method="arclength", step=0.01,
                          max_step=0.02)
    assert fam.completed and "left the window" in fam.stop_reason and fam.folds == []
    assert len(fam) >= 3 and np.all(np.diff(fam.table["gamma"]) > 0)
    assert np.all(fam.table["stable"])
    for orbit in fam.orbits[1:]:                       # each a fixed point at its own slope
        again = find_periodic_orbit(walker, orbit.z, orbit.p, tol=1e-9)
        assert again.iterations == 0


def test_free_parameter_with_an_extra_equation(walker):
    # the slope on which the stable gait's stance angle is 0.22 rad
    orbit = find_periodic_orbit(walker, [0.2, -0.2], [0.009], free="gamma",
                                constraints=lambda z, p: [z[0] - 0.22])
    assert orbit.free == ("gamma",)
    assert orbit.z[0] == pytest.approx(0.22, abs=1e-10)
    check = find_periodic_orbit(walker, orbit.z, orbit.p)
    assert check.iterations == 0 and check.z == pytest.approx(orbit.z, abs=1e-10)
    assert 0.0119 < orbit.p[0] < 0.0121


# ------------------------------------------------------------------------- folds
def test_pseudo_arclength_passes_the_fold_natural_continuation_stops():
    m = quadratic()
    start = find_periodic_orbit(m, [0.05], [0.0])
    fam = continue_orbits(m, start, "c", [0.0, 0.5], method="arclength", step=0.05)
    assert fam.completed and "left the window" in fam.stop_reason
    c, x, rho = fam.table["c"], fam.table["x"], fam.table["spectral_radius"]
    assert len(fam.folds) == 1
    i = fam.folds[0]                       # the fold lies between orbits i and i + 1
    assert np.all(np.diff(c[: i + 1]) > 0) and np.all(np.diff(c[i + 1:]) < 0)
    assert max(c[i], c[i + 1]) == c.max() and 0.2 < c.max() < 0.25
    assert np.all(x[: i + 1] < 0.5) and np.all(x[i + 1:] > 0.5)               # the other branch
    assert np.all(rho[: i + 1] < 1.0) and np.all(rho[i + 1:] > 1.0)           # the multiplier 2x passes +1
    assert x ** 2 + c == pytest.approx(x, abs=1e-9)
    assert np.all(np.diff(fam.table["s"]) > 0)
    # exact and central derivatives trace the same family
    fd = continue_orbits(m, start, "c", [0.0, 0.5], method="arclength", step=0.05, jacobian="central")
    assert fd.table["c"] == pytest.approx(c, abs=1e-8) and fd.folds == fam.folds
    # natural continuation cannot pass it: it stops with the reason
    nat = continue_orbits(m, start, "c", [0.1, 0.2, 0.3])
    assert not nat.completed and "c = 0.3" in nat.stop_reason
    assert nat.table["c"].tolist() == [0.0, 0.1, 0.2]


def test_natural_continuation_stops_where_the_rolling_orbit_ends():
    # below gamma ~ 0.06 (alpha = pi/8) the wheel at omega* no longer passes the spoke
    wheel = RimlessWheel(np.pi / 8)
    orbit = find_periodic_orbit(wheel, [0.4], [0.08])
    fam = continue_orbits(wheel, orbit, "gamma", [0.07, 0.06, 0.05])
    assert not fam.completed
    assert "gamma = 0.06" in fam.stop_reason and "rocks back" in fam.stop_reason
    assert fam.table["gamma"].tolist() == [0.08, 0.07]
    assert fam.table["omega"][1] == pytest.approx(wheel.fixed_point(0.07), rel=1e-12)


# ------------------------------------------------------------------------- bad input
def test_non_convergence_raises_never_a_result():
    wheel = RimlessWheel(np.pi / 8)
    with pytest.raises(PeriodicOrbitError, match="max_iter = 1") as info:
        find_periodic_orbit(wheel, [5.0], [0.08], max_iter=1)
    assert info.value.iterations == 1 and info.value.residual_norm > 1e-10
    with pytest.raises(PeriodicOrbitError, match="stalled"):               # x^2 + 0.3 = x has no real root
        find_periodic_orbit(quadratic(), [0.1], [0.3])


@pytest.mark.parametrize("kwargs, match", [
    (dict(z0=[np.nan]), "z0 must be finite"),
    (dict(z0=[[1.0]]), "z0 must be a 1-D array"),
    (dict(z0=[1.0, 2.0]), r"z0 must have shape \(1,\)"),
    (dict(p=[0.1, 0.2]), r"p must have shape \(1,\)"),
    (dict(p=[np.inf]), "p must be finite"),
    (dict(tol=0.0), "tol must be > 0"),
    (dict(tol=-1e-3), "tol must be > 0"),
    (dict(max_iter=0), r"max_iter must be an integer in \[1"),
    (dict(jacobian="forward"), "jacobian must be one of"),
    (dict(fd_step=0.5), r"fd_step must be in \(0, 0.1\]"),
    (dict(free="slope"), "unknown parameter 'slope'"),
    (dict(free="gamma"), "need as many extra equations"),
    (dict(constraints=lambda z, p: [0.0]), "constraints need free parameters"),
])
def test_bad_input_names_the_argument(kwargs, match):
    args = dict(z0=[0.4], p=[0.08])
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        find_periodic_orbit(RimlessWheel(np.pi / 8), args.pop("z0"), args.pop("p"), **args)


def test_bad_maps_and_continuation_arguments():
    plain = as_return_map(lambda z, p: 0.5 * z, fields=("x",), parameters=("c",))
    with pytest.raises(ValueError, match="jacobian='exact' needs a map with a jacobian"):
        find_periodic_orbit(plain, [1.0], [0.0], jacobian="exact")
    nan_map = as_return_map(lambda z, p: z * np.nan, fields=("x",))
    with pytest.raises(ValueError, match="non-finite state .* InfeasibleStep"):
        find_periodic_orbit(nan_map, [1.0])
    with pytest.raises(ValueError, match=r"returned shape \(2,\)"):
        find_periodic_orbit(as_return_map(lambda z, p: np.zeros(2), fields=("x",)), [1.0])
    with pytest.raises(ValueError, match="fields must be distinct"):
        as_return_map(lambda z, p: z, fields=("x", "x"))
    with pytest.raises(ValueError, match="both a field and a parameter"):
        as_return_map(lambda z, p: z, fields=("x",), parameters=("x",))
    for bad in (dict(alpha=0.0), dict(alpha=np.pi / 4), dict(alpha=np.nan)):
        with pytest.raises(ValueError, match="alpha"):
            RimlessWheel(**bad)
    with pytest.raises(ValueError, match="rtol"):
        SimplestWalker(rtol=0.1)
    o = find_periodic_orbit(quadratic(), [0.0], [0.0])
    for kwargs, match in [(dict(method="secant"), "method must be one of"),
                          (dict(parameter="d"), "unknown parameter 'd'"),
                          (dict(parameter=3), r"index must be in \[0, 0\]"),
                          (dict(values=[]), "at least one"),
                          (dict(values=[0.1, np.nan]), "values must be finite"),
                          (dict(values=[0.1], method="arclength"), "window of two distinct"),
                          (dict(values=[0.1, 0.2], method="arclength"), "outside the window"),
                          (dict(values=[0.0, 0.2], method="arclength", step=-1.0), "step must be > 0"),
                          (dict(orbit="orbit"), "orbit must be a PeriodicOrbit")]:
        args = dict(map=quadratic(), orbit=o, parameter="c", values=[0.1])
        args.update(kwargs)
        with pytest.raises(ValueError, match=match):
            continue_orbits(**args)
    with pytest.raises(ValueError, match="n must be an integer"):
        o.simulate_returns(0, 1e-3)
    with pytest.raises(ValueError, match="perturbation must be non-zero"):
        o.simulate_returns(3, [0.0])
    with pytest.raises(ValueError, match=r"perturbation must have shape \(1,\)"):
        o.simulate_returns(3, [1e-3, 1e-3])
    with pytest.raises(ValueError, match="square"):
        floquet_multipliers(np.zeros((2, 3)))


def test_protocol_and_reprs(walker, short_gait):
    assert isinstance(walker, ReturnMapWithJacobian) and isinstance(RimlessWheel(0.3), ReturnMap)
    assert isinstance(short_gait, PeriodicOrbit)
    text = repr(short_gait)
    assert len(text) < 600 and "stable=False" in text and "spectral_radius=4.00" in text
    assert len(repr(short_gait.simulate_returns(3, 1e-6))) < 400
    m = quadratic()
    fam = continue_orbits(m, find_periodic_orbit(m, [0.0], [0.0]), "c", [0.1, 0.2])
    assert "size=3" in repr(fam) and len(fam) == 3
    assert floquet_multipliers([[0.5, 0.0], [0.0, -2.0]]).tolist() == [-2.0, 0.5]


def test_continuation_carries_free_parameters_and_their_equations():
    # z -> (x^2 + c, y/2 + q) with y = 1 imposed (q free, 0.5): the fold in c as before
    m = as_return_map(lambda z, p: np.array([z[0] ** 2 + p[0], 0.5 * z[1] + p[1]]), fields=("x", "y"),
                      parameters=("c", "q"))
    fix_y = lambda z, p: [z[1] - 1.0]                                         # noqa: E731
    start = find_periodic_orbit(m, [0.0, 0.0], [0.0, 0.0], free="q", constraints=fix_y)
    assert start.p[1] == pytest.approx(0.5, abs=1e-10) and start.free == ("q",)
    for method, values in (("arclength", [0.0, 0.5]), ("natural", [0.05, 0.1, 0.15])):
        fam = continue_orbits(m, start, "c", values, method=method, constraints=fix_y, step=0.05)
        assert fam.completed, fam.stop_reason
        assert fam.table["q"] == pytest.approx(0.5, abs=1e-9) and fam.table["y"] == pytest.approx(1.0, abs=1e-9)
        assert all(o.free == ("q",) for o in fam.orbits)
    assert len(fam.orbits) == 4
    with pytest.raises(ValueError, match="need constraints"):
        continue_orbits(m, start, "c", [0.1])
    with pytest.raises(ValueError, match="is one of the free parameters"):
        continue_orbits(m, start, "q", [0.1], constraints=fix_y)


def test_minimum_norm_step_projects_onto_a_linear_manifold_of_orbits():
    # z -> 0.5 z + c + 2 q: every (z, c, q) with -0.5 z + c + 2 q = 0 is an orbit. From x0 the
    # minimum-norm step in the metric of D is the D-orthogonal projection onto that plane:
    # x* = x0 - D^2 a (a . x0) / (a . D^2 a), a = (-0.5, 1, 2); one step, exactly.
    m = as_return_map(lambda z, p: np.array([0.5 * z[0] + p[0] + 2.0 * p[1]]), fields=("x",), parameters=("c", "q"))
    x0 = np.array([1.0, 0.3, -0.2])
    a = np.array([-0.5, 1.0, 2.0])
    for D in (np.ones(3), np.array([2.0, 0.5, 1.0])):
        want = x0 - D ** 2 * a * (a @ x0) / (a @ (D ** 2 * a))
        for update in ("newton", "broyden"):
            o = find_periodic_orbit(m, x0[:1], x0[1:], free=("c", "q"), minimum_norm=True, scale=D, update=update,
                                    constraints=lambda z, p: np.zeros(0), tol=1e-9)
            assert np.r_[o.z, o.p] == pytest.approx(want, abs=1e-9)
            assert o.iterations == 1 and o.multipliers[0] == pytest.approx(0.5, abs=1e-9)


def test_minimum_norm_solve_of_a_nonlinear_problem_with_an_extra_equation():
    # z -> z^2 + c + q (x* = 0.3 asked): a curve of (c, q) with c + q = 0.21
    m = as_return_map(lambda z, p: np.array([z[0] ** 2 + p[0] + p[1]]), fields=("x",), parameters=("c", "q"))
    fix = lambda z, p: [z[0] - 0.3]                                             # noqa: E731
    for update in ("newton", "broyden"):
        o = find_periodic_orbit(m, [0.1], [0.5, 0.5], free=("c", "q"), constraints=fix, minimum_norm=True,
                                update=update, tol=1e-12)
        assert o.z[0] == pytest.approx(0.3, abs=1e-12) and o.p.sum() == pytest.approx(0.21, abs=1e-12)
        assert o.p[0] == pytest.approx(o.p[1], abs=1e-9)        # the symmetric (minimum-norm) split
        assert o.multipliers[0] == pytest.approx(0.6, abs=1e-6)


def test_minimum_norm_input_checks():
    m = as_return_map(lambda z, p: np.array([0.5 * z[0] + p[0]]), fields=("x",), parameters=("c",))
    with pytest.raises(ValueError, match="scale is used only with minimum_norm"):
        find_periodic_orbit(m, [0.0], [0.0], scale=[1.0])
    with pytest.raises(ValueError, match="update='broyden' is used only with minimum_norm"):
        find_periodic_orbit(m, [0.0], [0.0], update="broyden")
    with pytest.raises(ValueError, match="update must be"):
        find_periodic_orbit(m, [0.0], [0.0], update="secant")
    with pytest.raises(ValueError, match=r"scale must have shape \(2,\)"):
        find_periodic_orbit(m, [0.0], [0.0], free="c", constraints=lambda z, p: [z[0]], minimum_norm=True,
                            scale=[1.0])
    with pytest.raises(ValueError, match="scale must be positive"):
        find_periodic_orbit(m, [0.0], [0.0], free="c", constraints=lambda z, p: [z[0]], minimum_norm=True,
                            scale=[1.0, -1.0])
    with pytest.raises(ValueError, match="at most as many equations as free parameters"):
        find_periodic_orbit(m, [0.0], [0.0], free="c", constraints=lambda z, p: [z[0], z[0]], minimum_norm=True)
