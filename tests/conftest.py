"""Shared test set-up.

* Every test starts with no open matplotlib figure. Functions such as ``plot_sweep`` return
  their figure to the caller (as matplotlib does); the tests that only check them would
  otherwise leave them open in pyplot for the rest of the session.
* The Sphinx build of the documentation (tests/test_docs.py) starts in a child process as
  soon as the tests that read it are collected, so it runs beside the test modules before
  them (the build is a separate process in any case); the ``docs_build`` fixture waits for it
  and hands its return code, its stderr and the html folder to those tests, which check them
  exactly as before.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The longest wait for the Sphinx build [s], counted from the first test that needs it.
DOCS_BUILD_TIMEOUT = 600.0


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


_BUILD = pytest.StashKey[DocsBuild]()


def _needs_docs_build(item: pytest.Item) -> bool:
    return "docs_build" in getattr(item, "fixturenames", ())


def pytest_collection_modifyitems(session, config, items):
    if config.option.collectonly or hasattr(config, "workerinput"):
        return      # nothing to build; or a pytest-xdist worker: the fixture starts it where it is needed
    if _BUILD not in config.stash and any(_needs_docs_build(item) for item in items):
        config.stash[_BUILD] = DocsBuild()


def pytest_unconfigure(config):
    build = config.stash.get(_BUILD, None)
    if build is not None:
        build.close()


@pytest.fixture(scope="session")
def docs_build(pytestconfig) -> Tuple[int, str, Path]:
    """The Sphinx build's (return code, stderr, html folder); started at collection, else here."""
    if _BUILD not in pytestconfig.stash:
        pytestconfig.stash[_BUILD] = DocsBuild()
    return pytestconfig.stash[_BUILD].result()
