"""The stride NLP's kept evaluations (docs/stride-speed.md): the same numbers, to the bit.

Each kept or rearranged evaluation is compared with the straightforward evaluation it stands
for, written out here as the rows were written before they were rearranged (one aggregate per
row from its own masked samples, the ramp by two nested ``np.where``, one resampling of the
state and one of the toes' heights per phase, every motor's four lines in turn), with
``np.array_equal``: a difference of one unit in the last place fails.
"""

from __future__ import annotations

import math
from typing import List, Tuple

import numpy as np
import pytest

import flexspine
from flexspine.optimize.stride import (SPEED_RAMP, TOE_CLEARANCE, TOE_RISE, StrideProblem, _resampled,
                                       _trapezoid_weights, dense_resampling, ks_aggregate, positive_ramp)
from flexspine.stride import map as stride_map_module
from flexspine.stride.map import StrideMap, _planned
from flexspine.stride.periodic import design_guess
from flexspine.stride.record import ACTUATORS
from flexspine.takeoff.forces import planned_force, series_minimum

ROBOT = flexspine.Robot.bqr3()


def _ramp_reference(power: np.ndarray, width: float) -> np.ndarray:
    p = np.asarray(power, dtype=float)
    mid = (2.0 * p * p / width - p ** 3 / width ** 2)
    return np.where(p <= 0.0, 0.0, np.where(p >= width, p, mid))


def _ks_reference(values: np.ndarray, weights: np.ndarray, rho: float, unit_weight: float) -> float:
    v = np.asarray(values, dtype=float)
    w = np.asarray(weights, dtype=float)
    top = float(np.max(v[w > 0.0])) if np.any(w > 0.0) else float(np.max(v))
    pos = w > 0.0
    s = float(np.sum(w[pos, None] * np.exp(rho * (v[pos] - top)))) / unit_weight
    return top + math.log(s) / rho


def _resampling_reference(t: np.ndarray, per_step: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    cuts = np.flatnonzero(np.diff(t) <= 0.0) + 1
    times: List[np.ndarray] = []
    nodes: List[np.ndarray] = []
    coef: List[np.ndarray] = []
    for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(t)]])):
        tr = t[a:b]
        n = len(tr)
        if n == 1:
            times.append(tr.copy())
            nodes.append(np.full((1, 4), a))
            coef.append(np.array([[1.0, 0.0, 0.0, 0.0]]))
            continue
        m = min(n, 4)
        i = np.repeat(np.arange(n - 1), per_step)
        s = np.tile(np.arange(per_step) / per_step, n - 1)
        ti = np.append(tr[i] + s * (tr[i + 1] - tr[i]), tr[-1])
        i = np.append(i, n - 2)
        first = np.clip(i - (m // 2 - 1), 0, n - m)
        nd = first[:, None] + np.arange(m)[None, :]
        tn = tr[nd]
        c = np.ones_like(tn)
        for j in range(m):
            for k in range(m):
                if k != j:
                    c[:, j] *= (ti - tn[:, k]) / (tn[:, j] - tn[:, k])
        if m < 4:
            nd = np.concatenate([nd, np.repeat(nd[:, :1], 4 - m, axis=1)], axis=1)
            c = np.concatenate([c, np.zeros((len(ti), 4 - m))], axis=1)
        times.append(ti)
        nodes.append(nd + a)
        coef.append(c)
    return np.concatenate(times), np.concatenate(nodes), np.concatenate(coef)


def _rows_reference(problem: StrideProblem, rec) -> Tuple[float, np.ndarray]:
    """The rows of a cost-of-transport problem, evaluated row by row."""
    grids = [_resampling_reference(ph.t, problem.per_step) for ph in rec.phases]
    w = np.concatenate([_trapezoid_weights(grid[0]) for grid in grids])
    nq = rec.phases[0].q.shape[1]
    both = np.vstack([_resampled(grid, np.hstack([ph.q, ph.qd, ph.torques])) for grid, ph in zip(grids, rec.phases)])
    q, qd, tau = both[:, :nq], both[:, nq:2 * nq], both[:, 2 * nq:]
    rates = np.concatenate([qd[:, 4:12], qd[:, 3:4]], axis=1)
    dt0 = float(rec.dt)
    out: List[float] = [rec.average_speed - problem.speed]
    out += [float(st.friction.mu) for st in rec.stances]
    for _, group in problem.motor_rows:
        lines = []
        for k in group:
            motor = problem.robot.limits[ACTUATORS[k]].motor
            stall = motor.stall_torque if motor.stall_torque is not None else motor.peak_torque
            tk, wk = tau[:, k], rates[:, k]
            u = wk / motor.no_load_speed
            lines += [tk / motor.peak_torque - 1.0, -tk / motor.peak_torque - 1.0,
                      (tk - stall * _ramp_reference(1.0 - u, SPEED_RAMP)) / motor.peak_torque,
                      (-tk - stall * _ramp_reference(1.0 + u, SPEED_RAMP)) / motor.peak_torque]
        out.append(_ks_reference(np.stack(lines, axis=1), w / len(group), problem.rho, dt0))
    for _, joints in problem.joint_rows:
        sides = []
        for j in joints:
            col = q[:, j.index]
            sides += [col - j.hi, j.lo - col]
        out.append(_ks_reference(np.stack(sides, axis=1), w / len(joints), problem.rho, dt0))
    for ph, grid, toes, lifted in zip(rec.phases, grids, ((0, 1), (2, 3), (2, 3), (0, 1)),
                                      (False, True, False, True)):
        tt, h = grid[0], _resampled(grid, np.asarray(problem.robot.toe_positions(ph.q))[:, toes, 1])
        need = np.full(len(tt), TOE_CLEARANCE)
        if lifted:
            need = TOE_CLEARANCE * (1.0 - 1.5 * np.exp(-(tt - tt[0]) / TOE_RISE))
        out.append(_ks_reference((need[:, None] - h) / TOE_CLEARANCE, _trapezoid_weights(tt), problem.rho, dt0))
    out += [float(im.friction_ratio) for im in rec.impacts]
    if problem.design == "actuated":
        law = problem._law_of(None)
        assert law is not None
        out.append(float(rec.stride_time) - law[3])
    work = float(np.sum(w[:, None] * _ramp_reference(tau * rates, 1.0)))
    f = work / (float(problem.robot.total_mass) * float(problem.robot.g) * float(rec.stride_length))
    return f, np.asarray(out, dtype=float)


@pytest.fixture(scope="module")
def problem():
    return StrideProblem(ROBOT, 3.5, design_guess(ROBOT, 3.5, spine="rigid"))


def test_ramp_is_the_nested_where_to_the_bit():
    rng = np.random.default_rng(3)
    p = np.concatenate([rng.normal(0.0, 2.0, 4000), rng.uniform(0.0, 0.02, 500), [0.0, -0.0, 1.0, 0.02]])
    for width in (1.0, SPEED_RAMP):
        assert np.array_equal(positive_ramp(p.reshape(-1, 4), width), _ramp_reference(p.reshape(-1, 4), width))
    assert np.isnan(positive_ramp(np.array([np.nan, 0.5]))[0])           # NaN stays NaN, as before
    assert positive_ramp(np.array(0.5)).shape == ()                       # a 0-d input stays 0-d


def test_aggregate_is_the_masked_formula_to_the_bit():
    rng = np.random.default_rng(4)
    v = rng.normal(-0.3, 0.2, (3000, 6))
    w = _trapezoid_weights(np.sort(rng.uniform(0.0, 1.0, 3000)))
    assert np.all(w > 0.0)
    assert ks_aggregate(v, w, 200.0, 5e-4) == _ks_reference(v, w, 200.0, 5e-4)
    w[[0, 17, 2999]] = 0.0                                                # samples of no weight do not count
    v[17] = 5.0
    assert ks_aggregate(v, w, 200.0, 5e-4) == _ks_reference(v, w, 200.0, 5e-4)
    with pytest.raises(ValueError):                                       # no weight at all: log(0), as before
        ks_aggregate(v, np.zeros(3000), 200.0, 5e-4)


def test_resampling_is_the_column_by_column_product_to_the_bit():
    rng = np.random.default_rng(5)
    for _ in range(300):
        runs = []
        t0 = 0.0
        for n in rng.choice([1, 2, 3, 4, 5, 40], size=int(rng.integers(1, 6))):
            tr = t0 + np.concatenate([[0.0], np.cumsum(rng.uniform(1e-4, 1e-3, int(n) - 1))])
            if n > 1 and rng.uniform() < 0.3:
                tr[-1] = tr[-2] + 1e-15                                   # a step born at an event
            runs.append(tr)
            t0 = float(tr[-1])                                            # the joint: a repeated time
        t = np.concatenate(runs)
        assert np.sum(np.diff(t) <= 0.0) >= len(runs) - 1                # the runs' joints
        per_step = int(rng.choice([1, 3, 8]))
        for got, want in zip(dense_resampling(t, per_step), _resampling_reference(t, per_step)):
            assert got.dtype == want.dtype and np.array_equal(got, want)


@pytest.mark.parametrize("shape", ["proportional", "fourier"])
def test_force_plan_is_kept_by_its_exact_numbers(shape):
    args = (1.5, 0.25, np.array([10.0, 50.0]))
    first = _planned(shape, *args)
    assert _planned(shape, *args) is first                                # kept
    force = planned_force(shape, *args)
    lmin, tmin = series_minimum(force.y, 0.25, interior=True)
    top, _ = series_minimum(-force.y, 0.25)
    assert (first[1], first[2], first[3]) == (lmin, tmin, -top)
    assert np.array_equal(first[0].sin, force.sin) and np.array_equal(first[0].cos, force.cos)
    other = _planned(shape, 1.5, 0.25, np.array([10.0, 50.0 + 1e-12]))    # one bit further: another plan
    assert other is not first and other[3] != first[3]
    assert _planned(shape, 1.5, 0.25, np.array([-0.0, 50.0])) is not _planned(shape, 1.5, 0.25, np.array([0.0, 50.0]))
    for _ in range(2):                                                    # a plan that cannot be made is refused each time
        with pytest.raises(ValueError, match="must be > 0"):
            _planned(shape, 1.5, 0.25, np.array([10.0, -1.0]))
    assert len(stride_map_module._plans) <= stride_map_module._PLAN_CACHE_SIZE


def test_map_keeps_its_last_strides_to_the_bit(problem):
    m = problem.map_for()
    z, p = problem.z_start, problem.params(problem.x0)
    a = m(z, p)
    rec = m.last_record
    a[:] = 0.0                                                            # the caller's copy
    b = m(z, p)
    assert m.last_record is rec and not np.array_equal(a, b)
    fresh = StrideMap(m.robot, spine=m.spine, dt=m.dt)
    assert np.array_equal(fresh(z, p), b)
    assert np.array_equal(fresh.last_record.phases[2].q, rec.phases[2].q)
    m.book = True                                                         # another option: another stride
    try:
        m(z, p)
        assert math.isfinite(m.last_record.energy.positive_work) and math.isnan(rec.energy.positive_work)
    finally:
        m.book = False
    zs = z.copy()
    zs[0] += 1e-12
    m(zs, p)
    assert m.last_record is not rec


@pytest.mark.parametrize("design", ["rigid", "actuated"])
def test_rows_are_the_row_by_row_evaluation_to_the_bit(problem, design):
    if design != "rigid":                                                 # the spine's motor row too
        problem = StrideProblem(ROBOT, 3.5, design_guess(ROBOT, 3.5, spine="rigid"), design=design)
        assert 8 in problem.motors
    rec = problem.record(problem.x0, problem.z_start)
    f, g = problem.rows(rec)
    f0, g0 = _rows_reference(problem, rec)
    assert f == f0 and np.array_equal(g, g0)
    f1, g1 = problem.rows(rec)                                            # the kept grids
    assert f1 == f and np.array_equal(g1, g)
    assert len(problem._grids) == 4
