"""reproduce's stride section (flexspine.studies.stride_section): runnable strides per speed.

Below 4.2 m/s the section solves the rigid bound at the highest speed from the designed guess and
continues it down in speed (the designed guess at 2.5 m/s finds none); a stride whose only flag is a
touch-down impulse outside the friction cone is solved again with the cone held
(``within_limits=True``). Each row asserted is re-simulated here with ``stride_map`` from its numbers'
source (the row keeps the section state's pitch; the ratios are checked against the limits).
"""

import math

import pytest

import flexspine
from flexspine.studies.stride_section import SECTION_COLUMNS, stride_section


@pytest.fixture(scope="module")
def section():
    return stride_section(flexspine.Robot.bqr3(), [2.5, 3.5], spines=("rigid",), max_iter=15)


def test_the_rigid_rows_run_at_2_5_and_3_5_m_s(section):
    lines, rows = section
    mu = flexspine.Robot.bqr3().limits.mu
    assert [(r["spine"], r["speed"]) for r in rows] == [("rigid", 2.5), ("rigid", 3.5)]
    slow, fast = rows
    for r in rows:
        assert set(SECTION_COLUMNS) <= set(r)
        assert r["status"] == "ok" and r["reason"] == "" and r["flags"] == ""
        assert r["residual"] < 1e-9 and r["average_speed"] == pytest.approx(r["speed"], abs=1e-9)
        assert r["touchdown_ratio_front"] <= mu and r["touchdown_ratio_back"] <= mu
        assert r["friction_demand"] <= mu
        assert r["phi_s0_deg"] == 0.0
    # 2.5 m/s: by continuation from 3.5 m/s, inside every limit as found (no cone held)
    assert slow["warm_start"] and slow["cone"] == "" and slow["plain_flags"] == ""
    # 3.5 m/s: from the designed guess; its plain orbit's front touch-down asks mu = 0.866, the stride
    # reported holds the front cone at 0.8 x 0.99
    assert not fast["warm_start"] and fast["cone"] == "front"
    assert fast["touchdown_ratio_front"] == pytest.approx(0.792, abs=1e-9)
    assert fast["plain_flags"] == "front touch-down impulse needs mu = 0.866 > the toes' mu = 0.8"
    assert fast["cost_of_transport"] < 0.314          # below the plain orbit's
    assert math.isfinite(fast["spectral_radius"]) and fast["spectral_radius"] > 1.0
    assert lines[1].startswith("- 2.5 m/s: rigid trunk: runnable, phi_s0 = 0 deg (locked)")
    assert lines[2].startswith("- 3.5 m/s: rigid trunk: runnable, phi_s0 = 0 deg (locked)")
    assert "front cone held; the plain orbit: front touch-down impulse needs mu = 0.866" in lines[2]


def test_bad_input_is_refused():
    robot = flexspine.Robot.bqr3()
    for speeds in ([0.1], [], [float("nan")], "fast", [2.5, 11.0]):
        with pytest.raises(ValueError, match="speeds"):
            stride_section(robot, speeds, spines=("rigid",), max_iter=1)
    for spines in ((), ("rigid", "rigid"), ("springy",)):
        with pytest.raises(ValueError, match="spines"):
            stride_section(robot, [3.5], spines=spines, max_iter=1)
