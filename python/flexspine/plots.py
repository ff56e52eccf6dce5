"""Figures of the flight-phase experiment, in the paper's layout (animations: flexspine.animation;
sweep maps: flexspine.sweep.plot).

Every figure draws the rigid trunk (black) and each start spine angle (a viridis colour
from small to large |phi_s0|); the take-off is dashed and the flight solid, as in the
paper's Fig. 11-13.  ``method`` selects the paper's method (eq. 24-26 + eq. 9; the rigid
plan for the rigid trunk) or the simulated full model; every title says which.

* :func:`fig11_trajectory` -- trunk CoM trajectory y(x), one panel per speed (2 x 2).
* :func:`fig12_velocity`   -- horizontal and vertical CoM velocity over time (4 x 2).
* :func:`fig13_ground_force` -- ground force / (m0 g) over the take-off (4 x 2).
* :func:`fig_energy`       -- kinetic, potential, work and balance residual (4 x n speeds).
* :func:`fig_comparison`   -- the paper's method beside the full model.
* :func:`fig_consistent`   -- the three methods side by side (paper, full model, the consistent
  take-off of docs/model.md section 8): CoM paths, lift-off v_y and the friction each needs.
* :func:`save_figures`     -- all of them as PNG into a folder.
* :func:`animate`, :func:`animate_case` -- GIF / MP4 animations of a take-off and flight
  (``flexspine.animation``).

Each function returns the ``matplotlib.figure.Figure``; callers (and tests) can inspect
its axes, lines and labels.  The functions take an ``ExperimentResult``
(``flexspine.studies.experiment``) or anything with its ``cases`` and ``runs``.
"""

from __future__ import annotations

import math
import os
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ._extras import require

# The object-oriented API only: every figure is a Figure with its own Agg canvas, never
# registered in pyplot, and the host's backend (a notebook's, a GUI's) is left as it is.
matplotlib = require("matplotlib", "plot", user="flexspine.plots")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from .animation import animate, animate_case  # noqa: E402  (the animations, re-exported)

__all__ = [
    "METHOD_TITLES",
    "trunk_style",
    "fig11_trajectory",
    "fig12_velocity",
    "fig13_ground_force",
    "fig_energy",
    "fig_comparison",
    "fig_consistent",
    "save_figures",
    "FIGURE_FILES",
    "animate",
    "animate_case",
]

METHOD_TITLES = {
    "paper": "paper's method (eq. 24-26 + eq. 9; rigid trunk: rigid plan, eq. 16)",
    "full": "full 12-DOF model (simulated take-off, plastic lift-off, simulated flight)",
}
TAKEOFF_STYLE = "--"
FLIGHT_STYLE = "-"
_PANEL = "abcdefghijklmnop"

#: File names written by save_figures, per figure key.
FIGURE_FILES = {
    "fig11_paper": "fig11_com_trajectory_paper.png",
    "fig11_full": "fig11_com_trajectory_full.png",
    "fig12_paper": "fig12_com_velocity_paper.png",
    "fig12_full": "fig12_com_velocity_full.png",
    "fig13_paper": "fig13_ground_force_paper.png",
    "fig13_full": "fig13_ground_force_full.png",
    "energy_paper": "energy_paper.png",
    "energy_full": "energy_full.png",
    "comparison": "comparison_paper_vs_full.png",
    "consistent": "consistent_takeoff.png",
}


def _check_method(method: str) -> str:
    if method not in METHOD_TITLES:
        raise ValueError(f"method must be one of {tuple(METHOD_TITLES)}, got {method!r}")
    return method


def _angles(result: Any) -> List[Optional[float]]:
    seen: List[Optional[float]] = []
    for r in result.runs:
        if r.phi_s0 is None:
            if None not in seen:
                seen.insert(0, None)
        elif not any(s is not None and abs(s - r.phi_s0) < 1e-12 for s in seen):
            seen.append(r.phi_s0)
    flex = sorted([s for s in seen if s is not None], key=abs)
    return ([None] if None in seen else []) + flex


def trunk_style(phi: Optional[float], angles: Sequence[Optional[float]]) -> Dict[str, Any]:
    """Colour, label and line width of a trunk among ``angles`` (None = rigid).

    Parameters
    ----------
    phi : float or None
        Start spine angle phi_s0 [rad] of the trunk, None for the rigid trunk; must be one
        of ``angles``.
    angles : sequence of float or None
        Every trunk of the figure [rad] (None = rigid); the flexed ones get viridis colours
        from small to large |phi_s0|.

    Returns
    -------
    dict
        Keyword arguments for ``Axes.plot``: ``color``, ``label``, ``lw``, ``zorder``.

    Examples
    --------
    >>> trunk_style(None, [None, -0.4])
    {'color': 'black', 'label': 'rigid trunk', 'lw': 1.9, 'zorder': 5}
    >>> print(trunk_style(math.radians(-25), [None, math.radians(-25)])["label"])
    $\\varphi_{s0}$ = -25°
    """
    if phi is None:
        return {"color": "black", "label": "rigid trunk", "lw": 1.9, "zorder": 5}
    flex = sorted([a for a in angles if a is not None], key=abs)
    k = next(i for i, a in enumerate(flex) if abs(a - phi) < 1e-12)
    frac = 0.0 if len(flex) == 1 else k / (len(flex) - 1)
    color = matplotlib.colormaps["viridis"](0.08 + 0.8 * frac)
    return {"color": color, "label": f"$\\varphi_{{s0}}$ = {math.degrees(phi):g}°", "lw": 1.4, "zorder": 3}


def _runs_by_case(result: Any) -> List[Tuple[Any, List[Any]]]:
    out = []
    for case in result.cases:
        runs = [r for r in result.runs if r.case == case]
        runs.sort(key=lambda r: -1.0 if r.phi_s0 is None else abs(r.phi_s0))
        out.append((case, runs))
    return out


def _legend(fig: Figure, angles: Sequence[Optional[float]], *, phases: bool = True, ncol: Optional[int] = None,
            extra: Sequence[Line2D] = ()) -> int:
    """Figure legend below the panels; returns its number of rows."""
    handles = []
    for a in angles:
        st = trunk_style(a, angles)
        handles.append(Line2D([], [], color=st["color"], lw=2.2, label=st["label"]))
    if phases:
        handles.append(Line2D([], [], color="0.35", ls=TAKEOFF_STYLE, lw=1.4, label="take-off"))
        handles.append(Line2D([], [], color="0.35", ls=FLIGHT_STYLE, lw=1.4, label="flight"))
    handles.extend(extra)
    ncol = ncol or min(len(handles), 5)
    fig.legend(handles=handles, loc="lower center", ncol=ncol, frameon=False, fontsize=9,
               bbox_to_anchor=(0.5, 0.005))
    return int(math.ceil(len(handles) / ncol))


def _suptitle(fig: Figure, text: str, fontsize: float = 11) -> None:
    """Figure title 0.1 in below the top edge (the margins of _layout leave room for it)."""
    h = fig.get_size_inches()[1]
    fig.suptitle(text, fontsize=fontsize, y=1.0 - 0.1 / h, va="top")


def _title(fig: Figure, text: str, method: Optional[str]) -> None:
    sub = f"\n{METHOD_TITLES[method]}" if method is not None else ""
    _suptitle(fig, text + sub)


def _method(run: Any, method: str) -> Any:
    return run.paper if method == "paper" else run.full


FLAG_BELOW = "v"     # marker at lift-off: a front toe went below the ground during the take-off
FLAG_STUCK = "X"     # marker at lift-off: the robot does not leave the ground


#: Colour of an infeasible run's lines and markers (docs/model.md section 10: marked, never shown as valid).
INFEASIBLE_COLOR = "0.7"
#: Marker of an infeasible run's point in the panels against the spine angle.
INFEASIBLE_MARKER = "x"


def _feasible(m: Any) -> bool:
    """True unless the method result's summary marks the run infeasible."""
    return m is None or bool(getattr(m, "summary", {}).get("feasible", True))


def _styled(st: Dict[str, Any], m: Any) -> Dict[str, Any]:
    """The trunk's style, greyed (thin, behind the others) for an infeasible run."""
    if _feasible(m):
        return st
    return {**st, "color": INFEASIBLE_COLOR, "lw": 1.0, "zorder": 2}


def _points(ax: Any, xs: Sequence[float], results: Sequence[Any], key: str, *, color: Any, marker: str, gid: str,
            **kw: Any) -> None:
    """``key`` of each result against xs: the feasible ones on a line of ``color`` (NaN elsewhere), the
    infeasible ones as hollow grey markers of the same shape, unconnected (gid ``<gid>-infeasible``); an
    unbounded friction demand is not drawn."""
    ys = [float(getattr(m.summary, key)) for m in results]
    if key == "friction_ratio":
        ys = [y if m.summary.get("friction_bounded", True) else math.nan for y, m in zip(ys, results)]
    ok = [_feasible(m) for m in results]
    ax.plot(xs, [y if o else math.nan for y, o in zip(ys, ok)], color=color, marker=marker, gid=gid, **kw)
    bad = [(x, y) for x, y, o in zip(xs, ys, ok) if not o and math.isfinite(y)]
    if bad:     # the method's marker, hollow and grey (a cross for a line without markers)
        ax.plot([b[0] for b in bad], [b[1] for b in bad], ls="none", marker=marker or INFEASIBLE_MARKER,
                color=INFEASIBLE_COLOR, mfc="none", ms=7, mew=1.3, zorder=2, gid=f"{gid}-infeasible")


def _infeasible_handles(fig: Figure) -> List[Line2D]:
    """The legend entry of the grey runs, if the figure has any."""
    grey = any(ln.get_color() == INFEASIBLE_COLOR for ax in fig.axes for ln in ax.get_lines())
    if not grey:
        return []
    return [Line2D([], [], color=INFEASIBLE_COLOR, marker="o", mfc="none", lw=1.0,
                   label="infeasible run (grey, hollow; † and its reason in summary.md)")]


def _mark_flags(ax: Any, run: Any, color: Any) -> List[str]:
    """Full-model flags at the lift-off point of ``run``; returns the flag kinds drawn."""
    s = run.full.summary
    x, y = float(run.full.takeoff.com[-1, 0]), float(run.full.takeoff.com[-1, 1])
    kinds = []
    if not s.get("left_ground", True):
        ax.plot([x], [y], marker=FLAG_STUCK, ms=9, color=color, mec="black", mew=0.6, ls="none", zorder=6,
                gid="flag")
        kinds.append("stuck")
    elif s.get("front_toe_below", False):
        ax.plot([x], [y], marker=FLAG_BELOW, ms=7, color=color, mec="black", mew=0.6, ls="none", zorder=6,
                gid="flag")
        kinds.append("below")
    return kinds


def _flag_handles(kinds: Sequence[str]) -> List[Line2D]:
    out = []
    if "below" in kinds or "stuck" in kinds:
        out.append(Line2D([], [], marker=FLAG_BELOW, color="0.6", mec="black", ls="none", ms=7,
                          label="front toe below ground in take-off"))
    if "stuck" in kinds:
        out.append(Line2D([], [], marker=FLAG_STUCK, color="0.6", mec="black", ls="none", ms=8,
                          label="no lift-off"))
    return out


def _new(nrows: int, ncols: int, size: Tuple[float, float]) -> Tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _layout(fig: Figure, *, title_lines: int, legend_rows: int, left: float = 0.8, right: float = 0.2,
            hspace: float = 0.75, wspace: float = 0.95) -> Figure:
    """Margins in inches (fixed, not iterated like constrained layout: figures render twice as fast).

    ``hspace`` / ``wspace`` are the gaps between panels in inches (room for a panel title and
    the x label of the panel above, or the y label of the panel on the right).
    """
    w, h = fig.get_size_inches()
    top = 0.15 + 0.22 * title_lines + 0.35        # title lines, then the panel titles
    bottom = 0.5 + 0.22 * legend_rows + 0.1       # x label and ticks, then the legend rows
    gs = fig.axes[0].get_gridspec() if fig.axes else None
    nrows, ncols = (gs.nrows, gs.ncols) if gs is not None else (1, 1)
    ax_h = (h - top - bottom - hspace * (nrows - 1)) / nrows
    ax_w = (w - left - right - wspace * (ncols - 1)) / ncols
    fig.subplots_adjust(left=left / w, right=1.0 - right / w, top=1.0 - top / h, bottom=bottom / h,
                        hspace=hspace / max(ax_h, 1e-3), wspace=wspace / max(ax_w, 1e-3))
    return fig


def fig11_trajectory(result: Any, method: str = "paper") -> Figure:
    """Fig. 11: trunk CoM trajectory y(x) per initial speed (2 x 2 panels; fewer speeds, fewer panels).

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (or anything with its ``cases``, ``runs`` and ``case_name``).
    method : {"paper", "full"}
        The paper's method (eq. 24-26 + eq. 9; the rigid plan for the rigid trunk) or the
        simulated full model (with its flags marked).

    Returns
    -------
    matplotlib.figure.Figure
        One panel per case: trunk CoM y [m] against x [m], take-off dashed, flight solid.

    Raises
    ------
    ValueError
        If ``method`` is not one of METHOD_TITLES.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> fig = fig11_trajectory(res, "full")
    >>> [ax.get_title() for ax in fig.axes]
    ['(a) initial velocity 2.5 m/s']
    """
    _check_method(method)
    groups = _runs_by_case(result)
    angles = _angles(result)
    n = len(groups)
    ncols = 2 if n > 1 else 1
    nrows = int(math.ceil(n / ncols))
    fig, axes = _new(nrows, ncols, (11.0, 4.0 * nrows + 1.4))
    kinds: List[str] = []
    for k, (case, runs) in enumerate(groups):
        ax = axes[k // ncols][k % ncols]
        for r in runs:
            m = _method(r, method)
            st = _styled(trunk_style(r.phi_s0, angles), m)
            ax.plot(m.takeoff.com[:, 0], m.takeoff.com[:, 1], ls=TAKEOFF_STYLE, color=st["color"], lw=st["lw"],
                    zorder=st["zorder"], gid="takeoff")
            ax.plot(m.flight.com[:, 0], m.flight.com[:, 1], ls=FLIGHT_STYLE, color=st["color"], lw=st["lw"],
                    zorder=st["zorder"], gid="flight")
            if method == "full":
                kinds += _mark_flags(ax, r, st["color"])
        ax.set_title(f"({_PANEL[k]}) initial velocity {result.case_name(case, unit=' m/s')}", fontsize=10)
        ax.set_xlabel("trunk CoM x [m]")
        ax.set_ylabel("trunk CoM y [m]")
        ax.grid(True, alpha=0.3)
    for k in range(n, nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    _title(fig, "Fig. 11 - trunk centre-of-mass trajectory", method)
    rows = _legend(fig, angles, ncol=5, extra=_flag_handles(kinds) + _infeasible_handles(fig))
    return _layout(fig, title_lines=2, legend_rows=rows)


def _per_speed_xy(result: Any, method: str, titles: Tuple[str, str], ylabels: Tuple[str, str],
                  draw: Callable[[Any, Any, Any, int, dict], None], zero_line: bool = False) -> Tuple[Figure, Any]:
    """The layout of Fig. 12 and 13: one row per speed, the x component left and the y
    component right; ``draw(ax, run, method_result, component, style)`` plots one trunk."""
    _check_method(method)
    groups = _runs_by_case(result)
    angles = _angles(result)
    n = len(groups)
    fig, axes = _new(n, 2, (11.0, 2.7 * n + 1.6))
    k = 0
    for row, (case, runs) in enumerate(groups):
        for col in (0, 1):
            ax = axes[row][col]
            for r in runs:
                draw(ax, r, _method(r, method), col, trunk_style(r.phi_s0, angles))
            if zero_line:
                ax.axhline(0.0, color="0.6", lw=0.8, zorder=1, gid="reference")
            ax.set_title(f"({_PANEL[k]}) {titles[col]}, {result.case_name(case, unit=' m/s')}", fontsize=10)
            k += 1
            ax.set_xlabel("time t [s]")
            ax.set_ylabel(ylabels[col])
            ax.grid(True, alpha=0.3)
    return fig, angles


def fig12_velocity(result: Any, method: str = "paper") -> Figure:
    """Fig. 12: horizontal (left) and vertical (right) trunk CoM velocity over time, one row per speed.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (or anything with its ``cases``, ``runs`` and ``case_name``).
    method : {"paper", "full"}
        The paper's method (eq. 24-26 + eq. 9; the rigid plan for the rigid trunk) or the
        simulated full model (with its flags marked).

    Returns
    -------
    matplotlib.figure.Figure
        Two panels per case: v_x and v_y [m/s] against time t [s].

    Raises
    ------
    ValueError
        If ``method`` is not one of METHOD_TITLES.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> fig = fig12_velocity(res)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['$v_x$ [m/s]', '$v_y$ [m/s]']
    """
    def draw(ax, r, m, comp, st):
        st = _styled(st, m)
        for phase, ls in ((m.takeoff, TAKEOFF_STYLE), (m.flight, FLIGHT_STYLE)):
            ax.plot(phase.t, phase.com_vel[:, comp], ls=ls, color=st["color"], lw=st["lw"], zorder=st["zorder"],
                    gid="takeoff" if phase is m.takeoff else "flight")

    fig, angles = _per_speed_xy(result, method, ("horizontal velocity $v_x$", "vertical velocity $v_y$"),
                                ("$v_x$ [m/s]", "$v_y$ [m/s]"), draw)
    _title(fig, "Fig. 12 - trunk centre-of-mass velocity", method)
    rows = _legend(fig, angles, ncol=5, extra=_infeasible_handles(fig))
    return _layout(fig, title_lines=2, legend_rows=rows)


def fig13_ground_force(result: Any, method: str = "paper") -> Figure:
    """Fig. 13: ground force over the take-off divided by the trunk's weight m0 g, one row per speed.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (or anything with its ``cases``, ``runs`` and ``case_name``).
    method : {"paper", "full"}
        The paper's method (eq. 24-26 + eq. 9; the rigid plan for the rigid trunk) or the
        simulated full model (with its flags marked).

    Returns
    -------
    matplotlib.figure.Figure
        Two panels per case: lambda_x / (m0 g) and lambda_y / (m0 g) [-] against time t [s].

    Raises
    ------
    ValueError
        If ``method`` is not one of METHOD_TITLES.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> fig = fig13_ground_force(res)
    >>> len(fig.axes), fig.axes[1].get_title()
    (2, '(b) vertical force in y direction, 2.5 m/s')
    """
    def draw(ax, r, m, comp, st):
        st = _styled(st, m)
        w = float(r.rigid.robot.m0) * float(r.rigid.robot.g)
        ax.plot(m.takeoff.t, m.takeoff.force[:, comp] / w, ls=TAKEOFF_STYLE, color=st["color"], lw=st["lw"],
                zorder=st["zorder"], gid="takeoff")

    fig, angles = _per_speed_xy(result, method, ("horizontal force in x direction", "vertical force in y direction"),
                                ("$\\lambda_x / (m_0 g)$ [-]", "$\\lambda_y / (m_0 g)$ [-]"), draw, zero_line=True)
    _title(fig, "Fig. 13 - ground reaction force during the take-off, normalised by the trunk weight $m_0 g$", method)
    rows = _legend(fig, angles, phases=False, extra=[Line2D([], [], color="0.35", ls=TAKEOFF_STYLE, lw=1.4,
                                                             label="take-off")] + _infeasible_handles(fig))
    return _layout(fig, title_lines=2, legend_rows=rows)


def fig_energy(result: Any, method: str = "full") -> Figure:
    """Energy over time: kinetic, potential (gravity + spring), the work that should account for the
    change (full model: joint torques + prescribed spine; paper's trunk model: ground force) and the
    balance residual E - E(0) - W.  Columns: speeds; rows: those four quantities.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (or anything with its ``cases``, ``runs`` and ``case_name``).
    method : {"paper", "full"}
        The paper's method (eq. 24-26 + eq. 9; the rigid plan for the rigid trunk) or the
        simulated full model (with its flags marked).

    Returns
    -------
    matplotlib.figure.Figure
        Four panels per case (energies [J] against time t [s]).

    Raises
    ------
    ValueError
        If ``method`` is not one of METHOD_TITLES.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> fig = fig_energy(res, "full")
    >>> len(fig.axes)
    4
    """
    _check_method(method)
    groups = _runs_by_case(result)
    angles = _angles(result)
    n = len(groups)
    quantities = (
        ("kinetic", "kinetic energy [J]"),
        ("potential", "gravity + spring [J]"),
        ("work", "work of torques and\nprescribed joints [J]" if method == "full" else "work of the ground\nforce on the trunk [J]"),
        ("residual", "balance residual\n$E - E_0 - W$ [J]"),
    )
    fig, axes = _new(len(quantities), n, (3.3 * n + 1.4, 10.5))
    for col, (case, runs) in enumerate(groups):
        for row, (key, label) in enumerate(quantities):
            ax = axes[row][col]
            for r in runs:
                m = _method(r, method)
                st = _styled(trunk_style(r.phi_s0, angles), m)
                for ph, ls in ((m.takeoff, TAKEOFF_STYLE), (m.flight, FLIGHT_STYLE)):
                    e = ph.energy
                    y = {"kinetic": e.kinetic, "potential": e.potential, "work": e.work_in_balance,
                         "residual": e.residual}[key]
                    ax.plot(ph.t, y, ls=ls, color=st["color"], lw=st["lw"] * 0.9, zorder=st["zorder"],
                            gid="takeoff" if ph is m.takeoff else "flight")
            if row == 0:
                ax.set_title(f"{result.case_name(case, unit=' m/s')}", fontsize=10)
            if row == len(quantities) - 1:
                ax.set_xlabel("time t [s]")
            if col == 0:
                ax.set_ylabel(label, fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
    what = "full model: joint torques and the spine actuator; the plastic impact at lift-off is booked as negative work" \
        if method == "full" else "paper's trunk model (point mass m0 + rigid-plan rotation + spine swing): the residual is energy eq. 26 adds without work"
    _suptitle(fig, f"Energy over the take-off and flight - {METHOD_TITLES[method]}\n({what})", fontsize=10)
    rows = _legend(fig, angles, ncol=5, extra=_infeasible_handles(fig))
    return _layout(fig, title_lines=2, legend_rows=rows, left=1.0, hspace=0.35, wspace=0.75)


def _liftoff_metric(run: Any, method: str, key: str) -> float:
    return float(getattr(_method(run, method).summary, key))


def fig_comparison(result: Any) -> Figure:
    """The paper's method beside the full model: CoM trajectories of both (columns 1, 2) and, against
    the start spine angle, the lift-off vertical velocity and the flight distance of both (columns 3, 4;
    the rigid trunk as horizontal lines).

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (or anything with its ``cases``, ``runs`` and ``case_name``).

    Returns
    -------
    matplotlib.figure.Figure
        Four panels per case.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> fig = fig_comparison(res)
    >>> fig.axes[0].get_title()
    '2.5 m/s - paper: CoM path'
    """
    groups = _runs_by_case(result)
    angles = _angles(result)
    n = len(groups)
    fig, axes = _new(n, 4, (17.0, 3.2 * n + 1.8))
    kinds: List[str] = []
    for row, (case, runs) in enumerate(groups):
        for col, method in enumerate(("paper", "full")):
            ax = axes[row][col]
            for r in runs:
                m = _method(r, method)
                st = _styled(trunk_style(r.phi_s0, angles), m)
                ax.plot(m.takeoff.com[:, 0], m.takeoff.com[:, 1], ls=TAKEOFF_STYLE, color=st["color"], lw=st["lw"],
                        zorder=st["zorder"], gid="takeoff")
                ax.plot(m.flight.com[:, 0], m.flight.com[:, 1], ls=FLIGHT_STYLE, color=st["color"], lw=st["lw"],
                        zorder=st["zorder"], gid="flight")
                if method == "full":
                    kinds += _mark_flags(ax, r, st["color"])
            ax.set_title(f"{result.case_name(case, unit=' m/s')} - {'paper' if method == 'paper' else 'full model'}: CoM path",
                         fontsize=10)
            ax.set_xlabel("trunk CoM x [m]")
            ax.set_ylabel("trunk CoM y [m]")
            ax.grid(True, alpha=0.3)
        # shared y range for the two trajectory panels of a row
        lo = min(axes[row][0].get_ylim()[0], axes[row][1].get_ylim()[0])
        hi = max(axes[row][0].get_ylim()[1], axes[row][1].get_ylim()[1])
        for c in (0, 1):
            axes[row][c].set_ylim(lo, hi)
        flex = [r for r in runs if r.phi_s0 is not None]
        rigid = [r for r in runs if r.phi_s0 is None]
        xs = [math.degrees(r.phi_s0) for r in flex]
        for col, (key, label) in enumerate((("v_LOy", "lift-off $v_y$ [m/s]"),
                                            ("flight_distance", "flight distance [m]")), start=2):
            ax = axes[row][col]
            for method, marker, color in (("paper", "o", "tab:blue"), ("full", "s", "tab:red")):
                if flex:
                    _points(ax, xs, [_method(r, method) for r in flex], key, color=color, marker=marker, lw=1.4,
                            gid=method)
                for r in rigid:
                    ok = _feasible(_method(r, method))
                    ax.axhline(_liftoff_metric(r, method, key), color=color if ok else INFEASIBLE_COLOR, ls=":",
                               lw=1.4 if ok else 1.0, gid=f"rigid-{method}" + ("" if ok else "-infeasible"))
            ax.set_xlabel("start spine angle $\\varphi_{s0}$ [deg]")
            ax.set_ylabel(label)
            ax.set_title(f"{result.case_name(case, unit=' m/s')} - {label.split(' [')[0]}", fontsize=10)
            ax.grid(True, alpha=0.3)
    extra = [Line2D([], [], color="tab:blue", marker="o", lw=1.4, label="paper's method"),
             Line2D([], [], color="tab:red", marker="s", lw=1.4, label="full model"),
             Line2D([], [], color="0.3", ls=":", lw=1.4, label="rigid trunk (dotted)")] + _flag_handles(kinds)
    extra += _infeasible_handles(fig)
    _suptitle(fig, "The paper's method (eq. 24-26 + eq. 9) beside the full 12-DOF model")
    rows = _legend(fig, angles, extra=extra, ncol=6)
    return _layout(fig, title_lines=1, legend_rows=rows)


#: The methods of :func:`fig_consistent`: (name, legend label, colour, marker).
CONSISTENT_STYLES = (
    ("paper", "paper's method", "tab:blue", "o"),
    ("full", "full model, u_rigid", "tab:red", "s"),
    ("consistent_same_com", "consistent: same CoM plan (tracked)", "tab:green", "^"),
    ("consistent_same_legs", "consistent: same leg torques, spine eq. 22", "tab:purple", "v"),
    ("consistent_same_legs_passive", "consistent: same leg torques, passive spine", "tab:brown", "D"),
)


def _result_of(result: Any, run: Any, method: str) -> Any:
    for m in result.method_results(run):
        if m.method == method:
            return m
    if method.startswith("consistent_same_legs") and run.phi_s0 is None:
        # the same-leg-torques variants start from the rigid trunk's tracked plan
        return _result_of(result, run, "consistent_same_com")
    return None


def fig_consistent(result: Any) -> Figure:
    """The three methods side by side, one row per speed: trunk CoM paths of the rigid trunk
    (solid) and the largest |phi_s0| (dashed) per method; lift-off v_y of the trunk CoM against
    the start spine angle (the rigid trunk at 0); and the friction each needs (mu needed, the
    supremum of |lambda_x| / lambda_y, solid; the ratio while lambda_y >= half its peak, dotted;
    log scale).

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment, run with ``consistent=True`` (the consistent method of docs/model.md
        section 8).

    Returns
    -------
    matplotlib.figure.Figure
        Three panels per case.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, workers=1)
    >>> fig = fig_consistent(res)
    >>> fig.axes[0].get_title()
    '2.5 m/s: trunk CoM, rigid (solid) and -25° (dashed)'
    """
    groups = _runs_by_case(result)
    n = len(groups)
    fig, axes = _new(n, 3, (15.0, 3.3 * n + 1.9))
    for row, (case, runs) in enumerate(groups):
        rigid = [r for r in runs if r.phi_s0 is None]
        flex = [r for r in runs if r.phi_s0 is not None]
        biggest = max(flex, key=lambda r: abs(r.phi_s0)) if flex else None
        ax = axes[row][0]
        for name, _, color, _ in CONSISTENT_STYLES:
            for r, ls in ((rigid[0] if rigid else None, "-"), (biggest, "--")):
                if r is not None and r.phi_s0 is None and name.startswith("consistent_same_legs"):
                    continue  # its rigid reference is the same-CoM-plan path, drawn already
                m = None if r is None else _result_of(result, r, name)
                if r is None or m is None:
                    continue
                x = np.concatenate([m.takeoff.com[:, 0], m.flight.com[:, 0]])
                y = np.concatenate([m.takeoff.com[:, 1], m.flight.com[:, 1]])
                ok = _feasible(m)
                ax.plot(x, y, ls=ls, color=color if ok else INFEASIBLE_COLOR, lw=1.3 if ok else 1.0,
                        zorder=3 if ok else 2, gid=f"{name}-{'rigid' if r.phi_s0 is None else 'flex'}")
        extra = f" and {math.degrees(biggest.phi_s0):g}° (dashed)" if biggest is not None else ""
        ax.set_title(f"{result.case_name(case, unit=' m/s')}: trunk CoM, rigid (solid){extra}", fontsize=10)
        ax.set_xlabel("trunk CoM x [m]")
        ax.set_ylabel("trunk CoM y [m]")
        ax.grid(True, alpha=0.3)
        order = rigid + sorted(flex, key=lambda r: abs(r.phi_s0))
        xs = [0.0 if r.phi_s0 is None else math.degrees(r.phi_s0) for r in order]
        for col, key, title in ((1, "v_LOy", "lift-off $v_y$ of the trunk CoM [m/s]"),
                                (2, "friction_ratio", "friction needed $\\mu$")):
            ax = axes[row][col]
            for name, _, color, marker in CONSISTENT_STYLES:
                ms = [_result_of(result, r, name) for r in order]
                if any(m is None for m in ms):
                    continue
                _points(ax, xs, ms, key, color=color, marker=marker, lw=1.3, ms=4, gid=name)
                if key == "friction_ratio":
                    _points(ax, xs, ms, "friction_ratio_high", color=color, marker="", ls=":", lw=1.1,
                            gid=f"{name}-high")
            if key == "friction_ratio":
                ax.set_yscale("log")
            ax.set_xlabel("start spine angle $\\varphi_{s0}$ [deg] (0 = rigid)")
            ax.set_ylabel(title.split(" of ")[0] if col == 1 else "$\\mu$")
            ax.set_title(f"{result.case_name(case, unit=' m/s')}: {title}", fontsize=10)
            ax.grid(True, alpha=0.3, which="both")
    handles = [Line2D([], [], color=c, marker=mk, lw=1.3, label=lab) for _, lab, c, mk in CONSISTENT_STYLES]
    handles += [Line2D([], [], color="0.3", ls=":", lw=1.1, label="$\\mu$ while $\\lambda_y \\geq$ half its peak")]
    handles += _infeasible_handles(fig)
    _suptitle(fig, "Three methods side by side: the paper's method, the full model driven by u_rigid, and the "
                   "consistent take-off (docs/model.md section 8)")
    ncol = 3
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=9, frameon=False)
    return _layout(fig, title_lines=1, legend_rows=int(math.ceil(len(handles) / ncol)))


def _makers(result: Any) -> Dict[str, Any]:
    return {
        "fig11_paper": lambda: fig11_trajectory(result, "paper"),
        "fig11_full": lambda: fig11_trajectory(result, "full"),
        "fig12_paper": lambda: fig12_velocity(result, "paper"),
        "fig12_full": lambda: fig12_velocity(result, "full"),
        "fig13_paper": lambda: fig13_ground_force(result, "paper"),
        "fig13_full": lambda: fig13_ground_force(result, "full"),
        "energy_paper": lambda: fig_energy(result, "paper"),
        "energy_full": lambda: fig_energy(result, "full"),
        "comparison": lambda: fig_comparison(result),
        "consistent": lambda: fig_consistent(result),
    }


def _render(result: Any, key: str, out_dir: str, dpi: int) -> str:
    fig = _makers(result)[key]()
    path = os.path.join(out_dir, FIGURE_FILES[key])
    fig.savefig(path, dpi=dpi)
    return path


#: Rough relative cost of each figure, to balance the worker processes.
_COST = {"consistent": 3, "comparison": 3, "energy_paper": 3, "energy_full": 3, "fig12_paper": 2, "fig12_full": 2,
         "fig13_paper": 2, "fig13_full": 2, "fig11_paper": 1, "fig11_full": 1}
#: What starting a worker process costs, in the units of _COST.
_STARTUP = 3


def save_figures(result: Any, out_dir: str, *, dpi: int = 110, progress: Any = None,
                 workers: Optional[int] = None) -> Dict[str, str]:
    """Write every figure of FIGURE_FILES as PNG into ``out_dir``; returns {key: path}.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (or anything with its ``cases``, ``runs`` and ``case_name``).
        Without consistent runs the ``"consistent"`` figure is left out.
    out_dir : str
        Existing folder; files of the same names are overwritten.
    dpi : int
        Resolution of the PNGs, 20..600.
    progress : callable, optional
        ``progress(done, total, label)``, called after each file (label: its file name).
    workers : int, optional
        Processes rendering in parallel, >= 1 (default: min(2, CPUs); this process renders
        its share, 1: all). The others are fresh interpreters (``python -m
        flexspine._figure_worker``), never forks of this process, and they import neither
        the caller's ``__main__`` nor its matplotlib state; the result reaches them pickled.

    Returns
    -------
    dict of str to str
        Figure key -> path of its PNG.

    Raises
    ------
    ValueError
        If ``out_dir`` is not a directory, ``dpi`` is not an integer in 20..600 or
        ``workers`` < 1.
    RuntimeError
        If rendering a figure fails in a worker process (with its traceback).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     paths = save_figures(res, d, dpi=20, workers=1)
    ...     print(len(paths), os.path.basename(paths["fig11_full"]), os.path.isfile(paths["fig11_full"]))
    9 fig11_com_trajectory_full.png True
    """
    if not os.path.isdir(out_dir):
        raise ValueError(f"out_dir {out_dir!r} is not a directory")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 20 <= dpi <= 600:
        raise ValueError(f"dpi must be an integer in 20..600, got {dpi!r}")
    keys = [k for k in FIGURE_FILES if k != "consistent" or bool(getattr(result, "consistent", None))]
    n = min(2, os.cpu_count() or 1) if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    paths = {k: os.path.join(out_dir, FIGURE_FILES[k]) for k in keys}
    if n == 1:
        for done, key in enumerate(keys, start=1):
            _render(result, key, out_dir, dpi)
            if progress is not None:
                progress(done, len(keys), FIGURE_FILES[key])
        return paths
    from ._figure_worker import Workers, WorkersUnavailable

    # group 0 is rendered here, the others by worker processes, which start later (a
    # fresh interpreter imports matplotlib and reads the pickled result): they begin
    # with a handicap of _STARTUP cost units
    groups: List[List[str]] = [[] for _ in range(int(n))]
    load = [0] + [_STARTUP] * (int(n) - 1)
    for key in sorted(keys, key=lambda k: -_COST.get(k, 1)):
        i = load.index(min(load))
        groups[i].append(key)
        load[i] += _COST.get(key, 1)
    done = 0

    def report(key: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, len(keys), FIGURE_FILES[key])

    try:
        pool = Workers(result, [g for g in groups[1:] if g], out_dir, dpi)
    except WorkersUnavailable:    # a result that does not pickle, or no interpreter to start: all here
        for key in keys:
            _render(result, key, out_dir, dpi)
            report(key)
        return paths
    with pool:
        for key in groups[0]:
            _render(result, key, out_dir, dpi)
            report(key)
            for other in pool.finished():
                report(other)
        for other in pool.wait():
            report(other)
    return paths
