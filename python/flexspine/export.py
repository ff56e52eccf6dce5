"""URDF and MJCF export of the planar 12-DOF quadruped (MODEL.md sections 1-4).

Both files describe the same multibody as :class:`flexspine.Robot`, so Pinocchio, MuJoCo,
Drake and other tools compute the same M(q), C(q, qd), G(q), toe positions and toe
Jacobians (checked in ``tests/test_export.py`` against Pinocchio's URDF parser and
MuJoCo's MJCF compiler to 1e-12).

Mapping from the model's plane to the tools' 3-D world
------------------------------------------------------
The model is planar in x-y with y up (MODEL.md 1); the tools are 3-D with z up, so the
model's plane is the tools' **x-z plane**:

* a model point (x, y) is the tool point (x, 0, y); gravity (0, -g) is (0, 0, -g);
* a counter-clockwise model angle (x turning towards y) turns the tool's x towards +z,
  a rotation about **-y**. Every hinge has the axis (0, -1, 0), so **every joint angle,
  rate and torque of the files equals the model's, sign included**;
* the base is three joints in MODEL.md's order: a slide along x (``x_hB``), a slide
  along z (``y_hB``) and a hinge (``phi_B``), all at the back hip H_B;
* joints are named ``q00_x_hB, q01_y_hB, q02_phi_B, q03_phi_S, q04_a_hFL, ...,
  q11_a_kBR`` (the coordinate index and MODEL.md's name), in the file in that order, so
  the tools' joint order is the model's generalised coordinates one to one: MuJoCo's
  ``qpos``, ``qvel``, ``qfrc_*`` and Pinocchio's ``q``, ``v`` (URDF parsers order sibling
  joints by name, which the index prefix makes the same order);
* toes are MJCF sites and URDF links (``toe_FL``, ``toe_FR``, ``toe_BL``, ``toe_BR``,
  fixed at l2 along each shank); the model's toe Jacobian J_i (2 x 12) is rows x and z of
  the tool's translational Jacobian (MuJoCo ``mj_jacSite``, Pinocchio
  ``LOCAL_WORLD_ALIGNED``).

Bodies and springs
------------------
Each body is the model's rod along its joint frame's x axis: mass m, centre of mass at
(c, 0, 0) and rotational inertia J about every axis through the CoM (only the inertia
about the plane's normal acts in planar motion; J J J is a valid 3-D inertia). The
base's two slide joints carry massless links in URDF (``base_x``, ``base_xz``); in MJCF
all three base joints belong to the rear-trunk body. Left and right legs lie in the
same plane (no lateral offset), as in the model.

The spine spring is the MJCF joint ``stiffness`` k_s with ``springref = 0``: MuJoCo
reports it in ``qfrc_passive = -k_s phi_S`` (not in ``qfrc_bias``), so the model's
G = ``qfrc_bias - qfrc_passive`` (at zero velocity). URDF has no springs: the spine's
stiffness is written in a comment and tools reading URDF must add ``k_s phi_S`` to row
3 of G themselves. Joint limits in URDF are required by the format; they are wide
(angles +-2 pi, slides +-1000 m) and not part of the model. MJCF joints have no limits.

Visual geometry: capsules along each link in MJCF (URDF has no capsule: cylinders),
``contype = conaffinity = 0`` so they never collide. Actuators: MJCF ``motor`` on the
eight leg joints (``u_a_hFL`` ... ``u_a_kBR``, gear 1: ``ctrl`` is the torque u of
MODEL.md 4 in N m, the model's B = [0; I_8]) and on the spine (``u_phi_S``), for a
spine actuator beyond the spring; URDF joints carry an effort limit only.

With ``ground=True`` the MJCF also has a floor plane and a sphere of radius
``toe_radius`` centred at each toe (Coulomb friction ``friction``, elliptic cone). The
floor is placed at z = -toe_radius, so that a sphere touches it exactly when the model's
toe height is 0 (MODEL.md 4's contact condition).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Dict, List, Tuple
from xml.sax.saxutils import quoteattr

from ._atomic import atomic_write_file

if TYPE_CHECKING:  # pragma: no cover
    from .robot import Robot

__all__ = ["JOINT_NAMES", "TOE_SITES", "FORMATS", "to_urdf", "to_mjcf", "export"]

#: Joint names of both files, in the order of MODEL.md section 2 (coordinate index first).
JOINT_NAMES: Tuple[str, ...] = tuple(f"q{i:02d}_{n}" for i, n in enumerate(
    ("x_hB", "y_hB", "phi_B", "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR", "a_hBL", "a_kBL", "a_hBR", "a_kBR")))
#: Toe site (MJCF) / link (URDF) names, toes FL, FR, BL, BR.
TOE_SITES: Tuple[str, ...] = ("toe_FL", "toe_FR", "toe_BL", "toe_BR")
#: Formats of :func:`export`.
FORMATS = ("urdf", "mjcf")
#: Radii of the visual capsules [m]: trunk segments, legs.
TRUNK_RADIUS = 0.04
LEG_RADIUS = 0.015

_LEGS = (("FL", 4), ("FR", 6), ("BL", 8), ("BR", 10))


def _f(x: float) -> str:
    """A float as XML text that reads back to the same double."""
    return repr(float(x))


def _params(robot: "Robot") -> Dict[str, float]:
    return {k: float(v) for k, v in robot.to_dict().items()}


def _comment(text: str) -> str:
    """``text`` made safe for an XML comment."""
    return text.replace("--", "- -").replace("\n", " ")


# --------------------------------------------------------------------------- URDF
def to_urdf(robot: "Robot") -> str:
    """URDF text of ``robot``: the planar base as three joints, the model's joint order.

    See the module docstring for the mapping of coordinates (no sign change: hinges about
    -y). URDF has no spring element: the spine stiffness ``k_s`` is stated in a comment;
    add ``k_s phi_S`` to row 3 of the tool's gravity vector to get the model's G.

    Parameters
    ----------
    robot : Robot
        The robot (its ``name`` becomes the URDF robot name).

    Returns
    -------
    str
        The URDF document.

    Examples
    --------
    >>> from flexspine import Robot
    >>> text = Robot.bqr3().to_urdf()
    >>> text.count("<joint "), text.count('type="revolute"')
    (16, 10)
    """
    p = _params(robot)
    two_pi = _f(2 * math.pi)
    out: List[str] = [
        '<?xml version="1.0"?>',
        f"<!-- {_comment(robot.name)}: planar flexible-spine quadruped exported by flexspine. -->",
        f"<!-- {_comment(robot.description)} -->" if robot.description else "",
        "<!-- The model's plane x-y (y up) is this file's x-z plane (z up); hinges turn about -y, so joint",
        "     angles equal the model's. Joint qNN is generalised coordinate NN of the model.",
        f"     Spine spring (not expressible in URDF): k_s = {_f(p['k_s'])} N m/rad on q03_phi_S,",
        "     potential k_s phi_S^2 / 2. Joint limits are placeholders, not part of the model. -->",
        f"<robot name={quoteattr(robot.name)}>",
        '  <link name="world"/>',
    ]
    out = [line for line in out if line]

    def joint(name: str, kind: str, parent: str, child: str, x: float, axis: str, effort: float) -> None:
        lim = ("-1000.0", "1000.0") if kind == "prismatic" else ("-" + two_pi, two_pi)
        out.extend([
            f'  <joint name="{name}" type="{kind}">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_f(x)} 0 0" rpy="0 0 0"/>',
            f'    <axis xyz="{axis}"/>',
            f'    <limit lower="{lim[0]}" upper="{lim[1]}" effort="{_f(effort)}" velocity="1000.0"/>',
            "  </joint>",
        ])

    def link(name: str, m: float, c: float, J: float, length: float, radius: float) -> None:
        out.extend([
            f'  <link name="{name}">',
            "    <inertial>",
            f'      <origin xyz="{_f(c)} 0 0" rpy="0 0 0"/>',
            f'      <mass value="{_f(m)}"/>',
            f'      <inertia ixx="{_f(J)}" ixy="0" ixz="0" iyy="{_f(J)}" iyz="0" izz="{_f(J)}"/>',
            "    </inertial>",
            "    <visual>",
            f'      <origin xyz="{_f(length / 2)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>',
            f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>',
            "    </visual>",
            "  </link>",
        ])

    joint(JOINT_NAMES[0], "prismatic", "world", "base_x", 0.0, "1 0 0", 0.0)
    out.append('  <link name="base_x"/>')
    joint(JOINT_NAMES[1], "prismatic", "base_x", "base_xz", 0.0, "0 0 1", 0.0)
    out.append('  <link name="base_xz"/>')
    joint(JOINT_NAMES[2], "revolute", "base_xz", "bB", 0.0, "0 -1 0", 0.0)
    link("bB", p["m_bB"], p["c_bB"], p["J_bB"], p["l_bB"], TRUNK_RADIUS)
    joint(JOINT_NAMES[3], "revolute", "bB", "bF", p["l_bB"], "0 -1 0", 1e4)
    link("bF", p["m_bF"], p["c_bF"], p["J_bF"], p["l_bF"], TRUNK_RADIUS)
    for leg, k in _LEGS:
        parent, hip_x = ("bF", p["l_bF"]) if leg[0] == "F" else ("bB", 0.0)
        joint(JOINT_NAMES[k], "revolute", parent, f"thigh_{leg}", hip_x, "0 -1 0", 1e4)
        link(f"thigh_{leg}", p["m1"], p["c1"], p["J1"], p["l1"], LEG_RADIUS)
        joint(JOINT_NAMES[k + 1], "revolute", f"thigh_{leg}", f"shank_{leg}", p["l1"], "0 -1 0", 1e4)
        link(f"shank_{leg}", p["m2"], p["c2"], p["J2"], p["l2"], LEG_RADIUS)
        out.extend([
            f'  <joint name="toe_{leg}_fixed" type="fixed">',
            f'    <parent link="shank_{leg}"/>',
            f'    <child link="toe_{leg}"/>',
            f'    <origin xyz="{_f(p["l2"])} 0 0" rpy="0 0 0"/>',
            "  </joint>",
            f'  <link name="toe_{leg}"/>',
        ])
    out.append("</robot>")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- MJCF
def to_mjcf(robot: "Robot", ground: bool = False, *, friction: float = 1.0, toe_radius: float = 0.001,
            timestep: float = 1e-4, contact_timeconst: float = 0.002) -> str:
    """MJCF text of ``robot`` (MuJoCo), optionally with a floor and toe contact spheres.

    Parameters
    ----------
    robot : Robot
        The robot (its ``name`` becomes the MJCF model name).
    ground : bool
        Add a floor (plane at z = -toe_radius) and a contact sphere at each toe.
    friction : float
        Coulomb friction coefficient mu of the toe-floor contact (> 0; ground only).
    toe_radius : float
        Radius of the toe spheres [m] (> 0; ground only).
    timestep : float
        MuJoCo's step [s] (> 0); the integrator is RK4.
    contact_timeconst : float
        Time constant of the contact's spring-damper [s] (``solref``, critically damped;
        MuJoCo wants at least two steps; ground only).

    Returns
    -------
    str
        The MJCF document.

    Raises
    ------
    ValueError
        An option out of range (named in the message).

    Examples
    --------
    >>> from flexspine import Robot
    >>> text = Robot.bqr3(k_s=120.0).to_mjcf(ground=True)
    >>> 'stiffness="120.0" springref="0"' in text, text.count('<geom name="toe_')
    (True, 4)
    """
    from ._validate import as_finite

    friction = as_finite("friction", friction, positive=True)
    toe_radius = as_finite("toe_radius", toe_radius, positive=True)
    timestep = as_finite("timestep", timestep, positive=True)
    contact_timeconst = as_finite("contact_timeconst", contact_timeconst, positive=True)
    if ground and contact_timeconst < 2 * timestep:
        raise ValueError(f"contact_timeconst = {contact_timeconst:g} s must be at least two steps "
                         f"(2 timestep = {2 * timestep:g} s)")
    p = _params(robot)

    def inertial(m: float, c: float, J: float) -> str:
        return f'<inertial pos="{_f(c)} 0 0" mass="{_f(m)}" diaginertia="{_f(J)} {_f(J)} {_f(J)}"/>'

    def capsule(name: str, length: float, radius: float, rgba: str) -> str:
        return (f'<geom name="{name}" type="capsule" fromto="0 0 0 {_f(length)} 0 0" size="{_f(radius)}" '
                f'rgba="{rgba}"/>')

    def leg(side: str, k: int, hip_x: float, ind: str) -> List[str]:
        toe = [f'{ind}    <site name="toe_{side}" pos="{_f(p["l2"])} 0 0"/>']
        if ground:
            toe.append(f'{ind}    <geom name="toe_{side}" class="toe" pos="{_f(p["l2"])} 0 0"/>')
        rgba = "0.2 0.4 0.8 1" if side.endswith("L") else "0.8 0.4 0.2 1"
        return [
            f'{ind}<body name="thigh_{side}" pos="{_f(hip_x)} 0 0">',
            f'{ind}  <joint name="{JOINT_NAMES[k]}" type="hinge" axis="0 -1 0"/>',
            f"{ind}  {inertial(p['m1'], p['c1'], p['J1'])}",
            f"{ind}  {capsule('thigh_' + side, p['l1'], LEG_RADIUS, rgba)}",
            f'{ind}  <body name="shank_{side}" pos="{_f(p["l1"])} 0 0">',
            f'{ind}    <joint name="{JOINT_NAMES[k + 1]}" type="hinge" axis="0 -1 0"/>',
            f"{ind}    {inertial(p['m2'], p['c2'], p['J2'])}",
            f"{ind}    {capsule('shank_' + side, p['l2'], LEG_RADIUS, rgba)}",
            *toe,
            f"{ind}  </body>",
            f"{ind}</body>",
        ]

    solref = f"{_f(contact_timeconst)} 1"
    lines = [
        f"<mujoco model={quoteattr(robot.name)}>",
        f"  <!-- {_comment(robot.name)}: planar flexible-spine quadruped exported by flexspine. -->",
    ]
    if robot.description:
        lines.append(f"  <!-- {_comment(robot.description)} -->")
    lines += [
        "  <!-- The model's plane x-y (y up) is the x-z plane here; hinges turn about -y, so qpos, qvel and",
        "       generalised forces are the model's coordinates in MODEL.md order (joint qNN = coordinate NN).",
        "       Spine spring: joint stiffness (qfrc_passive = -k_s phi_S). ctrl of u_* = joint torque [N m]. -->",
        '  <compiler angle="radian" autolimits="true" inertiafromgeom="false" balanceinertia="false"/>',
        f'  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 0 {_f(-p["g"])}"'
        + (' cone="elliptic"/>' if ground else "/>"),
        "  <default>",
        '    <geom contype="0" conaffinity="0" group="1"/>',
    ]
    if ground:
        lines += [
            '    <default class="toe">',
            f'      <geom type="sphere" size="{_f(toe_radius)}" contype="2" conaffinity="1" condim="3" group="0"',
            f'            friction="{_f(friction)} 0 0" solref="{solref}" rgba="0.1 0.1 0.1 1"/>',
            "    </default>",
        ]
    lines += ["  </default>", "  <worldbody>"]
    if ground:
        lines += [
            '    <light name="sun" pos="0 -3 3" dir="0 1 -1"/>',
            f'    <geom name="floor" type="plane" pos="0 0 {_f(-toe_radius)}" size="50 2 0.1" contype="1" '
            f'conaffinity="2" condim="3" group="0" friction="{_f(friction)} 0 0" solref="{solref}" '
            'rgba="0.85 0.85 0.8 1"/>',
        ]
    lines += [
        '    <body name="bB" pos="0 0 0">',
        f'      <joint name="{JOINT_NAMES[0]}" type="slide" axis="1 0 0"/>',
        f'      <joint name="{JOINT_NAMES[1]}" type="slide" axis="0 0 1"/>',
        f'      <joint name="{JOINT_NAMES[2]}" type="hinge" axis="0 -1 0"/>',
        f"      {inertial(p['m_bB'], p['c_bB'], p['J_bB'])}",
        f"      {capsule('bB', p['l_bB'], TRUNK_RADIUS, '0.5 0.5 0.5 1')}",
        f'      <body name="bF" pos="{_f(p["l_bB"])} 0 0">',
        f'        <joint name="{JOINT_NAMES[3]}" type="hinge" axis="0 -1 0" stiffness="{_f(p["k_s"])}" '
        'springref="0"/>',
        f"        {inertial(p['m_bF'], p['c_bF'], p['J_bF'])}",
        f"        {capsule('bF', p['l_bF'], TRUNK_RADIUS, '0.6 0.6 0.6 1')}",
        *leg("FL", 4, p["l_bF"], "        "),
        *leg("FR", 6, p["l_bF"], "        "),
        "      </body>",
        *leg("BL", 8, 0.0, "      "),
        *leg("BR", 10, 0.0, "      "),
        "    </body>",
        "  </worldbody>",
        "  <actuator>",
    ]
    for k in range(3, 12):
        lines.append(f'    <motor name="u_{JOINT_NAMES[k][4:]}" joint="{JOINT_NAMES[k]}" gear="1"/>')
    lines += ["  </actuator>", "</mujoco>"]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- files
def export(robot: "Robot", path: str, fmt: str, *, ground: bool = False, **mjcf_options: float) -> str:
    """Write ``robot`` as ``fmt`` ("urdf" or "mjcf") to ``path``; returns the absolute path.

    The file is replaced whole or not at all (``flexspine._atomic.atomic_write_file``).

    Parameters
    ----------
    robot : Robot
        The robot to write.
    path : str
        Output file; its folder must exist.
    fmt : {"urdf", "mjcf"}
        The format.
    ground : bool
        MJCF only: add a floor and toe contact spheres (:func:`to_mjcf`).
    **mjcf_options
        MJCF only: ``friction``, ``toe_radius``, ``timestep``, ``contact_timeconst`` of
        :func:`to_mjcf`.

    Returns
    -------
    str
        The absolute path written.

    Raises
    ------
    ValueError
        An unknown format, MJCF options with ``fmt="urdf"``, a bad option, or a folder
        that does not exist or cannot be written.

    Examples
    --------
    >>> import tempfile, os
    >>> from flexspine import Robot
    >>> folder = tempfile.mkdtemp()
    >>> os.path.basename(export(Robot.bqr3(), os.path.join(folder, "bqr3.xml"), "mjcf"))
    'bqr3.xml'
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    if fmt == "urdf":
        if ground or mjcf_options:
            raise ValueError("ground and MJCF options apply to the mjcf format only")
        text = to_urdf(robot)
    else:
        text = to_mjcf(robot, ground=ground, **mjcf_options)
    with atomic_write_file(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    return os.path.abspath(path)
