"""Figures of a periodic stride and of a family of strides (docs/stride-families.md).

* :func:`fig_stride_state` -- the stride's pitch, CoM height and velocity, leg angles over time.
* :func:`fig_spine` -- the spine angle and the spring energy ``k_s phi_S^2 / 2``.
* :func:`fig_ground_forces` -- each pair's ground force with the friction cone ``mu lambda_y``.
* :func:`fig_energy_book` -- the energy book per stride as bars (actuators, impacts, E_end - E_start).
* :func:`fig_family_maps` -- cost of transport, largest |multiplier|, phi_s0 at touch-down, peak
  ground force and friction demand over (speed, k_s); infeasible points grey.
* :func:`stride_animation` -- a GIF of several strides (the stick figure of :mod:`flexspine.animation`).
* :func:`save_stride_figures` -- the four stride figures as PNG into a folder.

The object-oriented matplotlib API only (Figure with its own Agg canvas), as in
:mod:`flexspine.plots`; every function returns the Figure (or the animation's info).
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Sequence

import numpy as np

from .._extras import require

matplotlib = require("matplotlib", "plot", user="flexspine.studies.stride_plots")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

__all__ = ["fig_stride_state", "fig_spine", "fig_ground_forces", "fig_energy_book", "fig_family_maps",
           "stride_animation", "save_stride_figures", "STRIDE_FIGURE_FILES"]

#: Files written by :func:`save_stride_figures`.
STRIDE_FIGURE_FILES = {"state": "stride_state.png", "spine": "stride_spine.png",
                       "forces": "stride_ground_forces.png", "energy": "stride_energy_book.png"}
_PHASE_COLORS = {"back_stance": "#d8e6f3", "flight_a": "#ffffff", "front_stance": "#f6e0d2", "flight_b": "#ffffff"}


def _new(nrows: int, ncols: int, size: tuple) -> tuple:
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _series(record: Any) -> Dict[str, np.ndarray]:
    """The stride's phases concatenated: t, q, qd, toe_forces, torques, energy."""
    out: Dict[str, List[np.ndarray]] = {k: [] for k in ("t", "q", "qd", "toe_forces", "torques", "energy")}
    for k, ph in enumerate(record.phases):
        cut = 0 if k == 0 else 1
        for key in out:
            out[key].append(np.asarray(getattr(ph, key))[cut:])
    return {k: np.concatenate(v) for k, v in out.items()}


def _shade(ax: Any, record: Any) -> None:
    for ph in record.phases:
        if "stance" in ph.name:
            ax.axvspan(float(ph.t[0]), float(ph.t[-1]), color=_PHASE_COLORS[ph.name], zorder=0, lw=0)


def _finish_axes(axes: Any, xlabel: str = "stride time [s]", record: Any = None) -> None:
    """Each axis's finish: the stances of ``record`` shaded (if given), the x label and a light grid."""
    for a in axes:
        if record is not None:
            _shade(a, record)
        a.set_xlabel(xlabel)
        a.grid(alpha=0.3)


def _finish(fig: Figure, text: str, top: float) -> Figure:
    """The figure's title and its layout below ``top`` (a fraction of its height)."""
    fig.suptitle(text, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, top))
    return fig


def _record(stride: Any) -> Any:
    """The StrideRecord of a PeriodicStride (its ``record``) or the record itself."""
    rec = getattr(stride, "record", stride)
    if not hasattr(rec, "phases") or not hasattr(rec, "energy"):
        raise ValueError(f"stride must be a PeriodicStride or a StrideRecord, got {type(stride).__name__}")
    return rec


def _describe(stride: Any) -> str:
    rec = _record(stride)
    text = (f"{rec.spine} spine, {rec.average_speed:.3g} m/s: {rec.stride_length:.3g} m in {rec.stride_time:.3g} s, "
            f"CoT {rec.energy.cost_of_transport:.3g}")
    if hasattr(stride, "spectral_radius"):
        return f"periodic stride, {text}, |lambda|max {stride.spectral_radius:.3g}"
    return f"one stride, {text}"


def fig_stride_state(stride: Any, robot: Any) -> Figure:
    """The state over one stride: pitch, CoM, velocity, leg angles (stances shaded).

    Parameters
    ----------
    stride : PeriodicStride or StrideRecord
        The stride.
    robot : flexspine.Robot
        The robot.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import design_guess, stride_map
    >>> robot = flexspine.Robot.bqr3()
    >>> z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    >>> _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    >>> len(fig_stride_state(rec, robot).axes)
    4
    """
    rec = _record(stride)
    s = _series(rec)
    t, q, qd = s["t"], s["q"], s["qd"]
    G = np.asarray(robot.com(q))
    vG = np.asarray(robot.com_velocity(q, qd))
    fig, ax = _new(2, 2, (9.0, 6.0))
    a = ax[0, 0]
    a.plot(t, np.degrees(q[:, 2]), label="phi_B (rear trunk)")
    a.plot(t, np.degrees(q[:, 3]), label="phi_S (spine)")
    a.set_ylabel("angle [deg]")
    a.legend(fontsize=7)
    a = ax[0, 1]
    a.plot(t, G[:, 1], color="k")
    a.set_ylabel("CoM height y_G [m]")
    a = ax[1, 0]
    a.plot(t, vG[:, 0], label="v_Gx")
    a.plot(t, vG[:, 1], label="v_Gy")
    a.set_ylabel("CoM velocity [m/s]")
    a.legend(fontsize=7)
    a = ax[1, 1]
    for j, name in ((4, "a_hFL"), (5, "a_kFL"), (8, "a_hBL"), (9, "a_kBL")):
        a.plot(t, np.degrees(q[:, j]), label=name)
    a.set_ylabel("leg joint [deg]")
    a.legend(fontsize=7, ncol=2)
    _finish_axes(ax.ravel(), record=rec)
    return _finish(fig, _describe(stride) + " (stances shaded: back blue, front orange)", 0.95)


def fig_spine(stride: Any, robot: Any) -> Figure:
    """The spine angle phi_S and the spring energy ``k_s phi_S^2 / 2`` over one stride.

    Parameters
    ----------
    stride : PeriodicStride or StrideRecord
        The stride.
    robot : flexspine.Robot
        The robot (its k_s).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import design_guess, stride_map
    >>> robot = flexspine.Robot.bqr3()
    >>> z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    >>> _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    >>> len(fig_spine(rec, robot).axes)
    2
    """
    rec = _record(stride)
    s = _series(rec)
    t, phi = s["t"], s["q"][:, 3]
    fig, ax = _new(2, 1, (8.0, 5.5))
    ax[0, 0].plot(t, np.degrees(phi), color="tab:green")
    ax[0, 0].set_ylabel("phi_S [deg]")
    ax[1, 0].plot(t, 0.5 * float(robot.k_s) * phi ** 2, color="tab:purple")
    ax[1, 0].set_ylabel("spring energy [J]")
    _finish_axes(ax.ravel(), record=rec)
    return _finish(fig, f"spine over the stride: phi_s0 at touch-down {math.degrees(float(phi[0])):.3g} deg, "
                        f"spring {rec.energy.spring_start:.3g} J at the section, {rec.energy.spring_end:.3g} J at the "
                        f"next, k_s = {float(robot.k_s):.4g} N m/rad", 0.94)


def fig_ground_forces(stride: Any, robot: Any) -> Figure:
    """Each pair's ground force (sum of its two toes) and the friction cone ``+-mu lambda_y``.

    Parameters
    ----------
    stride : PeriodicStride or StrideRecord
        The stride.
    robot : flexspine.Robot
        The robot (``robot.limits.mu``; 1 without limits).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import design_guess, stride_map
    >>> robot = flexspine.Robot.bqr3()
    >>> z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    >>> _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    >>> fig = fig_ground_forces(rec, robot)
    >>> [line.get_label() for line in fig.axes[0].lines]
    ['lambda_y', 'lambda_x']
    """
    rec = _record(stride)
    s = _series(rec)
    t, f = s["t"], s["toe_forces"]
    mu = float(robot.limits.mu) if getattr(robot, "limits", None) is not None else 1.0
    fig, ax = _new(2, 1, (8.0, 6.0))
    weight = float(robot.total_mass) * float(robot.g)
    for a, (pair, rows) in zip(ax[:, 0], (("back", [2, 3]), ("front", [0, 1]))):
        lam = f[:, rows, :].sum(axis=1)
        a.plot(t, lam[:, 1], color="k", label="lambda_y")
        a.plot(t, lam[:, 0], color="tab:blue", label="lambda_x")
        a.fill_between(t, -mu * lam[:, 1], mu * lam[:, 1], color="tab:blue", alpha=0.12,
                       label=f"friction cone mu = {mu:g}")
        a.set_ylabel(f"{pair} pair force [N]")
        a.legend(fontsize=7)
        sec = a.secondary_yaxis("right", functions=(lambda x: x / weight, lambda x: x * weight))
        sec.set_ylabel("[weights]")
    _finish_axes(ax[:, 0])
    demand = max(float(st.friction.mu) for st in rec.stances)
    return _finish(fig, f"ground forces: friction demand {demand:.3g} (planned, exact), peak "
                        f"{max(float(st.peak_normal_force) for st in rec.stances) / weight:.3g} weights", 0.95)


def fig_energy_book(stride: Any) -> Figure:
    """The stride's energy book as bars: each actuator's work, the impacts, E_end - E_start, residual.

    Parameters
    ----------
    stride : PeriodicStride or StrideRecord
        The stride.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import design_guess, stride_map
    >>> robot = flexspine.Robot.bqr3()
    >>> z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    >>> _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    >>> len(fig_energy_book(rec).axes[0].patches)
    14
    """
    from ..stride.record import ACTUATORS

    book = _record(stride).energy
    names = list(ACTUATORS) + ["impact servos", "impact loss", "damping", "E_end - E_start", "residual"]
    values = list(np.asarray(book.actuator_work, dtype=float)) + [book.impact_servo_work, book.impact_loss,
                                                                  book.damping, book.E_end - book.E_start,
                                                                  book.residual]
    fig, ax = _new(1, 1, (9.0, 4.5))
    a = ax[0, 0]
    colors = ["tab:blue"] * len(ACTUATORS) + ["tab:orange", "tab:red", "tab:gray", "k", "tab:green"]
    a.bar(range(len(names)), values, color=colors)
    a.set_xticks(range(len(names)))
    a.set_xticklabels(names, rotation=45, ha="right", fontsize=8)
    a.axhline(0.0, color="k", lw=0.6)
    a.set_ylabel("work per stride [J]")
    a.grid(alpha=0.3, axis="y")
    return _finish(fig, f"energy book: positive work {book.positive_work:.4g} J, CoT {book.cost_of_transport:.3g}, "
                        f"residual {book.residual:.2g} J of {book.scale:.3g} J", 0.93)


def fig_family_maps(rows: Sequence[Dict[str, Any]], *, title: str = "") -> Figure:
    """Maps of a family over (speed, k_s): five panels, infeasible points grey crosses.

    A family with one k_s line (a rigid trunk, or one stiffness) is drawn as curves over speed.

    Parameters
    ----------
    rows : sequence of dict
        :func:`flexspine.stride.family.stride_family` rows (one spine).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride.family import stride_family
    >>> rows = stride_family(flexspine.Robot.bqr3(), [3.5, 5.2], spine="actuated", k_s_factors=[1.0, 2.0])
    >>> len(fig_family_maps(rows).axes)
    10
    """
    from ..stride.family import MAP_QUANTITIES

    if not rows:
        raise ValueError("rows must hold at least one family row")
    speed = np.array([r["speed"] for r in rows], dtype=float)
    use_factor = not all(math.isnan(r["k_s_factor"]) for r in rows)
    y = np.array([r["k_s_factor"] if use_factor else r["k_s"] for r in rows], dtype=float)
    ok = np.array([r["status"] == "ok" for r in rows])
    ylabel = "k_s / k_s (eq. 21)" if use_factor else "k_s [N m/rad]"
    lines = np.unique(y[~np.isnan(y)]) if np.any(~np.isnan(y)) else np.array([math.nan])
    fig, ax = _new(1, len(MAP_QUANTITIES), (3.4 * len(MAP_QUANTITIES), 3.6))
    for a, (col, label) in zip(ax[0], MAP_QUANTITIES):
        z = np.array([r[col] for r in rows], dtype=float)
        if lines.size <= 1:
            a.plot(speed[ok], z[ok], "o-", color="k", ms=3)
            a.plot(speed[~ok], np.zeros(int(np.sum(~ok))), "x", color="0.6", label="no periodic stride")
            a.set_ylabel(label)
        else:
            sc = a.scatter(speed[ok], y[ok], c=z[ok], cmap="viridis", s=60, marker="s")
            a.scatter(speed[~ok], y[~ok], marker="x", color="0.6", s=30, label="no periodic stride")
            fig.colorbar(sc, ax=a, shrink=0.8)
            a.set_ylabel(ylabel)
            finite = y[np.isfinite(y) & (y > 0)]
            if use_factor and finite.size and float(finite.max() / finite.min()) > 3.0:
                from matplotlib.ticker import FuncFormatter, NullFormatter

                a.set_yscale("log")
                a.set_yticks(lines)
                a.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
                a.yaxis.set_minor_formatter(NullFormatter())
            a.set_title(label, fontsize=8)
    _finish_axes(ax[0], "speed [m/s]")
    ax[0, 0].legend(fontsize=7, loc="best")
    return _finish(fig, title or f"family of periodic strides: {int(ok.sum())} of {len(rows)} points periodic", 0.9)


def stride_animation(robot: Any, records: Sequence[Any], path: str, *, fps: float = 25.0, speed: float = 0.25,
                     dpi: int = 60) -> Any:
    """A GIF (or MP4) of consecutive strides: the stick figure of :mod:`flexspine.animation`.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    records : sequence of StrideRecord
        Consecutive strides (each starts where the last ended; the toes advance by each
        stride's length).
    path : str
        ``.gif`` or ``.mp4``; replaced whole or not at all.
    fps : float
        Frames per second, as :func:`flexspine.animation.animate`.
    speed : float
        Real-time factor, as :func:`flexspine.animation.animate`.
    dpi : int
        Resolution, as :func:`flexspine.animation.animate`.

    Returns
    -------
    flexspine.animation.AnimationInfo

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import design_guess, stride_map
    >>> robot = flexspine.Robot.bqr3()
    >>> z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    >>> _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    >>> import os, tempfile
    >>> info = stride_animation(robot, [rec], os.path.join(tempfile.mkdtemp(), "stride.gif"), fps=4, dpi=20)
    >>> info.frames > 1
    True
    """
    from ..animation import Motion, _render

    if not records:
        raise ValueError("records must hold at least one stride")
    ts, qs, fs = [], [], []
    t0, x0 = 0.0, 0.0
    for k, rec in enumerate(records):
        s = _series(rec)
        cut = 0 if k == 0 else 1
        q = s["q"][cut:].copy()
        q[:, 0] += x0
        ts.append(s["t"][cut:] + t0)
        qs.append(q)
        fs.append(s["toe_forces"][cut:].sum(axis=1))
        t0 += float(rec.stride_time)
        x0 += float(rec.stride_length)
    t, q, force = np.concatenate(ts), np.concatenate(qs), np.concatenate(fs)
    held = np.linalg.norm(force, axis=1) > 0.0
    motion = Motion(label="periodic stride", t=t, joints=np.asarray(robot.joint_positions(q)),
                    toes=np.asarray(robot.toe_positions(q)), com=np.asarray(robot.trunk_com(q)), force=force,
                    takeoff=held, weight=float(robot.m0 * robot.g))
    return _render([motion], [f"{len(records)} strides"], path, fps=fps, speed=speed, dpi=dpi)


def save_stride_figures(stride: Any, robot: Any, out_dir: str, *, dpi: int = 110) -> Dict[str, str]:
    """The four stride figures as PNG files in ``out_dir`` (each replaced whole or not at all).

    Parameters
    ----------
    stride : PeriodicStride or StrideRecord
        The stride.
    robot : flexspine.Robot
        The robot.
    out_dir : str
        An existing folder.
    dpi : int
        Resolution.

    Returns
    -------
    dict
        Figure key -> path (:data:`STRIDE_FIGURE_FILES`).

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import design_guess, stride_map
    >>> robot = flexspine.Robot.bqr3()
    >>> z, p = design_guess(robot, 3.5, spine="rigid", swing="retract")
    >>> _, rec = stride_map(robot, z, p, spine="rigid", swing="retract", half_wave=True)
    >>> import tempfile
    >>> sorted(save_stride_figures(rec, robot, tempfile.mkdtemp(), dpi=20))
    ['energy', 'forces', 'spine', 'state']
    """
    from .._atomic import atomic_write_file

    makers = {"state": lambda: fig_stride_state(stride, robot), "spine": lambda: fig_spine(stride, robot),
              "forces": lambda: fig_ground_forces(stride, robot), "energy": lambda: fig_energy_book(stride)}
    out: Dict[str, str] = {}
    for key, make in makers.items():
        path = os.path.join(out_dir, STRIDE_FIGURE_FILES[key])
        fig = make()
        with atomic_write_file(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
        out[key] = path
    return out
