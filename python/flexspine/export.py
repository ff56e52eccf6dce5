"""URDF and MJCF export of the planar 12-DOF quadruped (docs/model.md sections 1-4).

Both files describe the same multibody as :class:`flexspine.Robot`, so Pinocchio, MuJoCo,
Drake and other tools compute the same M(q), C(q, qd), G(q), toe positions and toe
Jacobians (checked in ``tests/test_export.py`` against Pinocchio's URDF parser and
MuJoCo's MJCF compiler to 1e-12).

Mapping from the model's plane to the tools' 3-D world
------------------------------------------------------
The model is planar in x-y with y up (docs/model.md 1); the tools are 3-D with z up, so the
model's plane is the tools' **x-z plane**:

* a model point (x, y) is the tool point (x, 0, y); gravity (0, -g) is (0, 0, -g);
* a counter-clockwise model angle (x turning towards y) turns the tool's x towards +z,
  a rotation about **-y**. Every hinge has the axis (0, -1, 0), so **every joint angle,
  rate and torque of the files equals the model's, sign included**;
* the base is three joints in docs/model.md's order: a slide along x (``x_hB``), a slide
  along z (``y_hB``) and a hinge (``phi_B``), all at the back hip H_B;
* joints are named ``q00_x_hB, q01_y_hB, q02_phi_B, q03_phi_S, q04_a_hFL, ...,
  q11_a_kBR`` (the coordinate index and docs/model.md's name), in the file in that order, so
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
3 of G themselves. A spine damper ``c_s`` (docs/damper.md) is the MJCF joint's
``damping`` (``qfrc_passive = -k_s phi_S - c_s qd_3``); in URDF, a comment.

Limits and rotors
-----------------
A robot with limits (``robot.limits``, docs/limits.md) exports them: each of the nine
joints' ``[lo, hi]`` is the URDF ``<limit lower upper>`` and the MJCF joint ``range``
(MuJoCo's joint-limit constraint, so a MuJoCo run has the stops, with the contact's time
constant ``solreflimit = max(contact_timeconst, 2 timestep)``, critically damped: MuJoCo's
default 0.02 s lets a joint pass its end by degrees), a motor's peak torque
the URDF ``effort`` and the MJCF actuator's ``ctrlrange`` and ``forcerange``
(``-tau_peak .. tau_peak``: MuJoCo clips to the peak torque; it has no torque-speed
line, so the envelope's speed dependence is not in the file), its no-load speed the URDF
``velocity``; a joint without a motor has URDF effort 0 and no MJCF actuator. With
``ground=True`` the toes' friction is the limits' mu unless ``friction`` is given. A
motor's reflected rotor inertia is the MJCF joint ``armature`` (the same diagonal term
of M as the model's, docs/limits.md "Rotor inertia"; written whenever it is non-zero,
with or without ``limits``); URDF has no rotor inertia, the values are stated in a
comment. Without limits (or with ``limits=False``) URDF's required limits are wide
placeholders (angles +-2 pi, slides +-1000 m, not part of the model) and MJCF joints have
no range; the base's slides and hinge never have one.

Visual geometry: capsules along each link in MJCF (URDF has no capsule: cylinders),
``contype = conaffinity = 0`` so they never collide. Actuators: MJCF ``motor`` on the
eight leg joints (``u_a_hFL`` ... ``u_a_kBR``, gear 1: ``ctrl`` is the torque u of
docs/model.md 4 in N m, the model's B = [0; I_8]) and on the spine (``u_phi_S``), for a
spine actuator beyond the spring; URDF joints carry an effort limit only.

Names, descriptions and well-formed files
-----------------------------------------
Both documents are built as :mod:`xml.etree.ElementTree` trees, so every attribute is
escaped by construction; the robot's name and description appear only as attribute
values and as comments, where ``--`` is broken up (``- -``) so that no text can close a
comment. Before anything is built, the robot's ``name`` must match :data:`NAME_PATTERN`
(1 to 128 characters: ASCII letters, digits, ``_``, ``-``, ``.``, ``+`` and inner
spaces, starting with a letter, a digit or ``_``, not ending in a space), and its
``description`` may not hold control characters (tab, newline and carriage return
excepted: they become spaces), NUL, lone surrogates or the non-characters U+FFFE /
U+FFFF; anything else raises ``ValueError`` naming the field. Every document is parsed
back (``ElementTree.fromstring``) and compared with the robot before it is returned or
written: the same root, the same bodies with the same masses, the same joints in the
same order.

With ``ground=True`` the MJCF also has a floor plane and a sphere of radius
``toe_radius`` centred at each toe (Coulomb friction ``friction``, elliptic cone). The
floor is placed at z = -toe_radius, so that a sphere touches it exactly when the model's
toe height is 0 (docs/model.md 4's contact condition).
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple

from ._atomic import atomic_write_file

if TYPE_CHECKING:  # pragma: no cover
    from .robot import Robot

__all__ = ["JOINT_NAMES", "TOE_SITES", "FORMATS", "NAME_PATTERN", "MAX_DESCRIPTION", "check_name", "check_description",
           "to_urdf", "to_mjcf", "export"]

#: Joint names of both files, in the order of docs/model.md section 2 (coordinate index first).
JOINT_NAMES: Tuple[str, ...] = tuple(f"q{i:02d}_{n}" for i, n in enumerate(
    ("x_hB", "y_hB", "phi_B", "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR", "a_hBL", "a_kBL", "a_hBR", "a_kBR")))
#: Toe site (MJCF) / link (URDF) names, toes FL, FR, BL, BR.
TOE_SITES: Tuple[str, ...] = ("toe_FL", "toe_FR", "toe_BL", "toe_BR")
#: Formats of :func:`export`.
FORMATS = ("urdf", "mjcf")
#: Radii of the visual capsules [m]: trunk segments, legs.
TRUNK_RADIUS = 0.04
LEG_RADIUS = 0.015
#: Robot names that can be exported (``re.fullmatch``): 1 to 128 characters, ASCII letters,
#: digits, ``_``, ``-``, ``.``, ``+`` and inner spaces, starting with a letter, a digit or
#: ``_`` and not ending in a space.
NAME_PATTERN = r"[A-Za-z0-9_](?:[A-Za-z0-9_.+ -]{0,126}[A-Za-z0-9_.+-])?"
#: Longest description that is exported [characters].
MAX_DESCRIPTION = 10_000

_NAME_RE = re.compile(NAME_PATTERN)
_NAME_RULE = ("1 to 128 characters: ASCII letters, digits, '_', '-', '.', '+' and inner spaces, starting "
              "with a letter, a digit or '_'")
_LEGS = (("FL", 4), ("FR", 6), ("BL", 8), ("BR", 10))


def _f(x: float) -> str:
    """A float as XML text that reads back to the same double."""
    return repr(float(x))


def _params(robot: "Robot") -> Dict[str, float]:
    return {k: float(v) for k, v in robot.to_dict().items()}


def check_name(name: Any) -> str:
    """``name`` if it is an exportable robot name (:data:`NAME_PATTERN`); ``ValueError`` otherwise.

    Parameters
    ----------
    name : str
        The robot's name.

    Returns
    -------
    str
        ``name`` unchanged.

    Raises
    ------
    ValueError
        When ``name`` is not a string matching :data:`NAME_PATTERN` (the message states it).

    Examples
    --------
    >>> check_name("BQR3 v2")
    'BQR3 v2'
    >>> check_name('x--> <equality/>')  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: robot name 'x--> <equality/>' cannot be exported: a name has 1 to 128 characters: ...
    """
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        shown = repr(name) if not isinstance(name, str) or len(name) <= 80 else repr(name[:77]) + "..."
        raise ValueError(f"robot name {shown} cannot be exported: a name has {_NAME_RULE}, not ending in a space "
                         f"(the pattern {NAME_PATTERN})")
    return name


def check_description(description: Any) -> str:
    """``description`` if it can be written into an XML comment; ``ValueError`` otherwise.

    Any printable text is accepted (``--`` included: it is broken up in the comment); tab,
    newline and carriage return are allowed (written as spaces). Refused: a non-string,
    more than :data:`MAX_DESCRIPTION` characters, other control characters (U+0000 to
    U+001F, U+007F to U+009F, NUL included), lone surrogates (U+D800 to U+DFFF) and the
    non-characters U+FFFE, U+FFFF.

    Parameters
    ----------
    description : str
        The robot's description.

    Returns
    -------
    str
        ``description`` unchanged.

    Raises
    ------
    ValueError
        Naming the first offending character and its position.

    Examples
    --------
    >>> check_description("Table 4 -- uniform rods")
    'Table 4 -- uniform rods'
    >>> check_description("bad\\x00byte")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: robot description cannot be exported: character 3 is U+0000 (a control character or NUL); ...
    """
    if not isinstance(description, str):
        raise ValueError(f"robot description must be a string, got {type(description).__name__}")
    if len(description) > MAX_DESCRIPTION:
        raise ValueError(f"robot description cannot be exported: {len(description)} characters, at most "
                         f"{MAX_DESCRIPTION}")
    for i, ch in enumerate(description):
        c = ord(ch)
        if ch in "\t\n\r":
            continue
        if c < 0x20 or 0x7F <= c <= 0x9F:
            what = "a control character or NUL"
        elif 0xD800 <= c <= 0xDFFF:
            what = "a lone surrogate"
        elif c in (0xFFFE, 0xFFFF):
            what = "a non-character"
        else:
            continue
        raise ValueError(f"robot description cannot be exported: character {i} is U+{c:04X} ({what}); "
                         f"descriptions are printable text (tab, newline and carriage return allowed)")
    return description


def _comment_text(text: str) -> str:
    """``text`` as the body of an XML comment: one line, no ``--``, not ending in ``-``."""
    text = " ".join(text.split())
    while "--" in text:
        text = text.replace("--", "- -")
    return f" {text} "


def _comment(parent: ET.Element, text: str) -> None:
    parent.append(ET.Comment(_comment_text(text)))


def _sub(parent: ET.Element, tag: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrib.items()})


def _checked_text(root: ET.Element, robot: "Robot", fmt: str, declaration: str = "") -> str:
    """Serialise ``root``; parse it back and check it is the robot's model (ValueError otherwise)."""
    ET.indent(root, space="  ")
    text = declaration + ET.tostring(root, encoding="unicode") + "\n"
    try:
        back = ET.fromstring(text)
    except ET.ParseError as err:  # escaping by construction makes this a bug, never the user's input
        raise ValueError(f"the exported {fmt.upper()} of robot {robot.name!r} does not parse: {err}") from None
    got = _model_summary(back, fmt)
    if (got != _model_summary(root, fmt) or got[:-1] != _robot_summary(robot, fmt)
            or len(list(back.iter())) != len([e for e in root.iter() if isinstance(e.tag, str)])):
        raise ValueError(f"the exported {fmt.upper()} of robot {robot.name!r} does not parse back to the robot's "
                         f"model")
    return text


def _model_summary(root: ET.Element, fmt: str) -> Tuple[Any, ...]:
    """(root tag, name, [(body, mass)], [(joint, type)], top-level tags, all tags) of a URDF / MJCF tree.

    The top-level tags make sure that no ``equality``, ``contact`` or second ``robot``
    slipped in; the last item (every tag in document order) that the parsed text holds
    exactly the elements that were built.
    """
    tags = [e.tag for e in root.iter() if isinstance(e.tag, str)]  # comments have a function as tag
    top = sorted({child.tag for child in root if isinstance(child.tag, str)})
    if fmt == "urdf":
        bodies = [(link.get("name"), _mass_urdf(link)) for link in root.iter("link")]
        joints = [(j.get("name"), j.get("type")) for j in root.iter("joint")]
        return root.tag, root.get("name"), bodies, joints, top, tags
    bodies = []
    for body in root.iter("body"):
        inertial = body.find("inertial")
        bodies.append((body.get("name"), _float_attr(inertial, "mass") if inertial is not None else None))
    joints = [(j.get("name"), j.get("type")) for j in root.iter("joint")]
    return root.tag, root.get("model"), bodies, joints, top, tags


def _mass_urdf(link: ET.Element) -> Any:
    mass = link.find("inertial/mass")
    return _float_attr(mass, "value") if mass is not None else None


def _float_attr(element: ET.Element, name: str) -> float:
    """The attribute ``name`` of ``element`` as a float; ValueError if the element lacks it."""
    value = element.get(name)
    if value is None:
        raise ValueError(f"the exported <{element.tag}> element has no {name!r} attribute")
    return float(value)


def _robot_summary(robot: "Robot", fmt: str) -> Tuple[Any, ...]:
    """What :func:`_model_summary` must give for ``robot``, all but the list of every tag."""
    p = _params(robot)
    legs = [(f"thigh_{leg}", p["m1"], f"shank_{leg}", p["m2"]) for leg, _ in _LEGS]
    if fmt == "urdf":
        bodies: List[Tuple[str, Any]] = [("world", None), ("base_x", None), ("base_xz", None),
                                         ("bB", p["m_bB"]), ("bF", p["m_bF"])]
        joints = [(JOINT_NAMES[0], "prismatic"), (JOINT_NAMES[1], "prismatic")] + \
            [(JOINT_NAMES[k], "revolute") for k in (2, 3)]
        for (thigh, m1, shank, m2), (leg, k) in zip(legs, _LEGS):
            bodies += [(thigh, m1), (shank, m2), (f"toe_{leg}", None)]
            joints += [(JOINT_NAMES[k], "revolute"), (JOINT_NAMES[k + 1], "revolute"), (f"toe_{leg}_fixed", "fixed")]
        return "robot", robot.name, bodies, joints, ["joint", "link"]
    bodies = [("bB", p["m_bB"]), ("bF", p["m_bF"])]
    for thigh, m1, shank, m2 in legs:
        bodies += [(thigh, m1), (shank, m2)]
    joints = [(JOINT_NAMES[0], "slide"), (JOINT_NAMES[1], "slide")] + \
        [(name, "hinge") for name in JOINT_NAMES[2:]]
    return "mujoco", robot.name, bodies, joints, ["actuator", "compiler", "default", "option", "worldbody"]


def _limits_of(robot: "Robot", limits: Any) -> Any:
    """The robot's :class:`~flexspine.limits.Limits` to export, or None (``limits`` a bool)."""
    from ._validate import as_bool

    return robot.limits if as_bool("limits", limits) else None


def _rotor_comment(robot: "Robot") -> str:
    """The reflected rotor inertias in words ('' without any)."""
    a = robot.armature
    if not a.any():
        return ""
    parts = [f"{JOINT_NAMES[k]} {_f(a[k])}" for k in range(3, 12) if a[k] != 0.0]
    return "Reflected rotor inertias (armature, added to M's diagonal) [kg m^2]: " + ", ".join(parts) + "."


def _checked_robot(robot: "Robot") -> None:
    check_name(robot.name)
    check_description(robot.description)


# --------------------------------------------------------------------------- URDF
def to_urdf(robot: "Robot", *, limits: bool = True) -> str:
    """URDF text of ``robot``: the planar base as three joints, the model's joint order.

    See the module docstring for the mapping of coordinates (no sign change: hinges about
    -y). URDF has no spring element: the spine stiffness ``k_s`` is stated in a comment;
    add ``k_s phi_S`` to row 3 of the tool's gravity vector to get the model's G.

    Parameters
    ----------
    robot : Robot
        The robot (its ``name`` becomes the URDF robot name; its description a comment).
    limits : bool, default True
        Write the robot's joint ranges, peak torques and no-load speeds as the joints'
        ``<limit>`` (when it has limits); False: the wide placeholders.

    Returns
    -------
    str
        The URDF document, checked to parse back to the robot's links, joints and masses.

    Raises
    ------
    ValueError
        When the robot's name does not match :data:`NAME_PATTERN` or its description
        holds control characters, NUL or lone surrogates (:func:`check_name`,
        :func:`check_description`).

    Examples
    --------
    >>> from flexspine import Robot
    >>> text = Robot.bqr3().to_urdf()
    >>> text.count("<joint "), text.count('type="revolute"')
    (16, 10)
    """
    _checked_robot(robot)
    lim = _limits_of(robot, limits)
    p = _params(robot)
    two_pi = _f(2 * math.pi)
    root = ET.Element("robot", {"name": robot.name})
    _comment(root, f"{robot.name}: planar flexible-spine quadruped exported by flexspine.")
    if robot.description:
        _comment(root, robot.description)
    _comment(root, "The model's plane x-y (y up) is this file's x-z plane (z up); hinges turn about -y, so joint "
                   "angles equal the model's. Joint qNN is generalised coordinate NN of the model. "
                   f"Spine spring (not expressible in URDF): k_s = {_f(p['k_s'])} N m/rad on q03_phi_S, "
                   "potential k_s phi_S^2 / 2. " + (
                       f"Spine damper: c_s = {_f(p['c_s'])} N m s/rad on q03_phi_S, generalised force "
                       "c_s qd_3. " if p.get("c_s", 0.0) != 0.0 else "") + (
                       "Joints q03 .. q11: the robot's ranges [rad], peak torques (effort) [N m] and no-load speeds "
                       "(velocity) [rad/s] at the joint; the base's limits are placeholders. "
                       f"Toe friction mu = {_f(lim.mu)}." if lim is not None else
                       "Joint limits are placeholders, not part of the model.") + (
                       " " + _rotor_comment(robot) if robot.armature.any() else ""))
    _sub(root, "link", name="world")

    def joint(name: str, kind: str, parent: str, child: str, x: float, axis: str, effort: float) -> None:
        bounds = ("-1000.0", "1000.0") if kind == "prismatic" else ("-" + two_pi, two_pi)
        velocity = "1000.0"
        k = JOINT_NAMES.index(name)
        if lim is not None and k >= 3:
            jl = lim[k]
            bounds = (_f(jl.lo), _f(jl.hi))
            effort = 0.0 if jl.motor is None else jl.motor.peak_torque
            velocity = "0.0" if jl.motor is None else _f(jl.motor.no_load_speed)
        j = _sub(root, "joint", name=name, type=kind)
        _sub(j, "parent", link=parent)
        _sub(j, "child", link=child)
        _sub(j, "origin", xyz=f"{_f(x)} 0 0", rpy="0 0 0")
        _sub(j, "axis", xyz=axis)
        _sub(j, "limit", lower=bounds[0], upper=bounds[1], effort=_f(effort), velocity=velocity)

    def link(name: str, m: float, c: float, J: float, length: float, radius: float) -> None:
        el = _sub(root, "link", name=name)
        inertial = _sub(el, "inertial")
        _sub(inertial, "origin", xyz=f"{_f(c)} 0 0", rpy="0 0 0")
        _sub(inertial, "mass", value=_f(m))
        _sub(inertial, "inertia", ixx=_f(J), ixy="0", ixz="0", iyy=_f(J), iyz="0", izz=_f(J))
        visual = _sub(el, "visual")
        _sub(visual, "origin", xyz=f"{_f(length / 2)} 0 0", rpy=f"0 {_f(math.pi / 2)} 0")
        _sub(_sub(visual, "geometry"), "cylinder", radius=_f(radius), length=_f(length))

    joint(JOINT_NAMES[0], "prismatic", "world", "base_x", 0.0, "1 0 0", 0.0)
    _sub(root, "link", name="base_x")
    joint(JOINT_NAMES[1], "prismatic", "base_x", "base_xz", 0.0, "0 0 1", 0.0)
    _sub(root, "link", name="base_xz")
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
        fixed = _sub(root, "joint", name=f"toe_{leg}_fixed", type="fixed")
        _sub(fixed, "parent", link=f"shank_{leg}")
        _sub(fixed, "child", link=f"toe_{leg}")
        _sub(fixed, "origin", xyz=f"{_f(p['l2'])} 0 0", rpy="0 0 0")
        _sub(root, "link", name=f"toe_{leg}")
    return _checked_text(root, robot, "urdf", '<?xml version="1.0"?>\n')


# --------------------------------------------------------------------------- MJCF
def to_mjcf(robot: "Robot", ground: bool = False, *, friction: Optional[float] = None, toe_radius: float = 0.001,
            timestep: float = 1e-4, contact_timeconst: float = 0.002, limits: bool = True) -> str:
    """MJCF text of ``robot`` (MuJoCo), optionally with a floor and toe contact spheres.

    Parameters
    ----------
    robot : Robot
        The robot (its ``name`` becomes the MJCF model name; its description a comment).
    ground : bool
        Add a floor (plane at z = -toe_radius) and a contact sphere at each toe.
    friction : float, optional
        Coulomb friction coefficient mu of the toe-floor contact (> 0; ground only).
        Default: the robot's limits' mu (with ``limits``), else 1.
    toe_radius : float
        Radius of the toe spheres [m] (> 0; ground only).
    timestep : float
        MuJoCo's step [s] (> 0); the integrator is RK4.
    contact_timeconst : float
        Time constant of the contact's spring-damper [s] (``solref``, critically damped;
        MuJoCo wants at least two steps; ground only).
    limits : bool, default True
        Write the robot's limits (when it has them): the joint ranges as MuJoCo joint
        limits, actuators only on joints with a motor, ``ctrlrange`` = ``forcerange`` =
        the peak torque. False: no ranges and no clipping (the model without limits; the
        rotor inertias, dynamics, stay).

    Returns
    -------
    str
        The MJCF document, checked to parse back to the robot's bodies, joints and masses
        with no other top-level element than those written here.

    Raises
    ------
    ValueError
        An option out of range (named in the message), ``ground`` not a bool, a robot
        name that does not match :data:`NAME_PATTERN` or a description with control
        characters, NUL or lone surrogates (:func:`check_name`, :func:`check_description`).

    Examples
    --------
    >>> from flexspine import Robot
    >>> text = Robot.bqr3(k_s=120.0).to_mjcf(ground=True)
    >>> 'stiffness="120.0" springref="0"' in text, text.count('<geom name="toe_')
    (True, 4)
    """
    from ._validate import as_bool, as_finite

    ground = as_bool("ground", ground)
    lim = _limits_of(robot, limits)
    if friction is None:
        friction = 1.0 if lim is None else lim.mu
    friction = as_finite("friction", friction, positive=True)
    toe_radius = as_finite("toe_radius", toe_radius, positive=True)
    timestep = as_finite("timestep", timestep, positive=True)
    contact_timeconst = as_finite("contact_timeconst", contact_timeconst, positive=True)
    if ground and contact_timeconst < 2 * timestep:
        raise ValueError(f"contact_timeconst = {contact_timeconst:g} s must be at least two steps "
                         f"(2 timestep = {2 * timestep:g} s)")
    _checked_robot(robot)
    p = _params(robot)

    def inertial(parent: ET.Element, m: float, c: float, J: float) -> None:
        _sub(parent, "inertial", pos=f"{_f(c)} 0 0", mass=_f(m), diaginertia=f"{_f(J)} {_f(J)} {_f(J)}")

    def capsule(parent: ET.Element, name: str, length: float, radius: float, rgba: str) -> None:
        _sub(parent, "geom", name=name, type="capsule", fromto=f"0 0 0 {_f(length)} 0 0", size=_f(radius), rgba=rgba)

    armature = robot.armature
    # the stops as stiff as the contact (MuJoCo's default 0.02 s lets a joint pass by degrees)
    limit_solref = f"{_f(max(contact_timeconst, 2 * timestep))} 1"

    def hinge(body: ET.Element, k: int, **extra: str) -> None:
        """Joint k (3..11): its range with limits, its rotor inertia when non-zero."""
        attrib = dict(name=JOINT_NAMES[k], type="hinge", axis="0 -1 0", **extra)
        if lim is not None:
            attrib["range"] = f"{_f(lim[k].lo)} {_f(lim[k].hi)}"
            attrib["solreflimit"] = limit_solref
        if armature[k] != 0.0:
            attrib["armature"] = _f(armature[k])
        _sub(body, "joint", **attrib)

    def leg(parent: ET.Element, side: str, k: int, hip_x: float) -> None:
        rgba = "0.2 0.4 0.8 1" if side.endswith("L") else "0.8 0.4 0.2 1"
        thigh = _sub(parent, "body", name=f"thigh_{side}", pos=f"{_f(hip_x)} 0 0")
        hinge(thigh, k)
        inertial(thigh, p["m1"], p["c1"], p["J1"])
        capsule(thigh, "thigh_" + side, p["l1"], LEG_RADIUS, rgba)
        shank = _sub(thigh, "body", name=f"shank_{side}", pos=f"{_f(p['l1'])} 0 0")
        hinge(shank, k + 1)
        inertial(shank, p["m2"], p["c2"], p["J2"])
        capsule(shank, "shank_" + side, p["l2"], LEG_RADIUS, rgba)
        _sub(shank, "site", name=f"toe_{side}", pos=f"{_f(p['l2'])} 0 0")
        if ground:
            _sub(shank, "geom", name=f"toe_{side}", class_="toe", pos=f"{_f(p['l2'])} 0 0")

    solref = f"{_f(contact_timeconst)} 1"
    root = ET.Element("mujoco", {"model": robot.name})
    _comment(root, f"{robot.name}: planar flexible-spine quadruped exported by flexspine.")
    if robot.description:
        _comment(root, robot.description)
    _comment(root, "The model's plane x-y (y up) is the x-z plane here; hinges turn about -y, so qpos, qvel and "
                   "generalised forces are the model's coordinates in docs/model.md order "
                   "(joint qNN = coordinate NN). "
                   "Spine spring: joint stiffness (qfrc_passive = -k_s phi_S" + (
                       ", with the damper's -c_s qd_3: joint damping" if p.get("c_s", 0.0) != 0.0 else "")
                   + "). ctrl of u_* = joint torque [N m]." + (
                       " Joint ranges [rad] and the motors' peak torques (ctrlrange, forcerange) are the robot's "
                       "limits; MuJoCo has no torque-speed line." if lim is not None else "") + (
                       " " + _rotor_comment(robot) if armature.any() else ""))
    _sub(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="false", balanceinertia="false")
    option = _sub(root, "option", timestep=_f(timestep), integrator="RK4", gravity=f"0 0 {_f(-p['g'])}")
    if ground:
        option.set("cone", "elliptic")
    default = _sub(root, "default")
    _sub(default, "geom", contype="0", conaffinity="0", group="1")
    if ground:
        toe = _sub(default, "default", class_="toe")
        _sub(toe, "geom", type="sphere", size=_f(toe_radius), contype="2", conaffinity="1", condim="3", group="0",
             friction=f"{_f(friction)} 0 0", solref=solref, rgba="0.1 0.1 0.1 1")
    world = _sub(root, "worldbody")
    if ground:
        _sub(world, "light", name="sun", pos="0 -3 3", dir="0 1 -1")
        _sub(world, "geom", name="floor", type="plane", pos=f"0 0 {_f(-toe_radius)}", size="50 2 0.1", contype="1",
             conaffinity="2", condim="3", group="0", friction=f"{_f(friction)} 0 0", solref=solref,
             rgba="0.85 0.85 0.8 1")
    bB = _sub(world, "body", name="bB", pos="0 0 0")
    _sub(bB, "joint", name=JOINT_NAMES[0], type="slide", axis="1 0 0")
    _sub(bB, "joint", name=JOINT_NAMES[1], type="slide", axis="0 0 1")
    _sub(bB, "joint", name=JOINT_NAMES[2], type="hinge", axis="0 -1 0")
    inertial(bB, p["m_bB"], p["c_bB"], p["J_bB"])
    capsule(bB, "bB", p["l_bB"], TRUNK_RADIUS, "0.5 0.5 0.5 1")
    bF = _sub(bB, "body", name="bF", pos=f"{_f(p['l_bB'])} 0 0")
    damper = {"damping": _f(p["c_s"])} if p.get("c_s", 0.0) != 0.0 else {}
    hinge(bF, 3, stiffness=_f(p["k_s"]), springref="0", **damper)
    inertial(bF, p["m_bF"], p["c_bF"], p["J_bF"])
    capsule(bF, "bF", p["l_bF"], TRUNK_RADIUS, "0.6 0.6 0.6 1")
    leg(bF, "FL", 4, p["l_bF"])
    leg(bF, "FR", 6, p["l_bF"])
    leg(bB, "BL", 8, 0.0)
    leg(bB, "BR", 10, 0.0)
    actuator = _sub(root, "actuator")
    for k in range(3, 12):
        if lim is None:
            _sub(actuator, "motor", name=f"u_{JOINT_NAMES[k][4:]}", joint=JOINT_NAMES[k], gear="1")
        elif lim[k].motor is not None:
            peak = lim[k].motor.peak_torque
            _sub(actuator, "motor", name=f"u_{JOINT_NAMES[k][4:]}", joint=JOINT_NAMES[k], gear="1",
                 ctrlrange=f"{_f(-peak)} {_f(peak)}", forcerange=f"{_f(-peak)} {_f(peak)}")
    return _checked_text(root, robot, "mjcf")


# --------------------------------------------------------------------------- files
def export(robot: "Robot", path: str, fmt: str, *, ground: bool = False, limits: bool = True,
           **mjcf_options: float) -> str:
    """Write ``robot`` as ``fmt`` ("urdf" or "mjcf") to ``path``; returns the absolute path.

    The file is replaced whole or not at all (``flexspine._atomic.atomic_write_file``).

    Parameters
    ----------
    robot : Robot
        The robot to write.
    path : str
        Output file: a new path or an existing regular file (replaced whole); its
        folder must exist.
    fmt : {"urdf", "mjcf"}
        The format.
    ground : bool
        MJCF only: add a floor and toe contact spheres (:func:`to_mjcf`).
    limits : bool, default True
        Write the robot's limits (:func:`to_urdf`, :func:`to_mjcf`).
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
        An unknown format, MJCF options with ``fmt="urdf"``, a bad option, or a robot
        name or description that cannot be exported (:func:`check_name`,
        :func:`check_description`).
    flexspine._atomic.OutputPathError
        (a ``ValueError``) before anything is written, when ``path`` is not a regular
        file or a new path (a folder, a named pipe, a device such as ``/dev/null``, a
        socket, a symlink to one of these, a path under ``/proc`` or ``/sys``) or its
        folder does not exist or cannot be written.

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
        text = to_urdf(robot, limits=limits)
    else:
        text = to_mjcf(robot, ground=ground, limits=limits, **mjcf_options)
    with atomic_write_file(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    return os.path.abspath(path)
