"""Shared test set-up.

* Every test starts with no open matplotlib figure. Functions such as ``plot_sweep`` return
  their figure to the caller (as matplotlib does); the tests that only check them would
  otherwise leave them open in pyplot for the rest of the session.
* The Sphinx build of the documentation (tests/test_docs.py) starts in a child process as
  soon as the tests that read it are collected, so it runs beside the test modules before
  them (the build is a separate process in any case); the ``docs_build`` fixture waits for it
  and hands its return code, its stderr and the html folder to those tests, which check them
  exactly as before.
* The documentation's examples (every docstring example of the public modules, every ```python
  block of the Markdown pages: tests/_doc_examples.py) run likewise in one child process started
  at collection; the ``doc_examples`` fixture hands each test its example's outcome (None, or
  what failed), and tests/test_docs.py runs last, when the children are done. (Under
  pytest-xdist the workers run the build and the examples themselves, in their own process.)
* ``bqr3_orbit_3_5``: BQR3's default periodic stride at 3.5 m/s (rigid trunk), solved once for
  the modules that start from it (``find_periodic_stride`` is deterministic; the record is a
  frozen dataclass, and no test changes its arrays in place).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The longest wait for the Sphinx build [s], counted from the first test that needs it.
DOCS_BUILD_TIMEOUT = 600.0
#: The longest wait for the documentation's examples [s], counted likewise.
DOC_EXAMPLES_TIMEOUT = 1200.0


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


class DocsBuild:
    """``sphinx-build -W -n --keep-going -b html`` of a copy of docs/ (and CHANGELOG.md) in a child process."""

    def __init__(self) -> None:
        self.base = Path(tempfile.mkdtemp(prefix="flexspine-docs-"))
        shutil.copytree(ROOT / "docs", self.base / "docs", ignore=shutil.ignore_patterns("_build", "generated"))
        shutil.copy(ROOT / "CHANGELOG.md", self.base / "CHANGELOG.md")
        self.out = self.base / "html"
        self._stderr = open(self.base / "sphinx-stderr.txt", "w+")
        self.proc: Optional[subprocess.Popen] = subprocess.Popen(
            [sys.executable, "-m", "sphinx", "-W", "-n", "--keep-going", "-q", "-b", "html",
             "-d", str(self.base / "doctrees"), str(self.base / "docs"), str(self.out)],
            stdout=subprocess.DEVNULL, stderr=self._stderr, stdin=subprocess.DEVNULL, cwd=self.base)
        self._result: Optional[Tuple[int, str]] = None

    def result(self) -> Tuple[int, str, Path]:
        """(return code, stderr, html folder), waiting for the build."""
        if self._result is None:
            assert self.proc is not None
            try:
                code = self.proc.wait(timeout=DOCS_BUILD_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                code = -1
            self._stderr.seek(0)
            err = self._stderr.read()
            if code == -1:
                err += f"\n(sphinx-build did not finish within {DOCS_BUILD_TIMEOUT:g} s)"
            self._result = (code, err)
        return self._result[0], self._result[1], self.out

    def close(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._stderr.close()
        shutil.rmtree(self.base, ignore_errors=True)


class DocExamples:
    """``python tests/_doc_examples.py`` over the given modules' docstrings and pages' blocks, in a child process."""

    def __init__(self, modules: List[str], pages: List[str]) -> None:
        self.base = Path(tempfile.mkdtemp(prefix="flexspine-examples-"))
        self.out = self.base / "outcomes.jsonl"
        self.out.touch()
        self._stderr = open(self.base / "stderr.txt", "w+")
        args = [a for m in modules for a in ("--module", m)] + [a for p in pages for a in ("--page", p)]
        self.proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "_doc_examples.py"), str(self.out)] + args,
                                     stdout=subprocess.DEVNULL, stderr=self._stderr, stdin=subprocess.DEVNULL,
                                     cwd=ROOT / "tests")
        self._outcomes: Optional[Dict[Tuple[str, str], Optional[str]]] = None
        self._exit = ""

    def outcome(self, kind: str, name: str) -> Optional[str]:
        """None if the examples of module (``kind="module"``) or page ``name`` ran as they say, else what failed."""
        if self._outcomes is None:
            try:
                code = self.proc.wait(timeout=DOC_EXAMPLES_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                code = self.proc.wait()
                self._exit = f"(not finished within {DOC_EXAMPLES_TIMEOUT:g} s) "
            self._stderr.seek(0)
            self._exit += f"exit code {code}; stderr:\n{self._stderr.read()[-8000:]}"
            self._outcomes = {}
            for line in self.out.read_text().splitlines():
                row = json.loads(line)
                self._outcomes[(row["kind"], row["name"])] = row["failure"]
        if (kind, name) not in self._outcomes:
            return f"the examples' child process gave no outcome for {kind} {name}: {self._exit}"
        return self._outcomes[(kind, name)]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._stderr.close()
        shutil.rmtree(self.base, ignore_errors=True)


_BUILD = pytest.StashKey[DocsBuild]()
_EXAMPLES = pytest.StashKey[DocExamples]()


def _needs_docs_build(item: pytest.Item) -> bool:
    return "docs_build" in getattr(item, "fixturenames", ())


def _example(item: pytest.Item) -> Optional[Tuple[str, str]]:
    """("module", name) or ("page", path) for a test of the documentation's examples, else None."""
    if "doc_examples" not in getattr(item, "fixturenames", ()):
        return None
    params = getattr(getattr(item, "callspec", None), "params", {})
    if "modname" in params:
        return "module", params["modname"]
    if "page" in params:
        return "page", params["page"]
    return None


@pytest.hookimpl(trylast=True)          # after -k / -m have deselected: only the examples selected run
def pytest_collection_modifyitems(session, config, items):
    if config.option.collectonly or hasattr(config, "workerinput"):
        return      # nothing to run; or a pytest-xdist worker: the tests run their documentation in-process
    docs = [item for item in items if item.path.name == "test_docs.py"]
    if not docs:
        return
    items[:] = [item for item in items if item.path.name != "test_docs.py"] + docs   # last: the children are done
    if _BUILD not in config.stash and any(_needs_docs_build(item) for item in docs):
        config.stash[_BUILD] = DocsBuild()
    examples = [e for e in map(_example, docs) if e is not None]
    if _EXAMPLES not in config.stash and examples:
        config.stash[_EXAMPLES] = DocExamples([n for k, n in examples if k == "module"],
                                              [n for k, n in examples if k == "page"])


def pytest_unconfigure(config):
    for key in (_BUILD, _EXAMPLES):
        child = config.stash.get(key, None)
        if child is not None:
            child.close()


@pytest.fixture(scope="session")
def doc_examples(pytestconfig) -> Optional[DocExamples]:
    """The child process running the documentation's examples, or None (then a test runs its own)."""
    return pytestconfig.stash.get(_EXAMPLES, None)


@pytest.fixture(scope="session")
def docs_build(pytestconfig) -> Tuple[int, str, Path]:
    """The Sphinx build's (return code, stderr, html folder); started at collection, else here."""
    if _BUILD not in pytestconfig.stash:
        pytestconfig.stash[_BUILD] = DocsBuild()
    return pytestconfig.stash[_BUILD].result()


@pytest.fixture(scope="session")
def bqr3_orbit_3_5():
    """``find_periodic_stride(Robot.bqr3(), 3.5, spine="rigid")`` (the default spine and options)."""
    import flexspine
    from flexspine.stride.periodic import find_periodic_stride

    return find_periodic_stride(flexspine.Robot.bqr3(), 3.5, spine="rigid")
