"""Command line: ``flexspine reproduce`` (also ``python -m flexspine reproduce``), ``flexspine sweep``
and ``flexspine sweep-plot`` (design-space sweeps, docs/sweep.md).

Runs the flight-phase experiment of the paper for Table 5 (rigid trunk and six start
spine angles, the paper's method, the full model and the consistent take-off of docs/model.md
section 8), and writes into ``-o/--out``
(default ``flexspine-out/``):

* ``summary.md``  -- the report (tables per case and trunk, the paper's claims, docs/model.md
  section 7 against our numbers),
* ``results.npz`` -- every array (states, forces, energies) as blocks over one sample axis,
  and the summaries as JSON (the layout: docs/outputs.md),
* ``results.csv`` -- with ``--csv`` only: the tidy table (one row per case, trunk, method,
  phase and time step; large),
* ``fig11_*.png``, ``fig12_*.png``, ``fig13_*.png``, ``energy_*.png``,
  ``comparison_paper_vs_full.png``, ``consistent_takeoff.png`` (the three methods side by
  side) -- the figures,
* ``run.json``    -- the settings and timings of the run.

All input is checked before any work (exit code 2 with a message naming the option).
The output folder is replaced whole or not at all (``flexspine._atomic.atomic_output_dir``):
the files are written into a temporary folder beside ``--out`` on the same filesystem and
swapped in with renames when everything is written, so a run that fails half-way (exit
code 1), is interrupted (130) or terminated (``SIGTERM``: 143) leaves the previous output
exactly as it was. An existing ``--out`` must be empty or an earlier flexspine output
(it holds the marker file ``.flexspine-output``); a folder with other files is refused,
so that no file of the user's is ever deleted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, TextIO, Tuple, overload

from flexspine._atomic import cli_signal_handling
from flexspine._progress import ProgressBar

__all__ = ["main", "build_parser", "ReproduceSettings", "validate", "reproduce", "ProgressBar", "UsageError",
           "QUICK"]

#: What --quick runs: two speeds, two spine angles (so trends can be evaluated), a coarse step.
QUICK: Dict[str, Any] = {"speeds": (2.5, 7.0), "spine_angles": (-15.0, -55.0), "dt": 1e-3, "dpi": 60}
DEFAULT_OUT = "flexspine-out"
DEFAULT_DPI = 110
#: Smallest step accepted [s] (below it a run takes minutes and gains nothing).
MIN_DT = 1e-5

OUTPUT_FILES = ("summary.md", "results.csv", "results.npz", "run.json")


class UsageError(ValueError):
    """Bad command-line input (exit code 2)."""


class ReproduceSettings:
    """Validated settings of one ``reproduce`` run (made by :func:`validate`).

    Parameters
    ----------
    out : str
        Absolute output folder.
    cases : tuple of Table5Case
        The cases, in Table 5 order.
    spine_angles_deg : tuple of float
        Start spine angles phi_s0 [deg] (the rigid trunk is always added).
    dt : float
        RK4 step [s].
    spine, torques : str
        As for ``flexspine.studies.experiment``.
    dpi : int
        Figure resolution.
    quick, progress : bool
        ``--quick`` given; show the progress bar.
    workers : int or None
        Simulation threads (None: number of CPUs).
    robot : flexspine.Robot, optional
        The robot of ``--robot`` (None: BQR3).
    robot_source : str, optional
        Where the robot came from (recorded in run.json).
    animate : bool
        Also write the animations.
    force_shape : str
        As for ``flexspine.studies.experiment``.
    csv : bool
        Also write ``results.csv`` (the tidy table).
    stride : bool
        Also solve the periodic strides at the cases' speeds (rigid, passive with eq. 21's
        k_s, actuated) for the summary's stride section and ``strides.parquet``.
    equal_limits : str, optional
        A ``flexspine compare-spines`` output folder (its ``results.parquet``) for the claims'
        "equal limits" column.
    """

    def __init__(self, out: str, cases: Tuple[Any, ...], spine_angles_deg: Tuple[float, ...], dt: float,
                 spine: str, torques: str, dpi: int, quick: bool, progress: bool, workers: Optional[int],
                 robot: Any = None, robot_source: Optional[str] = None, animate: bool = False,
                 force_shape: str = "fourier", csv: bool = False, stride: bool = False,
                 equal_limits: Optional[str] = None) -> None:
        self.out = out
        self.cases = cases
        self.spine_angles_deg = spine_angles_deg
        self.dt = dt
        self.spine = spine
        self.torques = torques
        self.dpi = dpi
        self.quick = quick
        self.progress = progress
        self.workers = workers
        self.robot = robot
        self.robot_source = robot_source
        self.animate = animate
        self.csv = csv
        self.stride = stride
        self.equal_limits = equal_limits
        self.force_shape = force_shape

    def as_dict(self) -> Dict[str, Any]:
        """The settings as JSON-ready data (``run.json``'s ``settings``).

        Returns
        -------
        dict
            Output folder, speeds [m/s] and case numbers, spine angles [deg], dt [s], modes,
            dpi, flags, workers and the robot (source, name, parameters).

        Examples
        --------
        >>> args = build_parser().parse_args(["reproduce", "--quick", "--out", "quick-out"])
        >>> d = validate(args).as_dict()
        >>> d["speeds"], d["spine_angles_deg"], d["dt"]
        ([2.5, 7.0], [-15.0, -55.0], 0.001)
        """
        return {"out": self.out, "speeds": [c.v_STx for c in self.cases], "cases": [c.index for c in self.cases],
                "spine_angles_deg": list(self.spine_angles_deg), "dt": self.dt, "spine": self.spine,
                "torques": self.torques, "force_shape": self.force_shape, "dpi": self.dpi, "quick": self.quick,
                "workers": self.workers, "robot": _robot_record(self.robot, self.robot_source), "animate": self.animate,
                "csv": self.csv, "stride": self.stride, "equal_limits": self.equal_limits}


def _robot_record(robot: Any, source: Optional[str]) -> Optional[Dict[str, Any]]:
    """The robot of a run for run.json: its source, name and all parameters."""
    if robot is None:
        return None
    return {"source": source if source is not None else "bqr3 (built in)", "name": robot.name,
            "parameters": robot.to_dict()}


def _robot_option(args: argparse.Namespace) -> Any:
    """The Robot of ``--robot`` (BQR3 when not given); UsageError naming the option otherwise."""
    from flexspine.robot_file import RobotFileError, robot_from_args

    try:
        return robot_from_args(args)
    except RobotFileError as err:
        raise UsageError(f"--robot: {err}") from None


def _add_out(parser: argparse.ArgumentParser, **kwargs: Any) -> None:
    """``-o/--out`` (the one spelling of every command) and the older ``--output`` as a hidden alias."""
    parser.add_argument("-o", "--out", dest="out", **kwargs)
    parser.add_argument("--output", dest="out", help=argparse.SUPPRESS)


def _max_cases_default() -> int:
    from flexspine.sweep.grid import MAX_CASES

    return MAX_CASES


#: Options that take several values (each a number, a comma list or a start:stop:step range).
_LIST_OPTIONS = ("--speeds", "--spine-angles")


def _values_type(option: str):
    """argparse type of one token of a list option: a number, a comma list or a range -> tuple of float."""
    def parse(text: str) -> Tuple[float, ...]:
        from flexspine.sweep.grid import GridError, parse_range

        try:
            return (float(text),)          # one number (a non-finite one is the command's to refuse, by range)
        except ValueError:
            pass
        try:
            return parse_range(text, option)
        except GridError as err:
            message = str(err)
            raise argparse.ArgumentTypeError(message[len(option) + 2:] if message.startswith(option + ": ")
                                             else message) from None
    parse.__name__ = "number, list or range"
    return parse


@overload
def _flat(values: None) -> None: ...
@overload
def _flat(values: Sequence[Any]) -> List[float]: ...
def _flat(values: Optional[Sequence[Any]]) -> Optional[List[float]]:
    """The values of a list option (tuples of :func:`_values_type`, or plain numbers), in order."""
    if values is None:
        return None
    out: List[float] = []
    for v in values:
        if isinstance(v, (tuple, list)):
            out.extend(float(x) for x in v)
        else:
            out.append(float(v))
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``flexspine`` command and its subcommands.

    Subcommands: ``reproduce``, ``export``, ``animate``, ``sweep``, ``sweep-plot``, ``stride``, ``stride-map``.

    Returns
    -------
    argparse.ArgumentParser

    Examples
    --------
    >>> args = build_parser().parse_args(["reproduce", "--speeds", "2.5", "5.2,7", "--dt", "1e-3"])
    >>> args.command, _flat(args.speeds), args.dt, args.spine
    ('reproduce', [2.5, 5.2, 7.0], 0.001, 'prescribed')
    """
    from flexspine.paper.fullmodel import SPINE_MODES, TORQUE_VARIANTS
    from flexspine.robot_file import add_robot_argument

    parser = argparse.ArgumentParser(prog="flexspine", description="Flexible-spine quadruped dynamics and the "
                                     "flight-phase experiment of Jiang et al.")
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="command")
    rep = sub.add_parser("reproduce", help="run the Table 5 experiment: data, figures and report",
                         description="Run the paper's flight-phase experiment (Table 5 x rigid + spine angles, the "
                                     "paper's method and the full model) and write data, figures and summary.md.")
    _add_out(rep, default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT}/)")
    rep.add_argument("--speeds", type=_values_type("--speeds"), nargs="+", metavar="V",
                     help="Table 5 start speeds v_STx to run [m/s]: numbers, comma lists or start:stop:step ranges "
                          "(default: all of 2.5 3.5 5.2 7)")
    rep.add_argument("--spine-angles", type=_values_type("--spine-angles"), nargs="+", metavar="DEG",
                     help="start spine angles phi_s0 [deg], in (-90, 90), not 0: numbers, comma lists or "
                          "start:stop:step ranges (default: -5 -15 -25 -35 -45 -55); the rigid trunk is always "
                          "included")
    rep.add_argument("--dt", type=float, help="RK4 step [s] (default 5e-4; at least 50 steps per take-off)")
    rep.add_argument("--quick", action="store_true",
                     help=f"small run for tests: speeds {QUICK['speeds']}, angles {QUICK['spine_angles']} deg, "
                          f"dt {QUICK['dt']:g} s, low-resolution figures (explicit options win)")
    rep.add_argument("--spine", choices=SPINE_MODES, default="prescribed",
                     help="spine during take-off: eq. 22 imposed (prescribed, default) or the spring alone (passive)")
    rep.add_argument("--torques", choices=TORQUE_VARIANTS, default="fourier",
                     help="inverse dynamics for u_rigid: the Fourier ground force (default) or the whole robot's "
                          "Newton law")
    rep.add_argument("--force-shape", choices=("fourier", "proportional"), default="fourier",
                     help="ground-force shape of the consistent take-off (docs/model.md 8): the paper's eq. 14-15 "
                          "forms (default) or lambda_x = (I_x / I_y) lambda_y")
    rep.add_argument("--dpi", type=int, help=f"figure resolution (default {DEFAULT_DPI})")
    rep.add_argument("--workers", type=int, help="simulation threads (default: number of CPUs)")
    rep.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_robot_argument(rep)
    rep.add_argument("--animate", action="store_true",
                     help="also write animation_case<k>.gif per case: the full model's take-off and flight, one "
                          "panel per trunk (rigid and every spine angle)")
    rep.add_argument("--csv", action="store_true", help="also write results.csv, the tidy table (one row per time "
                                                        "step; large: about 40 MB for the full run)")
    rep.add_argument("--equal-limits", metavar="DIR",
                     help="a flexspine compare-spines output folder: its optima give the claims table's 'equal "
                          "limits' column and open the summary with its answer")
    rep.add_argument("--stride", action=argparse.BooleanOptionalAction, default=None,
                     help="also solve the periodic strides at the speeds (rigid, passive with eq. 21's k_s, actuated; "
                          "docs/stride.md) for the summary's stride section and strides.parquet (default: on, off "
                          "with --quick)")
    _add_export_parser(sub)
    _add_animate_parser(sub)
    _add_sweep_parsers(sub)
    _add_stride_parsers(sub)
    from flexspine.studies.compare_spines import add_parser as _add_compare_spines_parser

    _add_compare_spines_parser(sub)
    parser.subcommands = dict(sub.choices)          # type: ignore[attr-defined]  # for main's required-option check
    return parser


def _add_export_parser(sub: Any) -> None:
    """``flexspine export``: the robot as URDF or MJCF (flexspine.export)."""
    from flexspine.export import FORMATS
    from flexspine.robot_file import add_robot_argument

    exp = sub.add_parser("export", help="write the robot as URDF or MJCF (for Pinocchio, MuJoCo, Drake)",
                         description="Write the planar robot as URDF or MJCF: base as slide x, slide z, hinge; "
                                     "joint qNN = generalised coordinate NN of docs/model.md; hinges about -y, so "
                                     "angles equal the model's (see docs/robot-files.md).")
    exp.add_argument("--format", required=True, choices=FORMATS, help="urdf or mjcf")
    _add_out(exp, metavar="PATH", help="file to write (replaced whole; required)")
    exp.add_argument("--ground", action="store_true",
                     help="mjcf only: add a floor and toe contact spheres (MuJoCo contact with friction)")
    exp.add_argument("--friction", type=float, default=None, help="mjcf --ground: Coulomb friction mu (default 1)")
    add_robot_argument(exp)


def _writable_file(option: str, path: Optional[str]) -> str:
    """Absolute path of an output file that can be written, checked before any work; UsageError otherwise.

    ``flexspine._atomic.check_output_file``: a new file in an existing folder that takes
    new entries (tried, as access bits do not tell: ``/proc``, read-only mounts), or an
    existing regular file; never a folder, a device or a FIFO.
    """
    from flexspine._atomic import OutputError, check_output_file

    if path is None:
        raise UsageError(f"{option} PATH is required")
    try:
        return check_output_file(path, option)
    except OutputError as err:
        raise UsageError(str(err)) from None


def _add_animate_parser(sub: Any) -> None:
    """``flexspine animate``: one take-off and flight as a GIF / MP4 (flexspine.animation)."""
    from flexspine.animation import METHODS
    from flexspine.paper.fullmodel import SPINE_MODES, TORQUE_VARIANTS
    from flexspine.robot_file import add_robot_argument

    ani = sub.add_parser("animate", help="animate one take-off and flight (stick figure, GIF or MP4)",
                         description="Animate the take-off and flight of one Table 5 case and start spine angle: "
                                     "the full model, the paper's method, or both on one time axis.")
    ani.add_argument("--case", type=int, default=3, help="Table 5 case 1..4 (default 3: v_STx = 5.2 m/s)")
    ani.add_argument("--spine-angle", type=float, default=0.0, metavar="DEG",
                     help="start spine angle phi_s0 [deg] in (-90, 90); 0 = the rigid trunk (default)")
    ani.add_argument("--method", choices=METHODS, default="all",
                     help="full (simulated 12-DOF model), paper (eq. 24-26, eq. 9) or all (both; default)")
    _add_out(ani, metavar="PATH", help="output file, .gif or .mp4 (ffmpeg; required)")
    ani.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    ani.add_argument("--speed", type=float, default=0.25,
                     help="real-time factor: motion seconds per animation second (default 0.25, 4x slower)")
    ani.add_argument("--dpi", type=int, default=80, help="resolution; the figure is 8 in wide (default 80)")
    ani.add_argument("--dt", type=float, default=5e-4, help="RK4 step of the simulation [s] (default 5e-4)")
    ani.add_argument("--spine", choices=SPINE_MODES, default="prescribed", help="as for reproduce")
    ani.add_argument("--torques", choices=TORQUE_VARIANTS, default="fourier", help="as for reproduce")
    add_robot_argument(ani)


def run_animate(args: argparse.Namespace) -> Any:
    """Validate every option of ``flexspine animate`` before any work, then simulate and write
    the animation; returns the AnimationInfo (UsageError on bad input).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``animate`` options (:func:`build_parser`).

    Returns
    -------
    flexspine.animation.AnimationInfo
        Path, frames, size [px], fps and real-time factor of the written file.

    Raises
    ------
    UsageError
        Naming the option, for a bad case, spine angle, output path, fps, speed, dpi or dt.

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     args = build_parser().parse_args(["animate", "--case", "1", "--method", "full", "--fps", "2",
    ...                                       "--speed", "1", "--dpi", "20", "--dt", "2e-3",
    ...                                       "-o", os.path.join(d, "takeoff.gif")])
    ...     info = run_animate(args)
    ...     print(os.path.basename(info.path), info.frames)
    takeoff.gif 2
    """
    from flexspine.animation import animate, check_options
    from flexspine.paper import flexible_flight, table5
    from flexspine.paper.fullmodel import check_dt
    from flexspine.gait import gait_laws
    from flexspine.paper.spine import MAX_SPINE_ANGLE

    cases = table5()
    if not 1 <= args.case <= len(cases):
        raise UsageError(f"--case must be a Table 5 case 1..{len(cases)}, got {args.case}")
    case = cases[args.case - 1]
    limit = math.degrees(MAX_SPINE_ANGLE)
    if not (math.isfinite(args.spine_angle) and -limit < args.spine_angle < limit):
        raise UsageError(f"--spine-angle must lie in (-{limit:g}, {limit:g}) deg, got {args.spine_angle:g}")
    if args.out is None:
        raise UsageError("-o/--out PATH is required")
    try:
        path, _, fps, speed, dpi = check_options(args.out, args.fps, args.speed, args.dpi)
        check_dt(args.dt, float(gait_laws(case.v_STx).T_TO), name="--dt")
    except ValueError as err:
        raise UsageError(str(err).replace("path ", "-o ", 1).replace("fps ", "--fps ", 1)
                         .replace("speed ", "--speed ", 1).replace("dpi ", "--dpi ", 1)) from None
    path = _writable_file("-o/--out", path)
    robot = _robot_option(args)
    phi = None if args.spine_angle == 0.0 else math.radians(args.spine_angle)
    run = flexible_flight(case, phi, robot=robot, dt=args.dt, spine=args.spine, torques=args.torques)
    return animate(run, path, method=args.method, fps=fps, speed=speed, dpi=dpi)


def run_export(args: argparse.Namespace) -> str:
    """Validate and run ``flexspine export``; returns the written path (UsageError on bad input).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``export`` options (:func:`build_parser`).

    Returns
    -------
    str
        Absolute path of the written URDF or MJCF file.

    Raises
    ------
    UsageError
        For ``--ground`` / ``--friction`` without ``--format mjcf``, a friction that is not
        finite and > 0, a bad ``--robot`` or an output path that cannot be written.

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = run_export(build_parser().parse_args(["export", "--format", "urdf",
    ...                                                  "-o", os.path.join(d, "bqr3.urdf")]))
    ...     print(os.path.basename(path), os.path.getsize(path) > 0)
    bqr3.urdf True
    >>> run_export(build_parser().parse_args(["export", "--format", "urdf", "--ground", "-o", "x.urdf"]))
    Traceback (most recent call last):
    ...
    flexspine.cli.UsageError: --ground and --friction apply to --format mjcf only
    """
    from flexspine.export import export

    options: Dict[str, Any] = {}
    if args.format != "mjcf" and (args.ground or args.friction is not None):
        raise UsageError("--ground and --friction apply to --format mjcf only")
    if args.friction is not None:
        if not (math.isfinite(args.friction) and args.friction > 0):
            raise UsageError(f"--friction must be a finite coefficient > 0, got {args.friction!r}")
        options["friction"] = args.friction
    robot = _robot_option(args)
    path = _writable_file("-o/--out", args.out)
    return export(robot, path, args.format, ground=args.ground, **options)


def _add_sweep_parsers(sub: Any) -> None:
    """The ``sweep`` and ``sweep-plot`` subcommands (flexspine.sweep)."""
    from flexspine.robot_file import add_robot_argument

    sw = sub.add_parser("sweep", help="sweep the design space on Dask into a Parquet folder",
                        description="Run every case of a grid (the cartesian product of the given axes, or --grid "
                                    "FILE) by each method, in chunks on Dask (a LocalCluster unless --scheduler) or "
                                    "a process pool, into a resumable Parquet folder (one file per chunk). "
                                    "Ranges are start:stop:step (stop included) or comma lists.")
    sw.add_argument("--speeds", metavar="RANGE", nargs="+",
                    help="v_STx [m/s]: numbers, comma lists or ranges, e.g. 2.5:7.0:0.25 or 2.5 3.5 5.2 7 "
                         "(default: the Table 5 speeds)")
    sw.add_argument("--spine-angles", metavar="RANGE", nargs="+",
                    help="phi_s0 [deg]: numbers, comma lists or ranges, e.g. -55:0:5; 0 is the rigid trunk, run "
                         "once whatever --k-s and --spine hold (default: 0,-5,-15,...,-55)")
    sw.add_argument("--k-s", metavar="LIST", help="spine stiffness: law (eq. 21), <f>x (eq. 21 times f) or N m/rad, "
                                                 "e.g. law,0.5x,2x (default law)")
    sw.add_argument("--c", metavar="LIST", help="rear toe position [m], 'table' (Table 5, interpolated in speed) or "
                                               "'solve' (eq. 16 for theta_LA) (default table)")
    sw.add_argument("--theta-la", metavar="RANGE", help="target landing pitch [deg] used by --c solve (default -15)")
    sw.add_argument("--x-la", metavar="LIST", help="landing distance x_LA [m] or 'table' (default table)")
    sw.add_argument("--dt", metavar="LIST", help="RK4 step [s] (default 5e-4)")
    sw.add_argument("--spine", metavar="LIST", help="prescribed and/or passive (default prescribed)")
    sw.add_argument("--torques", metavar="LIST", help="fourier and/or newton (default fourier)")
    sw.add_argument("--param", action="append", default=[], metavar="NAME=RANGE",
                    help="a robot parameter axis, e.g. --param m_bF=12:20:2 --param l1=0.40,0.42 (repeatable)")
    sw.add_argument("--grid", metavar="FILE", help="explicit cases: a CSV or Parquet table whose columns are axes "
                                                  "(instead of the axis options)")
    sw.add_argument("--methods", default="paper,full", metavar="LIST",
                    help="methods to run: paper, full, consistent (default paper,full)")
    _add_out(sw, default="sweep", metavar="DIR", help="output folder (default sweep/); checked before any work")
    sw.add_argument("--max-cases", type=int, metavar="N",
                    help=f"allow a grid of up to N cases (default {_max_cases_default():,}: a larger grid is "
                         f"refused with its count before any work)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler of an existing cluster, tcp://host:8786")
    sw.add_argument("--backend", choices=("dask", "processes"), default="dask",
                    help="dask (default; a LocalCluster unless --scheduler) or a plain process pool")
    sw.add_argument("--workers", type=int, help="worker processes of the local cluster/pool (default: CPU count)")
    sw.add_argument("--chunk-size", type=int, default=256, help="cases per task and per Parquet file (default 256)")
    sw.add_argument("--flight", choices=("closed_form", "rk4"), default="closed_form",
                    help="the locked robot's flight: exact rigid-body motion (default) or RK4")
    sw.add_argument("--overwrite", action="store_true", help="replace a folder that holds another sweep")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_robot_argument(sw)

    sp = sub.add_parser("sweep-plot", help="maps of a sweep folder (heatmaps; an overview page without --z)",
                        description="Draw a metric of a sweep over two axes, flagged cases hatched and failed ones "
                                    "grey; without --z a one-page overview of the standard metrics.")
    sp.add_argument("folder", help="the sweep's output folder")
    sp.add_argument("--x", default="speed", help="axis on x (default speed)")
    sp.add_argument("--y", default="phi_s0", help="axis on y (default phi_s0)")
    sp.add_argument("--z", help="metric to map (e.g. flight_distance); omitted: the overview page")
    sp.add_argument("--method", default="full", help="method whose rows are drawn (default full)")
    sp.add_argument("--where", action="append", default=[], metavar="COLUMN=VALUE",
                    help="hold another axis at a value, e.g. --where k_s_spec=2x (repeatable)")
    sp.add_argument("--mu", type=float, default=1.0, help="friction coefficient for the hatching (default 1.0)")
    sp.add_argument("--kind", choices=("heatmap", "contour"), default="heatmap")
    _add_out(sp, metavar="PATH", help="PNG path, outside the sweep folder (default: beside it, "
                                      "<FOLDER>_map_<z>_<method>.png or <FOLDER>_overview_<method>.png)")
    sp.add_argument("--dpi", type=int, default=110)


def _is_negative_value(tok: str) -> bool:
    """A token such as ``-15``, ``-.5``, ``-1e-3`` or ``-55:0:5`` (a value, not an option)."""
    return len(tok) > 1 and tok[0] == "-" and (tok[1].isdigit() or tok[1] == ".")


def _join_negative_values(argv: List[str]) -> List[str]:
    """Values that start with ``-`` kept with their option (argparse would take ``-55:0:5`` for one).

    ``--c -10`` -> ``--c=-10``; a list option (``_LIST_OPTIONS``) takes every value that
    follows: ``--spine-angles -15 -25`` -> ``--spine-angles=-15,-25`` (``-15 -15`` parses
    too, and is refused as a value given twice).

    Examples
    --------
    >>> _join_negative_values(["reproduce", "--spine-angles", "-15", "-15", "--dt", "-1"])
    ['reproduce', '--spine-angles=-15,-15', '--dt=-1']
    >>> _join_negative_values(["sweep", "--spine-angles", "5", "-55:0:5", "--quick"])
    ['sweep', '--spine-angles=5,-55:0:5', '--quick']
    """
    out: List[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":                                    # everything after it is left as it is
            out.extend(argv[i:])
            break
        if tok.startswith("--") and "=" not in tok:
            if tok in _LIST_OPTIONS:
                j = i + 1
                while j < len(argv) and (_is_negative_value(argv[j]) or not argv[j].startswith("-")):
                    j += 1
                values = argv[i + 1:j]
                if any(_is_negative_value(v) for v in values):
                    out.append(f"{tok}=" + ",".join(values))
                    i = j
                    continue
            elif i + 1 < len(argv) and _is_negative_value(argv[i + 1]):
                out.append(f"{tok}={argv[i + 1]}")
                i += 2
                continue
        out.append(tok)
        i += 1
    return out


def _sweep_grid(args: argparse.Namespace) -> Any:
    """The Grid of ``flexspine sweep``'s options (GridError naming the option).

    The cases are counted before any is made: a grid above ``--max-cases`` (default
    ``flexspine.sweep.grid.MAX_CASES``) is refused with its count.
    """
    from flexspine.sweep.grid import Grid, GridError, parse_list, parse_range

    limit = getattr(args, "max_cases", None)
    if limit is not None and limit < 1:
        raise GridError(f"--max-cases must be an integer >= 1, got {limit}")

    axes: Dict[str, Any] = {}
    numeric = {"speeds": "speed", "spine_angles": "phi_s0", "theta_la": "theta_LA", "dt": "dt"}
    words = {"k_s": "k_s", "spine": "spine", "torques": "torques"}
    mixed = {"c": "c", "x_la": "x_LA"}
    given = [o for o in list(numeric) + list(words) + list(mixed) if getattr(args, o) is not None]
    if args.grid is not None:
        if given or args.param:
            raise GridError("--grid FILE gives the cases; do not combine it with axis options "
                            f"({', '.join('--' + o.replace('_', '-') for o in given) or '--param'})")
        return Grid.from_table(args.grid, max_cases=limit)
    for opt, axis in numeric.items():
        value = getattr(args, opt)
        if value is not None:
            text = ",".join(value) if isinstance(value, (list, tuple)) else value     # nargs="+" options
            axes[axis] = parse_range(text, "--" + opt.replace("_", "-"), limit=limit)
    for opt, axis in words.items():
        if getattr(args, opt) is not None:
            axes[axis] = parse_list(getattr(args, opt), "--" + opt.replace("_", "-"))
    for opt, axis in mixed.items():
        if getattr(args, opt) is not None:
            vals: List[Any] = []
            for w in parse_list(getattr(args, opt), "--" + opt.replace("_", "-")):     # words, numbers, ranges
                if w.lower() in ("table", "solve"):
                    vals.append(w)
                else:
                    vals.extend(parse_range(w, "--" + opt.replace("_", "-"), limit=limit))
            axes[axis] = vals
    for item in args.param:
        if "=" not in item:
            raise GridError(f"--param: expected NAME=RANGE, got {item!r}")
        name, rng = item.split("=", 1)
        name = name.strip()
        if name in axes:
            raise GridError(f"--param: {name} is given twice")
        axes[name] = parse_range(rng, f"--param {name}", limit=limit)
    return Grid(axes, max_cases=limit)


def _sweep_command(args: argparse.Namespace) -> int:
    """``flexspine sweep``: exit 0 done, 2 bad input (before any work), 1 failure, 130 interrupted."""
    from flexspine._atomic import Terminated
    from flexspine.sweep import GridError, StoreError
    from flexspine.sweep.grid import parse_list
    from flexspine.sweep.runner import sweep
    from flexspine.sweep.store import check_folder

    try:
        out = check_folder(args.out, "--out")
        grid = _sweep_grid(args)
        methods = parse_list(args.methods, "--methods")
        if args.workers is not None and not 1 <= args.workers <= 1024:
            raise GridError(f"--workers must lie in 1..1024, got {args.workers}")
        if args.chunk_size < 1:
            raise GridError(f"--chunk-size must be >= 1, got {args.chunk_size}")
        if args.scheduler is not None and args.backend != "dask":
            raise GridError("--scheduler needs --backend dask")
        robot_params = None
        if args.robot is not None:        # the file's parameters; the grid's robot axes override them
            file_robot = _robot_option(args)
            if any(a != 0.0 for a in file_robot.armature):
                raise UsageError(f"--robot {args.robot}: its motors have rotor inertias; the sweep runs a robot's "
                                 "parameters without rotors, so sweep a robot file without rotor_inertia")
            robot_params = {k: v for k, v in file_robot.to_dict().items() if k != "k_s"}
        print(f"flexspine sweep: {len(grid)} cases x {len(methods)} methods into {out}", file=sys.stderr)
        res = sweep(grid, methods=methods, out=out, scheduler=args.scheduler, backend=args.backend,
                    workers=args.workers, chunk_size=args.chunk_size, overwrite=args.overwrite, flight=args.flight,
                    robot=robot_params, progress=not args.no_progress)
    except (GridError, StoreError, UsageError) as err:
        print(f"flexspine sweep: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexspine sweep: interrupted; finished chunks are kept, run the same command to resume",
              file=sys.stderr)
        return 130
    except Terminated as err:
        print(f"flexspine sweep: terminated by signal {err.signum}; finished chunks are kept, run the same command "
              f"to resume", file=sys.stderr)
        return 128 + err.signum
    except Exception as err:
        print(f"flexspine sweep: failed: {type(err).__name__}: {err} (finished chunks are kept)", file=sys.stderr)
        return 1
    t = res.timings
    rate = t["cases_run"] / t["run"] if t.get("run") else 0.0
    print(f"wrote {len(res.files)} Parquet files ({res.manifest['n_cases']} cases) to {res.folder}; "
          f"{t['cases_run']} cases run in {t['run']:.1f} s ({rate:.1f} cases/s)")
    status = res.to_pandas(columns=["status", "reason"])
    failed = status["status"] == "failed"
    if len(status) and failed.all():
        print(f"flexspine sweep: failed: every one of the {len(status)} rows failed, e.g. "
              f"{status['reason'].iloc[0]}", file=sys.stderr)
        return 1
    if failed.any():
        print(f"flexspine sweep: {int(failed.sum())} of {len(status)} rows failed (status 'failed', see 'reason')",
              file=sys.stderr)
    return 0


def _sweep_plot_command(args: argparse.Namespace) -> int:
    """``flexspine sweep-plot``: exit 0 written, 2 bad input."""
    from flexspine.sweep import StoreError
    from flexspine.sweep.plot import plot_sweep
    from flexspine.sweep.store import read_manifest

    where: Dict[str, str] = {}
    for item in args.where:
        if "=" not in item:
            print(f"flexspine sweep-plot: error: --where expects COLUMN=VALUE, got {item!r}", file=sys.stderr)
            return 2
        k, v = item.split("=", 1)
        where[k.strip()] = v.strip()
    if not 20 <= args.dpi <= 600:
        print(f"flexspine sweep-plot: error: --dpi must lie in 20..600, got {args.dpi}", file=sys.stderr)
        return 2
    name = f"map_{args.z}_{args.method}.png" if args.z else f"overview_{args.method}.png"
    folder = os.path.abspath(os.path.expanduser(args.folder))
    # beside the dataset, never into it: pandas.read_parquet(folder) reads every file of the folder
    out = args.out if args.out is not None else f"{folder.rstrip(os.sep)}_{name}"
    try:
        read_manifest(folder)
        out = _writable_file("-o/--out", out)
    except (StoreError, UsageError) as err:
        print(f"flexspine sweep-plot: error: {err}", file=sys.stderr)
        return 2
    real = os.path.realpath(folder)
    if os.path.commonpath([real, os.path.realpath(out)]) == real:
        print(f"flexspine sweep-plot: error: -o/--out {args.out!r} is inside the sweep folder {args.folder!r}, "
              f"which would then no longer open as a Parquet dataset; write it beside the folder", file=sys.stderr)
        return 2
    try:
        plot_sweep(args.folder, x=args.x, y=args.y, z=args.z, method=args.method, where=where, mu=args.mu,
                   kind=args.kind, out=out, dpi=args.dpi)   # a Figure of its own, not held by pyplot
    except (ValueError, StoreError) as err:
        print(f"flexspine sweep-plot: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


def _writable_target(out: str) -> str:
    """Absolute output path after checking it can be written (``_atomic.check_output_dir``); UsageError otherwise."""
    from flexspine._atomic import OutputError, check_output_dir

    try:
        return check_output_dir(out, "-o/--out")
    except OutputError as err:
        raise UsageError(str(err)) from None


def validate(args: argparse.Namespace) -> ReproduceSettings:
    """Check every option of ``reproduce`` before any work; UsageError naming the option otherwise.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``reproduce`` options (:func:`build_parser`); ``--quick`` fills in the
        options not given from QUICK.

    Returns
    -------
    ReproduceSettings

    Raises
    ------
    UsageError
        Naming the option: a speed not of Table 5 or given twice, a spine angle outside
        (-90, 90) deg, zero or given twice, dt not finite, below MIN_DT or too coarse for
        50 steps per take-off, dpi outside 20..600, workers outside 1..256, a bad
        ``--robot``, or an ``--out`` that cannot be written.

    Examples
    --------
    >>> s = validate(build_parser().parse_args(["reproduce", "--speeds", "7", "2.5", "--dt", "1e-3"]))
    >>> [c.v_STx for c in s.cases], s.spine_angles_deg
    ([2.5, 7.0], (-5.0, -15.0, -25.0, -35.0, -45.0, -55.0))
    >>> validate(build_parser().parse_args(["reproduce", "--speeds", "3"]))
    Traceback (most recent call last):
    ...
    flexspine.cli.UsageError: --speeds: 3 m/s is not a Table 5 case; valid speeds are 2.5, 3.5, 5.2, 7 m/s
    """
    from flexspine.paper import table5
    from flexspine.paper.fullmodel import MIN_TAKEOFF_STEPS
    from flexspine.gait import gait_laws
    from flexspine.paper.spine import MAX_SPINE_ANGLE

    all_cases = table5()
    valid_speeds = [c.v_STx for c in all_cases]
    speeds = _flat(args.speeds) if args.speeds is not None else (QUICK["speeds"] if args.quick else valid_speeds)
    chosen = []
    for v in speeds:
        if not math.isfinite(v):
            raise UsageError(f"--speeds: {v!r} is not a finite speed")
        match = [c for c in all_cases if abs(c.v_STx - v) < 1e-9]
        if not match:
            raise UsageError(f"--speeds: {v:g} m/s is not a Table 5 case; valid speeds are "
                             + ", ".join(f"{s:g}" for s in valid_speeds) + " m/s")
        if match[0] in chosen:
            raise UsageError(f"--speeds: {v:g} m/s is given twice")
        chosen.append(match[0])
    if not chosen:
        raise UsageError("--speeds: give at least one Table 5 speed (" + ", ".join(f"{s:g}" for s in valid_speeds)
                         + " m/s)")
    chosen.sort(key=lambda c: c.index)

    angles = _flat(args.spine_angles) if args.spine_angles is not None else (
        QUICK["spine_angles"] if args.quick else (-5.0, -15.0, -25.0, -35.0, -45.0, -55.0))
    limit = math.degrees(MAX_SPINE_ANGLE)
    seen: List[float] = []
    for a in angles:
        if not math.isfinite(a) or not (-limit < a < limit):
            raise UsageError(f"--spine-angles: {a:g} deg is out of range; start spine angles must lie in "
                             f"(-{limit:g}, {limit:g}) deg")
        if a == 0.0:
            raise UsageError("--spine-angles: 0 deg is the rigid trunk, which is always included; give non-zero angles")
        if any(abs(a - b) < 1e-9 for b in seen):
            raise UsageError(f"--spine-angles: {a:g} deg is given twice")
        seen.append(a)

    dt = args.dt if args.dt is not None else (QUICK["dt"] if args.quick else 5e-4)
    if not math.isfinite(dt) or dt <= 0.0:
        raise UsageError(f"--dt must be a finite step > 0 s, got {dt!r}")
    if dt < MIN_DT:
        raise UsageError(f"--dt {dt:g} s is below {MIN_DT:g} s: the run would take very long for no gain")
    shortest = min(chosen, key=lambda c: gait_laws(c.v_STx).T_TO)
    T = gait_laws(shortest.v_STx).T_TO
    if dt > T / MIN_TAKEOFF_STEPS:
        raise UsageError(f"--dt {dt:g} s is too large to resolve the take-off: the {shortest.v_STx:g} m/s case lasts "
                         f"{T:.4f} s and needs at least {MIN_TAKEOFF_STEPS} steps, i.e. --dt <= {T / MIN_TAKEOFF_STEPS:.3g} s")

    dpi = args.dpi if args.dpi is not None else (QUICK["dpi"] if args.quick else DEFAULT_DPI)
    if not 20 <= dpi <= 600:
        raise UsageError(f"--dpi must lie in 20..600, got {dpi}")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise UsageError(f"--workers must lie in 1..256, got {args.workers}")
    robot = _robot_option(args)
    out = _writable_target(args.out)
    return ReproduceSettings(out=out, cases=tuple(chosen), spine_angles_deg=tuple(seen), dt=float(dt),
                             spine=args.spine, torques=args.torques, dpi=int(dpi), quick=bool(args.quick),
                             progress=not args.no_progress, workers=args.workers, robot=robot,
                             robot_source=getattr(args, "robot", None), animate=bool(getattr(args, "animate", False)),
                             force_shape=args.force_shape, csv=bool(getattr(args, "csv", False)),
                             stride=bool(args.quick is False if getattr(args, "stride", None) is None else args.stride),
                             equal_limits=_equal_limits_folder(getattr(args, "equal_limits", None)))


def reproduce(settings: ReproduceSettings, *, stderr: Optional[TextIO] = None) -> Dict[str, Any]:
    """Run the experiment and write every output of the module docstring into ``settings.out``.

    The folder is replaced whole or not at all: on failure nothing is left in
    ``settings.out`` from this run.

    Parameters
    ----------
    settings : ReproduceSettings
        From :func:`validate`.
    stderr : file-like, optional
        Stream of the progress bar (default ``sys.stderr``).

    Returns
    -------
    dict
        ``result`` (the ExperimentResult), ``files`` (the written paths, sorted by name)
        and ``timings`` (seconds per stage).

    Raises
    ------
    flexspine._atomic.OutputError
        If ``settings.out`` cannot be replaced (e.g. it filled with other files meanwhile).

    Examples
    --------
    One case, one spine angle, a coarse step and small figures:

    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     s = validate(build_parser().parse_args(["reproduce", "--speeds", "2.5", "--spine-angles", "-25",
    ...                                             "--dt", "2e-3", "--dpi", "20", "--workers", "1",
    ...                                             "--no-progress", "--no-stride", "--out", os.path.join(d, "out")]))
    ...     out = reproduce(s)
    ...     print(len(out["files"]), sorted(os.listdir(s.out))[-4:])
    13 ['fig13_ground_force_paper.png', 'results.npz', 'run.json', 'summary.md']
    """
    import math as _math

    from flexspine import plots
    from flexspine._atomic import MARKER, atomic_output_dir
    from flexspine._provenance import provenance
    from flexspine.studies.reproduce import experiment
    from flexspine.studies.report import write_summary

    t0 = time.perf_counter()
    bar = ProgressBar(stream=stderr, enabled=settings.progress)
    timings: Dict[str, float] = {}
    with atomic_output_dir(settings.out, what="flexspine reproduce") as tmp:
        bar.update(0.0, "starting")
        result = experiment(cases=settings.cases, spine_angles=[_math.radians(a) for a in settings.spine_angles_deg],
                            dt=settings.dt, spine=settings.spine, torques=settings.torques, workers=settings.workers,
                            robot=settings.robot, progress=bar.stage(0.0, 0.25),
                            force_shape=getattr(settings, "force_shape", "fourier"))
        t_exp = time.perf_counter()
        bar.update(0.25, "writing results.npz")
        result.save_npz(os.path.join(tmp, "results.npz"))
        data_files = ["results.npz", "run.json"]
        if getattr(settings, "csv", False):
            bar.update(0.30, "writing results.csv")
            result.save_csv(os.path.join(tmp, "results.csv"))
            data_files.insert(0, "results.csv")
        t_data = time.perf_counter()
        figures = plots.save_figures(result, tmp, dpi=settings.dpi, progress=bar.stage(0.35, 0.8 if settings.animate
                                                                                         else 0.95))
        t_fig = time.perf_counter()
        stride_lines: Optional[List[str]] = None
        if getattr(settings, "stride", False):
            from flexspine.robot import Robot
            from flexspine.stride.family import write_family
            from flexspine.studies.stride_section import stride_section

            bar.update(0.8, "solving the periodic strides")
            stride_lines, stride_rows = stride_section(settings.robot if settings.robot is not None else Robot.bqr3(),
                                                       sorted({c.v_STx for c in settings.cases}), max_iter=15)
            write_family(stride_rows, os.path.join(tmp, "strides.parquet"))
            data_files.append("strides.parquet")
            timings["strides"] = time.perf_counter() - t_fig
        animations: List[str] = []
        if settings.animate:
            from flexspine.animation import save_case_animations

            animations = list(save_case_animations(result, tmp, progress=bar.stage(0.8, 0.95)).values())
        timings.update(result.timings)
        timings.update({"data_files": t_data - t_exp, "figures": t_fig - t_data})
        if settings.animate:
            timings["animations"] = time.perf_counter() - t_fig
        run = dict(provenance())
        run.update({"settings": settings.as_dict(), "timings": timings})
        bar.update(0.95, "writing summary.md")
        timings["run"] = time.perf_counter() - t0
        result.timings["run"] = timings["run"]
        eq_verdicts, eq_answer = None, None
        eq_folder: Optional[str] = getattr(settings, "equal_limits", None)
        if eq_folder:
            from flexspine._extras import require
            from flexspine.studies.compare_spines import equal_limits_verdicts, plain_answer

            table = require("pandas", user="reproduce --equal-limits").read_parquet(
                os.path.join(eq_folder, "results.parquet"))
            eq_verdicts, eq_answer = equal_limits_verdicts(table), plain_answer(table)
        write_summary(result, os.path.join(tmp, "summary.md"), figures=figures,
                      files=[os.path.join(tmp, f) for f in data_files] + animations, stride_lines=stride_lines,
                      equal_limits=eq_verdicts, equal_limits_answer=eq_answer)
        with open(os.path.join(tmp, "run.json"), "w") as fh:
            json.dump(run, fh, indent=2)
        names = sorted(n for n in os.listdir(tmp) if n != MARKER)
    files = [os.path.join(settings.out, n) for n in names]
    bar.update(1.0, f"done: {settings.out}")
    return {"result": result, "files": files, "timings": timings}


# ----------------------------------------------------------------------------- stride commands
#: Spines of the stride commands.
STRIDE_SPINES = ("rigid", "passive", "actuated")
#: Default output folders of the stride commands.
DEFAULT_STRIDE_OUT = "flexspine-stride"
DEFAULT_STRIDE_MAP_OUT = "flexspine-stride-map"


def _add_stride_parsers(sub: Any) -> None:
    """``flexspine stride`` (one periodic stride) and ``flexspine stride-map`` (a family over speed and k_s)."""
    from flexspine.robot_file import add_robot_argument

    st = sub.add_parser("stride", help="find one periodic bound and draw it (figures, a GIF of several strides)",
                        description="Find the periodic bound of the planar model at an average speed (section just "
                                    "after the back touch-down) and write its figures, a GIF of several strides and "
                                    "stride.json. No periodic stride: exit 1 with the solver's reason, nothing written.")
    st.add_argument("--speed", type=float, default=3.5, help="average speed [m/s] (default 3.5)")
    st.add_argument("--spine", choices=STRIDE_SPINES, default="passive",
                    help="rigid (locked at 0), passive (spring k_s) or actuated (default passive)")
    st.add_argument("--k-s", default="law", metavar="K",
                    help="passive spring: 'law' (eq. 21 at the speed, default), a factor of it ('2x'), or N m/rad")
    _add_out(st, default=DEFAULT_STRIDE_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_STRIDE_OUT}/)")
    st.add_argument("--strides", type=int, default=3, help="strides in the GIF, 1..50 (default 3; 0: no GIF)")
    st.add_argument("--dt", type=float, default=5e-4, help="RK4 step [s] (default 5e-4)")
    st.add_argument("--dpi", type=int, default=DEFAULT_DPI, help=f"figure resolution (default {DEFAULT_DPI})")
    add_robot_argument(st)
    sm = sub.add_parser("stride-map", help="periodic bounds over speed and spine stiffness: Parquet table and maps",
                        description="Solve periodic bounds over a (speed, k_s) grid by natural-parameter "
                                    "continuation for each spine; write family.parquet (infeasible points as rows "
                                    "with their reason) and one map figure per spine.")
    sm.add_argument("--speeds", type=_values_type("--speeds"), nargs="+", metavar="V",
                    help="average speeds [m/s]: numbers, comma lists or start:stop:step ranges (default 2.5:7:0.5)")
    sm.add_argument("--k-s", default="0.25x:4x:9", metavar="K",
                    help="stiffnesses: factors of eq. 21 ('Ax:Bx:N' N factors log-spaced, '1x,2x', 'law') or N m/rad "
                         "('200,400'); default 0.25x:4x:9")
    sm.add_argument("--spine", default="passive,actuated,rigid", metavar="S",
                    help="comma list of rigid, passive, actuated (default all three)")
    _add_out(sm, default=DEFAULT_STRIDE_MAP_OUT, metavar="DIR",
             help=f"output folder (default {DEFAULT_STRIDE_MAP_OUT}/)")
    sm.add_argument("--workers", type=int, default=1, help="processes for the k_s lines (default 1)")
    sm.add_argument("--dt", type=float, default=5e-4, help="RK4 step [s] (default 5e-4)")
    sm.add_argument("--dpi", type=int, default=DEFAULT_DPI, help=f"figure resolution (default {DEFAULT_DPI})")
    add_robot_argument(sm)


def _equal_limits_folder(folder: Optional[str]) -> Optional[str]:
    """``--equal-limits DIR``: a compare-spines output folder with its results.parquet (UsageError otherwise)."""
    if folder is None:
        return None
    if not os.path.isfile(os.path.join(folder, "results.parquet")):
        raise UsageError(f"--equal-limits must be a flexspine compare-spines output folder (with results.parquet), "
                         f"got {folder!r}")
    return folder


def _compare_spines_command(args: argparse.Namespace) -> int:
    """``flexspine compare-spines``: exit 0 written, 2 bad input, 1 failed, 130 interrupted (nothing written)."""
    from flexspine._atomic import Terminated
    from flexspine.studies.compare_spines import run

    try:
        files = run(args)
    except (UsageError, ValueError) as err:
        print(f"flexspine compare-spines: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexspine compare-spines: interrupted; nothing was written", file=sys.stderr)
        return 130
    except Terminated as err:
        print(f"flexspine compare-spines: terminated by signal {err.signum}; nothing was written", file=sys.stderr)
        return 128 + err.signum
    except Exception as err:
        print(f"flexspine compare-spines: failed: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    print(f"wrote {len(files)} files to {args.out}: {', '.join(os.path.basename(f) for f in files)}")
    return 0


def parse_k_s(text: str, option: str = "--k-s") -> Tuple[str, List[float]]:
    """``("factor", [...])`` (of eq. 21) or ``("absolute", [...])`` [N m/rad] from a --k-s value.

    Parameters
    ----------
    text : str
        ``law``, ``2x``, ``Ax:Bx:N`` (N factors from A to B, log-spaced), a comma list of
        factors (``1x,2x``) or of stiffnesses (``200,400``).
    option : str
        The option's name, for messages.

    Returns
    -------
    (str, list of float)

    Raises
    ------
    UsageError
        A value that is none of these, not finite, or not > 0 (factors) / >= 0 (stiffnesses).

    Examples
    --------
    >>> parse_k_s("0.25x:4x:5")
    ('factor', [0.25, 0.5, 1.0, 2.0, 4.0])
    >>> parse_k_s("law"), parse_k_s("300,500")
    (('factor', [1.0]), ('absolute', [300.0, 500.0]))
    """
    t = str(text).strip().lower()
    if t == "law":
        return "factor", [1.0]
    parts = t.split(":")
    try:
        if len(parts) == 3 and parts[0].endswith("x") and parts[1].endswith("x"):
            a, b = float(parts[0][:-1]), float(parts[1][:-1])
            n = int(parts[2])
            if not (math.isfinite(a) and math.isfinite(b) and a > 0.0 and b > 0.0 and 1 <= n <= 1000):
                raise ValueError
            vals = [a] if n == 1 else [round(a * (b / a) ** (k / (n - 1)), 12) for k in range(n)]
            return "factor", vals
        items = [s.strip() for s in t.split(",") if s.strip()]
        if not items or len(parts) != 1:
            raise ValueError
        if all(s.endswith("x") for s in items):
            vals = [float(s[:-1]) for s in items]
            if not all(math.isfinite(v) and v > 0.0 for v in vals):
                raise ValueError
            return "factor", vals
        vals = [float(s) for s in items]
        if not all(math.isfinite(v) and v >= 0.0 for v in vals):
            raise ValueError
        return "absolute", vals
    except ValueError:
        raise UsageError(f"{option}: expected 'law', a factor of eq. 21 ('2x'), 'Ax:Bx:N' (A, B > 0, N in 1..1000), "
                         f"a comma list of factors ('1x,2x') or of stiffnesses >= 0 N m/rad ('200,400'), got {text!r}") \
            from None


def _stride_common(args: argparse.Namespace) -> Any:
    if not (math.isfinite(args.dt) and 1e-6 <= args.dt <= 5e-3):
        raise UsageError(f"--dt must be in [1e-06, 0.005] s, got {args.dt:g}")
    if not 20 <= args.dpi <= 600:
        raise UsageError(f"--dpi must be in 20..600, got {args.dpi}")
    return _robot_option(args)


def run_stride(args: argparse.Namespace) -> Dict[str, Any]:
    """``flexspine stride``: validate, solve the periodic stride, write its folder.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`build_parser`.

    Returns
    -------
    dict
        ``orbit``, ``files`` (paths written), ``k_s``.

    Raises
    ------
    UsageError
        A bad option (named).
    RuntimeError
        No periodic stride (the solver's reason); nothing written.
    """
    from flexspine._atomic import atomic_output_dir, check_output_dir
    from flexspine.numerics.periodic import PeriodicOrbitError
    from flexspine.stride import StrideMap, find_periodic_stride
    from flexspine.stride.family import k_s_law
    from flexspine.stride.periodic import SPEED_RANGE

    robot = _stride_common(args)
    if not (math.isfinite(args.speed) and SPEED_RANGE[0] <= args.speed <= SPEED_RANGE[1]):
        raise UsageError(f"--speed must be in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, got {args.speed:g}")
    if not 0 <= args.strides <= 50:
        raise UsageError(f"--strides must be in 0..50, got {args.strides}")
    kind, values = parse_k_s(args.k_s)
    if len(values) != 1:
        raise UsageError(f"--k-s: one stiffness for a single stride, got {len(values)} ({args.k_s!r})")
    check_output_dir(args.out, "--out")
    k_s = values[0] * k_s_law(robot, args.speed) if kind == "factor" else values[0]
    model = robot if args.spine == "rigid" else robot.replace(k_s=k_s)
    try:
        if args.spine == "actuated":
            from flexspine.stride.family import actuated_stride

            orbit = actuated_stride(model, args.speed, dt=args.dt)
        else:
            orbit = find_periodic_stride(model, args.speed, spine=args.spine, dt=args.dt)
    except PeriodicOrbitError as err:
        raise RuntimeError(f"no periodic stride at {args.speed:g} m/s ({args.spine} spine"
                           f"{'' if args.spine == 'rigid' else f', k_s = {k_s:.4g} N m/rad'}): {err}") from None
    from flexspine.studies.stride_plots import save_stride_figures, stride_animation

    with atomic_output_dir(args.out, what="flexspine stride") as tmp:
        figures = save_stride_figures(orbit, model, tmp, dpi=args.dpi)
        files = list(figures.values())
        if args.strides:
            smap = StrideMap(model, **orbit.map_options)
            z, p, records = smap.vector(orbit.state), orbit.params.to_vector(), []
            for _ in range(args.strides):
                z = smap(z, p)
                records.append(smap.last_record)
            stride_animation(model, records, os.path.join(tmp, "strides.gif"), dpi=max(20, min(args.dpi, 80)))
            files.append(os.path.join(tmp, "strides.gif"))
        summary = {
            "speed": orbit.average_speed, "spine": orbit.spine, "k_s": float(model.k_s),
            "state": {k: float(v) for k, v in zip(orbit.state.FIELDS, orbit.state.to_vector())},
            "params": {k: float(v) for k, v in zip(orbit.params.FIELDS, orbit.params.to_vector())},
            "residual": orbit.residual, "multipliers_abs": [float(abs(m)) for m in orbit.multipliers],
            "spectral_radius": orbit.spectral_radius, "stable": orbit.stable, "stride_length": orbit.stride_length,
            "stride_time": orbit.stride_time, "cost_of_transport": orbit.cost_of_transport,
            "phi_s0_deg": math.degrees(orbit.phi_s0), "spring_energy": orbit.spring_energy,
            "spring_restored": orbit.spring_restored, "flags": list(orbit.flags),
            "observed_growth": orbit.returns.growth_rate,
        }
        with open(os.path.join(tmp, "stride.json"), "w") as fh:
            json.dump(summary, fh, indent=2)
        files.append(os.path.join(tmp, "stride.json"))
        names = [os.path.basename(f) for f in files]
    return {"orbit": orbit, "files": [os.path.join(args.out, n) for n in names], "k_s": float(model.k_s)}


def run_stride_map(args: argparse.Namespace) -> Dict[str, Any]:
    """``flexspine stride-map``: validate, solve the families, write family.parquet and the maps.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`build_parser`.

    Returns
    -------
    dict
        ``rows`` (every spine's), ``files``.

    Raises
    ------
    UsageError
        A bad option (named).
    """
    from flexspine._atomic import atomic_output_dir, check_output_dir
    from flexspine.stride.family import stride_family, write_family
    from flexspine.stride.periodic import SPEED_RANGE

    robot = _stride_common(args)
    speeds = _flat(args.speeds) if args.speeds is not None else [2.5 + 0.5 * k for k in range(10)]
    if not speeds or not all(math.isfinite(v) and SPEED_RANGE[0] <= v <= SPEED_RANGE[1] for v in speeds):
        raise UsageError(f"--speeds must be in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, got {speeds}")
    if len(set(speeds)) != len(speeds):
        raise UsageError(f"--speeds names a speed twice: {speeds}")
    spines = [s.strip() for s in str(args.spine).split(",") if s.strip()]
    bad = [s for s in spines if s not in STRIDE_SPINES]
    if not spines or bad or len(set(spines)) != len(spines):
        raise UsageError(f"--spine must be a comma list of distinct {STRIDE_SPINES}, got {args.spine!r}")
    kind, values = parse_k_s(args.k_s)
    if not 1 <= args.workers <= 256:
        raise UsageError(f"--workers must be in 1..256, got {args.workers}")
    check_output_dir(args.out, "--out")
    from flexspine.studies.stride_plots import fig_family_maps

    rows: List[Dict[str, Any]] = []
    with atomic_output_dir(args.out, what="flexspine stride-map") as tmp:
        files = []
        for spine in spines:
            kw: Dict[str, Any] = {"k_s_factors": values} if kind == "factor" else {"k_s": values}
            part = stride_family(robot, speeds, spine=spine, workers=args.workers, dt=args.dt, **kw)
            rows += part
            fig = fig_family_maps(part, title=f"{spine} spine: {sum(r['status'] == 'ok' for r in part)} of "
                                              f"{len(part)} points periodic")
            path = os.path.join(tmp, f"maps_{spine}.png")
            fig.savefig(path, dpi=args.dpi)
            files.append(path)
        write_family(rows, os.path.join(tmp, "family.parquet"))
        files.append(os.path.join(tmp, "family.parquet"))
        names = [os.path.basename(f) for f in files]
    return {"rows": rows, "files": [os.path.join(args.out, n) for n in names]}


def _stride_command(args: argparse.Namespace) -> int:
    """Run ``stride`` or ``stride-map`` with the exit codes of the other commands."""
    from flexspine._atomic import Terminated

    name = args.command
    kept = f"{args.out} is as before" if os.path.isdir(args.out) else f"nothing was written to {args.out}"
    try:
        out = run_stride(args) if name == "stride" else run_stride_map(args)
    except UsageError as err:
        print(f"flexspine {name}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flexspine {name}: interrupted; {kept}", file=sys.stderr)
        return 130
    except Terminated as err:
        print(f"flexspine {name}: terminated by signal {err.signum}; {kept}", file=sys.stderr)
        return 128 + err.signum
    except Exception as err:
        print(f"flexspine {name}: failed: {type(err).__name__}: {err} ({kept})", file=sys.stderr)
        return 1
    if name == "stride":
        o = out["orbit"]
        print(f"periodic stride: {o.average_speed:.4g} m/s, {o.spine} spine, phi_s0 = {math.degrees(o.phi_s0):.4g} deg, "
              f"|lambda|max {o.spectral_radius:.4g}, CoT {o.cost_of_transport:.4g}; wrote {len(out['files'])} files to "
              f"{args.out}")
    else:
        ok = sum(r["status"] == "ok" for r in out["rows"])
        print(f"stride map: {ok} of {len(out['rows'])} points periodic; wrote {len(out['files'])} files to {args.out}")
    return 0


@cli_signal_handling()  # SIGTERM / SIGHUP raise Terminated during the command's run only
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``flexspine`` console script; returns the exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 for bad input (the message on stderr names the option), 1 when a
        run fails half-way, 130 when interrupted, 128 + signal when terminated.

    Examples
    --------
    >>> main(["--version"])
    flexspine ...
    0
    >>> main(["reproduce", "--speeds", "3"])      # the message goes to stderr
    2
    """
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(list(sys.argv[1:] if argv is None else argv)))
    if args.command in ("export", "animate") and args.out is None:   # required, under either spelling
        parser.subcommands[args.command].error(  # type: ignore[attr-defined]  # set by build_parser
            "the following arguments are required: -o/--out")
    if args.version:
        from flexspine import __version__

        print(f"flexspine {__version__}")
        return 0
    if args.command == "sweep":
        return _sweep_command(args)
    if args.command == "sweep-plot":
        return _sweep_plot_command(args)
    if args.command in ("stride", "stride-map"):
        return _stride_command(args)
    if args.command == "compare-spines":
        return _compare_spines_command(args)
    if args.command == "export":
        from flexspine._atomic import Terminated

        try:
            path = run_export(args)
        except UsageError as err:
            print(f"flexspine export: error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("flexspine export: interrupted; the output file is untouched", file=sys.stderr)
            return 130
        except Terminated as err:
            print(f"flexspine export: terminated by signal {err.signum}; the output file is untouched",
                  file=sys.stderr)
            return 128 + err.signum
        except Exception as err:          # the work failed (the file is written whole or not at all)
            print(f"flexspine export: failed: {type(err).__name__}: {err}", file=sys.stderr)
            return 1
        print(f"wrote {path}")
        return 0
    if args.command == "animate":
        from flexspine._atomic import Terminated

        try:
            info = run_animate(args)
        except UsageError as err:
            print(f"flexspine animate: error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("flexspine animate: interrupted; the output file is untouched", file=sys.stderr)
            return 130
        except Terminated as err:
            print(f"flexspine animate: terminated by signal {err.signum}; the output file is untouched",
                  file=sys.stderr)
            return 128 + err.signum
        except Exception as err:          # the work failed (the file is written whole or not at all)
            print(f"flexspine animate: failed: {type(err).__name__}: {err}", file=sys.stderr)
            return 1
        print(f"wrote {info.path}: {info.frames} frames, {info.size[0]}x{info.size[1]} px, {info.fps:g} fps, "
              f"{info.speed:g} x real time")
        return 0
    if args.command != "reproduce":
        parser.print_help(sys.stderr)
        return 2
    try:
        settings = validate(args)
    except UsageError as err:
        print(f"flexspine reproduce: error: {err}", file=sys.stderr)
        return 2
    from flexspine._atomic import Terminated

    kept = (f"{settings.out} is as before" if os.path.isdir(settings.out) else f"nothing was written to {settings.out}")
    try:
        out = reproduce(settings)
    except KeyboardInterrupt:
        print(f"flexspine reproduce: interrupted; {kept}", file=sys.stderr)
        return 130
    except Terminated as err:
        print(f"flexspine reproduce: terminated by signal {err.signum}; {kept}", file=sys.stderr)
        return 128 + err.signum
    except Exception as err:  # a failure half-way: the temporary folder is removed, --out untouched
        print(f"flexspine reproduce: failed: {type(err).__name__}: {err} ({kept})", file=sys.stderr)
        return 1
    t = out["timings"]
    print(f"wrote {len(out['files'])} files to {settings.out} in {t['run']:.1f} s "
          f"(simulations {t['simulations']:.2f} s, figures {t['figures']:.1f} s); see summary.md")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
