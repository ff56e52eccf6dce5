"""The passive spine locked in the touch-down impacts (``impact_spine="locked"``, docs/stride.md
"The spine in the impacts") and the rigid trunk as the limit of a stiff passive spine
(docs/optimize.md, "The rigid limit").

Checked against what the option does not compute: the impact's rows after it (the spine at
rest, the toes at rest, the servos at their rates), Pythagoras in the mass matrix's metric
between the free and the locked impact of the same state (two M-orthogonal projections onto
nested affine sets), the rigid trunk's own impact at a straight spine at rest, central
differences of whole stride maps for the exact Jacobian, and the energy book's closure. The
rigid limit: the take-off's gap falls as 1.8 / k_s (1e-6 reached at k_s = 2e6); the stride's
does not without a damper (measured, with the locked impacts too: the undamped spring's
vibration), while with a spine damper of fixed damping ratio a stance and the whole stride do,
to first order (the stride's section state within 1e-6 at 3e8 N m/rad; its cost of transport
to half order). About 13 s of CPU.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import flexspine as fs
from flexspine import JointLock, JointTrajectory, ToeContact
from flexspine.optimize.rigid_limit import SOLVERS, rigid_limit_gap, rigid_limit_order, rigid_limit_stiffness
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride, stride_map
from flexspine.stride.jacobian import stride_jacobian, stride_state_jacobian
from flexspine.stride.map import IMPACT_SPINE, _impact, _Spine

ROBOT = fs.Robot.bqr3()
STIFF = fs.Robot.bqr3(k_s=1000.0)
# the hand-made stride of stride_map's example ("hermite" swing law); a stiff spring keeps it feasible
HAND_Z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
HAND_P = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
                      -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)


def _richardson(f, x, step):
    """Central differences of f at relative steps h and h / 2, Richardson-extrapolated."""
    x = np.asarray(x, dtype=float)
    C = []
    for s in (step, 0.5 * step):
        cols = []
        for j in range(len(x)):
            h = s * max(1.0, abs(x[j]))
            a, b = x.copy(), x.copy()
            a[j] += h
            b[j] -= h
            cols.append((f(a) - f(b)) / (2.0 * h))
        C.append(np.stack(cols, axis=1))
    return (4.0 * C[1] - C[0]) / 3.0


# ----------------------------------------------------------------------------- the locked impact
def test_the_locked_impact_stops_the_spine_and_the_book_closes():
    """Both touch-downs leave the spine at rest relative to the trunk, the arriving toes at rest
    and the servos at their rates; E+ - E- = W_toe + W_servo + W_spine per impact, and the
    stride's book closes with the spine's share in the impact loss."""
    z1, rec = stride_map(STIFF, HAND_Z, HAND_P, spine="passive", impact_spine="locked")
    assert z1.dphi_S == 0.0 or abs(z1.dphi_S) < 1e-13          # the section's spine rate is the lock's
    for im in rec.impacts:
        assert abs(im.qd_plus[3]) < 1e-13 and abs(im.qd_minus[3]) > 0.1       # it moved before
        toes = (0, 1) if im.pair == "front" else (2, 3)
        v = np.asarray(STIFF.toe_velocities(im.q, im.qd_plus))[list(toes)]
        assert np.max(np.abs(v)) < 1e-12
        swing = (8, 9, 10, 11) if im.pair == "front" else (4, 5, 6, 7)
        assert np.allclose(im.qd_plus[list(swing)], im.qd_minus[list(swing)], rtol=0, atol=1e-12)
        assert im.energy_change == pytest.approx(im.toe_work + im.servo_work + im.spine_work, abs=1e-9)
        assert im.spine_work != 0.0
    book = rec.energy
    assert book.impact_spine_loss == pytest.approx(sum(im.spine_work for im in rec.impacts), abs=1e-12)
    assert book.impact_loss == pytest.approx(sum(im.toe_work + im.spine_work for im in rec.impacts), abs=1e-12)
    assert abs(book.residual) < 1e-7 * book.scale      # measured 1.6e-5 J of 1.3e3 J (RK4 at 5e-4 s)


def test_the_locked_impact_is_the_free_one_projected_once_more():
    """At the same state before the impact, the locked impact is the free one's result projected
    once more, onto the spine's lock (the locked set lies inside the free one: two M-orthogonal
    projections, so ``|qd- - qd+_l|_M^2 = |qd- - qd+_f|_M^2 + |qd+_f - qd+_l|_M^2``, Pythagoras in
    the metric of M); at a straight spine at rest it is the rigid trunk's impact to the bit."""
    _, rec = stride_map(STIFF, HAND_Z, HAND_P, spine="passive")
    imp = rec.impacts[0]
    q, qd = imp.q, imp.qd_minus
    path = [_Servos(imp)]
    free = _impact(STIFF, "front", imp.t, q, qd, path, _Spine("passive"))
    locked = _impact(STIFF, "front", imp.t, q, qd, path, _Spine("passive"), locked=True)
    assert np.array_equal(free.qd_plus, imp.qd_plus)
    M = np.asarray(STIFF.mass_matrix(q))

    def dist(a, b):
        return float((a - b) @ M @ (a - b))
    assert dist(qd, locked.qd_plus) == pytest.approx(dist(qd, free.qd_plus) + dist(free.qd_plus, locked.qd_plus),
                                                     rel=1e-9)
    assert dist(free.qd_plus, locked.qd_plus) > 1e-2 * dist(qd, free.qd_plus)
    P = np.asarray(STIFF.toe_positions(q))
    rows = [ToeContact(n, point=(float(P[i, 0]), 0.0)) for i, n in enumerate(("FL", "FR"))]
    rows += path[0].rows(0.0) + [JointLock("phi_S", angle=float(q[3]))]
    again = STIFF.impact(q, free.qd_plus, rows)
    assert np.allclose(again, locked.qd_plus, rtol=0, atol=1e-12)
    # a straight spine at rest: the rigid trunk's rows exactly
    q0, qd0 = q.copy(), qd.copy()
    q0[3], qd0[3] = 0.0, 0.0
    q0[1] -= float(np.min(np.asarray(STIFF.toe_positions(q0))[:2, 1]))      # the front toes on the ground
    rigid = _impact(STIFF, "front", imp.t, q0, qd0, path, _Spine("rigid"))
    lock0 = _impact(STIFF, "front", imp.t, q0, qd0, path, _Spine("passive"), locked=True)
    assert np.array_equal(rigid.qd_plus, lock0.qd_plus)
    assert lock0.spine_work == 0.0 and lock0.toe_work == pytest.approx(rigid.toe_work, abs=1e-12)


class _Servos:
    """The back legs' swing rows of the front touch-down as the map's impact takes them (local
    time 0 at the impact): each joint on the line of its angle and rate there."""

    dofs = (8, 9, 10, 11)

    def __init__(self, im):
        self._rows = [JointTrajectory.table(j, [-1.0, 1.0], [im.q[j] - im.qd_minus[j], im.q[j] + im.qd_minus[j]],
                                            [im.qd_minus[j], im.qd_minus[j]]) for j in self.dofs]

    def rows(self, t):
        return self._rows


def test_the_default_is_the_free_impact():
    """``impact_spine`` defaults to "free": the same stride to the bit, no spine share in the book."""
    z_d, rec_d = stride_map(STIFF, HAND_Z, HAND_P, spine="passive")
    z_f, rec_f = stride_map(STIFF, HAND_Z, HAND_P, spine="passive", impact_spine="free")
    assert np.array_equal(z_d.to_vector(), z_f.to_vector())
    assert rec_d.energy.impact_spine_loss == 0.0 and all(im.spine_work == 0.0 for im in rec_d.impacts)
    assert StrideMap(STIFF).impact_spine == "free"
    # a rigid spine's impacts are the same under both
    z_r, _ = stride_map(ROBOT, HAND_Z, HAND_P, spine="rigid")
    z_l, _ = stride_map(ROBOT, HAND_Z, HAND_P, spine="rigid", impact_spine="locked")
    assert np.array_equal(z_r.to_vector(), z_l.to_vector())


# ----------------------------------------------------------------------------- the exact Jacobian
def test_the_locked_impact_exact_jacobian_matches_central_differences():
    """dP/dz and the parameter columns of the locked-impact map against Richardson-extrapolated
    central differences of whole maps (relative steps 1e-6 / 5e-7 in z, 1e-4 / 5e-5 in p), each
    block to 1e-6 (measured 1.2e-9 .. 1.6e-8 for dP/dz); the spine-rate row of dP/dz is zero to round-off."""
    m = StrideMap(STIFF, spine="passive", impact_spine="locked")
    m.book = False
    z, p = m.vector(HAND_Z), HAND_P.to_vector()
    P, A = stride_state_jacobian(m, z, p)
    assert np.array_equal(P, m(z, p))
    C = _richardson(lambda v: m(v, p), z, 1e-6)
    ang = [k for k, f in enumerate(m.fields) if not f.startswith("d")]
    rat = [k for k, f in enumerate(m.fields) if f.startswith("d")]
    for r in (ang, rat):
        for c in (ang, rat):
            ref = C[np.ix_(r, c)]
            assert np.linalg.norm(A[np.ix_(r, c)] - ref) <= 1e-6 * np.linalg.norm(ref)
    assert np.max(np.abs(A[m.fields.index("dphi_S")])) < 1e-11        # the lock's row: round-off
    names = ("back_impulse_y", "front_duration", "a_hB_td")
    _, B = stride_jacobian(m, z, p, parameters=names)
    cols = [StrideParams.FIELDS.index(n) for n in names]

    def shifted(v):
        q = p.copy()
        q[cols] = v
        return m(z, q)
    Cp = _richardson(shifted, p[cols], 1e-4)
    for r in (ang, rat):
        ref = Cp[r]
        assert np.linalg.norm(B[np.ix_(r, cols)] - ref) <= 1e-6 * np.linalg.norm(ref)


# ----------------------------------------------------------------------------- the rigid limit
@pytest.fixture(scope="module")
def orbit():
    return find_periodic_stride(ROBOT, 3.5)


def test_the_stride_rigid_limit_with_locked_impacts(orbit):
    """At the 3.5 m/s rigid orbit's parameters (RK4 at its 5e-4 s): the locked-impact passive orbit
    at k_s = 3e4 (from the rigid orbit) has the section's spine at rest and a bend below 2e-3 rad,
    its energy book closes with the spine's impact loss in it, and its gaps to the rigid orbit are
    not a 1e-6 limit (measured: state gap 0.041, cost-of-transport gap 6.1e-3; over 1e4..8e5 they
    scatter by a factor 10 about k_s^-0.45 and k_s^-0.11: the spring's undamped vibration,
    docs/optimize.md "The rigid limit")."""
    rows = rigid_limit_gap(ROBOT, orbit, [3e4])
    row = rows[0]
    assert row["cot_rigid"] == pytest.approx(orbit.record.energy.cost_of_transport, rel=1e-8)
    assert "error" not in row
    assert abs(row["dphi_s0"]) < 1e-12 and abs(row["phi_s0"]) < 2e-3
    assert row["spine_loss"] < 0.0 and abs(row["residual"]) < 1e-4      # of a ~1e3 J book
    assert row["state_gap"] == pytest.approx(0.041, rel=0.05) and row["cot_gap"] == pytest.approx(6.1e-3, rel=0.1)


def test_the_stride_rigid_limit_is_half_order_in_the_vibration(orbit):
    """One stride from the rigid section at the same parameters (RK4 at 1e-4 s): the spine, straight
    and at rest at the section, vibrates in the back stance (before any impact) with a largest
    rate falling no faster than about k_s^(-1/2) (the jump of the static load on an undamped
    spring: rate amplitude ~ Delta tau / sqrt(k_s J)), while the spring torque -k_s phi_S stays
    tens of N m from the rigid trunk's lock torque whatever k_s (measured 0.220 and 0.062 rad/s,
    21.5 and 19.7 N m at 1e5 and 8e5): the stride's torques and positive work do not tend to
    the rigid ones."""
    opts = {k: v for k, v in orbit.map_options.items() if k not in ("spine", "dt")}
    rig = StrideMap(ROBOT, spine="rigid", dt=1e-4, **opts)
    p = orbit.params.to_vector()
    rig(rig.vector(orbit.state), p)
    lock = rig.last_record.phase("back_stance")
    full = np.zeros(12)
    full[[SectionState.FIELDS.index(n) for n in rig.fields]] = rig.vector(orbit.state)
    rate, off = [], []
    for k in (1e5, 8e5):
        m = StrideMap(ROBOT.replace(k_s=k), spine="passive", dt=1e-4, impact_spine="locked", **opts)
        m(full, p)
        st = m.last_record.phase("back_stance")
        rate.append(float(np.max(np.abs(st.qd[:, 3]))))
        off.append(float(np.max(np.abs(-k * st.q[:, 3] - np.interp(st.t, lock.t, lock.torques[:, 8])))))
    order = math.log(rate[0] / rate[1]) / math.log(8.0)
    assert 0.45 < order < 0.75, order              # measured 0.61
    assert off[1] > 10.0 and off[1] > 0.5 * off[0], off      # the spring torque's error does not vanish


def test_a_spine_damper_gives_the_first_order_limit_in_a_stance(orbit, monkeypatch):
    """What the stride lacks, shown on its back stance (the one phase whose runs take a torque law:
    the core's toe-force drive with a spine servo of k_p = 0, a damper): from the rigid section,
    with a damper of fixed damping ratio (c = 2 zeta sqrt(k_s J), zeta = 0.5, J = 0.1 kg m^2) the
    stance's end state approaches the rigid stance's as 1 / k_s (measured 5.41e-3 and 1.40e-3 at
    2e5 and 8e5, order 0.97); undamped, it does not (4.70e-2 and 2.98e-2, the vibration's phase)."""
    import flexspine.stance as stance_module
    from flexspine.stance import Servo
    from flexspine.stride.map import _Reach, _retraction_rate, _stance

    pp, z = orbit.params, orbit.state
    original = stance_module.stance_drive

    def back_stance(robot, spine, c):
        q0, qd0 = z.to_q(robot)
        td = (pp.a_hF_td, pp.a_kF_td)
        reach = _Reach("front", 0.0, q0, qd0, td, pp.front_swing_time,
                       _retraction_rate(robot, "front", q0, qd0, td, pp.back_impulse_x, 1.0))

        def damped(*args, **kw):
            return original(*args, **{**kw, "servos": list(kw.get("servos", ())) + [Servo.hold("phi_S", 0.0, 0.0, c)]})
        monkeypatch.setattr(stance_module, "stance_drive", damped if c > 0.0 else original)
        seg, _ = _stance(robot, "back", 0.0, q0, qd0, pp.back_duration, np.array([pp.back_impulse_x, pp.back_impulse_y]),
                         0.5 / pp.back_duration, "proportional", reach, _Spine(spine), 1e-4)
        return np.concatenate([np.delete(seg.last.q[-1], 3), np.delete(seg.last.qd[-1], 3)])

    rigid = back_stance(ROBOT, "rigid", 0.0)
    gaps = {}
    for zeta in (0.0, 0.5):
        gaps[zeta] = [float(np.max(np.abs(back_stance(ROBOT.replace(k_s=k), "passive", 2 * zeta * math.sqrt(k * 0.1))
                                          - rigid))) for k in (2e5, 8e5)]
    order = math.log(gaps[0.5][0] / gaps[0.5][1]) / math.log(4.0)
    assert 0.9 < order < 1.1, gaps
    assert gaps[0.5][1] < 2e-3 and gaps[0.0][1] > 10.0 * gaps[0.5][1], gaps


def test_the_damped_stride_reaches_the_rigid_trunk_to_1e_6(orbit):
    """With the locked impacts and a spine damper at damping ratio 1 (``c_s = 2 sqrt(k_s J)``,
    J = 0.1 kg m^2), the passive orbit at the 3.5 m/s rigid orbit's parameters (RK4 at 5e-6 s for
    both, the core's bound ``h omega <= 0.25`` allowing 5.2e-6 s at 3e8 N m/rad; every orbit to
    ``|P(z) - z| <= 1e-11`` by the chord iteration) approaches the rigid one to first order in
    1 / k_s: section state gap 2.00e-6 and 6.67e-7 at 1e8 and 3e8 (order 0.999, ~200 / k_s; the
    same to 4-5 digits at 4e-6 .. 7.2e-6 s, docs/damper.md "The stride's rigid limit"), within 1e-6 at
    3e8; the net actuator work's first order too (3.09e-6, 1.02e-6), the cost of transport's
    half order (1.27e-4, 7.41e-5: ``max(P, 0)`` where a jump of the load changes the power's
    sign, smeared over 1 / omega). The section's spine is at rest and bent by its static
    deflection ``-tau_L / k_s``, tau_L the rigid trunk's lock torque at the back touch-down
    (-3.2431 N m; measured 3.2410 and 3.2419 / k_s, 6e-4 and 3e-4 off), the books close with
    the damper's work in them."""
    rows = rigid_limit_gap(ROBOT, orbit, [1e8, 3e8], dt=5e-6, zeta=1.0, solver="chord")
    tau_td = float(orbit.record.phase("flight_b").torques[-1, 8])      # -3.243 N m
    assert all("error" not in r for r in rows), rows
    n, C = rigid_limit_order(rows)
    assert 0.97 < n < 1.03 and 150.0 < C < 250.0, (n, C)
    assert rows[1]["state_gap"] <= 1e-6 < rows[0]["state_gap"]
    assert rigid_limit_stiffness(rows) == 3e8 and rigid_limit_stiffness(rows, tol=1e-7) is None
    n_w, _ = rigid_limit_order(rows, "work_gap")
    n_c, _ = rigid_limit_order(rows, "cot_gap")
    assert 0.9 < n_w < 1.1 and 0.4 < n_c < 0.6, (n_w, n_c)
    assert rows[1]["work_gap"] < 2e-6 and rows[1]["cot_gap"] > 10.0 * rows[1]["state_gap"]
    for r in rows:
        assert r["dt"] == 5e-6 and r["c_s"] == pytest.approx(2.0 * math.sqrt(0.1 * r["k_s"]), rel=1e-12)
        # the bend is the spring carrying the rigid lock torque at the back touch-down: phi = -tau_L / k_s
        assert abs(r["dphi_s0"]) < 1e-12 and r["phi_s0"] * r["k_s"] == pytest.approx(-tau_td, rel=2e-3)
        assert r["damping"] < 0.0 and abs(r["residual"]) < 1e-6        # of a ~1e3 J book
        # the rigid orbit re-solved at 5e-6 s: its cost of transport 3.4e-5 from the one at 5e-4 s
        assert r["cot_rigid"] == pytest.approx(orbit.record.energy.cost_of_transport, rel=1e-4)


def test_the_damped_stride_gap_is_a_static_deflection_and_a_transient(orbit):
    """Where the damped stride's gap comes from (docs/damper.md, "Where the gap comes from"): one
    stride from the rigid section (the spine straight and at rest), zeta = 1, locked impacts, at
    k_s = 1e6 and 1e7 (RK4 at 7e-5 and 2.2e-5 s, the rigid stride at the same step): the first
    three phases' end states differ from the rigid ones by the static deflection's share, a
    factor 10 per decade (measured 9.76 .. 9.94); the spine's rate before the front touch-down is
    the quasi-static ``-tau_L' / k_s`` (about -220 / k_s, tau_L the rigid trunk's lock torque,
    its rate from the rigid stride's last two samples of flight A; measured 0.985 and 0.995 of
    it); before the back touch-down, 1.9 ms after a jump of the lock
    torque, it is a transient's, falling faster than any first order (by 52, less its
    quasi-static ``33 / k_s``: measured 52.2)."""
    opts = {k: v for k, v in orbit.map_options.items() if k not in ("spine", "dt")}
    p = orbit.params.to_vector()
    keep = [i for i in range(12) if i not in (0, 3)]
    ends, front, back = [], [], []
    for k, h in ((1e6, 7e-5), (1e7, 2.2e-5)):
        rig = StrideMap(ROBOT, spine="rigid", dt=h, **opts)
        z = rig.vector(orbit.state)
        rig(z, p)
        full = np.zeros(12)
        full[[SectionState.FIELDS.index(n) for n in rig.fields]] = z
        m = StrideMap(ROBOT.replace(k_s=k, c_s=2.0 * math.sqrt(0.1 * k)), spine="passive", dt=h,
                      impact_spine="locked", **opts)
        m(full, p)
        ends.append([max(float(np.max(np.abs(a.q[-1][keep] - b.q[-1][keep]))),
                         float(np.max(np.abs(a.qd[-1][keep] - b.qd[-1][keep]))))
                     for a, b in zip(rig.last_record.phases[:3], m.last_record.phases[:3])])
        fa = rig.last_record.phase("flight_a")            # the lock torque's rate before the front touch-down
        rate = (fa.torques[-1, 8] - fa.torques[-2, 8]) / (fa.t[-1] - fa.t[-2])
        front.append(m.last_record.impacts[0].qd_minus[3] * k / -rate)
        back.append(m.last_record.impacts[1].qd_minus[3] - 33.0 / k)
    for a, b in zip(*ends):
        assert 9.0 < a / b < 11.0, ends
    assert all(abs(f - 1.0) < 0.03 for f in front), front
    assert abs(back[0] / back[1]) > 30.0, back


def test_the_takeoff_reaches_the_rigid_trunk_to_1e_6():
    """The take-off's passive flight distance at the same motion variables is within 1e-6 m of
    the rigid one's from k_s = 2e6 N m/rad on, and the gap falls as 1.8 / k_s (measured 9.0e-7 at
    2e6, 1.8e-7 at 1e7): the take-off has no impact and a smooth load."""
    pytest.importorskip("casadi")
    sys.path.insert(0, str(Path(__file__).parent))
    from test_optimize import _touchdown  # noqa: E402

    from flexspine.optimize import TakeoffProblem

    td = _touchdown()
    x = np.array([3.0, 1.4, 0.2284, 0.4596, 0.1777])
    rigid = TakeoffProblem(ROBOT, td, design="rigid", steps=6000).evaluate(x).value
    gaps = [abs(TakeoffProblem(ROBOT, td, design="passive", k_s=k, steps=6000).evaluate(np.r_[x, 0.0]).value - rigid)
            for k in (2e6, 1e7)]
    assert gaps[0] <= 1e-6 and gaps[1] <= 2.5e-7
    assert 1.6 < gaps[0] * 2e6 < 2.0 and 1.6 < gaps[1] * 1e7 < 2.0


def test_find_periodic_stride_takes_the_locked_impacts(orbit):
    """A passive orbit with locked impacts at 3.5 m/s (k_s = 3e4, from the rigid orbit, the exact
    Jacobian): periodic to tol, the section's spine at rest, the option carried in its
    ``map_options`` (the map rebuilt from them repeats it), the spine's share in its book."""
    o = find_periodic_stride(ROBOT.replace(k_s=3e4), 3.5, spine="passive", guess=(orbit.state, orbit.params),
                             impact_spine="locked", jacobian="exact")
    assert o.residual <= o.tol and abs(o.state.dphi_S) < 1e-13 and o.impact_spine == "locked"
    assert o.map_options["impact_spine"] == "locked"
    m = StrideMap(ROBOT.replace(k_s=3e4), **o.map_options)
    z = m.vector(o.state)
    assert np.max(np.abs(m(z, o.params.to_vector()) - z)) < 1e-9
    assert o.record.energy.impact_spine_loss < 0.0 and abs(o.record.energy.residual) < 1e-7 * o.record.energy.scale
    assert "impact_spine" not in orbit.map_options          # the default is not written


# ----------------------------------------------------------------------------- bad input
def test_bad_impact_spine_is_refused_naming_it(orbit):
    for bad in ("held", "LOCKED", None, 1):
        with pytest.raises(ValueError, match=r"impact_spine must be one of \('free', 'locked'\)"):
            StrideMap(STIFF, impact_spine=bad)
        with pytest.raises(ValueError, match="impact_spine must be one of"):
            stride_map(STIFF, HAND_Z, HAND_P, impact_spine=bad)
    law = JointTrajectory.harmonic("phi_S", amplitude=0.05, omega=2 * math.pi / 0.7, phase=-math.pi / 2)
    with pytest.raises(ValueError, match="impact_spine='locked' is an option of a passive"):
        StrideMap(ROBOT, spine=law, impact_spine="locked")
    with pytest.raises(ValueError, match="impact_spine must be one of"):
        find_periodic_stride(ROBOT, 3.5, spine="passive", impact_spine="stopped")
    assert IMPACT_SPINE == ("free", "locked")
    with pytest.raises(ValueError, match="k_s must be"):
        rigid_limit_gap(ROBOT, orbit, [1e4, -1.0])
    with pytest.raises(ValueError, match="k_s must be"):
        rigid_limit_gap(ROBOT, orbit, [])
    with pytest.raises(ValueError, match="impact_spine must be one of"):
        rigid_limit_gap(ROBOT, orbit, [1e4], impact_spine="held")
    with pytest.raises(ValueError, match="dt must be"):
        rigid_limit_gap(ROBOT, orbit, [1e4], dt=1.0)
    with pytest.raises(ValueError, match="orbit must be a rigid PeriodicStride"):
        rigid_limit_gap(ROBOT, (orbit.state, orbit.params), [1e4])
    with pytest.raises(ValueError, match="dt must be None, a number .* or one such number per k_s"):
        rigid_limit_gap(ROBOT, orbit, [1e4, 2e4], dt=[1e-4])
    with pytest.raises(ValueError, match="dt must be"):
        rigid_limit_gap(ROBOT, orbit, [1e4], dt=[0.0])
    for bad in (0.0, -1.0, math.nan, True, "1"):
        with pytest.raises(ValueError, match="zeta must be None or a positive finite damping ratio"):
            rigid_limit_gap(ROBOT, orbit, [1e4], zeta=bad)
    with pytest.raises(ValueError, match=r"solver must be one of \('newton', 'chord'\)"):
        rigid_limit_gap(ROBOT, orbit, [1e4], solver="broyden")
    assert SOLVERS == ("newton", "chord")
    for bad in (0.0, -1e-6, math.inf, True):
        with pytest.raises(ValueError, match="tol must be a positive finite gap"):
            rigid_limit_stiffness([{"k_s": 1e4, "state_gap": 1e-3}], tol=bad)
    with pytest.raises(ValueError, match="at least one row"):
        rigid_limit_stiffness([])
    with pytest.raises(ValueError, match="key must be"):
        rigid_limit_stiffness([{"k_s": 1e4, "state_gap": 1e-3}], key="gap")
    assert rigid_limit_stiffness([{"k_s": 1e4, "state_gap": 1e-7}, {"k_s": 2e4, "state_gap": math.nan}]) is None
    with pytest.raises(ValueError, match="at least two rows"):
        rigid_limit_order([{"k_s": 1e4, "state_gap": math.nan}, {"k_s": 2e4, "state_gap": 1e-3}])
    with pytest.raises(ValueError, match="key must be"):
        rigid_limit_order([], key="gap")
