"""The stride optimum's check of its samples against the limits its aggregate rows keep
(flexspine.optimize.stride: ``PEAK_RHO``, ``_row_peaks``, ``_tighten_sampled_peaks``; docs/optimize.md, "Rows").

The Kreisselmeier-Steinhauser aggregate is normalised by one RK4 step, so a peak narrower than a
step lies above its aggregate: an optimum can keep every row and still ask a motor for more than
its envelope at a few samples. These tests show the shortfall on a known signal, that the peak
rows are the samples' maximum, and that the re-solve lowers exactly the rows that break.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

import flexspine
import flexspine.optimize.stride as st
from flexspine.optimize.nlp import NLPSolution
from flexspine.optimize.stride import PEAK_RHO, TIGHTEN_MARGIN, StrideProblem, _trapezoid_weights, ks_aggregate
from flexspine.stride.periodic import find_periodic_stride
from flexspine.stride.state import StrideParams

pytest.importorskip("casadi")

ROBOT = flexspine.Robot.bqr3()


def test_a_peak_narrower_than_a_step_lies_above_its_aggregate_and_peak_rho_finds_it():
    dt0 = 5e-4
    t = np.linspace(0.0, 0.02, 641)                     # 16 points a step, as the rows' resampling
    g = -1.0 + 1.002 * np.exp(-((t - 0.01) / 1e-4) ** 2)  # 0.002 above the limit over ~0.2 ms
    w = _trapezoid_weights(t)
    agg = ks_aggregate(g[:, None], w, 200.0, dt0)
    w_peak = 2.0 * 1e-4 * math.sqrt(math.pi / 200.0 / 1.002) / 2.0   # the peak's effective weight, about
    assert agg < 0.0 < g.max()                          # the row holds, the samples do not
    assert g.max() - agg <= math.log(dt0 / w[320]) / 200.0 + 1e-12
    assert g.max() - agg > 0.0 and w_peak < dt0
    peak = ks_aggregate(g[:, None], w, PEAK_RHO, dt0)
    assert abs(peak - g.max()) <= math.log(dt0 / w[320]) / PEAK_RHO + 1e-12


@pytest.fixture(scope="module")
def problem():
    orbit = find_periodic_stride(ROBOT, 3.5, spine="rigid")
    fixed = tuple(n for n in StrideParams.FIELDS if n not in ("back_impulse_x", "back_swing_time"))
    return StrideProblem(ROBOT, 3.5, orbit, fixed=fixed)


def test_peak_rows_are_the_aggregates_at_peak_rho_and_the_other_rows_unchanged(problem):
    g, peaks = st._row_peaks(problem, problem.x0)
    _, rec, _ = problem.stride(problem.x0)
    names = problem.row_names
    agg = np.array([n.startswith(("motor_", "range_", "toes_")) for n in names])
    assert np.array_equal(g[~agg], peaks[~agg])
    # the aggregate at KS_RHO lies at most log(w_0 / w_min) / rho below the samples' maximum, w_min the
    # least weight of a resampled point (half a step's share of 1 / DENSE_PER_STEP, over a pair of legs)
    shortfall = math.log(2.0 * st.DENSE_PER_STEP * 2.0) / st.KS_RHO
    assert np.all(peaks[agg] <= g[agg] + shortfall + 1e-9)
    assert problem.rho == st.KS_RHO                     # restored
    # a motor pair whose record asks more than its envelope at a sample has a positive peak row
    usage = np.asarray(rec.torque_usage, dtype=float)
    for name, group in problem.motor_rows:
        i = names.index(f"motor_{name}")
        if np.nanmax(usage[list(group)]) > 1.0:
            assert peaks[i] > 0.0
    assert np.nanmax(usage[:8]) > 0.5                   # the check is not vacuous: the legs work


def test_row_tightening_lowers_the_upper_bounds_only(problem):
    lo, hi = problem.bounds_of_g()
    cut = np.zeros(hi.size)
    cut[2] = 0.01
    problem.row_tightening = cut
    try:
        lo2, hi2 = problem.bounds_of_g()
        assert np.array_equal(lo, lo2) and np.array_equal(hi2, hi - cut)
        assert np.array_equal(problem.nlp().g_upper, hi - cut)
    finally:
        problem.row_tightening = None


def _solution(x: np.ndarray) -> NLPSolution:
    return NLPSolution(x=np.asarray(x, dtype=float), f=1.0, g=np.zeros(1), lam_g=np.zeros(1), lam_x=np.zeros(1),
                       status="Solve_Succeeded", success=True, iterations=7, kkt_residual=1e-9,
                       constraint_violation=0.0, evaluations=1)


def test_the_re_solve_lowers_the_breaking_rows_by_their_shortfall_and_stops_once_the_flags_go(problem, monkeypatch):
    names = problem.row_names
    k = names.index(next(n for n in names if n.startswith("motor_")))
    _, hi = problem.bounds_of_g()
    calls = {"solves": [], "flags": [("a_hBL asks 1.001 x its motor's torque-speed envelope",), ()]}

    def fake_stride(x, dt=None):
        flags = calls["flags"][0] if not calls["solves"] else calls["flags"][1]
        return None, types.SimpleNamespace(flags=flags), None

    def fake_peaks(prob, x):
        g = np.array(hi, dtype=float) - 1e-3
        peaks = g.copy()
        peaks[k] = hi[k] + 1.5e-3                      # this row's samples break by 1.5e-3, its shortfall 2.5e-3
        return g, peaks

    def fake_solve(prob, nlp, start, max_iter, tol, restarts):
        calls["solves"].append(np.array(nlp.g_upper))
        return _solution(start + 1e-3), "Solve_Succeeded at KKT 1e-09"

    monkeypatch.setattr(problem, "stride", fake_stride)
    monkeypatch.setattr(st, "_row_peaks", fake_peaks)
    monkeypatch.setattr(st, "_solve_with_restarts", fake_solve)
    notes: list = []
    try:
        best, used = st._tighten_sampled_peaks(problem, _solution(problem.x0), "implicit", 50, 1e-8, 0, notes)
        assert len(calls["solves"]) == 1                   # the flags are gone after one re-solve
        lowered = hi - calls["solves"][0]
        assert lowered[k] == pytest.approx(2.5e-3 + TIGHTEN_MARGIN, abs=1e-15)
        assert np.count_nonzero(lowered) == 1
        assert used == {names[k]: pytest.approx(2.5e-3 + TIGHTEN_MARGIN, abs=1e-15)}
        assert best.iterations == 14 and np.allclose(best.x, problem.x0 + 1e-3)
        assert "rows lowered" in notes[0]
    finally:
        problem.row_tightening = None


def test_no_flags_no_re_solve(problem, monkeypatch):
    monkeypatch.setattr(st, "_solve_with_restarts", lambda *a, **k: pytest.fail("re-solved without flags"))
    sol = _solution(problem.x0)
    best, used = st._tighten_sampled_peaks(problem, sol, "implicit", 50, 1e-8, 0, [])
    assert best is sol and used == {} and problem.row_tightening is None


def test_a_tangent_column_that_fails_at_its_step_on_both_sides_is_taken_at_a_smaller_step(problem, monkeypatch):
    # the stride fails (InfeasibleStep) wherever a variable moves by more than half the tangent step
    # on either side: the column comes from the first shrunk stencil instead of being nan
    x = np.asarray(problem.x0, dtype=float)
    grad0, jac0 = problem.gradient(x)
    assert np.all(np.isfinite(grad0)) and np.all(np.isfinite(jac0))
    real = problem.record
    h_full = st.TANGENT_STEP * np.maximum(problem.scale, np.abs(x))

    def edge(xs, zs, *a, **k):
        if np.any(np.abs(np.asarray(xs) - x) > 0.5 * h_full):
            raise st.InfeasibleStep("beyond the edge")
        return real(xs, zs, *a, **k)

    monkeypatch.setattr(problem, "record", edge)
    problem._lin = None
    grad, jac = problem.gradient(x)
    assert np.all(np.isfinite(grad)) and np.all(np.isfinite(jac))
    # a central difference at an eighth of the step: the same derivative to the stencils' error
    scale = np.maximum(np.abs(jac0), 1e-3)
    assert np.max(np.abs(jac - jac0) / scale) < 1e-3
    assert np.max(np.abs(grad - grad0) / np.maximum(np.abs(grad0), 1e-6)) < 1e-3

    def wall(xs, zs, *a, **k):
        if np.any(np.asarray(xs) != x):
            raise st.InfeasibleStep("every step fails")
        return real(xs, zs, *a, **k)

    monkeypatch.setattr(problem, "record", wall)
    problem._lin = None
    grad, jac = problem.gradient(x)
    assert np.all(np.isnan(grad)) and np.all(np.isnan(jac))        # nothing runs: nan, as IPOPT must see it
