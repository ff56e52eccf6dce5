"""URDF and MJCF export, loaded by the real tools and compared with flexspine.

* URDF: Pinocchio's URDF parser (``buildModelFromXML``); CRBA for M, nonLinearEffects -
  generalised gravity for C, generalised gravity + k_s phi_S e_3 for G (URDF has no
  spring: the model's spring force is added as the tool defines none), toe link frames
  for positions and LOCAL_WORLD_ALIGNED Jacobians.
* MJCF: MuJoCo's compiler (``MjModel.from_xml_string``); ``mj_fullM`` for M,
  ``qfrc_bias`` at qd for C + G without the spring, ``qfrc_passive`` = -k_s phi_S (joint
  stiffness, a passive force in MuJoCo), ``site_xpos`` and ``mj_jacSite`` for the toes.

The tools' world is x-z (z up): a model point (x, y) is the tool's (x, 0, y), and the
toe Jacobian's rows are the tool's rows x and z. Hinges turn about -y, so joint values
are the model's with no sign change (flexspine.export).

States: tests/reference.random_states (base in [-1, 1] m, angles in [-pi, pi], rates in
[-5, 5]), N_STATES per robot. Error: per state ||a - b||_F / ||b||_F over the whole
array, worst state <= RTOL = 1e-12 (the same quantity by different algorithms in double
precision differs by ~1e-15; any modelling difference is far larger). Robots: BQR3
with a spine spring, and the shipped example-long-trunk (explicit CoM offsets and
inertias, k_s = 150).
"""

import os
import subprocess
import sys

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from flexspine import Robot
from flexspine.export import JOINT_NAMES, TOE_SITES, export, to_mjcf, to_urdf
from flexspine.robot_file import load_robot
from reference import random_states

RTOL = 1e-12
N_STATES = 40

ROBOTS = {"bqr3_spring": Robot.bqr3(k_s=120.0), "example-long-trunk": load_robot("example-long-trunk")}


def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot(request):
    return ROBOTS[request.param]


@pytest.fixture(scope="module")
def states():
    Q, QD, _, _, _ = random_states(N_STATES, seed=11)
    return Q, QD


# --------------------------------------------------------------------------- Pinocchio / URDF
def test_urdf_joint_order_is_the_model_order(robot):
    model = pin.buildModelFromXML(robot.to_urdf())
    assert tuple(model.names[i] for i in range(1, model.njoints)) == JOINT_NAMES
    assert model.nq == model.nv == 12
    assert [model.joints[i].idx_q for i in range(1, model.njoints)] == list(range(12))
    assert [model.joints[i].idx_v for i in range(1, model.njoints)] == list(range(12))
    assert model.gravity.linear.tolist() == [0.0, 0.0, -robot.g]
    assert sum(model.inertias[i].mass for i in range(model.njoints)) == pytest.approx(robot.total_mass, rel=1e-15)


def test_urdf_dynamics_and_toes_match_flexspine(robot, states):
    model = pin.buildModelFromXML(robot.to_urdf())
    data = model.createData()
    toes = [model.getFrameId(name, pin.FrameType.BODY) for name in TOE_SITES]
    Q, QD = states
    worst = {"M": 0.0, "C": 0.0, "G": 0.0, "toes": 0.0, "J": 0.0}
    for q, qd in zip(Q, QD):
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        C = pin.nonLinearEffects(model, data, q, qd).copy() - g
        G = g + np.eye(12)[3] * robot.k_s * q[3]        # the spring URDF cannot hold
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        P = np.array([data.oMf[f].translation[[0, 2]] for f in toes])
        J = np.array([pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[[0, 2]]
                      for f in toes])
        assert np.all(np.array([data.oMf[f].translation[1] for f in toes]) == 0.0)
        worst["M"] = max(worst["M"], rel(M, robot.mass_matrix(q)))
        worst["C"] = max(worst["C"], rel(C, robot.coriolis(q, qd)))
        worst["G"] = max(worst["G"], rel(G, robot.gravity(q)))
        worst["toes"] = max(worst["toes"], rel(P, robot.toe_positions(q)))
        worst["J"] = max(worst["J"], rel(J, robot.toe_jacobians(q)))
    assert max(worst.values()) <= RTOL, worst


def test_urdf_visual_geometry():
    text = Robot.bqr3().to_urdf()
    assert text.count("<cylinder ") == 10
    if not hasattr(pin, "buildGeomFromUrdfString"):
        pytest.skip("this Pinocchio has no geometry module")
    model = pin.buildModelFromXML(text)
    geom = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL)
    assert geom.ngeoms == 10


# --------------------------------------------------------------------------- MuJoCo / MJCF
def _mj_names(m):
    return tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt))


@pytest.mark.parametrize("ground", [False, True])
def test_mjcf_joint_order_is_the_model_order(robot, ground):
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf(ground=ground))
    assert _mj_names(m) == JOINT_NAMES and m.nq == m.nv == 12
    assert list(m.jnt_qposadr) == list(range(12)) and list(m.jnt_dofadr) == list(range(12))
    assert float(np.sum(m.body_mass)) == pytest.approx(robot.total_mass, rel=1e-15)
    assert m.nu == 9 and m.nsite == 4
    assert m.jnt_stiffness[3] == robot.k_s and np.count_nonzero(m.jnt_stiffness) == (robot.k_s > 0)
    assert m.opt.gravity.tolist() == [0.0, 0.0, -robot.g]


@pytest.mark.parametrize("ground", [False, True])
def test_mjcf_dynamics_and_toes_match_flexspine(robot, states, ground):
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf(ground=ground))
    d = mujoco.MjData(m)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in TOE_SITES]
    Q, QD = states
    worst = {"M": 0.0, "C": 0.0, "G": 0.0, "spring": 0.0, "toes": 0.0, "J": 0.0}
    jacp = np.zeros((3, 12))
    for q, qd in zip(Q, QD):
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        M = np.zeros((12, 12))
        mujoco.mj_fullM(m, d, M)
        G = d.qfrc_bias - d.qfrc_passive              # gravity, and the spring as a passive force
        spring = -d.qfrc_passive
        P = d.site_xpos[sites][:, [0, 2]].copy()
        J = []
        for s in sites:
            mujoco.mj_jacSite(m, d, jacp, None, s)
            J.append(jacp[[0, 2]].copy())
        d.qvel[:] = qd
        mujoco.mj_forward(m, d)
        C = d.qfrc_bias - (G + d.qfrc_passive)        # bias = C + gravity part
        worst["M"] = max(worst["M"], rel(M, robot.mass_matrix(q)))
        worst["C"] = max(worst["C"], rel(C, robot.coriolis(q, qd)))
        worst["G"] = max(worst["G"], rel(G, robot.gravity(q)))
        if robot.k_s:
            worst["spring"] = max(worst["spring"], rel(spring, np.eye(12)[3] * robot.k_s * q[3]))
        worst["toes"] = max(worst["toes"], rel(P, robot.toe_positions(q)))
        worst["J"] = max(worst["J"], rel(np.array(J), robot.toe_jacobians(q)))
    assert max(worst.values()) <= RTOL, worst


def test_mjcf_ground_contacts_only_toes_with_floor():
    robot = Robot.bqr3()
    r = 0.001
    m = mujoco.MjModel.from_xml_string(to_mjcf(robot, ground=True, toe_radius=r, friction=0.7))
    d = mujoco.MjData(m)
    # standing pose: trunk level, legs straight down (hip -pi/2, knee 0), toes exactly on the ground
    q = np.zeros(12)
    q[1] = robot.l1 + robot.l2
    q[4:12] = [-np.pi / 2, 0.0] * 4
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    assert np.allclose(robot.toe_positions(q)[:, 1], 0.0, atol=1e-15)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    toe_geoms = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, s) for s in TOE_SITES}
    pairs = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in d.contact[:d.ncon]}
    assert d.ncon == 4 and all(floor in p and (set(p) - {floor}) <= toe_geoms for p in pairs)
    assert np.allclose([c.dist for c in d.contact[:d.ncon]], 0.0, atol=1e-15)  # toe height 0 = touching
    assert all(c.dim == 3 and c.friction[0] == 0.7 for c in d.contact[:d.ncon])
    # lifted by 1 cm: no contact at all (capsules never collide)
    d.qpos[1] += 0.01
    mujoco.mj_forward(m, d)
    assert d.ncon == 0


def test_mjcf_options_are_checked():
    robot = Robot.bqr3()
    for kwargs, msg in [({"friction": 0.0}, "friction must be > 0"), ({"toe_radius": -1.0}, "toe_radius"),
                        ({"timestep": float("nan")}, "timestep must be finite"),
                        ({"contact_timeconst": 1e-4}, "at least two steps")]:
        with pytest.raises(ValueError, match=msg):
            to_mjcf(robot, ground=True, **kwargs)
    with pytest.raises(ValueError, match="format must be one of"):
        export(robot, "x.obj", "obj")
    with pytest.raises(ValueError, match="mjcf format only"):
        export(robot, "x.urdf", "urdf", ground=True)


def test_names_are_checked_and_descriptions_escaped():
    # a name with markup is refused (exportable names: NAME_PATTERN, stated in the message) ...
    robot = Robot.bqr3().replace()
    object.__setattr__(robot, "name", 'a "b" <c> & -- d')
    for to_text in (to_mjcf, to_urdf):
        with pytest.raises(ValueError, match="cannot be exported: a name has 1 to 128 characters"):
            to_text(robot)
    # ... while the widest valid name and a description full of markup come through unchanged
    object.__setattr__(robot, "name", "a-b_c.d+e -- f")
    object.__setattr__(robot, "description", 'a "b" <c> & -- d --> e ---> <!-- f -')
    mujoco.MjModel.from_xml_string(robot.to_mjcf())
    assert pin.buildModelFromXML(robot.to_urdf()).name == "a-b_c.d+e -- f"


# --------------------------------------------------------------------------- command line
def test_export_command_writes_files_atomically(tmp_path):
    from flexspine.cli import main

    urdf, mjcf = tmp_path / "r.urdf", tmp_path / "r.xml"
    assert main(["export", "--format", "urdf", "--robot", "example-long-trunk", "-o", str(urdf)]) == 0
    assert main(["export", "--format", "mjcf", "--ground", "--friction", "0.8", "-o", str(mjcf)]) == 0
    assert urdf.read_text() == to_urdf(load_robot("example-long-trunk"))
    assert mjcf.read_text() == to_mjcf(Robot.bqr3(), ground=True, friction=0.8)
    assert sorted(os.listdir(tmp_path)) == ["r.urdf", "r.xml"]   # no temporary files left


@pytest.mark.parametrize("argv,message", [
    (["export", "--format", "sdf", "-o", "x"], "invalid choice: 'sdf'"),
    (["export", "--format", "urdf"], "-o"),
    (["export", "--format", "urdf", "--ground", "-o", "OUT"], "--ground and --friction apply to --format mjcf"),
    (["export", "--format", "mjcf", "--friction", "-1", "-o", "OUT"], "--friction"),
    (["export", "--format", "mjcf", "-o", "MISSING/x.xml"], "folder"),
    (["export", "--format", "mjcf", "--robot", "nope.toml", "-o", "OUT"], "--robot: nope.toml"),
])
def test_export_command_bad_input_exits_2(tmp_path, capsys, argv, message):
    from flexspine.cli import main

    argv = [a.replace("OUT", str(tmp_path / "o.xml")).replace("MISSING", str(tmp_path / "missing")) for a in argv]
    with pytest.raises(SystemExit) if message in ("invalid choice: 'sdf'", "-o") else _no_raise():
        assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_docstring_examples_run():
    import doctest

    import flexspine.export

    result = doctest.testmod(flexspine.export)
    assert result.attempted >= 4 and result.failed == 0


def test_export_script_entry_point(tmp_path):
    out = tmp_path / "b.urdf"
    subprocess.run([sys.executable, "-m", "flexspine", "export", "--format", "urdf", "-o", str(out)], check=True)
    assert pin.buildModelFromXML(out.read_text()).nq == 12


def test_mujoco_takeoff_example_agrees_with_flexspine_under_high_friction():
    """The exported MJCF with ground, driven by u_rigid (rigid trunk, case 3): with ample friction the
    unilateral MuJoCo contact gives the bilateral full model's v_G at T_TO (docs/model.md 8: 0.012 m/s)."""
    import importlib.util

    here = os.path.join(os.path.dirname(__file__), "..", "examples", "mujoco_takeoff.py")
    spec = importlib.util.spec_from_file_location("mujoco_takeoff", here)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    from flexspine import paper

    case = paper.table5()[2]
    plan = example.TORQUE_SOURCES["paper"](case, Robot.bqr3(), 1e-4)
    ref = example.flexspine_reference(plan)
    mj = example.run_mujoco(plan.robot, plan, friction=3.0)
    assert np.linalg.norm(mj["v_G"] - ref["v_G"]) < 0.03, (mj["v_G"], ref["v_G"])
    assert abs(mj["last_contact"] - plan.T_TO) < 2e-3 and mj["slip"] < 0.01
    low = example.run_mujoco(plan.robot, plan, friction=0.5)
    assert low["mu_loaded"] <= 0.5 + 1e-6 and low["slip"] > 0.1   # Coulomb's bound holds; the toe slides


def test_exported_mjcf_equals_the_hand_built_reference():
    """The export and tests/reference/mujoco_model.py (built by hand from docs/model.md) give the same
    MuJoCo dynamics: mass matrix, bias and passive forces at random states."""
    from reference import make_params
    from reference import mujoco_model as mjm

    robot = load_robot("example-long-trunk")
    ref = mjm.build(make_params(robot.to_dict()))
    ours = mujoco.MjModel.from_xml_string(robot.to_mjcf())
    d_ref, d_ours = mujoco.MjData(ref), mujoco.MjData(ours)
    Q, QD, _, _, _ = random_states(10, seed=5)
    for q, qd in zip(Q, QD):
        assert rel(mjm.mass_matrix(ours, d_ours, q), mjm.mass_matrix(ref, d_ref, q)) <= RTOL
        assert rel(mjm.bias(ours, d_ours, q, qd), mjm.bias(ref, d_ref, q, qd)) <= RTOL
        assert rel(mjm.passive(ours, d_ours, q, qd), mjm.passive(ref, d_ref, q, qd)) <= RTOL


def test_mujoco_takeoff_consistent_plan_lifts_off_as_planned_with_ample_friction():
    """The consistent rigid-trunk plan (docs/model.md 8) driven open loop in MuJoCo, real unilateral Coulomb
    contact, 1 mm toe spheres, stiff contact (case 4, mu = 2 > the high-force demand 0.91): v_G at T_TO
    within 1 % of plan.v_G_liftoff (measured 0.13 %), the toes stick (< 5 mm of travel: rolling of the
    sphere), let go within 2 ms of T_TO, and the spine lock carries the plan's spine_torque (RMS within
    5 % of its peak). With mu = 0.5 the toe slides and v_G,y is lost (docs/model.md 8: ~40 %)."""
    import importlib.util

    here = os.path.join(os.path.dirname(__file__), "..", "examples", "mujoco_takeoff.py")
    spec = importlib.util.spec_from_file_location("mujoco_takeoff", here)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    from flexspine import paper

    plan = example.TORQUE_SOURCES["consistent"](paper.table5()[3], Robot.bqr3(), 1e-4)
    v_plan = plan.v_G_liftoff
    mj = example.run_mujoco(plan.robot, plan, friction=2.0)
    assert np.linalg.norm(mj["v_G"] - v_plan) <= 0.01 * np.linalg.norm(v_plan), (mj["v_G"], v_plan)
    assert mj["slip"] < 5e-3 and abs(mj["last_contact"] - plan.duration) < 2e-3
    assert mj["mu_half_peak"] <= 2.0 + 1e-9
    assert abs(mj["mu_half_peak"] - plan.diagnostics.mu_high_force) < 0.02   # the plan's push-off ratio
    assert mj["spine_lock_rms"] < 0.05 * np.max(np.abs(plan.spine_torque))
    low = example.run_mujoco(plan.robot, plan, friction=0.5)
    assert low["mu_loaded"] <= 0.5 + 1e-6 and low["slip"] > 0.1 and low["v_G"][1] < 0.7 * v_plan[1]


# --------------------------------------------------------------------------- limits and rotors
def _limited_robot():
    """BQR3 with its limits, a passive spine and per-joint rotor inertias."""
    from flexspine.limits import cheetah3_rotor_inertias

    base = Robot.bqr3(k_s=120.0)
    lim = base.limits.replace_joint("phi_S", motor=None).with_rotor_inertia(
        {k: v for k, v in cheetah3_rotor_inertias().items() if k != "phi_S"})
    return base.replace(limits=lim)


def test_mjcf_round_trips_the_ranges_motors_and_rotors():
    robot = _limited_robot()
    lim = robot.limits
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf(ground=True))
    assert m.jnt_limited.tolist() == [0, 0, 0] + [1] * 9
    assert m.jnt_range[3:].tolist() == [[j.lo, j.hi] for j in lim.joints]            # exact doubles
    assert m.dof_armature.tolist() == robot.armature.tolist()
    # actuators only where a motor is, clipped to its peak torque
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(m.nu)]
    assert names == [f"u_{n[4:]}" for n in JOINT_NAMES[4:]] and m.nu == 8
    peaks = [j.motor.peak_torque for j in lim.joints[1:]]
    assert m.actuator_ctrlrange.tolist() == [[-p, p] for p in peaks]
    assert m.actuator_forcerange.tolist() == [[-p, p] for p in peaks]
    assert m.actuator_trnid[:, 0].tolist() == list(range(4, 12))
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert m.geom_friction[floor, 0] == lim.mu                                  # the limits' mu
    # the limits off: no ranges, no clipping, nine actuators; the rotors stay (dynamics)
    free = mujoco.MjModel.from_xml_string(robot.to_mjcf(limits=False))
    assert not free.jnt_limited.any() and free.nu == 9 and not free.actuator_ctrllimited.any()
    assert free.dof_armature.tolist() == robot.armature.tolist()


def test_mjcf_ranges_act_as_stops_in_mujoco():
    # the spine driven at 3 rad/s towards its upper end (+60 deg) stops there: MuJoCo's soft
    # joint limit (solreflimit 2 ms) lets it pass by 2.3 mrad (the default 0.02 s by 22 mrad),
    # the unlimited file by 210 mrad
    robot = Robot.bqr3()
    hi = robot.limits["phi_S"].hi
    out = {}
    for limited in (True, False):
        m = mujoco.MjModel.from_xml_string(robot.to_mjcf(limits=limited, timestep=1e-4))
        m.opt.gravity[:] = 0.0
        d = mujoco.MjData(m)
        d.qpos[:] = [0, .5, 0, hi - 0.05, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8]
        d.qvel[3] = 3.0
        peak = -np.inf
        for _ in range(1000):
            mujoco.mj_step(m, d)
            peak = max(peak, d.qpos[3])
        out[limited] = peak
    assert out[True] < hi + 0.005 and out[False] > hi + 0.1, out


def test_urdf_round_trips_the_ranges_and_motors():
    import xml.etree.ElementTree as ET

    robot = _limited_robot()
    lim = robot.limits
    text = robot.to_urdf()
    limits = {j.get("name"): j.find("limit") for j in ET.fromstring(text).iter("joint") if j.find("limit") is not None}
    for k, name in enumerate(JOINT_NAMES[3:], start=3):
        el, jl = limits[name], lim[k]
        assert (float(el.get("lower")), float(el.get("upper"))) == (jl.lo, jl.hi)
        want = (0.0, 0.0) if jl.motor is None else (jl.motor.peak_torque, jl.motor.no_load_speed)
        assert (float(el.get("effort")), float(el.get("velocity"))) == want
    model = pin.buildModelFromXML(text)
    assert model.lowerPositionLimit[3:].tolist() == lim.lo.tolist()
    assert model.upperPositionLimit[3:].tolist() == lim.hi.tolist()
    assert model.effortLimit[4:].tolist() == [j.motor.peak_torque for j in lim.joints[1:]]
    assert model.velocityLimit[4:].tolist() == [j.motor.no_load_speed for j in lim.joints[1:]]
    assert "armature" in text and "q05_a_kFL 0.0680258525024922" in text            # rotors in words
    # without limits: the placeholders, as the format needs some
    bare = pin.buildModelFromXML(to_urdf(robot, limits=False))
    assert bare.upperPositionLimit[3:].tolist() == [2 * np.pi] * 9
    assert pin.buildModelFromXML(robot.replace(limits=None).to_urdf()).upperPositionLimit[3:].tolist() == \
        [2 * np.pi] * 9


def test_export_limits_option_is_checked(tmp_path):
    with pytest.raises(ValueError, match="limits"):
        to_mjcf(Robot.bqr3(), limits="yes")
    with pytest.raises(ValueError, match="limits"):
        to_urdf(Robot.bqr3(), limits=None)
    path = export(Robot.bqr3(), str(tmp_path / "r.xml"), "mjcf", limits=False)
    assert "range=" not in open(path).read()
