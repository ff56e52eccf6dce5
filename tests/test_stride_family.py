"""Families of periodic strides (flexspine.stride.family; docs/stride-families.md).

The rigid bound at 3.5 and 3.6 m/s by natural-parameter continuation (the second from the
first's orbit), rows that say why where no periodic stride is found, eq. 21's stiffness against
the paper module's, the Parquet table read back, and the maps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flexspine
from flexspine.stride.family import FAMILY_COLUMNS, MAP_QUANTITIES, k_s_law, stride_family, write_family

ROBOT = flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def rigid_rows():
    return stride_family(ROBOT, [3.6, 3.5], spine="rigid")


def test_rigid_family_by_continuation(rigid_rows):
    assert [r["speed"] for r in rigid_rows] == [3.5, 3.6]           # sorted, one row per speed
    assert all(r["status"] == "ok" and r["reason"] == "" for r in rigid_rows), [r["reason"] for r in rigid_rows]
    assert not rigid_rows[0]["warm_start"] and rigid_rows[1]["warm_start"]
    for r in rigid_rows:
        assert abs(r["average_speed"] - r["speed"]) < 1e-9
        assert r["residual"] < 1e-9 and math.isnan(r["k_s"]) and r["phi_s0"] == 0.0
        assert r["spectral_radius"] > 1.0 and not r["stable"]        # open loop unstable (docs/stride-feedback.md)
        assert 0.0 < r["cost_of_transport"] < 2.0 and 0.0 < r["friction_demand"] < 1.0
        assert r["peak_ground_force_weights"] == pytest.approx(r["peak_ground_force"] /
                                                               (ROBOT.total_mass * ROBOT.g), rel=1e-12)
        assert abs(r["stride_length"] / r["stride_time"] - r["speed"]) < 1e-9
    assert set(FAMILY_COLUMNS) <= set(rigid_rows[0])


def test_points_without_a_periodic_stride_are_rows_with_their_reason():
    rows = stride_family(ROBOT, [3.5], spine="passive", k_s_factors=[1.0], max_iter=1)
    (r,) = rows
    assert r["status"] == "infeasible" and "PeriodicOrbitError" in r["reason"]
    assert all(math.isnan(r[c]) for c in ("cost_of_transport", "spectral_radius", "phi_s0", "friction_demand"))
    assert r["k_s"] == pytest.approx(k_s_law(ROBOT, 3.5), rel=1e-12)
    act = stride_family(ROBOT, [9.0, 9.5], spine="actuated", k_s=[100.0])
    assert [a["status"] for a in act] == ["infeasible"] * 2 and "no periodic rigid stride" in act[0]["reason"]


def test_actuated_family_point_follows_its_law_at_the_rigid_stride_time(rigid_rows):
    """The actuated spine: the rigid orbit first, then phi_S = A cos(2 pi t / T - pi / 2) with T its stride time."""
    rigid = rigid_rows[0]           # 3.5 m/s, the rigid family's cold solve (as stride_family(ROBOT, [3.5], spine="rigid"))
    (act,) = stride_family(ROBOT, [3.5], spine="actuated", k_s_factors=[1.0])
    assert act["status"] == "ok" and act["residual"] < 1e-9
    assert act["stride_time"] == pytest.approx(rigid["stride_time"], abs=1e-9)
    assert act["phi_s0"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="amplitude must be finite and in"):
        stride_family(ROBOT, [3.5], spine="actuated", k_s_factors=[1.0], actuated_amplitude=2.0)


def test_eq21_stiffness_is_the_paper_modules():
    from flexspine.paper import table5
    from flexspine.paper.spine import spine_motion

    for case in table5():
        assert k_s_law(ROBOT, case.v_STx) == pytest.approx(spine_motion(case, -0.3).k_s, rel=1e-12)


def test_parquet_table_round_trip(rigid_rows, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    rows = rigid_rows + stride_family(ROBOT, [9.5], spine="actuated", k_s_factors=[0.5, 2.0])
    path = str(tmp_path / "family.parquet")
    write_family(rows, path)
    table = pq.read_table(path)
    assert table.num_rows == len(rows) and table.column_names == list(FAMILY_COLUMNS)
    back = table.to_pylist()
    for a, b in zip(rows, back):
        for c in FAMILY_COLUMNS:
            if isinstance(a[c], float) and math.isnan(a[c]):
                assert math.isnan(b[c])
            else:
                assert a[c] == b[c]
    assert table.schema.metadata[b"unit:speed"] == b"m/s"
    write_family(rows[:1], path)                                  # replaced whole
    assert pq.read_table(path).num_rows == 1


def test_family_maps(rigid_rows):
    from flexspine.studies.stride_plots import fig_family_maps

    fig = fig_family_maps(rigid_rows)
    assert len(fig.axes) == len(MAP_QUANTITIES)
    # a two-dimensional grid: squares where periodic, grey crosses elsewhere
    grid = []
    for k, f in enumerate((0.5, 1.0, 2.0)):
        for r in rigid_rows:
            g = dict(r, k_s_factor=f, k_s=f * 200.0)
            if k == 2:
                g.update(status="infeasible", reason="test", cost_of_transport=math.nan)
            grid.append(g)
    fig2 = fig_family_maps(grid)
    assert len(fig2.axes) == 2 * len(MAP_QUANTITIES)              # each map with its colour bar
    with pytest.raises(ValueError, match="at least one family row"):
        fig_family_maps([])


def test_bad_arguments():
    with pytest.raises(ValueError, match="spine must be one of"):
        stride_family(ROBOT, [3.5], spine="floppy")
    with pytest.raises(ValueError, match="speeds must be finite"):
        stride_family(ROBOT, [30.0], spine="rigid")
    with pytest.raises(ValueError, match="speeds must be finite"):
        stride_family(ROBOT, [], spine="rigid")
    with pytest.raises(ValueError, match="not both"):
        stride_family(ROBOT, [3.5], k_s=[1.0], k_s_factors=[1.0])
    with pytest.raises(ValueError, match="k_s_factors must be"):
        stride_family(ROBOT, [3.5], k_s_factors=[0.0])
    with pytest.raises(ValueError, match="k_s must be"):
        stride_family(ROBOT, [3.5], k_s=[-1.0])
    with pytest.raises(ValueError, match="workers must be"):
        stride_family(ROBOT, [3.5], workers=0)
    with pytest.raises(ValueError, match="robot must be"):
        stride_family("bqr3", [3.5])
    with pytest.raises(ValueError, match="rows must hold"):
        write_family([], "x.parquet")
    assert np.isfinite(k_s_law(ROBOT, 5.2))


def test_worker_processes_give_the_same_rows():
    kw = dict(spine="passive", k_s_factors=[0.5, 2.0], max_iter=1)
    serial = stride_family(ROBOT, [3.5], **kw)
    parallel = stride_family(ROBOT, [3.5], workers=2, **kw)
    assert [r["k_s"] for r in parallel] == [r["k_s"] for r in serial]
    assert [r["status"] for r in parallel] == [r["status"] for r in serial]
    assert [r["reason"] for r in parallel] == [r["reason"] for r in serial]


def test_section_with_a_given_guess_finds_the_passive_bound():
    """The passive spine at eq. 21's k_s, 3.5 m/s, from a start near its orbit (an extended-spine branch):
    the touch-down spine angle it arrives at, +15.3 deg, lies outside the paper's -55 .. -5 deg, and the
    robot's limits (carried into the section's solves) mark it infeasible."""
    from flexspine.stride import SectionState, StrideParams
    from flexspine.studies.stride_section import stride_section

    near = (SectionState.from_vector([0.1044, 0.2674, 4.1495, 1.9051, -0.7702, -1.3934, 3.0188, 1.5395, 0, 0,
                                      -2.8672, -10.0415]),
            StrideParams.from_vector([0.0995, 8.9929, 79.4321, 0.0969, -8.9865, 79.6247, 5.0, 4.1495, 1.0421,
                                      -0.7582, -1.3934, 0.1702, 0.2839, 0.8631, 0.9096]))
    lines, rows = stride_section(ROBOT, [3.5], spines=("passive", "actuated"), guesses={"passive": near})
    passive = rows[0]
    # periodic, but its back hips pass their motors' no-load speed: a row the robot cannot run
    assert passive["status"] == "infeasible" and passive["residual"] < 1e-9
    assert "beyond the robot's limits" in passive["reason"] and "a_hB" in passive["flags"]
    assert 10.0 < passive["phi_s0_deg"] < 20.0
    assert passive["spring_energy"] > 0.0
    assert "outside the paper's range" in lines[1]
    # the actuated spine, started from the rigid stride held inside the touch-down cone, runs: no flag, both
    # touch-downs' pinned impulses inside BQR3's mu = 0.8
    actuated = rows[1]
    assert actuated["spine"] == "actuated" and actuated["status"] == "ok" and actuated["flags"] == ""
    assert actuated["residual"] < 1e-9
    assert actuated["touchdown_ratio_front"] <= 0.8 and actuated["touchdown_ratio_back"] <= 0.8
    assert "actuated spine: runnable, phi_s0 = 0 deg (set by its law)" in lines[1]
    # the closing summary never counts the flagged stride as one the robot can run
    assert lines[-1].startswith("No periodic passive stride here is inside every limit")
    assert "beyond the robot's limits (not strides it can run) arrive at +15.3 deg" in lines[-1]


def test_warm_steps_from_the_previous_jacobian_give_the_same_rows(rigid_rows, monkeypatch):
    """A warm step Broyden-updates the previous orbit's square-problem Jacobian instead of differencing
    the map: the same statuses and the same orbits (to 1e-6: the warm search's first Jacobian is the
    previous orbit's central one instead of forward differences, so it lands on the manifold of orbits
    that nearby), each periodic to 1e-9, in fewer map evaluations."""
    from flexspine.stride import map as stride_map_module

    count = [0]
    plain = stride_map_module.StrideMap.__call__

    def counted(self, *args, **kw):
        count[0] += 1
        return plain(self, *args, **kw)

    monkeypatch.setattr(stride_map_module.StrideMap, "__call__", counted)
    fresh = stride_family(ROBOT, [3.5, 3.52, 3.54], spine="rigid", reuse_jacobian=False)
    differenced = count[0]
    count[0] = 0
    reused = stride_family(ROBOT, [3.5, 3.52, 3.54], spine="rigid")
    assert [r["status"] for r in reused] == [r["status"] for r in fresh] == ["ok"] * 3
    for a, b in zip(reused, fresh):
        assert a["warm_start"] == b["warm_start"]
        assert a["residual"] < 1e-9 and b["residual"] < 1e-9
        for c in ("phi_B", "stride_time", "stride_length", "cost_of_transport", "friction_demand"):
            assert a[c] == pytest.approx(b[c], abs=1e-6), c
        assert a["spectral_radius"] == pytest.approx(b["spectral_radius"], rel=1e-6)
    assert reused[0]["phi_B"] == fresh[0]["phi_B"] == rigid_rows[0]["phi_B"]   # the cold point: the same solve
    assert count[0] < differenced - 80                              # two warm steps' Jacobians saved
    with pytest.raises(ValueError, match="reuse_jacobian must be"):
        stride_family(ROBOT, [3.5], spine="rigid", reuse_jacobian="yes")


def test_arclength_line_holds_the_section_pitch(rigid_rows):
    """continuation='arclength': the branch of the square problem in the speed with the section pitch
    held at the first orbit's, corrected at each grid speed."""
    rows = stride_family(ROBOT, [3.5, 3.52, 3.54], spine="rigid", continuation="arclength")
    assert [r["speed"] for r in rows] == [3.5, 3.52, 3.54]
    assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows]
    assert [r["warm_start"] for r in rows] == [False, True, True] and all(r["sheet"] == 0 for r in rows)
    for r in rows:
        assert r["residual"] < 1e-9 and abs(r["average_speed"] - r["speed"]) < 1e-9
        assert r["phi_B"] == pytest.approx(rows[0]["phi_B"], abs=1e-9)
    for c in ("phi_B", "stride_time", "cost_of_transport"):                 # the same cold start as natural
        assert rows[0][c] == rigid_rows[0][c]
    assert rows[1]["stride_time"] != rows[0]["stride_time"]
    with pytest.raises(ValueError, match="continuation must be one of"):
        stride_family(ROBOT, [3.5], spine="rigid", continuation="pseudo")
    with pytest.raises(ValueError, match="continuation='arclength' follows the rigid and passive"):
        stride_family(ROBOT, [3.5], spine="actuated", continuation="arclength")


def test_dask_backend_gives_the_same_rows():
    """backend='dask': the k_s lines as tasks on a LocalCluster started here (two single-threaded
    worker processes) or on a given client: the rows of the serial family, in its order."""
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    kw = dict(spine="passive", k_s_factors=[0.5, 2.0], max_iter=1)
    serial = stride_family(ROBOT, [3.5], **kw)
    on_cluster = stride_family(ROBOT, [3.5], workers=2, backend="dask", **kw)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        on_client = stride_family(ROBOT, [3.5], backend="dask", client=client, **kw)
    for rows in (on_cluster, on_client):
        assert [r["k_s"] for r in rows] == [r["k_s"] for r in serial]
        assert [r["status"] for r in rows] == [r["status"] for r in serial]
        assert [r["reason"] for r in rows] == [r["reason"] for r in serial]
    with pytest.raises(ValueError, match="backend must be one of"):
        stride_family(ROBOT, [3.5], backend="threads")
    with pytest.raises(ValueError, match="client and scheduler are options of backend='dask'"):
        stride_family(ROBOT, [3.5], scheduler="tcp://localhost:8786")
    with pytest.raises(ValueError, match="scheduler must be an address"):
        stride_family(ROBOT, [3.5], backend="dask", scheduler="")


def test_arclength_line_restarts_cold_where_its_branch_ends(monkeypatch):
    """Where the branch's corrector fails, the first speed it did not reach is solved from the designed
    guess and a new branch starts there (as the natural continuation's cold solve)."""
    from flexspine.numerics import continuation

    def ended(map, orbit, parameter, values, **kw):
        return continuation.OrbitFamily([orbit], "speed", "arclength", {}, [], "the corrector failed (test)", False)

    monkeypatch.setattr(continuation, "continue_orbits", ended)
    rows = stride_family(ROBOT, [3.5, 3.52], spine="rigid", continuation="arclength")
    assert [r["status"] for r in rows] == ["ok", "ok"] and [r["warm_start"] for r in rows] == [False, False]
    assert rows[1]["residual"] < 1e-9 and abs(rows[1]["average_speed"] - 3.52) < 1e-9
    rows = stride_family(ROBOT, [3.5, 9.5], spine="rigid", continuation="arclength")
    assert rows[0]["status"] == "ok" and rows[1]["status"] == "infeasible"
    assert rows[1]["reason"].startswith("the arclength branch from 3.5 m/s ended before 9.5 m/s: the corrector "
                                        "failed (test); from the designed guess: ")


def test_arclength_seeds_a_passive_line_by_continuation_in_k_s():
    """A passive line's first speed continued from the previous line's first orbit by pseudo-arclength in
    k_s (the section pitch held), corrected at the line's stiffness; where that branch does not reach the
    next stiffness, the row says so and the designed guess is tried."""
    from flexspine.stride import SectionState, StrideParams

    near = (SectionState.from_vector([0.1044, 0.2674, 4.1495, 1.9051, -0.7702, -1.3934, 3.0188, 1.5395, 0, 0,
                                      -2.8672, -10.0415]),
            StrideParams.from_vector([0.0995, 8.9929, 79.4321, 0.0969, -8.9865, 79.6247, 5.0, 4.1495, 1.0421,
                                      -0.7582, -1.3934, 0.1702, 0.2839, 0.8631, 0.9096]))
    rows = stride_family(ROBOT, [3.5], spine="passive", k_s_factors=[1.0, 1.01], guess=near,
                         continuation="arclength")
    assert [r["status"] for r in rows] == ["ok", "ok"], [r["reason"] for r in rows]
    assert [r["warm_start"] for r in rows] == [False, True]
    assert rows[1]["k_s"] == pytest.approx(1.01 * k_s_law(ROBOT, 3.5), rel=1e-12)
    for r in rows:
        assert r["residual"] < 1e-9 and abs(r["average_speed"] - 3.5) < 1e-9
    assert rows[1]["phi_B"] == pytest.approx(rows[0]["phi_B"], abs=1e-9)        # the pitch held along k_s
    assert rows[1]["phi_s0"] != rows[0]["phi_s0"]
