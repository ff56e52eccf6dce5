"""flexspine.sweep: grids, the chunk engine, backends, the Parquet store, resume, failures, maps, CLI.

Reference for the rows: direct ``flexspine.paper.flexible_flight`` calls (the per-case path
of ``flexspine reproduce``).  With ``flight="rk4"`` a sweep runs the same computation, its
take-offs four at a time in lanes instead of one at a time, and must agree to round-off
(1e-10 relative); with the default closed-form flight (rigid-body motion instead of RK4)
to 1e-9 relative (measured: 7e-12, RK4's own error).  The closed-form flight itself is
checked against conservation laws (energy, angular momentum about the CoM).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")
pytest.importorskip("distributed")

import flexspine  # noqa: E402
from flexspine.paper import flexible_flight, table5  # noqa: E402
from flexspine.sweep import Grid, GridError, StoreError  # noqa: E402
from flexspine.sweep.engine import SweepSettings, run_chunk  # noqa: E402
from flexspine.sweep import runner  # noqa: E402
from flexspine.sweep.store import METRICS  # noqa: E402

SMALL = {"speed": [2.5, 7.0], "phi_s0": [0, -25]}


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    from flexspine.sweep.runner import WORKER_ENV

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           env=dict(WORKER_ENV), silence_logs=40)
    cl = Client(cluster)
    yield cl
    cl.close()
    cluster.close()


def _direct(speed: float, phi_deg: float, method: str, **kw):
    case = {c.v_STx: c for c in table5()}[speed]
    r = flexible_flight(case, None if phi_deg == 0 else math.radians(phi_deg), **kw)
    return (r.paper if method == "paper" else r.full).summary


def _compare(df, rtol: float) -> float:
    worst = 0.0
    for _, row in df.iterrows():
        ref = _direct(row["speed"], row["phi_s0"], row["method"])
        for k, (typ, _) in METRICS.items():
            if k not in ref:
                continue
            if typ == "f":
                a, b = float(row[k]), float(ref[k])
                if math.isnan(b):
                    assert math.isnan(a), k
                    continue
                d = abs(a - b) / max(1.0, abs(b))
                assert d <= rtol, (k, a, b)
                worst = max(worst, d)
            else:
                assert str(row[k]) == str(ref[k]), (k, row[k], ref[k])
    return worst


def test_dask_equals_process_pool_equals_direct_calls(tmp_path, client):
    grid = Grid(SMALL)
    a = flexspine.sweep(grid, out=str(tmp_path / "dask"), client=client, chunk_size=1, progress=False)
    b = flexspine.sweep(grid, out=str(tmp_path / "proc"), backend="processes", workers=2, chunk_size=1,
                        progress=False)
    da, db = a.to_pandas(), b.to_pandas()
    assert len(da) == 2 * len(grid) and list(da["method"][:2]) == ["paper", "full"]
    pd.testing.assert_frame_equal(da, db)                   # bit-identical rows
    assert (da["status"] == "ok").all()
    assert _compare(da, rtol=1e-9) < 1e-9                   # closed-form flight vs RK4 flight


def test_rk4_flight_rows_equal_direct_calls_to_round_off():
    grid = Grid(speed=[5.2], phi_s0=[0, -35], spine=["prescribed", "passive"], torques=["fourier", "newton"])
    out = pd.DataFrame(run_chunk(0, grid.rows(), SweepSettings(flight="rk4")))
    worst = 0.0
    for _, row in out.iterrows():
        phi = row["phi_s0"]
        ref = _direct(row["speed"], phi, row["method"], spine=row["spine"] if phi else "prescribed",
                      torques=row["torques"])
        for k, (typ, _) in METRICS.items():
            if k in ref and typ == "f":
                a, b = float(row[k]), float(ref[k])
                if math.isnan(b):
                    assert math.isnan(a), k
                    continue
                d = abs(a - b) / max(1.0, abs(b))
                assert d <= 1e-10, (k, a, b)
                worst = max(worst, d)
    print("worst relative difference", worst)


def test_closed_form_flight_conserves_energy_and_momentum():
    from flexspine import Robot
    from flexspine.paper import rigid_flight
    from flexspine.paper.fullmodel import simulate_full_model, takeoff_plan

    robot = Robot.bqr3()
    case = table5()[2]
    plan = takeoff_plan(rigid_flight(case, robot), math.radians(-25), dt=5e-4)
    a = simulate_full_model(plan, y_LA=case.y_LA, flight="rk4")
    b = simulate_full_model(plan, y_LA=case.y_LA, flight="closed_form")
    assert a.flight_end == b.flight_end == "touchdown" and a.touchdown_toe == b.touchdown_toe
    assert abs(a.touchdown_time - b.touchdown_time) < 1e-10
    np.testing.assert_allclose(b.flight.q, a.flight.q, atol=1e-9)
    np.testing.assert_allclose(b.flight.qd, a.flight.qd, atol=1e-8)
    kin, pot = robot.replace(k_s=plan.k_s).energy(b.flight.q, b.flight.qd)
    e = kin + pot
    assert np.max(np.abs(e - e[0])) < 1e-9 * abs(e[0])
    mom = np.asarray(robot.momentum(b.flight.q, b.flight.qd))
    assert np.max(np.abs(mom[:, 2] - mom[0, 2])) < 1e-10                 # L about the CoM
    assert np.max(np.abs(mom[:, 0] - mom[0, 0])) < 1e-10                 # p_x
    # touchdown: the named toe is on the ground at the end
    toes = np.asarray(robot.toe_positions(b.flight.q[-1]))
    assert abs(toes[("FL", "FR", "BL", "BR").index(b.touchdown_toe), 1]) < 1e-12


def test_resume_skips_finished_chunks(tmp_path, client):
    out = str(tmp_path / "s")
    grid = Grid(speed=[3.5], phi_s0=[0, -15, -35])
    first = flexspine.sweep(grid, out=out, client=client, chunk_size=1, progress=False, max_chunks=1)
    assert not first.complete and len(first.files) == 1
    stamp = os.stat(first.files[0]).st_mtime_ns
    # a half-written part of an interrupted run is a temporary file, never a part
    stale = os.path.join(out, ".part-00001.parquet.flexspine-tmp-999999-0.parquet")
    open(stale, "w").close()
    again = flexspine.sweep(grid, out=out, client=client, chunk_size=1, progress=False)
    assert again.complete and again.timings["cases_run"] == 2
    assert not os.path.exists(stale)            # a dead run's temporary is cleaned up
    assert os.stat(first.files[0]).st_mtime_ns == stamp
    assert len(again.to_pandas()) == 6
    done = flexspine.sweep(grid, out=out, client=client, chunk_size=1, progress=False)
    assert done.timings["cases_run"] == 0
    # another grid or another version refuses to mix ...
    with pytest.raises(StoreError, match="another sweep"):
        flexspine.sweep(Grid(speed=[3.5], phi_s0=[0]), out=out, client=client, chunk_size=1, progress=False)
    man = os.path.join(out, "_sweep.json")
    with open(man) as fh:
        m = json.load(fh)
    m["flexspine_version"] = "0.0.1"
    with open(man, "w") as fh:
        json.dump(m, fh)
    with pytest.raises(StoreError, match="written by flexspine 0.0.1"):
        flexspine.sweep(grid, out=out, client=client, chunk_size=1, progress=False)
    # ... unless overwrite
    res = flexspine.sweep(Grid(speed=[3.5], phi_s0=[0]), out=out, client=client, chunk_size=1, progress=False,
                          overwrite=True)
    assert len(res.to_pandas()) == 2 and len(res.files) == 1


def test_parquet_metadata_units_and_dask_dataframe(tmp_path, client):
    import pyarrow.parquet as pq

    res = flexspine.sweep({"speed": [2.5], "phi_s0": [-5], "m_bF": [15.0, 17.0]}, out=str(tmp_path / "m"),
                          client=client, progress=False)
    meta = pq.read_schema(res.files[0])
    info = json.loads(meta.metadata[b"flexspine.sweep"])
    assert info["flexspine_version"] == flexspine.__version__ and "commit" in info
    assert info["grid"]["axes"]["m_bF"] == [15.0, 17.0] and info["settings"]["methods"] == ["paper", "full"]
    assert meta.field("flight_distance").metadata[b"unit"] == b"m"
    assert meta.field("k_s").metadata[b"unit"] == b"N m/rad"
    ddf = res.to_dask().compute()
    assert len(ddf) == 4 and set(ddf["m_bF"]) == {15.0, 17.0}
    assert pd.read_parquet(res.folder).shape == ddf.shape
    # the robot axis changes the answer
    full = res.to_pandas().query("method == 'full'")
    assert full["flight_distance"].nunique() == 2


@pytest.mark.parametrize("axes, match", [
    ({"speeed": [2.5]}, "unknown axis 'speeed'"),
    ({"speed": []}, "speed: the axis is empty"),
    ({"speed": [0.1]}, "outside the gait laws"),
    ({"speed": [30.0]}, "outside the gait laws"),
    ({"speed": [float("nan")]}, "not finite"),
    ({"phi_s0": [float("inf")]}, "not finite"),
    ({"k_s": [0.0]}, "must be > 0"),
    ({"k_s": ["-2x"]}, "factor of eq. 21 must be > 0"),
    ({"k_s": ["soft"]}, "not a number"),
    ({"m_bF": [-1.0]}, "m_bF: -1 must be > 0"),
    ({"phi_s0": [95]}, r"\(-90, 90\)"),
    ({"dt": [0.01]}, "dt = 0.01 s is too large"),
    ({"spine": ["floppy"]}, "not one of"),
])
def test_bad_grids_raise_before_any_work(tmp_path, axes, match):
    out = tmp_path / "never"
    with pytest.raises(GridError, match=match):
        flexspine.sweep(axes, out=str(out), backend="processes", progress=False)
    assert not out.exists()


def test_bad_ranges_and_tables():
    from flexspine.sweep.grid import parse_range

    assert parse_range("2.5:7.0:0.25", "--speeds")[-1] == 7.0 and len(parse_range("2.5:7.0:0.25", "x")) == 19
    with pytest.raises(GridError, match="empty"):
        parse_range("5:1:1", "--speeds")
    with pytest.raises(GridError, match="non-finite"):
        parse_range("1:inf:1", "--speeds")
    with pytest.raises(GridError, match="unknown column 'foo'"):
        Grid.from_table(pd.DataFrame({"speed": [2.5], "foo": [1]}))
    with pytest.raises(GridError, match="row 1: speed"):
        Grid.from_table(pd.DataFrame({"speed": [2.5, 99.0]}))
    with pytest.raises(GridError, match="unknown method"):
        flexspine.sweep(SMALL, methods=["paper", "magic"], out="unused", progress=False)


def test_failing_case_becomes_a_status_row():
    grid = Grid.from_table(pd.DataFrame({"speed": [3.5, 3.5], "phi_s0": [-15.0, -15.0], "c": [0.5, 0.132]}))
    out = pd.DataFrame(run_chunk(0, grid.rows(), SweepSettings()))
    assert list(out["status"]) == ["failed", "failed", "ok", "ok"]
    assert out["reason"][0].startswith("ValueError: c = 0.5 m: the rear toe (c, 0) is out of reach")
    assert math.isnan(out["flight_distance"][0]) and out["flight_distance"][3] > 0
    # a robot that does not leave the ground: the full model says so, the paper's method still answers
    nl = pd.DataFrame(run_chunk(0, Grid(speed=[2.5], phi_s0=[-55]).rows(), SweepSettings()))
    assert list(nl["status"]) == ["ok", "no_liftoff"] and "back toes" in nl["reason"][1]


#: The library's task function, kept before any test replaces it (a pool worker imports this
#: module afresh and finds the same function).
_REAL_TASK = runner._task
#: Environment variable naming the chunk and the marker file of :func:`_task_that_dies_once`.
_CRASH_ENV = "FLEXSPINE_TEST_CRASH"


def _task_that_dies_once(chunk, *args, **kwargs):
    """A pool worker's task that kills its worker on the chunk of _CRASH_ENV until the marker exists."""
    which, marker = os.environ[_CRASH_ENV].split(":", 1)
    if int(which) == chunk and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(70)
    return _REAL_TASK(chunk, *args, **kwargs)


def test_crashed_worker_chunk_is_retried(tmp_path, monkeypatch):
    marker = tmp_path / "crashed"
    monkeypatch.setenv(_CRASH_ENV, f"1:{marker}")
    monkeypatch.setattr(runner, "_task", _task_that_dies_once)     # pickled by name: the workers import it
    res = flexspine.sweep({"speed": [7.0], "phi_s0": [0, -45]}, out=str(tmp_path / "c"), backend="processes",
                          workers=2, chunk_size=1, progress=False)
    assert marker.exists()                      # the worker running chunk 1 died once
    df = res.to_pandas()
    assert res.complete and (df["status"] == "ok").all() and len(df) == 4


def test_consistent_takeoff_method_matches_the_planner():
    from flexspine.studies.consistent import plan_takeoff_for_case

    grid = Grid(speed=[3.5], phi_s0=[-35], c=["solve"])
    out = pd.DataFrame(run_chunk(0, grid.rows(), SweepSettings(methods=("consistent",))))
    assert list(out["status"]) == ["ok"], out["reason"][0]
    case = {c.v_STx: c for c in table5()}[3.5]
    import dataclasses

    from flexspine.paper.rigid import solve_toe_position

    case = dataclasses.replace(case, c=solve_toe_position(case))
    plan = plan_takeoff_for_case(case, math.radians(-35))
    assert out["c_planned"][0] == pytest.approx(plan.c, abs=1e-12)
    assert out["friction_ratio"][0] == pytest.approx(plan.diagnostics.mu_needed, rel=1e-12)
    assert out["impact_energy_loss"][0] == pytest.approx(plan.liftoff.energy_loss, rel=1e-12)
    v = flexspine.Robot.bqr3().trunk_com_velocity(plan.liftoff.q, plan.liftoff.qd)
    assert out["v_LOx"][0] == pytest.approx(v[0], rel=1e-12) and out["v_LOy"][0] == pytest.approx(v[1], rel=1e-12)


def test_sweep_plot_masks_failed_and_hatches_flagged(tmp_path, client):
    from flexspine.sweep.plot import flag_masks

    res = flexspine.sweep({"speed": [2.5, 3.5], "phi_s0": [0, -55]}, out=str(tmp_path / "p"), client=client,
                          progress=False)
    df = res.to_pandas()
    fig = flexspine.plot_sweep(res.folder, x="speed", y="phi_s0", z="flight_distance", method="full",
                               out=str(tmp_path / "map.png"))
    m = fig.sweep_map
    full = df[df["method"] == "full"].set_index(["phi_s0", "speed"])
    for i, y in enumerate(m["y"]):
        for j, x in enumerate(m["x"]):
            row = full.loc[(y, x)]
            assert m["masked"][i, j] == (row["status"] != "ok")
            flags = flag_masks(full.loc[[(y, x)]], 1.0)
            assert m["flagged"][i, j] == any(v[0] for v in flags.values())
    assert m["masked"].any()                    # 2.5 m/s at -55 deg does not lift off
    assert (tmp_path / "map.png").stat().st_size > 1000
    page = flexspine.plot_sweep(res.folder, z=None, method="paper", out=str(tmp_path / "overview.png"))
    assert len([a for a in page.axes if a.get_title()]) >= 9
    contour = flexspine.plot_sweep(df, z="v_LOy", method="paper", kind="contour")
    assert np.isfinite(contour.sweep_map["values"]).all()
    with pytest.raises(ValueError, match="not a column"):
        flexspine.plot_sweep(df, z="nonsense")


def test_cli_sweep_and_sweep_plot(tmp_path, capsys):
    from flexspine.cli import main

    out = tmp_path / "cli"
    assert main(["sweep", "--speeds", "5.2:7.0:1.8", "--spine-angles", "-25:0:25", "--k-s", "law,2x",
                 "--methods", "paper,full", "--out", str(out), "--backend", "processes", "--workers", "1",
                 "--no-progress"]) == 0
    df = pd.read_parquet(out)
    # 2 speeds x (one flexible angle x 2 k_s + the rigid trunk once) x 2 methods
    assert len(df) == 2 * (2 + 1) * 2 and set(df["k_s_spec"]) == {"law", "2x", "none"}
    assert set(df[df["trunk"] == "flexible"]["k_s_spec"]) == {"law", "2x"}
    flex = df[(df["trunk"] == "flexible") & (df["method"] == "full")]
    ratio = flex.groupby("speed")["k_s"].agg(lambda k: k.max() / k.min())
    assert np.allclose(ratio, 2.0)
    assert main(["sweep-plot", str(out), "--z", "flight_distance", "--method", "paper"]) == 0
    assert (tmp_path / "cli_map_flight_distance_paper.png").exists()      # beside the dataset, not in it
    assert pd.read_parquet(out).shape == df.shape                          # so the folder still opens
    assert main(["sweep-plot", str(out), "--z", "flight_distance", "-o", str(out / "map.png")]) == 2
    assert "inside the sweep folder" in capsys.readouterr().err and not (out / "map.png").exists()
    assert main(["sweep", "--speeds", "50", "--out", str(tmp_path / "bad"), "--no-progress"]) == 2
    assert "outside the gait laws" in capsys.readouterr().err
    assert main(["sweep", "--speeds", "5.2", "--spine-angles", "-25", "--out", str(out), "--backend",
                 "processes", "--no-progress"]) == 2
    assert "another sweep" in capsys.readouterr().err


def test_cumulative_integral_weight_cache_changes_nothing():
    from flexspine.numerics import integrals as energy

    t = np.sort(np.random.default_rng(3).uniform(0.0, 1.0, 57))
    y = np.sin(3 * t)
    energy._WEIGHTS.clear()
    first = energy.cumulative_integral(t, y)
    again = energy.cumulative_integral(t, y)                 # from the cache
    assert np.array_equal(first, again)
    assert abs(first[-1] - (1 - math.cos(3 * t[-1])) / 3 + (1 - math.cos(3 * t[0])) / 3) < 1e-6


@pytest.mark.parametrize("module", ["flexspine.sweep.grid", "flexspine.sweep.engine", "flexspine.sweep.plot",
                                    "flexspine.sweep.batch",
                                    "flexspine.paper.freeflight"])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    res = doctest.testmod(importlib.import_module(module))
    assert res.attempted > 0 and res.failed == 0


def test_batched_finish_equals_the_per_case_functions_to_the_bit(monkeypatch):
    # both paths finish the same simulate_many take-offs: the batch (sweep.batch) in one numpy
    # pass per take-off grid, the other case by case (simulate_full_model, full_method,
    # paper_synthesis); same operations in the same order, so the rows are equal bit for bit
    from flexspine.paper import fullmodel
    from flexspine.sweep import engine

    grid = Grid(speed=[2.5, 5.2], phi_s0=[0, -25, -55], k_s=["law", "2x"], spine=["prescribed", "passive"],
                torques=["fourier", "newton"])
    batched = pd.DataFrame(run_chunk(0, grid.rows(), SweepSettings()))
    monkeypatch.setattr(engine, "BATCH_ENABLED", False)
    per_case = pd.DataFrame(run_chunk(0, grid.rows(), SweepSettings()))
    assert set(batched["status"]) == {"ok", "no_liftoff"}        # both kinds of full-model rows are covered
    pd.testing.assert_frame_equal(batched, per_case, check_exact=True)
    # and the batch really ran: no per-case simulate_full_model with it on
    monkeypatch.setattr(engine, "BATCH_ENABLED", True)

    def forbidden(*a, **k):
        raise AssertionError("per-case path used")

    monkeypatch.setattr(fullmodel, "simulate_full_model", forbidden)
    again = pd.DataFrame(run_chunk(0, grid.rows()[:12], SweepSettings()))  # a run's bits do not depend on its chunk
    pd.testing.assert_frame_equal(again, batched.iloc[:24].reset_index(drop=True), check_exact=True)


def test_worker_environment_is_set_for_spawning_and_restored(monkeypatch):
    from flexspine.sweep.runner import UNSET_IN_WORKERS, WORKER_DASK_CONFIG, WORKER_ENV, _spawn_environ

    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")           # as a LocalCluster leaves it
    monkeypatch.delenv("RAYON_NUM_THREADS", raising=False)
    with _spawn_environ():
        assert all(os.environ[k] == v for k, v in WORKER_ENV.items())
        assert not any(k in os.environ for k in UNSET_IN_WORKERS)
    assert os.environ["MALLOC_TRIM_THRESHOLD_"] == "65536" and "RAYON_NUM_THREADS" not in os.environ
    assert WORKER_DASK_CONFIG["distributed.worker.profile.enabled"] is False
    assert WORKER_DASK_CONFIG["distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"] is None


# --------------------------------------------------------------------------- bounds, orphans, hooks
def test_grid_size_is_counted_before_any_value_or_case_is_made():
    from flexspine.sweep.grid import MAX_CASES, count_range, parse_range

    assert count_range("2.5:7:1e-9", "--speeds") == 4_500_000_001
    with pytest.raises(GridError, match="4,500,000,001 values, more than the limit of 100,000"):
        parse_range("2.5:7:1e-9", "--speeds")
    with pytest.raises(GridError, match="more than the limit"):
        parse_range("0:1e300:1e-300", "--speeds")                  # a step count that overflows a float
    # a lazy axis is counted by its length, an endless one read only up to the limit
    with pytest.raises(GridError, match="1,000,000,000,000 values"):
        Grid(m_bF=range(1, 10 ** 12 + 1))
    import itertools

    with pytest.raises(GridError, match="more than the limit"):
        Grid(speed=itertools.count(3.0, 0.0))
    # the product: 4,501 speeds x 55 angles is refused with its count, unless allowed
    speeds, angles = parse_range("2.5:7:0.001", "s"), parse_range("-55:-1:1", "a")
    with pytest.raises(GridError, match=r"247,555 cases, more than the limit of 100,000.*--max-cases"):
        Grid(speed=speeds, phi_s0=angles)
    assert MAX_CASES == 100_000
    big = Grid(speed=speeds, phi_s0=angles, max_cases=300_000)
    assert len(big) == 247_555 and big.rows(247_554)[0]["phi_s0"] == -1.0 and big.rows(247_554)[0]["speed"] == 7.0
    with pytest.raises(GridError, match="4 values, more than the limit of 3 cases"):
        flexspine.sweep({"speed": TABLE5, "phi_s0": [-25]}, out="unused", max_cases=3, progress=False)
    assert not os.path.exists("unused")


TABLE5 = [2.5, 3.5, 5.2, 7.0]


def test_rigid_trunk_is_one_case_whatever_the_stiffness_and_spine(tmp_path, client):
    grid = Grid(speed=[2.5, 7.0], phi_s0=[0, -25], k_s=["law", "2x"], spine=["prescribed", "passive"])
    rows = grid.rows()
    assert len(grid) == len(rows) == 2 * (1 + 2 * 2)
    rigid = [r for r in rows if r["phi_s0"] == 0.0]
    assert [r["speed"] for r in rigid] == [2.5, 7.0]
    assert [r["case_id"] for r in rows] == list(range(len(rows)))
    res = flexspine.sweep(grid, out=str(tmp_path / "r"), client=client, progress=False)
    df = res.to_pandas()
    r = df[df["trunk"] == "rigid"]
    assert len(r) == 2 * 2 and set(r["k_s_spec"]) == {"none"} and set(r["spine"]) == {"locked"}
    assert r["k_s"].isna().all() and r["k_s_factor"].isna().all()
    assert len(df.drop_duplicates(["speed", "phi_s0", "k_s_spec", "spine", "method"])) == len(df)
    assert res.manifest["rigid_trunk"]["independent_of"] == ["k_s", "spine"]
    import pyarrow.parquet as pq

    info = json.loads(pq.read_schema(res.files[0]).metadata[b"flexspine.sweep"])
    assert info["rigid_trunk"]["independent_of"] == ["k_s", "spine"]
    # a map held at one stiffness or spine mode keeps the rigid trunk's row
    from flexspine.sweep.plot import _select

    for where in ({"k_s_spec": "2x"}, {"spine": "passive"}, {"k_s_spec": "2x", "spine": "passive"}):
        sub, _ = _select(df, "speed", "phi_s0", "full", where)
        assert sorted(sub["phi_s0"]) == [-25.0, -25.0, 0.0, 0.0], where


def test_no_test_hook_in_the_library():
    root = os.path.dirname(flexspine.__file__)
    for folder, _, names in os.walk(root):
        for name in names:
            if name.endswith(".py"):
                with open(os.path.join(folder, name)) as fh:
                    text = fh.read()
                assert "FLEXSPINE_SWEEP_FAULT" not in text and "os._exit(70)" not in text, name
    assert not hasattr(runner, "FAULT_ENV")


def _descendants(pid):
    """Pids of every living descendant of ``pid`` (psutil, else /proc)."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        try:
            return {p.pid for p in psutil.Process(pid).children(recursive=True)}
        except psutil.NoSuchProcess:
            return set()
    parent = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    parent[int(d)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.update(kids)
        todo.extend(kids)
    return out


def _alive(pid):
    """True while ``pid`` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_pool_workers_die_with_a_killed_sweep(tmp_path, sig):
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "flexspine", "sweep", "--speeds", "2.5:7:0.005", "--backend", "processes",
           "--workers", "2", "--chunk-size", "4", "--no-progress", "--out", str(tmp_path / "s")]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        kids = set()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and p.poll() is None:      # the two workers and the resource tracker
            kids = _descendants(p.pid)
            if len(kids) >= 3 and os.path.exists(tmp_path / "s" / "_sweep.json"):
                break
            time.sleep(0.1)
        assert p.poll() is None and len(kids) >= 3, "the sweep did not start its workers"
        os.kill(p.pid, getattr(signal, sig))
        p.wait(timeout=30)
        # SIGTERM: the command unwinds (queued chunks cancelled) and exits 128 + 15
        assert p.returncode == (-signal.SIGKILL if sig == "SIGKILL" else 128 + signal.SIGTERM)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.1)
        assert not [k for k in kids if _alive(k)], f"processes of the sweep outlived it ({sig})"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        for k in _descendants(p.pid) | kids:
            if _alive(k):
                os.kill(k, 9)


def test_part_metadata_summarises_a_long_axis(tmp_path, client):
    import pyarrow.parquet as pq

    from flexspine.sweep.grid import parse_range

    speeds = parse_range("2.5:7:0.004", "speed")                  # 1,126 values
    # one chunk of 8 cases is run: the parts' metadata describes the whole grid whatever a chunk holds
    res = flexspine.sweep({"speed": speeds, "phi_s0": [-25]}, methods=["paper"], out=str(tmp_path / "l"),
                          client=client, progress=False, max_chunks=1, chunk_size=8)
    info = json.loads(pq.read_schema(res.files[0]).metadata[b"flexspine.sweep"])
    assert info["grid"]["axes"]["speed"] == {"n_values": 1126, "first": 2.5, "last": 7.0, "values": "in _sweep.json"}
    assert info["grid"]["axes"]["phi_s0"] == [-25.0] and res.manifest["grid"]["axes"]["speed"] == list(speeds)


def test_rows_carry_the_feasibility_verdict_of_the_per_case_path(tmp_path, monkeypatch):
    # a toe below the ground is never a valid row: every row carries feasible / infeasible_reason,
    # the verdict of FullModelResult.infeasible_reason (the per-case path), on both finishing paths
    from flexspine.ground import below_ground
    from flexspine.sweep import engine

    grid = Grid(speed=[2.5, 3.5], phi_s0=[0, -45], spine=["prescribed", "passive"])
    res = flexspine.sweep(grid, out=str(tmp_path / "v"), backend="processes", workers=1, progress=False)
    df = pd.read_parquet(res.folder)
    assert df["feasible"].dtype == bool and df["infeasible_reason"].notna().all()
    assert (df["feasible"] == (df["infeasible_reason"] == "")).all()
    cases = {c.v_STx: c for c in table5()}
    for _, row in df.iterrows():
        phi = None if row["phi_s0"] == 0 else math.radians(row["phi_s0"])
        ref = flexible_flight(cases[row["speed"]], phi, spine=row["spine"] if phi else "prescribed").full.detail
        if row["method"] == "full":
            assert row["infeasible_reason"] == ref.infeasible_reason and row["feasible"] == ref.feasible
        elif phi is not None:           # the paper's method: the take-off whose ground force it uses
            want = below_ground(ref.takeoff.t, ref.takeoff.toe_height, "take-off", (0, 1)) or ""
            assert row["infeasible_reason"] == want
        else:                           # the rigid plan
            assert row["feasible"]
    full = df[df["method"] == "full"].set_index(["speed", "phi_s0", "spine"])
    deep = full.loc[(3.5, -45.0, "prescribed")]            # front toes below the ground, take-off and flight
    assert not deep["feasible"] and deep["status"] == "ok"
    assert deep["infeasible_reason"].startswith("take-off: toes FL, FR below the ground from t = 0 s")
    assert "; flight: toes FL, FR below the ground" in deep["infeasible_reason"]
    passive = full.loc[(2.5, -45.0, "passive")]
    assert not passive["feasible"] and "no lift-off" in passive["infeasible_reason"]
    assert full.loc[(3.5, 0.0, "locked")]["feasible"]
    # the batched finish and the per-case functions give the same verdicts (to the letter)
    rows = Grid(speed=[3.5], phi_s0=[-45, -55], spine=["prescribed", "passive"]).rows()
    batched = pd.DataFrame(run_chunk(0, rows, SweepSettings()))
    monkeypatch.setattr(engine, "BATCH_ENABLED", False)
    per_case = pd.DataFrame(run_chunk(0, rows, SweepSettings()))
    assert batched["infeasible_reason"].str.contains("; flight: toes FL, FR below").any()
    pd.testing.assert_frame_equal(batched[["feasible", "infeasible_reason"]], per_case[["feasible", "infeasible_reason"]])
    # the map: infeasible cells are hatched ("infeasible" when no other hatch says why)
    df2 = df.copy()
    df2.loc[df2["method"] == "full", "front_toe_below"] = False
    m = flexspine.plot_sweep(df2, x="speed", y="phi_s0", z="flight_distance", method="full",
                             where={"spine": "prescribed"}).sweep_map
    i, j = list(m["y"]).index(-45.0), list(m["x"]).index(3.5)
    assert m["flags"]["infeasible"][i, j] and m["flagged"][i, j] and not m["masked"][i, j]
    assert not m["flags"]["infeasible"][list(m["y"]).index(0.0), j]
    m = flexspine.plot_sweep(df, x="speed", y="phi_s0", z="flight_distance", method="full",
                             where={"spine": "prescribed"}).sweep_map
    assert m["flags"]["front_toe_below"][i, j] and not m["flags"]["infeasible"][i, j]


def test_the_sweep_progress_is_the_package_bar_with_a_count():
    import io

    from flexspine._progress import CaseProgress, ProgressBar
    from flexspine.sweep.runner import SweepProgress

    assert SweepProgress is CaseProgress
    out = io.StringIO()
    bar = SweepProgress(20, stream=out)
    assert isinstance(bar.bar, ProgressBar)
    for _ in range(20):
        bar.update(1)
    lines = out.getvalue().splitlines()
    assert len(lines) == 11 and lines[-1].startswith("[" + "#" * 30 + "] 100.0% 20/20 cases")   # one line a tenth
    assert "   5.0% 1/20 cases" in lines[0] and "  10.0% 2/20 cases" in lines[1] and "15.0%" not in out.getvalue()
