"""The package in its user's process: what ``pip install flexspine`` needs (numpy alone) and
what each extra brings, the message when one is missing, no matplotlib backend switch and
no figure registered in pyplot, no fork for the figure workers, short reprs of the results."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest

import flexspine

ROOT = Path(__file__).resolve().parents[1]

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]

#: Blocks the optional modules in a child interpreter, as if only numpy were installed.
_WITHOUT_EXTRAS = textwrap.dedent("""
    import sys, importlib.abc
    BLOCKED = {"matplotlib", "PIL", "pandas", "pyarrow", "dask", "distributed", "scipy", "casadi"}
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None
    sys.meta_path.insert(0, Block())
""")


def _run(code: str, env: dict = None) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env=env, cwd=str(ROOT / "tests"))
    assert p.returncode == 0, p.stdout + p.stderr
    return p


def test_dependencies_are_numpy_alone_and_the_extras_are_split():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert [d.split(">")[0].split(";")[0].strip() for d in meta["dependencies"]] == ["numpy", "tomli"]
    assert "python_version < '3.11'" in meta["dependencies"][1]
    extras = meta["optional-dependencies"]
    names = {k: [d.split(">")[0].split("[")[0].split("<")[0].strip() for d in v] for k, v in extras.items()}
    assert set(names["plot"]) == {"matplotlib", "Pillow"}
    assert set(names["sweep"]) == {"dask", "pyarrow", "pandas"} and "dask[distributed]" in extras["sweep"][0]
    assert extras["all"] == ["flexspine[plot,sweep,numerics,optimize]"]
    assert set(names["numerics"]) == {"scipy"}
    assert set(names["optimize"]) == {"casadi", "scipy"}
    assert set(names["docs"]) == {"sphinx", "numpydoc", "myst-parser"}
    assert set(names["dist"]) == {"maturin", "ziglang", "auditwheel", "packaging"}
    for name, entries in names.items():
        assert len(entries) == len(set(entries)), f"extra {name!r} lists a package twice: {entries}"
    assert not set(names["test"]) & (set(names["docs"]) | set(names["dist"]))


def test_the_readme_commands_install_every_extra_they_need():
    readme = (ROOT / "README.md").read_text()
    assert ('python3 -m pip install ".[all]" && flexspine reproduce --equal-limits results/compare-spines-100-robots '
            '--out flexspine-out') in readme
    assert 'python3 -m pip install ".[all,test,docs,dist]" && cargo test' in readme


def test_the_core_imports_and_runs_with_numpy_alone():
    p = _run(_WITHOUT_EXTRAS + textwrap.dedent("""
        import math, flexspine
        from flexspine import paper, takeoff, animation
        from flexspine.paper import table5, flexible_flight
        res = flexible_flight(table5()[0], math.radians(-25), dt=2e-3)
        plan = flexspine.plan_takeoff_for_case(table5()[0], None)
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
        print("loaded", loaded)
        for what, call in (("flexspine.plots", lambda: __import__("flexspine.plots")),
                           ("flexspine.sweep.plot", lambda: flexspine.plot_sweep("nowhere")),
                           ("flexspine.animation", lambda: animation.animate(res, "x.gif"))):
            try:
                call()
            except ImportError as err:
                print(what, "->", err)
            else:
                print(what, "-> no error")
    """))
    out = p.stdout
    assert "loaded []" in out
    assert "flexspine.plots -> flexspine.plots needs matplotlib: pip install 'flexspine[plot]'" in out
    assert "flexspine.sweep.plot -> flexspine.sweep.plot needs pandas: pip install 'flexspine[sweep]'" in out
    assert "flexspine.animation -> flexspine.animation needs " in out and "'flexspine[plot]'" in out


def test_require_names_the_extra_and_keeps_other_import_errors(tmp_path, monkeypatch):
    from flexspine._extras import require

    assert require("math") is math
    with pytest.raises(ImportError, match=r"^flexspine\.x needs flexspine_no_such_module: "
                                          r"pip install 'flexspine\[plot\]'$") as info:
        require("flexspine_no_such_module", "plot", user="flexspine.x")
    assert isinstance(info.value.__cause__, ImportError)
    p = _run(_WITHOUT_EXTRAS + textwrap.dedent("""
        from flexspine._extras import require
        for module in ("PIL.Image", "pyarrow.parquet", "distributed"):
            try:
                require(module)
            except ImportError as err:
                print(err)
    """))
    assert p.stdout.splitlines() == ["flexspine needs Pillow: pip install 'flexspine[plot]'",
                                     "flexspine needs pyarrow: pip install 'flexspine[sweep]'",
                                     "flexspine needs dask[distributed]: pip install 'flexspine[sweep]'"]
    p = _run(_WITHOUT_EXTRAS + textwrap.dedent("""
        import flexspine
        from flexspine.optimize.nlp import NLProblem, solve_nlp
        try:
            import numpy as np
            prob = NLProblem(names=("x",), lower=np.array([-1.0]), upper=np.array([1.0]), scale=np.array([1.0]),
                             evaluate=lambda x: (float(x[0] ** 2), x[:0]), g_lower=np.zeros(0), g_upper=np.zeros(0))
            solve_nlp(prob, [0.5])
        except ImportError as err:
            print(err)
    """))
    assert p.stdout.splitlines() == ["flexspine.optimize needs casadi: pip install 'flexspine[optimize]'"]
    # a module that is there but fails inside (a dependency of its own missing) keeps its error
    (tmp_path / "flexspine_broken_pkg").mkdir()
    (tmp_path / "flexspine_broken_pkg" / "__init__.py").write_text("import flexspine_missing_dependency\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="flexspine_missing_dependency") as info:
        require("flexspine_broken_pkg", "plot")
    assert "pip install" not in str(info.value)


def test_no_backend_switch_and_no_figure_in_pyplot():
    env = dict(os.environ, MPLBACKEND="svg")
    p = _run(textwrap.dedent("""
        import sys, math, tempfile, os
        import matplotlib
        import flexspine.plots, flexspine.animation, flexspine.sweep.plot
        from flexspine.paper import table5
        from flexspine.studies import experiment
        print("after import", matplotlib.rcParams["backend"])
        res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
                         compare_variants=False, consistent=False, workers=1)
        fig = flexspine.plots.fig11_trajectory(res, "full")
        with tempfile.TemporaryDirectory() as d:
            fig.savefig(os.path.join(d, "a.png"))
            flexspine.plots.save_figures(res, d, dpi=20, workers=1)
        import pandas as pd
        df = pd.DataFrame({"case_id": [0, 1], "method": "full", "status": "ok", "speed": [2.5, 3.5],
                           "phi_s0": [-15.0, -15.0], "flight_distance": [0.3, 0.5]})
        flexspine.plot_sweep(df, z="flight_distance")
        print("after figures", matplotlib.rcParams["backend"], "matplotlib.pyplot" in sys.modules)
    """), env=env)
    assert "after import svg" in p.stdout
    assert "after figures svg False" in p.stdout


@pytest.fixture(scope="module")
def small():
    from flexspine.paper import table5
    from flexspine.studies import experiment

    return experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
                      compare_variants=False, consistent=False, workers=1)


def test_figure_workers_are_not_forks(small, tmp_path, monkeypatch):
    from PIL import Image

    from flexspine import plots

    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    plots.save_figures(small, str(one), dpi=30, workers=1)

    def no_fork(*args, **kwargs):
        raise AssertionError("os.fork called: the figure workers must not be forks of this process")

    monkeypatch.setattr(os, "fork", no_fork)
    seen = []
    paths = plots.save_figures(small, str(two), dpi=30, workers=2, progress=lambda d, n, label: seen.append((d, n)))
    assert sorted(seen) == [(d, len(paths)) for d in range(1, len(paths) + 1)]
    for key, path in paths.items():
        a = np.asarray(Image.open(one / os.path.basename(path)))
        b = np.asarray(Image.open(path))
        assert a.shape == b.shape and np.array_equal(a, b), key


def test_a_result_that_does_not_pickle_is_rendered_here(small, tmp_path):
    from flexspine import plots

    class View:                    # a local class: pickle cannot find it
        def __getattr__(self, name):
            return getattr(small, name)

    seen = []
    paths = plots.save_figures(View(), str(tmp_path), dpi=20, workers=2, progress=lambda d, n, label: seen.append(d))
    assert seen == list(range(1, len(paths) + 1)) and all(os.path.isfile(p) for p in paths.values())


def test_a_failing_figure_worker_is_reported(tmp_path):
    from flexspine import plots
    from flexspine._figure_worker import Workers

    with Workers(types.SimpleNamespace(cases=(), runs={}), [["fig11_paper"]], str(tmp_path), 20) as pool:
        with pytest.raises(RuntimeError, match=r"(?s)rendering fig11_paper failed in a worker process.*Error"):
            list(pool.wait())
    with pytest.raises(Exception):  # noqa: B017 -- this process's own share fails as with workers=1
        plots.save_figures(types.SimpleNamespace(cases=(), runs={}), str(tmp_path), dpi=20, workers=2)
    with pytest.raises(ValueError, match="workers"):
        plots.save_figures(types.SimpleNamespace(), str(tmp_path), workers=0)


def test_result_reprs_are_short():
    from flexspine.paper import flexible_flight, table5

    res = flexible_flight(table5()[0], math.radians(-25), dt=2e-3)
    text = repr(res)
    assert len(text) < 1500 and text.count("\n") < 12, text
    assert text.startswith("FlexibleFlightResult(") and "trunk='-25 deg'" in text
    assert f"full.v_LOy={res.full.summary['v_LOy']:.6g}" in text
    plan = flexspine.plan_takeoff_for_case(table5()[0], None)
    text = repr(plan)
    assert len(text) < 2500 and text.count("\n") < 16, text
    assert f"q=<float64 ({len(plan.t)}, 12)>" in text and "mu_needed=" in text
    run = flexspine.track_takeoff(plan)
    text = repr(run)
    assert len(text) < 2500 and "v_G_liftoff=array([" in text and f"u=<float64 ({len(run.t)}, 8)>" in text, text
    from flexspine.paper import rigid_flight

    text = repr(rigid_flight(table5()[0]))
    assert len(text) < 1500 and "flight_distance=1)" in text and "v_LO=array([" in text, text
