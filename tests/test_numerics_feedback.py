"""Step-to-step feedback on a return map (flexspine.numerics.feedback; docs/stride-feedback.md).

Checked against what we did not write:
- the scalar Riccati equation in closed form (S = 2 + sqrt(5) for x+ = 2x + u, q = r = 1);
- SciPy's solve_discrete_are on random systems (when SciPy is installed), and the Riccati
  residual itself (< 1e-9 relative);
- the deadbeat gain of the sampled double integrator, K = (1/T^2, 3/(2T)) (Franklin, Powell,
  Workman, Digital Control of Dynamic Systems, deadbeat design), (A - BK)^2 = 0;
- the Henon map at a = 1.4, b = 0.3 (Ott, Grebogi, Yorke, PRL 64, 1196, 1990: controlling chaos by
  small changes of the parameter a): its fixed point and multipliers (-1.924, 0.156) in closed form,
  open loop a perturbation of 1e-4 leaves the fixed point, the LQR / deadbeat loop on a returns to it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexspine.numerics.feedback import (FeedbackError, LinearFeedback, closed_loop_multipliers, deadbeat_gain,
                                         dlqr, feedback_returns, linearize, offset_target)
from flexspine.numerics.periodic import as_return_map


def test_scalar_riccati_in_closed_form():
    g = dlqr([[2.0]], [[1.0]])
    S = 2.0 + math.sqrt(5.0)
    assert abs(g.S[0, 0] - S) < 1e-12 * S
    assert abs(g.K[0, 0] - 2.0 * S / (1.0 + S)) < 1e-12
    assert g.stable and abs(g.multipliers[0] - (2.0 - g.K[0, 0])) < 1e-12


def _riccati_residual(A, B, Q, R, S):
    G = R + B.T @ S @ B
    return S - (Q + A.T @ S @ A - A.T @ S @ B @ np.linalg.solve(G, B.T @ S @ A))


@pytest.mark.parametrize("seed", range(5))
def test_riccati_residual_and_scipy(seed):
    rng = np.random.default_rng(seed)
    n, m = 6, 2
    A = rng.normal(size=(n, n)) * 0.8
    B = rng.normal(size=(n, m))
    Q = np.diag(rng.uniform(0.1, 2.0, n))
    R = np.diag(rng.uniform(0.1, 2.0, m))
    g = dlqr(A, B, Q, R)
    assert np.max(np.abs(_riccati_residual(A, B, Q, R, g.S))) < 1e-9 * np.max(np.abs(g.S))
    assert g.spectral_radius < 1.0
    linalg = pytest.importorskip("scipy.linalg")
    S = linalg.solve_discrete_are(A, B, Q, R)
    assert np.allclose(g.S, S, rtol=1e-8, atol=1e-10 * np.max(np.abs(S)))


@pytest.mark.parametrize("T", [1.0, 0.1, 0.01])
def test_deadbeat_double_integrator(T):
    A = np.array([[1.0, T], [0.0, 1.0]])
    B = np.array([[T * T / 2.0], [T]])
    g = deadbeat_gain(A, B)
    assert np.allclose(g.K, [[1.0 / T**2, 1.5 / T]], rtol=1e-9)
    Acl = A - B @ g.K
    assert np.max(np.abs(Acl @ Acl)) < 1e-9 * max(1.0, np.max(np.abs(A)))
    assert g.horizon == 2 and g.spectral_radius < 1e-4


def test_deadbeat_several_inputs_and_one_step():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4)) * 2.0
    B = rng.normal(size=(4, 4))
    g = deadbeat_gain(A, B)                      # B invertible: one step, K = B^-1 A
    assert g.horizon == 1 and np.allclose(g.K, np.linalg.solve(B, A), rtol=1e-9)
    B2 = rng.normal(size=(4, 2))
    g2 = deadbeat_gain(A, B2)
    assert g2.horizon == 2 and g2.stable


def test_unstabilisable_pairs_are_refused():
    A = np.diag([2.0, 0.5])
    B = np.array([[0.0], [1.0]])                 # the unstable mode is unreachable
    with pytest.raises(FeedbackError, match="not stabilisable"):
        deadbeat_gain(A, B)
    with pytest.raises(FeedbackError):
        dlqr(A, B)
    ok = deadbeat_gain(np.diag([0.5, 2.0]), B)   # the unreachable mode is stable: kept
    assert ok.stable and abs(closed_loop_multipliers(np.diag([0.5, 2.0]), B, ok.K)).max() < 1.0


def _henon():
    def P(z, p):
        a, b = p
        return np.array([1.0 - a * z[0] ** 2 + z[1], b * z[0]])

    def J(z, p):
        a, b = p
        return np.array([[-2.0 * a * z[0], 1.0], [b, 0.0]]), np.array([[-z[0] ** 2, 0.0], [0.0, z[0]]])

    return as_return_map(P, fields=("x", "y"), parameters=("a", "b"), jacobian=J)


def test_henon_map_control():
    a, b = 1.4, 0.3
    x = (-(1.0 - b) + math.sqrt((1.0 - b) ** 2 + 4.0 * a)) / (2.0 * a)
    zs, ps = np.array([x, b * x]), np.array([a, b])
    hm = _henon()
    assert np.allclose(hm(zs, ps), zs, atol=1e-15)
    A, B = linearize(hm, zs, ps, ["a"], jacobian="central")
    Ae, Be = linearize(hm, zs, ps, ["a"], jacobian="exact")
    assert np.allclose(A, Ae, atol=1e-8) and np.allclose(B, Be, atol=1e-8)
    lam = np.sort(np.linalg.eigvals(A).real)
    assert np.allclose(lam, [-a * x - math.sqrt((a * x) ** 2 + b), -a * x + math.sqrt((a * x) ** 2 + b)], atol=1e-8)
    assert np.allclose(lam, [-1.924, 0.156], atol=5e-4)          # the published multipliers
    z0 = zs + np.array([1e-4, 0.0])
    free = feedback_returns(hm, zs, ps, ["a"], np.zeros((1, 2)), z0, 15)
    assert free.deviations[-1] > 0.01                            # open loop: gone
    for gain in (dlqr(A, B), deadbeat_gain(A, B)):
        run = feedback_returns(hm, zs, ps, ["a"], gain, z0, 30)
        assert run.stopped is None and run.deviations[-1] < 1e-12
        assert np.all(np.abs(run.inputs[:, 0] - a) < 1e-3)        # small changes of a


def test_offset_free_feedback_on_a_wrong_model():
    """World = model + a constant offset w: with the disturbance estimate the loop settles on
    the target offset_target gives, which cancels w in the inputs' span."""
    rng = np.random.default_rng(7)
    A = rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    w = np.array([0.1, -0.2, 0.05])
    model = as_return_map(lambda z, p: A @ z + B @ p, fields=("a", "b", "c"), parameters=("u", "v"))
    world = as_return_map(lambda z, p: A @ z + B @ p + w, fields=("a", "b", "c"), parameters=("u", "v"))
    gain = dlqr(A, B)
    plain = feedback_returns(model, np.zeros(3), np.zeros(2), ["u", "v"], gain, np.zeros(3), 60, world=world)
    run = feedback_returns(model, np.zeros(3), np.zeros(2), ["u", "v"], gain, np.zeros(3), 60, world=world,
                           disturbance=True)
    dz, du = offset_target(A, B, w)
    assert np.allclose(run.states[-1], dz, atol=1e-9) and np.allclose(run.inputs[-1], du, atol=1e-9)
    assert np.linalg.norm(run.states[-1]) < np.linalg.norm(plain.states[-1])
    # the target is a fixed point of the world under the target inputs
    assert np.allclose(A @ dz + B @ du + w, dz, atol=1e-12)


def test_integral_action_holds_an_output():
    """x+ = 0.5 x + u + w with w unknown to the model: proportional feedback leaves x = w / (0.5 + K),
    integral action on y = x drives it to 0."""
    A, B, w = np.array([[0.5]]), np.array([[1.0]]), 0.3
    model = as_return_map(lambda z, p: A @ z + B @ p, fields=("x",), parameters=("u",))
    world = as_return_map(lambda z, p: A @ z + B @ p + w, fields=("x",), parameters=("u",))
    gain = dlqr(A, B)
    plain = feedback_returns(model, [0.0], [0.0], ["u"], gain, [0.0], 100, world=world)
    assert abs(plain.states[-1, 0] - w / (0.5 + gain.K[0, 0])) < 1e-12
    run = feedback_returns(model, [0.0], [0.0], ["u"], gain, [0.0], 100, world=world,
                           output=lambda z, p, m: z, integral=[[0.2]])
    assert run.outputs.shape == (100, 1)
    assert abs(run.states[-1, 0]) < 1e-10 and abs(run.inputs[-1, 0] + w) < 1e-9
    with pytest.raises(ValueError, match="integral needs output"):
        feedback_returns(model, [0.0], [0.0], ["u"], gain, [0.0], 2, integral=[[0.2]])


def test_bad_arguments():
    m = as_return_map(lambda z, p: 2.0 * z + p[0], fields=("x",), parameters=("u",))
    with pytest.raises(ValueError, match="A must be a square"):
        dlqr(np.zeros((2, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="B must have shape"):
        dlqr(np.eye(2), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="R must be positive definite"):
        dlqr([[2.0]], [[1.0]], R=[[0.0]])
    with pytest.raises(ValueError, match="Q must be positive semidefinite"):
        dlqr([[2.0]], [[1.0]], Q=[[-1.0]])
    with pytest.raises(ValueError, match="Q must be symmetric"):
        dlqr(np.eye(2), np.ones((2, 1)), Q=[[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="A must be finite"):
        dlqr([[np.nan]], [[1.0]])
    with pytest.raises(ValueError, match="unknown parameter"):
        linearize(m, [1.0], [0.0], ["w"])
    with pytest.raises(ValueError, match="fd_step"):
        linearize(m, [1.0], [0.0], ["u"], fd_step=0.0)
    with pytest.raises(ValueError, match="jacobian must be"):
        linearize(m, [1.0], [0.0], ["u"], jacobian="forward")
    with pytest.raises(ValueError, match="jacobian='exact' needs"):
        linearize(m, [1.0], [0.0], ["u"], jacobian="exact")
    with pytest.raises(ValueError, match="gain must have shape"):
        feedback_returns(m, [0.0], [0.0], ["u"], np.zeros((2, 2)), [0.1], 3)
    with pytest.raises(ValueError, match="n must be"):
        feedback_returns(m, [0.0], [0.0], ["u"], [[1.5]], [0.1], 0)
    with pytest.raises(ValueError, match="disturbance=True needs gain"):
        feedback_returns(m, [0.0], [0.0], ["u"], [[1.5]], [0.1], 3, disturbance=True)
    with pytest.raises(ValueError, match="bounds must be a 2-D"):
        feedback_returns(m, [0.0], [0.0], ["u"], [[1.5]], [0.1], 3, bounds=[0.0, 1.0])
    run = feedback_returns(m, [0.0], [0.0], ["u"], [[1.5]], [0.1], 3, bounds=[[-0.01, 0.01]])
    assert run.stopped is not None and "outside their bounds" in run.stopped
    assert isinstance(dlqr([[2.0]], [[1.0]]), LinearFeedback)
