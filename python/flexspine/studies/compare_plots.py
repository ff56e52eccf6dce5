"""Figures of the equal-limits study (``flexspine compare-spines``, docs/compare-spines.md).

* :func:`design_bands` -- per problem, design and speed: the mean of the ``ok`` rows over robots
  and its 95 % percentile-bootstrap interval (the numbers the band figures draw).
* :func:`fig_cot_vs_speed` -- the least cost of transport of a periodic stride against speed,
  one band per design over robots, with each robot's value as a dot; beside it the paired
  relative difference of each flexible design against the rigid trunk.
* :func:`fig_optimal_k_s` -- the passive spine's optimal k_s against speed (stride; the take-off
  where its k_s was free), each robot a dot, the median a line.
* :func:`fig_takeoff_flight_distance` -- the take-off's longest flight per design against speed.
* :func:`fig_paired_differences` -- each robot's relative take-off difference to its rigid trunk.
* :func:`fig_top_speed` -- the highest stride speed the limits allow, per design.
* :func:`save_compare_figures` -- the figures the table has data for, as PNG into a folder
  (each file replaced whole or not at all).

Only rows that are ``ok`` (converged, re-simulated, feasible) are drawn; a design with no
``ok`` row at a speed has no point there, and the title or legend says how many rows were
left out. The object-oriented matplotlib API only (a Figure with its own Agg canvas), as in
:mod:`flexspine.plots`; every ``fig_*`` function returns the Figure, or None when the table
holds nothing to draw.
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional

import numpy as np

from .._extras import require

matplotlib = require("matplotlib", "plot", user="flexspine.studies.compare_plots")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

__all__ = ["design_bands", "fig_cot_vs_speed", "fig_optimal_k_s", "fig_takeoff_flight_distance",
           "fig_paired_differences", "fig_top_speed", "save_compare_figures", "COMPARE_FIGURE_FILES", "COLOURS"]

#: Files written by :func:`save_compare_figures`.
COMPARE_FIGURE_FILES = {"cot": "cot_vs_speed.png", "k_s": "optimal_k_s.png",
                        "takeoff": "takeoff_flight_distance.png", "differences": "paired_differences.png",
                        "top_speed": "top_speed.png"}
#: One colour per design (the rigid trunk black, as in :mod:`flexspine.plots`).
COLOURS = {"rigid": "black", "passive": "tab:blue", "actuated": "tab:red"}
_DESIGN_ORDER = ("rigid", "passive", "actuated")
_SPEED_LABEL = "speed [m/s]"


def _new(nrows: int, ncols: int, size: tuple) -> tuple:
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _ok(table: Any, problem: str) -> Any:
    if table is None or not len(table) or "problem" not in table:
        return table.iloc[0:0] if table is not None and hasattr(table, "iloc") else None
    sub = table[table["problem"] == problem]
    return sub[sub["ok"].astype(bool)]


def _designs(names: Any) -> List[str]:
    present = set(names)
    return [d for d in _DESIGN_ORDER if d in present] + sorted(present - set(_DESIGN_ORDER))


def design_bands(table: Any, problem: str = "stride", column: str = "value", *, seed: int = 0,
                 level: float = 0.95) -> Any:
    """Per design and speed, the mean of ``column`` over the robots whose row is ``ok``, and its
    percentile-bootstrap interval (:func:`flexspine.studies.compare_spines.bootstrap_mean_ci`).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table (``compare_spines``).
    problem : str
        ``"stride"`` (cost of transport), ``"takeoff"`` (flight distance) or ``"top_speed"``.
    column : str
        The column averaged (default ``value``).
    seed : int
        Seed of the bootstrap.
    level : float
        Confidence level.

    Returns
    -------
    pandas.DataFrame
        Columns ``design, speed, robots, mean, low, high, excluded`` (``excluded``: the rows of
        that design and speed that are not ok).

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "stride", "speed": 2.5, "design": "rigid", "robot_id": [0, 1],
    ...                   "ok": True, "value": [0.1, 0.2]})
    >>> b = design_bands(t)
    >>> int(b.loc[0, "robots"]), round(float(b.loc[0, "mean"]), 3), float(b.loc[0, "low"]), float(b.loc[0, "high"])
    (2, 0.15, 0.1, 0.2)
    """
    import pandas as pd

    from .compare_spines import bootstrap_mean_ci

    out: List[Dict[str, Any]] = []
    if table is None or not len(table) or "problem" not in table:
        return pd.DataFrame(out, columns=["design", "speed", "robots", "mean", "low", "high", "excluded"])
    sub = table[table["problem"] == problem]
    for design in _designs(sub["design"]):
        grp = sub[sub["design"] == design]
        for speed, at in grp.groupby("speed"):
            good = at[at["ok"].astype(bool)]
            x = good[column].to_numpy(dtype=float) if len(good) else np.zeros(0)
            x = x[np.isfinite(x)]
            m, lo, hi = bootstrap_mean_ci(x, level=level, seed=seed)
            out.append({"design": design, "speed": float(speed), "robots": int(x.size), "mean": m, "low": lo,
                        "high": hi, "excluded": int(len(at) - x.size)})
    return pd.DataFrame(out, columns=["design", "speed", "robots", "mean", "low", "high", "excluded"])


def _band_axis(ax: Any, table: Any, problem: str, column: str, seed: int, ylabel: str) -> int:
    """Draw one band per design (and each robot's dot); the count of rows left out."""
    bands = design_bands(table, problem, column, seed=seed)
    ok = _ok(table, problem)
    rng = np.random.default_rng(seed)
    designs = _designs(bands["design"])
    for j, design in enumerate(designs):
        b = bands[(bands["design"] == design) & (bands["robots"] > 0)].sort_values("speed")
        if not len(b):
            continue
        colour = COLOURS.get(design, "grey")
        n = ", ".join(str(int(k)) for k in b["robots"])
        m = b["mean"].to_numpy(dtype=float)
        # the interval as a bar at each speed too (a band over a single speed has no width); the
        # designs a hundredth of a m/s apart so that the bars do not hide one another
        x = b["speed"].to_numpy(dtype=float) + (j - (len(designs) - 1) / 2) * 0.01
        ax.plot(x, m, "o-", color=colour, label=f"{design} (robots per speed: {n})")
        ax.fill_between(x, b["low"], b["high"], color=colour, alpha=0.2, linewidth=0)
        ax.errorbar(x, m, yerr=[m - b["low"].to_numpy(dtype=float), b["high"].to_numpy(dtype=float) - m],
                    fmt="none", ecolor=colour, capsize=4, linewidth=1.0)
        pts = ok[ok["design"] == design]
        if len(pts) > len(b):
            ax.plot(pts["speed"].to_numpy(dtype=float) + rng.uniform(-0.02, 0.02, len(pts)),
                    pts[column].to_numpy(dtype=float), ".", color=colour, alpha=0.35, markersize=4)
    speeds = sorted(set(bands["speed"])) if len(bands) else []
    if len(speeds) == 1:
        ax.set_xlim(speeds[0] - 0.1, speeds[0] + 0.1)
    ax.set_xlabel(_SPEED_LABEL)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return int(bands["excluded"].sum()) if len(bands) else 0


def _not_available(table: Any, problem: str) -> List[str]:
    """Designs of ``problem`` whose every row is not ok (named in the figure's legend)."""
    sub = table[table["problem"] == problem]
    return [d for d in _designs(sub["design"]) if not sub[sub["design"] == d]["ok"].astype(bool).any()]


def _relative_axis(ax: Any, table: Any, problem: str, seed: int, ylabel: str) -> bool:
    """The paired relative difference of each flexible design to the rigid trunk, per speed
    (mean and 95 % interval over the robots where both are ok)."""
    from .compare_spines import paired_differences

    diffs = paired_differences(table, seed=seed)
    if not len(diffs):
        return False
    d = diffs[(diffs["problem"] == problem) & (diffs["pairs"] > 0)]
    if not len(d):
        return False
    designs = _designs(d["design"])
    for j, design in enumerate(designs):
        r = d[d["design"] == design].sort_values("speed")
        x = r["speed"].to_numpy(dtype=float) + (j - (len(designs) - 1) / 2) * 0.04
        m = 100 * r["mean_relative"].to_numpy(dtype=float)
        lo = 100 * r["relative_ci_low"].to_numpy(dtype=float)
        hi = 100 * r["relative_ci_high"].to_numpy(dtype=float)
        ax.errorbar(x, m, yerr=[m - lo, hi - m], fmt="o-", color=COLOURS.get(design, "grey"), capsize=3,
                    label=f"{design} (pairs: {', '.join(str(int(k)) for k in r['pairs'])})")
    ax.axhline(0.0, color="grey", linewidth=0.8)
    speeds = sorted(set(d["speed"]))
    if len(speeds) == 1:
        ax.set_xlim(speeds[0] - 0.1, speeds[0] + 0.1)
    ax.set_xlabel(_SPEED_LABEL)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return True


def fig_cot_vs_speed(table: Any, *, seed: int = 0) -> Optional[Figure]:
    """The least cost of transport against speed per design (mean over robots, 95 % bootstrap band;
    dots: each robot), and the paired relative difference to the rigid trunk.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    matplotlib.figure.Figure or None
        None without an ok stride row.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "stride", "speed": [2.5, 3.0], "design": "rigid", "robot_id": 0,
    ...                   "ok": True, "value": [0.14, 0.15]})
    >>> fig_cot_vs_speed(t).axes[0].get_ylabel()
    'least cost of transport'
    """
    ok = _ok(table, "stride")
    if ok is None or not len(ok):
        return None
    fig, axes = _new(1, 2, (11, 4))
    excluded = _band_axis(axes[0, 0], table, "stride", "value", seed, "least cost of transport")
    missing = _not_available(table, "stride")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    for design in missing:
        handles.append(axes[0, 0].plot([], [], " ")[0])
        labels.append(f"{design}: no ok stride")
    axes[0, 0].legend(handles, labels, fontsize=7)
    n = int(table["robot_id"].nunique())
    axes[0, 0].set_title(f"periodic stride, {n} robot{'s' if n > 1 else ''}: mean, 95 % bootstrap band "
                         f"({excluded} rows not ok left out)", fontsize=9)
    if not _relative_axis(axes[0, 1], table, "stride", seed, "cost of transport against the rigid trunk [%]"):
        axes[0, 1].set_axis_off()
        axes[0, 1].text(0.5, 0.5, "no flexible design paired with\nan ok rigid stride", ha="center", va="center",
                        transform=axes[0, 1].transAxes)
    else:
        axes[0, 1].set_title("paired difference (negative: cheaper than rigid)", fontsize=9)
    return fig


def fig_optimal_k_s(table: Any) -> Optional[Figure]:
    """The passive spine's optimal k_s against speed: the stride's (free k_s: filled dots; the best
    of the fixed-k_s fallback: open squares), and the take-off's where k_s was free.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.

    Returns
    -------
    matplotlib.figure.Figure or None
        None without an ok passive row.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "stride", "speed": [2.5, 3.0], "design": "passive", "robot_id": 0,
    ...                   "ok": True, "value": [0.2, 0.2], "k_s": [300.0, 900.0], "k_s_mode": "free"})
    >>> fig_optimal_k_s(t).axes[0].get_yscale()
    'log'
    """
    if table is None or not len(table) or "k_s" not in table:
        return None
    pas = table[(table["design"] == "passive") & table["ok"].astype(bool)]
    if not len(pas):
        return None
    mode = pas["k_s_mode"] if "k_s_mode" in pas else None
    fig, axes = _new(1, 1, (6, 4))
    ax = axes[0, 0]
    drawn = False
    for problem, colour in (("stride", "tab:blue"), ("takeoff", "tab:orange")):
        sub = pas[pas["problem"] == problem]
        if not len(sub):
            continue
        free = sub[mode.loc[sub.index] == "free"] if mode is not None else sub
        fixed = sub.drop(free.index)
        if problem == "takeoff" and not len(free):
            continue                  # a take-off's k_s on the grid is not an optimum of k_s
        if len(free):
            ax.semilogy(free["speed"], free["k_s"], "o", color=colour, alpha=0.6, label=f"{problem}: k_s free")
            med = free.groupby("speed")["k_s"].median()
            ax.semilogy(med.index, med.to_numpy(), "-", color=colour, linewidth=1.2)
            drawn = True
        if len(fixed):
            ax.semilogy(fixed["speed"], fixed["k_s"], "s", mfc="none", color=colour, alpha=0.6,
                        label=f"{problem}: best k_s of the grid")
            drawn = True
    if not drawn:
        return None
    ax.set_xlabel(_SPEED_LABEL)
    ax.set_ylabel("optimal passive k_s [N m/rad]")
    ax.set_title("passive spine: the least-cost k_s per robot (dots), median (line)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def fig_takeoff_flight_distance(table: Any, *, seed: int = 0) -> Optional[Figure]:
    """The take-off's longest flight from equal touch-down energy per design against the Table 5
    touch-down speed (mean over robots, 95 % bootstrap band; dots: each robot).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    matplotlib.figure.Figure or None
        None without an ok take-off row.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "takeoff", "speed": 2.5, "design": ["rigid", "actuated"], "robot_id": 0,
    ...                   "ok": True, "value": [1.0, 1.4]})
    >>> fig_takeoff_flight_distance(t).axes[0].get_ylabel()
    'longest flight distance [m]'
    """
    ok = _ok(table, "takeoff")
    if ok is None or not len(ok):
        return None
    fig, axes = _new(1, 1, (6.5, 4))
    ax = axes[0, 0]
    excluded = _band_axis(ax, table, "takeoff", "value", seed, "longest flight distance [m]")
    ax.set_xlabel("touch-down speed v_STx [m/s]")
    ax.legend(fontsize=7)
    n = int(table["robot_id"].nunique())
    ax.set_title(f"take-off from equal touch-down energy, {n} robot{'s' if n > 1 else ''}: mean, 95 % bootstrap "
                 f"band ({excluded} rows not ok left out)", fontsize=9)
    return fig


def fig_paired_differences(table: Any, *, seed: int = 0) -> Optional[Figure]:
    """Per flexible design and speed: each robot's relative flight-distance difference to its rigid
    trunk (dots), with the mean and its 95 % bootstrap interval (black).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.
    seed : int
        Seed of the jitter and the bootstrap.

    Returns
    -------
    matplotlib.figure.Figure or None
        None without an ok pair.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "takeoff", "speed": 2.5, "design": ["rigid", "actuated"], "robot_id": 0,
    ...                   "ok": True, "value": [1.0, 1.4]})
    >>> fig_paired_differences(t) is not None
    True
    """
    from .compare_spines import bootstrap_mean_ci

    if table is None or not len(table) or "problem" not in table:
        return None
    take = _ok(table, "takeoff")
    rig = take[take["design"] == "rigid"].set_index(["robot_id", "speed"])["value"]
    pts = []
    for r in take[take["design"] != "rigid"].itertuples():
        key = (r.robot_id, r.speed)
        if key in rig.index:
            pts.append((r.design, float(r.speed), float(r.value) / float(rig.loc[key]) - 1.0))
    if not pts:
        return None
    fig, axes = _new(1, 1, (6.5, 4))
    ax = axes[0, 0]
    designs = _designs({p[0] for p in pts})
    for j, design in enumerate(designs):
        for speed in sorted({p[1] for p in pts if p[0] == design}):
            rel = np.array([p[2] for p in pts if p[0] == design and p[1] == speed])
            x = speed + (j - (len(designs) - 1) / 2) * 0.25
            jitter = np.random.default_rng(seed).uniform(-0.05, 0.05, rel.size)
            ax.plot(x + jitter, 100 * rel, ".", color=COLOURS.get(design, "grey"), alpha=0.5,
                    label=design if speed == min(p[1] for p in pts if p[0] == design) else None)
            m, lo, hi = bootstrap_mean_ci(rel, seed=seed)
            ax.errorbar([x + 0.09], [100 * m], yerr=[[100 * (m - lo)], [100 * (hi - m)]], fmt="o", color="black",
                        capsize=3, markersize=4)
    ax.axhline(0.0, color="grey", linewidth=0.8)
    ax.set_xlabel("touch-down speed v_STx [m/s]")
    ax.set_ylabel("flight distance against the rigid trunk [%]")
    ax.set_title("per robot (dots); mean and 95 % bootstrap interval (black)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def fig_top_speed(table: Any, *, seed: int = 0) -> Optional[Figure]:
    """The highest average speed of a periodic stride under the limits, per design (mean over robots
    and its 95 % bootstrap interval; dots: each robot).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    matplotlib.figure.Figure or None
        None without an ok ``top_speed`` row.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "top_speed", "speed": 3.0, "design": ["rigid", "passive"], "robot_id": 0,
    ...                   "ok": True, "value": [4.1, 3.9]})
    >>> fig_top_speed(t).axes[0].get_ylabel()
    'highest stride speed [m/s]'
    """
    from .compare_spines import bootstrap_mean_ci

    ok = _ok(table, "top_speed")
    if ok is None or not len(ok):
        return None
    fig, axes = _new(1, 1, (5, 4))
    ax = axes[0, 0]
    names = _designs(table[table["problem"] == "top_speed"]["design"])
    rng = np.random.default_rng(seed)
    for j, design in enumerate(names):
        x = ok[ok["design"] == design]["value"].to_numpy(dtype=float)
        colour = COLOURS.get(design, "grey")
        if not x.size:
            ax.text(j, 0.0, "not ok", ha="center", va="bottom", fontsize=8)
            continue
        m, lo, hi = bootstrap_mean_ci(x, seed=seed)
        ax.bar([j], [m], color=colour, alpha=0.35)
        ax.errorbar([j], [m], yerr=[[m - lo], [hi - m]], color="black", capsize=4)
        ax.plot(j + rng.uniform(-0.15, 0.15, x.size), x, ".", color=colour)
        ax.text(j, m, f" {m:.3g}\n n={x.size}", ha="left", va="bottom", fontsize=7)
    from .compare_spines import paired_differences

    diffs = paired_differences(table, seed=seed)
    pairs = diffs[(diffs["problem"] == "top_speed") & (diffs["pairs"] > 0)] if len(diffs) else diffs
    for r in pairs.itertuples():
        if r.design in names:
            ax.text(names.index(r.design), 0.02, f"vs rigid {r.mean_difference:+.2f} m/s\n"
                    f"[{r.ci_low:+.2f}, {r.ci_high:+.2f}], {r.pairs} pairs", ha="center", va="bottom", fontsize=7,
                    transform=ax.get_xaxis_transform())
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names)
    ax.set_ylabel("highest stride speed [m/s]")
    ax.set_title("highest speed of a periodic stride under the limits", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def save_compare_figures(table: Any, out_dir: str, *, dpi: int = 120, seed: int = 0) -> List[str]:
    """The study's figures that the table has data for, as PNG into ``out_dir`` (each file replaced
    whole or not at all, ``flexspine._atomic.atomic_write_file``).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.
    out_dir : str
        An existing folder.
    dpi : int
        Resolution.
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    list of str
        The file names written (of :data:`COMPARE_FIGURE_FILES`).

    Examples
    --------
    >>> import pandas as pd, tempfile
    >>> t = pd.DataFrame({"problem": "stride", "speed": [2.5, 3.0], "design": "rigid", "robot_id": 0,
    ...                   "ok": True, "value": [0.14, 0.15]})
    >>> save_compare_figures(t, tempfile.mkdtemp(), dpi=20)
    ['cot_vs_speed.png']
    """
    from .._atomic import atomic_write_file

    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 10 <= dpi <= 1200:
        raise ValueError(f"dpi must be an int in 10 .. 1200, got {dpi!r}")
    if not os.path.isdir(out_dir):
        raise ValueError(f"out_dir must be an existing folder, got {out_dir!r}")
    makers = {"takeoff": lambda: fig_takeoff_flight_distance(table, seed=seed),
              "differences": lambda: fig_paired_differences(table, seed=seed),
              "cot": lambda: fig_cot_vs_speed(table, seed=seed), "k_s": lambda: fig_optimal_k_s(table),
              "top_speed": lambda: fig_top_speed(table, seed=seed)}
    written: List[str] = []
    for key, make in makers.items():
        fig = make()
        if fig is None:
            continue
        name = COMPARE_FIGURE_FILES[key]
        with atomic_write_file(os.path.join(out_dir, name)) as tmp:
            fig.savefig(tmp, dpi=int(dpi), bbox_inches="tight", format="png")
        written.append(name)
    return written

