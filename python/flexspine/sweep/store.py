"""The sweep's Parquet dataset: one file per finished chunk, a manifest, atomic writes.

Layout of an output folder::

    sweep/
      _sweep.json            manifest: grid, settings, flexspine version, git commit, fingerprint
      part-00000.parquet     rows of chunk 0 (one row per case and method)
      part-00001.parquet     ...

Every part file carries the manifest and the column units in its Parquet key-value
metadata (``flexspine.sweep``) and per column (``unit``).  A part is written under a
temporary name in the same folder and renamed into place (``flexspine._atomic``), so a
part file is whole or absent; a re-run skips the chunks whose part exists.  ``pandas.read_parquet(folder)`` and
``dask.dataframe.read_parquet(folder)`` open the folder as one table.
"""

from __future__ import annotations

import json
import os
import re
from typing import Any, Dict, Mapping, Optional, Sequence, Set, Tuple

from .._extras import require
from ..numerics.records import record_columns
from ..paper.records import FlightSummary

__all__ = ["METRICS", "ID_COLUMNS", "metric_columns", "columns", "schema", "write_part", "part_path", "finished_chunks", "Manifest",
           "open_manifest", "StoreError", "MANIFEST", "check_folder"]

MANIFEST = "_sweep.json"
_PART = re.compile(r"^part-(\d{5,})\.parquet$")


class StoreError(ValueError):
    """An output folder that cannot take this sweep (another grid or version, not a sweep folder)."""


def metric_columns() -> Dict[str, Tuple[str, str]]:
    """The metric columns, name -> (type, unit): the fields of the registered methods' records.

    Derived from the summary records (``Method.record``, ``flexspine.numerics.records.record_columns``):
    the fields of the first method's record in declaration order, then each further
    record's new ones; the verdict fields are case columns (:data:`ID_COLUMNS`).  Forces
    are in units of the trunk weight m0 g.

    Returns
    -------
    dict of str to (str, str)

    Examples
    --------
    >>> m = metric_columns()
    >>> list(m)[:3], m["peak_lambda_y"], m["spine_work"]
    (['T_TO', 'x_ST', 'y_ST'], ('f', 'm0 g'), ('f', 'J'))
    """
    from .methods import METHODS

    return record_columns([m.record for m in METHODS.values() if m.record is not None])


#: Metric columns of the built-in methods (paper, full, consistent): name -> (type, unit).
METRICS: Dict[str, Tuple[str, str]] = metric_columns()

#: Case columns (before the metrics): name -> (type, unit).  ``status`` / ``reason`` say whether
#: the method gave a result; ``feasible`` / ``infeasible_reason`` (the records' verdict fields)
#: whether that result stayed in the model's validity (no toe below the ground, a lift-off, a
#: flight ended by a touch-down: the verdict of ``FullModelResult.infeasible_reason``; null where a
#: method gives no verdict).
ID_COLUMNS: Dict[str, Tuple[str, str]] = {
    "case_id": ("i", ""), "chunk": ("i", ""), "method": ("s", ""), "status": ("s", ""), "reason": ("s", ""),
    **record_columns([FlightSummary], "verdict"),
    "speed": ("f", "m/s"), "phi_s0": ("f", "deg"), "trunk": ("s", ""), "k_s_spec": ("s", ""),
    "k_s_factor": ("f", "1"), "k_s": ("f", "N m/rad"), "c": ("f", "m"), "c_spec": ("s", ""),
    "theta_LA": ("f", "deg"), "x_LA": ("f", "m"), "y_LA": ("f", "m"), "h": ("f", "m"), "v_STy": ("f", "m/s"),
    "dt": ("f", "s"), "spine": ("s", ""), "torques": ("s", ""),
}


def columns(robot_axes: Sequence[str]) -> Dict[str, Tuple[str, str]]:
    """All columns of a sweep with these robot axes, in order: name -> (type, unit).

    Parameters
    ----------
    robot_axes : sequence of str
        The grid's robot-parameter axes (``Grid.robot_axes``), placed between ID_COLUMNS
        and METRICS.

    Returns
    -------
    dict of str to (str, str)
        Column name -> (type ``"f"``, ``"i"``, ``"s"`` or ``"b"``; unit, ``""`` if none).

    Examples
    --------
    >>> c = columns(["m_bF"])
    >>> list(c)[:3], c["m_bF"], c["v_LOy"]
    (['case_id', 'chunk', 'method'], ('f', 'kg'), ('f', 'm/s'))
    """
    from .grid import UNITS

    out = dict(ID_COLUMNS)
    for n in robot_axes:
        out[n] = ("f", UNITS[n])
    out.update(metric_columns())
    return out


def schema(robot_axes: Sequence[str], metadata: Optional[Mapping[str, Any]] = None):
    """The pyarrow schema of a sweep's rows (units in each field's metadata).

    Parameters
    ----------
    robot_axes : sequence of str
        The grid's robot-parameter axes.
    metadata : mapping, optional
        The manifest, stored as JSON under the schema's ``flexspine.sweep`` key (with the
        units under ``flexspine.units``).

    Returns
    -------
    pyarrow.Schema
        One field per column of ``columns(robot_axes)``.

    Examples
    --------
    >>> sch = schema([], {"fingerprint": "abc"})
    >>> sch.field("speed").metadata, sorted(sch.metadata)
    ({b'unit': b'm/s'}, [b'flexspine.sweep', b'flexspine.units'])
    """
    pa = require("pyarrow", "sweep", user="flexspine.sweep")

    types = {"f": pa.float64(), "i": pa.int64(), "s": pa.string(), "b": pa.bool_()}
    fields = [pa.field(n, types[t], metadata={"unit": u} if u else None) for n, (t, u) in columns(robot_axes).items()]
    meta = None
    if metadata is not None:
        meta = {b"flexspine.sweep": json.dumps(metadata, sort_keys=True).encode(),
                b"flexspine.units": json.dumps({n: u for n, (_, u) in columns(robot_axes).items() if u}).encode()}
    return pa.schema(fields, metadata=meta)


def part_path(folder: str, chunk: int) -> str:
    """Path of chunk ``chunk``'s part file in ``folder``.

    Parameters
    ----------
    folder : str
        The sweep folder.
    chunk : int
        Chunk number, >= 0.

    Returns
    -------
    str

    Examples
    --------
    >>> part_path("sweep", 3)
    'sweep/part-00003.parquet'
    """
    return os.path.join(folder, f"part-{chunk:05d}.parquet")


def to_table(rows: Any, sch):
    """A chunk's rows (dict of columns, or a pyarrow Table of the same fields) as a Table of schema ``sch``.

    Parameters
    ----------
    rows : dict of str to list, or pyarrow.Table
        Every field of ``sch`` (extra columns are left out).
    sch : pyarrow.Schema
        From :func:`schema`.

    Returns
    -------
    pyarrow.Table

    Examples
    --------
    >>> sch = schema([])
    >>> rows = {f.name: [None] for f in sch}          # one row; the metrics missing
    >>> rows.update(case_id=[0], chunk=[0], method=["paper"], speed=[2.5])
    >>> t = to_table(rows, sch)
    >>> t.num_rows, t.column("speed").to_pylist(), t.schema == sch
    (1, [2.5], True)
    """
    pa = require("pyarrow", "sweep", user="flexspine.sweep")

    if isinstance(rows, pa.Table):
        return rows.select([f.name for f in sch]).cast(sch)
    return pa.Table.from_pydict({f.name: rows[f.name] for f in sch}, schema=sch)


def write_part(folder: str, chunk: int, rows: Any, sch) -> str:
    """Write one chunk's rows (dict of columns or pyarrow Table) atomically: temporary file, then rename.

    Parameters
    ----------
    folder : str
        The sweep folder (existing).
    chunk : int
        Chunk number.
    rows : dict of str to list, or pyarrow.Table
        As for ``to_table``.
    sch : pyarrow.Schema
        From :func:`schema`.

    Returns
    -------
    str
        The part file's path (:func:`part_path`), zstd-compressed Parquet.

    Examples
    --------
    >>> sch = schema([])
    >>> rows = {f.name: [None] for f in sch}          # one row; the metrics missing
    >>> rows.update(case_id=[0], chunk=[0], method=["paper"], speed=[2.5])
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     print(os.path.basename(write_part(d, 3, rows, sch)), finished_chunks(d))
    part-00003.parquet {3}
    """
    pq = require("pyarrow.parquet", "sweep", user="flexspine.sweep")

    from flexspine._atomic import atomic_write_file

    table = to_table(rows, sch)
    dest = part_path(folder, chunk)
    with atomic_write_file(dest) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return dest


def finished_chunks(folder: str) -> Set[int]:
    """Chunk numbers whose part file exists in ``folder``.

    Parameters
    ----------
    folder : str
        The sweep folder (a missing folder has none).

    Returns
    -------
    set of int

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     for name in ("part-00000.parquet", "part-00002.parquet", "notes.txt"):
    ...         _ = open(os.path.join(d, name), "w").close()
    ...     print(sorted(finished_chunks(d)))
    [0, 2]
    """
    if not os.path.isdir(folder):
        return set()
    return {int(m.group(1)) for m in (_PART.match(f) for f in os.listdir(folder)) if m}


def check_folder(path: Any, option: Optional[str] = None) -> str:
    """Check that a sweep can write its folder ``path``, before any work; creates nothing that stays.

    A file (``/dev/null``, a FIFO, a regular file) is not a folder; an existing folder or
    the nearest existing parent of a new one must take a new entry, which is tried (a
    temporary entry made and removed at once), since access bits do not tell (``/proc``,
    read-only mounts, root).  Whether an existing folder holds this sweep, another one or
    other files is :func:`open_manifest`'s question.

    Parameters
    ----------
    path : str or path-like
        The output folder (it need not exist; missing parents are allowed).
    option : str, optional
        The command-line option that gave ``path`` (``"--out"``): the message starts with it.

    Returns
    -------
    str
        The absolute folder.

    Raises
    ------
    StoreError
        For an empty path, a path with a NUL, an existing entry that is not a folder, or a
        folder (or parent) that cannot take new entries.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     print(check_folder(os.path.join(d, "new", "sweep")) == os.path.join(d, "new", "sweep"))
    True
    >>> check_folder("/dev/null", "--out")
    Traceback (most recent call last):
    ...
    flexspine.sweep.store.StoreError: --out: '/dev/null' exists and is not a folder
    """
    lead = f"{option}: " if option else ""
    if not isinstance(path, (str, os.PathLike)) or not os.fspath(path).strip():
        raise StoreError(f"{lead}the output folder must be a non-empty path, got {path!r}")
    text = os.fspath(path)
    if "\0" in text:
        raise StoreError(f"{lead}{text!r} holds a NUL character")
    full = os.path.abspath(os.path.expanduser(text))
    if os.path.lexists(full) and not os.path.isdir(full):
        raise StoreError(f"{lead}{text!r} exists and is not a folder")
    where = full
    while not os.path.lexists(where):
        up = os.path.dirname(where)
        if up == where:
            break
        where = up
    if not os.path.isdir(where):
        raise StoreError(f"{lead}{text!r} cannot be created: {where!r} is not a folder")
    import tempfile

    try:
        probe = tempfile.mkdtemp(prefix=".flexspine-probe-", dir=where)
        os.rmdir(probe)
    except OSError as err:
        raise StoreError(f"{lead}{text!r} cannot be written: {err.strerror or err} in {where!r}") from None
    return full


class Manifest(dict):
    """The ``_sweep.json`` content: grid, settings, version, commit, fingerprint, chunking."""


def open_manifest(folder: str, manifest: Mapping[str, Any], *, overwrite: bool = False) -> Tuple[str, Set[int]]:
    """Prepare ``folder`` for the sweep described by ``manifest``; return (folder, finished chunks).

    A new or empty folder gets the manifest.  A folder of the same sweep (same
    fingerprint and version) keeps its finished parts (resume).  Any other content raises
    StoreError unless ``overwrite``, which deletes the old parts and manifest first.

    Parameters
    ----------
    folder : str
        The sweep folder (created if missing).
    manifest : mapping
        JSON-ready; at least ``fingerprint`` and ``flexspine_version``.
    overwrite : bool
        Replace another sweep or foreign content instead of refusing.

    Returns
    -------
    tuple of (str, set of int)
        The absolute folder and the chunks already finished there.

    Raises
    ------
    StoreError
        If the folder holds another sweep (other fingerprint or version) or other files,
        and ``overwrite`` is False.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     m = {"fingerprint": "abc", "flexspine_version": "0.1.0"}
    ...     folder, done = open_manifest(os.path.join(d, "sweep"), m)
    ...     print(done, open_manifest(folder, m)[1], read_manifest(folder)["fingerprint"])
    ...     open_manifest(folder, dict(m, fingerprint="xyz"))
    Traceback (most recent call last):
    ...
    flexspine.sweep.store.StoreError: ... holds another sweep (the grid, methods or settings differ); ...
    """
    folder = os.path.abspath(os.path.expanduser(folder))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as err:
        raise StoreError(f"{folder} cannot be created: {err.strerror or err}") from None
    path = os.path.join(folder, MANIFEST)
    existing = [f for f in os.listdir(folder) if not f.startswith(".")]
    if os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)
        same = (old.get("fingerprint") == manifest["fingerprint"]
                and old.get("flexspine_version") == manifest["flexspine_version"])
        if same and not overwrite:
            return folder, finished_chunks(folder)
        if not overwrite:
            why = ("the grid, methods or settings differ" if old.get("fingerprint") != manifest["fingerprint"]
                   else f"it was written by flexspine {old.get('flexspine_version')}, this is "
                        f"{manifest['flexspine_version']}")
            raise StoreError(f"{folder} holds another sweep ({why}); refusing to mix results: "
                             f"use another --out or --overwrite to replace it")
    elif existing and not overwrite:
        raise StoreError(f"{folder} is not empty and holds no sweep ({MANIFEST} missing); "
                         f"use an empty folder or --overwrite")
    from flexspine._atomic import TMP_TAG, atomic_write_file

    if overwrite:
        for f in os.listdir(folder):
            if _PART.match(f) or f == MANIFEST or TMP_TAG in f:
                os.unlink(os.path.join(folder, f))
    with atomic_write_file(path) as tmp:
        with open(tmp, "w") as fh:
            json.dump(dict(manifest), fh, indent=1, sort_keys=True)
    return folder, set()


def read_manifest(folder: str) -> Dict[str, Any]:
    """The manifest of a sweep folder; StoreError if there is none.

    Parameters
    ----------
    folder : str
        The sweep folder.

    Returns
    -------
    dict
        The content of its ``_sweep.json``.

    Raises
    ------
    StoreError
        If the folder has no manifest.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     read_manifest(d)
    Traceback (most recent call last):
    ...
    flexspine.sweep.store.StoreError: ... is not a sweep folder (_sweep.json missing)
    """
    path = os.path.join(os.path.abspath(os.path.expanduser(folder)), MANIFEST)
    if not os.path.isfile(path):
        raise StoreError(f"{folder} is not a sweep folder ({MANIFEST} missing)")
    with open(path) as fh:
        return json.load(fh)
