"""The documentation's examples as tests: every docstring example of a public module (run as a
doctest against the installed package) and every ```python block of the Markdown pages (run in
order, in one namespace, in an empty working folder).

tests/test_docs.py asserts on the outcomes. They are computed here, in a child process that
tests/conftest.py starts at collection (``python tests/_doc_examples.py OUT --module M ...
--page P ...``), so the examples run beside the rest of the suite; each outcome is appended to
OUT as one JSON line (with the CPU seconds it took in this process) as soon as it is known.
"""

from __future__ import annotations

import doctest
import importlib
import json
import os
import pkgutil
import re
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import List, Optional, Tuple

ROOT = Path(__file__).resolve().parents[1]

#: Put on the line before a ```python block that cannot run as a test, with its reason.
NO_TEST = re.compile(r"<!--\s*no-test:\s*(?P<reason>[^>]*?)\s*-->\s*$")
_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})\s*(?P<lang>[^\s`]*)")


def public_modules() -> List[str]:
    """Every public module of the installed package (no name part starting with ``_``)."""
    import flexspine

    names = ["flexspine"]
    for info in pkgutil.walk_packages(flexspine.__path__, prefix="flexspine."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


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


def module_examples(modname: str) -> Optional[str]:
    """Run the examples of every public docstring of the module; None, or the failures' report."""
    import numpy as np

    import flexspine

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
        return f"{runner.failures} doctest failure(s) in {modname}:\n" + "".join(report)[:8000]
    return None


def page_blocks(page: str, folder: Path) -> Optional[str]:
    """Run every ```python block of the page (relative to the project) in order, in one namespace
    (as a notebook would), in ``folder``; None, or what went wrong."""
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        namespace: dict = {"__name__": "__main__"}
        ran = 0
        for line, code, skip in python_blocks((ROOT / page).read_text()):
            if skip is not None:
                if not skip:
                    return f"{page}:{line}: a no-test marker needs its reason"
                continue
            try:
                exec(compile(code, f"{page}:{line}", "exec"), namespace)
            except BaseException as err:
                return f"the python block at {page}:{line} raised {type(err).__name__}: {err}"
            ran += 1
        if not ran:
            return f"{page}: every python block is marked no-test"
        return None
    finally:
        os.chdir(cwd)


def _close_figures() -> None:
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


def main(argv: List[str]) -> int:
    out, rest = Path(argv[0]), argv[1:]
    jobs = [(rest[k], rest[k + 1]) for k in range(0, len(rest), 2)]
    with open(out, "a") as fh:
        for kind, name in jobs:
            start = time.process_time()
            try:
                if kind == "--module":
                    failure = module_examples(name)
                else:
                    folder = Path(tempfile.mkdtemp(prefix="flexspine-page-"))
                    try:
                        failure = page_blocks(name, folder)
                    finally:
                        shutil.rmtree(folder, ignore_errors=True)
            except BaseException:
                failure = f"{name}: the examples' runner raised\n{traceback.format_exc()[-8000:]}"
            _close_figures()
            fh.write(json.dumps({"kind": kind[2:], "name": name, "failure": failure,
                                 "cpu_seconds": round(time.process_time() - start, 3)}) + "\n")
            fh.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
