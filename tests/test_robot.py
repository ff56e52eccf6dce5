"""The Python dynamics API: shapes, stacks, parameters, and bad input.

Physics identities of the core are in tests/core.rs (cargo test) and the comparison
with SymPy / Pinocchio in tests/test_reference.py; this file checks what the Python
layer adds: one-state vs stack consistency, parameter handling, error messages, and
that no input reaches Rust unchecked.
"""

import math
import subprocess
import sys

import numpy as np
import pytest

import flexspine
from flexspine import ConstraintError, JointLock, JointTrajectory, Robot, ToeContact

RNG = np.random.default_rng(12)


@pytest.fixture(scope="module")
def robot():
    return Robot.bqr3(k_s=55.0)


def states(n):
    q = RNG.uniform(-np.pi, np.pi, (n, 12))
    q[:, :2] = RNG.uniform(-1, 1, (n, 2))
    return q, RNG.uniform(-5, 5, (n, 12))


def test_bqr3_parameters_and_derived_constants():
    r = Robot.bqr3()
    assert (r.m_bB, r.m_bF, r.m1, r.m2) == (10.72, 16.08, 2.6, 0.81)
    assert (r.l_bB, r.l_bF, r.l1, r.l2) == (0.24, 0.36, 0.42, 0.42)
    assert r.k_s == 0.0 and r.g == 9.81
    assert math.isclose(r.m0, 26.8) and math.isclose(r.total_mass, 40.44)
    assert math.isclose(r.d_c, 0.30, abs_tol=1e-12)  # docs/model.md section 3
    assert math.isclose(r.J_bF, 16.08 * 0.36**2 / 12) and r.c1 == 0.21
    # the trunk CoM of a straight, level trunk is d_c ahead of H_B
    q = np.zeros(12)
    assert np.allclose(r.trunk_com(q), [0.30, 0.0], atol=1e-15)
    assert math.isclose(r.mass_matrix(q)[0, 0], r.total_mass)


def test_round_trip_and_overrides():
    r = Robot.bqr3(k_s=12.0, c1=0.1, J2=0.05)
    assert Robot.from_dict(r.to_dict()) == r
    assert r.replace(k_s=3.0).k_s == 3.0
    with pytest.raises(ValueError, match="unknown Robot parameter"):
        Robot.bqr3(mass=3)
    with pytest.raises(ValueError, match="unknown Robot parameter"):
        Robot.from_dict({**r.to_dict(), "x": 1})


@pytest.mark.parametrize("name,value,msg", [
    ("m_bB", 0.0, "m_bB must be > 0"), ("l1", -0.4, "l1 must be > 0"), ("m2", float("nan"), "m2 must be finite"),
    ("k_s", -1.0, "k_s must be >= 0"), ("g", float("inf"), "g must be finite"), ("J1", 0.0, "J1 must be > 0"),
    ("c2", float("nan"), "c2 must be finite"), ("l_bF", "long", "l_bF must be a number"),
])
def test_invalid_parameters_name_the_parameter(name, value, msg):
    with pytest.raises(ValueError, match=msg):
        Robot.bqr3(**{name: value})


def test_single_state_and_stack_agree(robot):
    q, qd = states(7)
    qdd = RNG.normal(size=(7, 12))
    u = RNG.normal(size=(7, 8))
    f = RNG.normal(size=(7, 4, 2))
    pairs = [
        (robot.mass_matrix, (q,), (12, 12)),
        (robot.coriolis, (q, qd), (12,)),
        (robot.gravity, (q,), (12,)),
        (robot.toe_positions, (q,), (4, 2)),
        (robot.toe_velocities, (q, qd), (4, 2)),
        (robot.toe_jacobians, (q,), (4, 2, 12)),
        (robot.toe_jdot_qd, (q, qd), (4, 2)),
        (robot.body_positions, (q,), (10, 3)),
        (robot.body_velocities, (q, qd), (10, 3)),
        (robot.joint_positions, (q,), (10, 2)),
        (robot.trunk_com, (q,), (2,)),
        (robot.trunk_com_velocity, (q, qd), (2,)),
        (robot.com, (q,), (2,)),
        (robot.com_velocity, (q, qd), (2,)),
        (robot.momentum, (q, qd), (3,)),
        (robot.inverse_dynamics, (q, qd, qdd, f), (12,)),
        (robot.forward_dynamics, (q, qd, u, f), (12,)),
    ]
    for fn, args, shape in pairs:
        stacked = fn(*args)
        assert stacked.shape == (7,) + shape, fn.__name__
        for i in (0, 6):
            single = fn(*(a[i] for a in args))
            assert single.shape == shape
            np.testing.assert_array_equal(single, stacked[i], err_msg=fn.__name__)
    # the fused call runs four states at once and groups its sums differently: round-off
    m, c, g = robot.dynamics_terms(q, qd)
    np.testing.assert_allclose(m, robot.mass_matrix(q), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(c, robot.coriolis(q, qd), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(g, robot.gravity(q), rtol=1e-13, atol=1e-12)
    for i in (0, 6):
        for a, b in zip(robot.dynamics_terms(q[i], qd[i]), (m, c, g)):
            np.testing.assert_array_equal(a, b[i])
    ke, pe = robot.energy(q, qd)
    assert ke.shape == (7,) and isinstance(robot.energy(q[0], qd[0])[0], float)
    terms = robot.energy_terms(q[0], qd[0])
    assert math.isclose(terms["translational"] + terms["rotational"], robot.energy(q[0], qd[0])[0])
    assert math.isclose(terms["spring"], 0.5 * robot.k_s * q[0, 3] ** 2)


def test_large_stack_runs_in_parallel_and_matches_serial(robot):
    q, qd = states(5000)
    m = robot.mass_matrix(q)
    for i in (0, 2500, 4999):
        np.testing.assert_array_equal(m[i], robot.mass_matrix(q[i]))


def test_out_arguments_are_filled_in_place_and_checked(robot):
    q, qd = states(300)
    m = np.empty((300, 12, 12))
    assert robot.mass_matrix(q, out=m) is m
    np.testing.assert_array_equal(m, robot.mass_matrix(q))
    c, g = np.empty((300, 12)), np.empty((300, 12))
    mm = np.empty((300, 12, 12))
    res = robot.dynamics_terms(q, qd, out=(mm, c, g))
    assert res[0] is mm and res[1] is c and res[2] is g
    np.testing.assert_array_equal(c, robot.dynamics_terms(q, qd)[1])
    tau = np.empty((300, 12))
    robot.inverse_dynamics(q, qd, qd, out=tau)
    np.testing.assert_array_equal(tau, robot.inverse_dynamics(q, qd, qd))
    qdd = np.empty(12)
    robot.forward_dynamics(q[0], qd[0], np.zeros(8), out=qdd)
    np.testing.assert_array_equal(qdd, robot.forward_dynamics(q[0], qd[0], np.zeros(8)))
    with pytest.raises(ValueError, match=r"argument out: expected shape \[300, 12\]"):
        robot.gravity(q, out=np.empty((300, 11)))
    with pytest.raises(ValueError, match="argument out: must be a float64 numpy array"):
        robot.gravity(q, out=np.empty((300, 12), dtype=np.float32))
    with pytest.raises(ValueError, match="argument out: must be C-contiguous"):
        robot.gravity(q, out=np.empty((12, 300)).T)
    ro = np.empty((300, 12))
    ro.flags.writeable = False
    with pytest.raises(ValueError, match="argument out: must be writeable"):
        robot.gravity(q, out=ro)
    with pytest.raises(ValueError, match="must not share memory with an input"):
        robot.coriolis(q, qd, out=q)
    with pytest.raises(ValueError, match="tuple of three arrays"):
        robot.dynamics_terms(q, qd, out=m)


def test_inverse_dynamics_splits_into_torques_and_base_residual(robot):
    q, qd = states(1)
    u = RNG.normal(size=8) * 20
    qdd = robot.forward_dynamics(q[0], qd[0], u)
    tau = robot.inverse_dynamics(q[0], qd[0], qdd)
    np.testing.assert_allclose(tau[4:], u, atol=1e-10)
    np.testing.assert_allclose(tau[:4], 0, atol=1e-10)


@pytest.mark.parametrize("bad,msg", [
    (np.zeros(11), r"argument q: expected shape \(12,\) or \(N, 12\), got \(11,\)"),
    (np.zeros((3, 13)), r"argument q: expected shape \(12,\) or \(N, 12\), got \(3, 13\)"),
    (np.zeros((2, 3, 12)), r"argument q: expected shape"),
    (np.full(12, np.nan), r"argument q: entry 0 is NaN"),
    (np.r_[np.zeros(11), np.inf], r"argument q: entry 11 is inf"),
    ("not an array", r"argument q: expected an array of real numbers, got a string"),
    ([[1, 2], [3]], r"argument q: expected an array of numbers"),
])
def test_bad_state_arrays_raise_value_error_naming_the_argument(robot, bad, msg):
    with pytest.raises(ValueError, match=msg):
        robot.mass_matrix(bad)


def test_bad_stack_entries_and_mismatched_stacks(robot):
    q, qd = states(4)
    q[2, 5] = np.nan
    with pytest.raises(ValueError, match="argument q: row 2, entry 5 is NaN"):
        robot.gravity(q)
    q, qd = states(4)
    with pytest.raises(ValueError, match="argument qd: is a stack of 3"):
        robot.coriolis(q, qd[:3])
    with pytest.raises(ValueError, match="argument qd: is a single state"):
        robot.coriolis(q, qd[0])
    with pytest.raises(ValueError, match=r"argument toe_forces: expected shape \(4, 2\)"):
        robot.inverse_dynamics(q[0], qd[0], qd[0], np.zeros(8))
    with pytest.raises(ValueError, match=r"argument u: expected shape \(8,\)"):
        robot.forward_dynamics(q[0], qd[0], np.zeros(12))
    # non-contiguous and integer input are converted, not rejected
    qf = np.asfortranarray(q)
    np.testing.assert_array_equal(robot.gravity(qf), robot.gravity(q))
    assert robot.gravity(np.zeros(12, dtype=int)).shape == (12,)


def stance(robot):
    q = np.array([0, 0.5, 0.05, -0.3, 10 * np.pi / 9, 7 * np.pi / 9, 10 * np.pi / 9, 7 * np.pi / 9, -1.9, -0.8, -1.9, -0.8])
    return q


def test_joint_lock_takes_only_joints_3_to_11():
    """Before: JointLock("x_hB", 0) and JointLock(2, 0) were accepted although only the
    spine and the leg joints (coordinates 3..11) are joints."""
    for joint in ("x_hB", "y_hB", "phi_B", 0, 1, 2, np.int64(2)):
        with pytest.raises(ValueError, match=r"JointLock joint must be a joint, coordinate 3\.\.11.*base coordinates"):
            JointLock(joint, 0.0)
    for joint in (12, -1, True, 3.0, None):
        with pytest.raises(ValueError, match=r"JointLock joint must be a joint, coordinate 3\.\.11"):
            JointLock(joint, 0.0)
    with pytest.raises(ValueError, match="JointLock angle must be finite"):
        JointLock("phi_S", np.inf)
    assert [JointLock(k, 0.0).spec()[1] for k in range(3, 12)] == list(range(3, 12))
    assert JointLock("a_kBR", 0.5).spec() == ("lock", 11, 0.5)


def test_constraint_specs_validate_names_and_values(robot):
    q = stance(robot)
    with pytest.raises(ValueError, match="toe 'XX' is not a toe name"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [ToeContact("XX", (0.0, 0.0))])
    with pytest.raises(ValueError, match="joint 'spine' is not a coordinate name"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [JointLock("spine", 0.0)])
    with pytest.raises(ValueError, match="angle must be finite"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [JointLock("phi_S", np.nan)])
    with pytest.raises(ConstraintError, match="toe BL is held twice"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [ToeContact("BL", (0.0, 0.0)), ToeContact(2, (0.0, 0.0))])
    with pytest.raises(ConstraintError, match="phi_S is constrained twice"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [JointLock("phi_S", 0), JointTrajectory.harmonic("phi_S", amplitude=1, omega=1)])
    with pytest.raises(ValueError, match="must be a ToeContact, JointLock or JointTrajectory"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), ["lock"])
    with pytest.raises(ValueError, match="strictly increasing"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), [JointTrajectory.table("phi_S", [0, 0], [0, 1], [0, 0])])


def test_singular_constraint_set_raises_constraint_error(robot):
    q = stance(robot)
    q[9] = q[11] = 0.0  # stretched back legs, alike: their toes coincide
    P = robot.toe_positions(q)
    cons = [ToeContact("BL", P[2]), ToeContact("BR", P[3]), JointLock("a_hBR", q[10]), JointLock("a_kBR", q[11])]
    with pytest.raises(ConstraintError, match="singular constraint set"):
        robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), cons)
    with pytest.raises(ConstraintError, match="singular constraint set"):
        robot.simulate(q, np.zeros(12), t_end=0.01, constraints=cons)


def test_constrained_multipliers_are_the_ground_forces(robot):
    """A robot standing on its back toes with every joint locked: the two toe forces
    carry the whole weight and the KKT solution satisfies eq. 8 with them."""
    q = stance(robot)
    P = robot.toe_positions(q)
    cons = [ToeContact("BL", P[2]), ToeContact("BR", P[3])] + [JointLock(k, q[k]) for k in range(3, 8)]
    qdd, mu = robot.constrained_dynamics(q, np.zeros(12), np.zeros(8), cons)
    assert mu.shape == (2 * 2 + 5,)
    f = np.zeros((4, 2))
    f[2], f[3] = mu[0:2], mu[2:4]
    tau = robot.inverse_dynamics(q, np.zeros(12), qdd, f)
    # base rows balanced; locked rows carry the lock multipliers; free back joints need no torque
    np.testing.assert_allclose(tau[:3], 0, atol=1e-9)
    np.testing.assert_allclose(tau[3:8], mu[4:], atol=1e-9)
    np.testing.assert_allclose(tau[8:], 0, atol=1e-9)
    # the robot falls (free back joints), so the toes carry less than its weight but push up
    assert 0 < mu[1] + mu[3] < robot.total_mass * robot.g


def test_simulate_returns_trajectory_and_validates_options(robot):
    q = stance(robot)
    P = robot.toe_positions(q)
    cons = [ToeContact("BL", P[2]), ToeContact("BR", P[3])] + [JointLock(k, q[k]) for k in range(3, 8)]
    times = np.linspace(0, 0.05, 11)
    vals = np.tile([0, 0, 0, 0, 30.0, 10.0, 30.0, 10.0], (11, 1))
    tr = robot.simulate(q, np.zeros(12), t_end=0.05, dt=1e-3, constraints=cons, torques=(times, vals))
    assert isinstance(tr, flexspine.Trajectory)
    assert tr.q.shape == (51, 12) and tr.multipliers.shape == (51, 9) and tr.toe_forces.shape == (51, 4, 2)
    np.testing.assert_array_equal(tr.toe_forces[:, 2], tr.multipliers[:, 0:2])
    assert np.all(tr.toe_forces[:, :2] == 0) and tr.event == "t_end"
    np.testing.assert_allclose(tr.u[:, 4:], np.broadcast_to(vals[0, 4:], (51, 4)))
    for kwargs, msg in [
        (dict(t_end=0.05, dt=-1e-3), "dt must be > 0"),
        (dict(t_end=np.nan), "t_end must be finite"),
        (dict(t_end=-1.0), "t_end: must be greater than t0"),
        (dict(t_end=0.05, events=("landing",)), "unknown event 'landing'"),
        (dict(t_end=0.05, torques=(times, vals[:, :7])), r"values \(K, 8\)"),
        (dict(t_end=0.05, torques=(times[::-1], vals)), "strictly increasing"),
        (dict(t_end=0.05, record_every=0), "record_every must be an integer >= 1"),
        (dict(t_end=0.05, stabilization=-3), "stabilization must be >= 0"),
        (dict(t_end=0.05, event_toes=("XX",)), "toe 'XX'"),
        (dict(t_end=1e3, dt=1e-5), "would need .* GB"),
        (dict(t_end=1e3, dt=1e-9), "too many"),
    ]:
        with pytest.raises(ValueError, match=msg):
            robot.simulate(q, np.zeros(12), **kwargs)


def test_simulate_stack_runs_each_initial_state(robot):
    q = stance(robot)
    q0 = np.tile(q, (5, 1))
    q0[:, 1] += np.linspace(0.5, 1.0, 5)
    trs = robot.simulate(q0, np.zeros((5, 12)), t_end=2.0, dt=1e-3,
                         constraints=[JointLock(k, q[k]) for k in range(3, 12)], events="touchdown")
    assert len(trs) == 5
    t_hit = np.array([tr.event_time for tr in trs])
    assert all(tr.event == "touchdown" for tr in trs)
    assert np.all(np.diff(t_hit) > 0)  # dropped from higher, lands later
    with pytest.raises(ValueError, match="recording 5 runs would need"):
        robot.simulate(q0, np.zeros((5, 12)), t_end=2000.0, dt=1e-4)
    # a stack's runs go four at a time through the lane integrator, a single run one at a
    # time: the same run agrees to round-off
    single = robot.simulate(q0[3], np.zeros(12), t_end=2.0, dt=1e-3,
                            constraints=[JointLock(k, q[k]) for k in range(3, 12)], events="touchdown")
    assert single.q.shape == trs[3].q.shape and single.event == trs[3].event
    assert abs(single.event_time - trs[3].event_time) < 1e-12
    np.testing.assert_allclose(single.q, trs[3].q, rtol=0, atol=1e-12)


def test_diverging_simulation_raises_simulation_error(robot):
    q = stance(robot)
    times = np.array([0.0, 1.0])
    vals = np.full((2, 8), 1e200)
    with pytest.raises(flexspine.SimulationError, match="diverged"):
        robot.simulate(q, np.zeros(12), t_end=1.0, dt=1e-3, torques=(times, vals))


def test_type_stubs_match_the_extension():
    """mypy.stubtest compares _core.pyi with the compiled module."""
    out = subprocess.run([sys.executable, "-m", "mypy.stubtest", "flexspine._core"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_simulate_many_runs_each_its_own_constraints_and_times(robot):
    """A sweep of prescribed spine amplitudes and take-off durations in one parallel call
    gives the runs made one by one (to round-off: the runs of one call go four at a time
    through the lane integrator)."""
    q = stance(robot)
    P = robot.toe_positions(q)
    base = [ToeContact("BL", P[2]), ToeContact("BR", P[3])] + [JointLock(k, q[k]) for k in range(4, 8)]
    runs = []
    for amp, T in [(-0.1, 0.1), (-0.3, 0.12), (-0.5, 0.15)]:
        q0 = q.copy()
        q0[3] = amp
        cons = base + [JointTrajectory.harmonic("phi_S", amplitude=amp, omega=np.pi / T)]
        runs.append(dict(q0=q0, qd0=np.zeros(12), t_end=T, constraints=cons,
                         torques=(np.array([0.0, T]), np.tile([0, 0, 0, 0, 20.0, 5.0, 20.0, 5.0], (2, 1)))))
    many = robot.simulate_many(runs, dt=1e-3)
    assert len(many) == 3
    for run, tr in zip(runs, many):
        one = robot.simulate(run["q0"], run["qd0"], t_end=run["t_end"], dt=1e-3, constraints=run["constraints"],
                             torques=run["torques"])
        assert tr.q.shape == one.q.shape
        np.testing.assert_allclose(tr.q, one.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr.toe_forces, one.toe_forces, rtol=0, atol=1e-12 * np.abs(one.toe_forces).max())
        assert tr.t[-1] == pytest.approx(run["t_end"])
        amp = run["q0"][3]
        np.testing.assert_allclose(tr.q[-1, 3], -amp, atol=1e-12)   # half a period: phi_S -> -phi_s0
    with pytest.raises(ValueError, match=r"runs\[1\]: missing keys \['t_end'\]"):
        robot.simulate_many([runs[0], dict(q0=q, qd0=np.zeros(12))])
    with pytest.raises(ValueError, match=r"runs\[0\]: argument q0: expected shape"):
        robot.simulate_many([dict(q0=np.zeros(11), qd0=np.zeros(12), t_end=0.1)])
    bad = dict(runs[1], constraints=base + [ToeContact("BL", P[2])])
    with pytest.raises(ConstraintError, match=r"runs\[1\]: .*toe BL is held twice"):
        robot.simulate_many([runs[0], bad])


def test_new_arrays_of_batched_calls_recycle_their_memory(robot):
    """Batched calls without ``out=`` return ordinary writeable arrays that own their
    memory; a released array's memory serves a later call (no fresh page faults)."""
    rng = np.random.default_rng(11)
    n = 20011                                   # a size no other test uses
    Q, QD = rng.uniform(-3, 3, (n, 12)), rng.uniform(-3, 3, (n, 12))
    ref = (np.empty((n, 12, 12)), np.empty((n, 12)), np.empty((n, 12)))
    robot.dynamics_terms(Q, QD, out=ref)
    M, C, G = robot.dynamics_terms(Q, QD)
    M2, _, _ = robot.dynamics_terms(Q, QD)
    assert M.flags.writeable and M.flags.c_contiguous and M.shape == (n, 12, 12)
    assert not np.shares_memory(M, M2)
    for a, b in zip((M, C, G), ref):
        np.testing.assert_array_equal(a, b)
    M[0, 0, 0] = -1.0                           # arrays alive at the same time are independent
    assert M2[0, 0, 0] == ref[0][0, 0, 0]
    address = M.__array_interface__["data"][0]
    del M, C, G
    M3, C3, G3 = robot.dynamics_terms(Q, QD)
    assert M3.__array_interface__["data"][0] == address      # the released buffer, reused
    np.testing.assert_array_equal(M3, ref[0])                # and fully rewritten
    np.testing.assert_array_equal(G3, ref[2])


def test_motion_samples_equal_the_separate_kinematics_calls_to_the_bit(robot):
    rng = np.random.default_rng(12)
    Q, QD = rng.uniform(-3, 3, (37, 12)), rng.uniform(-3, 3, (37, 12))
    s = robot._motion_samples(Q, QD)
    np.testing.assert_array_equal(s["trunk_com"], robot.trunk_com(Q))
    np.testing.assert_array_equal(s["trunk_com_velocity"], robot.trunk_com_velocity(Q, QD))
    np.testing.assert_array_equal(s["toe_positions"], robot.toe_positions(Q))
    np.testing.assert_array_equal(s["toe_velocities"], robot.toe_velocities(Q, QD))
    for k, v in robot.energy_terms(Q, QD).items():
        np.testing.assert_array_equal(s[k], v)


def test_from_dict_names_missing_parameters_and_bad_input():
    """Before: Robot.from_dict({}) raised TypeError from the dataclass constructor and
    from_dict(None) a TypeError of set()."""
    with pytest.raises(ValueError, match=r"missing required Robot parameter\(s\) \['m_bB', .*'l2'\]; required:"):
        Robot.from_dict({})
    d = Robot.bqr3().to_dict()
    del d["l1"]
    with pytest.raises(ValueError, match=r"missing required Robot parameter\(s\) \['l1'\]"):
        Robot.from_dict(d)
    for bad in (None, [("m_bB", 1.0)], "m_bB", 3):
        with pytest.raises(ValueError, match=r"d must be a dict of Robot parameters"):
            Robot.from_dict(bad)
    with pytest.raises(ValueError, match=r"parameter names must be strings"):
        Robot.from_dict({**Robot.bqr3().to_dict(), 1: 2.0})
    assert Robot.from_dict(dict(flexspine.BQR3)) == Robot.bqr3()


def test_integer_beyond_the_float_range_is_a_value_error():
    """Before: OverflowError leaked from the conversion of 10**400 (found by
    tests/test_hostile_input.py)."""
    with pytest.raises(ValueError, match=r"m_bB must be finite, got inf"):
        Robot.bqr3(m_bB=10**400)
    with pytest.raises(ValueError, match=r"k_s must be finite, got -inf"):
        Robot.bqr3(k_s=-(10**400))


def test_a_robot_pickles_whole():
    """Worker processes and Dask tasks receive the robot itself: parameters, name, description and limits."""
    import pickle

    robot = flexspine.Robot.bqr3(k_s=120.0)
    again = pickle.loads(pickle.dumps(robot))
    assert again == robot and again.limits == robot.limits and again.limits is not None
    assert (again.name, again.description) == (robot.name, robot.description)
    q = np.linspace(-0.3, 0.4, 12)
    assert np.array_equal(again.mass_matrix(q), robot.mass_matrix(q))
