"""The stride map's continuous phases re-simulated in MuJoCo (examples/mujoco_stride.py).

The designed rigid-trunk bound at 3.5 m/s (one stride of the map, cheap to make): each
stance + flight pair from flexspine's state after its impact, the recorded torques open loop,
the stance toes on bilateral connect welds. Measured (rigid 3.5 m/s orbit and this stride alike):
|q - q_flexspine| 1.4-1.8e-3 at MuJoCo's step 1e-4 s, 2.4-3.4e-4 at 2e-5 s, 1.7e-4 at 1e-5 s
(the floor: the torques are sampled at flexspine's 5e-4 s and interpolated); the CoM within
4e-4 / 7e-5 m; held toes within 1e-8 m of their anchors. Tested to 3e-3 / 6e-4 and 5e-4 / 1.5e-4 m,
and the error falling at least 3-fold from 1e-4 to 2e-5 s.
"""

from __future__ import annotations

import pathlib
import sys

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
