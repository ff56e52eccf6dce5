"""Design-space sweeps of the take-off and flight (``flexspine sweep``), on Dask.

``flexspine.sweep(grid, methods=("paper", "full"), out="sweep/", client=None)`` runs every
case of a grid (:class:`Grid`: the cartesian product of named axes, or a table) by each
method, in chunks (one batched Rust simulation each) on a Dask cluster or a process pool,
into a resumable Parquet folder, and returns a :class:`SweepResult` whose ``to_pandas()``
has one row per case and method.  ``flexspine.plot_sweep`` draws maps of it.

Modules: ``grid`` (axes, checks), ``methods`` (the method registry), ``engine`` (one
chunk), ``store`` (the Parquet folder), ``runner`` (backends, progress, resume),
``plot`` (maps).  The module itself is callable: ``flexspine.sweep(...)`` is
:func:`flexspine.sweep.runner.sweep`.
"""

from __future__ import annotations

import sys
import types

from .grid import AXES, Grid, GridError
from .methods import METHODS, Method, register
from .runner import SweepResult, open_sweep, sweep
from .store import METRICS, StoreError

__all__ = ["sweep", "Grid", "GridError", "SweepResult", "open_sweep", "StoreError", "METHODS", "Method", "register",
           "METRICS", "AXES"]


class _CallableModule(types.ModuleType):
    """``flexspine.sweep`` is both this package and the function :func:`sweep`."""

    def __call__(self, *args, **kwargs):
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
