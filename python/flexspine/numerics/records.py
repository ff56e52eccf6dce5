"""Typed summary records: dataclasses whose fields carry their unit and meaning.

A method (the paper's, the full model, the consistent take-off, ...) reduces a run to a
few dozen scalars: lift-off state, apex, distances, peak forces, energies.  Those scalars
are one dataclass per method, a :class:`SummaryRecord` (the paper's and the full model's
build on ``flexspine.paper.records.FlightSummary``); every field is declared once with
:func:`quantity`, which stores its unit and meaning in the field's metadata.  Everything
else is derived from the declarations:

* the sweep's Parquet columns (``flexspine.sweep.store.columns``: name, Arrow type from
  the annotation, unit) -- :func:`record_columns`;
* the summary rows of ``flexspine reproduce`` (``summary_json`` of its NPZ) --
  :meth:`SummaryRecord.as_dict`;
* the field tables of docs/outputs.md -- :func:`field_table`.

A field a method does not give is :data:`NOT_GIVEN` (not ``None``: ``None`` is a value,
the touch-down toe of a flight without touch-down); it is absent from ``as_dict`` and
from the mapping view, and null (NaN for a float) in a Parquet row.

For code that reads a summary as a dict (``summary["v_LOy"]``, ``summary.get(...)``,
``dict(summary)``) the record is also a read-write mapping of its given fields; an
unknown key is a ``KeyError``.  The package itself reads attributes (``summary.v_LOy``).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import MutableMapping
from dataclasses import dataclass
from typing import Any, ClassVar, Dict, Iterator, List, Optional, Sequence, Tuple, Type

__all__ = ["NOT_GIVEN", "quantity", "SummaryRecord", "record_columns", "field_table"]


class _NotGiven:
    """The value of a field a method does not give (a singleton)."""

    _instance: ClassVar[Optional["_NotGiven"]] = None

    def __new__(cls) -> "_NotGiven":
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "NOT_GIVEN"

    def __bool__(self) -> bool:
        return False

    def __reduce__(self) -> str:
        return "NOT_GIVEN"


#: A field's value when its method does not give it.
NOT_GIVEN: Any = _NotGiven()

#: ``column`` of a field: ``True`` a metric column of the sweep, ``"verdict"`` one of its
#: verdict columns (placed with the case columns), ``False`` not in the sweep's rows.
_COLUMN_KINDS = (True, False, "verdict")


def quantity(unit: str, doc: str, *, column: Any = True) -> Any:
    """A record field: default :data:`NOT_GIVEN`, its unit and meaning in the metadata.

    Parameters
    ----------
    unit : str
        The unit ("m/s", "m0 g" for a force in units of the trunk weight, "1" for a pure
        number, "" for text and flags).
    doc : str
        What the field is, in a few words (docs/outputs.md prints it).
    column : True, False or "verdict"
        Whether the field is a metric column of the sweep (True), one of its verdict columns
        ("verdict") or not in the sweep's rows (False).

    Returns
    -------
    dataclasses.Field

    Examples
    --------
    >>> f = quantity("m/s", "lift-off velocity, x")
    >>> f.metadata["unit"], f.default
    ('m/s', NOT_GIVEN)
    """
    if column not in _COLUMN_KINDS:
        raise ValueError(f"column must be one of {_COLUMN_KINDS}, got {column!r}")
    return dataclasses.field(default=NOT_GIVEN, metadata={"unit": unit, "doc": doc, "column": column})


#: The summary fields shown by ``repr`` when a record gives them.
_REPR_KEYS = ("v_LOx", "v_LOy", "apex_height", "flight_distance", "flight_end", "feasible", "infeasible_reason")

_TYPE_CODES = {float: "f", int: "i", str: "s", bool: "b"}


def _type_code(tp: Any) -> str:
    if typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            tp = args[0]
    if tp not in _TYPE_CODES:
        raise TypeError(f"a summary field must be float, int, str or bool (or Optional), not {tp!r}")
    return _TYPE_CODES[tp]


@dataclass(repr=False, eq=True)
class SummaryRecord(MutableMapping):
    """Base of the summary records: the given fields as a mapping, a short ``repr``.

    Subclasses are dataclasses whose fields are all declared with :func:`quantity`.
    """

    @classmethod
    def _names(cls) -> Tuple[str, ...]:
        cached = cls.__dict__.get("_field_names")
        if cached is None:
            cached = tuple(f.name for f in dataclasses.fields(cls))
            cls._field_names = cached  # type: ignore[attr-defined]
            cls._field_set = frozenset(cached)  # type: ignore[attr-defined]
        return cached

    @classmethod
    def _has(cls, key: str) -> bool:
        known = cls.__dict__.get("_field_set")
        if known is None:
            cls._names()
            known = cls.__dict__["_field_set"]
        return key in known

    # --- the mapping view of the given fields
    def __getitem__(self, key: str) -> Any:
        if not self._has(key):
            raise KeyError(key)
        value = getattr(self, key)
        if value is NOT_GIVEN:
            raise KeyError(key)
        return value

    def __setitem__(self, key: str, value: Any) -> None:
        if not self._has(key):
            raise KeyError(f"{type(self).__name__} has no field {key!r}")
        setattr(self, key, value)

    def __delitem__(self, key: str) -> None:
        self[key]
        setattr(self, key, NOT_GIVEN)

    def __iter__(self) -> Iterator[str]:
        return iter(self.as_dict())

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self._has(key) and getattr(self, key) is not NOT_GIVEN

    __hash__ = None  # type: ignore[assignment]

    def as_dict(self) -> Dict[str, Any]:
        """The given fields, in declaration order.

        Returns
        -------
        dict of str to scalar

        Examples
        --------
        >>> from flexspine.paper.records import FlightSummary
        >>> FlightSummary(T_TO=0.2, v_LOy=1.4).as_dict()
        {'T_TO': 0.2, 'v_LOy': 1.4}
        """
        # the instance dict holds the fields in declaration order (the dataclass __init__ sets them so)
        return {k: v for k, v in self.__dict__.items() if v is not NOT_GIVEN}

    def __repr__(self) -> str:
        from .._repr import short_repr_items

        shown = [(k, getattr(self, k)) for k in _REPR_KEYS if k in self]
        return short_repr_items(type(self).__name__, shown + [("fields", f"{len(self)} of {len(self._names())}")])

    @classmethod
    def units(cls) -> Dict[str, str]:
        """Field name -> unit ("" for text and flags).

        Returns
        -------
        dict of str to str

        Examples
        --------
        >>> from flexspine.paper.records import FlightSummary
        >>> FlightSummary.units()["peak_lambda_y"]
        'm0 g'
        """
        return {f.name: f.metadata["unit"] for f in dataclasses.fields(cls)}


def record_columns(classes: Sequence[Type[SummaryRecord]], column: Any = True) -> Dict[str, Tuple[str, str]]:
    """The fields of ``classes`` of one column kind, each once, in declaration order: name -> (type, unit).

    The type is ``"f"``, ``"i"``, ``"s"`` or ``"b"`` (from the annotation); the classes are
    walked in order and a field already named (a base class's) is not repeated.

    Parameters
    ----------
    classes : sequence of SummaryRecord subclasses
        The records of the methods.
    column : True or "verdict"
        Which fields (see :func:`quantity`).

    Returns
    -------
    dict of str to (str, str)

    Raises
    ------
    ValueError
        If two classes declare one name with different types or units.

    Examples
    --------
    >>> from flexspine.paper.records import FlightSummary
    >>> c = record_columns([FlightSummary])
    >>> c["v_LOy"], c["flight_end"], list(record_columns([FlightSummary], "verdict"))
    (('f', 'm/s'), ('s', ''), ['feasible', 'infeasible_reason'])
    """
    out: Dict[str, Tuple[str, str]] = {}
    for cls in classes:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.metadata.get("column", True) != column:
                continue
            entry = (_type_code(hints[f.name]), str(f.metadata["unit"]))
            if f.name in out and out[f.name] != entry:
                raise ValueError(f"field {f.name!r} is declared as {out[f.name]} and as {entry}")
            out[f.name] = entry
    return out


def field_table(record: Type[SummaryRecord], *, own: bool = False) -> List[str]:
    """Markdown table rows ``| name | unit | meaning |`` of a record's fields (docs/outputs.md).

    Parameters
    ----------
    record : SummaryRecord subclass
        The record.
    own : bool
        Only the fields ``record`` declares beyond its bases.

    Returns
    -------
    list of str

    Examples
    --------
    >>> from flexspine.paper.records import FlightSummary
    >>> field_table(FlightSummary)[2]
    '| `T_TO` | s | take-off duration |'
    """
    inherited = set()
    if own:
        for base in record.__mro__[1:]:
            if dataclasses.is_dataclass(base):
                inherited |= {f.name for f in dataclasses.fields(base)}
    rows = ["| field | unit | meaning |", "|---|---|---|"]
    for f in dataclasses.fields(record):
        if f.name not in inherited:
            rows.append(f"| `{f.name}` | {f.metadata['unit'] or '-'} | {f.metadata['doc']} |")
    return rows
