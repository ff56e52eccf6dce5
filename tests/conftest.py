"""Shared test set-up: every test starts with no open matplotlib figure.

Functions such as ``plot_sweep`` return their figure to the caller (as matplotlib does);
the tests that only check them would otherwise leave them open in pyplot for the rest
of the session.
"""

import sys

import pytest


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
