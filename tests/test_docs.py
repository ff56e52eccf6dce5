"""The documentation: the Sphinx build (API reference from the docstrings, the docs/ pages
as chapters) with warnings as errors, every public name in it, and every docstring
example run as a doctest against the installed package."""

from __future__ import annotations

import doctest
import importlib
import inspect
import os
import pkgutil
import re
import sys
from pathlib import Path
from typing import List, Optional, Tuple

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
def html(docs_build) -> Path:
    """The docs (html) built from a copy of docs/ (the API pages are generated into it):
    ``sphinx-build -W -n --keep-going -b html`` in a child process started at collection
    (tests/conftest.py, ``DocsBuild``)."""
    returncode, stderr, out = docs_build
    assert returncode == 0, f"sphinx-build -W -n failed:\n{stderr[-20000:]}"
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


# ------------------------------------------------------------------ code blocks of the pages
#: Put on the line before a ```python block that cannot run as a test, with its reason.
NO_TEST = re.compile(r"<!--\s*no-test:\s*(?P<reason>[^>]*?)\s*-->\s*$")
_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})\s*(?P<lang>[^\s`]*)")


def python_blocks(text: str) -> List[Tuple[int, str, Optional[str]]]:
    """The ```python blocks of a Markdown text: (first line number, code, no-test reason or None)."""
    blocks = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, lang, indent = m.group("fence"), m.group("lang").lower(), len(m.group("indent"))
        start = i + 1
        j = start
        while j < len(lines) and not lines[j].strip().startswith(fence):
            j += 1
        if lang in ("python", "py", "python3"):
            prev = next((lines[k] for k in range(i - 1, -1, -1) if lines[k].strip()), "")
            skip = NO_TEST.search(prev)
            code = "\n".join(line[indent:] for line in lines[start:j])
            blocks.append((start + 1, code, skip.group("reason") if skip else None))
        i = j + 1
    return blocks


def markdown_pages() -> List[Path]:
    """README.md and every Markdown page of docs/."""
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def test_python_blocks_are_found():
    text = ("a\n```python\nx = 1\n```\n\n<!-- no-test: needs a robot on the bench -->\n\n```python\ny = 2\n```\n"
            "```\nnot python\n```\n- item\n\n  ```python\n  z = 3\n  ```\n")
    assert python_blocks(text) == [(3, "x = 1", None), (9, "y = 2", "needs a robot on the bench"),
                                   (17, "z = 3", None)]
    # every page that has code has a python block the harness sees
    assert any(python_blocks(p.read_text()) for p in markdown_pages())


@pytest.mark.parametrize("page", [p.relative_to(ROOT).as_posix() for p in markdown_pages()
                                  if python_blocks(p.read_text())])
def test_markdown_python_blocks_run(page, tmp_path, monkeypatch):
    """Every ```python block of the page runs, in order and in one namespace (as a notebook
    would), in an empty working folder; a block marked ``<!-- no-test: reason -->`` is skipped."""
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__main__"}
    ran = 0
    for line, code, skip in python_blocks((ROOT / page).read_text()):
        if skip is not None:
            assert skip, f"{page}:{line}: a no-test marker needs its reason"
            continue
        try:
            exec(compile(code, f"{page}:{line}", "exec"), namespace)
        except BaseException as err:
            pytest.fail(f"the python block at {page}:{line} raised {type(err).__name__}: {err}")
        ran += 1
    assert ran, f"{page}: every python block is marked no-test"


def _conf():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import conf  # docs/conf.py
    finally:
        sys.path.pop(0)
    return conf


def test_api_reference_is_grouped_by_layer_without_internals(html):
    layers = _conf().api_layers()
    titles = [t for t, _, _ in layers]
    placed = [m for _, _, names in layers for m in names]
    assert sorted(placed) == public_modules() and len(placed) == len(set(placed))   # each module once
    assert not [m for m in placed if any(part.startswith("_") for part in m.split("."))]
    where = {m: t for t, _, names in layers for m in names}
    assert where["flexspine.robot"] == "Core and Robot" and titles[0] == "Core and Robot"
    assert where["flexspine.cli"] == "Command line" and titles[-1] in ("Command line", "Other modules")
    assert where["flexspine.takeoff"] == "Methods: the consistent take-off"
    assert where.get("flexspine.sweep") == "Studies: reproduce, sweeps, claims, reports"
    index = (html / "api" / "index.html").read_text()
    for title in titles:
        assert title.replace("'", "\u2019") in index or title in index, title   # smart quotes
    assert "flexspine._core" not in {m for m in placed}
    assert not list((html / "api" / "generated").glob("flexspine._*.html"))


def test_getting_started_pages_are_built(html):
    for page in ("install.html", "quickstart.html", "tutorial.html"):
        assert (html / page).is_file(), page
    index = (html / "index.html").read_text()
    assert index.index("install.html") < index.index("model.html")


def test_the_model_page_is_cited_by_its_real_name():
    # the conventions are docs/model.md (shipped with the docs); there is no MODEL.md to open
    cited = {p.relative_to(ROOT).as_posix(): p.read_text().count("MODEL.md") for p in markdown_pages()}
    assert not {k: v for k, v in cited.items() if v}, cited
    assert (ROOT / "docs" / "model.md").is_file() and not (ROOT / "docs" / "MODEL.md").exists()
