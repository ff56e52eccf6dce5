"""flexspine.optimize.stride: the map options the stride NLP takes (docs/optimize.md, "The stride").

The orbit's Newton steps and the implicit gradient use the stride's exact Jacobian, which
differentiates the lift piece without a clearance or a motor-aware swing; a warm start on such a
map is refused by name instead of handing IPOPT NaN gradients.
"""

from __future__ import annotations

import pytest

import flexspine
from flexspine.optimize.stride import StrideProblem
from flexspine.stride.periodic import design_guess

ROBOT = flexspine.Robot.bqr3()


@pytest.mark.parametrize("option, value", [("motor_margin", 0.9), ("clearance", 0.002)])
def test_stride_problem_refuses_map_options_the_exact_jacobian_does_not_take(option, value):
    guess = design_guess(ROBOT, 3.5, spine="rigid")
    with pytest.raises(ValueError, match=f"map option {option}="):
        StrideProblem(ROBOT, 3.5, guess, design="passive", map_options={"lift": 0.5, option: value})
    plain = StrideProblem(ROBOT, 3.5, guess, design="passive", map_options={"lift": 0.5})
    assert plain.options["lift"] == 0.5 and plain.options.get(option) is None
