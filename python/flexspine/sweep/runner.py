"""``flexspine.sweep``: run a grid of cases on Dask (or a process pool) into a Parquet folder.

The grid is cut into chunks of ``chunk_size`` consecutive cases; each chunk is one task
(:func:`flexspine.sweep.engine.run_chunk`).  Every finished chunk is one Parquet part
(``store.write_part``: temporary name, then rename), written by the worker that ran it
when the workers are processes of this machine (the process pool, a LocalCluster the
sweep starts) and by the client otherwise (a given ``client`` or ``scheduler``: its
workers may not see ``out``); the client shows the progress over cases with rate and
ETA.  A re-run with the same grid, methods, settings and flexspine version skips the
chunks already written.

Backends: ``"dask"`` (default) uses ``client`` if given, else connects to ``scheduler``
(``tcp://host:8786``), else starts a ``distributed.LocalCluster`` with one single-threaded
worker process per core.  ``"processes"`` uses ``concurrent.futures.ProcessPoolExecutor``.
Both run the same task function, so their rows are identical.  A chunk whose worker
dies is run again (Dask: by the scheduler; processes: on a new pool), up to
``MAX_ATTEMPTS`` times; after that its cases are written as ``status = "failed"`` rows.
The workers of the process pool end with the process that started them, even when it is
killed (``SIGKILL``): see ``_worker_init``; a LocalCluster's nannies do the same for
Dask's workers.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, TextIO, Tuple, Union

from .._progress import CaseProgress
from .._extras import require
from .engine import SweepSettings, run_chunk
from .grid import RIGID_INDEPENDENT, Grid, GridError
from .methods import METHODS
from .store import (MANIFEST, check_folder, columns, finished_chunks, open_manifest, part_path,
                    read_manifest, schema, to_table, write_part)

__all__ = ["sweep", "SweepResult", "open_sweep", "SweepProgress", "DEFAULT_CHUNK_SIZE", "MAX_ATTEMPTS", "BACKENDS"]

DEFAULT_CHUNK_SIZE = 256
#: Longest axis written out in every part file's metadata (a longer one is summarised there;
#: ``_sweep.json`` has all its values).
PART_AXIS_VALUES = 1000
#: What the manifest (``rigid_trunk``) says of the rigid trunk's rows.
RIGID_NOTE = {"phi_s0": 0.0, "independent_of": list(RIGID_INDEPENDENT),
              "rows": "one per value of the other axes, computed once; k_s_spec 'none', k_s and k_s_factor NaN, "
                      "spine 'locked' (the locked spine, phi_S = 0, has no spring energy)"}
MAX_ATTEMPTS = 3
BACKENDS = ("dask", "processes")
#: Environment of a worker process: one thread per worker for Rust (rayon) and BLAS.
WORKER_ENV = {"RAYON_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Environment variables removed from a worker process's environment.  MALLOC_TRIM_THRESHOLD_
#: (Dask sets it to 64 kB for its workers, and into the parent's environment when it spawns
#: them): setting it turns off glibc's dynamic mmap threshold, so that every numpy array above
#: 128 kB is a fresh mmap and its pages are faulted in and zeroed again on every use (4.4x the
#: page faults on these tasks and 4-12 % more CPU).
UNSET_IN_WORKERS = ("MALLOC_TRIM_THRESHOLD_",)
#: Dask configuration of a LocalCluster the sweep starts itself (scheduler, nannies, workers).
#: The workers' statistical profiler samples the running task's stack every 10 ms (~10 % of a
#: worker's CPU on these tasks); the event-loop ticks (20 ms), the memory monitors (100 ms) and
#: the system monitor (0.5 s) keep an idle cluster at ~3 % of a core in the client process and
#: ~1.5 % in each worker, ~1 % and ~0.4 % at the intervals below.  The sweep shows its own
#: progress and needs none of these samples.
WORKER_DASK_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                      "distributed.worker.memory.monitor-interval": "1s",
                      "distributed.admin.system-monitor.interval": "5s",
                      **{f"distributed.nanny.pre-spawn-environ.{k}": None for k in UNSET_IN_WORKERS}}


@contextlib.contextmanager
def _spawn_environ() -> Iterator[None]:
    """``os.environ`` for spawning worker processes: WORKER_ENV set, UNSET_IN_WORKERS removed.

    The worker processes inherit it at spawn, before they import numpy (OpenBLAS) or start
    rayon; the previous environment is restored afterwards.
    """
    keys = list(WORKER_ENV) + list(UNSET_IN_WORKERS)
    saved = {k: os.environ.get(k) for k in keys}
    os.environ.update(WORKER_ENV)
    for k in UNSET_IN_WORKERS:
        os.environ.pop(k, None)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: The sweep's progress over cases (the package's one bar, ``flexspine._progress``).
SweepProgress = CaseProgress


class SweepResult:
    """Handle on a sweep folder: ``.to_pandas()``, ``.to_dask()``, ``.manifest``, ``.files``.

    Examples
    --------
    >>> import tempfile, flexspine
    >>> out = tempfile.mkdtemp()
    >>> res = flexspine.sweep(flexspine.sweep_grid(speed=[3.5], phi_s0=[-25]), out=out,
    ...                       backend="processes", workers=1, progress=False)
    >>> df = res.to_pandas()
    >>> list(df["method"]), list(df["status"])
    (['paper', 'full'], ['ok', 'ok'])
    """

    def __init__(self, folder: str, timings: Optional[Dict[str, float]] = None) -> None:
        self.folder = os.path.abspath(folder)
        self.manifest = read_manifest(self.folder)
        self.timings = dict(timings or {})

    @property
    def files(self) -> List[str]:
        return [part_path(self.folder, k) for k in sorted(finished_chunks(self.folder))]

    @property
    def complete(self) -> bool:
        return len(finished_chunks(self.folder)) == int(self.manifest["n_chunks"])

    def to_pandas(self, columns: Optional[Sequence[str]] = None):
        """All rows as a pandas DataFrame, sorted by case and method order (one row per case and method).

        Parameters
        ----------
        columns : sequence of str, optional
            Read only these columns (default: all; see ``flexspine.sweep.store.columns``).

        Returns
        -------
        pandas.DataFrame
            The rows of the finished chunks (empty if none), units as in METRICS.

        Examples
        --------
        >>> import tempfile, flexspine
        >>> with tempfile.TemporaryDirectory() as d:
        ...     res = flexspine.sweep({"speed": [3.5], "phi_s0": [-25]}, methods=["paper", "full"], out=d,
        ...                           backend="processes", workers=1, progress=False)
        ...     df = res.to_pandas(columns=["case_id", "method", "status"])
        >>> df.values.tolist()
        [[0, 'paper', 'ok'], [0, 'full', 'ok']]
        """
        pd = require("pandas", "sweep", user="flexspine.sweep")
        pq = require("pyarrow.parquet", "sweep", user="flexspine.sweep")

        files = self.files
        if not files:
            return pd.DataFrame(columns=list(columns) if columns else None)
        table = pq.ParquetDataset(files).read(columns=list(columns) if columns else None)
        df = table.to_pandas()
        if "case_id" in df.columns and "method" in df.columns:
            order = {m: i for i, m in enumerate(self.manifest["settings"]["methods"])}
            df = df.assign(_m=df["method"].map(order)).sort_values(["case_id", "_m"], kind="stable")
            df = df.drop(columns="_m").reset_index(drop=True)
        return df

    def to_dask(self):
        """The rows as a lazy ``dask.dataframe`` (one partition per part file).

        Returns
        -------
        dask.dataframe.DataFrame

        Examples
        --------
        >>> import tempfile, flexspine
        >>> with tempfile.TemporaryDirectory() as d:
        ...     res = flexspine.sweep({"speed": [3.5], "phi_s0": [-25]}, methods=["paper"], out=d,
        ...                           backend="processes", workers=1, progress=False)
        ...     ddf = res.to_dask()
        ...     print(ddf.npartitions, len(ddf))
        1 1
        """
        dd = require("dask.dataframe", "sweep", user="flexspine.sweep")

        return dd.read_parquet(self.files)

    def __repr__(self) -> str:
        return (f"SweepResult({self.folder!r}: {self.manifest['n_cases']} cases, "
                f"{len(finished_chunks(self.folder))}/{self.manifest['n_chunks']} chunks)")


def open_sweep(folder: str) -> SweepResult:
    """The :class:`SweepResult` of an existing sweep folder.

    Parameters
    ----------
    folder : str
        A folder written by :func:`sweep` (complete or not).

    Returns
    -------
    SweepResult

    Raises
    ------
    flexspine.sweep.store.StoreError
        If the folder holds no sweep manifest.

    Examples
    --------
    >>> import tempfile, flexspine
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = flexspine.sweep({"speed": [3.5], "phi_s0": [-25]}, methods=["paper"], out=d,
    ...                         backend="processes", workers=1, progress=False)
    ...     res = open_sweep(d)
    ...     print(res.complete, res.manifest["n_cases"])
    True 1
    """
    return SweepResult(folder)


def _git_commit() -> Optional[str]:
    from flexspine._provenance import provenance

    return provenance()["commit"]


def _task(chunk: int, rows: List[Dict[str, Any]], settings: SweepSettings, robot_axes: Tuple[str, ...],
          write_to: Optional[Tuple[str, Any]] = None):
    """Run one chunk; write its part file here (``write_to = (folder, schema)``) or return its rows."""
    cols = run_chunk(chunk, rows, settings, robot_axes)
    if write_to is not None:
        # a worker on this machine writes the part itself (atomic rename): the client only counts
        write_part(write_to[0], chunk, cols, write_to[1])
        return chunk, None
    # an Arrow table travels between processes as a few buffers, not as many Python objects
    return chunk, to_table(cols, schema(robot_axes))


def _grid_task(chunk: int, job: Tuple[Grid, int, SweepSettings, Tuple[str, ...], Optional[Tuple[str, Any]]]):
    """:func:`_task` of chunk ``chunk`` of ``job = (grid, chunk_size, settings, robot_axes, write_to)``."""
    grid, size, settings, robot_axes, write_to = job
    return _task(chunk, grid.rows(chunk * size, (chunk + 1) * size), settings, robot_axes, write_to)


def _failed_rows(chunk: int, rows: Sequence[Mapping[str, Any]], settings: SweepSettings,
                 robot_axes: Sequence[str], reason: str) -> Dict[str, List[Any]]:
    from .engine import _append, _empty_columns

    cols = _empty_columns(robot_axes)
    for row in rows:
        for m in settings.methods:
            _append(cols, chunk, row, m, "failed", reason, {}, {}, robot_axes)
    return cols


#: Seconds between two checks of a pool worker that the sweep's process still runs.
PARENT_POLL = 0.5


def _worker_init(parent: int) -> None:
    """Initializer of a pool worker: the worker environment, and death with the sweep's process.

    On Linux the kernel sends the worker ``SIGKILL`` when the process that started it ends
    (``prctl(PR_SET_PDEATHSIG)``), however it ends (``SIGKILL`` included).  Everywhere a
    daemon thread also checks every PARENT_POLL s that the worker's parent is still
    ``parent`` and ends the worker when it is not (the parent died and the worker was
    handed to another process).  With the workers gone, multiprocessing's resource
    tracker reads the end of its pipe and exits too.
    """
    os.environ.update(WORKER_ENV)
    _die_with_parent(parent)


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)            # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):                          # no prctl: the watchdog alone
            pass
    if os.getppid() != parent:                                     # the parent died before the prctl
        os._exit(1)
    import threading

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="flexspine-parent-watch", daemon=True).start()


def sweep(grid: Union[Grid, Mapping[str, Any], Any], methods: Sequence[str] = ("paper", "full"), out: str = "sweep",
          client: Any = None, *, scheduler: Optional[str] = None, backend: str = "dask",
          workers: Optional[int] = None, chunk_size: int = DEFAULT_CHUNK_SIZE, overwrite: bool = False,
          robot: Optional[Mapping[str, float]] = None, flight: str = "closed_form", progress: bool = True,
          stream: Optional[TextIO] = None, max_chunks: Optional[int] = None,
          max_cases: Optional[int] = None) -> SweepResult:
    """Run every case of ``grid`` by each of ``methods`` into the Parquet folder ``out``.

    Parameters
    ----------
    grid : Grid, dict of axes, pandas DataFrame, or CSV / Parquet path
        The cases (see :mod:`flexspine.sweep.grid` for axes and units).  A dict is the
        cartesian product of its axes; a table is taken row by row.
    methods : sequence of str
        Names in :data:`flexspine.sweep.methods.METHODS` ("paper", "full", ...).
    out : str
        Output folder (created; see :mod:`flexspine.sweep.store`).
    client : distributed.Client, optional
        Run on this Dask client (``backend="dask"``).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``) to connect to when no client.
    backend : "dask" or "processes"
        A Dask cluster (the client, the scheduler, or a LocalCluster started for the
        run) or a pool of spawned processes.
    workers : int, optional
        Worker processes of the LocalCluster / process pool (default: CPU count).
    chunk_size : int
        Cases per task and per Parquet part (part of the sweep's identity: a resume must
        use the same value).
    overwrite : bool
        Replace a folder that holds another sweep (otherwise StoreError).
    robot : dict, optional
        Base robot parameters (BQR3 by default); the grid's robot axes override them.
    flight : "closed_form" or "rk4"
        The locked robot's flight: exact rigid-body motion, or the RK4 simulation.
    progress : bool
        Show a progress bar (cases, rate, ETA) on ``stream``.
    stream : file-like, optional
        Where the progress bar goes (default ``sys.stderr``).
    max_chunks : int, optional
        Stop after this many newly written chunks (the rest stays for a resume).
    max_cases : int, optional
        Most cases of a grid built here from a dict or a table (default
        :data:`flexspine.sweep.grid.MAX_CASES`; a :class:`Grid` was checked when built).

    Returns
    -------
    SweepResult

    Raises
    ------
    GridError
        A bad grid or option, or more cases than ``max_cases`` (before any work).
    StoreError
        ``out`` holds another sweep and ``overwrite`` is False.

    Examples
    --------
    >>> import tempfile, flexspine
    >>> res = flexspine.sweep({"speed": [2.5, 3.5], "phi_s0": [0, -25]}, out=tempfile.mkdtemp(),
    ...                       backend="processes", workers=1, progress=False)
    >>> len(res.to_pandas())
    8
    """
    from flexspine import __version__
    from flexspine.paper.fullmodel import FLIGHT_METHODS

    t_start = time.perf_counter()
    if not isinstance(grid, Grid):
        grid = (Grid(grid, max_cases=max_cases) if isinstance(grid, Mapping)
                else Grid.from_table(grid, max_cases=max_cases))
    methods = tuple(methods)
    if not methods:
        raise GridError("methods: give at least one method")
    for m in methods:
        if m not in METHODS:
            raise GridError(f"methods: unknown method {m!r}; valid: {', '.join(METHODS)}")
    if len(set(methods)) != len(methods):
        raise GridError(f"methods: {list(methods)} names a method twice")
    if backend not in BACKENDS:
        raise GridError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if flight not in FLIGHT_METHODS:
        raise GridError(f"flight must be one of {FLIGHT_METHODS}, got {flight!r}")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise GridError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 1024):
        raise GridError(f"workers must be an integer in 1..1024, got {workers!r}")
    base_robot: Dict[str, float] = {}
    if robot:
        from flexspine import Robot

        Robot.bqr3(**dict(robot))            # checks names and values now
        base_robot = {k: float(v) for k, v in dict(robot).items()}
    settings = SweepSettings(methods=methods, robot=tuple(sorted(base_robot.items())), flight=flight)
    robot_axes = grid.robot_axes
    n = len(grid)
    n_chunks = (n + chunk_size - 1) // chunk_size
    # "rows": the case layout (the rigid trunk once, not once per k_s and spine value); "columns": the
    # row schema (a folder whose parts lack a column, e.g. the feasibility verdict, is not resumed into)
    ident = {"grid": grid.fingerprint(), "settings": settings.as_dict(), "chunk_size": chunk_size,
             "rows": "rigid-once", "columns": list(columns(robot_axes))}
    fingerprint = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()
    desc = grid.describe()
    manifest = {"fingerprint": fingerprint, "flexspine_version": __version__, "commit": _git_commit(),
                "grid": desc, "grid_fingerprint": grid.fingerprint(), "settings": settings.as_dict(),
                "chunk_size": chunk_size, "n_cases": n, "n_chunks": n_chunks,
                "units": {k: u for k, (_, u) in columns(robot_axes).items() if u},
                "rigid_trunk": RIGID_NOTE}
    folder = check_folder(out)
    folder, done = open_manifest(folder, manifest, overwrite=overwrite)
    part_meta = dict(manifest)       # in every part's metadata: long value lists only in _sweep.json
    if desc["kind"] == "table":
        part_meta["grid"] = {"kind": "table", "n_rows": n, "columns": desc["columns"]}
    elif any(len(v) > PART_AXIS_VALUES for v in desc["axes"].values()):
        part_meta["grid"] = {"kind": "product", "axes": {
            k: v if len(v) <= PART_AXIS_VALUES else {"n_values": len(v), "first": v[0], "last": v[-1],
                                                     "values": f"in {MANIFEST}"}
            for k, v in desc["axes"].items()}}
    sch = schema(robot_axes, part_meta)

    todo = [k for k in range(n_chunks) if k not in done]
    if max_chunks is not None:
        todo = todo[:max(0, int(max_chunks))]
    done_cases = sum(min(chunk_size, n - k * chunk_size) for k in done)
    bar = SweepProgress(n, done_cases, stream=stream, enabled=progress)
    if progress:
        bar.update(0)

    def rows_of(k: int) -> List[Dict[str, Any]]:
        return grid.rows(k * chunk_size, (k + 1) * chunk_size)

    def finish(k: int, cols: Optional[Any]) -> None:
        if cols is not None:              # rows returned by the task (else its worker wrote the part)
            write_part(folder, k, cols, sch)
        bar.update(min(chunk_size, n - k * chunk_size))

    t_run = time.perf_counter()
    if todo:
        if backend == "processes":
            _run_processes(todo, rows_of, settings, robot_axes, workers, finish, (folder, sch))
        else:
            _run_dask(todo, rows_of, settings, robot_axes, workers, finish, client, scheduler, (folder, sch),
                      grid=grid, chunk_size=chunk_size)
    t_end = time.perf_counter()
    return SweepResult(folder, timings={"run": t_end - t_run, "total": t_end - t_start,
                                        "cases_run": sum(min(chunk_size, n - k * chunk_size) for k in todo)})


def _run_processes(todo: List[int], rows_of: Callable[[int], List[Dict[str, Any]]], settings: SweepSettings,
                   robot_axes: Tuple[str, ...], workers: Optional[int], finish: Callable[[int, Any], None],
                   write_to: Optional[Tuple[str, Any]] = None) -> None:
    import multiprocessing as mp

    n_workers = workers or os.cpu_count() or 1
    attempts: Dict[int, int] = {k: 0 for k in todo}
    pending = list(todo)
    ctx = mp.get_context("spawn")
    with _spawn_environ():              # the pool (and a rebuilt one) spawns its workers in here
        _pool_rounds(pending, attempts, n_workers, ctx, rows_of, settings, robot_axes, finish, write_to)


def _pool_rounds(pending: List[int], attempts: Dict[int, int], n_workers: int, ctx: Any,
                 rows_of: Callable[[int], List[Dict[str, Any]]], settings: SweepSettings,
                 robot_axes: Tuple[str, ...], finish: Callable[[int, Any], None],
                 write_to: Optional[Tuple[str, Any]] = None) -> None:
    while pending:
        # after a worker died, the chunks that were running are run one at a time, so that a
        # chunk that kills its worker again is the one blamed (and the others are not)
        suspects = [k for k in pending if attempts[k] > 0]
        batch, size = (suspects[:1], 1) if suspects else (list(pending), n_workers)
        pool = ProcessPoolExecutor(max_workers=size, mp_context=ctx, initializer=_worker_init,
                                   initargs=(os.getpid(),))
        try:
            queue = list(batch)
            running: Dict[Any, int] = {}
            broken = False
            while (queue or running) and not broken:
                while queue and len(running) < 2 * size:           # a bounded window keeps memory flat
                    k = queue.pop(0)
                    running[pool.submit(_task, k, rows_of(k), settings, robot_axes, write_to)] = k
                finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in finished:
                    k = running.pop(fut)
                    try:
                        _, cols = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        attempts[k] += 1
                        continue
                    finish(k, cols)
                    pending.remove(k)
            if broken:
                for fut, k in running.items():
                    fut.cancel()
                    attempts[k] += 1
        except BaseException:          # interrupted or terminated: queued chunks are not started
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        for k in list(pending):
            if attempts[k] >= MAX_ATTEMPTS:
                finish(k, _failed_rows(k, rows_of(k), settings, robot_axes,
                                       f"worker process died {attempts[k]} times running this chunk"))
                pending.remove(k)


def _run_dask(todo: List[int], rows_of: Callable[[int], List[Dict[str, Any]]], settings: SweepSettings,
              robot_axes: Tuple[str, ...], workers: Optional[int], finish: Callable[[int, Any], None],
              client: Any, scheduler: Optional[str], write_to: Optional[Tuple[str, Any]] = None, *,
              grid: Grid, chunk_size: int) -> None:
    require("distributed", "sweep", user="flexspine.sweep")
    from distributed import Client, LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    own: List[Any] = []
    local = client is None and not scheduler       # a LocalCluster of our own: its workers share our disk
    if client is None:
        if scheduler:
            client = Client(scheduler)
        else:
            import dask

            # the scheduler and the nannies read WORKER_DASK_CONFIG when they start; the nannies
            # hand it to their workers
            with dask.config.set(WORKER_DASK_CONFIG), _spawn_environ():
                cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=":0", env=dict(WORKER_ENV),
                                       silence_logs=40)
                own.append(cluster)
                client = Client(cluster)
        own.insert(0, client)
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        window = 3 * n_workers
        queue = list(todo)
        futures = as_completed()
        keys: Dict[str, int] = {}

        # what every task shares goes to the workers once; a task is then (chunk, job): the scheduler
        # keeps memory for the arguments of every task it has seen (~200 kB for 256 rows), which made
        # the client grow with the number of chunks
        job = client.scatter((grid, chunk_size, settings, robot_axes, write_to if local else None), broadcast=True,
                             hash=False)

        def submit(k: int) -> None:
            fut = client.submit(_grid_task, k, job, pure=False,
                                key=f"flexspine-chunk-{k}-{os.getpid()}-{time.monotonic_ns()}")
            keys[fut.key] = k
            futures.add(fut)

        for _ in range(min(window, len(queue))):
            submit(queue.pop(0))
        for fut in futures:
            k = keys.pop(fut.key)
            try:
                _, cols = fut.result()
            except KilledWorker as err:
                cols = _failed_rows(k, rows_of(k), settings, robot_axes, f"worker died running this chunk: {err}")
            finish(k, cols)
            fut.release()
            if queue:
                submit(queue.pop(0))
    finally:
        for obj in own:
            obj.close()
