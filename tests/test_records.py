"""The summary records: one definition per method, the sweep's columns derived from it."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from flexspine.numerics.records import NOT_GIVEN, SummaryRecord, record_columns
from flexspine.paper.records import FlightSummary, FullModelSummary, PaperSummary
from flexspine.studies.records import ConsistentSummary

RECORDS = (PaperSummary, FullModelSummary, ConsistentSummary)


def test_the_sweep_columns_are_the_records_fields_each_once():
    from flexspine.sweep import store
    from flexspine.sweep.methods import METHODS

    assert [METHODS[m].record for m in ("paper", "full", "consistent")] == list(RECORDS)
    cols = store.columns([])
    metric_names = [n for n in cols if n not in store.ID_COLUMNS]
    assert len(metric_names) == len(set(metric_names)) == 68
    fields = {f.name: f for cls in RECORDS for f in dataclasses.fields(cls)}
    for name in metric_names:                       # every metric column is a record field, with its unit
        assert fields[name].metadata["column"] is True
        assert cols[name][1] == fields[name].metadata["unit"]
    for name, f in fields.items():                  # and every column field of a record is a column
        if f.metadata["column"] is True:
            assert name in metric_names
        elif f.metadata["column"] == "verdict":
            assert name in store.ID_COLUMNS
        else:                                       # the reproduction's own, or a case column (spine)
            assert name not in metric_names
    assert cols["touchdown_toe"] == ("s", "") and cols["left_ground"] == ("b", "") and cols["T_TO"] == ("f", "s")


def test_the_parquet_schema_carries_the_records_units():
    pytest.importorskip("pyarrow")
    from flexspine.sweep.store import schema

    sch = schema([])
    for cls in RECORDS:
        for name, unit in cls.units().items():
            if name in sch.names and unit:
                assert sch.field(name).metadata == {b"unit": unit.encode()}
    assert str(sch.field("front_toe_below").type) == "bool"


def test_two_declarations_of_one_name_are_refused():
    @dataclasses.dataclass(repr=False)
    class Other(SummaryRecord):
        v_LOy: str = dataclasses.field(default=NOT_GIVEN, metadata={"unit": "", "doc": "", "column": True})

    with pytest.raises(ValueError, match="v_LOy"):
        record_columns([FlightSummary, Other])


def test_the_mapping_view_holds_the_given_fields_only():
    s = FullModelSummary(v_LOy=1.25, touchdown_toe=None)
    assert s.as_dict() == {"v_LOy": 1.25, "touchdown_toe": None}      # None is a value, NOT_GIVEN is not
    assert "touchdown_toe" in s and "v_LOx" not in s and s.get("v_LOx", -1.0) == -1.0
    assert s.v_LOx is NOT_GIVEN
    s["v_LOx"] = 4.0
    assert s.v_LOx == 4.0 and dict(s) == {"v_LOx": 4.0, "v_LOy": 1.25, "touchdown_toe": None}
    with pytest.raises(KeyError):
        s["plan_mu_needed"] = 0.5                   # a consistent take-off's field, not the full model's
    with pytest.raises(KeyError):
        s["no_such_field"]
    with pytest.raises(TypeError):
        FullModelSummary(no_such_field=1.0)


def test_the_summary_of_a_ballistic_phase_against_its_closed_form():
    # a point mass leaving (0, 0.5) at (3, 2) m/s on a still take-off: apex y0 + vy^2 / (2 g),
    # flight to y = 0.5 - 0.1 in (vy + sqrt(vy^2 + 2 g 0.1)) / g
    from flexspine.paper.flexible import method_summary

    g, m0, vx, vy, y0 = 9.81, 20.0, 3.0, 2.0, 0.5
    n = 5
    t_to = np.linspace(-0.1, 0.0, n)
    force = np.tile([0.0, m0 * g], (n, 1))
    zero = np.zeros(n)
    e_to = SimpleNamespace(kinetic=np.full(n, 0.5 * m0 * (vx ** 2 + vy ** 2)), total=np.full(n, 100.0), residual=zero,
                           spring=zero, work_torques=zero, work_constraints=zero, work_ground=zero)
    takeoff = SimpleNamespace(t=t_to, com=np.column_stack([vx * t_to, np.full(n, y0)]),
                              com_vel=np.tile([vx, vy], (n, 1)), force=force, phi_B=zero, energy=e_to)
    T = (vy + math.sqrt(vy ** 2 + 2 * g * 0.1)) / g
    t = np.linspace(0.0, T, 20001)
    com = np.column_stack([vx * t, y0 + vy * t - 0.5 * g * t ** 2])
    e_fl = SimpleNamespace(total=np.full(len(t), 100.0), residual=np.zeros(len(t)))
    flight = SimpleNamespace(t=t, com=com, com_vel=np.column_stack([np.full(len(t), vx), vy - g * t]),
                             phi_B=0.1 * t, phi_F=0.2 * t, energy=e_fl)
    s = PaperSummary(**method_summary(takeoff, flight, m0=m0, g=g))
    assert s.v_LOx == vx and s.v_LOy == vy
    assert abs(s.apex_height - (y0 + vy ** 2 / (2 * g))) < 1e-7
    assert abs(s.flight_duration - T) < 1e-15 and abs(s.flight_distance - vx * T) < 1e-12
    assert abs(s.landing_y - 0.4) < 1e-12
    assert s.peak_lambda_y == 1.0 and s.min_lambda_y == 1.0 and s.friction_ratio == 0.0
    assert abs(s.impulse_y - m0 * g * 0.1) < 1e-12 and s.impulse_x == 0.0
    assert abs(s.landing_phi_F_deg - math.degrees(0.2 * T)) < 1e-12
    assert s.T_TO == pytest.approx(0.1, abs=1e-15) and s.vx_dip == 0.0


def test_a_flexible_flight_gives_short_typed_summaries():
    from flexspine.paper import flexible_flight, table5

    res = flexible_flight(table5()[0], math.radians(-25), dt=2e-3)
    assert isinstance(res.paper.summary, PaperSummary) and isinstance(res.full.summary, FullModelSummary)
    text = repr(res.full.summary)
    assert len(text) < 300 and text.startswith("FullModelSummary(v_LOx=") and "fields=" in text
    assert len(repr(res)) < 1000
    assert res.full.summary.peak_back_hip_torque == float(np.max(np.abs(res.full.detail.takeoff.u[:, [4, 6]])))


def test_the_field_tables_of_docs_outputs_are_the_records():
    from pathlib import Path

    from flexspine.numerics.records import field_table

    text = (Path(__file__).resolve().parents[1] / "docs" / "outputs.md").read_text()
    for cls, own in ((FlightSummary, False), (PaperSummary, True), (FullModelSummary, True), (ConsistentSummary, True)):
        table = "\n".join(field_table(cls, own=own))
        assert table in text, f"docs/outputs.md lacks the field table of {cls.__name__}"


def test_a_record_survives_pickling_and_copying_with_its_not_given_fields():
    import copy
    import pickle

    s = FullModelSummary(v_LOy=1.0, touchdown_toe=None)
    for other in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s)):
        assert other == s and other.v_LOx is NOT_GIVEN and other.as_dict() == {"v_LOy": 1.0, "touchdown_toe": None}
