"""The stride map re-simulated in MuJoCo (examples/mujoco_stride.py): phases, impacts, a whole stride.

Each stance + flight pair (the designed rigid-trunk bound at 3.5 m/s, one stride of the map, cheap
to make): from flexspine's state after its impact, the recorded torques open loop, the stance toes on
bilateral connect welds. Measured (rigid 3.5 m/s orbit and this stride alike): |q - q_flexspine|
1.4-1.8e-3 at MuJoCo's step 1e-4 s, 2.4-3.4e-4 at 2e-5 s, 1.7e-4 at 1e-5 s (the floor: the torques
are sampled at flexspine's 5e-4 s and interpolated); the CoM within 4e-4 / 7e-5 m; held toes within
1e-8 m of their anchors. Tested to 3e-3 / 6e-4 and 5e-4 / 1.5e-4 m, and the error falling at least
3-fold from 1e-4 to 2e-5 s.

The periodic rigid bound at 3.5 m/s (``find_periodic_stride``), impacts included (docs/stride.md,
"Independent re-simulation in MuJoCo"):

- the plastic impact from MuJoCo's mass matrix and toe Jacobians, solved with numpy: qd+ within
  8.9e-15 of flexspine's, the toe impulse within 5e-14 N s (tested to 1e-10 / 1e-9); without the
  servo rows the answer moves by 0.35 / 0.18 rad/s (tested > 0.1), so the agreement needs them;
- each impact in MuJoCo from flexspine's pre-impact state (step 2e-5 s, welds of time constant
  tau): 2 ms later |qd - qd_flexspine| = 1.5e-3 at tau = 1e-5 s, 1.6e-4 / 1.8e-4 at 1e-6 s (of
  |qd+| 9.1 / 10.9 rad/s), |q - q_flexspine| 4e-7 (tested to 3e-4 and 1e-6, and 5-fold down);
- the whole stride from the section state, MuJoCo finding both touch-downs (step 2e-5 s, tau =
  2.5e-7 s): touch-downs 5e-10 / 6.5e-7 s from flexspine's; the next section state (2 ms on)
  within 1.6e-5 in q and 2.6e-4 rad/s in qd (2.4e-5 of |qd+|) (tested to 5e-5 / 1e-3, 1e-5 s);
  at tau = 1e-6 s 5.7e-5 / 9.2e-4 (tested: at least 2.5-fold down to 2.5e-7 s).
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import flexspine  # noqa: E402
from flexspine.stride import design_guess, stride_map  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "examples"))
import mujoco_stride  # noqa: E402


@pytest.fixture(scope="module")
def stride():
    robot = flexspine.Robot.bqr3()
    z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    return robot, rec


@pytest.fixture(scope="module")
def orbit(bqr3_orbit_3_5):
    robot = flexspine.Robot.bqr3()
    orb = bqr3_orbit_3_5           # flexspine.find_periodic_stride(robot, 3.5, spine="rigid"), solved once (conftest.py)
    assert orb.residual < 1e-9
    return robot, orb.record, mujoco_stride.following_stride(robot, orb)


def test_phases_match_mujoco(stride):
    robot, rec = stride
    coarse = mujoco_stride.resimulate(robot, rec, spine="rigid", timestep=1e-4)
    fine = mujoco_stride.resimulate(robot, rec, spine="rigid", timestep=2e-5)
    assert [r["phases"] for r in fine] == [("back_stance", "flight_a"), ("front_stance", "flight_b")]
    for c, f in zip(coarse, fine):
        assert c["q_error"] < 3e-3 and c["com_error"] < 5e-4
        assert f["q_error"] < 6e-4 and f["com_error"] < 1.5e-4
        assert f["q_error"] < c["q_error"] / 3.0
        assert f["toe_drift"] < 1e-6


def test_plastic_impact_matches_mujoco_mass_matrix_and_jacobians(orbit):
    robot, rec, _ = orbit
    assert [i.pair for i in rec.impacts] == ["front", "back"]
    for imp in rec.impacts:
        kkt = mujoco_stride.impact_from_mujoco(robot, imp, spine=rec.spine)
        assert np.max(np.abs(kkt["qd_plus"] - imp.qd_plus)) < 1e-10
        assert np.max(np.abs(kkt["toe_impulse"] - imp.toe_impulse)) < 1e-9
        assert kkt["toe_impulse"][1] > 1.0
        # the swing servos' rows matter: without them the impact is another one
        free = mujoco_stride.impact_from_mujoco(robot, imp, spine=rec.spine, servos=False)
        assert np.max(np.abs(free["qd_plus"] - imp.qd_plus)) > 0.1


def test_impacts_resimulated_in_mujoco(orbit):
    robot, rec, nxt = orbit
    for pair in ("front", "back"):
        coarse = mujoco_stride.resimulate_impact(robot, rec, nxt, pair, timestep=2e-5, impact_timeconst=1e-5)
        fine = mujoco_stride.resimulate_impact(robot, rec, nxt, pair, timestep=2e-5, impact_timeconst=1e-6)
        assert fine["qd_error"] < 3e-4 and fine["q_error"] < 1e-6, (pair, fine["qd_error"], fine["q_error"])
        assert fine["qd_error"] < coarse["qd_error"] / 5.0
        assert fine["qd_scale"] > 5.0
        assert fine["toe_drift"] < 1e-8


def test_whole_stride_in_mujoco_impacts_included(orbit):
    robot, rec, nxt = orbit
    fine = mujoco_stride.resimulate_stride(robot, rec, nxt, timestep=2e-5, impact_timeconst=2.5e-7)
    assert set(fine["phases"]) == {"back_stance", "flight_a", "front_stance", "flight_b", "next_back_stance"}
    for pair in ("front", "back"):
        assert abs(fine["touchdown"][pair]["dt"]) < 1e-5
    end = fine["end"]
    assert end["q"] < 5e-5 and end["qd"] < 1e-3, (end["q"], end["qd"])
    assert end["qd"] < 1e-4 * end["qd_scale"]
    assert fine["post_impact"]["front"]["qd"] < 2e-4
    assert fine["toe_drift"] < 1e-8
    coarse = mujoco_stride.resimulate_stride(robot, rec, nxt, timestep=2e-5, impact_timeconst=1e-6)
    assert end["q"] < coarse["end"]["q"] / 2.5 and end["qd"] < coarse["end"]["qd"] / 2.5
