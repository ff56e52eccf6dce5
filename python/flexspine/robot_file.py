"""Robot files: the planar flexible-spine quadruped as a small TOML document.

A robot file holds the paper's Table 4 parameters (masses and lengths of the four kinds
of body), optional centre-of-mass offsets and inertias per kind of body, the spine's
torsion-spring stiffness ``k_s``, gravity ``g``, a name and a description. Every
quantity is a string ``"<number> <unit>"``, so a file says what its numbers mean::

    format = 1
    name = "BQR3"
    description = "Jiang et al., Table 4"
    gravity = "9.81 m/s^2"          # optional, default 9.81 m/s^2

    [rear_trunk]                    # bB: back hip H_B -> spine joint S
    mass = "10.72 kg"
    length = "0.24 m"
    # com_offset = "0.12 m"         # optional: CoM distance from H_B (default length / 2)
    # inertia = "0.051456 kg m^2"   # optional: about the CoM (default m l^2 / 12)

    [front_trunk]                   # bF: S -> front hip H_F
    mass = "16.08 kg"
    length = "0.36 m"

    [thigh]                         # each of the four legs
    mass = "2.6 kg"
    length = "0.42 m"

    [shank]
    mass = "0.81 kg"
    length = "0.42 m"

    [spine]                         # optional table
    stiffness = "0 N m/rad"         # k_s, potential k_s phi_S^2 / 2
    # damping = "0 N m s/rad"       # optional: c_s, generalised force c_s qd_3 (default 0)

An optional ``[limits]`` table holds the robot's limits (docs/limits.md,
:class:`flexspine.limits.Limits`): ``mu`` (a bare number), ``source``, and one table per
joint, ``[limits.phi_S]`` ... ``[limits.a_kBR]``, with ``range = ["-60 deg", "60 deg"]``
and, for an actuated joint, ``peak_torque``, ``no_load_speed`` and optionally
``stall_torque``, ``rotor_inertia``, ``torque_constant`` with ``winding_resistance``, and
a ``note``. Without the table the robot has no limits (``Robot.limits`` is None).

Units: mass ``kg``, ``g``; length ``m``, ``cm``, ``mm``; inertia ``kg m^2``, ``g cm^2``;
stiffness ``N m/rad``; damping ``N m s/rad``; gravity ``m/s^2``; angle ``rad``, ``deg``; torque ``N m``; speed
``rad/s``, ``deg/s``, ``rpm``; torque constant ``N m/A``; resistance ``ohm``, ``mohm``
(spaces and ``*`` between unit factors are optional, ``m2`` and ``m^2`` are the same). :func:`dumps` writes SI units with the
numbers in ``repr`` form, so ``loads(dumps(robot)) == robot`` exactly.

A bad file raises :class:`RobotFileError` naming the file, the line and the key:
unknown tables or keys, missing keys, a number without a unit or with the wrong one,
a value of the wrong type, or a non-physical value (mass, length or inertia <= 0,
stiffness, damping or gravity < 0, a range with lo >= hi, a motor's torque or speed <= 0, mu <= 0,
anything not finite). The TOML itself is read by ``tomllib``
(``tomli`` before Python 3.11); the writer below is small because the format is.

Paths and text: :func:`load` reads only paths, :func:`load_text` only text;
:func:`loads` (and ``Robot.from_toml``) takes an ``os.PathLike`` as a path and a ``str``
as text when it contains a newline, as a path otherwise (no valid robot file fits on
one line). Only a regular file of at most :data:`MAX_FILE_BYTES` (1 MiB) is read: a
directory, FIFO, device or socket is refused after ``os.stat``, before any read, and the
file is opened non-blocking and checked again. Deep nesting, integers of more digits
than Python converts, NUL characters in a path and over-long quantity strings are
:class:`RobotFileError` too; nothing else escapes (``tests/test_hostile_input.py``).

The package ships ``bqr3.toml`` (the paper's robot, :meth:`flexspine.Robot.bqr3` reads
it) and ``example-long-trunk.toml`` (a made-up robot of other proportions, an
example of the format and a second test case, not a real machine); see
:func:`bundled_robots` and ``docs/robot-files.md``.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import reprlib
import stat
import sys
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple, Union

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    import tomli as tomllib

from ._validate import InputTypeError

if TYPE_CHECKING:  # pragma: no cover
    from .limits import Limits
    from .robot import Robot

__all__ = ["RobotFileError", "FORMAT_VERSION", "MAX_FILE_BYTES", "BODY_TABLES", "loads", "load", "load_text", "dumps",
           "parameters_from_toml", "limits_from_toml",
           "load_robot", "bundled_robots", "bundled_path", "add_robot_argument", "robot_from_args"]

#: The version of the file format this module reads and writes (key ``format``).
FORMAT_VERSION = 1

#: Largest robot file read [bytes] (and largest TOML text [characters]); a robot file is
#: about 1 kB. A larger file is refused before it is read to its end.
MAX_FILE_BYTES = 1 << 20

#: Largest quantity string (``"<number> <unit>"``) read [characters].
MAX_QUANTITY_CHARS = 100

#: What error messages call TOML text given as a string.
TEXT_LABEL = "<string>"

#: Table name -> (Robot parameter of mass, length, CoM offset, inertia), the four kinds of body.
BODY_TABLES: Dict[str, Tuple[str, str, str, str]] = {
    "rear_trunk": ("m_bB", "l_bB", "c_bB", "J_bB"),
    "front_trunk": ("m_bF", "l_bF", "c_bF", "J_bF"),
    "thigh": ("m1", "l1", "c1", "J1"),
    "shank": ("m2", "l2", "c2", "J2"),
}
_BODY_KEYS = ("mass", "length", "com_offset", "inertia")
_REQUIRED_BODY_KEYS = ("mass", "length")
_TOP_KEYS = ("format", "name", "description", "gravity")
_TABLE_COMMENTS = {
    "rear_trunk": "bB: back hip H_B -> spine joint S",
    "front_trunk": "bF: spine joint S -> front hip H_F",
    "thigh": "each of the four legs: hip -> knee",
    "shank": "each of the four legs: knee -> toe",
    "spine": "torsion spring, potential k_s phi_S^2 / 2",
}

#: Quantity kind -> (SI unit as written, {accepted unit (normalised): factor to SI}).
_UNITS: Dict[str, Tuple[str, Dict[str, float]]] = {
    "mass": ("kg", {"kg": 1.0, "g": 1e-3}),
    "length": ("m", {"m": 1.0, "cm": 1e-2, "mm": 1e-3}),
    "inertia": ("kg m^2", {"kgm^2": 1.0, "gcm^2": 1e-7}),
    "stiffness": ("N m/rad", {"nm/rad": 1.0}),
    "damping": ("N m s/rad", {"nms/rad": 1.0}),
    "gravity": ("m/s^2", {"m/s^2": 1.0}),
    "angle": ("rad", {"rad": 1.0, "deg": math.pi / 180.0, "\u00b0": math.pi / 180.0}),
    "torque": ("N m", {"nm": 1.0}),
    "speed": ("rad/s", {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": 2.0 * math.pi / 60.0}),
    "torque_constant": ("N m/A", {"nm/a": 1.0}),
    "resistance": ("ohm", {"ohm": 1.0, "\u03c9": 1.0, "mohm": 1e-3}),
}
_KIND_OF_KEY = {"mass": "mass", "length": "length", "com_offset": "length", "inertia": "inertia",
                "stiffness": "stiffness", "damping": "damping", "gravity": "gravity", "range": "angle",
                "peak_torque": "torque", "stall_torque": "torque",
                "no_load_speed": "speed", "rotor_inertia": "inertia", "torque_constant": "torque_constant",
                "winding_resistance": "resistance"}
#: Keys of a joint's table in [limits] (``[limits.phi_S]`` ...): the range and the motor.
_JOINT_KEYS = ("range", "peak_torque", "no_load_speed", "stall_torque", "rotor_inertia", "torque_constant",
               "winding_resistance", "note")
_MOTOR_KEYS = ("peak_torque", "no_load_speed", "stall_torque", "rotor_inertia", "torque_constant",
               "winding_resistance")
_LIMITS_KEYS = ("mu", "source")
_NUMBER = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan))\s*(.*?)\s*$", re.IGNORECASE)

_SHOW = reprlib.Repr()
_SHOW.maxstring = _SHOW.maxother = _SHOW.maxlong = 80
_SHOW.maxlevel = 2


def _show(value: Any) -> str:
    """A short ``repr`` of ``value`` for a message (long strings and deep arrays cut)."""
    try:
        return _printable(_SHOW.repr(value), 120)
    except (ValueError, RecursionError):  # an int too long to print, a structure too deep
        return f"<a {type(value).__name__}>"


_PACKAGE_ROBOTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "robots")


class RobotFileError(ValueError):
    """A robot file that cannot be read: ``path``, ``line`` (1-based, or None), ``key``.

    The message reads ``"<path>:<line>: <key>: <problem>"``, like a compiler's (control
    characters and lone surrogates of the path and key escaped, long ones cut).
    """

    def __init__(self, path: str, line: Optional[int], key: Optional[str], problem: str) -> None:
        self.path, self.line, self.key, self.problem = path, line, key, problem
        where = (_printable(path) or '""') + (f":{line}" if line is not None else "")
        super().__init__(f"{where}: {_printable(key)}: {problem}" if key else f"{where}: {problem}")


# --------------------------------------------------------------------------- locating keys
def _key_lines(text: str) -> Dict[str, int]:
    """Line (1-based) of each table header (``"table"``) and key (``"table.key"``, top-level
    ``"key"``) in ``text``; only for error messages, the TOML itself is read by tomllib."""
    lines: Dict[str, int] = {}
    table = ""
    header = re.compile(r"^\s*\[\s*([A-Za-z0-9_\-]+(?:\s*\.\s*[A-Za-z0-9_\-]+)*)\s*\]")
    keyline = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")
    for number, line in enumerate(text.split("\n"), start=1):  # TOML's lines: only "\n" ends one
        h = header.match(line)
        if h:
            table = re.sub(r"\s+", "", h.group(1))
            lines.setdefault(table, number)
            continue
        k = keyline.match(line)
        if k:
            lines.setdefault(f"{table}.{k.group(1)}" if table else k.group(1), number)
    return lines


class _Reader:
    """Checks one parsed document and collects the Robot parameters."""

    def __init__(self, path: str, text: str, doc: Dict[str, Any]) -> None:
        self.path, self.doc = path, doc
        self.lines = _key_lines(text)
        self.limits: Optional["Limits"] = None

    def error(self, key: str, problem: str, *, line_of: Optional[str] = None) -> RobotFileError:
        """The error of ``key``, on the line of ``line_of`` (or of ``key``, or of its nearest table)."""
        line = self.lines.get(line_of) if line_of else None
        parts = re.sub(r"\[\d+\]$", "", key).split(".")
        while line is None and parts:
            line = self.lines.get(".".join(parts))
            parts.pop()
        return RobotFileError(self.path, line, key, problem)

    def quantity(self, key: str, value: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
        kind = _KIND_OF_KEY[key.split(".")[-1].split("[")[0]]
        si, accepted = _UNITS[kind]
        example = f'"1.0 {si}"'
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.error(key, f"expected {_a(kind)} as a string with its unit, e.g. {example}; "
                                  f"got {type(value).__name__} {_show(value)}")
        if not isinstance(value, str):
            raise self.error(key, f"the number {_show(value)} has no unit; write it with its unit, e.g. "
                                  f'"{_show(value)} {si}"')
        if len(value) > MAX_QUANTITY_CHARS:
            raise self.error(key, f"expected '<number> <unit>', e.g. {example}; got a string of {len(value)} "
                                  f"characters (at most {MAX_QUANTITY_CHARS})")
        m = _NUMBER.fullmatch(value)
        if not m:
            raise self.error(key, f"expected '<number> <unit>', e.g. {example}; got {_show(value)}")
        number, unit = m.group(1), m.group(2)
        if not unit:
            raise self.error(key, f"{_show(value)} has no unit; expected {kind} in "
                                  + ", ".join(repr(u) for u in _accepted_spellings(kind)))
        norm = _normalise_unit(unit)
        if norm not in accepted:
            raise self.error(key, f"wrong unit {_show(unit)} for {_a(kind)}; expected "
                                  + ", ".join(repr(u) for u in _accepted_spellings(kind)))
        x = float(number)
        factor = accepted[norm]
        x = x if factor == 1.0 else x * factor
        if not math.isfinite(x):
            raise self.error(key, f"must be finite, got {_show(value)}")
        if positive and not x > 0.0:
            raise self.error(key, f"must be > 0 (a physical {kind}), got {_show(value)}")
        if nonnegative and not x >= 0.0:
            raise self.error(key, f"must be >= 0, got {_show(value)}")
        return x

    def text(self, key: str, *, required: bool) -> str:
        if key not in self.doc:
            if required:
                raise RobotFileError(self.path, None, key, f"missing key {_show(key)} (a string)")
            return ""
        value = self.doc[key]
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {type(value).__name__} {_show(value)}")
        if required and not value.strip():
            raise self.error(key, "must not be empty")
        return value

    def read(self) -> Tuple[Dict[str, float], str, str]:
        doc = self.doc
        allowed = set(_TOP_KEYS) | set(BODY_TABLES) | {"spine", "limits"}
        for key in doc:
            if key not in allowed:
                raise self.error(key, f"unknown key {_show(key)}; a robot file has the keys "
                                      f"{', '.join(_TOP_KEYS)} and the tables "
                                      f"{', '.join(list(BODY_TABLES) + ['spine', 'limits'])}")
        if "format" in doc:
            fmt = doc["format"]
            if isinstance(fmt, bool) or fmt != FORMAT_VERSION:
                raise self.error("format", f"this flexspine reads robot file format {FORMAT_VERSION}, got {_show(fmt)}")
        name = self.text("name", required=True)
        description = self.text("description", required=False)
        params: Dict[str, float] = {}
        for table, names in BODY_TABLES.items():
            if table not in doc:
                raise RobotFileError(self.path, None, table,
                                     f"missing table [{table}] (with keys mass and length)")
            body = doc[table]
            if not isinstance(body, dict):
                raise self.error(table, f"expected a table [{table}], got {type(body).__name__}")
            for key in body:
                if key not in _BODY_KEYS:
                    raise self.error(f"{table}.{key}", f"unknown key {_show(key)} in [{table}]; valid keys: "
                                                       + ", ".join(_BODY_KEYS))
            for key in _REQUIRED_BODY_KEYS:
                if key not in body:
                    raise self.error(f"{table}.{key}", f"missing key {_show(key)} in [{table}]", line_of=table)
            for key, pname in zip(_BODY_KEYS, names):
                if key in body:
                    params[pname] = self.quantity(f"{table}.{key}", body[key], positive=(key != "com_offset"))
        if "spine" in doc:
            spine = doc["spine"]
            if not isinstance(spine, dict):
                raise self.error("spine", f"expected a table [spine], got {type(spine).__name__}")
            for key in spine:
                if key not in ("stiffness", "damping"):
                    raise self.error(f"spine.{key}", f"unknown key {_show(key)} in [spine]; valid keys: "
                                                     "stiffness, damping")
            if "stiffness" in spine:
                params["k_s"] = self.quantity("spine.stiffness", spine["stiffness"], nonnegative=True)
            if "damping" in spine:
                params["c_s"] = self.quantity("spine.damping", spine["damping"], nonnegative=True)
        if "gravity" in doc:
            params["g"] = self.quantity("gravity", doc["gravity"], nonnegative=True)
        self.limits = self.read_limits() if "limits" in doc else None
        return params, name, description

    def read_limits(self) -> "Limits":
        """The ``[limits]`` table: ``mu``, ``source`` and one table per joint (docs/limits.md)."""
        from .limits import JOINT_NAMES, JointLimits, Limits, Motor

        table = self.doc["limits"]
        if not isinstance(table, dict):
            raise self.error("limits", f"expected a table [limits], got {type(table).__name__}")
        for key in table:
            if key not in _LIMITS_KEYS and key not in JOINT_NAMES:
                raise self.error(f"limits.{key}", f"unknown key {_show(key)} in [limits]; valid keys: "
                                                  f"{', '.join(_LIMITS_KEYS)} and the joint tables "
                                                  f"[limits.<joint>] of {', '.join(JOINT_NAMES)}")
        if "mu" not in table:
            raise self.error("limits.mu", "missing key 'mu' in [limits] (the toes' Coulomb friction coefficient, "
                                          "a number > 0)", line_of="limits")
        mu = table["mu"]
        if isinstance(mu, bool) or not isinstance(mu, (int, float)):
            raise self.error("limits.mu", f"expected a number (the friction coefficient has no unit), got "
                                          f"{type(mu).__name__} {_show(mu)}")
        try:
            mu = float(mu)
        except OverflowError:
            mu = math.inf
        if not (math.isfinite(mu) and mu > 0):
            raise self.error("limits.mu", f"must be finite and > 0, got {_show(table['mu'])}")
        source = table.get("source", "")
        if not isinstance(source, str):
            raise self.error("limits.source", f"expected a string, got {type(source).__name__} {_show(source)}")
        joints = []
        for name in JOINT_NAMES:
            where = f"limits.{name}"
            if name not in table:
                raise self.error(where, f"missing table [{where}]: every joint has a range when [limits] is given "
                                        f"(joints {', '.join(JOINT_NAMES)})", line_of="limits")
            jt = table[name]
            if not isinstance(jt, dict):
                raise self.error(where, f"expected a table [{where}], got {type(jt).__name__}")
            for key in jt:
                if key not in _JOINT_KEYS:
                    raise self.error(f"{where}.{key}", f"unknown key {_show(key)} in [{where}]; valid keys: "
                                                       + ", ".join(_JOINT_KEYS))
            if "range" not in jt:
                raise self.error(f"{where}.range", f'missing key \'range\' in [{where}], e.g. range = '
                                                   f'["-60 deg", "60 deg"]', line_of=where)
            rng = jt["range"]
            if not isinstance(rng, list) or len(rng) != 2:
                raise self.error(f"{where}.range", f'expected two angles [lo, hi], e.g. ["-60 deg", "60 deg"]; '
                                                   f"got {_show(rng)}")
            lo = self.quantity(f"{where}.range[0]", rng[0])
            hi = self.quantity(f"{where}.range[1]", rng[1])
            if not lo < hi:
                raise self.error(f"{where}.range", f"needs lo < hi, got {_show(rng)}")
            note = jt.get("note", "")
            if not isinstance(note, str):
                raise self.error(f"{where}.note", f"expected a string, got {type(note).__name__} {_show(note)}")
            given = [k for k in _MOTOR_KEYS if k in jt]
            motor = None
            if given:
                for key in ("peak_torque", "no_load_speed"):
                    if key not in jt:
                        raise self.error(f"{where}.{key}", f"missing key {_show(key)} in [{where}]: a motor has a "
                                                           f"peak torque and a no-load speed", line_of=where)
                values = {k: self.quantity(f"{where}.{k}", jt[k], positive=k not in ("rotor_inertia",
                                                                                        "winding_resistance"),
                                           nonnegative=k in ("rotor_inertia", "winding_resistance"))
                          for k in given}
                if ("torque_constant" in values) != ("winding_resistance" in values):
                    key = "winding_resistance" if "torque_constant" in values else "torque_constant"
                    raise self.error(f"{where}.{key}", f"missing key {_show(key)} in [{where}]: torque_constant and "
                                                       f"winding_resistance are given together", line_of=where)
                try:
                    motor = Motor(**values)
                except ValueError as err:
                    named = [k for k in given if f"Motor.{k}" in str(err)]
                    raise self.error(f"{where}.{named[0]}" if named else where, str(err)) from None
            try:
                joints.append(JointLimits(name, lo, hi, motor, note))
            except ValueError as err:
                raise self.error(where, str(err)) from None
        return Limits(tuple(joints), mu, source)


def _a(kind: str) -> str:
    """``kind`` with its article, for messages ("a mass", "an angle"; "a torque constant")."""
    words = kind.replace("_", " ")
    return ("an " if words[0] in "aeiou" else "a ") + words


def _normalise_unit(unit: str) -> str:
    u = unit.strip().lower().replace("\u00b2", "^2").replace("\u00b7", "").replace("*", "").replace(" ", "")
    return re.sub(r"(?<=m)2$", "^2", u)


def _accepted_spellings(kind: str) -> List[str]:
    return {"mass": ["kg", "g"], "length": ["m", "cm", "mm"], "inertia": ["kg m^2", "g cm^2"],
            "stiffness": ["N m/rad"], "damping": ["N m s/rad"], "gravity": ["m/s^2"], "angle": ["rad", "deg"], "torque": ["N m"],
            "speed": ["rad/s", "deg/s", "rpm"], "torque_constant": ["N m/A"], "resistance": ["ohm", "mohm"]}[kind]


# --------------------------------------------------------------------------- reading
def _printable(text: str, limit: int = 200) -> str:
    """``text`` for a message: control characters, NUL and lone surrogates escaped
    (``\\x00``, ``\\udcff``), cut to ``limit`` characters."""
    out = "".join(ch if ch.isprintable() or ch == " " else repr(ch)[1:-1] for ch in text[:limit])
    return out + ("..." if len(text) > limit else "")


def _kind_of_file(mode: int) -> str:
    for test, kind in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


def _read_path(source: Union[str, bytes, "os.PathLike[str]"]) -> Tuple[str, str]:
    """(label, text) of the robot file at ``source``: a regular file of at most
    ``MAX_FILE_BYTES`` bytes, UTF-8. Anything else is refused before it is read: a FIFO or
    a device is never opened for a blocking read (``os.stat`` first, then a non-blocking
    open and ``os.fstat`` of what was opened)."""
    try:
        path = os.fspath(source)
    except TypeError:
        raise InputTypeError(f"expected a path (str or os.PathLike), got {type(source).__name__}") from None
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, str):
        raise InputTypeError(f"expected a path (str or os.PathLike), got {type(source).__name__}")
    if "\0" in path:
        raise RobotFileError(path, None, None, "the path contains a NUL character (no file can have that name)")
    if not path:
        raise RobotFileError(path, None, None, "the path is empty")

    def refuse(st: os.stat_result) -> None:
        if not stat.S_ISREG(st.st_mode):
            raise RobotFileError(path, None, None, f"not a robot file: the path is {_kind_of_file(st.st_mode)}, "
                                                   f"a robot file must be a regular file")
        if st.st_size > MAX_FILE_BYTES:
            raise RobotFileError(path, None, None, f"the file has {st.st_size} bytes; a robot file has at most "
                                                   f"{MAX_FILE_BYTES} bytes")

    try:
        refuse(os.stat(path))
        flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0)
        fd = os.open(path, flags)
        try:
            refuse(os.fstat(fd))   # the file opened may not be the one looked at
            with os.fdopen(fd, "rb", closefd=False) as fh:
                data = fh.read(MAX_FILE_BYTES + 1)
        finally:
            os.close(fd)
    except OSError as err:
        hint = " (TOML text? pass it to load_text or Robot.from_toml_text)" if "\n" in path else ""
        raise RobotFileError(path, None, None,
                             f"cannot read the robot file: {err.strerror or err}{hint}") from None
    except ValueError as err:
        if isinstance(err, RobotFileError):
            raise
        raise RobotFileError(path, None, None, f"cannot read the robot file: {err}") from None
    if len(data) > MAX_FILE_BYTES:
        raise RobotFileError(path, None, None, f"the file has more than {MAX_FILE_BYTES} bytes; a robot file "
                                               f"has at most {MAX_FILE_BYTES} bytes")
    try:
        return path, data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise RobotFileError(path, None, None, f"not UTF-8 text ({err})") from None


def _check_text(text: Any, label: str = TEXT_LABEL) -> Tuple[str, str]:
    """(label, text) for TOML text given as a string."""
    if not isinstance(text, str):
        raise InputTypeError(f"expected TOML text (a str), got {type(text).__name__}")
    if len(text) > MAX_FILE_BYTES:
        raise RobotFileError(label, None, None, f"the text has {len(text)} characters; a robot file has at most "
                                                f"{MAX_FILE_BYTES} bytes")
    return label, text


def _read_source(source: Union[str, "os.PathLike[str]"]) -> Tuple[str, str]:
    """(label, text) of a path or TOML text, by the rule of :func:`loads`: an
    ``os.PathLike`` is a path; a ``str`` is TOML text if it contains a newline, a path
    otherwise."""
    if isinstance(source, str) and "\n" in source:
        return _check_text(source)
    if not isinstance(source, (str, os.PathLike)):
        raise InputTypeError(f"expected a path or TOML text, got {type(source).__name__}")
    return _read_path(source)


def parameters_from_toml(source: Union[str, "os.PathLike[str]"]) -> Tuple[Dict[str, float], str, str]:
    """The Robot parameters, name and description of a robot file, without building a Robot.

    Parameters
    ----------
    source : str or path-like
        A path, or the TOML text itself, by the rule of :func:`loads` (a ``str`` with a
        newline is text, any other ``str`` or ``os.PathLike`` a path).

    Returns
    -------
    params : dict
        Robot parameter name -> value in SI units; only the keys present in the file
        (plus nothing else: defaults are the Robot's).
    name, description : str

    Raises
    ------
    RobotFileError
        The file cannot be read or is not a valid robot file (message: file, line, key).

    Examples
    --------
    >>> params, name, _ = parameters_from_toml(bundled_path("bqr3"))
    >>> name, params["m_bB"], params["l1"]
    ('BQR3', 10.72, 0.42)
    """
    return _parse(*_read_source(source))[2:5]


def limits_from_toml(source: Union[str, "os.PathLike[str]"]) -> Optional["Limits"]:
    """The limits of a robot file (its ``[limits]`` table), None when it has none.

    Parameters
    ----------
    source : str or path-like
        A path, or the TOML text itself, by the rule of :func:`loads`.

    Returns
    -------
    flexspine.limits.Limits or None

    Raises
    ------
    RobotFileError
        The file cannot be read or is not a valid robot file (message: file, line, key).

    Examples
    --------
    >>> lim = limits_from_toml(bundled_path("bqr3"))
    >>> round(math.degrees(lim["phi_S"].hi), 6), lim.mu
    (60.0, 0.8)
    >>> limits_from_toml(bundled_path("example-long-trunk")) is None
    True
    """
    return _parse(*_read_source(source))[5]


def _parse(label: str, text: str) -> Tuple[str, str, Dict[str, float], str, str, Optional["Limits"]]:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+)", str(err))
        raise RobotFileError(label, int(m.group(1)) if m else None, None, f"not valid TOML: {err}") from None
    except RecursionError:
        raise RobotFileError(label, None, None, "not a robot file: arrays or tables nested too deeply "
                                                "(a robot file nests at most two levels)") from None
    except ValueError as err:  # e.g. an integer of more digits than Python converts
        limit = getattr(sys, "get_int_max_str_digits", lambda: 0)()
        line = None
        if limit and "digits" in str(err):
            problem = f"an integer has more than {limit} digits"
            m = re.search(r"[0-9_]{%d}" % (limit + 1), text)
            line = text.count("\n", 0, m.start()) + 1 if m else None
        else:
            problem = _printable(str(err))
        raise RobotFileError(label, line, None, f"not valid TOML: {problem}") from None
    reader = _Reader(label, text, doc)
    return (label, text) + reader.read() + (reader.limits,)


def _robot(label: str, text: str) -> "Robot":
    from .robot import Robot

    label, text, params, name, description, limits = _parse(label, text)
    try:
        return Robot(**params, name=name, description=description, limits=limits)
    except ValueError as err:  # a check of Robot itself (e.g. a relation between parameters)
        key = _key_of_parameter(str(err))
        line = _key_lines(text).get(key) if key else None
        raise RobotFileError(label, line, key, str(err)) from None


def loads(source: Union[str, "os.PathLike[str]"]) -> "Robot":
    """A :class:`~flexspine.Robot` from a robot file's path or its TOML text.

    Same as :meth:`flexspine.Robot.from_toml`; see the module docstring for the format.
    Which one ``source`` is: an ``os.PathLike`` (``pathlib.Path``) is always a path; a
    ``str`` is TOML text when it contains a newline and a path otherwise (a robot file
    has at least five entries, one a line, so no valid file fits on one line; a path may
    hold ``=``, ``[`` or spaces). :func:`load` takes only paths, :func:`load_text` only
    text.

    Parameters
    ----------
    source : str or path-like
        A path, or the TOML text itself (a ``str`` with a newline).

    Returns
    -------
    Robot
        With ``name`` and ``description`` from the file.

    Raises
    ------
    RobotFileError
        (a ValueError) naming the file, the line and the key.

    Examples
    --------
    >>> robot = loads('''
    ... name = "rod robot"
    ... [rear_trunk]
    ... mass = "10 kg"
    ... length = "24 cm"
    ... [front_trunk]
    ... mass = "16 kg"
    ... length = "0.36 m"
    ... [thigh]
    ... mass = "2.6 kg"
    ... length = "0.42 m"
    ... [shank]
    ... mass = "810 g"
    ... length = "0.42 m"
    ... ''')
    >>> robot.name, robot.l_bB, robot.m2, robot.k_s, robot.g
    ('rod robot', 0.24, 0.81, 0.0, 9.81)
    """
    return _robot(*_read_source(source))


def load_text(text: str, label: str = TEXT_LABEL) -> "Robot":
    """A :class:`~flexspine.Robot` from TOML text (never read as a path).

    Parameters
    ----------
    text : str
        The robot file's text, at most ``MAX_FILE_BYTES`` characters.
    label : str, default "<string>"
        Stands for the file in error messages.

    Returns
    -------
    Robot

    Raises
    ------
    RobotFileError
        Not a valid robot file (message: label, line, key).

    Examples
    --------
    >>> from flexspine import Robot
    >>> load_text(Robot.bqr3().to_toml()) == Robot.bqr3()
    True
    """
    return _robot(*_check_text(text, label))


def load(path: Union[str, "os.PathLike[str]"]) -> "Robot":
    """A :class:`~flexspine.Robot` from the robot file at ``path`` (never read as text).

    Only a regular file of at most ``MAX_FILE_BYTES`` bytes is read; a directory, FIFO,
    device or socket is refused without being read (a FIFO is never waited on).

    Parameters
    ----------
    path : str or path-like
        The robot file.

    Returns
    -------
    Robot
        With ``name`` and ``description`` from the file.

    Raises
    ------
    RobotFileError
        The file cannot be read or is not a valid robot file.

    Examples
    --------
    >>> load(bundled_path("bqr3")).m_bF
    16.08
    """
    return _robot(*_read_path(path))


def _key_of_parameter(message: str) -> Optional[str]:
    """The file key of the first Robot parameter named in an error message."""
    for table, names in BODY_TABLES.items():
        for key, pname in zip(_BODY_KEYS, names):
            if re.search(rf"\b{re.escape(pname)}\b", message):
                return f"{table}.{key}"
    if re.search(r"\bk_s\b", message):
        return "spine.stiffness"
    if re.search(r"\bc_s\b", message):
        return "spine.damping"
    if re.search(r"\bg\b", message):
        return "gravity"
    return None


# --------------------------------------------------------------------------- writing
def _toml_string(s: str) -> str:
    """A TOML basic string (quotes, backslashes and control characters escaped)."""
    out = ['"']
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\r":
            out.append("\\r")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _quantity(x: float, kind: str) -> str:
    return _toml_string(f"{float(x)!r} {_UNITS[kind][0]}")


def dumps(robot: "Robot", *, name: Optional[str] = None, description: Optional[str] = None) -> str:
    """The robot file (TOML text) of ``robot``; ``loads(dumps(robot)) == robot`` exactly.

    Numbers are written in SI units with ``repr`` (the shortest text that reads back to the
    same float). A CoM offset or inertia equal to its rod default (``l / 2``,
    ``m l^2 / 12``) is left out, so a file stays as short as the robot's description.

    Parameters
    ----------
    robot : Robot
        The robot to write.
    name, description : str, optional
        Override the robot's own ``name`` / ``description``.

    Returns
    -------
    str
        TOML text.

    Raises
    ------
    ValueError
        If ``robot`` is not a Robot or ``description`` not a string (``InputTypeError``,
        also a ``TypeError``), or ``name`` is not a non-empty string.

    Examples
    --------
    >>> from flexspine import Robot
    >>> text = dumps(Robot.bqr3(k_s=120.0))
    >>> print(text.splitlines()[5])
    gravity = "9.81 m/s^2"
    >>> loads(text) == Robot.bqr3(k_s=120.0)
    True
    """
    from .robot import Robot

    if not isinstance(robot, Robot):
        raise InputTypeError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    name = robot.name if name is None else name
    description = robot.description if description is None else description
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name must be a non-empty string, got {_show(name)}")
    if not isinstance(description, str):
        raise InputTypeError(f"description must be a string, got {type(description).__name__}")
    lines = [
        "# flexspine robot file: planar quadruped, two trunk segments joined by a torsion-spring spine.",
        "# Quantities are \"<number> <unit>\" strings; see docs/robot-files.md.",
        f"format = {FORMAT_VERSION}",
        f"name = {_toml_string(name)}",
        f"description = {_toml_string(description)}",
        f"gravity = {_quantity(robot.g, 'gravity')}",
    ]
    for table, (m, l, c, j) in BODY_TABLES.items():
        mass, length = getattr(robot, m), getattr(robot, l)
        lines += ["", f"[{table}]".ljust(16) + f"# {_TABLE_COMMENTS[table]}",
                  f"mass = {_quantity(mass, 'mass')}", f"length = {_quantity(length, 'length')}"]
        if getattr(robot, c) != length / 2:
            lines.append(f"com_offset = {_quantity(getattr(robot, c), 'length')}")
        if getattr(robot, j) != mass * length ** 2 / 12:
            lines.append(f"inertia = {_quantity(getattr(robot, j), 'inertia')}")
    lines += ["", "[spine]".ljust(16) + f"# {_TABLE_COMMENTS['spine']}",
              f"stiffness = {_quantity(robot.k_s, 'stiffness')}"]
    if robot.c_s != 0.0:
        lines.append(f"damping = {_quantity(robot.c_s, 'damping')}")
    lines.append("")
    if robot.limits is not None:
        lines += _limits_lines(robot.limits)
    return "\n".join(lines)


#: Comments of the joint tables of [limits].
_JOINT_COMMENTS = {"phi_S": "spine joint", "a_hFL": "front-left hip", "a_kFL": "front-left knee",
                   "a_hFR": "front-right hip", "a_kFR": "front-right knee", "a_hBL": "back-left hip",
                   "a_kBL": "back-left knee", "a_hBR": "back-right hip", "a_kBR": "back-right knee"}


def _angle(x: float) -> str:
    """An angle [rad] as a quantity string: in degrees of at most six decimals when that
    text reads back to exactly ``x`` (``"-60.0 deg"``), in radians otherwise."""
    factor = _UNITS["angle"][1]["deg"]
    d = float(x) / factor
    for text in [repr(round(d, k)) for k in range(0, 7)]:
        if float(text) * factor == x:
            return _toml_string(f"{text} deg")
    return _quantity(x, "angle")


def _limits_lines(limits: "Limits") -> List[str]:
    """The ``[limits]`` table and its nine joint tables (read back exactly by the reader)."""
    lines = ["[limits]".ljust(16) + "# joint ranges, motors at the joint (after the gearbox), toe friction; "
             "docs/limits.md",
             f"mu = {float(limits.mu)!r}".ljust(16) + "# Coulomb friction coefficient of the toes on the ground"]
    if limits.source:
        lines.append(f"source = {_toml_string(limits.source)}")
    for j in limits.joints:
        lines += ["", f"[limits.{j.joint}]".ljust(16) + f"# {_JOINT_COMMENTS[j.joint]}",
                  f"range = [{_angle(j.lo)}, {_angle(j.hi)}]"]
        m = j.motor
        if m is not None:
            lines += [f"peak_torque = {_quantity(m.peak_torque, 'torque')}",
                      f"no_load_speed = {_quantity(m.no_load_speed, 'speed')}"]
            if m.stall_torque is not None:
                lines.append(f"stall_torque = {_quantity(m.stall_torque, 'torque')}")
            if m.rotor_inertia != 0.0:
                lines.append(f"rotor_inertia = {_quantity(m.rotor_inertia, 'inertia')}")
            if m.torque_constant is not None and m.winding_resistance is not None:
                lines += [f"torque_constant = {_quantity(m.torque_constant, 'torque_constant')}",
                          f"winding_resistance = {_quantity(m.winding_resistance, 'resistance')}"]
        if j.note:
            lines.append(f"note = {_toml_string(j.note)}")
    lines.append("")
    return lines


# --------------------------------------------------------------------------- bundled robots
def bundled_robots() -> List[str]:
    """Names of the robot files shipped with flexspine (``flexspine/robots/*.toml``).

    Returns
    -------
    list of str
        Sorted names, without the ``.toml`` suffix.

    Examples
    --------
    >>> bundled_robots()
    ['bqr3', 'example-long-trunk']
    """
    return sorted(f[:-5] for f in os.listdir(_PACKAGE_ROBOTS) if f.endswith(".toml"))


def bundled_path(name: str) -> str:
    """Path of the shipped robot file ``name`` (see :func:`bundled_robots`).

    Parameters
    ----------
    name : str
        One of :func:`bundled_robots`.

    Returns
    -------
    str
        The file's absolute path inside the installed package.

    Raises
    ------
    ValueError
        No shipped robot of that name.

    Examples
    --------
    >>> os.path.basename(bundled_path("bqr3"))
    'bqr3.toml'
    """
    names = bundled_robots()
    if name not in names:
        raise ValueError(f"no bundled robot {name!r}; bundled robots: {', '.join(names)}")
    return os.path.join(_PACKAGE_ROBOTS, name + ".toml")


def load_robot(path: Union[str, "os.PathLike[str]"]) -> "Robot":
    """The robot of a ``--robot`` argument: a robot file's path, or the name of a bundled
    robot (``bqr3``, ``example-long-trunk``) when no file of that name exists.

    Parameters
    ----------
    path : str or path-like
        A robot file, or a shipped robot's name.

    Returns
    -------
    Robot
        With ``name`` and ``description`` from the file.

    Raises
    ------
    RobotFileError
        Missing or invalid file (message: file, line, key).

    Examples
    --------
    >>> load_robot("example-long-trunk").name
    'example-long-trunk'
    """
    try:
        p = os.fspath(path)
    except TypeError:
        raise InputTypeError(f"expected a robot file's path or a bundled robot's name, got {type(path).__name__}") from None
    if isinstance(p, str) and p and "\0" not in p and not os.path.exists(p):
        if p in bundled_robots():
            return load(bundled_path(p))
        raise RobotFileError(p, None, None, "no such robot file (bundled robots: "
                                            + ", ".join(bundled_robots()) + ")")
    return load(p)


def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--robot FILE`` to a command's parser; read it back with :func:`robot_from_args`.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser (or subparser).

    Examples
    --------
    >>> p = argparse.ArgumentParser()
    >>> add_robot_argument(p)
    >>> robot_from_args(p.parse_args(["--robot", "bqr3"])).name
    'BQR3'
    >>> robot_from_args(p.parse_args([])).name
    'BQR3'
    """
    parser.add_argument("--robot", metavar="FILE", default=None,
                        help="robot file (TOML, see docs/robot-files.md) or a bundled robot's name ("
                             + ", ".join(bundled_robots()) + "); default bqr3")


def robot_from_args(args: argparse.Namespace) -> "Robot":
    """The Robot named by ``args.robot`` (BQR3 when not given).

    Parameters
    ----------
    args : argparse.Namespace
        With the attribute ``robot`` of :func:`add_robot_argument` (a missing attribute
        counts as not given).

    Returns
    -------
    Robot
        The robot of the file, or BQR3.

    Raises
    ------
    RobotFileError
        The file is missing or bad (file, line, key in the message).

    Examples
    --------
    >>> robot_from_args(argparse.Namespace(robot="example-long-trunk")).k_s
    150.0
    """
    from .robot import Robot

    path = getattr(args, "robot", None)
    return Robot.bqr3() if path is None else load_robot(path)
