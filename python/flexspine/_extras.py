"""The optional dependencies: which extra of the package brings which module.

``pip install flexspine`` brings numpy alone (and tomli before Python 3.11): the core,
:class:`flexspine.Robot`, the paper's method and the consistent take-off need nothing
more. Figures and animations need the ``plot`` extra (matplotlib, Pillow), sweeps the
``sweep`` extra (Dask with distributed, pyarrow, pandas); ``all`` is both. Every import
of those modules is made where they are used, through :func:`require`, so that a missing
one is reported once, naming the extra that brings it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: The extra of ``pyproject.toml`` that brings each optional top-level module.
EXTRAS = {
    "matplotlib": "plot",
    "PIL": "plot",
    "dask": "sweep",
    "distributed": "sweep",
    "pyarrow": "sweep",
    "pandas": "sweep",
    "casadi": "optimize",
}

#: The distribution name pip installs, where it differs from the module's.
_DISTRIBUTIONS = {"PIL": "Pillow", "distributed": "dask[distributed]"}


def require(module: str, extra: str | None = None, *, user: str = "flexspine") -> ModuleType:
    """Import ``module`` (a dotted name), or raise an ImportError naming the extra that brings it.

    Parameters
    ----------
    module : str
        The module to import, e.g. ``"matplotlib"`` or ``"pyarrow.parquet"``.
    extra : str, optional
        The extra of flexspine that installs it (``"plot"``, ``"sweep"``); default: the
        entry of :data:`EXTRAS` for the module's top-level package.
    user : str
        What needs it, for the message (a module or command name).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    ImportError
        If the module is not installed: ``"flexspine.plots needs matplotlib: pip install
        'flexspine[plot]'"`` (the original error chained).
    """
    try:
        return importlib.import_module(module)
    except ImportError as err:
        top = module.split(".")[0]
        missing = getattr(err, "name", None) or top
        if missing.split(".")[0] != top and missing.split(".")[0] not in EXTRAS:
            raise      # the module is there but fails to import for another reason
        which = extra or EXTRAS.get(top) or EXTRAS.get(missing.split(".")[0]) or "all"
        name = _DISTRIBUTIONS.get(missing.split(".")[0], missing.split(".")[0])
        raise ImportError(f"{user} needs {name}: pip install 'flexspine[{which}]'", name=missing) from err
