"""The documentation: the Sphinx build (API reference from the docstrings, the docs/ pages
as chapters) with warnings as errors, every public name in it, and every docstring
example run as a doctest against the installed package."""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from pathlib import Path

import pytest
from _doc_examples import markdown_pages, module_examples, page_blocks, public_modules, python_blocks

ROOT = Path(__file__).resolve().parents[1]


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
def test_docstring_examples(modname, doc_examples):
    """The examples of every public docstring of the module run and print what they say
    (tests/_doc_examples.py: in the examples' child process, else here)."""
    failure = doc_examples.outcome("module", modname) if doc_examples is not None else module_examples(modname)
    if failure is not None:
        pytest.fail(failure)


# ------------------------------------------------------------------ code blocks of the pages
def test_python_blocks_are_found():
    text = ("a\n```python\nx = 1\n```\n\n<!-- no-test: needs a robot on the bench -->\n\n```python\ny = 2\n```\n"
            "```\nnot python\n```\n- item\n\n  ```python\n  z = 3\n  ```\n")
    assert python_blocks(text) == [(3, "x = 1", None), (9, "y = 2", "needs a robot on the bench"),
                                   (17, "z = 3", None)]
    # every page that has code has a python block the harness sees
    assert any(python_blocks(p.read_text()) for p in markdown_pages())


@pytest.mark.parametrize("page", [p.relative_to(ROOT).as_posix() for p in markdown_pages()
                                  if python_blocks(p.read_text())])
def test_markdown_python_blocks_run(page, tmp_path, doc_examples):
    """Every ```python block of the page runs, in order and in one namespace (as a notebook
    would), in an empty working folder; a block marked ``<!-- no-test: reason -->`` is skipped
    (tests/_doc_examples.py: in the examples' child process, else here in tmp_path)."""
    failure = doc_examples.outcome("page", page) if doc_examples is not None else page_blocks(page, tmp_path)
    if failure is not None:
        pytest.fail(failure)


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
