"""Robot files (TOML): exact round trip, the shipped robots, units, and bad files.

Every bad file must raise RobotFileError naming the file, the line and the key.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

import flexspine
from flexspine import BQR3, Robot
from flexspine.robot_file import (RobotFileError, add_robot_argument, bundled_path, bundled_robots, dumps, load,
                                  load_robot, loads, parameters_from_toml, robot_from_args)

GOOD = """\
format = 1
name = "test robot"
description = "for the tests"
gravity = "9.80665 m/s^2"

[rear_trunk]
mass = "10.72 kg"
length = "0.24 m"

[front_trunk]
mass = "16.08 kg"
length = "0.36 m"

[thigh]
mass = "2.6 kg"
length = "0.42 m"

[shank]
mass = "0.81 kg"
length = "0.42 m"

[spine]
stiffness = "12.5 N m/rad"
"""


def write(tmp_path, text, name="robot.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_read_good_file_and_text(tmp_path):
    r = Robot.from_toml(write(tmp_path, GOOD))
    assert r == Robot.bqr3(g=9.80665, k_s=12.5)
    assert r.name == "test robot" and r.description == "for the tests"
    assert Robot.from_toml(GOOD) == r  # text instead of a path
    assert load(write(tmp_path, GOOD)) == r


@pytest.mark.parametrize("overrides", [
    {}, {"k_s": 120.0}, {"g": 1.62, "c1": 0.1, "J2": 0.05},
    {"m_bB": 1 / 3, "l1": 0.1 + 0.2, "c_bF": -0.01, "J_bB": 1e-300, "k_s": 7.123456789012345e-5},
])
def test_round_trip_exact(overrides):
    r = Robot.bqr3(**overrides)
    back = Robot.from_toml(r.to_toml())
    assert back == r  # every float identical (repr round trip)
    assert [getattr(back, k) for k in r.to_dict()] == [getattr(r, k) for k in r.to_dict()]
    assert back.name == r.name and back.description == r.description


def test_round_trip_random_parameters():
    rng = np.random.default_rng(3)
    for _ in range(50):
        p = {k: float(v) for k, v in zip(BQR3, rng.uniform(0.01, 30.0, 8))}
        p.update(k_s=float(rng.uniform(0, 500)), g=float(rng.uniform(0, 20)), c2=float(rng.uniform(-1, 1)),
                 J1=float(rng.uniform(1e-6, 1)))
        r = Robot(**p, name='odd "name" \\ with\ttabs\nand lines', description="ünïcødé")
        back = Robot.from_toml(r.to_toml())
        assert back == r and back.name == r.name and back.description == r.description


def test_rod_defaults_left_out_and_explicit_values_written():
    text = Robot.bqr3().to_toml()
    assert "com_offset" not in text and "inertia" not in text
    text = Robot.bqr3(c1=0.1, J_bF=0.2).to_toml()
    assert 'com_offset = "0.1 m"' in text and 'inertia = "0.2 kg m^2"' in text


def test_shipped_bqr3_is_table4_and_canonical():
    path = bundled_path("bqr3")
    params, name, description = parameters_from_toml(path)
    assert name == "BQR3" and "Table 4" in description
    assert params == {"m_bB": 10.72, "m_bF": 16.08, "m1": 2.6, "m2": 0.81, "l_bB": 0.24, "l_bF": 0.36,
                      "l1": 0.42, "l2": 0.42, "k_s": 0.0, "g": 9.81}
    assert Robot.from_toml(path) == Robot.bqr3()
    assert BQR3 == {k: params[k] for k in BQR3}
    # the shipped file is exactly what the writer produces (one canonical form)
    with open(path) as fh:
        assert Robot.bqr3().to_toml() == fh.read()
    # overrides still work on top of the file
    assert Robot.bqr3(k_s=3.0).k_s == 3.0 and Robot.bqr3(k_s=3.0).m_bB == 10.72


def test_shipped_example_has_other_proportions_and_explicit_inertias():
    assert bundled_robots() == ["bqr3", "example-long-trunk"]
    ex = load_robot("example-long-trunk")
    b = Robot.bqr3()
    assert ex.l_bB / ex.l_bF != b.l_bB / b.l_bF and ex.l1 != ex.l2
    assert ex.c1 != ex.l1 / 2 and ex.J2 != ex.m2 * ex.l2 ** 2 / 12 and ex.k_s > 0
    assert "not a real machine" in ex.description
    with open(bundled_path("example-long-trunk")) as fh:
        assert ex.to_toml() == fh.read()


def test_units_are_converted():
    text = (GOOD.replace('"10.72 kg"', '"10720 g"').replace('length = "0.24 m"', 'length = "24 cm"')
            .replace('length = "0.36 m"', 'length = "360mm"'))
    text = text.replace('[thigh]\nmass = "2.6 kg"\nlength = "0.42 m"',
                        '[thigh]\nmass = "2.6 kg"\nlength = "0.42 m"\ninertia = "382200 g cm^2"\n'
                        'com_offset = "0.2 m"')
    r = Robot.from_toml(text)
    assert r.m_bB == pytest.approx(10.72, rel=1e-15) and r.l_bB == pytest.approx(0.24, rel=1e-15)
    assert r.l_bF == pytest.approx(0.36, rel=1e-15)
    assert r.J1 == pytest.approx(0.03822, rel=1e-14) and r.c1 == 0.2
    # equivalent spellings of the same unit
    for spelling in ("kg*m^2", "kg m2", "kg·m²", "KG M^2"):
        assert Robot.from_toml(text.replace('"382200 g cm^2"', f'"0.03822 {spelling}"')).J1 == 0.03822


def _error(tmp_path, text):
    path = write(tmp_path, text)
    with pytest.raises(RobotFileError) as info:
        Robot.from_toml(path)
    err = info.value
    assert err.path == path and str(err).startswith(path)
    return err


def _line_of(text, needle):
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


@pytest.mark.parametrize("old,new,key,needle,problem", [
    ('mass = "2.6 kg"', 'mass = "2.6 kg"\nwidth = "0.1 m"', "thigh.width", "width", "unknown key 'width'"),
    ('name = "test robot"', 'name = "test robot"\ncolour = "red"', "colour", "colour", "unknown key 'colour'"),
    ('[spine]\nstiffness = "12.5 N m/rad"', '[spine]\nstiffness = "12.5 N m/rad"\nfriction = "1 N m"',
     "spine.friction", "friction", "unknown key 'friction'"),
    ('[spine]\nstiffness = "12.5 N m/rad"', '[spine]\nstiffness = "12.5 N m/rad"\ndamping = "-1 N m s/rad"',
     "spine.damping", "damping", "damping"),
    ('[shank]\nmass = "0.81 kg"\n', '[shank]\n', "shank.mass", "[shank]", "missing key 'mass'"),
    ('"10.72 kg"', '"10.72 lb"', "rear_trunk.mass", "10.72 lb", "wrong unit 'lb'"),
    ('length = "0.36 m"', 'length = "0.36 kg"', "front_trunk.length", "0.36 kg", "wrong unit 'kg'"),
    ('"10.72 kg"', "10.72", "rear_trunk.mass", "10.72", "no unit"),
    ('"10.72 kg"', '"10.72"', "rear_trunk.mass", "10.72", "no unit"),
    ('"10.72 kg"', 'true', "rear_trunk.mass", "true", "got bool"),
    ('"10.72 kg"', '"heavy"', "rear_trunk.mass", "heavy", "expected '<number> <unit>'"),
    ('"10.72 kg"', '"-10.72 kg"', "rear_trunk.mass", "-10.72", "must be > 0"),
    ('"10.72 kg"', '"0 kg"', "rear_trunk.mass", "0 kg", "must be > 0"),
    ('length = "0.42 m"\n\n[shank]', 'length = "nan m"\n\n[shank]', "thigh.length", "nan m", "must be finite"),
    ('"12.5 N m/rad"', '"-1 N m/rad"', "spine.stiffness", "-1 N", "must be >= 0"),
    ('"9.80665 m/s^2"', '"-9.81 m/s^2"', "gravity", "-9.81", "must be >= 0"),
    ('"9.80665 m/s^2"', '"9.81 m/s"', "gravity", "9.81 m/s", "wrong unit 'm/s'"),
    ('name = "test robot"', 'name = 3', "name", "name = 3", "expected a string"),
    ('name = "test robot"', 'name = ""', "name", 'name = ""', "must not be empty"),
    ("format = 1", "format = 2", "format", "format = 2", "format 1, got 2"),
])
def test_bad_entries_name_file_line_and_key(tmp_path, old, new, key, needle, problem):
    assert old in GOOD
    text = GOOD.replace(old, new, 1)
    err = _error(tmp_path, text)
    assert err.key == key, str(err)
    assert problem in str(err), str(err)
    assert err.line == _line_of(text, needle), str(err)
    assert f":{err.line}: {key}:" in str(err)


def test_missing_table_and_name(tmp_path):
    text = GOOD.replace('[thigh]\nmass = "2.6 kg"\nlength = "0.42 m"\n', "")
    err = _error(tmp_path, text)
    assert err.key == "thigh" and "missing table [thigh]" in str(err)
    err = _error(tmp_path, GOOD.replace('name = "test robot"\n', ""))
    assert err.key == "name" and "missing key 'name'" in str(err)


def test_syntax_error_names_line(tmp_path):
    text = GOOD.replace('length = "0.36 m"', 'length = "0.36 m')
    err = _error(tmp_path, text)
    assert err.line == _line_of(text, '"0.36 m') and "not valid TOML" in str(err)


def test_table_given_as_value(tmp_path):
    err = _error(tmp_path, 'spine = "stiff"\n' + GOOD.replace('[spine]\nstiffness = "12.5 N m/rad"\n', ""))
    assert err.key == "spine" and err.line == 1


def test_missing_file_and_bad_source(tmp_path):
    with pytest.raises(RobotFileError, match="cannot read the robot file"):
        Robot.from_toml(str(tmp_path / "nope.toml"))
    with pytest.raises(RobotFileError, match="no such robot file"):
        load_robot(str(tmp_path / "nope.toml"))
    with pytest.raises(TypeError, match="path or TOML text"):
        Robot.from_toml(3)
    with pytest.raises(ValueError, match="no bundled robot 'x'"):
        bundled_path("x")
    with pytest.raises(ValueError, match="name must be a non-empty string"):
        dumps(Robot.bqr3(), name="")


def test_argparse_helper(tmp_path):
    import argparse

    p = argparse.ArgumentParser()
    add_robot_argument(p)
    assert robot_from_args(p.parse_args([])) == Robot.bqr3()
    path = write(tmp_path, GOOD)
    assert robot_from_args(p.parse_args(["--robot", path])).k_s == 12.5
    assert robot_from_args(p.parse_args(["--robot", "example-long-trunk"])).name == "example-long-trunk"


def test_replace_keeps_name():
    r = load_robot("example-long-trunk").replace(k_s=1.0)
    assert r.name == "example-long-trunk" and r.k_s == 1.0
    with pytest.raises(ValueError, match="unknown Robot parameter"):
        r.replace(width=1.0)


def test_robot_files_ship_in_the_package():
    # the files sit inside the python package (maturin puts python/flexspine/** into the wheel)
    here = os.path.dirname(flexspine.__file__)
    assert os.path.isfile(os.path.join(here, "robots", "bqr3.toml"))
    out = subprocess.run([sys.executable, "-c", "import flexspine; print(flexspine.Robot.bqr3().name)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "BQR3"


def test_reproduce_takes_robot_file(tmp_path):
    import json

    from flexspine.cli import main

    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--speeds", "7", "--spine-angles", "-25", "--no-progress",
                 "--robot", "example-long-trunk", "--out", str(out)]) == 0
    with open(out / "run.json") as fh:
        run = json.load(fh)
    assert run["settings"]["robot"]["name"] == "example-long-trunk"
    assert run["settings"]["robot"]["parameters"] == load_robot("example-long-trunk").to_dict()


def test_reproduce_bad_robot_file_exits_2_naming_file_line_key(tmp_path, capsys):
    from flexspine.cli import main

    bad = write(tmp_path, GOOD.replace('"0.81 kg"', '"0.81 kgs"'))
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--robot", bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--robot: {bad}:{_line_of(GOOD, '0.81 kg')}: shank.mass: wrong unit 'kgs'" in err
    assert not out.exists()


def test_docstring_examples_run():
    import doctest

    import flexspine.robot_file

    result = doctest.testmod(flexspine.robot_file)
    assert result.attempted > 5 and result.failed == 0


@pytest.mark.skipif(not os.environ.get("FLEXSPINE_DIST"), reason="set FLEXSPINE_DIST to the folder of "
                    "scripts/build_dist.sh to check the built wheel")
def test_built_wheel_ships_the_robot_files():
    import glob
    import zipfile

    wheels = glob.glob(os.path.join(os.environ["FLEXSPINE_DIST"], "flexspine-*.whl"))
    assert len(wheels) == 1
    names = zipfile.ZipFile(wheels[0]).namelist()
    for robot in bundled_robots():
        assert f"flexspine/robots/{robot}.toml" in names


# --------------------------------------------------------------------------- hostile files and paths
def test_deeply_nested_toml_is_a_robot_file_error(tmp_path):
    """Before: tomllib's RecursionError leaked out."""
    deep = GOOD + "x = " + "[" * 100_000 + "]" * 100_000 + "\n"
    path = write(tmp_path, deep)
    with pytest.raises(RobotFileError, match=r"nested too deeply") as info:
        load(path)
    assert info.value.path == path and str(info.value).startswith(path + ":")
    with pytest.raises(RobotFileError, match=r"^<string>: .*nested too deeply"):
        Robot.from_toml(deep)
    with pytest.raises(RobotFileError, match=r"nested too deeply"):
        Robot.from_toml("name = 'x'\nmass = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n")


def test_huge_integer_is_a_robot_file_error_with_its_line(tmp_path):
    """Before: CPython's int-limit ValueError ("Exceeds the limit (4300 digits)") leaked out."""
    path = write(tmp_path, GOOD.replace("format = 1", "format = " + "9" * 5000))
    with pytest.raises(RobotFileError, match=r"an integer has more than \d+ digits") as info:
        load(path)
    assert info.value.path == path and info.value.line == 1
    text = GOOD + "extra = " + "1" * 5000 + "\n"
    with pytest.raises(RobotFileError, match=r"more than \d+ digits") as info:
        Robot.from_toml(text)
    assert info.value.line == _line_of(text, "extra =")


def test_nul_in_path_is_a_robot_file_error_naming_the_path():
    """Before: a bare ValueError("embedded null byte")."""
    for fn in (load, Robot.from_toml, load_robot):
        with pytest.raises(RobotFileError, match=r"robot\\x00\.toml: the path contains a NUL character") as info:
            fn("robot\0.toml")
        assert info.value.path == "robot\0.toml" and "\0" not in str(info.value)


def test_path_with_equals_sign_or_brackets_is_read_as_a_path(tmp_path):
    """Before: a path containing '=' was taken for TOML text, so valid files were rejected
    (also through --robot)."""
    folder = tmp_path / "k_s=12.5 [spring]"
    folder.mkdir()
    path = write(folder, GOOD, name="a=b.toml")
    expected = Robot.from_toml(GOOD)
    assert Robot.from_toml(path) == expected and loads(path) == expected and load(path) == expected
    assert load_robot(path) == expected and parameters_from_toml(path)[1] == "test robot"
    import argparse

    p = argparse.ArgumentParser()
    add_robot_argument(p)
    assert robot_from_args(p.parse_args(["--robot", path])) == expected
    # and a one-line string that is not a file is a missing file, not bad TOML
    with pytest.raises(RobotFileError, match=r"cannot read the robot file"):
        Robot.from_toml(str(tmp_path / "name = 'x'"))


def test_text_and_path_are_explicit(tmp_path):
    path = write(tmp_path, GOOD)
    assert Robot.from_toml_text(GOOD) == load(path) == Robot.from_toml(GOOD)
    import pathlib

    assert Robot.from_toml(pathlib.Path(path)) == load(pathlib.Path(path))
    with pytest.raises(RobotFileError, match=r"^<string>:"):
        Robot.from_toml_text(GOOD.replace('"10.72 kg"', '"10.72 lb"'))
    with pytest.raises(RobotFileError, match=r"cannot read the robot file.*TOML text\? pass it to load_text"):
        load(GOOD)  # load takes paths only
    with pytest.raises(TypeError, match=r"expected TOML text"):
        Robot.from_toml_text(pathlib.Path(path))
    with pytest.raises(TypeError, match=r"expected a path"):
        load(3.5)


def _feed_fifo(fifo, text, stop):
    """Write ``text`` into ``fifo`` as soon as a reader opens it, until ``stop`` is set."""
    import errno
    import time

    while not stop.is_set():
        try:
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError as err:
            if err.errno != errno.ENXIO:  # ENXIO: no reader yet
                return
            time.sleep(0.01)
            continue
        try:
            os.write(fd, text.encode())
        finally:
            os.close(fd)
        return


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_and_devices_are_refused_without_reading(tmp_path):
    """Before: a FIFO was opened and read (blocking until a writer came: here a writer
    feeds it a valid file, which was accepted) and /dev/zero was read without bound."""
    import threading

    fifo = str(tmp_path / "robot.toml")
    os.mkfifo(fifo)
    stop = threading.Event()
    feeder = threading.Thread(target=_feed_fifo, args=(fifo, GOOD, stop), daemon=True)
    feeder.start()
    try:
        for fn in (load, Robot.from_toml, load_robot):
            with pytest.raises(RobotFileError, match=r"the path is a FIFO \(named pipe\), a robot file must be a regular file"):
                fn(fifo)
    finally:
        stop.set()
        feeder.join(5)
    for device in ("/dev/zero", "/dev/urandom", "/dev/null"):
        if os.path.exists(device):
            with pytest.raises(RobotFileError, match=r"the path is a character device"):
                load_robot(device)
    with pytest.raises(RobotFileError, match=r"the path is a directory"):
        load(str(tmp_path))


def test_file_and_text_size_are_bounded(tmp_path):
    """Before: a file of any size was read whole (and a 2 MiB comment accepted)."""
    from flexspine.robot_file import MAX_FILE_BYTES

    assert MAX_FILE_BYTES == 1 << 20
    big = GOOD + "#" * (2 << 20) + "\n"
    path = write(tmp_path, big)
    with pytest.raises(RobotFileError, match=r"the file has \d+ bytes; a robot file has at most 1048576 bytes"):
        load(path)
    with pytest.raises(RobotFileError, match=r"a robot file has at most 1048576 bytes"):
        Robot.from_toml(big)
    just = GOOD + "#" * (MAX_FILE_BYTES - len(GOOD) - 1) + "\n"
    assert load(write(tmp_path, just, "just.toml")) == Robot.from_toml(GOOD)


def test_long_quantity_string_is_refused(tmp_path):
    """Before: a quantity's number-and-unit pattern took time quadratic in the string's
    length (a 1 MiB value of spaces ran for minutes); a quantity is at most 100 characters."""
    text = GOOD.replace('"10.72 kg"', '"10.72' + " " * 5000 + 'kg"')
    with pytest.raises(RobotFileError, match=r"rear_trunk\.mass: .*a string of 5007 characters \(at most 100\)") as info:
        Robot.from_toml(text)
    assert info.value.line == _line_of(text, "10.72 ")
    assert Robot.from_toml(GOOD.replace('"10.72 kg"', '"10.72' + " " * 90 + 'kg"')).m_bB == 10.72


def test_messages_escape_control_characters_and_cut_long_values(tmp_path):
    text = GOOD.replace('[thigh]\n', '[thigh]\n"w\\u0007" = "' + "x" * 5000 + '"\n')
    with pytest.raises(RobotFileError) as info:
        Robot.from_toml(text)
    msg = str(info.value)
    assert "\x07" not in msg and "\\x07" in msg and len(msg) < 600
    with pytest.raises(RobotFileError, match=r"'\\udcff\.toml'|\\udcff\.toml: ") as info:
        load("\udcff.toml")
    str(info.value).encode("utf-8")  # printable: no lone surrogate in the message


def test_dumps_checks_its_arguments():
    """Before: dumps(None) raised AttributeError and description=3 a TypeError of the writer."""
    for bad in (None, "robot", BQR3):
        with pytest.raises(ValueError, match=r"robot must be a flexspine.Robot"):
            dumps(bad)
    for bad in (3, b"text", ["a"]):
        with pytest.raises(ValueError, match=r"description must be a string"):
            dumps(Robot.bqr3(), description=bad)
    with pytest.raises(ValueError, match=r"name must be a non-empty string"):
        dumps(Robot.bqr3(), name=3)


def test_line_numbers_count_only_newlines():
    """Before: str.splitlines also broke lines at U+2028, U+2029 and U+0085 (allowed inside
    TOML strings), so every later line number was off."""
    text = GOOD.replace('description = "for the tests"', 'description = "a\u2028b\u0085c\u2029d"')
    text = text.replace('"10.72 kg"', '"10.72 lb"')
    with pytest.raises(RobotFileError, match=r"wrong unit 'lb'") as info:
        Robot.from_toml(text)
    assert info.value.line == text.split("\n").index('mass = "10.72 lb"') + 1 == 7


def test_rotor_inertia_in_a_file_is_the_robots_armature():
    """``rotor_inertia`` (reflected N^2 J_rotor, any inertia unit) is read into the motors and
    becomes the robot's armature (M's diagonal); written back exactly; different rotors, other robots."""
    text = Robot.bqr3().to_toml()
    hip = 'note = "MIT Cheetah 3 hip actuator'
    assert text.count(hip) == 4
    marked = text.replace(hip, 'rotor_inertia = "596800 g cm^2"\n' + hip, 1)      # the first hip: a_hFL
    robot = Robot.from_toml_text(marked)
    assert robot.limits["a_hFL"].motor.rotor_inertia == pytest.approx(0.05968, rel=1e-12)
    assert robot.armature[4] == robot.limits["a_hFL"].motor.rotor_inertia
    assert np.count_nonzero(robot.armature) == 1
    back = Robot.from_toml_text(robot.to_toml())
    assert back == robot and back.limits == robot.limits and back.to_toml() == robot.to_toml()
    assert 'rotor_inertia = "0.05968 kg m^2"' in robot.to_toml()
    assert robot != Robot.bqr3()
    q = np.zeros(12)
    assert robot.mass_matrix(q)[4, 4] - Robot.bqr3().mass_matrix(q)[4, 4] == pytest.approx(0.05968, rel=1e-12)
    with pytest.raises(RobotFileError, match="rotor_inertia"):
        Robot.from_toml_text(text.replace(hip, 'rotor_inertia = "-1 kg m^2"\n' + hip, 1))
