"""flexspine reproduce: the whole run at --quick size, input validation before any work, and no
half-written output after a failure."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from flexspine import plots
from flexspine._atomic import MARKER, OLD_TAG, TMP_TAG
from flexspine.cli import QUICK, ProgressBar, UsageError, build_parser, main, validate

#: What a run writes by default (``--csv`` adds results.csv).
EXPECTED = {"summary.md", "results.npz", "run.json", *plots.FIGURE_FILES.values()}


def _leftovers(folder):
    return [n for n in os.listdir(folder) if TMP_TAG in n or OLD_TAG in n]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("reproduce")
    out = base / "nested" / "out"
    code = main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--csv"])
    return code, out, base


def test_quick_reproduce_writes_everything(quick_run):
    code, out, base = quick_run
    assert code == 0
    assert set(os.listdir(out)) == EXPECTED | {"results.csv", MARKER}
    assert _leftovers(base / "nested") == [] and _leftovers(base) == []
    run = json.load(open(out / "run.json"))
    import flexspine

    assert run["flexspine_version"] == flexspine.__version__
    head = subprocess.run(["git", "-C", os.path.dirname(flexspine.__file__), "rev-parse", "HEAD"],
                          capture_output=True, text=True).stdout.strip()
    if head:                                       # the tests run from a checkout (worktrees included)
        assert run["commit"] == head and run["commit_source"] == "checkout"
        assert isinstance(run["commit_dirty"], bool)
    assert run["settings"]["speeds"] == list(QUICK["speeds"])
    assert run["settings"]["spine_angles_deg"] == list(QUICK["spine_angles"])
    assert run["settings"]["dt"] == QUICK["dt"] and run["settings"]["quick"] is True
    assert run["settings"]["csv"] is True
    assert run["timings"]["simulations"] > 0 and run["timings"]["figures"] > 0
    df = pd.read_csv(out / "results.csv")
    assert set(df["speed"]) == set(QUICK["speeds"])
    assert set(df.loc[df["trunk"] == "flexible", "phi_s0"].round(6)) == set(QUICK["spine_angles"])
    text = open(out / "summary.md").read()
    assert "## 5. The paper's claims" in text and "## 6. docs/model.md section 7" in text
    for name in plots.FIGURE_FILES.values():
        assert f"`{name}`" in text                  # the report lists every figure
        assert os.path.getsize(out / name) > 5000


def test_quick_reproduce_marks_every_infeasible_run(quick_run):
    """Every output names each run's verdict: the CSV and NPZ columns, the summary's marks and
    reasons; no infeasible run enters a claim."""
    code, out, _ = quick_run
    assert code == 0
    df = pd.read_csv(out / "results.csv", dtype={"case_label": str})
    assert {"feasible", "infeasible_reason"} <= set(df.columns) and pd.api.types.is_bool_dtype(df["feasible"])
    with np.load(out / "results.npz") as z:
        rows = json.loads(str(z["summary_json"]))["rows"]
        block = {(str(c), round(float(p), 6), str(m)): (bool(f), str(r)) for c, p, m, f, r in
                 zip(z["block_case_label"], z["block_phi_s0"], z["block_method"], z["block_feasible"],
                     z["block_infeasible_reason"])}
    text = open(out / "summary.md", encoding="utf-8").read()
    bad = [r for r in rows if not r["feasible"]]
    assert bad and any(r["feasible"] for r in rows)
    for r in rows:
        key = (r["case_label"], round(r["phi_s0"], 6), r["method"])
        assert block[key] == (r["feasible"], r["infeasible_reason"])
        sel = df[(df.case_label == r["case_label"]) & (df.phi_s0.round(6) == key[1]) & (df.method == r["method"])]
        assert sel["feasible"].eq(r["feasible"]).all()
        if not r["feasible"]:
            assert r["infeasible_reason"] in text                 # the reason beside its numbers
    assert "†" in text.split("## 2. The full model")[1].split("## 3.")[0]
    # every claim of the full model rests on no run: all of them are infeasible at this size
    claims = text.split("## 5. The paper's claims")[1].split("## 6.")[0]
    n_full = sum(1 for r in rows if r["method"] == "full")
    assert f"- full model: **not testable**\n  - {n_full} of {n_full} runs of this method are infeasible" in claims


def test_rerun_replaces_a_previous_output_whole(quick_run, tmp_path):
    _, first, _ = quick_run
    out = tmp_path / "out"
    shutil.copytree(first, out)
    (out / "stale.txt").write_text("from an older version")
    mode = 0o750
    os.chmod(out, mode)
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--speeds", "7",
                 "--spine-angles", "-25"]) == 0
    assert set(os.listdir(out)) == EXPECTED | {MARKER}             # no old file beside the new ones, no CSV unasked
    assert json.load(open(out / "run.json"))["settings"]["speeds"] == [7.0]
    assert os.stat(out).st_mode & 0o777 == mode
    assert _leftovers(tmp_path) == []


def test_a_folder_with_foreign_files_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 2
    assert "did not write" in capsys.readouterr().err
    assert os.listdir(out) == ["mine.txt"] and (out / "mine.txt").read_text() == "keep me"


def test_new_output_folder_gets_the_umask(quick_run):
    _, out, base = quick_run
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(out).st_mode & 0o777 == 0o777 & ~umask          # not tempfile.mkdtemp's 0700
    assert os.stat(out / "summary.md").st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("argv, message", [
    (["--speeds", "9"], "--speeds: 9 m/s is not a Table 5 case"),
    (["--speeds", "2.5", "2.5"], "given twice"),
    (["--spine-angles", "95"], "--spine-angles: 95 deg is out of range"),
    (["--spine-angles", "-90"], "out of range"),
    (["--spine-angles", "0"], "0 deg is the rigid trunk"),
    (["--spine-angles", "nan"], "out of range"),
    (["--dt", "0.01"], "--dt 0.01 s is too large to resolve the take-off"),
    (["--dt", "0"], "--dt must be a finite step > 0"),
    (["--dt", "1e-7"], "below"),
    (["--dpi", "5"], "--dpi"),
    (["--workers", "0"], "--workers"),
])
def test_bad_input_exits_2_before_any_work(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "error" in err
    assert not out.exists() and _leftovers(tmp_path) == []


def test_unwritable_output_path_exits_2(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["reproduce", "--quick", "--out", str(blocker / "out")]) == 2
    assert "cannot be created" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--out", str(blocker)]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--out", "/proc/flexspine-out"]) == 2     # /proc refuses new folders
    assert "cannot be written" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--out", ""]) == 2


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--spine", "stiff"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--speeds", "fast"])
    assert e.value.code == 2
    assert main([]) == 2                         # no command: help on stderr


def _previous_output(folder):
    folder.mkdir()
    (folder / "summary.md").write_text("previous run")
    (folder / MARKER).write_text("")


def test_failure_half_way_leaves_nothing(tmp_path, monkeypatch, capsys):
    def broken(result, out_dir, **kwargs):
        with open(os.path.join(out_dir, plots.FIGURE_FILES["fig11_paper"]), "wb") as fh:
            fh.write(b"half")
        raise RuntimeError("figure failed")

    monkeypatch.setattr(plots, "save_figures", broken)
    out = tmp_path / "new"
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 1
    assert "figure failed" in capsys.readouterr().err
    assert not out.exists() and _leftovers(tmp_path) == []
    # an existing output keeps its old content untouched
    old = tmp_path / "old"
    _previous_output(old)
    assert main(["reproduce", "--quick", "--out", str(old), "--no-progress"]) == 1
    assert "is as before" in capsys.readouterr().err
    assert sorted(os.listdir(old)) == sorted([MARKER, "summary.md"])
    assert (old / "summary.md").read_text() == "previous run"
    assert _leftovers(tmp_path) == []


def test_sigterm_half_way_cleans_up(tmp_path, monkeypatch, capsys):
    def terminated(result, out_dir, **kwargs):
        with open(os.path.join(out_dir, plots.FIGURE_FILES["fig11_paper"]), "wb") as fh:
            fh.write(b"half")
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(10_000):
            pass
        pytest.fail("SIGTERM did not stop the run")

    monkeypatch.setattr(plots, "save_figures", terminated)
    old = tmp_path / "old"
    _previous_output(old)
    assert main(["reproduce", "--quick", "--out", str(old), "--no-progress", "--speeds", "7",
                 "--spine-angles", "-25"]) == 128 + signal.SIGTERM
    assert "terminated by signal" in capsys.readouterr().err
    assert sorted(os.listdir(old)) == sorted([MARKER, "summary.md"]) and _leftovers(tmp_path) == []


def test_validate_resolves_quick_and_explicit_options(tmp_path):
    args = build_parser().parse_args(["reproduce", "--quick", "--out", str(tmp_path / "o"), "--dt", "5e-4"])
    s = validate(args)
    assert [c.v_STx for c in s.cases] == list(QUICK["speeds"]) and s.dt == 5e-4     # explicit --dt wins
    args = build_parser().parse_args(["reproduce", "--out", str(tmp_path / "o"), "--speeds", "7", "2.5"])
    s = validate(args)
    assert [c.index for c in s.cases] == [1, 4] and s.spine_angles_deg == (-5.0, -15.0, -25.0, -35.0, -45.0, -55.0)
    assert s.dt == 5e-4 and s.spine == "prescribed" and s.torques == "fourier"
    with pytest.raises(UsageError, match="--speeds"):
        validate(build_parser().parse_args(["reproduce", "--speeds", "-1", "--out", str(tmp_path)]))


def test_progress_bar():
    buf = io.StringIO()
    bar = ProgressBar(stream=buf)
    cb = bar.stage(0.5, 1.0)
    bar.update(0.0, "start")
    for k in range(1, 21):
        cb(k, 20, f"step {k}")
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("[") and "0% start" in lines[0]
    assert "100% step 20" in lines[-1] and "#" * 30 in lines[-1]
    assert len(lines) <= 12                      # not a tty: one line per tenth
    quiet = io.StringIO()
    ProgressBar(stream=quiet, enabled=False).update(0.5, "x")
    assert quiet.getvalue() == ""


def test_python_dash_m(tmp_path):
    # the installed package (the source tree's python/ has no compiled extension in a fresh clone)
    env = dict(os.environ)
    p = subprocess.run([sys.executable, "-m", "flexspine", "reproduce", "--help"], capture_output=True, text=True,
                       env=env, timeout=60)
    assert p.returncode == 0 and "--spine-angles" in p.stdout and "--quick" in p.stdout
    p = subprocess.run([sys.executable, "-m", "flexspine", "reproduce", "--speeds", "4", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == 2 and "not a Table 5 case" in p.stderr
    p = subprocess.run([sys.executable, "-m", "flexspine", "--version"], capture_output=True, text=True, env=env,
                       timeout=60)
    assert p.returncode == 0 and p.stdout.startswith("flexspine ")


def test_provenance_of_an_installed_package(tmp_path, monkeypatch):
    """pip install from a git URL records the commit; from a local checkout, its HEAD is used."""
    from flexspine import _provenance

    monkeypatch.setattr(_provenance, "git_commit", lambda folder: (None, None)
                        if "site-packages" in folder or folder == os.path.dirname(_provenance.__file__)
                        else ("a" * 40, False))
    monkeypatch.setattr(_provenance, "_direct_url", lambda: {"url": "https://x/flexspine.git",
                                                             "vcs_info": {"vcs": "git", "commit_id": "b" * 40}})
    p = _provenance.provenance()
    assert p["commit"] == "b" * 40 and p["commit_source"] == "pip vcs_info"
    monkeypatch.setattr(_provenance, "_direct_url", lambda: {"url": f"file://{tmp_path}", "dir_info": {}})
    p = _provenance.provenance()
    assert p["commit"] == "a" * 40 and p["commit_source"] == f"install folder {tmp_path}"
    monkeypatch.setattr(_provenance, "_direct_url", lambda: None)
    p = _provenance.provenance()
    assert p["commit"] is None and "no commit" in p["commit_source"] and p["flexspine_version"]


def test_git_commit_of_a_folder(tmp_path):
    from flexspine._provenance import git_commit

    assert git_commit(str(tmp_path)) == (None, None)            # not a checkout
    assert git_commit(str(tmp_path / "missing")) == (None, None)
    if subprocess.run(["git", "--version"], capture_output=True).returncode != 0:
        pytest.skip("no git")
    repo = tmp_path / "repo"
    repo.mkdir()
    env = dict(os.environ, GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t",
               GIT_COMMITTER_EMAIL="t@t")
    for cmd in (["init", "-q"], ["commit", "-q", "--allow-empty", "-m", "x"]):
        subprocess.run(["git", "-C", str(repo), *cmd], check=True, env=env, capture_output=True)
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    (repo / "sub").mkdir()
    assert git_commit(str(repo / "sub")) == (head, False)


def test_bench_reproduce_runs_on_the_installed_package():
    """benches/bench_reproduce.py must not put the source tree (no compiled extension) on the path."""
    import runpy

    path = os.path.join(os.path.dirname(__file__), "..", "benches", "bench_reproduce.py")
    before = list(sys.path)
    env_before = os.environ.get("PYTHONPATH")
    ns = runpy.run_path(path, run_name="bench_reproduce")
    assert sys.path == before and os.environ.get("PYTHONPATH") == env_before
    assert "PYTHONPATH" not in open(path).read()
    assert ns["_options"](2, True) == ["--no-progress", "--workers", "2", "--quick"]


# --------------------------------------------------------------------------- every command's options
def test_output_paths_are_checked_before_any_work(tmp_path, capsys):
    for argv in (["export", "--format", "urdf", "-o", "/proc/x.urdf"],
                 ["animate", "--case", "1", "-o", "/proc/a.gif"],
                 ["export", "--format", "urdf", "-o", str(tmp_path)],
                 ["export", "--format", "urdf", "--out", "/dev/null"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "-o/--out" in err and "Traceback" not in err, (argv, err)
    blocker = tmp_path / "a_file"
    blocker.write_text("keep")
    for out, message in ((str(blocker), "exists and is not a folder"), ("/dev/null", "exists and is not a folder"),
                         ("", "non-empty path"), (str(blocker / "sub"), "is not a folder"),
                         ("/proc/flexspine-sweep", "cannot be written")):
        assert main(["sweep", "--speeds", "7", "--spine-angles", "-25", "--out", out, "--no-progress"]) == 2, out
        err = capsys.readouterr().err
        assert err.startswith("flexspine sweep: error: --out: ") and message in err, (out, err)
    assert blocker.read_text() == "keep" and os.listdir(tmp_path) == ["a_file"]


def test_a_sweep_whose_every_case_failed_exits_1(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", "--speeds", "7", "--spine-angles", "-25", "--c", "-10", "--methods", "paper",
                 "--backend", "processes", "--workers", "1", "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "every one of the 1 rows failed" in err and "out of reach" in err
    df = pd.read_parquet(out)
    assert list(df["status"]) == ["failed"] and list(df["c"]) == [-10.0]      # the requested c, not NaN


def test_negative_and_repeated_list_values_parse(tmp_path, capsys):
    out = str(tmp_path / "o")
    s = validate(build_parser().parse_args(["reproduce", "--out", out, "--spine-angles=-15,-25"]))
    assert s.spine_angles_deg == (-15.0, -25.0)
    assert main(["reproduce", "--spine-angles", "-15", "-15", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--spine-angles: -15 deg is given twice" in err and "unrecognized" not in err
    assert main(["reproduce", "--spine-angles", "-15", "-25", "-55:-35:10", "--dt", "1", "--out", out]) == 2
    assert "--dt 1 s is too large" in capsys.readouterr().err          # the angles parsed, --dt was judged


def test_one_out_spelling_and_lists_or_ranges_in_both_commands(tmp_path):
    from flexspine.cli import _join_negative_values, _sweep_grid

    parser = build_parser()
    for argv in (["export", "--format", "urdf"], ["animate"], ["reproduce"], ["sweep"], ["sweep-plot", "f"]):
        for flag in ("-o", "--out", "--output"):                  # --output: the hidden older spelling
            assert parser.parse_args(argv + [flag, "x.y"]).out == "x.y", (argv, flag)
    for name in ("export", "animate"):
        assert "--output" not in parser.subcommands[name].format_help()
    # reproduce: a list, a comma list or a range
    for speeds in (["2.5", "7"], ["2.5,7"], ["2.5:7:4.5"]):
        s = validate(parser.parse_args(["reproduce", "--out", str(tmp_path / "o"), "--speeds", *speeds]))
        assert [c.v_STx for c in s.cases] == [2.5, 7.0], speeds
    # sweep: the same forms
    for speeds in (["2.5", "7"], ["2.5,7"], ["2.5:7:4.5"]):
        args = parser.parse_args(_join_negative_values(["sweep", "--speeds", *speeds, "--spine-angles", "-25", "-5"]))
        grid = _sweep_grid(args)
        assert sorted({r["speed"] for r in grid.rows()}) == [2.5, 7.0]
        assert sorted({r["phi_s0"] for r in grid.rows()}) == [-25.0, -5.0]
    # a range among the words of --c and --x-la gives all its values, not its first
    args = parser.parse_args(["sweep", "--speeds", "3.5", "--spine-angles=-25", "--c", "table,0.13:0.15:0.01",
                              "--x-la", "1:1.5:0.25"])
    grid = _sweep_grid(args)
    assert list(dict.fromkeys(r["c"] for r in grid.rows())) == ["table", 0.13, 0.14, 0.15]
    assert len(grid) == 4 * 3
    assert sorted({r["x_LA"] for r in grid.rows()}) == [1.0, 1.25, 1.5]


def test_sweep_size_is_bounded_before_any_work(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["sweep", "--speeds", "2.5:7:1e-9", "--out", str(out), "--no-progress"]) == 2
    assert "4,500,000,001 values, more than the limit of 100,000" in capsys.readouterr().err
    assert main(["sweep", "--speeds", "2.5,3.5", "--spine-angles", "-25", "-35", "--max-cases", "3", "--out", str(out),
                 "--no-progress"]) == 2
    assert "the grid has 4 cases, more than the limit of 3" in capsys.readouterr().err
    assert main(["sweep", "--speeds", "2.5:7:0.0001", "--out", str(out), "--no-progress"]) == 2
    assert "315,007 cases, more than the limit of 100,000" in capsys.readouterr().err
    assert not out.exists()


# ----------------------------------------------------------------------------- stride commands
def test_parse_k_s():
    from flexspine.cli import parse_k_s

    assert parse_k_s("law") == ("factor", [1.0])
    kind, vals = parse_k_s("0.25x:4x:9")
    assert kind == "factor" and len(vals) == 9 and vals[0] == 0.25 and vals[4] == 1.0 and vals[-1] == 4.0
    assert parse_k_s("2x") == ("factor", [2.0])
    assert parse_k_s("200, 400") == ("absolute", [200.0, 400.0])
    for bad in ("x", "0x", "1x:2x:0", "-5", "1:2:3", "nanx", ""):
        with pytest.raises(UsageError, match="--k-s"):
            parse_k_s(bad)


@pytest.mark.parametrize("argv, message", [
    (["stride", "--speed", "30"], "--speed must be in"),
    (["stride", "--k-s", "abc"], "--k-s"),
    (["stride", "--strides", "99"], "--strides must be in"),
    (["stride", "--dt", "1"], "--dt must be in"),
    (["stride", "--k-s", "1x,2x"], "one stiffness"),
    (["stride-map", "--spine", "rigid,floppy"], "--spine must be a comma list"),
    (["stride-map", "--speeds", "30"], "--speeds must be in"),
    (["stride-map", "--workers", "0"], "--workers must be in"),
])
def test_stride_commands_refuse_bad_input(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(argv + ["--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_stride_without_a_periodic_solve_writes_nothing(tmp_path, capsys):
    out = tmp_path / "stride"
    assert main(["stride", "--speed", "9.5", "--spine", "rigid", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "no periodic stride" in err and "nothing was written" in err
    assert not out.exists()


def test_stride_map_writes_the_table_and_maps(tmp_path, capsys):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "map"
    assert main(["stride-map", "--speeds", "9,9.5", "--k-s", "1x,2x", "--spine", "actuated", "--out", str(out),
                 "--dpi", "30"]) == 0
    assert "0 of 4 points periodic" in capsys.readouterr().out
    table = pq.read_table(str(out / "family.parquet")).to_pylist()
    assert len(table) == 4 and {r["status"] for r in table} == {"infeasible"}
    assert sorted({r["k_s_factor"] for r in table}) == [1.0, 2.0]
    assert (out / "maps_actuated.png").stat().st_size > 0 and (out / MARKER).exists()


def test_reproduce_stride_section_reports_the_periodic_strides(tmp_path):
    """--stride solves the periodic bounds at the cases' speeds: a summary section and strides.parquet."""
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--speeds", "3.5", "--stride", "--no-progress", "--out", str(out)]) == 0
    text = (out / "summary.md").read_text()
    section = text.split("## A stride that repeats", 1)[1].split("\n## ", 1)[0]
    # the plain orbit's pinned front touch-down impulse leaves BQR3's friction cone (mu 0.866 > 0.8): the
    # section reports the stride solved with that cone held, which runs, and the plain orbit's flag beside it
    assert "- 3.5 m/s: rigid trunk: runnable, phi_s0 = 0 deg (locked)" in section
    assert "touch-down |P_x| / P_y 0.792 / " in section and "front cone held" in section
    assert "actuated spine: runnable" in section
    assert "touch-down impulse needs mu = 0.866 > the toes' mu = 0.8" in section
    rows = pq.read_table(str(out / "strides.parquet")).to_pylist()
    assert {r["spine"] for r in rows} == {"rigid", "passive", "actuated"}
    assert all((r["status"] == "ok") == (r["reason"] == "") for r in rows)
    quick = tmp_path / "quick"
    assert main(["reproduce", "--quick", "--speeds", "3.5", "--no-progress", "--out", str(quick)]) == 0
    assert "A stride that repeats" not in (quick / "summary.md").read_text()
    assert not (quick / "strides.parquet").exists()


def test_sweep_refuses_a_robot_file_with_rotor_inertias(tmp_path, capsys):
    """The sweep runs a robot's parameters without rotors: a file with rotor inertias is refused, not dropped."""
    from importlib.resources import files

    text = files("flexspine").joinpath("robots/bqr3.toml").read_text()
    head, tail = text.split("[limits.a_hFL]", 1)
    path = tmp_path / "rotors.toml"
    path.write_text(head + "[limits.a_hFL]\nrotor_inertia = \"0.06 kg m^2\"" + tail)
    out = str(tmp_path / "sw")
    assert main(["sweep", "--speeds", "7", "--spine-angles", "-25", "--robot", str(path), "--out", out,
                 "--no-progress"]) == 2
    assert "rotor inertias" in capsys.readouterr().err


def test_compare_spines_command_is_wired(tmp_path, capsys):
    """flexspine compare-spines: its parser is the CLI's, bad input exits 2 naming the option, nothing written."""
    from flexspine.cli import build_parser

    args = build_parser().parse_args(["compare-spines", "--speeds", "2.5,7", "-o", str(tmp_path / "cs")])
    assert args.speeds == [2.5, 7.0] and args.out == str(tmp_path / "cs")
    out = tmp_path / "bad"
    assert main(["compare-spines", "--speeds", "2.5", "--robots", "0", "--out", str(out)]) == 2
    assert "robots" in capsys.readouterr().err
    assert not out.exists()


def test_reproduce_equal_limits_column_from_a_compare_spines_folder(tmp_path, capsys):
    """--equal-limits DIR: the claims table's 'equal limits' column and the summary's opening answer come from the
    study's optima; a folder without results.parquet is refused; without it the column says 'not run'."""
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    study = tmp_path / "cs"
    study.mkdir()
    pd.DataFrame({"problem": "takeoff", "robot_id": 0, "speed": 7.0, "design": ["rigid", "actuated"], "ok": True,
                  "value": [2.0, 2.4], "flight_distance": [2.0, 2.4], "y_G_ST": 0.5, "apex_G": [0.7, 0.8],
                  "v_GLOx": 7.0, "peak_force": [1000.0, 900.0]}).to_parquet(study / "results.parquet")
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--speeds", "7", "--equal-limits", str(study), "--no-progress",
                 "--out", str(out)]) == 0
    text = (out / "summary.md").read_text()
    assert text.split("\n## ")[1].startswith("Under equal limits") and "Does a flexible spine help" in text
    table = text.split("## 5. The paper's claims", 1)[1]
    header = next(line for line in table.splitlines() if line.startswith("| claim"))
    assert header.rstrip(" |").endswith("equal limits")
    row = next(line for line in table.splitlines() if line.startswith("| 4.1f"))
    assert row.rstrip(" |").endswith("borne out")
    assert "- equal limits: **borne out**" in table and "7 m/s actuated: 2.4 vs rigid 2" in table
    assert main(["reproduce", "--quick", "--equal-limits", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert "--equal-limits must be a flexspine compare-spines output folder" in capsys.readouterr().err
    plain = tmp_path / "plain"
    assert main(["reproduce", "--quick", "--speeds", "7", "--no-progress", "--out", str(plain)]) == 0
    row = next(line for line in (plain / "summary.md").read_text().splitlines() if line.startswith("| 4.1f"))
    assert row.rstrip(" |").endswith("not run")
