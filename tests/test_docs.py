"""The documentation: the Sphinx build (API reference from the docstrings, the docs/ pages
as chapters) with warnings as errors, every public name in it, and every docstring
example run as a doctest against the installed package."""

from __future__ import annotations

import doctest
import importlib
import inspect
import os
import pkgutil
import shutil
import subprocess
import sys
from pathlib import Path
from typing import List

import numpy as np
import pytest

import flexspine

ROOT = Path(__file__).resolve().parents[1]


def public_modules() -> List[str]:
    """Every public module of the installed package (no name part starting with ``_``)."""
    names = ["flexspine"]
    for info in pkgutil.walk_packages(flexspine.__path__, prefix="flexspine."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


@pytest.fixture(scope="module")
def html(tmp_path_factory) -> Path:
    """Build the docs (html) from a copy of docs/ (the API pages are generated into it)."""
    base = tmp_path_factory.mktemp("docs")
    shutil.copytree(ROOT / "docs", base / "docs", ignore=shutil.ignore_patterns("_build", "generated"))
    shutil.copy(ROOT / "CHANGELOG.md", base / "CHANGELOG.md")
    out = base / "html"
    p = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-n", "--keep-going", "-q", "-b", "html",
                        "-d", str(base / "doctrees"), str(base / "docs"), str(out)],
                       capture_output=True, text=True, timeout=600, cwd=base)
    assert p.returncode == 0, f"sphinx-build -W -n failed:\n{p.stderr[-20000:]}"
    return out


def test_docs_build_without_warnings(html):
    for page in ("index.html", "model.html", "architecture.html", "decisions.html", "paper-rigid.html",
                 "paper-flexible.html", "changelog.html", "api/index.html", "api/generated/flexspine.robot.html"):
        assert (html / page).is_file(), page
    index = (html / "index.html").read_text()
    assert "mathjax" in index.lower()                              # equations rendered by MathJax
    assert r"\begin{bmatrix}" in index or "\\begin{bmatrix}" in index


def test_every_public_name_is_in_the_reference(html):
    from sphinx.util.inventory import InventoryFile

    with open(html / "objects.inv", "rb") as fh:
        inv = InventoryFile.load(fh, "", os.path.join)
    documented = {name for kind, entries in inv.items() if kind.startswith("py:") for name in entries}
    missing = []
    for modname in public_modules():
        module = importlib.import_module(modname)
        if modname not in documented:
            missing.append(modname)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.ismodule(obj) or name == "__version__":
                continue
            here = f"{modname}.{name}"
            if inspect.isclass(obj) or inspect.isfunction(obj):
                places = {f"{obj.__module__}.{obj.__qualname__}"}
            else:   # data: documented in one of the modules that hold it
                places = {f"{m}.{name}" for m in public_modules()
                          if getattr(importlib.import_module(m), name, None) is obj}
            if here not in documented and not places & documented:
                missing.append(here)
    assert not missing, f"public names missing from the API reference: {missing}"


def test_api_md_is_gone():
    # the hand-kept table of calls became the generated reference (docs/api/)
    assert not (ROOT / "docs" / "api.md").exists()


@pytest.mark.parametrize("modname", public_modules())
def test_docstring_examples(modname):
    """The examples of every public docstring of the module run and print what they say."""
    module = importlib.import_module(modname)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    # as pytest --doctest-modules: the module's namespace (with numpy as np)
    tests = [t for t in finder.find(module, modname, extraglobs={"np": np, "flexspine": flexspine})
             if t.name.startswith(modname) and t.examples]
    old = np.get_printoptions()
    cwd = os.getcwd()
    report: List[str] = []
    try:
        np.set_printoptions(precision=6, suppress=True)
        os.chdir(ROOT / "tests")           # examples that write files use temporary folders
        for test in tests:
            runner.run(test, out=report.append)
    finally:
        np.set_printoptions(**old)
        os.chdir(cwd)
    if runner.failures:
        pytest.fail(f"{runner.failures} doctest failure(s) in {modname}:\n" + "".join(report)[:8000])
