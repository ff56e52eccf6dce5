"""Output folders and files are replaced whole or not at all (flexspine._atomic)."""

from __future__ import annotations

import os
import signal
import stat

import numpy as np
import pytest

from flexspine import _atomic
from flexspine._atomic import (MARKER, OLD_TAG, TMP_TAG, OutputError, OutputPathError, Terminated,
                               atomic_output_dir, atomic_write_file, check_output_dir, check_output_file,
                               cli_signal_handling)

DEAD_PID = 999_999_999  # above the kernel's pid_max: never a live process


def _write(folder, **files):
    for name, text in files.items():
        with open(os.path.join(folder, name), "w") as fh:
            fh.write(text)


def _contents(folder):
    return {n: open(os.path.join(folder, n)).read() for n in os.listdir(folder) if n != MARKER}


def _leftovers(folder):
    return [n for n in os.listdir(folder) if TMP_TAG in n or OLD_TAG in n]


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_new_folder_with_missing_parents_gets_the_umask(tmp_path, umask022):
    out = tmp_path / "a" / "b" / "out"
    with atomic_output_dir(out) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path / "a" / "b")      # a sibling of the target
        assert not out.exists()
        _write(tmp, x="1")
    assert _contents(out) == {"x": "1"} and (out / MARKER).is_file()
    assert stat.S_IMODE(out.stat().st_mode) == 0o755                 # not mkdtemp's 0700
    assert _leftovers(tmp_path / "a" / "b") == []


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_existing_output_is_replaced_whole(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(_atomic, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    with atomic_output_dir(out) as tmp:
        _write(tmp, old1="a", old2="b", common="old")
    os.chmod(out, 0o750)
    with atomic_output_dir(out) as tmp:
        _write(tmp, common="new", new="c")
    assert _contents(out) == {"common": "new", "new": "c"}           # no old file beside the new ones
    assert stat.S_IMODE(out.stat().st_mode) == 0o750                 # the replaced folder's permissions
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_failure_keeps_the_previous_output_whole(tmp_path, exc):
    out = tmp_path / "out"
    with atomic_output_dir(out) as tmp:
        _write(tmp, a="old")
    with pytest.raises(type(exc)):
        with atomic_output_dir(out) as tmp:
            _write(tmp, a="new", b="new")
            raise exc
    assert _contents(out) == {"a": "old"}
    assert _leftovers(tmp_path) == []


def test_failure_removes_the_parents_it_created(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_output_dir(tmp_path / "x" / "y" / "out"):
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_sigterm_cleans_up_like_sigint(tmp_path, signame):
    sig = getattr(signal, signame)
    out = tmp_path / "out"
    previous = signal.getsignal(sig)
    with pytest.raises(Terminated) as info:
        with cli_signal_handling():                                   # the command line's run
            with atomic_output_dir(out) as tmp:
                _write(tmp, a="partial")
                os.kill(os.getpid(), sig)
                for _ in range(10_000):   # the handler raises at the next bytecode
                    pass
    assert info.value.signum == sig
    assert not out.exists() and _leftovers(tmp_path) == []
    assert signal.getsignal(sig) is previous                          # handler restored


def test_library_installs_no_signal_handler(tmp_path):
    # the atomic writers leave a host program's handlers alone (only the CLI's run sets its own)
    seen = []

    def host_handler(signum, frame):
        seen.append(signum)

    previous = {s: signal.signal(s, host_handler) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        with atomic_output_dir(tmp_path / "out") as tmp:
            assert signal.getsignal(signal.SIGTERM) is host_handler
            assert signal.getsignal(signal.SIGHUP) is host_handler
            _write(tmp, a="1")
        with atomic_write_file(tmp_path / "f.txt") as tmp:
            assert signal.getsignal(signal.SIGTERM) is host_handler
            os.kill(os.getpid(), signal.SIGTERM)                      # the host's handler runs, no Terminated
            for _ in range(10_000):
                pass
            open(tmp, "w").write("x")
        assert seen == [signal.SIGTERM] and (tmp_path / "f.txt").read_text() == "x"
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
    import subprocess
    import sys

    # the handlers as inherited (SIG_IGN for SIGHUP under nohup), then after the imports: unchanged
    code = ("import signal; before = (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGHUP)); "
            "import flexspine, flexspine._atomic, flexspine.export, flexspine.cli; "
            "print((signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGHUP)) == before)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.stdout.strip() == "True", res.stderr                   # nothing installed on import


def test_forked_child_keeps_the_default_sigterm(tmp_path):
    if not hasattr(os, "fork"):
        pytest.skip("no fork")
    with cli_signal_handling():
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(100_000):
                    pass
            finally:
                os._exit(3)   # reached only if the signal did not terminate the child
        _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGTERM


def test_foreign_folder_is_refused_and_untouched(tmp_path):
    out = tmp_path / "home"
    out.mkdir()
    _write(out, thesis="precious")
    with pytest.raises(OutputError, match="did not write"):
        check_output_dir(out)
    with pytest.raises(OutputError, match="did not write"):
        with atomic_output_dir(out):
            pytest.fail("must not run")
    assert _contents(out) == {"thesis": "precious"}
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output_dir(tmp_path / "file")
    with pytest.raises(OutputError, match="non-empty"):
        check_output_dir("  ")


def test_stale_temporaries_of_dead_runs_are_removed(tmp_path):
    out = tmp_path / "out"
    dead = tmp_path / f".out{TMP_TAG}{DEAD_PID}-abcd"
    dead.mkdir()
    _write(dead, junk="x")
    alive = tmp_path / f".out{TMP_TAG}{os.getpid()}-beef"                # a live run's: kept
    alive.mkdir()
    other = tmp_path / f".other{TMP_TAG}{DEAD_PID}-abcd"                  # another target's: not ours
    other.mkdir()
    with atomic_output_dir(out) as tmp:
        _write(tmp, a="1")
    assert not dead.exists() and alive.exists() and other.exists()


def test_orphaned_backup_of_a_killed_swap_is_restored(tmp_path):
    # killed between the two renames of the fallback swap: the old output sits under its backup name
    backup = tmp_path / f".out{OLD_TAG}{DEAD_PID}-abcd"
    backup.mkdir()
    _write(backup, a="old")
    (backup / MARKER).write_text("")
    with pytest.raises(RuntimeError):
        with atomic_output_dir(tmp_path / "out"):
            raise RuntimeError("boom")
    assert _contents(tmp_path / "out") == {"a": "old"} and _leftovers(tmp_path) == []


def test_mount_point_is_replaced_file_by_file(tmp_path, monkeypatch):
    out = tmp_path / "mnt"
    real_ismount = os.path.ismount
    monkeypatch.setattr(os.path, "ismount", lambda p: os.fspath(p) == str(out) or real_ismount(p))
    out.mkdir()
    with atomic_output_dir(out) as tmp:
        assert os.path.dirname(tmp) == str(out)                       # inside: same filesystem
        _write(tmp, a="old", gone="old")
        os.mkdir(os.path.join(tmp, "sub"))
    with atomic_output_dir(out) as tmp:
        _write(tmp, a="new")
        os.mkdir(os.path.join(tmp, "sub"))
        _write(os.path.join(tmp, "sub"), f="new")
    assert sorted(os.listdir(out)) == sorted([MARKER, "a", "sub"])
    assert (out / "a").read_text() == "new" and (out / "sub" / "f").read_text() == "new"
    with pytest.raises(RuntimeError):
        with atomic_output_dir(out) as tmp:
            _write(tmp, a="newer")
            raise RuntimeError("boom")
    assert (out / "a").read_text() == "new" and sorted(os.listdir(out)) == sorted([MARKER, "a", "sub"])


def test_other_filesystem_uses_a_temporary_on_that_filesystem(tmp_path):
    shm = "/dev/shm"
    if not os.path.isdir(shm) or not os.access(shm, os.W_OK) or os.stat(shm).st_dev == os.stat(tmp_path).st_dev:
        pytest.skip("no second writable filesystem")
    out = os.path.join(shm, f"flexspine-test-{os.getpid()}")
    try:
        with atomic_output_dir(out) as tmp:
            assert os.stat(tmp).st_dev == os.stat(shm).st_dev
            _write(tmp, a="1")
        with atomic_output_dir(out) as tmp:
            _write(tmp, a="2")
        assert _contents(out) == {"a": "2"}
    finally:
        import shutil

        shutil.rmtree(out, ignore_errors=True)


def test_atomic_write_file(tmp_path, umask022):
    path = tmp_path / "data.npz"
    with atomic_write_file(path) as tmp:
        assert tmp.endswith(".npz") and os.path.dirname(tmp) == str(tmp_path)
        np.savez(tmp, x=np.arange(3))                                 # numpy adds no second suffix
    assert np.load(path)["x"].tolist() == [0, 1, 2]
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    with pytest.raises(RuntimeError):
        with atomic_write_file(path) as tmp:
            np.savez(tmp, x=np.arange(5))
            raise RuntimeError("boom")
    assert np.load(path)["x"].tolist() == [0, 1, 2]
    assert sorted(os.listdir(tmp_path)) == ["data.npz"]
    with pytest.raises(OutputError, match="does not exist"):
        with atomic_write_file(tmp_path / "missing" / "f.txt"):
            pass
    with pytest.raises(OutputError, match="is a folder"):
        with atomic_write_file(tmp_path):
            pass


def _special_targets(tmp_path):
    fifo = tmp_path / "pipe.urdf"
    os.mkfifo(fifo)
    link = tmp_path / "link.urdf"
    os.symlink("/dev/null", link)
    return {"fifo": (fifo, "named pipe"), "device": ("/dev/null", "character device"),
            "symlink to a device": (link, "character device")}


def test_devices_and_fifos_are_never_replaced(tmp_path):
    for label, (target, kind) in _special_targets(tmp_path).items():
        before = os.stat(target)
        with pytest.raises(OutputPathError, match=kind) as info:
            with atomic_write_file(target):
                pytest.fail(f"{label}: the block must not run")
        assert repr(os.fspath(target)) in str(info.value)              # the message names the path
        after = os.stat(target)
        assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)
        with pytest.raises(OutputPathError, match=kind):
            with atomic_output_dir(target):
                pytest.fail(f"{label}: the block must not run")
        assert os.stat(target).st_ino == before.st_ino
    assert os.path.islink(tmp_path / "link.urdf") and stat.S_ISFIFO(os.stat(tmp_path / "pipe.urdf").st_mode)
    assert _leftovers(tmp_path) == []


def test_check_output_file_and_dir_name_the_option(tmp_path):
    for target, kind in _special_targets(tmp_path).values():
        with pytest.raises(OutputPathError, match=f"^-o: .*{kind}"):
            check_output_file(target, "-o")
        with pytest.raises(OutputPathError, match=f"^--out: .*{kind}"):
            check_output_dir(target, "--out")
    cases = {
        tmp_path: "is a folder",
        tmp_path / "missing" / "f.txt": "does not exist",
        "/proc/x.urdf": "under /proc",
        "/sys/x.urdf": "under /sys",
        "": "non-empty",
        "a\0b": "NUL",
    }
    for target, message in cases.items():
        with pytest.raises(OutputPathError, match=message) as info:
            check_output_file(target, "--output")
        assert str(info.value).startswith("--output: ") and info.value.option == "--output"
        assert isinstance(info.value, ValueError) and isinstance(info.value, OutputError)
    with pytest.raises(OutputPathError, match="^--out: .*under /proc"):
        check_output_dir("/proc/sweep", "--out")
    with pytest.raises(OutputPathError, match="^'.*pipe.urdf' is a named pipe .*not a regular file or folder"):
        check_output_dir(tmp_path / "pipe.urdf")                      # no option: the bare message
    # a new file and an existing regular file are fine, and nothing stays behind
    assert check_output_file(tmp_path / "new.urdf", "-o") == str(tmp_path / "new.urdf")
    (tmp_path / "old.urdf").write_text("old")
    assert check_output_file(tmp_path / "old.urdf") == str(tmp_path / "old.urdf")
    assert (tmp_path / "old.urdf").read_text() == "old" and not (tmp_path / "new.urdf").exists()
    assert _leftovers(tmp_path) == []


def test_read_only_folder_is_refused_up_front(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as root: permissions are not enforced")
        with pytest.raises(OutputPathError, match="^-o: .*no write permission"):
            check_output_file(ro / "f.urdf", "-o")
        with pytest.raises(OutputPathError, match="^--out: .*no write permission"):
            check_output_dir(ro / "out", "--out")
    finally:
        os.chmod(ro, 0o755)
