"""The consistent take-off's passive spine against its joint stops, and the energy book of a run with impacts.

* the "same legs, passive" row ends at the stop: every joint within its range;
* its energy book closes with each stop's kinetic-energy loss booked as its own line
  (``W_impacts``), the loss checked against Carnot's theorem for a plastic impact,
  T(qd-) - T(qd+) = 1/2 (qd- - qd+)^T M(q) (qd- - qd+), and the residual converging with
  the step;
* the rigid and eq.-22 rows are those of a run without stops, their books those of a
  smooth phase, bit for bit.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

import flexspine
from flexspine.numerics.integrals import cumulative_integral_rows
from flexspine.paper import rigid_flight, table5
from flexspine.paper.energy import full_model_energy, impact_samples, piecewise_integral_rows, table_work
from flexspine.paper.spine import flexible_start, spine_motion
from flexspine.studies.consistent import consistent_method, consistent_methods, rigid_consistent_plan

ANGLES = (-15.0, -55.0)


@lru_cache(maxsize=None)
def _rows(phi_deg: float, dt: float = 1e-3):
    robot = flexspine.Robot.bqr3()
    case = table5()[0]
    plan = rigid_consistent_plan(case, robot=robot, dt=dt)
    rf = rigid_flight(case, robot)
    out = consistent_methods(case, rf, math.radians(phi_deg), plan, robot=robot, dt=dt)
    return robot, case, plan, rf, out


@pytest.mark.parametrize("phi_deg", ANGLES)
def test_the_passive_row_ends_at_its_stop(phi_deg):
    robot, _, _, _, out = _rows(phi_deg)
    passive = out[2]
    assert passive.method == "consistent_same_legs_passive"
    lim = robot.limits
    q = passive.takeoff.q
    lo, hi = np.asarray(lim.lo, dtype=float), np.asarray(lim.hi, dtype=float)
    joints = list(range(3, 12))
    # every joint in its range over the whole take-off (the stop holds it at the end, to round-off)
    assert np.all(q[:, joints] >= lo[None, :] - 1e-9), np.degrees(q[:, joints].min(axis=0))
    assert np.all(q[:, joints] <= hi[None, :] + 1e-9), np.degrees(q[:, joints].max(axis=0))
    s = passive.summary
    assert s["spine_min_deg"] >= math.degrees(lo[0]) - 1e-6 and abs(s["spine_min_deg"] + 60.0) < 1e-6
    assert s["stop_count"] >= 1 and s["stop_events"].startswith("phi_S lo (-60 deg) at ")
    assert s["stop_impact_loss"] > 50.0
    # still outside the model's validity (no lift-off): marked, with its reason, never valid
    assert s["feasible"] is False and "no lift-off" in s["infeasible_reason"]


@pytest.mark.parametrize("phi_deg", ANGLES)
def test_the_energy_book_closes_with_the_stop_loss_booked(phi_deg):
    robot, case, plan, rf, out = _rows(phi_deg)
    passive = out[2]
    run = passive.detail
    world = run.robot
    e = passive.takeoff.energy
    assert "work_impacts" in e.in_balance
    # one booked jump per repeated time of the grid; the impacts' losses are the stops' own
    breaks = impact_samples(e.t)
    assert len(e.impacts) == len(breaks) >= 1
    booked = {round(t, 12): loss for t, loss in e.impacts}
    for st in run.stops:
        assert abs(booked[round(st.t_start, 12)] - st.impact_loss) <= 1e-9 * st.impact_loss + 1e-12
    # Carnot's theorem for each plastic impact (q does not jump): the loss is the kinetic energy of the jump
    q, qd = passive.takeoff.q, passive.takeoff.qd
    for (t_k, loss), k in zip(e.impacts, breaks):
        assert np.max(np.abs(q[k + 1] - q[k])) < 1e-12
        dv = qd[k] - qd[k + 1]
        carnot = 0.5 * float(dv @ np.asarray(world.mass_matrix(q[k]), dtype=float) @ dv)
        assert abs(loss - carnot) <= 1e-9 * max(1.0, abs(carnot)), (t_k, loss, carnot)
    assert abs(e.impact_loss - sum(st.impact_loss for st in run.stops)) < 1e-9 * e.impact_loss
    assert abs(float(e.work_impacts[-1]) + e.impact_loss) < 1e-9 * e.impact_loss
    # the book closes: |residual| / E(touch-down) below 2e-5 at dt = 1e-3 (measured 3.9e-6 and 4.6e-6) ...
    rel = float(np.max(np.abs(e.residual))) / float(e.total[0])
    assert rel < 2e-5, rel
    # ... where, without the impact line, the stop's whole loss would be missing
    unbooked = e.total - e.reference - (e.work_torques + e.work_constraints)
    assert abs(float(unbooked[-1]) + e.impact_loss) < 1e-3 * e.impact_loss
    # the flight carries the take-off's books: its impact line is the take-off's, its balance closes
    fe = passive.flight.energy
    assert np.all(fe.work_impacts == e.work_impacts[-1])
    assert float(np.max(np.abs(fe.residual))) < 1e-8 * float(e.total[0])
    # the residual is the integration's: halving the step shrinks it (measured 3.6x and 6.6x)
    _, _, _, _, fine = _rows(phi_deg, 5e-4)
    rel_fine = float(np.max(np.abs(fine[2].takeoff.energy.residual))) / float(e.total[0])
    assert rel_fine < rel / 2.5, (rel, rel_fine)


def test_the_work_of_a_torque_table_is_exact_across_its_knots():
    # qd a cubic in t on every joint, u linear between knots that fall inside the sample intervals, and an
    # impact (a repeated time) where qd jumps: W is the exact integral, by numpy's polynomial algebra
    P = np.polynomial.Polynomial
    rng = np.random.default_rng(3)
    t = np.concatenate([np.linspace(0.0, 0.45, 7), np.linspace(0.45, 1.0, 9)])
    knots = np.array([0.0, 0.13, 0.37, 0.52, 0.81, 1.0])
    values = rng.normal(size=(knots.size, 8))
    before = [P(rng.normal(size=4)) for _ in range(8)]
    after = [P(rng.normal(size=4)) for _ in range(8)]
    qd, qdd = np.zeros((t.size, 12)), np.zeros((t.size, 12))
    for j in range(8):
        law = [before[j] if k < 7 else after[j] for k in range(t.size)]
        qd[:, 4 + j] = [p(x) for p, x in zip(law, t)]
        qdd[:, 4 + j] = [p.deriv()(x) for p, x in zip(law, t)]
    w = table_work(t, qd, qdd, knots, values)
    exact = 0.0
    for a, b in zip(knots[:-1], knots[1:]):
        for j in range(8):
            u = P.fit([a, b], values[[np.searchsorted(knots, a), np.searchsorted(knots, b)], j], 1).convert()
            for lo, hi, law in ((a, min(b, 0.45), before[j]), (max(a, 0.45), b, after[j])):
                if hi > lo:
                    F = (u * law).integ()
                    exact += F(hi) - F(lo)
    assert abs(w[-1] - exact) < 1e-12 * max(1.0, abs(exact)), (w[-1], exact)
    assert w[6] == w[7]                                 # the impact takes no time
    with pytest.raises(ValueError, match="torque table"):
        table_work(t, qd, qdd, knots[::-1], values)


def test_a_jump_in_the_power_is_integrated_piece_by_piece():
    # a power that jumps at a repeated time: each piece exact for cubics, nothing spans the jump
    t = np.concatenate([np.linspace(0.0, 0.4, 9), np.linspace(0.4, 1.0, 13)])
    y = np.where(np.arange(t.size) < 9, t ** 3, 2.0 - t ** 2)[None]
    out = piecewise_integral_rows(t, y, impact_samples(t))
    exact = 0.4 ** 4 / 4 + 2.0 * 0.6 - (1.0 - 0.4 ** 3) / 3
    assert abs(out[0, -1] - exact) < 1e-14
    assert out[0, 8] == out[0, 9]                      # the impact takes no time
    with pytest.raises(ValueError, match="must not decrease"):
        impact_samples(np.array([0.0, 0.2, 0.1]))


@pytest.mark.parametrize("phi_deg", ANGLES)
def test_the_rigid_and_actuated_rows_are_those_without_stops(phi_deg):
    robot, case, plan, rf, out = _rows(phi_deg)
    rigid = consistent_methods(case, rf, None, plan, robot=robot, dt=1e-3)[0]
    start = flexible_start(rf, math.radians(phi_deg), robot=robot)
    motion = spine_motion(case, start.phi_s0, robot=robot)
    world = robot.replace(k_s=motion.k_s)
    direct = consistent_method("consistent_same_legs",
                               flexspine.open_loop_takeoff(plan, robot=world, q0=start.q, qd0=start.qd, spine=motion),
                               m0=robot.m0, g=robot.g)
    for res, ref in ((out[1], direct),):
        assert res.summary.as_dict() == ref.summary.as_dict()
        for ph, rp in ((res.takeoff, ref.takeoff), (res.flight, ref.flight)):
            for k, v in ph.energy.as_columns().items():
                assert np.array_equal(v, rp.energy.as_columns()[k]), k
    for res in (rigid, out[0], out[1]):
        for ph in (res.takeoff, res.flight):
            e = ph.energy
            assert e.in_balance == ("work_torques", "work_constraints") and e.impacts == ()
            assert not np.any(e.work_impacts)
        assert "stop_count" not in res.summary and "stop_events" not in res.summary
    # a smooth phase's book is the plain fourth-order one: the cumulative integral of the powers, bit for bit
    tk = out[1].takeoff
    e = tk.energy
    assert impact_samples(e.t).size == 0
    again = full_model_energy(out[1].detail.robot, tk.t, tk.q, tk.qd, tk.u, tk.multipliers,
                              [("toe", (2, 0)), ("toe", (2, 1)), ("toe", (3, 0)), ("toe", (3, 1))]
                              + [("joint", i) for i in range(4, 8)] + [("joint", 3)])
    assert np.array_equal(again.residual, e.residual)
    power_u = np.einsum("ij,ij->i", tk.u, tk.qd[:, 4:])
    assert np.array_equal(cumulative_integral_rows(tk.t, power_u[None])[0], e.work_torques)


def test_a_start_beyond_the_stop_runs_without_stops_and_is_named_infeasible():
    # phi_s0 = -65 deg lies beyond the spine's -60 deg end: no stop to run against; the case keeps its rows,
    # the passive one without stops, and the range check names what it leaves
    from flexspine.feasibility import check_feasibility

    robot, case, plan, rf, _ = _rows(-15.0)
    out = consistent_methods(case, rf, math.radians(-65.0), plan, robot=robot, dt=1e-3)
    passive = out[2]
    assert [r.method for r in out] == ["consistent_same_com", "consistent_same_legs", "consistent_same_legs_passive"]
    assert passive.detail.stops == () and "stop_count" not in passive.summary
    assert "work_impacts" not in passive.takeoff.energy.in_balance
    assert check_feasibility(passive.detail.robot, passive.detail).of_kind("joint_range")
