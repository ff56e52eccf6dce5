"""Unilateral toes with Coulomb friction (docs/contact.md, rust/core/friction.rs).

Checked against what the contact code does not compute itself: the bilateral integrator
(large mu), the plan's analytic ground force (first slide), MuJoCo's soft-contact runs of
the same plans (slide thresholds), the rigid-body Painleve bound of a locked robot
(written here from its mass, inertia and contact lever), and the energy of impacts.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flexspine
from flexspine import ContactError, FrictionContact, JointLock, Robot, SimulationError, ToeContact

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import friction_takeoff as ft  # noqa: E402  (examples/friction_takeoff.py)

ROBOT = Robot.bqr3()
STAND = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
SETTINGS = settings(derandomize=True, deadline=None, database=None, print_blob=False, max_examples=150,
                    suppress_health_check=[HealthCheck.too_slow])


def on_ground(q, toe=2):
    q = np.array(q, dtype=float)
    q[1] -= ROBOT.toe_positions(q)[toe, 1]
    return q


@pytest.fixture(scope="module")
def setups():
    return {c: ft.takeoff_setup(c) for c in (1, 2, 3, 4)}


# ------------------------------------------------------------------ input
def test_bad_input_names_the_argument():
    for mu in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="mu must be finite and >= 0"):
            FrictionContact(("BL",), mu)
    with pytest.raises(ValueError, match="mu must be a real number"):
        FrictionContact(("BL",), True)
    with pytest.raises(ValueError, match="toes: toe 'XX' is not a toe name"):
        FrictionContact(("BL", "XX"), 0.5)
    with pytest.raises(ValueError, match="toes: toe must be one of"):
        FrictionContact((7,), 0.5)
    with pytest.raises(ValueError, match="at least one toe"):
        FrictionContact((), 0.5)
    with pytest.raises(ValueError, match="given twice"):
        FrictionContact(("BL", 2), 0.5)
    with pytest.raises(ValueError, match="max_events"):
        FrictionContact(("BL",), 0.5, max_events=-1)
    assert FrictionContact("BR", 0).toes == ("BR",) and FrictionContact([0, 3], 1).toe_indices == (0, 3)
    q = on_ground(STAND)
    c = FrictionContact(("BL", "BR"), 0.8)
    with pytest.raises(ValueError, match="contact must be a flexspine.FrictionContact"):
        ROBOT.simulate(q, np.zeros(12), t_end=0.01, dt=1e-3, contact=("BL", 0.8))
    with pytest.raises(ValueError, match="events"):
        ROBOT.simulate(q, np.zeros(12), t_end=0.01, dt=1e-3, contact=c, events=("touchdown",))
    with pytest.raises(ValueError, match="held_stops: a run with contact= holds and releases its joint stops"):
        ROBOT.simulate(q, np.zeros(12), t_end=0.01, dt=1e-3, contact=c, limits=ROBOT.limits,
                       held_stops={"phi_S": "lo"})
    with pytest.raises(ValueError, match="shape"):
        ROBOT.simulate(np.stack([q, q]), np.zeros((2, 12)), t_end=0.01, dt=1e-3, contact=c)
    P = ROBOT.toe_positions(q)
    with pytest.raises(ValueError, match="toe BL is both held by a ToeContact and in the friction contact"):
        ROBOT.simulate(q, np.zeros(12), t_end=0.01, dt=1e-3, contact=c, constraints=[ToeContact("BL", P[2])])
    low = q.copy()
    low[1] -= 0.01
    with pytest.raises(ValueError, match="q0.*toe BL starts 1.000e-2 m below the ground"):
        ROBOT.simulate(low, np.zeros(12), t_end=0.01, dt=1e-3, contact=c)
    bad = q.copy()
    bad[0] = math.nan
    with pytest.raises(ValueError, match="q0"):
        ROBOT.simulate(bad, np.zeros(12), t_end=0.01, dt=1e-3, contact=c)
    with pytest.raises(ValueError, match="t_end"):
        ROBOT.simulate(q, np.zeros(12), t_end=0.0, dt=1e-3, contact=c)
    with pytest.raises(ValueError, match="modes"):
        c.modes(ROBOT, q, np.zeros(12), current=["free", "glide", "free", "free"])


# ------------------------------------------------------------------ mu large = bilateral
@pytest.mark.parametrize("case", [1, 3])
def test_large_mu_equals_the_bilateral_run_until_liftoff(setups, case):
    s = setups[case]
    plan, T = s["plan"], float(s["plan"].duration)
    rows = [ToeContact("BL", (plan.c, 0.0)), ToeContact("BR", (plan.c, 0.0))] + s["constraints"]
    bil = ROBOT.simulate(s["q0"], s["qd0"], t_end=T, dt=1e-4, constraints=rows, torques=s["torques"])
    run = ft.run_with_friction(s, 1e3)
    assert run.contact_events[0].after == ("free", "free", "stick", "stick")
    # the toes stick until the force vanishes at lift-off (the last step)
    t_change = run.contact_events[1].t if len(run.contact_events) > 1 else T
    assert t_change > T - 1e-4
    n = int(np.searchsorted(bil.t, t_change))
    assert n >= len(bil) - 2
    np.testing.assert_array_equal(run.t[:n], bil.t[:n])
    assert np.max(np.abs(run.q[:n] - bil.q[:n])) < 1e-9          # measured 1.3e-14
    assert np.max(np.abs(run.qd[:n] - bil.qd[:n])) < 1e-9        # 1.4e-13
    scale = np.max(np.abs(bil.toe_forces))
    assert np.max(np.abs(run.toe_forces[:n] - bil.toe_forces[:n])) < 1e-9 * scale   # 4e-12 N of 1.9e3
    np.testing.assert_allclose(run.multipliers[:n], bil.multipliers[:n, 4:], atol=1e-9 * scale)


# ------------------------------------------------------------------ first slide = plan's ratio
def test_a_plan_starts_to_slide_where_its_force_ratio_reaches_mu(setups):
    s = setups[2]
    mu = 0.8
    run = ft.run_with_friction(s, mu)
    slip = run.first_event("slip")
    # the ground pushes the toes forward (lambda_x > 0): they slide backward
    assert slip is not None and slip.before[2:] == ("stick", "stick") and slip.after[2:] == ("slip-", "slip-")
    assert np.all(run.mode_codes[: int(np.searchsorted(run.t, slip.t)), 2:] == 1)
    # the event sits on the ratio's root to the event tolerance
    k = int(np.flatnonzero(run.t == slip.t)[0])                    # the state ending the stick phase
    f = run.toe_forces[k, 2]
    assert abs(abs(f[0]) / f[1] - mu) < 1e-9
    # ... which is the plan's analytic force ratio reaching mu; the run follows the plan to the
    # torque table's interpolation error (O(dt^2)): measured 2.4e-9 s at dt = 1e-4
    cross = ft.plan_ratio_crossing(s, mu)
    assert abs(slip.t - cross) < 1e-6
    # before it the ratio stays inside the cone; after it the toes slide
    assert np.all(np.abs(run.toe_forces[:k, 2, 0]) <= mu * run.toe_forces[:k, 2, 1] + 1e-9)
    assert run.slip_distance(ROBOT)[2] > 1e-3


def test_the_tracker_drive_runs_under_friction(setups):
    """The take-off tracker's toe-force law (TakeoffPlan.drive) drives a friction run: with mu
    large it is track_takeoff's bilateral run to round-off; with mu = 0.8 the toes slide."""
    from flexspine._contact import simulate_contact
    from flexspine.takeoff.track import _world

    plan = setups[2]["plan"]
    world, q, qd, rows = _world(plan, None, None, None, "prescribed")
    ref = flexspine.track_takeoff(plan, flight=False).takeoff_trajectory
    drive = plan.drive(25.0 ** 2, 2 * 25.0)
    common = dict(t_end=float(plan.duration), dt=plan.dt, t0=0.0, constraints=rows[2:], torques=(None, None),
                  stabilization=None, project=True, record_every=1, constraint_tol=1e-6, energy_tol=1e-2, drive=drive)
    run = simulate_contact(world, q, qd, FrictionContact(("BL", "BR"), 1e3), **common)
    assert len(run.contact_events) == 1 and len(run) == len(ref)
    assert np.max(np.abs(run.q - ref.q)) < 1e-9                     # measured 1.5e-14
    assert np.max(np.abs(run.u - ref.u)) < 1e-9 * np.max(np.abs(ref.u))
    slid = simulate_contact(world, q, qd, FrictionContact(("BL", "BR"), 0.8), **common)
    assert [e.kind for e in slid.contact_events][1] == "slip" and slid.slipped


# ------------------------------------------------------------------ MuJoCo's thresholds
@pytest.mark.parametrize("case", [1, 2, 3, 4])
def test_mujoco_slide_thresholds_reproduced_within_0_03(setups, case):
    """MuJoCo (examples/mujoco_takeoff.py, soft contact, 1 mm toe spheres) lifts the plan off
    within 1 % of v_G from mu = 0.398 / 0.805 / 0.870 / 0.845 on (bisected to 0.003;
    its --scan grid gave 0.44 / 0.85 / 0.90 / 0.90); the exact contact model crosses the same
    criterion within 0.03 of each (its own thresholds: 0.404 / 0.813 / 0.882 / 0.857)."""
    s = setups[case]
    mu_mj = ft.MUJOCO_BISECTED[case]
    below = ft.liftoff_error(s, ft.run_with_friction(s, mu_mj - 0.03))
    above = ft.liftoff_error(s, ft.run_with_friction(s, mu_mj + 0.03))
    assert below > ft.TOLERANCE >= above, (below, above)


# ------------------------------------------------------------------ Painleve
def _locked():
    q = on_ground(STAND)
    locks = [JointLock(i, float(q[i])) for i in range(3, 12)]
    G, P = ROBOT.com(q), ROBOT.toe_positions(q)[2]
    H = q[:2]
    spin = np.zeros(12)
    spin[2] = 1.0
    spin[0:2] = (-(H - G)[1], (H - G)[0])             # rotation about G at 1 rad/s
    inertia = float(ROBOT.momentum(q, spin)[2])        # I_G of the locked robot
    r = P - G
    # slipping backward (s = -1) the normal compliance is 1/m + (r_x^2 - mu r_x r_y) / I_G:
    # negative above this mu (Painleve)
    mu_p = (inertia / ROBOT.total_mass + r[0] ** 2) / (r[0] * r[1])
    return q, locks, spin, mu_p


def _sliding(q, spin, w):
    v = spin * w
    vp = ROBOT.toe_velocities(q, v)[2]
    v[0] -= vp[0] + 1.0                                # the toe slides backward at 1 m/s
    v[1] -= vp[1]
    return v


def test_painleve_inconsistency_and_ambiguity_raise_with_the_state():
    q, locks, spin, mu_p = _locked()
    assert 1.5 < mu_p < 1.8                            # 1.658 for BQR3 standing level
    v = _sliding(q, spin, 0.0)
    modes, force, _ = FrictionContact(("BL",), 0.99 * mu_p).modes(ROBOT, q, v, constraints=locks)
    assert modes[2] == "slip-" and force[2, 1] > 0 and abs(force[2, 0] - 0.99 * mu_p * force[2, 1]) < 1e-9
    with pytest.raises(ContactError, match="inconsistent.*toe BL.*Painleve") as err:
        FrictionContact(("BL",), 1.01 * mu_p).modes(ROBOT, q, v, constraints=locks)
    e = err.value
    assert isinstance(e, SimulationError) and e.kind == "inconsistent" and e.toe == "BL"
    np.testing.assert_array_equal(e.q, q)
    np.testing.assert_array_equal(e.qd, v)
    # spinning fast, the free toe rises (a_n > 0) and slipping with lambda_n > 0 is consistent too
    v = _sliding(q, spin, 6.0)
    assert FrictionContact(("BL",), 0.99 * mu_p).modes(ROBOT, q, v, constraints=locks)[0][2] == "free"
    with pytest.raises(ContactError, match="ambiguous") as err:
        FrictionContact(("BL",), 1.01 * mu_p).modes(ROBOT, q, v, constraints=locks)
    assert sorted(c[2] for c in err.value.candidates) == ["free", "slip-"]
    # and a run into it raises, never guesses
    with pytest.raises(ContactError, match="inconsistent"):
        ROBOT.simulate(q, _sliding(q, spin, 0.0), t_end=0.01, dt=1e-4, constraints=locks,
                       contact=FrictionContact(("BL",), 2.0 * mu_p))


# ------------------------------------------------------------------ impacts
@SETTINGS
@given(pitch=st.floats(-0.5, 0.5), knee=st.floats(-1.4, -0.3), hip=st.floats(-2.4, -1.2),
       vx=st.floats(-3.0, 3.0), vy=st.floats(-3.0, -0.05), w=st.floats(-4.0, 4.0),
       legs=st.lists(st.floats(-5.0, 5.0), min_size=8, max_size=8), mu=st.floats(0.0, 3.0),
       both=st.booleans(), lock_spine=st.booleans())
def test_impacts_never_gain_energy(pitch, knee, hip, vx, vy, w, legs, mu, both, lock_spine):
    q = STAND.copy()
    q[2] = pitch
    q[8], q[9] = hip, knee
    q[10], q[11] = (hip, knee) if both else (hip + 0.3, knee)
    q = on_ground(q)
    qd = np.zeros(12)
    qd[0], qd[1], qd[2] = vx, vy, w
    qd[4:] = legs
    rows = [JointLock("phi_S", 0.0)] if lock_spine else []
    if lock_spine:
        qd[3] = 0.0
    vy_toe = ROBOT.toe_velocities(q, qd)[2, 1]
    if vy_toe >= -1e-3:                                 # the toe must arrive
        qd[1] -= vy_toe + 0.1
    toes = ("BL", "BR") if both else ("BL",)
    before = ROBOT.energy(q, qd)[0]
    try:
        qd_plus, modes, imp, loss = FrictionContact(toes, mu).impact(ROBOT, q, qd, constraints=rows)
    except ContactError as err:                         # allowed only as an ambiguity of two toes
        assert both and err.kind == "ambiguous", str(err)
        return
    after = ROBOT.energy(q, qd_plus)[0]
    assert after <= before * (1 + 1e-12) + 1e-12, (before, after)
    assert abs((before - after) - loss) <= 1e-9 * max(1.0, before)
    v = ROBOT.toe_velocities(q, qd_plus)
    for k in ((2, 3) if both else (2,)):
        assert imp[k, 1] >= -1e-9 and abs(imp[k, 0]) <= mu * imp[k, 1] + 1e-9
        if modes[k] == "stick":
            assert np.max(np.abs(v[k])) < 1e-9
        elif modes[k] != "free":
            # sliding at the end (the total impulse of a toe that stopped and slid back lies
            # inside the cone; one that slid all through lies on its edge)
            assert abs(v[k, 1]) < 1e-9 and v[k, 0] * {"slip+": 1, "slip-": -1}[modes[k]] >= -1e-9
        else:
            assert v[k, 1] >= -1e-9
    if rows:
        assert abs(qd_plus[3]) < 1e-12


def test_impact_law_on_a_sliding_landing():
    """The locked robot (a rigid body) lands sliding backward: frictionless it keeps sliding
    and loses least; the more friction, the more it loses; with mu large the toe stops, with
    the rigid body's impulse -D^-1 v (D from its mass, inertia about G and the toe's lever)."""
    q, locks, _, _ = _locked()
    qd = np.zeros(12)
    qd[0], qd[1] = -2.0, -1.0
    toes = ("BL",)                      # (BR coincides with BL: a rigid body's second toe adds no row)
    out = {mu: FrictionContact(toes, mu).impact(ROBOT, q, qd, constraints=locks) for mu in (0.0, 0.3, 5.0)}
    (_, m0, i0, loss0), (_, m1, i1, loss1), (qd2, m2, i2, loss2) = out[0.0], out[0.3], out[5.0]
    assert m0[2] == m1[2] == "slip-" and m2[2] == "stick"
    assert 0 < loss0 < loss1 < loss2
    assert abs(i0[2, 0]) < 1e-12 and abs(i1[2, 0] - 0.3 * i1[2, 1]) < 1e-9
    assert np.max(np.abs(ROBOT.toe_velocities(q, qd2)[2])) < 1e-9
    G, P = ROBOT.com(q), ROBOT.toe_positions(q)[2]
    r, m = P - G, ROBOT.total_mass
    spin = np.zeros(12)
    spin[2] = 1.0
    spin[0:2] = (-(q[:2] - G)[1], (q[:2] - G)[0])
    inertia = float(ROBOT.momentum(q, spin)[2])
    D = np.array([[1 / m + r[1] ** 2 / inertia, -r[0] * r[1] / inertia],
                  [-r[0] * r[1] / inertia, 1 / m + r[0] ** 2 / inertia]])
    expected = -np.linalg.solve(D, ROBOT.toe_velocities(q, qd)[2])
    np.testing.assert_allclose(i2[2], expected, rtol=1e-9)
    assert 0.3 < expected[0] / expected[1] < 5.0       # the cone of mu = 5 holds it, that of 0.3 does not


# ------------------------------------------------------------------ runs
def test_a_dropped_robot_lands_with_frictional_impacts():
    q = STAND.copy()
    q[1] = 0.5 - ROBOT.toe_positions(STAND)[2, 1] + 0.05       # back toes 5 cm up
    qd = np.zeros(12)
    qd[0] = 0.5
    c = FrictionContact(("FL", "FR", "BL", "BR"), 0.6)
    run = ROBOT.simulate(q, qd, t_end=0.25, dt=2e-4, contact=c)
    tds = [e for e in run.contact_events if e.kind == "touchdown"]
    assert tds and tds[0].toe in ("BL", "BR")
    t_fall = math.sqrt(2 * 0.05 / ROBOT.g)                         # free fall onto the ground
    assert abs(tds[0].t - t_fall) < 1e-9
    for e in tds:
        assert e.impact_loss >= 0.0
        k = int(np.flatnonzero(run.t == e.t)[0])
        assert abs(ROBOT.toe_positions(run.q[k])[TOE(e.toe), 1]) < 1e-9    # on the ground at the event
    h = ROBOT.toe_positions(run.q).reshape(len(run), 4, 2)[:, :, 1]
    assert h.min() > -1e-6                                            # no toe sinks
    held = run.mode_codes > 0
    assert np.all(run.toe_forces[:, :, 1][held] >= -1e-6)            # the ground only pushes
    fx, fy = run.toe_forces[:, :, 0], run.toe_forces[:, :, 1]
    assert np.all(np.abs(fx) <= 0.6 * fy + 1e-6)                      # inside the cone
    assert np.all(fy[~held] == 0.0)
    assert "ContactTrajectory(" in repr(run) and "friction mu = 0.6" in repr(run)


def TOE(name):
    return flexspine.TOE_NAMES.index(name)


def test_liftoff_and_stick_events_sit_on_their_roots():
    q = on_ground(STAND)
    u = np.zeros(8)
    u[4], u[5] = -60.0, 80.0                                          # back legs push
    c = FrictionContact(("BL", "BR"), 2.0)
    run = ROBOT.simulate(q, np.zeros(12), t_end=0.3, dt=2e-4, torques=([0.0], [u]), contact=c)
    kinds = [e.kind for e in run.contact_events]
    assert kinds[0] == "start"
    for e in run.contact_events[1:]:
        k = int(np.flatnonzero(run.t == e.t)[0])
        f = run.toe_forces[k, TOE(e.toe)]
        if e.kind == "liftoff":
            assert abs(f[1]) < 1e-8 * max(1.0, np.abs(run.toe_forces).max())
        if e.kind == "slip":
            assert abs(abs(f[0]) - 2.0 * f[1]) < 1e-8 * max(1.0, np.abs(run.toe_forces).max())
        if e.kind == "stop":
            assert abs(ROBOT.toe_velocities(run.q[k], run.qd[k])[TOE(e.toe), 0]) < 1e-9


def test_simulate_many_takes_the_contact():
    q = on_ground(STAND)
    c = FrictionContact(("BL",), 0.3)
    runs = [dict(q0=q, qd0=np.zeros(12), t_end=0.02), dict(q0=q, qd0=np.zeros(12), t_end=0.03)]
    out = ROBOT.simulate_many(runs, dt=1e-3, contact=c)
    one = ROBOT.simulate(q, np.zeros(12), t_end=0.03, dt=1e-3, contact=c)
    assert [round(float(tr.t[-1]), 9) for tr in out] == [0.02, 0.03]
    np.testing.assert_array_equal(out[1].q, one.q)
    with pytest.raises(ValueError, match=r"runs\[1\]"):
        ROBOT.simulate_many([runs[0], dict(q0=q, t_end=0.1)], dt=1e-3, contact=c)
    limited = ROBOT.simulate_many(runs, dt=1e-3, contact=c, limits=ROBOT.limits)
    alone = ROBOT.simulate(q, np.zeros(12), t_end=0.03, dt=1e-3, contact=c, limits=ROBOT.limits)
    np.testing.assert_array_equal(limited[1].q, alone.q)
    np.testing.assert_array_equal(limited[1].u_demand, alone.u_demand)
    with pytest.raises(ValueError, match="sensitivities: a run with friction contact"):
        ROBOT.simulate(q, np.zeros(12), t_end=0.01, dt=1e-3, contact=c, sensitivities=True)


def test_energy_balance_of_a_slide():
    """Sliding toes dissipate mu lambda_n |v_t|: the energy lost equals that work."""
    q = on_ground(STAND)
    locks = [JointLock(i, float(q[i])) for i in range(3, 12)]
    qd = np.zeros(12)
    qd[0] = 1.0
    c = FrictionContact(("BL", "BR"), 0.3)
    run = ROBOT.simulate(q, qd, t_end=0.05, dt=1e-4, constraints=locks, contact=c)
    assert run.modes[1, 2] == "slip+"
    e = np.array([sum(ROBOT.energy(qq, vv)[:2]) for qq, vv in zip(run.q, run.qd)])
    v = ROBOT.toe_velocities(run.q, run.qd).reshape(len(run), 4, 2)
    p = np.sum(run.toe_forces[:, :, 0] * v[:, :, 0] + run.toe_forces[:, :, 1] * v[:, :, 1], axis=1)
    work = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(run.t)))
    assert work < -0.1
    assert abs((e[-1] - e[0]) - work) < 1e-6 * abs(work)
