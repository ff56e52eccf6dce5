"""Stride-to-stride feedback about the rigid BQR3 bound at 3.5 m/s (flexspine.stride.feedback;
docs/stride-feedback.md).

Measured: open loop the orbit's largest multiplier is 13.4 and a touch-down 0.2 m/s faster
downwards puts a back toe below the ground in the first stride; under the LQR feedback on the
stance impulses and the hips' touch-down angles the 20th stride is within 4e-14 of the orbit
(deviation 1.02 -> 0.20 -> 0.025 -> ...). A trunk 10 % heavier (weighed: impulses scaled by the
total mass, the distribution unknown; offset-free) settles 0.027 from the orbit (a periodic stride
of the heavier robot), 3.484 m/s, the stride-to-stride change 6e-5 after 20 strides; unweighed and
proportional only it fails in the first stride. Both perturbations at once: 0.027, change 5e-5.
Tested to 1e-6, and 0.1 / 1e-3 / 0.03 m/s.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexspine
from flexspine.numerics.feedback import feedback_returns
from flexspine.stride.feedback import run_strides, stride_controller, touchdown_faster
from flexspine.stride.state import SectionState

ROBOT = flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def orbit(bqr3_orbit_3_5):
    return bqr3_orbit_3_5          # find_periodic_stride(ROBOT, 3.5, spine="rigid"), solved once (conftest.py)


@pytest.fixture(scope="module")
def controller(orbit):
    return stride_controller(orbit, robot=ROBOT)


def test_the_loop_is_stable_and_the_orbit_is_not(controller):
    g = controller.gain
    assert np.max(np.abs(np.linalg.eigvals(g.A))) > 2.0
    assert g.spectral_radius < 0.6
    # the linearisation predicts a small perturbation's return (central differences, fd 1e-6)
    rng = np.random.default_rng(1)
    dz = 1e-5 * rng.normal(size=controller.z.size)
    nxt = controller.map(controller.z + dz, controller.p)
    lin = controller.z + g.A @ dz
    assert np.linalg.norm(nxt - lin) < 1e-2 * np.linalg.norm(g.A @ dz)


def test_faster_touchdown_returns_to_the_orbit(orbit, controller):
    z0 = touchdown_faster(ROBOT, orbit.state)
    run = run_strides(controller, 20, z0=z0)
    assert run.stopped is None and run.returns.returns == 20
    assert run.deviations[0] > 0.5 and run.deviations[-1] < 1e-6
    assert abs(run.speeds[-1] - 3.5) < 1e-6
    # open loop from the same state: lost
    free = feedback_returns(controller.map, controller.z, controller.p, list(controller.inputs),
                            np.zeros_like(controller.gain.K), controller.map.vector(z0), 20)
    assert free.stopped is not None or free.deviations[-1] > 1.0


def test_heavier_trunk_settles_near_the_orbit(orbit, controller):
    heavy = ROBOT.replace(m_bB=1.1 * ROBOT.m_bB, m_bF=1.1 * ROBOT.m_bF)
    run = run_strides(controller, 20, world=heavy)
    assert run.stopped is None
    assert abs(run.mass_scale - heavy.total_mass / ROBOT.total_mass) < 1e-12
    assert run.returns.changes[-1] < 1e-3 and run.deviations[-1] < 0.1
    assert abs(run.speeds[-1] - 3.5) < 0.03
    # the proportional loop without the weighing and the disturbance estimate does not hold it
    plain = run_strides(controller, 20, world=heavy, weigh=False, disturbance=False)
    assert plain.stopped is not None or plain.deviations[-1] > 10 * run.deviations[-1]


def test_both_perturbations_at_once(orbit, controller):
    heavy = ROBOT.replace(m_bB=1.1 * ROBOT.m_bB, m_bF=1.1 * ROBOT.m_bF)
    run = run_strides(controller, 20, world=heavy, z0=touchdown_faster(heavy, orbit.state))
    assert run.stopped is None and run.deviations[0] > 0.5
    assert run.returns.changes[-1] < 1e-3 and run.deviations[-1] < 0.1


def test_touchdown_faster_changes_only_the_vertical_velocity(orbit):
    z = orbit.state
    z2 = touchdown_faster(ROBOT, z, -0.2)
    v0 = ROBOT.com_velocity(*z.to_q(ROBOT))
    v1 = ROBOT.com_velocity(*z2.to_q(ROBOT))
    assert np.allclose(v1 - v0, [0.0, -0.2], atol=1e-12)
    same = [f for f in SectionState.FIELDS if f not in ("da_hB", "da_kB")]
    assert all(getattr(z, f) == getattr(z2, f) for f in same)


def test_bad_arguments(orbit, controller):
    with pytest.raises(ValueError, match="orbit must be a PeriodicStride"):
        stride_controller("orbit")
    with pytest.raises(ValueError, match="method must be one of"):
        stride_controller(orbit, method="pid")
    with pytest.raises(ValueError, match="unknown stride parameter"):
        stride_controller(orbit, inputs=("back_impulse_z",))
    with pytest.raises(ValueError, match="controller must be a StrideController"):
        run_strides("c")
    with pytest.raises(ValueError, match="n must be"):
        run_strides(controller, 0)
    with pytest.raises(ValueError, match="weigh must be True or False"):
        run_strides(controller, 2, weigh="yes")
    with pytest.raises(ValueError, match="z0 must be a SectionState"):
        run_strides(controller, 2, z0=np.zeros(10))
    with pytest.raises(ValueError, match="dv must be finite"):
        touchdown_faster(ROBOT, orbit.state, float("nan"))


def test_stride_figures_and_animation(orbit, tmp_path):
    """The stride's four figures and a GIF of two strides (flexspine.studies.stride_plots)."""
    from flexspine.stride import StrideMap
    from flexspine.studies.stride_plots import STRIDE_FIGURE_FILES, fig_ground_forces, save_stride_figures, \
        stride_animation

    files = save_stride_figures(orbit, ROBOT, str(tmp_path), dpi=30)
    assert sorted(files) == sorted(STRIDE_FIGURE_FILES)
    assert all((tmp_path / STRIDE_FIGURE_FILES[k]).stat().st_size > 1000 for k in files)
    fig = fig_ground_forces(orbit, ROBOT)
    back = fig.axes[0]
    lam_y = back.lines[0].get_ydata()
    assert np.max(lam_y) == pytest.approx(orbit.record.stances[0].peak_normal_force, rel=0.02)
    smap = StrideMap(ROBOT, **orbit.map_options)
    z, records = smap.vector(orbit.state), []
    for _ in range(2):
        z = smap(z, orbit.params.to_vector())
        records.append(smap.last_record)
    info = stride_animation(ROBOT, records, str(tmp_path / "strides.gif"), fps=5, dpi=20)
    assert info.frames >= 2 and (tmp_path / "strides.gif").stat().st_size > 0
    assert abs(info.times[-1] - 2 * orbit.stride_time) < 1.0 / 5 * 0.25 + 1e-9
