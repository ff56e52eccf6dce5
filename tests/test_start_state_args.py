"""The one parser of a start state (or a state) that the run-sensitivity and the friction
bindings share (``rust/python/src/sensitivity_args.rs``): float64 arrays of shape (12,) or
sequences of 12 numbers, every entry finite, a stack refused, each error naming its
argument."""

import numpy as np
import pytest

from flexspine import Robot, _core

STANCE = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])


@pytest.fixture(scope="module")
def model():
    return Robot.bqr3()._model


def modes(model, q, qd):
    return _core.contact_modes(model, q, qd, np.zeros(8), None, [2, 3], 0.8)


def test_an_array_and_a_list_give_the_same_bits(model):
    a = modes(model, STANCE, np.zeros(12))
    b = modes(model, list(STANCE), [0.0] * 12)
    c = modes(model, STANCE.astype(np.float32).astype(np.float64), np.zeros(12, dtype=np.int64))
    assert a[0] == b[0]
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x, y)
    assert c[0] == a[0]


@pytest.mark.parametrize("q, qd, match", [
    (STANCE[:11], np.zeros(12), r"argument q: expected shape \(12,\) or \(N, 12\), got \(11,\)"),
    (STANCE, [0.0] * 11, "argument qd: must have 12 entries, got 11"),
    (np.stack([STANCE, STANCE]), np.zeros((2, 12)), r"argument q: one start state \(12,\), not a stack"),
    (STANCE, np.zeros((2, 12)), "argument qd: is a stack of 2 but q is a single state"),
    ("ab", np.zeros(12), r"argument q: expected a float64 numpy array of shape \(12,\) or a sequence of 12"),
    (np.where(np.arange(12) == 3, np.nan, STANCE), np.zeros(12), "argument q: entry 3 is NaN"),
    (STANCE, [0.0] * 5 + [np.inf] + [0.0] * 6, "argument qd: entry 5 is inf"),
])
def test_a_bad_state_is_refused_naming_its_argument(model, q, qd, match):
    with pytest.raises(ValueError, match=match):
        modes(model, q, qd)


def test_the_friction_run_reads_its_start_state_with_the_same_parser(model):
    with pytest.raises(ValueError, match="argument q0: must have 12 entries, got 3"):
        _core.simulate_friction(model, [0.0, 0.5, 0.0], [0.0] * 12, None, [2, 3], 0.8, t_end=0.01, dt=1e-3)
    with pytest.raises(ValueError, match="argument qd0: entry 0 is NaN"):
        _core.simulate_friction(model, list(STANCE), [np.nan] + [0.0] * 11, None, [2, 3], 0.8, t_end=0.01,
                                dt=1e-3)
