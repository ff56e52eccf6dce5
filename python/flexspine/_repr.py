"""A short ``repr`` for the result records (dataclasses holding arrays of every step).

The dataclass ``repr`` prints every array in full and every nested record with it (a
flexible-flight result runs to hundreds of kilobytes). :func:`short_repr` prints one
level: scalars and short strings as they are (floats to 6 significant digits), arrays as
their dtype and shape, nested records and long values by their type and size, wrapped
into a few lines.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, List, Sequence, Tuple

import numpy as np

_WIDTH = 100
_SHORT = 60


def _value(v: Any) -> str:
    if v is None or isinstance(v, (bool, np.bool_)):
        return repr(bool(v)) if v is not None else "None"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "nan" if math.isnan(v) else f"{float(v):.6g}"
    if isinstance(v, str):
        return repr(v) if len(v) <= _SHORT else f"<str of {len(v)} characters>"
    if isinstance(v, np.ndarray):
        if v.ndim == 1 and v.size <= 3 and v.dtype.kind in "biuf":
            return "array([" + ", ".join(_value(x.item()) for x in v) + "])"
        shape = "(" + ", ".join(str(n) for n in v.shape) + ("," if v.ndim == 1 else "") + ")"
        return f"<{v.dtype} {shape}>"
    if isinstance(v, (tuple, list)):
        if all(isinstance(x, (int, float, str, bool, np.number)) or x is None for x in v) and len(v) <= 8:
            text = ", ".join(_value(x) for x in v)
            if len(text) <= _SHORT:
                return f"({text}{',' if len(v) == 1 else ''})" if isinstance(v, tuple) else f"[{text}]"
        return f"<{type(v).__name__} of {len(v)}>"
    if isinstance(v, dict):
        return f"<dict of {len(v)} keys>"
    text = repr(v)
    if len(text) <= _SHORT and "\n" not in text:
        return text
    if dataclasses.is_dataclass(v):
        first = dataclasses.fields(v)[0].name if dataclasses.fields(v) else None
        value = getattr(v, first, None) if first else None
        if isinstance(value, (int, float, str, np.number)) and not isinstance(value, bool):
            return f"<{type(v).__name__} {first}={_value(value)}>"
    return f"<{type(v).__name__}>"


def short_repr(obj: Any, **extra: Any) -> str:
    """``ClassName(field=value, ...)`` in a few lines: scalars, array shapes, nested types.

    Parameters
    ----------
    obj : dataclass instance
        The record.
    **extra
        Further ``label=value`` items shown after the fields (key numbers of nested
        records), in the same notation.

    Returns
    -------
    str
    """
    parts = [f"{f.name}={_value(getattr(obj, f.name, None))}" for f in dataclasses.fields(obj) if f.repr]
    parts += [f"{k}={_value(v)}" for k, v in extra.items()]
    return _wrap(type(obj).__name__, parts)


def short_repr_items(name: str, items: Sequence[Tuple[str, Any]]) -> str:
    """``name(key=value, ...)`` of the given items, in the notation and wrapping of :func:`short_repr`.

    Parameters
    ----------
    name : str
        The type's name.
    items : sequence of (str, object)
        The labels and values shown.

    Returns
    -------
    str

    Examples
    --------
    >>> short_repr_items("Summary", [("v_LOy", 1.4000001), ("flight_end", "touchdown")])
    "Summary(v_LOy=1.4, flight_end='touchdown')"
    """
    return _wrap(name, [f"{k}={_value(v)}" for k, v in items])


def _wrap(name: str, parts: List[str]) -> str:
    lines: List[str] = []
    line = f"{name}("
    for i, part in enumerate(parts):
        piece = part + ("," if i < len(parts) - 1 else ")")
        if len(line) + 1 + len(piece) > _WIDTH and line.strip():
            lines.append(line.rstrip())
            line = "    " + piece
        else:
            line += ("" if line.endswith("(") or not line.strip() else " ") + piece
    if not parts:
        line += ")"
    lines.append(line)
    return "\n".join(lines)
